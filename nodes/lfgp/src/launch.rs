//! `lfgp launch FILE.yaml`: a whole experiment from one parameter file.
//!
//! The file is a ROS 2 parameter file. Its `learner` section (see `lfgp learn --help`) says what
//! is trained and how; `/**` values (e.g. `main_task`, `seed`) reach every node; `sim` and
//! `policy` sections tune the actors; the `launch` section says how to run it:
//! - `mode: in_process` (default): one process steps the environment, the scheduler, the
//!   acting policy and the learner together, the reference's synchronous schedule (exactly
//!   `updates_per_step` updates per env step) — fastest on one machine, and deterministic;
//! - `mode: processes`: `actors` simulator + policy node pairs (namespaces `/actor_1`, …) and one
//!   learner node as separate processes talking over DDS, as they would across machines; each
//!   actor's two processes share one CPU (`pin_actors`, see `lfgp_runtime::affinity`).
//!
//! Expert data come from `expert_bags`, or are collected first with the scripted experts.
//! Results (eval.csv, learning curves, table, checkpoints, actor) go to `out_dir`.

use anyhow::{Context as _, Result, bail};
use lfgp_learner_node::experiment::{self, RunSummary};
use lfgp_learner_node::report::Recorder;
use lfgp_learner_node::{RunSettings, param_specs};
use lfgp_runtime::{NodeIdentity, ParamSpec, Params, RosArgs};
use std::path::{Path, PathBuf};
use std::process::{Child, ExitCode};
use std::time::{Duration, Instant};

/// Options of `lfgp launch`.
#[derive(Debug, clap::Args)]
#[command(after_help = "The launch section's parameters:\n\n".to_string() + &lfgp_runtime::help_text(&launch_specs()) + "\n\nThe learner section's parameters:\n\n" + &lfgp_runtime::help_text(&param_specs()))]
pub struct LaunchArgs {
    /// The experiment's parameter file (ROS 2 layout), e.g. params/stack_lfgp.yaml; without
    /// one, the quick start (params/quickstart.yaml, built into the binary).
    pub file: Option<PathBuf>,
    /// Override the learner's out_dir.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the launch mode (in_process or processes).
    #[arg(long)]
    pub mode: Option<String>,
    /// Run the experiment once per seed, e.g. `--seeds 1,2,3`, each into `<out_dir>/seed_<k>`
    /// with its own expert collection, then report them together (figure4.png, summary.csv,
    /// summary.md in out_dir); overrides the launch section's `seeds`.
    #[arg(long, value_delimiter = ',')]
    pub seeds: Vec<u64>,
}

/// The `launch` section's parameters.
pub fn launch_specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::string("mode", "in_process", "in_process: one process, synchronous; processes: separate nodes over DDS")
            .choices(&["in_process", "processes"]),
        ParamSpec::int("actors", 1, "processes mode: simulator + policy node pairs").range(1.0, 64.0),
        ParamSpec::string_array(
            "methods",
            &[],
            "in_process mode: train these methods on the same expert data, each into out_dir/<method> (parallel_runs at a time), and draw out_dir/comparison.png (empty: the learner's method into out_dir)",
        ),
        ParamSpec::bool(
            "pin_actors",
            true,
            "processes mode: run each actor's simulator and policy node on one CPU (actor k on the k-th CPU of this process's mask, round robin); a lockstep actor hands off between its threads every step, which is much cheaper on one CPU",
        ),
        ParamSpec::double("timeout_s", 0.0, "processes mode: stop everything after this long (0: when the learner finishes)")
            .range(0.0, 1.0e9),
        ParamSpec::int_array(
            "seeds",
            &[],
            "run the experiment once per seed, each into out_dir/seed_<k>, and report them together (empty: once, with the learner's seed)",
        )
        .range(0.0, 9.0e15),
        ParamSpec::int(
            "parallel_runs",
            0,
            "runs at once: with seeds, seeds (each seed's methods then share what is left); without, the methods of a methods list (0: in process as many as the CPUs hold runs of the learner's threads, processes mode one)",
        )
        .range(0.0, 256.0),
    ]
}

