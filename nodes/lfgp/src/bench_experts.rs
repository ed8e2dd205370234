//! `lfgp bench experts`: the success rate of every scripted expert at an action-noise level,
//! under the original code's expert-data episode protocol (one task per episode from a fresh
//! reset, 90 steps, 120 for Unstack-Stack; [`lfgp_expert::evaluation`]). It is how the
//! collection's default noise was chosen, and what a changed expert or simulator is checked by.

use anyhow::{Result, bail};
use lfgp_expert::evaluation::run_episodes;
use lfgp_sim::Task;
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Options of `lfgp bench experts`.
#[derive(Debug, clap::Args)]
pub struct ExpertBenchArgs {
    /// Standard deviation of the Gaussian action noise (the collection's `--noise`).
    #[arg(long, default_value_t = lfgp_expert::DEFAULT_NOISE)]
    noise: f32,
    /// Episodes per task.
    #[arg(long, default_value_t = 100)]
    episodes: u32,
    /// Reset seed of the first episode (episode k uses seed + k).
    #[arg(long, default_value_t = 10_000)]
    seed: u64,
    /// Worker threads (one task at a time each).
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

/// Entry point of the subcommand.
pub fn run(args: ExpertBenchArgs) -> Result<ExitCode> {
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise must be a non-negative number, not {}", args.noise);
    }
    if args.episodes == 0 || args.threads == 0 {
        bail!("--episodes and --threads must be at least 1");
    }
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let rates: Mutex<Vec<Option<f64>>> = Mutex::new(vec![None; Task::ALL.len()]);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..args.threads.min(Task::ALL.len()) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&task) = Task::ALL.get(i) else { break };
                    let outcomes = match run_episodes(task, args.episodes, args.seed, args.noise) {
                        Ok(outcomes) => outcomes,
                        Err(e) => {
                            *failure.lock().expect("no panics holding the lock") = Some(e.into());
                            break;
                        }
                    };
                    if outcomes.iter().any(|o| !o.actions_valid) {
                        *failure.lock().expect("no panics holding the lock") =
                            Some(anyhow::anyhow!("{task}: the expert gave an action outside [-1, 1] or not finite"));
                        break;
                    }
                    let failed: Vec<u64> =
                        outcomes.iter().enumerate().filter(|(_, o)| !o.success).map(|(k, _)| args.seed + k as u64).collect();
                    let rate = 1.0 - failed.len() as f64 / f64::from(args.episodes);
                    eprintln!("{task}: {rate:.2}{}", if failed.is_empty() { String::new() } else { format!(", failed seeds {failed:?}") });
                    rates.lock().expect("no panics holding the lock")[i] = Some(rate);
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().expect("no panics holding the lock") {
        return Err(e);
    }
    let rates: Vec<f64> = rates.into_inner().expect("no panics holding the lock").into_iter().map(|r| r.unwrap_or(f64::NAN)).collect();
    println!("| task | success ({} episodes, noise {}) |\n|---|---|", args.episodes, args.noise);
    for (task, rate) in Task::ALL.iter().zip(&rates) {
        println!("| {task} | {rate:.2} |");
    }
    let min = rates.iter().copied().fold(f64::INFINITY, f64::min);
    let fields: Vec<String> = Task::ALL.iter().zip(&rates).map(|(t, r)| format!("{t}={r:.3}")).collect();
    println!(
        "bench=experts noise={} episodes={} {} min_success={min:.3} seconds={:.1}",
        args.noise,
        args.episodes,
        fields.join(" "),
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}
