//! Evaluation of an actor under the reference protocol (reference implementation section 9),
//! in the in-process simulator, without ROS:
//!
//! - every evaluated task gets [`EvalConfig::episodes_per_task`] episodes (50) with that task's
//!   policy head acting for the whole episode (the `RecycleScheduler` semantics: one fixed task
//!   per episode);
//! - actions are deterministic, `tanh(mean)` ([`PolicyActor::mean_action`]);
//! - an episode ends at the first latched success of the evaluated task, or after
//!   [`EvalConfig::episode_steps`] (360) control steps;
//! - the environment judges the main task's task list (index 2 is the main task) and resets with
//!   green dropped on blue for Unstack-Stack, as in training.
//!
//! Per task it reports the success rate, the mean hand-crafted return (the sum of the
//! environment's dense reward for that task over the steps of the episode, the success step
//! included) and the mean step of success over the successful episodes.
//!
//! **Episode seeds.** Episode `k` of the task at position `i` of the main task's task list resets
//! with [`episode_seed`]`(seed, i, k)`: a SplitMix64 hash of the evaluation seed (mixed with a
//! fixed tag) and `(i, k)`. The same seed gives the same initial states, whatever the number of
//! threads and whichever subset of tasks is evaluated; a single-task (DAC, BC) actor sees the
//! same initial states as a multitask one for the main task. Training and expert episodes reset
//! with small consecutive seeds (`seed`, `seed + 1`, ...), which the hash does not reproduce
//! except by a 2⁻⁶⁴ coincidence, so evaluation never replays a training episode's start.
//!
//! Results go to a CSV ([`EvalLog`], one row per task and evaluation), a per-task table
//! ([`EvalResult::table`]) and PNG learning curves ([`plot_learning_curves`]).

use lfgp_policy::node::PolicyActor;
use lfgp_sim::robot::PandaModel;
use lfgp_sim::tasks::task_list;
use lfgp_sim::{EnvConfig, PlayEnv, ResetVariant, SimError, Task};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// Environment steps between evaluations in the reference protocol.
pub const DEFAULT_EVAL_INTERVAL_STEPS: u64 = 100_000;
/// Episodes per evaluated task in the reference protocol.
pub const DEFAULT_EPISODES_PER_TASK: u32 = 50;
/// Longest evaluation episode (control steps): a training episode's length.
pub const DEFAULT_EPISODE_STEPS: u32 = lfgp_sim::EPISODE_STEPS;
/// The header line of `eval.csv`.
pub const CSV_HEADER: &str = "env_steps,updates,method,task,success_rate,mean_return,mean_success_step,episodes";
/// The file name [`EvalLog`] users write to by convention.
pub const CSV_FILE: &str = "eval.csv";

/// Mixed into the evaluation seed so evaluation seeds differ from training seeds of the same value.
const EVAL_SEED_TAG: u64 = 0xE7A1_5EED_0000_0009;

/// What can go wrong in an evaluation or with its outputs.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The configuration does not fit the actor or is out of range.
    #[error("bad evaluation configuration: {0}")]
    Config(String),
    /// The simulator could not be set up.
    #[error("simulator: {0}")]
    Simulator(#[from] SimError),
    /// An episode failed: the actor could not act, or the simulator refused its action.
    #[error("{task} evaluation episode {episode} (reset seed {seed}): {message}")]
    Episode {
        /// The evaluated task.
        task: Task,
        /// Episode index within the task (0-based).
        episode: u32,
        /// The episode's reset seed.
        seed: u64,
        /// What happened.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// An evaluation CSV does not have the expected form.
    #[error("{}:{line}: {message}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// Drawing a PNG failed.
    #[error("cannot draw {}: {message}", path.display())]
    Plot {
        /// The picture's path.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> EvalError + '_ {
    move |source| EvalError::Io { path: path.to_path_buf(), source }
}

/// Settings of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalConfig {
    /// The main task: its task list is what the environment judges and what a multitask actor's
    /// heads stand for.
    pub main_task: Task,
    /// Episodes per evaluated task (50).
    pub episodes_per_task: u32,
    /// Episode length limit in control steps (360).
    pub episode_steps: u32,
    /// Seed of the evaluation episodes (see the module docs for the rule).
    pub seed: u64,
    /// Tasks to evaluate, in this order; `None`: every task of the main task's list for a
    /// multitask actor, only the main task for a single-task one.
    pub tasks: Option<Vec<Task>>,
    /// Worker threads, each with its own simulator; the results do not depend on it.
    pub threads: usize,
}

impl EvalConfig {
    /// The reference protocol for `main_task`: 50 episodes per task of up to 360 steps, seed 0,
    /// the default task selection, one thread.
    pub fn new(main_task: Task) -> EvalConfig {
        EvalConfig {
            main_task,
            episodes_per_task: DEFAULT_EPISODES_PER_TASK,
            episode_steps: DEFAULT_EPISODE_STEPS,
            seed: 0,
            tasks: None,
            threads: 1,
        }
    }

    /// The tasks the environment judges: the main task's task list.
    pub fn env_tasks(&self) -> Vec<Task> {
        task_list(self.main_task)
    }

    /// How evaluation episodes reset: green on blue for Unstack-Stack, as in its training.
    pub fn reset_variant(&self) -> ResetVariant {
        if self.main_task == Task::UnstackStack { ResetVariant::UnstackStack } else { ResetVariant::Default }
    }

    /// The simulator configuration of the evaluation episodes.
    pub fn env_config(&self) -> EnvConfig {
        EnvConfig { tasks: self.env_tasks(), episode_steps: self.episode_steps, ..EnvConfig::default() }
    }

    /// Checks the settings against an actor with `heads` policy heads and returns each task to
    /// evaluate with the head that acts for it. A multitask actor has one head per task of the
    /// main task's list; a single-task actor (1 head) can only be evaluated on the main task.
    pub fn plan(&self, heads: usize) -> Result<Vec<PlannedTask>, EvalError> {
        let bad = |m: String| Err(EvalError::Config(m));
        if self.episodes_per_task == 0 {
            return bad("episodes_per_task must be at least 1".into());
        }
        if self.episode_steps == 0 {
            return bad("episode_steps must be at least 1".into());
        }
        if self.threads == 0 {
            return bad("threads must be at least 1".into());
        }
        let env_tasks = self.env_tasks();
        let names = || env_tasks.iter().map(|t| t.name()).collect::<Vec<_>>().join(", ");
        let single = if heads == env_tasks.len() {
            false
        } else if heads == 1 {
            true
        } else {
            return bad(format!(
                "the actor has {heads} policy heads; {}'s task list has {} tasks ({}), and a single-task actor has 1",
                self.main_task,
                env_tasks.len(),
                names()
            ));
        };
        let tasks = match &self.tasks {
            Some(tasks) => tasks.clone(),
            None if single => vec![self.main_task],
            None => env_tasks.clone(),
        };
        if tasks.is_empty() {
            return bad("the task list to evaluate is empty".into());
        }
        let mut planned: Vec<PlannedTask> = Vec::with_capacity(tasks.len());
        for task in tasks {
            if planned.iter().any(|p| p.task == task) {
                return bad(format!("task {task} is listed twice"));
            }
            let Some(env_index) = env_tasks.iter().position(|&t| t == task) else {
                return bad(format!("task {task} is not in {}'s task list ({})", self.main_task, names()));
            };
            if single && task != self.main_task {
                return bad(format!("a single-task actor acts only for the main task {}, not {task}", self.main_task));
            }
            planned.push(PlannedTask { task, env_index, head: if single { 0 } else { env_index } });
        }
        Ok(planned)
    }
}

/// One task of an evaluation plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlannedTask {
    /// The evaluated task.
    pub task: Task,
    /// Its index in the environment's task list (success and reward vectors, seeds).
    pub env_index: usize,
    /// The policy head that acts.
    pub head: usize,
}