/// Parameters of node `name` from the file plus the command line's overrides: `-p name:=value`
/// overrides the learner section, `-p launch:name:=value` the launch section.
fn section(file: &Path, name: &str, specs: Vec<ParamSpec>, extra: &RosArgs) -> Result<Params> {
    use lfgp_runtime::args::ParamSource;
    let mut args = RosArgs::split(["--ros-args".to_string(), "--params-file".into(), file.display().to_string()])?.1;
    args.params.extend(
        extra
            .params
            .iter()
            .filter(|p| match p {
                ParamSource::Override { node: None, .. } => name == "learner",
                ParamSource::Override { node: Some(n), .. } => n == name,
                _ => true,
            })
            .cloned(),
    );
    let identity = NodeIdentity::resolve("/lfgp", name, &args)?;
    Ok(Params::resolve(specs, &args, &identity)?)
}

/// The quick start's parameter file, built in so `lfgp launch` runs anywhere without files.
const QUICKSTART: &str = include_str!("../../../params/quickstart.yaml");

/// Entry point.
pub fn run(mut args: LaunchArgs, ros_args: RosArgs) -> Result<ExitCode> {
    let file = match &args.file {
        Some(file) if !file.is_file() => bail!("parameter file {} does not exist", file.display()),
        Some(file) => file.clone(),
        None => {
            // Written where the run's results go, so the run's settings sit beside them.
            let out = args.out.clone().unwrap_or_else(|| PathBuf::from("runs/quickstart"));
            std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
            let file = out.join("quickstart.yaml");
            std::fs::write(&file, QUICKSTART).with_context(|| format!("cannot write {}", file.display()))?;
            log::info!("no parameter file given: running the built-in quick start ({})", file.display());
            args.out = Some(out);
            file
        }
    };
    let args = LaunchArgs { file: Some(file), ..args };
    let file_path = args.file.clone().expect("set above");
    let launch = section(&file_path, "launch", launch_specs(), &ros_args)
        .with_context(|| format!("the launch section of {}", file_path.display()))?;
    let learner = section(&file_path, "learner", param_specs(), &ros_args)
        .with_context(|| format!("the learner section of {}", file_path.display()))?;
    let mut settings = RunSettings::from_params(&learner)?;
    if let Some(out) = &args.out {
        settings.out_dir = out.clone();
    }
    let mode = args.mode.clone().unwrap_or_else(|| launch.string("mode"));
    let seeds: Vec<u64> =
        if args.seeds.is_empty() { launch.int_array("seeds").into_iter().map(|s| s as u64).collect() } else { args.seeds.clone() };
    if !seeds.is_empty() {
        if !matches!(mode.as_str(), "in_process" | "processes") {
            bail!("--mode must be in_process or processes, not {mode:?}");
        }
        let parallel = crate::launch_seeds::parallel_runs(launch.int("parallel_runs"), &mode, settings.threads, seeds.len());
        return crate::launch_seeds::run_seeds(&file_path, &mode, &settings, &seeds, parallel, &ros_args);
    }
    let methods = launch.string_array("methods");
    match mode.as_str() {
        "in_process" if !methods.is_empty() => {
            let lanes = crate::launch_seeds::parallel_runs(launch.int("parallel_runs"), &mode, settings.threads, methods.len());
            several(&args, &settings, &methods, &ros_args, lanes)
        }
        "in_process" => in_process(&settings),
        "processes" => processes(&args, &settings, &launch, &ros_args),
        other => bail!("--mode must be in_process or processes, not {other:?}"),
    }
}

fn in_process(s: &RunSettings) -> Result<ExitCode> {
    lfgp_learner_node::node::set_update_threads(s.threads);
    let stop = lfgp_teleop_expert::cli::stop_on_signals()?;
    let started = Instant::now();
    let bags = lfgp_learner_node::experts::expert_bags(s, &stop)?;
    let experts = lfgp_learner_node::experts::load_expert_buffers(s, &bags)?;
    let collected = started.elapsed().as_secs_f64();
    let mut recorder = Recorder::new(s)?;
    let summary: RunSummary = if s.method.online() {
        experiment::run_online(s, experts, &mut recorder, &stop)?
    } else {
        experiment::run_bc(s, experts, &mut recorder)?
    };
    finish(s, &recorder, &summary, collected, started)
}

