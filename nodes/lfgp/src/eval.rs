//! `lfgp eval CHECKPOINT`: the reference evaluation protocol ([`lfgp_learner::evaluation`]) on
//! a saved actor, offline: 50 deterministic episodes per task in the in-process simulator,
//! ending at the first success; results as a table, optionally appended to `eval.csv` with
//! learning curves and a bar chart.

use anyhow::{Context as _, Result, anyhow, bail};
use lfgp_core::tasks::PAPER_MAIN_TASKS;
use lfgp_learner::evaluation::{self, CSV_FILE, EvalConfig, EvalLog, EvalProgress, EvalResult};
use lfgp_learner::{CheckpointState, DacLearner, LfgpLearner, STATE_FILE, TENSORS_FILE};
use lfgp_policy::PolicyActor;
use lfgp_sim::Task;
use lfgp_sim::tasks::task_list;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Least time between two progress lines.
const PROGRESS_EVERY: Duration = Duration::from_secs(5);
/// The learning-curve picture written next to `eval.csv`.
pub const CURVES_FILE: &str = "learning_curves.png";
/// The bar chart of this evaluation.
pub const BARS_FILE: &str = "eval_bars.png";
/// The per-task table of this evaluation.
pub const TABLE_FILE: &str = "eval_table.md";
/// With `--full-episodes`: which tasks' successes each head brings about.
pub const CROSS_FILE: &str = "cross_tasks.md";

