//! Intention schedulers: which task's policy acts for the next [`PERIOD`] steps.
//!
//! An episode of [`EPISODE_STEPS`] steps has [`DECISIONS_PER_EPISODE`] decisions, one every
//! [`PERIOD`] steps (steps 0, 45, …, 315). Every scheduler of the reference is here:
//!
//! | name (`--scheduler`, params) | type | what it does |
//! |---|---|---|
//! | `wrs` | [`WeightedRandom`] | i.i.d. choices, main task 0.5, every other task 0.5/(T−1) |
//! | `wrs_hc` | [`WeightedRandomHandcrafted`] | at the first decision, with probability 0.5 one of the handcrafted lists is followed for the whole episode; otherwise `wrs` |
//! | `learned` | [`Learned`] | Q-table over choice histories, Boltzmann choice, Monte-Carlo update from the main discriminator |
//! | `conditional` | [`ConditionalWeighted`] | first task from reset probabilities, later ones conditioned on the previous task |
//! | `fixed` | [`Fixed`] | the main task only (the "no scheduler" ablation and single-task learners) |
//! | `recycle` | [`Recycle`] | evaluation: one task per episode, in blocks of N episodes per task |
//!
//! All randomness comes from the caller's RNG, so a seeded `ChaCha8Rng` reproduces a run; the
//! schedulers' own state (episode counters, Q-table, temperature) is serde-serialisable
//! ([`AnyScheduler`] to JSON) so the learner checkpoints it and resumes exactly.
//!
//! Task indices are positions in the main task's task list
//! ([`lfgp_core::tasks::task_list`]; index 2 is always the main task).

mod conditional;
mod fixed;
mod learned;
mod weighted;

pub use conditional::{ConditionalTable, ConditionalWeighted, conditional_tables};
pub use fixed::{Fixed, Recycle};
pub use learned::{HISTORY_KEY_LEN, HistoryKey, Learned, LearnedParams};
pub use weighted::{WeightedRandom, WeightedRandomHandcrafted, handcrafted_lists};

use lfgp_core::tasks::{Task, task_list};
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Steps between two decisions (the intention period ξ), as an index type.
pub const PERIOD: usize = lfgp_core::SCHEDULER_PERIOD as usize;
/// Steps in a training episode, as an index type.
pub const EPISODE_STEPS: usize = lfgp_core::EPISODE_STEPS as usize;
/// Decisions in a training episode: ⌈360 / 45⌉.
pub const DECISIONS_PER_EPISODE: usize = lfgp_core::episode::DECISIONS_PER_EPISODE as usize;
/// Index of the main task in every task list.
pub const MAIN_TASK_INDEX: usize = 2;

/// Whether a scheduler decision is due at `step` (0-based step within the episode).
pub fn is_decision_step(step: usize) -> bool {
    step.is_multiple_of(PERIOD)
}

/// One scheduler decision.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The chosen task (index into the scheduler's task list).
    pub index: usize,
    /// The distribution the choice was drawn from, given the scheduler's state before the
    /// decision (one-hot for deterministic choices); sums to 1, one entry per task.
    pub probabilities: Vec<f64>,
}

/// What can go wrong building or driving a scheduler.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SchedulerError {
    /// A scheduler name that is none of [`SchedulerKind::NAMES`].
    #[error("unknown scheduler {0:?}; expected one of: wrs, wrs_hc, learned, conditional, fixed, recycle")]
    UnknownKind(String),
    /// The scheduler has no handcrafted lists or conditional table for this task.
    #[error("the {kind} scheduler has no tables for main task {main}; it supports {supported}")]
    UnsupportedMainTask {
        /// Scheduler name.
        kind: &'static str,
        /// The main task asked for.
        main: String,
        /// The main tasks it has tables for, in words.
        supported: &'static str,
    },
    /// More decisions in one episode than the scheduler's history or lists hold.
    #[error("decision {decision} in one episode: at most {max} per episode (call begin_episode first)")]
    TooManyDecisions {
        /// 0-based number of the refused decision.
        decision: usize,
        /// Decisions allowed per episode.
        max: usize,
    },
    /// The episode's rewards do not reach the step of one of its decisions.
    #[error("the learned scheduler made {decisions} decisions but got rewards for only {steps} steps")]
    MissingRewards {
        /// Decisions made in the episode.
        decisions: usize,
        /// Rewards given.
        steps: usize,
    },
    /// A parameter outside its domain.
    #[error("invalid scheduler parameter: {0}")]
    InvalidParameter(String),
}

