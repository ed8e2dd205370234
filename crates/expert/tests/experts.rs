//! Every scripted expert solves its task from the reference reset distribution under the
//! reference expert-data protocol (90-step episodes, 120 for Unstack-Stack; success = the
//! environment's latched success of that task), and its actions are always valid.
//!
//! 20 seeded episodes per task keep this file fast; `lfgp bench experts --noise N` measures 100
//! per task at any noise level.

use lfgp_expert::evaluation::{EpisodeProtocol, run_episode, run_episodes};
use lfgp_expert::{Expert, expert_for};
use lfgp_sim::{PlayEnv, Task};

/// Episodes per task in these tests.
const EPISODES: u32 = 20;
/// Required successes out of [`EPISODES`] (90 %).
const REQUIRED: usize = 18;

fn successes(task: Task, episodes: u32, first_seed: u64, noise: f32) -> usize {
    let outcomes = run_episodes(task, episodes, first_seed, noise).expect("the simulator runs");
    assert!(outcomes.iter().all(|o| o.actions_valid), "{task}: an action was not finite or outside [-1, 1]");
    outcomes.iter().filter(|o| o.success).count()
}

fn assert_rate(task: Task, required: usize) {
    let n = successes(task, EPISODES, 0, 0.0);
    assert!(n >= required, "{task}: {n}/{EPISODES} successes, need {required}");
}

#[test]
fn open_gripper_expert_succeeds() {
    assert_rate(Task::OpenGripper, REQUIRED);
}

#[test]
fn close_gripper_expert_succeeds() {
    assert_rate(Task::CloseGripper, REQUIRED);
}

#[test]
fn stack_expert_succeeds() {
    assert_rate(Task::Stack, REQUIRED);
}

#[test]
fn unstack_stack_expert_succeeds() {
    assert_rate(Task::UnstackStack, REQUIRED);
}

#[test]
fn unstack_expert_succeeds() {
    assert_rate(Task::Unstack, REQUIRED);
}

#[test]
fn bring_expert_succeeds() {
    assert_rate(Task::Bring, REQUIRED);
}

#[test]
fn lift_expert_succeeds() {
    assert_rate(Task::Lift, REQUIRED);
}

#[test]
fn reach_expert_succeeds() {
    assert_rate(Task::Reach, REQUIRED);
}

#[test]
fn move_object_expert_succeeds() {
    assert_rate(Task::MoveObject, REQUIRED);
}

/// The insert expert squares the block by squeezing it (with the tool shifted along x for a
/// block near its diagonal) and presses a block caught part-way in down into the slot; it meets
/// the 90 % target (19 of these 20 seeds, 91 % over seeds 0..99, see `experts::insert`).
#[test]
fn insert_expert_succeeds() {
    assert_rate(Task::Insert, REQUIRED);
}

#[test]
fn noisy_actions_stay_finite_and_inside_the_action_box() {
    for task in Task::ALL {
        // A large noise level exercises the clipping; success is not asserted here.
        successes(task, 2, 100, 0.3);
    }
}

#[test]
fn noisy_experts_still_mostly_succeed() {
    for task in [Task::Stack, Task::Lift, Task::Bring] {
        let n = successes(task, 10, 200, 0.1);
        assert!(n >= 8, "{task} with noise 0.1: {n}/10");
    }
}

#[test]
fn experts_are_deterministic_for_a_seed() {
    let run = |task: Task| {
        let protocol = EpisodeProtocol::for_task(task);
        let mut env = PlayEnv::new(protocol.env_config(), 3).expect("the simulator runs");
        let mut obs = env.reset(3, protocol.variant);
        let mut expert = expert_for(task, 0.1, 11);
        expert.reset(&obs);
        let mut actions = Vec::new();
        for _ in 0..40 {
            let a = expert.act(&obs);
            actions.push(a);
            obs = env.step(a).expect("valid action").observation;
        }
        actions
    };
    for task in [Task::Stack, Task::Insert] {
        assert_eq!(run(task), run(task), "{task}: same seeds, same actions");
    }
}

/// The reference's Close-Gripper data starts with 15 steps of another policy (index 3, Lift for
/// Stack) before the Close expert takes over mid-episode; it must cope with that start.
#[test]
fn close_gripper_expert_takes_over_after_a_lift_pre_phase() {
    let protocol = EpisodeProtocol::for_task(Task::CloseGripper);
    let index = protocol.task_index();
    let mut env = PlayEnv::new(protocol.env_config(), 0).expect("the simulator runs");
    let mut succeeded = 0;
    for seed in 0..5 {
        let mut obs = env.reset(seed, protocol.variant);
        let mut lift = expert_for(Task::Lift, 0.0, seed);
        lift.reset(&obs);
        for _ in 0..15 {
            obs = env.step(lift.act(&obs)).expect("valid action").observation;
        }
        let mut close: Box<dyn Expert> = expert_for(Task::CloseGripper, 0.0, seed);
        close.reset(&obs);
        let mut fired = false;
        for _ in 15..protocol.steps {
            let step = env.step(close.act(&obs)).expect("valid action");
            obs = step.observation;
            fired |= step.status.success[index];
        }
        succeeded += usize::from(fired);
    }
    assert_eq!(succeeded, 5, "close after a lift pre-phase");
}

#[test]
fn an_episode_reports_where_success_fired() {
    let protocol = EpisodeProtocol::for_task(Task::Reach);
    let mut env = PlayEnv::new(protocol.env_config(), 1).expect("the simulator runs");
    let mut expert = expert_for(Task::Reach, 0.0, 1);
    let outcome = run_episode(&mut env, expert.as_mut(), &protocol, 1).expect("the simulator runs");
    assert!(outcome.success && outcome.actions_valid);
    let step = outcome.success_step.expect("a success step");
    assert!((12..=protocol.steps).contains(&step), "success needs 12 held steps: fired at {step}");
}