/// Options of `lfgp eval`.
#[derive(Debug, clap::Args)]
#[command(after_help = "\
CHECKPOINT is a learner checkpoint directory (tensors.safetensors + state.json, which give the \
method, the number of policy heads and the counters), a run checkpoint directory holding one \
(learner/, with trainer.json), or a bare actor weight file (.safetensors: a policy node's \
checkpoint_file); for a bare file --method says what trained it.

Episode k of the task at position i of the main task's task list resets with a seed hashed from \
(--seed, i, k): the same seed gives the same episodes for any --threads.

The last line on stdout is key=value pairs:
  eval main_task=stack method=lfgp success_rate=0.3400 mean_success_rate=0.6100 episodes=300 \
tasks=6 env_steps=200000 updates=175000 seconds=41.2 rate_open_gripper=1.0000 ... rate_move_object=0.4200
success_rate is the main task's (\"nan\" when it was not evaluated), mean_success_rate the mean \
over the evaluated tasks, rate_<task> each task's.")]
pub struct EvalArgs {
    /// Learner checkpoint directory, run checkpoint directory or actor weight file.
    checkpoint: PathBuf,
    /// Main task (its task list gives the environment's tasks and the heads' meaning); needed
    /// unless a run checkpoint records it or the number of heads tells it (7: insert).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(PAPER_MAIN_TASKS.map(Task::name)))]
    main_task: Option<String>,
    /// Method label of the CSV rows (lfgp, dac, multitask_bc, bc, ...); a checkpoint
    /// directory's own method by default; required for a bare actor file.
    #[arg(long)]
    method: Option<String>,
    /// Evaluation episodes per task.
    #[arg(long, default_value_t = evaluation::DEFAULT_EPISODES_PER_TASK)]
    episodes: u32,
    /// Episode length limit (control steps); an episode ends earlier at success.
    #[arg(long, default_value_t = evaluation::DEFAULT_EPISODE_STEPS)]
    episode_steps: u32,
    /// Run every episode to the limit, past its task's success, and table which of the task
    /// list's successes each head brings about (cross_tasks.md with --out); the success rates,
    /// returns and steps to success stay those of the protocol.
    #[arg(long)]
    full_episodes: bool,
    /// Seed of the evaluation episodes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (one simulator each); all cores by default.
    #[arg(long)]
    threads: Option<usize>,
    /// Tasks to evaluate, comma-separated; default: every task of the main task's list for a
    /// multitask actor, the main task for a single-task one.
    #[arg(long, value_delimiter = ',')]
    tasks: Option<Vec<String>>,
    /// Directory for eval.csv (appended to), eval_table.md, learning_curves.png (every row of
    /// eval.csv) and eval_bars.png.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Environment-step label of the CSV rows; default: the checkpoint's counter (0 for a file).
    #[arg(long)]
    env_steps: Option<u64>,
    /// Update-count label of the CSV rows; default: the checkpoint's counter (0 for a file).
    #[arg(long)]
    updates: Option<u64>,
}

/// The actor to evaluate and what is known about it.
struct LoadedActor {
    actor: PolicyActor,
    method: Option<String>,
    env_steps: u64,
    updates: u64,
    /// A main task recorded with the run (`trainer.json`'s `extra.main_task`), if any.
    main_task: Option<Task>,
}

/// Reads the learner's `state.json` whichever of the two methods wrote it.
fn read_learner_state(dir: &Path) -> Result<CheckpointState> {
    match LfgpLearner::read_state(dir) {
        Ok(state) => Ok(state),
        Err(first) => DacLearner::read_state(dir).map_err(|_| anyhow!(first)),
    }
}

fn load(path: &Path) -> Result<LoadedActor> {
    let meta = std::fs::metadata(path).with_context(|| format!("checkpoint {}", path.display()))?;
    if meta.is_file() {
        let actor = load_actor_file(path)?;
        return Ok(LoadedActor { actor, method: None, env_steps: 0, updates: 0, main_task: None });
    }
    // A learner checkpoint, or a run checkpoint (`learner/` beside `trainer.json`), or a run
    // directory holding the run checkpoint in `checkpoint/`.
    let candidates = [path.to_path_buf(), path.join("learner"), path.join("checkpoint").join("learner")];
    let Some(learner_dir) = candidates.iter().find(|d| d.join(STATE_FILE).is_file()) else {
        bail!(
            "{} is not a checkpoint: no {STATE_FILE} in it (or in learner/, checkpoint/learner/), and it is not an actor file",
            path.display()
        );
    };
    let state = read_learner_state(learner_dir)?;
    let tensors = learner_dir.join(TENSORS_FILE);
    // A run checkpoint's actor file carries the observation normaliser the learner's tensors lack.
    let run_actor = learner_dir.parent().map(|p| p.join(lfgp_learner::trainer::ACTOR_FILE)).filter(|p| p.is_file());
    let actor = PolicyActor::load(run_actor.as_deref().unwrap_or(&tensors), state.sizes.tasks)?;
    let mut env_steps = state.counters.env_steps;
    let mut main_task = None;
    let trainer_json = learner_dir.parent().map(|p| p.join("trainer.json")).filter(|p| p.is_file());
    if let Some(trainer_json) = trainer_json {
        let text = std::fs::read_to_string(&trainer_json).with_context(|| format!("cannot read {}", trainer_json.display()))?;
        let value: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{} is not JSON", trainer_json.display()))?;
        env_steps = env_steps.max(value["env_steps"].as_u64().unwrap_or(0));
        main_task = value["extra"]["main_task"].as_str().and_then(Task::from_name);
    }
    Ok(LoadedActor { actor, method: Some(state.method), env_steps, updates: state.counters.updates, main_task })
}

/// A bare weight file: its head count comes from the tensor names (a DAC policy has one).
fn load_actor_file(path: &Path) -> Result<PolicyActor> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let tensors = candle_core::safetensors::load_buffer(&bytes, &candle_core::Device::Cpu)
        .with_context(|| format!("{} is not a safetensors actor file", path.display()))?;
    let name = |k: &String| k.strip_prefix("net/").unwrap_or(k).to_string();
    let heads = if tensors.keys().any(|k| name(k).starts_with("trunk.")) {
        // `policy.<head>.<layer>.weight`: count the distinct heads.
        let mut heads: Vec<usize> = tensors
            .keys()
            .filter_map(|k| {
                let k = name(k);
                let mut parts = k.split('.');
                (parts.next() == Some("policy") && k.matches('.').count() == 3).then(|| parts.next()?.parse().ok()).flatten()
            })
            .collect();
        heads.sort_unstable();
        heads.dedup();
        heads.len()
    } else {
        1
    };
    PolicyActor::from_safetensors(&bytes, heads).with_context(|| format!("{} holds no usable actor", path.display()))
}

/// The main task: the option, else the run's record, else what the head count allows.
fn main_task(option: Option<&str>, recorded: Option<Task>, heads: usize) -> Result<Task> {
    if let Some(name) = option {
        return Task::from_name(name).ok_or_else(|| anyhow!("unknown main task {name}"));
    }
    if let Some(task) = recorded {
        return Ok(task);
    }
    let fitting: Vec<&str> = PAPER_MAIN_TASKS.iter().filter(|t| task_list(**t).len() == heads).map(|t| t.name()).collect();
    match fitting[..] {
        [only] => Ok(Task::from_name(only).expect("a task name")),
        _ if heads == 1 => bail!("--main-task is needed: a single-task actor does not say which task it learnt"),
        [] => bail!("the actor has {heads} policy heads, which fits no main task's task list"),
        _ => bail!("--main-task is needed: {heads} policy heads fit {}", fitting.join(", ")),
    }
}