/// The reset seed of evaluation episode `episode` of the task at `task_index` in the main task's
/// task list, for evaluation seed `seed` (see the module docs).
pub fn episode_seed(seed: u64, task_index: usize, episode: u32) -> u64 {
    splitmix64(splitmix64(seed ^ EVAL_SEED_TAG) ^ (((task_index as u64) << 32) | u64::from(episode)))
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What happened in one evaluation episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeOutcome {
    /// The reset seed.
    pub seed: u64,
    /// The evaluated task's latched success fired.
    pub success: bool,
    /// Control steps taken: the success step, or the episode length.
    pub steps: u32,
    /// Sum of the task's dense reward over those steps.
    pub dense_return: f64,
}

/// The evaluation of one task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskEval {
    /// The task.
    pub task: Task,
    /// The policy head that acted.
    pub head: usize,
    /// Fraction of episodes with a success.
    pub success_rate: f64,
    /// Mean hand-crafted return per episode.
    pub mean_return: f64,
    /// Mean step of success over the successful episodes; `None` without any.
    pub mean_success_step: Option<f64>,
    /// Every episode, in episode order.
    pub episodes: Vec<EpisodeOutcome>,
}

impl TaskEval {
    fn from_episodes(task: Task, head: usize, episodes: Vec<EpisodeOutcome>) -> TaskEval {
        let n = episodes.len().max(1) as f64;
        let successes: Vec<f64> = episodes.iter().filter(|e| e.success).map(|e| f64::from(e.steps)).collect();
        TaskEval {
            task,
            head,
            success_rate: successes.len() as f64 / n,
            mean_return: episodes.iter().map(|e| e.dense_return).sum::<f64>() / n,
            mean_success_step: (!successes.is_empty()).then(|| successes.iter().sum::<f64>() / successes.len() as f64),
            episodes,
        }
    }
}

/// The result of one evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalResult {
    /// The main task.
    pub main_task: Task,
    /// Episodes per task.
    pub episodes_per_task: u32,
    /// Episode length limit.
    pub episode_steps: u32,
    /// The evaluation seed.
    pub seed: u64,
    /// Per task, in the configured order.
    pub tasks: Vec<TaskEval>,
}

impl EvalResult {
    /// The main task's evaluation, when it was evaluated.
    pub fn main(&self) -> Option<&TaskEval> {
        self.tasks.iter().find(|t| t.task == self.main_task)
    }

    /// Episodes run in all.
    pub fn total_episodes(&self) -> usize {
        self.tasks.iter().map(|t| t.episodes.len()).sum()
    }

    /// One CSV row per task, labelled with the learner's counters and method.
    pub fn rows(&self, env_steps: u64, updates: u64, method: &str) -> Vec<EvalRow> {
        self.tasks
            .iter()
            .map(|t| EvalRow {
                env_steps,
                updates,
                method: method.to_string(),
                task: t.task,
                success_rate: t.success_rate,
                mean_return: t.mean_return,
                mean_success_step: t.mean_success_step,
                episodes: t.episodes.len() as u32,
            })
            .collect()
    }