/// What one method of a methods file left for the comparison.
struct MethodRun {
    /// Its main-task rows of eval.csv, for comparison.png.
    main_rows: Vec<lfgp_learner::evaluation::EvalRow>,
    /// `<method>=<final main-task success>` for the last line.
    field: String,
    /// Stopped by a signal before the end.
    stopped: bool,
}

/// Several methods in process on one expert bag, `lanes` at a time (each method one run on its
/// own threads, taken in the file's order as lanes come free), then comparison.png and one line
/// with every method's final main-task success in the file's order. Every run reads only its
/// own settings and seed, so its results do not depend on what runs beside it.
fn several(args: &LaunchArgs, base: &RunSettings, methods: &[String], ros_args: &RosArgs, lanes: usize) -> Result<ExitCode> {
    // Each method writes out_dir/<method>: a method named twice would write one directory twice.
    if let Some((i, m)) = methods.iter().enumerate().find(|(i, m)| methods[..*i].contains(m)) {
        bail!(
            "the launch section's methods name {m} twice (entries {} and {}): each method runs once, into out_dir/{m}",
            methods.iter().position(|x| x == m).unwrap_or(0) + 1,
            i + 1
        );
    }
    let stop = lfgp_teleop_expert::cli::stop_on_signals()?;
    let started = Instant::now();
    let bags = lfgp_learner_node::experts::expert_bags(base, &stop)?;
    let collected = started.elapsed().as_secs_f64();
    let file = args.file.as_deref().expect("resolved in run");
    let settings = methods
        .iter()
        .map(|method| {
            let mut extra = ros_args.clone();
            extra.params.push(lfgp_runtime::args::ParamSource::Override { node: None, name: "method".into(), value: method.clone() });
            let mut s = RunSettings::from_params(&section(file, "learner", param_specs(), &extra)?)?;
            s.out_dir = base.out_dir.join(method);
            s.expert_bags = bags.clone();
            Ok(s)
        })
        .collect::<Result<Vec<_>>>()?;
    // candle reads its thread counts from the environment once, process-wide: set them before
    // the runs' threads exist. Methods asking for different counts run one at a time.
    lfgp_learner_node::node::set_update_threads(settings[0].threads);
    let lanes = if settings.iter().all(|s| s.threads == settings[0].threads) { lanes.clamp(1, settings.len()) } else { 1 };
    if lanes > 1 {
        log::info!("{} methods, {lanes} at a time", settings.len());
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let halt = std::sync::atomic::AtomicBool::new(false);
    let outcomes: Vec<std::sync::Mutex<Option<Result<MethodRun>>>> = settings.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..lanes {
            scope.spawn(|| {
                use std::sync::atomic::Ordering::Relaxed;
                // A stop or a failed run ends the experiment: no further method starts.
                while !halt.load(Relaxed) && !stop.load(Relaxed) {
                    let i = next.fetch_add(1, Relaxed);
                    let Some(s) = settings.get(i) else { break };
                    let outcome = run_method(s, &bags, &stop);
                    if outcome.as_ref().map_or(true, |r| r.stopped) {
                        halt.store(true, Relaxed);
                    }
                    *outcomes[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(outcome);
                }
            });
        }
    });
    let mut main_rows = Vec::new();
    let mut fields = Vec::new();
    for outcome in outcomes.into_iter().filter_map(|o| o.into_inner().unwrap_or_else(|e| e.into_inner())) {
        let run = outcome?;
        main_rows.extend(run.main_rows);
        fields.push(run.field);
    }
    if !main_rows.is_empty() {
        let path = base.out_dir.join("comparison.png");
        lfgp_report::plot_learning_curves(&main_rows, Some(base.main), &path)?;
        println!("main-task learning curves of every method: {}", path.display());
    }
    println!(
        "launch main_task={} {} collect_s={collected:.1} total_s={:.1}",
        base.main.name(),
        fields.join(" "),
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

/// One method of a methods file: its run into its own out_dir, its summary line, and what the
/// comparison takes from it.
fn run_method(s: &RunSettings, bags: &[PathBuf], stop: &std::sync::Arc<std::sync::atomic::AtomicBool>) -> Result<MethodRun> {
    let experts = lfgp_learner_node::experts::load_expert_buffers(s, bags)?;
    let method_started = Instant::now();
    let mut recorder = Recorder::new(s)?;
    let summary = if s.method.online() {
        experiment::run_online(s, experts, &mut recorder, stop)?
    } else {
        experiment::run_bc(s, experts, &mut recorder)?
    };
    finish(s, &recorder, &summary, 0.0, method_started)?;
    let rows = lfgp_learner::evaluation::read_csv(&s.out_dir.join(lfgp_learner_node::report::EVAL_CSV)).unwrap_or_default();
    let rate = recorder.last().and_then(|p| p.tasks.iter().position(|t| t == s.main.name()).and_then(|i| p.success_rate.get(i).copied()));
    Ok(MethodRun {
        main_rows: rows.into_iter().filter(|r| r.task == s.main).collect(),
        field: format!("{}={}", s.method.name(), rate.map(|r| format!("{r:.3}")).unwrap_or_else(|| "none".into())),
        stopped: summary.stopped,
    })
}

fn finish(s: &RunSettings, recorder: &Recorder, summary: &RunSummary, collected: f64, started: Instant) -> Result<ExitCode> {
    if let Some(table) = recorder.table() {
        println!("{table}");
    }
    println!("results in {}: eval.csv, learning_curves.png, eval_table.md, actor.safetensors", s.out_dir.display());
    let last = recorder.last();
    let main_rate = last.and_then(|p| p.tasks.iter().position(|t| t == s.main.name()).and_then(|i| p.success_rate.get(i).copied()));
    println!(
        "launch method={} main_task={} env_steps={} updates={} evaluations={} main_success_rate={} collect_s={:.1} total_s={:.1}{}{}",
        s.method.name(),
        s.main.name(),
        summary.env_steps,
        summary.updates,
        summary.evaluations,
        main_rate.map(|r| format!("{r:.3}")).unwrap_or_else(|| "none".into()),
        collected,
        started.elapsed().as_secs_f64(),
        summary.steps_per_s_with_updates().map(|r| format!(" env_steps_per_s_with_updates={r:.1}")).unwrap_or_default(),
        if summary.stopped { " stopped=true" } else { "" }
    );
    Ok(ExitCode::SUCCESS)
}

/// Kills the children when dropped (also on an error path).
struct Children(Vec<(String, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, child) in &mut self.0 {
            terminate(child);
        }
        for (name, child) in &mut self.0 {
            let deadline = Instant::now() + Duration::from_secs(10);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            if let Ok(None) = child.try_wait() {
                log::warn!("{name} did not stop on SIGTERM; killing it");
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}

fn terminate(child: &Child) {
    // SIGTERM lets every node finish cleanly (the learner checkpoints).
    // SAFETY: kill(2) on a child's pid has no memory-safety preconditions.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
}

fn processes(args: &LaunchArgs, s: &RunSettings, launch: &Params, ros_args: &RosArgs) -> Result<ExitCode> {
    let exe = std::env::current_exe().context("cannot find the lfgp executable to start the nodes")?;
    let file = args.file.as_deref().expect("resolved in run").display().to_string();
    let actors = launch.int("actors").max(1) as usize;
    let namespaces: Vec<String> = (1..=actors).map(|i| format!("/actor_{i}")).collect();
    let stop = lfgp_teleop_expert::cli::stop_on_signals()?;
    let started = Instant::now();
    // Collect the expert data first (once), so every process agrees on the bag.
    let bags = lfgp_learner_node::experts::expert_bags(s, &stop)?;
    let bag_list = format!("[{}]", bags.iter().map(|b| format!("\"{}\"", b.display())).collect::<Vec<_>>().join(","));
    // Only overrides aimed at a node (`-p learner:hidden:=64`) are passed on: each node takes
    // its own, while a plain `-p name:=value` would reach nodes that do not declare it.
    let overrides: Vec<String> = ros_args
        .params
        .iter()
        .filter_map(|p| match p {
            lfgp_runtime::args::ParamSource::Override { node: Some(node), name, value } => Some(format!("{node}:{name}:={value}")),
            _ => None,
        })
        .flat_map(|o| ["-p".to_string(), o])
        .collect();
    let cpus = if launch.bool("pin_actors") {
        lfgp_runtime::affinity::allowed_cpus().context("cannot read this process's CPU affinity")?
    } else {
        Vec::new()
    };
    let mut children = Children(Vec::new());
    let spawn = |what: &str, ns: &str, extra: &[String], cpu: Option<usize>| -> Result<Child> {
        let mut cmd = std::process::Command::new(&exe);
        cmd.arg(what).args(["--ros-args", "-r", &format!("__ns:={ns}"), "--params-file", &file]).args(&overrides).args(extra);
        if let Some(cpu) = cpu {
            lfgp_runtime::affinity::pin_command(&mut cmd, cpu);
        }
        cmd.spawn().with_context(|| format!("cannot start lfgp {what} in {ns}"))
    };
    let variant = lfgp_sim::ResetVariant::of_main_task(s.main).name();
    for (i, ns) in namespaces.iter().enumerate() {
        let cpu = (!cpus.is_empty()).then(|| cpus[i % cpus.len()]);
        if let Some(cpu) = cpu {
            log::info!("actor {ns} (simulator and policy node) pinned to CPU {cpu}");
        }
        let seed = s.seed.wrapping_mul(1000).wrapping_add(i as u64 * 100_000);
        let sim_params = [format!("main_task:={}", s.main.name()), format!("variant:={variant}"), format!("seed:={seed}")];
        let sim_args: Vec<String> = sim_params.iter().flat_map(|p| ["-p".to_string(), p.clone()]).collect();
        children.0.push((format!("sim {ns}"), spawn("sim", ns, &sim_args, cpu)?));
        let scheduler = if s.method == lfgp_learner::trainer::Method::Lfgp { s.scheduler.name() } else { "fixed" };
        let exploration = s.exploration_steps / actors as u64;
        let policy_params = [
            format!("main_task:={}", s.main.name()),
            format!("scheduler:={scheduler}"),
            format!("hidden:={}", s.online.sizes.hidden),
            format!("exploration_steps:={exploration}"),
            format!("seed:={}", seed + 1),
            "mode:=train".to_string(),
        ];
        let policy_args: Vec<String> = policy_params.iter().flat_map(|p| ["-p".to_string(), p.clone()]).collect();
        children.0.push((format!("policy {ns}"), spawn("policy", ns, &policy_args, cpu)?));
    }
    let learner_params =
        [format!("actors:=[{}]", namespaces.join(",")), format!("expert_bags:={bag_list}"), format!("out_dir:={}", s.out_dir.display())];
    let learner_args: Vec<String> = learner_params.iter().flat_map(|p| ["-p".to_string(), p.clone()]).collect();
    let mut learner = spawn("learn", "/lfgp", &learner_args, None)?;
    let timeout = launch.double("timeout_s");
    let status = loop {
        if let Some(status) = learner.try_wait()? {
            break Some(status);
        }
        if stop.load(std::sync::atomic::Ordering::Relaxed) || (timeout > 0.0 && started.elapsed().as_secs_f64() > timeout) {
            terminate(&learner);
            break learner.wait().ok();
        }
        children.0.retain_mut(|(name, child)| match child.try_wait() {
            Ok(Some(st)) => {
                log::warn!("{name} exited ({st}); the learner keeps learning from the other actors");
                false
            }
            _ => true,
        });
        std::thread::sleep(Duration::from_millis(200));
    };
    drop(children);
    let ok = status.is_some_and(|s| s.success());
    println!(
        "launch mode=processes method={} main_task={} actors={actors} learner_ok={ok} total_s={:.1}",
        s.method.name(),
        s.main.name(),
        started.elapsed().as_secs_f64()
    );
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