/// The scheduler names accepted in params and on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SchedulerKind {
    /// `wrs`: weighted random.
    WeightedRandom,
    /// `wrs_hc`: weighted random plus the handcrafted lists (the LfGP default).
    WeightedRandomHandcrafted,
    /// `learned`: the Q-table scheduler.
    Learned,
    /// `conditional`: the conditional weighted scheduler.
    Conditional,
    /// `fixed`: main task only.
    Fixed,
    /// `recycle`: evaluation, one task per episode in blocks.
    Recycle,
}

impl SchedulerKind {
    /// Every kind, in the order of [`SchedulerKind::NAMES`].
    pub const ALL: [SchedulerKind; 6] = [
        SchedulerKind::WeightedRandom,
        SchedulerKind::WeightedRandomHandcrafted,
        SchedulerKind::Learned,
        SchedulerKind::Conditional,
        SchedulerKind::Fixed,
        SchedulerKind::Recycle,
    ];
    /// The accepted names.
    pub const NAMES: [&'static str; 6] = ["wrs", "wrs_hc", "learned", "conditional", "fixed", "recycle"];

    /// The name used in params and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SchedulerKind::WeightedRandom => "wrs",
            SchedulerKind::WeightedRandomHandcrafted => "wrs_hc",
            SchedulerKind::Learned => "learned",
            SchedulerKind::Conditional => "conditional",
            SchedulerKind::Fixed => "fixed",
            SchedulerKind::Recycle => "recycle",
        }
    }
}

impl fmt::Display for SchedulerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SchedulerKind {
    type Err = SchedulerError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SchedulerKind::ALL.into_iter().find(|kind| kind.name() == s).ok_or_else(|| SchedulerError::UnknownKind(s.to_string()))
    }
}

/// An intention scheduler. Drive it as: [`begin_episode`](Scheduler::begin_episode), then
/// [`choose`](Scheduler::choose) at every decision step ([`is_decision_step`]), then
/// [`end_episode`](Scheduler::end_episode) with the episode's main-task rewards.
pub trait Scheduler {
    /// The tasks the indices refer to.
    fn tasks(&self) -> &[Task];
    /// Starts an episode: forgets the previous episode's choices.
    fn begin_episode(&mut self);
    /// The next decision of the current episode, drawn with `rng`.
    fn choose(&mut self, rng: &mut dyn RngCore) -> Result<Decision, SchedulerError>;
    /// Ends the episode. `main_task_rewards[t]` is the main task's reward (the main
    /// discriminator's logit) of step t's (s, a); only the learned scheduler uses them and the
    /// others accept any slice, empty included.
    fn end_episode(&mut self, main_task_rewards: &[f32]) -> Result<(), SchedulerError>;
    /// The tasks chosen so far in the current episode, in order.
    fn history(&self) -> &[usize];
}

/// Any of the schedulers, serde-tagged by kind (the learner's checkpoint form).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum AnyScheduler {
    /// `wrs`.
    Wrs(WeightedRandom),
    /// `wrs_hc`.
    WrsHc(WeightedRandomHandcrafted),
    /// `learned`.
    Learned(Learned),
    /// `conditional`.
    Conditional(ConditionalWeighted),
    /// `fixed`.
    Fixed(Fixed),
    /// `recycle`.
    Recycle(Recycle),
}

/// Episodes per task of the evaluation [`Recycle`] scheduler in the reference protocol.
pub const RECYCLE_BLOCK_EPISODES: usize = 50;

/// The scheduler inside an [`AnyScheduler`] (or a reference to it), whichever kind it is: the
/// one list of variants for [`AnyScheduler::inner`] and [`AnyScheduler::inner_mut`].
macro_rules! each_scheduler {
    ($any:expr) => {
        match $any {
            AnyScheduler::Wrs(s) => s,
            AnyScheduler::WrsHc(s) => s,
            AnyScheduler::Learned(s) => s,
            AnyScheduler::Conditional(s) => s,
            AnyScheduler::Fixed(s) => s,
            AnyScheduler::Recycle(s) => s,
        }
    };
}

impl AnyScheduler {
    /// The scheduler `kind` for `main`, with the reference settings: the task list of
    /// [`task_list`] (the Unstack-Stack expert's seven tasks for `conditional` with main
    /// `unstack_stack`, as its table has seven entries), recycle blocks of
    /// [`RECYCLE_BLOCK_EPISODES`], learned parameters [`LearnedParams::default`].
    pub fn new(kind: SchedulerKind, main: Task) -> Result<AnyScheduler, SchedulerError> {
        let tasks = task_list(main);
        Ok(match kind {
            SchedulerKind::WeightedRandom => AnyScheduler::Wrs(WeightedRandom::new(tasks)?),
            SchedulerKind::WeightedRandomHandcrafted => AnyScheduler::WrsHc(WeightedRandomHandcrafted::new(main)?),
            SchedulerKind::Learned => AnyScheduler::Learned(Learned::new(tasks, LearnedParams::default())?),
            SchedulerKind::Conditional => AnyScheduler::Conditional(ConditionalWeighted::new(main)?),
            SchedulerKind::Fixed => AnyScheduler::Fixed(Fixed::new(tasks)),
            SchedulerKind::Recycle => AnyScheduler::Recycle(Recycle::new(tasks, RECYCLE_BLOCK_EPISODES)?),
        })
    }