    /// A per-task table (markdown, readable as plain text); the main task is marked.
    pub fn table(&self) -> String {
        let mut out = String::from("| task | success rate | mean return | mean steps to success | episodes |\n|---|---:|---:|---:|---:|\n");
        for t in &self.tasks {
            let name = if t.task == self.main_task { format!("**{}** (main)", t.task) } else { t.task.to_string() };
            let steps = t.mean_success_step.map_or_else(|| "–".to_string(), |s| format!("{s:.1}"));
            out += &format!("| {name} | {:.3} | {:.2} | {steps} | {} |\n", t.success_rate, t.mean_return, t.episodes.len());
        }
        out
    }
}

/// How far an evaluation has got, passed to the progress callback after every episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalProgress {
    /// Episodes finished so far (in any task).
    pub done: u64,
    /// Episodes in the whole evaluation.
    pub total: u64,
    /// The task of the episode just finished.
    pub task: Task,
    /// Whether it succeeded.
    pub success: bool,
}

/// Runs the evaluation of `actor` under `cfg` (see the module docs), calling `progress` after
/// every episode (from worker threads when `cfg.threads > 1`). The result is the same for any
/// number of threads.
pub fn evaluate(actor: &PolicyActor, cfg: &EvalConfig, progress: &(dyn Fn(EvalProgress) + Sync)) -> Result<EvalResult, EvalError> {
    let plan = cfg.plan(actor.tasks())?;
    let episodes = cfg.episodes_per_task as usize;
    let total = plan.len() * episodes;
    let model = Arc::new(PandaModel::load()?);
    let env_config = cfg.env_config();
    let variant = cfg.reset_variant();
    let next = AtomicUsize::new(0);
    let done = AtomicU64::new(0);
    let failed = AtomicBool::new(false);
    let outcomes: Mutex<Vec<Option<EpisodeOutcome>>> = Mutex::new(vec![None; total]);
    let first_error: Mutex<Option<(usize, EvalError)>> = Mutex::new(None);
    let worker = || {
        let mut env = PlayEnv::with_model(env_config.clone(), Arc::clone(&model), cfg.seed);
        while !failed.load(Ordering::Relaxed) {
            let item = next.fetch_add(1, Ordering::Relaxed);
            if item >= total {
                break;
            }
            let planned = plan[item / episodes];
            let episode = (item % episodes) as u32;
            let seed = episode_seed(cfg.seed, planned.env_index, episode);
            match run_episode(&mut env, actor, planned, variant, cfg.episode_steps, seed) {
                Ok(outcome) => {
                    outcomes.lock().expect("no worker panics holding the lock")[item] = Some(outcome);
                    let done = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress(EvalProgress { done, total: total as u64, task: planned.task, success: outcome.success });
                }
                Err(message) => {
                    failed.store(true, Ordering::Relaxed);
                    let error = EvalError::Episode { task: planned.task, episode, seed, message };
                    let mut slot = first_error.lock().expect("no worker panics holding the lock");
                    // Keep the earliest failing episode, so the error does not depend on timing.
                    if slot.as_ref().is_none_or(|(at, _)| item < *at) {
                        *slot = Some((item, error));
                    }
                }
            }
        }
    };
    let threads = cfg.threads.min(total).max(1);
    if threads == 1 {
        worker();
    } else {
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(worker);
            }
        });
    }
    if let Some((_, error)) = first_error.into_inner().expect("workers finished") {
        return Err(error);
    }
    let mut outcomes = outcomes.into_inner().expect("workers finished").into_iter();
    let tasks = plan
        .iter()
        .map(|p| {
            let episodes: Vec<EpisodeOutcome> = outcomes.by_ref().take(episodes).map(|o| o.expect("every episode ran")).collect();
            TaskEval::from_episodes(p.task, p.head, episodes)
        })
        .collect();
    Ok(EvalResult { main_task: cfg.main_task, episodes_per_task: cfg.episodes_per_task, episode_steps: cfg.episode_steps, seed: cfg.seed, tasks })
}

/// One episode: reset with `seed`, act with `planned.head` until the task's success or `steps`.
fn run_episode(env: &mut PlayEnv, actor: &PolicyActor, planned: PlannedTask, variant: ResetVariant, steps: u32, seed: u64) -> Result<EpisodeOutcome, String> {
    let mut observation = env.reset(seed, variant);
    let mut dense_return = 0.0;
    for _ in 0..steps {
        let action = actor.mean_action(&observation, planned.head).map_err(|e| format!("the actor cannot act: {e:#}"))?;
        let result = env.step(action).map_err(|e| e.to_string())?;
        dense_return += f64::from(result.status.reward[planned.env_index]);
        observation = result.observation;
        if result.status.success[planned.env_index] {
            return Ok(EpisodeOutcome { seed, success: true, steps: result.step, dense_return });
        }
    }
    Ok(EpisodeOutcome { seed, success: false, steps, dense_return })
}

/// One line of `eval.csv`: the evaluation of one task after `env_steps` environment steps.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalRow {
    /// Environment steps of training when the actor was evaluated.
    pub env_steps: u64,
    /// Learner updates at that time.
    pub updates: u64,
    /// `lfgp`, `dac`, `bc`, `multitask_bc`, ... (no commas, quotes or line breaks).
    pub method: String,
    /// The evaluated task.
    pub task: Task,
    /// Fraction of successful episodes.
    pub success_rate: f64,
    /// Mean hand-crafted return.
    pub mean_return: f64,
    /// Mean step of success over the successful episodes (empty in the CSV without any).
    pub mean_success_step: Option<f64>,
    /// Episodes run.
    pub episodes: u32,
}

