//! The weighted random scheduler and its handcrafted-list variant (the LfGP default).

use super::{Decision, MAIN_TASK_INDEX, Scheduler, SchedulerError, check_decision_count, one_hot, sample_index, task_names};
use lfgp_core::tasks::{Task, task_list};
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

/// Probability of the main task in the weighted random scheduler.
pub const MAIN_TASK_PROBABILITY: f64 = 0.5;
/// Probability that an episode follows a handcrafted list (`handcraft_traj_epsilon`).
pub const HANDCRAFT_EPSILON: f64 = 0.5;

/// Weighted random: every decision i.i.d., main task 0.5, each other task 0.5/(T−1)
/// (0.1 each for T = 6, 1/12 for T = 7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightedRandom {
    #[serde(with = "task_names")]
    tasks: Vec<Task>,
    probabilities: Vec<f64>,
    history: Vec<usize>,
}

impl WeightedRandom {
    /// A weighted random scheduler over `tasks` (main task at index 2, at least 3 tasks).
    pub fn new(tasks: Vec<Task>) -> Result<WeightedRandom, SchedulerError> {
        let probabilities = weighted_probabilities(tasks.len())?;
        Ok(WeightedRandom { tasks, probabilities, history: Vec::new() })
    }

    /// The fixed distribution of every decision.
    pub fn probabilities(&self) -> &[f64] {
        &self.probabilities
    }
}

/// The weighted random distribution over `n` tasks with the main task at index 2.
fn weighted_probabilities(n: usize) -> Result<Vec<f64>, SchedulerError> {
    if n <= MAIN_TASK_INDEX {
        return Err(SchedulerError::InvalidParameter(format!(
            "the weighted random scheduler needs at least {} tasks (main at index {MAIN_TASK_INDEX}), got {n}",
            MAIN_TASK_INDEX + 1
        )));
    }
    let other = (1.0 - MAIN_TASK_PROBABILITY) / (n - 1) as f64;
    let mut p = vec![other; n];
    p[MAIN_TASK_INDEX] = MAIN_TASK_PROBABILITY;
    Ok(p)
}

impl Scheduler for WeightedRandom {
    fn tasks(&self) -> &[Task] {
        &self.tasks
    }
    fn begin_episode(&mut self) {
        self.history.clear();
    }
    fn choose(&mut self, rng: &mut dyn RngCore) -> Result<Decision, SchedulerError> {
        check_decision_count(&self.history)?;
        let index = sample_index(&self.probabilities, rng);
        self.history.push(index);
        Ok(Decision { index, probabilities: self.probabilities.clone() })
    }
    fn end_episode(&mut self, _main_task_rewards: &[f32]) -> Result<(), SchedulerError> {
        Ok(())
    }
    fn history(&self) -> &[usize] {
        &self.history
    }
}

/// The handcrafted task lists for `main`, as indices into [`task_list`]`(main)`; `None` for a
/// main task without lists (none is left: every main task has some).
///
/// Stack, Unstack-Stack and Bring (0 = Open, 1 = Close, 2 = main, 3 = Lift, 4 = Reach,
/// 5 = Move) share the reference's five lists; Insert (2 = Insert, 3 = Bring, 4 = Lift, 5 = Reach,
/// 6 = Move) has its seven. The reference has none for the small main tasks (lift, reach,
/// move_object); theirs follow the Stack lists' pattern. Each Stack list is a chain of stages
/// before Stack (reach → lift, reach → lift → move, lift, none, move), then Stack, then open,
/// repeated; for a small main task each chain stops before the main task where it holds it, the
/// main task and open follow, and duplicates are dropped.
pub fn handcrafted_lists(main: Task) -> Option<Vec<[usize; 8]>> {
    match main {
        Task::Stack | Task::UnstackStack | Task::Bring => Some(vec![
            [4, 3, 2, 0, 4, 3, 2, 0],
            [4, 3, 5, 2, 0, 4, 3, 5],
            [3, 2, 0, 3, 2, 0, 3, 2],
            [2, 0, 2, 0, 2, 0, 2, 0],
            [5, 2, 0, 5, 2, 0, 5, 2],
        ]),
        Task::Insert => Some(vec![
            [5, 4, 2, 0, 5, 4, 2, 0],
            [5, 4, 6, 2, 0, 5, 4, 6],
            [4, 2, 0, 4, 2, 0, 4, 2],
            [2, 0, 2, 0, 2, 0, 2, 0],
            [6, 2, 0, 6, 2, 0, 6, 2],
            [3, 2, 0, 3, 2, 0, 3, 2],
            [5, 4, 3, 2, 0, 5, 4, 3],
        ]),
        // [open, close, lift, reach, move_object]: reach, lift; lift; move, lift.
        Task::Lift => Some(vec![[3, 2, 0, 3, 2, 0, 3, 2], [2, 0, 2, 0, 2, 0, 2, 0], [4, 2, 0, 4, 2, 0, 4, 2]]),
        // [open, close, reach, lift, move_object]: reach; lift, reach; move, reach.
        Task::Reach => Some(vec![[2, 0, 2, 0, 2, 0, 2, 0], [3, 2, 0, 3, 2, 0, 3, 2], [4, 2, 0, 4, 2, 0, 4, 2]]),
        // [open, close, move_object, lift, reach]: reach, lift, move; lift, move; move.
        Task::MoveObject => Some(vec![[4, 3, 2, 0, 4, 3, 2, 0], [3, 2, 0, 3, 2, 0, 3, 2], [2, 0, 2, 0, 2, 0, 2, 0]]),
        _ => None,
    }
}

