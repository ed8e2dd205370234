//! Deterministic schedulers: the main task only, and the evaluation scheduler that fixes one
//! task per episode.

use super::{Decision, MAIN_TASK_INDEX, Scheduler, SchedulerError, check_decision_count, one_hot, task_names};
use lfgp_core::tasks::Task;
use rand::RngCore;
use serde::{Deserialize, Serialize};

/// A decision known in advance: task `index` of `n` with all the probability, recorded in
/// `history` (refused past the episode's decision count).
fn decide_fixed(n: usize, history: &mut Vec<usize>, index: usize) -> Result<Decision, SchedulerError> {
    check_decision_count(history)?;
    history.push(index);
    Ok(Decision { index, probabilities: one_hot(n, index) })
}

/// The main task (index 2) at every decision: the "no scheduler" ablation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fixed {
    #[serde(with = "task_names")]
    tasks: Vec<Task>,
    history: Vec<usize>,
}

impl Fixed {
    /// Always the main task of `tasks` (index 2, or the last task of a shorter list).
    pub fn new(tasks: Vec<Task>) -> Fixed {
        Fixed { tasks, history: Vec::new() }
    }

    fn main_index(&self) -> usize {
        MAIN_TASK_INDEX.min(self.tasks.len().saturating_sub(1))
    }
}

impl Scheduler for Fixed {
    fn tasks(&self) -> &[Task] {
        &self.tasks
    }
    fn begin_episode(&mut self) {
        self.history.clear();
    }
    fn choose(&mut self, _rng: &mut dyn RngCore) -> Result<Decision, SchedulerError> {
        let index = self.main_index();
        decide_fixed(self.tasks.len(), &mut self.history, index)
    }
    fn end_episode(&mut self, _main_task_rewards: &[f32]) -> Result<(), SchedulerError> {
        Ok(())
    }
    fn history(&self) -> &[usize] {
        &self.history
    }
}

/// Evaluation: one task for a whole episode, the first `block` episodes task 0, the next
/// `block` task 1, …, then around again (the reference evaluates 50 episodes per task).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recycle {
    #[serde(with = "task_names")]
    tasks: Vec<Task>,
    block: usize,
    /// Episodes begun so far (the current one included).
    episodes: u64,
    history: Vec<usize>,
}

impl Recycle {
    /// Blocks of `block` (≥ 1) episodes per task of `tasks` (≥ 1 task).
    pub fn new(tasks: Vec<Task>, block: usize) -> Result<Recycle, SchedulerError> {
        if block == 0 || tasks.is_empty() {
            return Err(SchedulerError::InvalidParameter(format!(
                "recycle needs at least one task and one episode per block (got {} tasks, block {block})",
                tasks.len()
            )));
        }
        Ok(Recycle { tasks, block, episodes: 0, history: Vec::new() })
    }

    /// The task of the current episode (of the first one before any episode began).
    pub fn current_task(&self) -> usize {
        let episode = self.episodes.saturating_sub(1);
        ((episode / self.block as u64) % self.tasks.len() as u64) as usize
    }

    /// Episodes per task block.
    pub fn block(&self) -> usize {
        self.block
    }

    /// Episodes begun so far.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }
}

impl Scheduler for Recycle {
    fn tasks(&self) -> &[Task] {
        &self.tasks
    }
    fn begin_episode(&mut self) {
        self.history.clear();
        self.episodes += 1;
    }
    fn choose(&mut self, _rng: &mut dyn RngCore) -> Result<Decision, SchedulerError> {
        let index = self.current_task();
        decide_fixed(self.tasks.len(), &mut self.history, index)
    }
    fn end_episode(&mut self, _main_task_rewards: &[f32]) -> Result<(), SchedulerError> {
        Ok(())
    }
    fn history(&self) -> &[usize] {
        &self.history
    }
}
