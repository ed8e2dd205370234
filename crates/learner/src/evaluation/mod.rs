//! Evaluation of an actor under the original code's protocol (`rl_sandbox/learning_utils.py::
//! evaluate_policy`), in the in-process simulator, without ROS:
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
//! Results go to a CSV ([`EvalLog`], one row per task and evaluation) and a per-task table
//! ([`EvalResult::table`]); `lfgp-report` draws them as PNG learning curves.
//!
//! - this file: the protocol's settings and results ([`EvalConfig`], [`EvalResult`], [`episode_seed`]);
//! - [`runner`]: running the episodes on worker threads ([`evaluate`]);
//! - [`log`]: the evaluation CSV ([`EvalRow`], [`EvalLog`]).

mod log;
mod runner;

pub use log::{EvalLog, EvalRow, parse_csv, read_csv};
pub use runner::{EvalProgress, evaluate};

use lfgp_core::tasks::task_list;
use lfgp_sim::{EnvConfig, ResetVariant, SimError, Task};
use std::path::{Path, PathBuf};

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
    /// Run every episode to [`episode_steps`](Self::episode_steps) instead of ending it at the
    /// evaluated task's success, to see which other tasks' successes the acting head brings
    /// about ([`EvalResult::cross_table`]). The evaluated task's success, step of success and
    /// return (summed up to the success) are the same either way.
    pub full_episodes: bool,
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
            full_episodes: false,
        }
    }

    /// The tasks the environment judges: the main task's task list.
    pub fn env_tasks(&self) -> Vec<Task> {
        task_list(self.main_task)
    }

    /// How evaluation episodes reset: green on blue for Unstack-Stack, as in its training.
    pub fn reset_variant(&self) -> ResetVariant {
        ResetVariant::of_main_task(self.main_task)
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

/// The evaluation seed of a run's evaluation number `index` (0 for its first), from the run's
/// evaluation seed `base`: every evaluation of a run starts from new states, as the original's
/// evaluation environment drew them (one environment stepping on through the run's
/// evaluations), and the same run evaluates the same states again when it is repeated or
/// resumed. Index 0 is `base` itself.
pub fn evaluation_seed(base: u64, index: u64) -> u64 {
    base.wrapping_add(index.wrapping_mul(0x9e37_79b9_7f4a_7c15))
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
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeOutcome {
    /// The reset seed.
    pub seed: u64,
    /// The evaluated task's latched success fired.
    pub success: bool,
    /// Control steps taken: the success step, or the episode length.
    pub steps: u32,
    /// Sum of the task's dense reward over those steps.
    pub dense_return: f64,
    /// Per task of the environment's task list (the main task's), whether its success had
    /// latched when the episode ended (at the evaluated task's success, or at the last step with
    /// [`EvalConfig::full_episodes`]).
    pub latched: Vec<bool>,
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
    /// Per task of the environment's task list, the fraction of these episodes in which that
    /// task's success had latched when the episode ended.
    pub latched_rates: Vec<f64>,
    /// Every episode, in episode order.
    pub episodes: Vec<EpisodeOutcome>,
}

impl TaskEval {
    fn from_episodes(task: Task, head: usize, episodes: Vec<EpisodeOutcome>) -> TaskEval {
        let n = episodes.len().max(1) as f64;
        let successes: Vec<f64> = episodes.iter().filter(|e| e.success).map(|e| f64::from(e.steps)).collect();
        let env_tasks = episodes.first().map_or(0, |e| e.latched.len());
        let latched_rates = (0..env_tasks).map(|i| episodes.iter().filter(|e| e.latched[i]).count() as f64 / n).collect();
        TaskEval {
            task,
            head,
            success_rate: successes.len() as f64 / n,
            mean_return: episodes.iter().map(|e| e.dense_return).sum::<f64>() / n,
            mean_success_step: (!successes.is_empty()).then(|| successes.iter().sum::<f64>() / successes.len() as f64),
            latched_rates,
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

    /// What each acting head brings about (markdown): a row per evaluated task, a column per
    /// task of the environment's list, each cell the fraction of that head's episodes in which
    /// the column's success had latched by the episode's end. Read with
    /// [`EvalConfig::full_episodes`]: otherwise an episode ends at its own task's success, and a
    /// later success of another task is never seen.
    pub fn cross_table(&self) -> String {
        let env_tasks = task_list(self.main_task);
        let mut out = String::from("| acting head |");
        for t in &env_tasks {
            out += &format!(" {t} |");
        }
        out += "\n|---|";
        out += &"---:|".repeat(env_tasks.len());
        out += "\n";
        for t in &self.tasks {
            out += &format!("| {} |", t.task);
            for (i, rate) in t.latched_rates.iter().enumerate() {
                // The head's own task in bold: its success rate, the diagonal.
                out += &if env_tasks[i] == t.task { format!(" **{rate:.2}** |") } else { format!(" {rate:.2} |") };
            }
            out += "\n";
        }
        out
    }
}
