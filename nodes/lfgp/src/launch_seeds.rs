//! `lfgp launch FILE --seeds 1,2,3`: the same experiment once per seed, the paper's way of
//! reporting a method. Each seed runs as its own `lfgp launch` child process into
//! `<out_dir>/seed_<k>` (its expert collection seeded by it too, shared by the methods of a
//! `methods` file), its output in `<out_dir>/seed_<k>/launch.log`. In process, as many run at
//! once as the CPUs hold runs of `threads` update threads (two at a time on two cores, where a
//! single run leaves one core idle); in processes mode one at a time, each being several
//! processes already. A seed's methods share the CPUs the seeds leave it (`parallel_runs` of
//! its child: one each when two seeds run at once on two cores). When all have finished, `lfgp report` of them writes figure4.png,
//! summary.csv and summary.md into out_dir.

use crate::report::{find_runs, write_report};
use anyhow::{Context as _, Result, bail};
use lfgp_learner_node::RunSettings;
use lfgp_runtime::RosArgs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

/// The runs' directory of seed `seed` under the experiment's out_dir.
pub fn seed_dir(out_dir: &Path, seed: u64) -> PathBuf {
    out_dir.join(format!("seed_{seed}"))
}

/// How many seeds run at once: `parallel` if positive, else one per `threads` CPUs in process
/// (at least one) and one in processes mode.
pub fn parallel_runs(parallel: i64, mode: &str, threads: usize, seeds: usize) -> usize {
    let auto = if mode == "processes" {
        1
    } else {
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        (cpus / threads.max(1)).max(1)
    };
    let chosen = if parallel > 0 { parallel as usize } else { auto };
    chosen.clamp(1, seeds.max(1))
}

struct Running {
    seed: u64,
    child: Child,
    started: Instant,
    log: PathBuf,
}

/// The last non-empty line of a child's log (its `launch …` summary).
fn last_line(log: &Path) -> String {
    std::fs::read_to_string(log).ok().and_then(|t| t.lines().rev().find(|l| !l.trim().is_empty()).map(str::to_string)).unwrap_or_default()
}

/// Runs `file` once per seed (see the module docs) and reports them together.
pub fn run_seeds(file: &Path, mode: &str, base: &RunSettings, seeds: &[u64], parallel: usize, ros_args: &RosArgs) -> Result<ExitCode> {
    let mut unique = seeds.to_vec();
    unique.sort_unstable();
    unique.dedup();
    if unique.len() != seeds.len() {
        bail!("--seeds names a seed twice: {seeds:?}");
    }
    let exe = std::env::current_exe().context("cannot find the lfgp executable to run the seeds")?;
    let stop = lfgp_teleop_expert::cli::stop_on_signals()?;
    let started = Instant::now();
    log::info!("{} seeds of {} ({} at a time) into {}", seeds.len(), file.display(), parallel, base.out_dir.display());
    // The CPUs left to each seed for its methods (a methods file runs them side by side).
    let methods_at_once = (parallel_runs(0, mode, base.threads, usize::MAX) / parallel.max(1)).max(1);
    let mut queue: std::collections::VecDeque<u64> = seeds.iter().copied().collect();
    let mut running: Vec<Running> = Vec::new();
    let mut failed: Vec<u64> = Vec::new();
    let mut stopped = false;
    while !queue.is_empty() || !running.is_empty() {
        if stop.load(std::sync::atomic::Ordering::Relaxed) && !stopped {
            // SIGINT/SIGTERM: pass it on; every child finishes its run cleanly (checkpoint).
            stopped = true;
            queue.clear();
            for r in &running {
                // SAFETY: kill(2) on a child's pid has no memory-safety preconditions.
                unsafe {
                    libc::kill(r.child.id() as i32, libc::SIGTERM);
                }
            }
        }
        while running.len() < parallel
            && let Some(seed) = queue.pop_front()
        {
            let dir = seed_dir(&base.out_dir, seed);
            std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
            let log = dir.join("launch.log");
            // Appended to: a seed run again over its directory resumes from its checkpoint, and
            // the log of the part before stays.
            let out = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log)
                .with_context(|| format!("cannot open {}", log.display()))?;
            let child = Command::new(&exe)
                .arg("launch")
                .arg(file)
                .arg("--out")
                .arg(&dir)
                .args(["--mode", mode])
                .arg("--ros-args")
                .args(ros_args.param_args())
                .args(["-p", &format!("seed:={seed}"), "-p", "launch:seeds:=[]"])
                .args(["-p", &format!("launch:parallel_runs:={methods_at_once}")])
                .stdout(Stdio::from(out.try_clone()?))
                .stderr(Stdio::from(out))
                .spawn()
                .with_context(|| format!("cannot start the run of seed {seed}"))?;
            log::info!("seed {seed}: started (log {})", log.display());
            running.push(Running { seed, child, started: Instant::now(), log });
        }
        let mut i = 0;
        while i < running.len() {
            match running[i].child.try_wait()? {
                Some(status) => {
                    let r = running.remove(i);
                    let line = last_line(&r.log);
                    if status.success() {
                        log::info!("seed {}: finished in {:.0} s: {line}", r.seed, r.started.elapsed().as_secs_f64());
                    } else {
                        log::error!(
                            "seed {}: failed ({status}) after {:.0} s; see {}",
                            r.seed,
                            r.started.elapsed().as_secs_f64(),
                            r.log.display()
                        );
                        failed.push(r.seed);
                    }
                }
                None => i += 1,
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let runs = find_runs(std::slice::from_ref(&base.out_dir))?;
    let line = if runs.is_empty() { String::new() } else { write_report(&runs, &base.out_dir)? };
    if !runs.is_empty() {
        println!("figure4.png, summary.csv and summary.md of {} runs in {}", runs.len(), base.out_dir.display());
    }
    let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
    println!(
        "launch seeds={} failed={} {line} total_s={:.1}{}",
        list.join(","),
        failed.len(),
        started.elapsed().as_secs_f64(),
        if stopped { " stopped=true" } else { "" }
    );
    Ok(if failed.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
