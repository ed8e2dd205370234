//! The expert-data episode protocol of the original code (`rl_sandbox/examples/lfgp/experts/
//! create_expert_data.py`) and success-rate measurement: one task per episode from a fresh reset, 90 steps
//! (120 for Unstack-Stack), success = the environment's latched success of that task.

use crate::experts::{Expert, expert_for};
use lfgp_sim::tasks::{task_list, unstack_stack_expert_tasks};
use lfgp_sim::{EnvConfig, PlayEnv, ResetVariant, Task};

/// Length of an expert episode (control steps): the reference's scheduler period.
pub const EPISODE_STEPS: u32 = 90;
/// Length of an Unstack-Stack expert episode (control steps).
pub const UNSTACK_STACK_EPISODE_STEPS: u32 = 120;

/// Mixed into episode seeds to seed the expert's noise, so noise and resets are independent.
const NOISE_SEED_MIX: u64 = 0x9E37_79B9_7F4A_7C15;

/// How an expert episode for one task is set up.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeProtocol {
    /// The task demonstrated.
    pub task: Task,
    /// Episode length (control steps).
    pub steps: u32,
    /// Reset variant: green dropped on blue for Unstack-Stack and Unstack.
    pub variant: ResetVariant,
    /// The task list the environment judges (it contains `task`).
    pub env_tasks: Vec<Task>,
}

impl EpisodeProtocol {
    /// The reference protocol for `task`: the main tasks use their own task lists (Unstack with
    /// Unstack-Stack's expert list), the auxiliary tasks Stack's.
    pub fn for_task(task: Task) -> EpisodeProtocol {
        let (variant, env_tasks) = match task {
            Task::UnstackStack | Task::Unstack => (ResetVariant::UnstackStack, unstack_stack_expert_tasks()),
            Task::Stack | Task::Bring | Task::Insert => (ResetVariant::Default, task_list(task)),
            Task::OpenGripper | Task::CloseGripper | Task::Lift | Task::Reach | Task::MoveObject => {
                (ResetVariant::Default, task_list(Task::Stack))
            }
        };
        let steps = if task == Task::UnstackStack { UNSTACK_STACK_EPISODE_STEPS } else { EPISODE_STEPS };
        EpisodeProtocol { task, steps, variant, env_tasks }
    }

    /// The environment configuration for these episodes.
    pub fn env_config(&self) -> EnvConfig {
        EnvConfig { tasks: self.env_tasks.clone(), episode_steps: self.steps, ..EnvConfig::default() }
    }

    /// Index of the task in the environment's success vector.
    pub fn task_index(&self) -> usize {
        self.env_tasks.iter().position(|&t| t == self.task).unwrap_or(0)
    }
}

/// What happened in one expert episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpisodeOutcome {
    /// The task's latched success fired.
    pub success: bool,
    /// The step (1-based) on which it fired.
    pub success_step: Option<u32>,
    /// Every action was finite and inside [−1, 1]⁴.
    pub actions_valid: bool,
}

/// Runs one episode of `expert` from `seed` under `protocol`, stopping at success.
pub fn run_episode(env: &mut PlayEnv, expert: &mut dyn Expert, protocol: &EpisodeProtocol, seed: u64) -> lfgp_sim::Result<EpisodeOutcome> {
    let index = protocol.task_index();
    let mut observation = env.reset(seed, protocol.variant);
    expert.reset(&observation);
    let mut actions_valid = true;
    for _ in 0..protocol.steps {
        let action = expert.act(&observation);
        actions_valid &= action.iter().all(|a| a.is_finite() && (-1.0..=1.0).contains(a));
        let result = env.step(action)?;
        observation = result.observation;
        if result.status.success.get(index).copied().unwrap_or(false) {
            return Ok(EpisodeOutcome { success: true, success_step: Some(result.step), actions_valid });
        }
    }
    Ok(EpisodeOutcome { success: false, success_step: None, actions_valid })
}

/// Runs `episodes` episodes of the expert for `task` with action noise `noise`, from seeds
/// `first_seed`, `first_seed + 1`, …, and returns each outcome.
pub fn run_episodes(task: Task, episodes: u32, first_seed: u64, noise: f32) -> lfgp_sim::Result<Vec<EpisodeOutcome>> {
    let protocol = EpisodeProtocol::for_task(task);
    let mut env = PlayEnv::new(protocol.env_config(), first_seed)?;
    (0..u64::from(episodes))
        .map(|k| {
            let seed = first_seed + k;
            let mut expert = expert_for(task, noise, seed ^ NOISE_SEED_MIX);
            run_episode(&mut env, expert.as_mut(), &protocol, seed)
        })
        .collect()
}

/// Fraction of `episodes` seeded episodes (from `first_seed`) in which the expert for `task`
/// with action noise `noise` succeeds under the reference protocol.
pub fn measure_success(task: Task, episodes: u32, first_seed: u64, noise: f32) -> lfgp_sim::Result<f64> {
    if episodes == 0 {
        return Ok(0.0);
    }
    let outcomes = run_episodes(task, episodes, first_seed, noise)?;
    Ok(outcomes.iter().filter(|o| o.success).count() as f64 / f64::from(episodes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protocols_follow_the_reference() {
        for task in Task::ALL {
            let p = EpisodeProtocol::for_task(task);
            assert_eq!(p.env_tasks[p.task_index()], task, "{task}: the env judges the task");
            assert_eq!(p.steps, if task == Task::UnstackStack { 120 } else { 90 });
            let unstacking = matches!(task, Task::UnstackStack | Task::Unstack);
            assert_eq!(p.variant == ResetVariant::UnstackStack, unstacking);
            assert_eq!(p.env_config().episode_steps, p.steps);
        }
        assert_eq!(measure_success(Task::Reach, 0, 0, 0.0).ok(), Some(0.0));
    }
}