/// Entry point of the subcommand.
pub fn run(args: EvalArgs) -> Result<ExitCode> {
    let loaded = load(&args.checkpoint)?;
    let main = main_task(args.main_task.as_deref(), loaded.main_task, loaded.actor.tasks())?;
    let method = match (&args.method, &loaded.method) {
        (Some(m), _) | (None, Some(m)) => m.clone(),
        (None, None) => bail!("--method is needed for a bare actor file (lfgp, dac, multitask_bc, bc, ...)"),
    };
    let tasks = args
        .tasks
        .as_ref()
        .map(|names| {
            names
                .iter()
                .map(|n| Task::from_name(n.trim()).ok_or_else(|| anyhow!("unknown task {n:?} in --tasks")))
                .collect::<Result<Vec<_>>>()
        })
        .transpose()?;
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from));
    let cfg = EvalConfig {
        main_task: main,
        episodes_per_task: args.episodes,
        episode_steps: args.episode_steps,
        seed: args.seed,
        tasks,
        threads,
        full_episodes: args.full_episodes,
    };
    let plan = cfg.plan(loaded.actor.tasks())?;
    let env_steps = args.env_steps.unwrap_or(loaded.env_steps);
    let updates = args.updates.unwrap_or(loaded.updates);
    // Fail on a bad --out before spending minutes on episodes.
    let log = match &args.out {
        Some(dir) => {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            Some(EvalLog::open(&dir.join(CSV_FILE))?)
        }
        None => None,
    };
    eprintln!(
        "evaluating {} ({method}, {} heads) on {}: {} episodes of up to {} steps per task, seed {}, {threads} threads",
        args.checkpoint.display(),
        loaded.actor.tasks(),
        plan.iter().map(|p| p.task.name()).collect::<Vec<_>>().join(", "),
        cfg.episodes_per_task,
        cfg.episode_steps,
        cfg.seed
    );
    let started = Instant::now();
    let last_line = Mutex::new(started);
    let progress = |p: EvalProgress| {
        let mut last = last_line.lock().expect("progress lock");
        if p.done == p.total || last.elapsed() >= PROGRESS_EVERY {
            *last = Instant::now();
            eprintln!("eval: {}/{} episodes ({:.0} s)", p.done, p.total, started.elapsed().as_secs_f64());
        }
    };
    let result = evaluation::evaluate(&loaded.actor, &cfg, &progress)?;
    let seconds = started.elapsed().as_secs_f64();
    let table = result.table();
    eprint!("{table}");
    let cross = args.full_episodes.then(|| {
        let cross = result.cross_table();
        eprint!("\nSuccesses latched by the end of each head's episodes (full episodes of {} steps):\n{cross}", cfg.episode_steps);
        cross
    });
    if let (Some(dir), Some(mut log)) = (&args.out, log) {
        log.append(&result.rows(env_steps, updates, &method))?;
        std::fs::write(dir.join(TABLE_FILE), format!("# {method} on {main} after {env_steps} env steps, {updates} updates\n\n{table}"))
            .with_context(|| format!("cannot write {}", dir.join(TABLE_FILE).display()))?;
        lfgp_report::plot_learning_curves(log.rows(), Some(main), &dir.join(CURVES_FILE))?;
        lfgp_report::plot_evaluation_bars(&result, &format!("{method} · {main} · {env_steps} env steps"), &dir.join(BARS_FILE))?;
        eprintln!("appended {} rows to {}; wrote {TABLE_FILE}, {CURVES_FILE}, {BARS_FILE}", result.tasks.len(), log.path().display());
        if let Some(cross) = cross {
            let text = format!(
                "# {method} on {main} after {env_steps} env steps: successes latched by the end of each head's episodes\n\n\
                 Each row: the head acting alone for {} episodes of {} steps, run on past its own task's success; \
                 each cell: the fraction of those episodes in which the column's success had latched. \
                 The head's own task (bold) is its success rate.\n\n{cross}",
                cfg.episodes_per_task, cfg.episode_steps
            );
            std::fs::write(dir.join(CROSS_FILE), text).with_context(|| format!("cannot write {}", dir.join(CROSS_FILE).display()))?;
            eprintln!("wrote {CROSS_FILE}");
        }
    }
    println!("{}", summary_line(&result, &method, env_steps, updates, seconds));
    Ok(ExitCode::SUCCESS)
}

/// The `key=value` last line (see the command's help).
fn summary_line(result: &EvalResult, method: &str, env_steps: u64, updates: u64, seconds: f64) -> String {
    let main = result.main().map_or_else(|| "nan".to_string(), |t| format!("{:.4}", t.success_rate));
    let mean = result.tasks.iter().map(|t| t.success_rate).sum::<f64>() / result.tasks.len().max(1) as f64;
    let mut line = format!(
        "eval main_task={} method={method} success_rate={main} mean_success_rate={mean:.4} episodes={} tasks={} env_steps={env_steps} updates={updates} seconds={seconds:.1}",
        result.main_task,
        result.total_episodes(),
        result.tasks.len()
    );
    for t in &result.tasks {
        line += &format!(" rate_{}={:.4}", t.task, t.success_rate);
    }
    line
}