/// Weighted random plus handcrafted lists: at an episode's first decision, with probability
/// [`HANDCRAFT_EPSILON`] one of [`handcrafted_lists`] is chosen uniformly and followed for all
/// eight decisions; otherwise the episode is weighted random throughout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightedRandomHandcrafted {
    #[serde(with = "task_names")]
    tasks: Vec<Task>,
    probabilities: Vec<f64>,
    lists: Vec<[usize; 8]>,
    /// The list the current episode follows, if any.
    following: Option<usize>,
    history: Vec<usize>,
}

impl WeightedRandomHandcrafted {
    /// The scheduler for `main`'s task list; main tasks without reference lists are refused.
    pub fn new(main: Task) -> Result<WeightedRandomHandcrafted, SchedulerError> {
        let lists = handcrafted_lists(main).ok_or_else(|| SchedulerError::UnsupportedMainTask {
            kind: "wrs_hc",
            main: main.name().to_string(),
            supported: "every main task",
        })?;
        let tasks = task_list(main);
        let probabilities = weighted_probabilities(tasks.len())?;
        Ok(WeightedRandomHandcrafted { tasks, probabilities, lists, following: None, history: Vec::new() })
    }

    /// The handcrafted lists this scheduler draws from.
    pub fn lists(&self) -> &[[usize; 8]] {
        &self.lists
    }

    /// The list (index into [`lists`](Self::lists)) the current episode follows, if any.
    pub fn following(&self) -> Option<usize> {
        self.following
    }

    /// The first decision's distribution: the mixture of the lists' first entries and `wrs`.
    pub fn first_decision_probabilities(&self) -> Vec<f64> {
        let per_list = HANDCRAFT_EPSILON / self.lists.len() as f64;
        let mut p: Vec<f64> = self.probabilities.iter().map(|q| (1.0 - HANDCRAFT_EPSILON) * q).collect();
        for list in &self.lists {
            p[list[0]] += per_list;
        }
        p
    }
}

impl Scheduler for WeightedRandomHandcrafted {
    fn tasks(&self) -> &[Task] {
        &self.tasks
    }
    fn begin_episode(&mut self) {
        self.history.clear();
        self.following = None;
    }
    fn choose(&mut self, rng: &mut dyn RngCore) -> Result<Decision, SchedulerError> {
        check_decision_count(&self.history)?;
        let decision = if self.history.is_empty() {
            let probabilities = self.first_decision_probabilities();
            if rng.random::<f64>() < HANDCRAFT_EPSILON {
                let list = rng.random_range(0..self.lists.len());
                self.following = Some(list);
                Decision { index: self.lists[list][0], probabilities }
            } else {
                Decision { index: sample_index(&self.probabilities, rng), probabilities }
            }
        } else if let Some(list) = self.following {
            let index = self.lists[list][self.history.len()];
            Decision { index, probabilities: one_hot(self.tasks.len(), index) }
        } else {
            Decision { index: sample_index(&self.probabilities, rng), probabilities: self.probabilities.clone() }
        };
        self.history.push(decision.index);
        Ok(decision)
    }
    fn end_episode(&mut self, _main_task_rewards: &[f32]) -> Result<(), SchedulerError> {
        Ok(())
    }
    fn history(&self) -> &[usize] {
        &self.history
    }
}
