//! The conditional weighted scheduler (the reference's option for SAC-X expert training):
//! the first task of an episode from the reset probabilities, every later one from the row of
//! the previously chosen task.

use super::{Decision, Scheduler, SchedulerError, check_decision_count, sample_index, task_names};
use lfgp_core::tasks::{Task, task_list, unstack_stack_expert_tasks};
use rand::RngCore;
use serde::{Deserialize, Serialize};

/// The reference tables of one main task: `(reset probabilities, cond[previous task])`, rows
/// indexed like the scheduler's task list.
pub type ConditionalTable = (Vec<f64>, Vec<Vec<f64>>);

const SIXTH: f64 = 1.0 / 6.0;
const FIFTEENTH: f64 = 1.0 / 15.0;

/// The reference tables for `main` with the task list they index, or `None` where the
/// reference has none. Stack and Bring: (Open, Close, main, Lift, Reach, Move). Insert: (Open,
/// Close, Insert, Bring, Lift, Reach, Move). Unstack-Stack: the expert's seven tasks (Open,
/// Close, Unstack-Stack, Unstack, Lift, Reach, Move).
pub fn conditional_tables(main: Task) -> Option<(Vec<Task>, ConditionalTable)> {
    match main {
        Task::Stack | Task::Bring => {
            let base = vec![0.0, 0.0, 0.5, SIXTH, SIXTH, SIXTH];
            let cond = vec![
                base.clone(),                                         // Open
                base.clone(),                                         // Close
                vec![0.4, 0.0, 0.4, FIFTEENTH, FIFTEENTH, FIFTEENTH], // main
                vec![0.0, 0.0, 0.5, 0.25, 0.0, 0.25],                 // Lift
                vec![0.0, 0.125, 0.5, 0.125, 0.125, 0.125],           // Reach
                base.clone(),                                         // Move
            ];
            Some((task_list(main), (base, cond)))
        }
        Task::Insert => {
            let base = vec![0.0, 0.0, 0.5, 0.125, 0.125, 0.125, 0.125];
            let cond = vec![
                base.clone(),                                  // Open
                base.clone(),                                  // Close
                vec![0.4, 0.0, 0.4, 0.05, 0.05, 0.05, 0.05],   // Insert
                vec![0.0, 0.0, 0.8, 0.05, 0.05, 0.05, 0.05],   // Bring
                vec![0.0, 0.0, 0.5, SIXTH, SIXTH, 0.0, SIXTH], // Lift
                vec![0.0, 0.1, 0.5, 0.1, 0.1, 0.1, 0.1],       // Reach
                base.clone(),                                  // Move
            ];
            Some((task_list(main), (base, cond)))
        }
        Task::UnstackStack => {
            let reset = vec![0.0, 0.0, 0.35, 0.35, 0.1, 0.1, 0.1];
            let open_close_move = vec![0.0, 0.0, 0.5, 0.0, SIXTH, SIXTH, SIXTH];
            let cond = vec![
                open_close_move.clone(),                                   // Open
                open_close_move.clone(),                                   // Close
                vec![0.4, 0.0, 0.4, 0.0, FIFTEENTH, FIFTEENTH, FIFTEENTH], // Unstack-Stack
                vec![0.0, 0.0, 0.5, 0.2, 0.1, 0.1, 0.1],                   // Unstack
                vec![0.0, 0.0, 0.5, 0.0, 0.25, 0.0, 0.25],                 // Lift
                vec![0.0, 0.125, 0.5, 0.0, 0.125, 0.125, 0.125],           // Reach
                open_close_move,                                           // Move
            ];
            Some((unstack_stack_expert_tasks(), (reset, cond)))
        }
        _ => None,
    }
}

/// The conditional weighted scheduler for one of the reference's main tasks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConditionalWeighted {
    #[serde(with = "task_names")]
    tasks: Vec<Task>,
    reset_probabilities: Vec<f64>,
    conditional: Vec<Vec<f64>>,
    history: Vec<usize>,
}

impl ConditionalWeighted {
    /// The scheduler with the reference tables of `main` (see [`conditional_tables`]).
    pub fn new(main: Task) -> Result<ConditionalWeighted, SchedulerError> {
        let (tasks, (reset_probabilities, conditional)) = conditional_tables(main).ok_or_else(|| SchedulerError::UnsupportedMainTask {
            kind: "conditional",
            main: main.name().to_string(),
            supported: "stack, unstack_stack, bring and insert",
        })?;
        Ok(ConditionalWeighted { tasks, reset_probabilities, conditional, history: Vec::new() })
    }

    /// The first decision's distribution.
    pub fn reset_probabilities(&self) -> &[f64] {
        &self.reset_probabilities
    }

    /// The distribution of a decision that follows task `previous`.
    pub fn conditional(&self, previous: usize) -> &[f64] {
        &self.conditional[previous]
    }
}

impl Scheduler for ConditionalWeighted {
    fn tasks(&self) -> &[Task] {
        &self.tasks
    }
    fn begin_episode(&mut self) {
        self.history.clear();
    }
    fn choose(&mut self, rng: &mut dyn RngCore) -> Result<Decision, SchedulerError> {
        check_decision_count(&self.history)?;
        let probabilities = match self.history.last() {
            None => self.reset_probabilities.clone(),
            Some(&previous) => self.conditional[previous].clone(),
        };
        let index = sample_index(&probabilities, rng);
        self.history.push(index);
        Ok(Decision { index, probabilities })
    }
    fn end_episode(&mut self, _main_task_rewards: &[f32]) -> Result<(), SchedulerError> {
        Ok(())
    }
    fn history(&self) -> &[usize] {
        &self.history
    }
}