impl EvalRow {
    /// The row as a CSV line (no line break); floats in Rust's shortest round-trip form.
    pub fn to_csv_line(&self) -> String {
        let step = self.mean_success_step.map(|s| s.to_string()).unwrap_or_default();
        format!("{},{},{},{},{},{},{step},{}", self.env_steps, self.updates, self.method, self.task, self.success_rate, self.mean_return, self.episodes)
    }

    /// Parses a line written by [`EvalRow::to_csv_line`].
    pub fn from_csv_line(line: &str) -> Result<EvalRow, String> {
        let fields: Vec<&str> = line.split(',').collect();
        let [env_steps, updates, method, task, success_rate, mean_return, mean_success_step, episodes] = fields[..] else {
            return Err(format!("{} fields, expected 8 ({CSV_HEADER})", fields.len()));
        };
        let number = |name: &str, text: &str| -> Result<f64, String> {
            let v: f64 = text.trim().parse().map_err(|_| format!("{name} {text:?} is not a number"))?;
            if v.is_finite() { Ok(v) } else { Err(format!("{name} {text:?} is not finite")) }
        };
        let count = |name: &str, text: &str| -> Result<u64, String> { text.trim().parse().map_err(|_| format!("{name} {text:?} is not a whole number")) };
        let success_rate = number("success_rate", success_rate)?;
        if !(0.0..=1.0).contains(&success_rate) {
            return Err(format!("success_rate {success_rate} is outside [0, 1]"));
        }
        let row = EvalRow {
            env_steps: count("env_steps", env_steps)?,
            updates: count("updates", updates)?,
            method: method.trim().to_string(),
            task: Task::from_name(task.trim()).ok_or_else(|| format!("unknown task {task:?}"))?,
            success_rate,
            mean_return: number("mean_return", mean_return)?,
            mean_success_step: if mean_success_step.trim().is_empty() { None } else { Some(number("mean_success_step", mean_success_step)?) },
            episodes: u32::try_from(count("episodes", episodes)?).map_err(|_| format!("episodes {episodes} is too large"))?,
        };
        check_method(&row.method)?;
        Ok(row)
    }
}

fn check_method(method: &str) -> Result<(), String> {
    if method.is_empty() || method.contains([',', '"', '\n', '\r']) {
        Err(format!("method {method:?} must be non-empty, without commas, quotes or line breaks"))
    } else {
        Ok(())
    }
}

/// Parses the text of an evaluation CSV (`path` only names the file in errors). An empty text
/// has no rows; otherwise the first line must be [`CSV_HEADER`].
pub fn parse_csv(text: &str, path: &Path) -> Result<Vec<EvalRow>, EvalError> {
    let csv = |line: usize, message: String| EvalError::Csv { path: path.to_path_buf(), line, message };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    match lines.next() {
        None => return Ok(Vec::new()),
        Some((_, header)) if header.trim() == CSV_HEADER => {}
        Some((line, header)) => return Err(csv(line, format!("header {header:?}, expected {CSV_HEADER:?}"))),
    }
    lines.filter(|(_, l)| !l.trim().is_empty()).map(|(line, l)| EvalRow::from_csv_line(l).map_err(|m| csv(line, m))).collect()
}

/// Reads an evaluation CSV file.
pub fn read_csv(path: &Path) -> Result<Vec<EvalRow>, EvalError> {
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
    parse_csv(&text, path)
}

/// An `eval.csv` that evaluations are appended to: the header once, then one row per task and
/// evaluation. Opening reads back what an earlier run wrote.
#[derive(Debug, Clone)]
pub struct EvalLog {
    path: PathBuf,
    rows: Vec<EvalRow>,
}

impl EvalLog {
    /// Opens `path`, reading its rows if it exists (a missing file is created on the first
    /// [`EvalLog::append`]); a file that is not an evaluation CSV is an error.
    pub fn open(path: &Path) -> Result<EvalLog, EvalError> {
        let rows = if path.exists() { read_csv(path)? } else { Vec::new() };
        Ok(EvalLog { path: path.to_path_buf(), rows })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every row: those read at opening, then those appended.
    pub fn rows(&self) -> &[EvalRow] {
        &self.rows
    }

    /// Appends `rows` to the file (writing the header first into a new or empty file).
    pub fn append(&mut self, rows: &[EvalRow]) -> Result<(), EvalError> {
        for row in rows {
            check_method(&row.method).map_err(EvalError::Config)?;
        }
        let existing = match std::fs::read(&self.path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(source) => return Err(EvalError::Io { path: self.path.clone(), source }),
        };
        let mut text = String::new();
        if existing.iter().all(u8::is_ascii_whitespace) {
            text += CSV_HEADER;
            text.push('\n');
        } else if existing.last() != Some(&b'\n') {
            text.push('\n'); // a file cut off after its last row: do not glue the next one to it
        }
        for row in rows {
            text += &row.to_csv_line();
            text.push('\n');
        }
        let mut file = std::fs::OpenOptions::new().create(true).append(true).open(&self.path).map_err(io_error(&self.path))?;
        if existing.iter().all(u8::is_ascii_whitespace) {
            file.set_len(0).map_err(io_error(&self.path))?;
        }
        file.write_all(text.as_bytes()).and_then(|()| file.flush()).map_err(io_error(&self.path))?;
        self.rows.extend_from_slice(rows);
        Ok(())
    }
}

const FONT: &str = "sans-serif";
// The simulator's embedded DejaVu Sans, so drawing needs no fonts installed on the machine.
const FONT_BYTES: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../sim_node/assets/DejaVuSans.ttf"));
/// Line colours of the task curves (the main task is always drawn in the first).
const COLOURS: [RGBColor; 8] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];
/// Size of the learning-curve picture (pixels).
const CURVES_PX: (u32, u32) = (1100, 650);

fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok { Ok(()) } else { Err("the embedded font could not be loaded".into()) }
}

/// `1.2M`, `300k`, `950` for an axis label.
fn steps_label(steps: f64) -> String {
    if steps >= 1e6 {
        format!("{}M", (steps / 1e5).round() / 10.0)
    } else if steps >= 1e3 {
        format!("{}k", (steps / 1e2).round() / 10.0)
    } else {
        format!("{steps}")
    }
}

/// One curve: a method's success rate on a task over environment steps.
struct Curve {
    label: String,
    main: bool,
    /// (env steps, mean, standard deviation) over the rows at those steps (several seeds).
    points: Vec<(f64, f64, f64)>,
}

fn curves(rows: &[EvalRow], main_task: Option<Task>) -> Vec<Curve> {
    let mut order: Vec<(String, Task)> = Vec::new();
    let mut values: BTreeMap<(usize, u64), Vec<f64>> = BTreeMap::new();
    for row in rows {
        let key = (row.method.clone(), row.task);
        let index = order.iter().position(|k| *k == key).unwrap_or_else(|| {
            order.push(key);
            order.len() - 1
        });
        values.entry((index, row.env_steps)).or_default().push(row.success_rate);
    }
    let methods = {
        let mut m: Vec<&str> = order.iter().map(|(m, _)| m.as_str()).collect();
        m.dedup();
        m.len()
    };
    let mut curves: Vec<Curve> = order
        .iter()
        .enumerate()
        .map(|(index, (method, task))| {
            let main = Some(*task) == main_task;
            let name = if main { format!("{task} (main)") } else { task.to_string() };
            let points = values
                .range((index, 0)..=(index, u64::MAX))
                .map(|(&(_, steps), v)| {
                    let mean = v.iter().sum::<f64>() / v.len() as f64;
                    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
                    (steps as f64, mean, var.sqrt())
                })
                .collect();
            Curve { label: if methods > 1 { format!("{method} {name}") } else { name }, main, points }
        })
        .collect();
    // Main-task curves first: the first colour and the top of the legend.
    curves.sort_by_key(|c| !c.main);
    curves
}

/// Writes learning curves as a PNG: success rate against environment steps, one line per
/// (method, task) of `rows`, the mean over rows at the same steps (several seeds) with a ±1 std
/// band, like the paper's figures. The curves of `main_task` are drawn thick, in red, on top of
/// the others and first in the legend.
pub fn plot_learning_curves(rows: &[EvalRow], main_task: Option<Task>, path: &Path) -> Result<(), EvalError> {
    let plot_error = |message: String| EvalError::Plot { path: path.to_path_buf(), message };
    if rows.is_empty() {
        return Err(plot_error("no evaluation rows to plot".into()));
    }
    register_font().map_err(plot_error)?;
    let curves = curves(rows, main_task);
    let max_steps = rows.iter().map(|r| r.env_steps).max().unwrap_or(0).max(1) as f64;
    let methods: Vec<&str> = {
        let mut m: Vec<&str> = rows.iter().map(|r| r.method.as_str()).collect();
        m.sort_unstable();
        m.dedup();
        m
    };
    let title = match main_task {
        Some(task) => format!("{} · main task {task} · success rate per task", methods.join(", ")),
        None => format!("{} · success rate per task", methods.join(", ")),
    };
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, CURVES_PX).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 22))
            .margin(18)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..max_steps * 1.03, 0.0..1.02)?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc("success rate")
            .x_label_formatter(&|x| steps_label(*x))
            .y_label_formatter(&|y| format!("{y:.1}"))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (i, curve) in curves.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let width = if curve.main { 4 } else { 2 };
            if curve.points.iter().any(|p| p.2 > 0.0) {
                let upper = curve.points.iter().map(|&(x, m, s)| (x, (m + s).min(1.0)));
                let lower = curve.points.iter().rev().map(|&(x, m, s)| (x, (m - s).max(0.0)));
                chart.draw_series(std::iter::once(Polygon::new(upper.chain(lower).collect::<Vec<_>>(), colour.mix(0.15).filled())))?;
            }
            let style = colour.stroke_width(width);
            chart
                .draw_series(LineSeries::new(curve.points.iter().map(|&(x, m, _)| (x, m)), style))?
                .label(curve.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            chart.draw_series(curve.points.iter().map(|&(x, m, _)| Circle::new((x, m), width + 1, colour.filled())))?;
        }
        // The main task's curves again, on top of the others (the legend keeps them first).
        for (i, curve) in curves.iter().enumerate().filter(|(_, c)| c.main) {
            let colour = COLOURS[i % COLOURS.len()];
            chart.draw_series(LineSeries::new(curve.points.iter().map(|&(x, m, _)| (x, m)), colour.stroke_width(4)))?;
            chart.draw_series(curve.points.iter().map(|&(x, m, _)| Circle::new((x, m), 5, colour.filled())))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| plot_error(e.to_string()))
}