    /// Which kind this is.
    pub fn kind(&self) -> SchedulerKind {
        match self {
            AnyScheduler::Wrs(_) => SchedulerKind::WeightedRandom,
            AnyScheduler::WrsHc(_) => SchedulerKind::WeightedRandomHandcrafted,
            AnyScheduler::Learned(_) => SchedulerKind::Learned,
            AnyScheduler::Conditional(_) => SchedulerKind::Conditional,
            AnyScheduler::Fixed(_) => SchedulerKind::Fixed,
            AnyScheduler::Recycle(_) => SchedulerKind::Recycle,
        }
    }

    /// The state as JSON (for checkpoints); floats round-trip exactly.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("scheduler state is plain data")
    }

    /// A scheduler from [`AnyScheduler::to_json`]'s output; state that could not have come
    /// from a scheduler (a chosen task outside the task list, more than eight choices) is an
    /// error.
    pub fn from_json(json: &str) -> Result<AnyScheduler, serde_json::Error> {
        use serde::de::Error;
        let scheduler: AnyScheduler = serde_json::from_str(json)?;
        let n = scheduler.tasks().len();
        let history = scheduler.history();
        if n == 0 || history.len() > DECISIONS_PER_EPISODE || history.iter().any(|&i| i >= n) {
            return Err(serde_json::Error::custom(format!("scheduler history {history:?} does not fit {n} tasks")));
        }
        if let AnyScheduler::Recycle(recycle) = &scheduler
            && recycle.block() == 0
        {
            return Err(serde_json::Error::custom("recycle scheduler state has a block of 0 episodes"));
        }
        Ok(scheduler)
    }

    fn inner(&self) -> &dyn Scheduler {
        each_scheduler!(self)
    }

    fn inner_mut(&mut self) -> &mut dyn Scheduler {
        each_scheduler!(self)
    }
}

impl Scheduler for AnyScheduler {
    fn tasks(&self) -> &[Task] {
        self.inner().tasks()
    }
    fn begin_episode(&mut self) {
        self.inner_mut().begin_episode()
    }
    fn choose(&mut self, rng: &mut dyn RngCore) -> Result<Decision, SchedulerError> {
        self.inner_mut().choose(rng)
    }
    fn end_episode(&mut self, main_task_rewards: &[f32]) -> Result<(), SchedulerError> {
        self.inner_mut().end_episode(main_task_rewards)
    }
    fn history(&self) -> &[usize] {
        self.inner().history()
    }
}

/// Serde for `Vec<Task>` by snake_case names (tasks have no serde of their own).
mod task_names {
    use lfgp_core::tasks::Task;
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(tasks: &[Task], s: S) -> Result<S::Ok, S::Error> {
        tasks.iter().map(|t| t.name()).collect::<Vec<_>>().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Task>, D::Error> {
        Vec::<String>::deserialize(d)?
            .iter()
            .map(|name| Task::from_name(name).ok_or_else(|| D::Error::custom(format!("unknown task {name:?}"))))
            .collect()
    }
}

/// Draws an index from `probabilities` (non-negative, summing to 1 up to rounding) with one
/// uniform draw; an index with probability 0 is never returned.
fn sample_index(probabilities: &[f64], rng: &mut dyn RngCore) -> usize {
    let u: f64 = rng.random();
    let mut cumulative = 0.0;
    for (i, &p) in probabilities.iter().enumerate() {
        cumulative += p;
        if p > 0.0 && u < cumulative {
            return i;
        }
    }
    // Rounding left u above the last cumulative sum: the last possible index.
    probabilities.iter().rposition(|&p| p > 0.0).unwrap_or(0)
}

/// A one-hot distribution over `n` tasks.
fn one_hot(n: usize, index: usize) -> Vec<f64> {
    let mut p = vec![0.0; n];
    p[index] = 1.0;
    p
}

/// Refuses a decision beyond [`DECISIONS_PER_EPISODE`] (lists and history keys hold 8).
fn check_decision_count(history: &[usize]) -> Result<(), SchedulerError> {
    if history.len() >= DECISIONS_PER_EPISODE {
        return Err(SchedulerError::TooManyDecisions { decision: history.len(), max: DECISIONS_PER_EPISODE });
    }
    Ok(())
}

#[cfg(test)]
mod tests;