/// Writes one evaluation as a PNG bar chart: the success rate of every task, the main task
/// highlighted, the rate written over each bar.
pub fn plot_evaluation_bars(result: &EvalResult, title: &str, path: &Path) -> Result<(), EvalError> {
    let plot_error = |message: String| EvalError::Plot { path: path.to_path_buf(), message };
    if result.tasks.is_empty() {
        return Err(plot_error("the evaluation has no tasks".into()));
    }
    register_font().map_err(plot_error)?;
    let n = result.tasks.len();
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (150 * n as u32 + 220, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        // Bar i spans [i + 0.1, i + 0.9]; task names are drawn below the zero line, inside the
        // plot, so any number of bars (one included) gets exactly one label each.
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 20))
            .margin(18)
            .x_label_area_size(10)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..n as f64, -0.09..1.1)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_x_axis()
            .y_desc("success rate")
            .y_label_formatter(&|y| if *y < -1e-9 { String::new() } else { format!("{y:.1}") })
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        chart.draw_series(std::iter::once(PathElement::new(vec![(0.0, 0.0), (n as f64, 0.0)], BLACK.stroke_width(1))))?;
        let centred = |size: u32| TextStyle::from((FONT, size)).pos(Pos::new(HPos::Center, VPos::Center));
        for (i, t) in result.tasks.iter().enumerate() {
            let x = i as f64;
            let colour = if t.task == result.main_task { COLOURS[0] } else { COLOURS[1] };
            chart.draw_series(std::iter::once(Rectangle::new([(x + 0.1, 0.0), (x + 0.9, t.success_rate)], colour.mix(0.8).filled())))?;
            chart.draw_series(std::iter::once(Text::new(format!("{:.2}", t.success_rate), (x + 0.5, t.success_rate + 0.04), centred(15))))?;
            chart.draw_series(std::iter::once(Text::new(t.task.to_string(), (x + 0.5, -0.045), centred(15))))?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| plot_error(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor};
    use std::collections::HashMap;

    /// A tiny multitask actor (trunk 60→4→4, one head per task) whose every head outputs the
    /// constant mean `action` (all weights zero, the head's last bias carries the action).
    fn constant_actor(heads: usize, action: [f32; 4]) -> PolicyActor {
        let zeros = |shape: (usize, usize)| Tensor::zeros(shape, candle_core::DType::F32, &Device::Cpu).unwrap();
        let vec = |v: Vec<f32>| Tensor::from_vec(v.clone(), v.len(), &Device::Cpu).unwrap();
        let mut t: HashMap<String, Tensor> = HashMap::new();
        t.insert("trunk.0.weight".into(), zeros((4, 60)));
        t.insert("trunk.0.bias".into(), vec(vec![0.0; 4]));
        t.insert("trunk.1.weight".into(), zeros((4, 4)));
        t.insert("trunk.1.bias".into(), vec(vec![0.0; 4]));
        // atanh, so that tanh(mean) is the action.
        let mean: Vec<f32> = action.iter().map(|a| a.clamp(-0.999, 0.999).atanh()).chain([0.0; 4]).collect();
        for i in 0..heads {
            t.insert(format!("policy.{i}.0.weight"), zeros((4, 4)));
            t.insert(format!("policy.{i}.0.bias"), vec(vec![0.0; 4]));
            t.insert(format!("policy.{i}.1.weight"), zeros((8, 4)));
            t.insert(format!("policy.{i}.1.bias"), vec(mean.clone()));
        }
        PolicyActor::from_tensors(&t, heads).unwrap()
    }

    fn small(main_task: Task, tasks: Option<Vec<Task>>, episodes: u32, steps: u32) -> EvalConfig {
        EvalConfig { episodes_per_task: episodes, episode_steps: steps, tasks, seed: 11, ..EvalConfig::new(main_task) }
    }

    fn quiet(_: EvalProgress) {}

    #[test]
    fn same_seed_same_result_for_any_thread_count() {
        let actor = PolicyActor::random(6, 8, 5).unwrap();
        let cfg = small(Task::Stack, Some(vec![Task::Reach, Task::Lift]), 3, 25);
        let one = evaluate(&actor, &cfg, &quiet).unwrap();
        let two = evaluate(&actor, &EvalConfig { threads: 2, ..cfg.clone() }, &quiet).unwrap();
        assert_eq!(one, two);
        let again = evaluate(&actor, &cfg, &quiet).unwrap();
        assert_eq!(one, again);
        assert_eq!(one.total_episodes(), 6);
        assert_eq!(one.tasks.iter().map(|t| (t.task, t.head)).collect::<Vec<_>>(), [(Task::Reach, 4), (Task::Lift, 3)]);
        // Other seed, other initial states: the dense returns differ.
        let other = evaluate(&actor, &EvalConfig { seed: 12, ..cfg }, &quiet).unwrap();
        assert_ne!(one.tasks[0].mean_return, other.tasks[0].mean_return);
        assert!(one.tasks.iter().all(|t| t.mean_return.is_finite() && t.mean_return != 0.0), "{one:?}");
    }

    #[test]
    fn episodes_end_at_the_first_success() {
        // Down and open: the gripper comes to rest near a block, so open_gripper succeeds after
        // its 12 hold steps; a closing actor never does and runs every episode to the limit.
        let opening = constant_actor(6, [0.0, 0.0, -1.0, -1.0]);
        let cfg = small(Task::Stack, Some(vec![Task::OpenGripper]), 4, 80);
        let counted = AtomicU64::new(0);
        let result = evaluate(&opening, &cfg, &|p: EvalProgress| {
            counted.fetch_add(1, Ordering::Relaxed);
            assert!(p.done <= p.total && p.total == 4 && p.task == Task::OpenGripper);
        })
        .unwrap();
        assert_eq!(counted.load(Ordering::Relaxed), 4);
        let open = &result.tasks[0];
        assert!(open.success_rate >= 0.5, "{open:?}");
        for e in &open.episodes {
            assert!(if e.success { (12..80).contains(&e.steps) } else { e.steps == 80 }, "{e:?}");
        }
        let successes: Vec<f64> = open.episodes.iter().filter(|e| e.success).map(|e| f64::from(e.steps)).collect();
        assert_eq!(open.mean_success_step, Some(successes.iter().sum::<f64>() / successes.len() as f64));
        let closing = constant_actor(6, [0.0, 0.0, -1.0, 1.0]);
        let closed = evaluate(&closing, &cfg, &quiet).unwrap();
        assert_eq!(closed.tasks[0].success_rate, 0.0);
        assert_eq!(closed.tasks[0].mean_success_step, None);
        assert!(closed.tasks[0].episodes.iter().all(|e| !e.success && e.steps == 80));
        // The same reset seeds in both evaluations.
        let seeds = |r: &EvalResult| r.tasks[0].episodes.iter().map(|e| e.seed).collect::<Vec<_>>();
        assert_eq!(seeds(&result), seeds(&closed));
    }

    #[test]
    fn single_task_actor_is_evaluated_on_the_main_task() {
        // The DAC policy network's layout: one MLP 60→4→4→8 under the learner's names.
        let mut actor_tensors = HashMap::new();
        for (layer, (o, i)) in [(4, 60), (4, 4), (8, 4)].into_iter().enumerate() {
            let (weight, bias) = (Tensor::full(0.01f32, (o, i), &Device::Cpu).unwrap(), Tensor::full(0.0f32, o, &Device::Cpu).unwrap());
            actor_tensors.insert(format!("net/policy.{layer}.weight"), weight);
            actor_tensors.insert(format!("net/policy.{layer}.bias"), bias);
        }
        let actor = PolicyActor::from_tensors(&actor_tensors, 1).unwrap();
        let cfg = small(Task::Bring, None, 2, 10);
        let result = evaluate(&actor, &cfg, &quiet).unwrap();
        assert_eq!(result.tasks.len(), 1);
        assert_eq!((result.tasks[0].task, result.tasks[0].head), (Task::Bring, 0));
        assert_eq!(result.main().map(|t| t.task), Some(Task::Bring));
        // The main task's episodes start where a multitask actor's do.
        let multi = evaluate(&PolicyActor::random(6, 8, 0).unwrap(), &small(Task::Bring, Some(vec![Task::Bring]), 2, 10), &quiet).unwrap();
        let seeds = |r: &EvalResult| r.tasks[0].episodes.iter().map(|e| e.seed).collect::<Vec<_>>();
        assert_eq!(seeds(&result), seeds(&multi));
    }

    #[test]
    fn bad_configurations_are_refused() {
        let actor = PolicyActor::random(6, 8, 0).unwrap();
        let msg = |cfg: EvalConfig, actor: &PolicyActor| evaluate(actor, &cfg, &quiet).unwrap_err().to_string();
        assert!(msg(EvalConfig { episodes_per_task: 0, ..EvalConfig::new(Task::Stack) }, &actor).contains("episodes_per_task"));
        assert!(msg(EvalConfig { episode_steps: 0, ..EvalConfig::new(Task::Stack) }, &actor).contains("episode_steps"));
        assert!(msg(EvalConfig { threads: 0, ..EvalConfig::new(Task::Stack) }, &actor).contains("threads"));
        assert!(msg(EvalConfig::new(Task::Insert), &actor).contains("7 tasks"));
        assert!(msg(EvalConfig { tasks: Some(vec![Task::Insert]), ..EvalConfig::new(Task::Stack) }, &actor).contains("not in stack's task list"));
        assert!(msg(EvalConfig { tasks: Some(vec![Task::Lift, Task::Lift]), ..EvalConfig::new(Task::Stack) }, &actor).contains("twice"));
        assert!(msg(EvalConfig { tasks: Some(vec![]), ..EvalConfig::new(Task::Stack) }, &actor).contains("empty"));
        let single = PolicyActor::random(1, 8, 0).unwrap();
        assert!(msg(EvalConfig { tasks: Some(vec![Task::Lift]), ..EvalConfig::new(Task::Stack) }, &single).contains("only for the main task"));
        assert_eq!(EvalConfig::new(Task::UnstackStack).reset_variant(), ResetVariant::UnstackStack);
        assert_eq!(EvalConfig::new(Task::Stack).reset_variant(), ResetVariant::Default);
    }

    #[test]
    fn episode_seeds_are_distinct_and_stable() {
        let mut seeds: Vec<u64> = (0..7).flat_map(|task| (0..50).map(move |k| episode_seed(0, task, k))).collect();
        assert!(seeds.iter().all(|&s| s > 1 << 20), "never a small training-style seed");
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), 350);
        assert_ne!(episode_seed(0, 2, 0), episode_seed(1, 2, 0));
        assert_eq!(episode_seed(3, 2, 7), episode_seed(3, 2, 7));
    }

    fn sample_rows() -> Vec<EvalRow> {
        let result = EvalResult {
            main_task: Task::Stack,
            episodes_per_task: 50,
            episode_steps: 360,
            seed: 0,
            tasks: vec![
                TaskEval { task: Task::Stack, head: 2, success_rate: 0.34, mean_return: 123.456789, mean_success_step: Some(201.5), episodes: vec![] },
                TaskEval { task: Task::Reach, head: 4, success_rate: 0.0, mean_return: -0.1, mean_success_step: None, episodes: vec![] },
            ],
        };
        let mut rows = result.rows(100_000, 90_000, "lfgp");
        rows.extend(result.rows(200_000, 190_000, "lfgp").into_iter().map(|r| EvalRow { success_rate: 0.5, ..r }));
        rows
    }

    #[test]
    fn csv_round_trips_and_appends() {
        let dir = std::env::temp_dir().join(format!("lfgp-eval-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(CSV_FILE);
        let _ = std::fs::remove_file(&path);
        let rows = sample_rows();
        let mut log = EvalLog::open(&path).unwrap();
        assert!(log.rows().is_empty());
        log.append(&rows[..2]).unwrap();
        let mut reopened = EvalLog::open(&path).unwrap();
        assert_eq!(reopened.rows(), &rows[..2]);
        reopened.append(&rows[2..]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.matches(CSV_HEADER).count(), 1, "{text}");
        assert_eq!(text.lines().count(), 5);
        assert!(text.contains("\n100000,90000,lfgp,reach,0,-0.1,,0\n"), "{text}");
        assert_eq!(read_csv(&path).unwrap(), rows);
        assert_eq!(EvalLog::open(&path).unwrap().rows(), rows.as_slice());
        // A file cut after its last row still takes new rows on their own lines.
        std::fs::write(&path, text.trim_end()).unwrap();
        EvalLog::open(&path).unwrap().append(&rows[..1]).unwrap();
        assert_eq!(read_csv(&path).unwrap().len(), 5);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn malformed_csv_is_refused_with_its_line() {
        let path = Path::new("eval.csv");
        let good = format!("{CSV_HEADER}\n{}\n", sample_rows()[0].to_csv_line());
        assert_eq!(parse_csv(&good, path).unwrap().len(), 1);
        assert!(parse_csv("", path).unwrap().is_empty());
        let err = |text: &str| parse_csv(text, path).unwrap_err().to_string();
        assert!(err("step,task\n").contains("eval.csv:1: header"), "{}", err("step,task\n"));
        assert!(err(&format!("{good}1,2,lfgp,stack\n")).contains("eval.csv:3: 4 fields"));
        assert!(err(&format!("{good}1,2,lfgp,flip,0.5,1,,50\n")).contains("unknown task"));
        assert!(err(&format!("{good}1,2,lfgp,stack,1.5,1,,50\n")).contains("outside [0, 1]"));
        assert!(err(&format!("{good}x,2,lfgp,stack,0.5,1,,50\n")).contains("env_steps"));
        assert!(err(&format!("{good}1,2,lfgp,stack,0.5,NaN,,50\n")).contains("not finite"));
        let mut log = EvalLog { path: std::env::temp_dir().join("never-written.csv"), rows: vec![] };
        let bad = EvalRow { method: "a,b".into(), ..sample_rows()[0].clone() };
        assert!(log.append(&[bad]).unwrap_err().to_string().contains("commas"));
    }

    #[test]
    fn table_lists_every_task_and_marks_the_main_one() {
        let actor = constant_actor(6, [0.0, 0.0, -1.0, -1.0]);
        let result = evaluate(&actor, &small(Task::Stack, Some(vec![Task::Stack, Task::OpenGripper]), 1, 30), &quiet).unwrap();
        let table = result.table();
        assert_eq!(table.lines().count(), 4, "{table}");
        assert!(table.contains("| **stack** (main) | 0.000 |"), "{table}");
        assert!(table.lines().nth(3).unwrap().starts_with("| open_gripper |"), "{table}");
    }

    fn assert_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.len() > 1000, "{} bytes", bytes.len());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }

    #[test]
    fn learning_curves_and_bars_are_drawn() {
        let dir = std::env::temp_dir().join(format!("lfgp-eval-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut rows = sample_rows();
        // A second seed at 200k: the curve gets a band.
        rows.push(EvalRow { success_rate: 0.7, ..rows[2].clone() });
        let path = dir.join("curves.png");
        plot_learning_curves(&rows, Some(Task::Stack), &path).unwrap();
        assert_png(&path);
        let one_point = dir.join("one.png");
        plot_learning_curves(&rows[..1], None, &one_point).unwrap();
        assert_png(&one_point);
        assert!(plot_learning_curves(&[], None, &dir.join("none.png")).unwrap_err().to_string().contains("no evaluation rows"));
        let c = curves(&rows, Some(Task::Stack));
        assert_eq!(c[0].label, "stack (main)");
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].points.len(), 2);
        assert_eq!(c[0].points[0], (100_000.0, 0.34, 0.0));
        let (x, mean, std) = c[0].points[1];
        assert!(x == 200_000.0 && (mean - 0.6).abs() < 1e-12 && (std - 0.1).abs() < 1e-12, "{:?}", c[0].points);
        let result = EvalResult {
            main_task: Task::Stack,
            episodes_per_task: 1,
            episode_steps: 1,
            seed: 0,
            tasks: vec![TaskEval { task: Task::Stack, head: 2, success_rate: 0.4, mean_return: 1.0, mean_success_step: None, episodes: vec![] }],
        };
        let bars = dir.join("bars.png");
        plot_evaluation_bars(&result, "lfgp at 100k steps", &bars).unwrap();
        assert_png(&bars);
        assert_eq!(steps_label(1_200_000.0), "1.2M");
        assert_eq!(steps_label(300_000.0), "300k");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
