//! Task success rules and hand-crafted dense rewards of the LfGP Panda play environment.
//!
//! This module owns the task vocabulary ([`Task`]), the task list of each main task
//! ([`task_list`]), the instantaneous success condition of every task ([`condition`]), the
//! SAC-X expert rewards ([`reward`]) and the hold-and-latch rule ([`TaskTracker`]). It is pure:
//! it reads one control step's observations, action and contacts ([`StepFacts`]).
//!
//! It follows the original code: the success conditions of
//! `manipulator_learning/sim/envs/panda_play.py::get_task_successes`, the hold rule of
//! `manipulator_learning/sim/envs/rewards/generic.py::hold_timer`, the EE limits of the insert tray,
//! and the hand-crafted rewards of `rl_sandbox/auxiliary_rewards/manipulator_learning/panda/
//! play_xyz_state.py`. The reference works in world coordinates; every
//! position here is in the robot base frame (base = world − (1.0, −0.7, 0.52), same rotation)
//! because our observation is. Reference quirks are kept on purpose and marked `Quirk:`.

/// A position, velocity or acceleration, base frame.
type Vec3 = [f32; 3];

// Observation and action entries used here (their layout is `lfgp_core`'s).
const OBS_EE_POS: usize = observation::EE_POS.start;
const OBS_EE_VEL: usize = observation::EE_VEL.start;
const OBS_FINGERS: usize = observation::GRIP.start; // 2 readings, 1 = open, 0 = closed, ≈ 0.52 closed on a cube
const OBS_BLUE_POS: usize = observation::BLUE_POS.start;
const OBS_GREEN_POS: usize = observation::GREEN_POS.start;
const OBS_BLUE_LIN_VEL: usize = observation::BLUE_VEL.start;
const ACTION_Z: usize = action::Z; // vertical translation command
const ACTION_GRIP: usize = action::GRIP; // gripper command: < 0 opens, ≥ 0 closes

// Scene geometry, base frame, metres, from the scene's own constants.
const RESTING_CUBE_Z: f32 = scene::BLOCK_REST_Z as f32; // centre of a cube on the tray floor (world 0.665)
const BLUE_ZONE: [f64; 3] = scene::ZONE_CENTRES[0];
const BLUE_COASTER_POS: Vec3 = [BLUE_ZONE[0] as f32, BLUE_ZONE[1] as f32, BLUE_ZONE[2] as f32]; // Bring success target (world z 0.645)
// Inserted cube, Insert target and goal: its centre half a block above the slot's bottom.
const BLUE_SLOT_CUBE_POS: Vec3 =
    [BLUE_ZONE[0] as f32, BLUE_ZONE[1] as f32, (scene::TRAY_FLOOR_Z - scene::SLOT_DEPTH + scene::BLOCK_SIZE / 2.0) as f32];
const BLUE_BRING_GOAL: Vec3 = [BLUE_ZONE[0] as f32, BLUE_ZONE[1] as f32, RESTING_CUBE_Z]; // Bring reward goal: resting over the coaster
const EE_POS_MIN: Vec3 = [scene::EE_LIMITS[0][0] as f32, scene::EE_LIMITS[1][0] as f32, scene::EE_LIMITS[2][0] as f32]; // EE limits (insert tray)
const EE_POS_MAX: Vec3 = [scene::EE_LIMITS[0][1] as f32, scene::EE_LIMITS[1][1] as f32, scene::EE_LIMITS[2][1] as f32];

// Success conditions (`panda_play.py::get_task_successes`).
const HOLD_STEPS: u32 = 12; // 0.5 s at 20 Hz, see `hold_steps`
const MOVE_HOLD_STEPS: u32 = 22; // 1.0 s
const NEAR_CUBE_RADIUS: f32 = 0.1; // m; strict for Open/Close success, inclusive as reward radius R
const GRIPPER_MAX_EE_SPEED: f32 = 0.08; // m/s, Open/Close
const INSERT_SUCCESS_RADIUS: f32 = 0.0025; // m, blue centre to the slot target
const BRING_SUCCESS_RADIUS: f32 = 0.03; // m, blue centre to the blue coaster
const LIFT_SUCCESS_HEIGHT: f32 = 0.06; // m above resting, inclusive
const REACH_SUCCESS_RADIUS: f32 = 0.015; // m, EE to blue
const MOVE_MIN_SPEED: f32 = 0.05; // m/s, blue, strict
const MOVE_MAX_ACCELERATION: f32 = 5.0; // m/s², strict
const ON_TRAY_TOLERANCE: f32 = 0.001; // m; green resting means |z − resting| ≤ this
const UNSTACK_REST_TOLERANCE: f32 = 0.0025; // m, |z_green − resting|; our decision, see `condition`

use crate::scene;
use lfgp_core::OBS_DIM;
pub use lfgp_core::tasks::{Task, task_list, unstack_stack_expert_tasks};

mod rewards;
use lfgp_core::{action, observation};
pub use rewards::reward;

/// Consecutive steps the condition must hold: 12 (0.5 s), or 22 (1.0 s) for Move-Object. The
/// reference fires when (t − t0) · 0.05 s > hold time, and 10 · 0.05 == 0.5 in floating point,
/// so success comes on the 12th (22nd) consecutive step.
pub fn hold_steps(task: Task) -> u32 {
    match task {
        Task::MoveObject => MOVE_HOLD_STEPS,
        _ => HOLD_STEPS,
    }
}

/// Contact facts the physics engine reports for one control step (true if any contact point
/// exists at the end of the step). "Robot" means any link of the arm or gripper.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Contacts {
    /// Blue cube touches green cube.
    pub blue_green: bool,
    /// Blue cube touches the tray.
    pub blue_tray: bool,
    /// Blue cube touches the robot.
    pub blue_robot: bool,
    /// Green cube touches the tray.
    pub green_tray: bool,
    /// Green cube touches the robot.
    pub green_robot: bool,
}

/// Everything the success rules and rewards need about one control step.
#[derive(Clone, Debug)]
pub struct StepFacts {
    /// Observation before the step (what the action was chosen from).
    pub obs_before: [f32; OBS_DIM],
    /// Observation after the step.
    pub obs: [f32; OBS_DIM],
    /// The action applied, already clipped to [−1, 1].
    pub action: [f32; 4],
    /// Contacts at the end of the step.
    pub contacts: Contacts,
    /// Blue cube linear acceleration, a finite difference over the original's 0.01 s physics
    /// step ([`crate::ACCELERATION_INTERVAL`]) (m/s²).
    pub blue_acc: [f32; 3],
    /// Green cube linear acceleration, same (m/s²).
    pub green_acc: [f32; 3],
}

/// The entries of one observation that the rules read.
struct Snapshot {
    ee: Vec3,
    ee_vel: Vec3,
    fingers: [f32; 2],
    blue: Vec3,
    green: Vec3,
    blue_vel: Vec3,
}

impl Snapshot {
    fn of(obs: &[f32; OBS_DIM]) -> Snapshot {
        let vec3 = |start: usize| [obs[start], obs[start + 1], obs[start + 2]];
        Snapshot {
            ee: vec3(OBS_EE_POS),
            ee_vel: vec3(OBS_EE_VEL),
            fingers: [obs[OBS_FINGERS], obs[OBS_FINGERS + 1]],
            blue: vec3(OBS_BLUE_POS),
            green: vec3(OBS_GREEN_POS),
            blue_vel: vec3(OBS_BLUE_LIN_VEL),
        }
    }
    /// Blue height above a resting cube (h0 in the reference).
    fn blue_height(&self) -> f32 {
        self.blue[2] - RESTING_CUBE_Z
    }
    fn ee_to_blue(&self) -> f32 {
        distance(self.ee, self.blue)
    }
    fn ee_to_green(&self) -> f32 {
        distance(self.ee, self.green)
    }
    fn fingers_within(&self, (low, high): (f32, f32)) -> bool {
        self.fingers.iter().all(|&finger| finger > low && finger < high)
    }
    /// The reference's test that green rests on the tray, bounds inclusive.
    fn green_on_tray(&self) -> bool {
        (self.green[2] - RESTING_CUBE_Z).abs() <= ON_TRAY_TOLERANCE
    }
}

fn norm(v: &[f32]) -> f32 {
    v.iter().map(|x| x * x).sum::<f32>().sqrt()
}

fn distance(a: Vec3, b: Vec3) -> f32 {
    norm(&[a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

fn indicator(holds: bool) -> f32 {
    if holds { 1.0 } else { 0.0 }
}

/// The instantaneous success condition of a task (before the hold rule), as `get_task_successes` has it.
/// Reads the post-step observation and the end-of-step contacts.
pub fn condition(task: Task, facts: &StepFacts) -> bool {
    let now = Snapshot::of(&facts.obs);
    let contacts = facts.contacts;
    let grip = facts.action[ACTION_GRIP];
    // Bring and Insert also need blue put down: on the tray and released.
    let blue_placed = contacts.blue_tray && !contacts.blue_robot;
    match task {
        Task::OpenGripper => grip < 0.0 && gripper_still_near_cube(&now),
        Task::CloseGripper => grip > 0.0 && gripper_still_near_cube(&now),
        // Decision: the Unstack-Stack main task succeeds like Stack (green may touch the tray).
        Task::Stack | Task::UnstackStack => contacts.blue_green && !contacts.blue_tray && !contacts.blue_robot,
        Task::Bring => distance(now.blue, BLUE_COASTER_POS) < BRING_SUCCESS_RADIUS && blue_placed,
        Task::Insert => distance(now.blue, BLUE_SLOT_CUBE_POS) < INSERT_SUCCESS_RADIUS && blue_placed,
        Task::Lift => now.blue_height() >= LIFT_SUCCESS_HEIGHT,
        Task::Reach => now.ee_to_blue() < REACH_SUCCESS_RADIUS,
        Task::MoveObject => {
            // Quirk: the norm is over both cubes' stacked linear accelerations.
            let [bx, by, bz] = facts.blue_acc;
            let [gx, gy, gz] = facts.green_acc;
            norm(&now.blue_vel) > MOVE_MIN_SPEED && norm(&[bx, by, bz, gx, gy, gz]) < MOVE_MAX_ACCELERATION
        }
        // Decision (the spec is silent): green resting on the tray, touching it and released. The
        // original env code only tests z_green ≤ table height + 1 mm.
        Task::Unstack => (now.green[2] - RESTING_CUBE_Z).abs() < UNSTACK_REST_TOLERANCE && contacts.green_tray && !contacts.green_robot,
    }
}

/// Open/Close success besides the command sign: EE near either cube and nearly still.
fn gripper_still_near_cube(now: &Snapshot) -> bool {
    let near = now.ee_to_blue() < NEAR_CUBE_RADIUS || now.ee_to_green() < NEAR_CUBE_RADIUS;
    near && norm(&now.ee_vel) < GRIPPER_MAX_EE_SPEED
}

/// Hold timers and latching for a list of tasks over one episode (the original code's `hold_timer`
/// and the latching of `get_task_successes`).
#[derive(Clone, Debug)]
pub struct TaskTracker {
    tasks: Vec<Task>,
    /// Consecutive steps each task's condition has held so far.
    held_steps: Vec<u32>,
    /// Whether each task has succeeded at some step of this episode.
    latched: Vec<bool>,
}

impl TaskTracker {
    /// A tracker for `tasks` (e.g. from [`task_list`]), in that order, with no progress.
    pub fn new(tasks: Vec<Task>) -> TaskTracker {
        let count = tasks.len();
        TaskTracker { tasks, held_steps: vec![0; count], latched: vec![false; count] }
    }

    /// The tracked tasks, in output order.
    pub fn tasks(&self) -> &[Task] {
        &self.tasks
    }

    /// Clears the hold timers and latched successes; call at every episode reset.
    pub fn reset(&mut self) {
        self.held_steps.fill(0);
        self.latched.fill(false);
    }

    /// Advances one control step; returns (latched success per task, reward per task) in the
    /// order of [`TaskTracker::tasks`]. A task succeeds on the step its condition has held for
    /// [`hold_steps`] consecutive steps and stays successful until [`TaskTracker::reset`].
    pub fn update(&mut self, facts: &StepFacts) -> (Vec<bool>, Vec<f32>) {
        let progress = self.held_steps.iter_mut().zip(&mut self.latched);
        for (&task, (held, latched)) in self.tasks.iter().zip(progress) {
            *held = if condition(task, facts) { held.saturating_add(1) } else { 0 };
            *latched |= *held >= hold_steps(task);
        }
        let rewards = self.tasks.iter().map(|&task| reward(task, facts)).collect();
        (self.latched.clone(), rewards)
    }
}

#[cfg(test)]
mod tests {
    use super::rewards::*;
    use super::*;

    /// A scene in base-frame terms; `obs()` fills absolute and relative entries consistently.
    #[derive(Clone, Copy)]
    struct Scene {
        ee: Vec3,
        ee_vel: Vec3,
        fingers: f32,
        blue: Vec3,
        green: Vec3,
        blue_vel: Vec3,
    }

    /// Both cubes resting 10 cm apart, gripper open at the reset centre, > R from both cubes.
    fn scene() -> Scene {
        let (ee, fingers) = ([0.0, 0.5, 0.25], 1.0);
        let (blue, green) = ([0.05, 0.5, RESTING_CUBE_Z], [-0.05, 0.5, RESTING_CUBE_Z]);
        Scene { ee, ee_vel: [0.0; 3], fingers, blue, green, blue_vel: [0.0; 3] }
    }

    impl Scene {
        fn ee(self, ee: Vec3) -> Scene {
            Scene { ee, ..self }
        }
        fn blue(self, blue: Vec3) -> Scene {
            Scene { blue, ..self }
        }
        fn green_z(self, z: f32) -> Scene {
            Scene { green: [self.green[0], self.green[1], z], ..self }
        }
        fn fingers(self, fingers: f32) -> Scene {
            Scene { fingers, ..self }
        }
        fn obs(&self) -> [f32; OBS_DIM] {
            let mut obs = [0.0; OBS_DIM];
            let minus = |a: Vec3, b: Vec3| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            let green_coaster = [-0.075, 0.5, 0.125];
            for (start, v) in [
                (0, self.ee),
                (3, self.ee_vel),
                (12, self.blue),
                (19, self.green),
                (26, self.blue_vel),
                (38, minus(self.blue, self.ee)),
                (41, minus(self.green, self.ee)),
                (44, minus(self.green, self.blue)),
                (47, minus(BLUE_COASTER_POS, self.blue)),
                (50, minus(green_coaster, self.green)),
            ] {
                obs[start..start + 3].copy_from_slice(&v);
            }
            obs[6..12].fill(self.fingers);
            (obs[18], obs[25]) = (1.0, 1.0); // identity quaternions, xyzw
            obs
        }
        fn facts(&self, action: [f32; 4]) -> StepFacts {
            let (obs, contacts) = (self.obs(), Contacts::default());
            StepFacts { obs_before: obs, obs, action, contacts, blue_acc: [0.0; 3], green_acc: [0.0; 3] }
        }
        fn reward(&self, task: Task, action: [f32; 4]) -> f32 {
            reward(task, &self.facts(action))
        }
    }

    const STILL: [f32; 4] = [0.0; 4];
    const OPEN: [f32; 4] = [0.0, 0.0, 0.0, -1.0];

    fn assert_close(actual: f32, expected: f32) {
        assert!((actual - expected).abs() < 1e-5, "got {actual}, expected {expected}");
    }

    fn offset_x(p: Vec3, dx: f32) -> Vec3 {
        [p[0] + dx, p[1], p[2]]
    }

    #[test]
    fn scene_constants_are_the_values_the_rules_were_written_with() {
        assert_eq!(RESTING_CUBE_Z, 0.145);
        assert_eq!(BLUE_COASTER_POS, [0.075, 0.5, 0.125]);
        assert_eq!(BLUE_SLOT_CUBE_POS, [0.075, 0.5, 0.135]);
        assert_eq!(BLUE_BRING_GOAL, [0.075, 0.5, 0.145]);
        assert_eq!((EE_POS_MIN, EE_POS_MAX), ([-0.15, 0.35, 0.145], [0.15, 0.65, 0.28]));
    }

    #[test]
    fn names_round_trip_and_hold_steps() {
        for task in Task::ALL {
            assert_eq!(Task::from_name(task.name()), Some(task));
            assert_eq!(task.to_string(), task.name());
            assert_eq!(hold_steps(task), if task == Task::MoveObject { 22 } else { 12 });
        }
        assert_eq!(Task::from_name("move_obj"), None);
        assert_eq!(Task::from_name("Stack"), None);
    }

    #[test]
    fn lift_fires_on_twelfth_step_resets_on_gap_latches_and_clears() {
        let lifted = scene().blue([0.05, 0.5, RESTING_CUBE_Z + 0.07]).facts(STILL);
        let resting = scene().facts(STILL);
        let mut tracker = TaskTracker::new(vec![Task::Reach, Task::Lift]);
        let step = |tracker: &mut TaskTracker, facts: &StepFacts| tracker.update(facts).0[1];
        for _ in 0..11 {
            assert!(!step(&mut tracker, &lifted));
        }
        assert!(!step(&mut tracker, &resting), "a gap restarts the timer");
        for _ in 0..11 {
            assert!(!step(&mut tracker, &lifted));
        }
        assert!(step(&mut tracker, &lifted), "fires on the 12th consecutive step");
        assert!(step(&mut tracker, &resting), "stays latched");
        let (successes, rewards) = tracker.update(&lifted);
        assert_eq!(successes, [false, true]);
        assert_eq!(rewards, [reward(Task::Reach, &lifted), reward(Task::Lift, &lifted)]);
        tracker.reset();
        for _ in 0..11 {
            assert!(!step(&mut tracker, &lifted), "reset clears latch and timer");
        }
        assert!(step(&mut tracker, &lifted));
    }

    #[test]
    fn move_object_needs_22_steps_and_low_acceleration_of_both_cubes() {
        let mut facts = Scene { blue_vel: [0.1, 0.0, 0.0], ..scene() }.facts(STILL);
        (facts.blue_acc, facts.green_acc) = ([3.0, 0.0, 0.0], [0.0, 3.9, 0.0]);
        let mut tracker = TaskTracker::new(vec![Task::MoveObject]);
        for _ in 0..21 {
            assert!(!tracker.update(&facts).0[0]);
        }
        assert!(tracker.update(&facts).0[0], "fires on the 22nd consecutive step");
        facts.green_acc = [0.0, 4.0, 0.0]; // each cube below 5 m/s², but the joint norm is 5
        assert!(!condition(Task::MoveObject, &facts));
        facts.green_acc = [0.0; 3];
        facts.obs[OBS_BLUE_LIN_VEL] = 0.04;
        assert!(!condition(Task::MoveObject, &facts), "too slow");
    }

    #[test]
    fn insert_bring_and_reach_thresholds() {
        let placed = Contacts { blue_tray: true, ..Contacts::default() };
        let check = |task, blue: Vec3, contacts| {
            let mut facts = scene().blue(blue).facts(STILL);
            facts.contacts = contacts;
            condition(task, &facts)
        };
        assert!(check(Task::Insert, offset_x(BLUE_SLOT_CUBE_POS, 0.002), placed));
        assert!(!check(Task::Insert, offset_x(BLUE_SLOT_CUBE_POS, 0.003), placed));
        assert!(!check(Task::Insert, BLUE_SLOT_CUBE_POS, Contacts::default()), "not on tray");
        assert!(check(Task::Bring, offset_x(BLUE_COASTER_POS, 0.029), placed));
        assert!(!check(Task::Bring, offset_x(BLUE_COASTER_POS, 0.031), placed));
        let held = Contacts { blue_robot: true, ..placed };
        assert!(!check(Task::Bring, BLUE_COASTER_POS, held), "still held");
        let ee = scene().ee;
        assert!(check(Task::Reach, [ee[0], ee[1], ee[2] - 0.014], placed));
        assert!(!check(Task::Reach, [ee[0], ee[1], ee[2] - 0.016], placed));
    }

    #[test]
    fn stack_and_unstack_need_the_right_contacts() {
        let mut facts = scene().facts(STILL);
        let on_green = Contacts { blue_green: true, ..Contacts::default() };
        for (contacts, expected) in [
            (on_green, true),
            (Contacts::default(), false),
            (Contacts { blue_tray: true, ..on_green }, false),
            (Contacts { blue_robot: true, ..on_green }, false),
            (Contacts { green_tray: true, ..on_green }, true),
        ] {
            facts.contacts = contacts;
            assert_eq!(condition(Task::Stack, &facts), expected, "{contacts:?}");
            assert_eq!(condition(Task::UnstackStack, &facts), expected, "{contacts:?}");
        }
        facts.contacts = Contacts::default();
        assert!(!condition(Task::Unstack, &facts), "not touching the tray");
        facts.contacts = Contacts { green_tray: true, ..Contacts::default() };
        assert!(condition(Task::Unstack, &facts));
        facts.contacts.green_robot = true;
        assert!(!condition(Task::Unstack, &facts), "still held");
        let mut raised = scene().green_z(0.149).facts(STILL);
        raised.contacts.green_tray = true;
        assert!(!condition(Task::Unstack, &raised), "not resting");
    }

    #[test]
    fn open_and_close_need_sign_proximity_and_low_speed() {
        let near = scene().ee([0.05, 0.5, 0.2]); // 5.5 cm above blue
        let close = [0.0, 0.0, 0.0, 0.5];
        assert!(condition(Task::OpenGripper, &near.facts(OPEN)));
        assert!(!condition(Task::CloseGripper, &near.facts(OPEN)));
        assert!(condition(Task::CloseGripper, &near.facts(close)));
        assert!(!condition(Task::CloseGripper, &near.facts(STILL)), "a3 == 0 is not > 0");
        assert!(!condition(Task::OpenGripper, &near.facts(STILL)));
        let far = near.ee([0.05, 0.5, RESTING_CUBE_Z + 0.11]);
        assert!(!condition(Task::OpenGripper, &far.facts(OPEN)));
        assert!(condition(Task::OpenGripper, &scene().ee([-0.05, 0.5, 0.2]).facts(OPEN)), "green");
        let fast = Scene { ee_vel: [0.09, 0.0, 0.0], ..near };
        assert!(!condition(Task::OpenGripper, &fast.facts(OPEN)));
    }

    #[test]
    fn reach_reward_with_unstack_and_limit_penalties() {
        let tanh_term = 1.0 - 0.5f32.tanh(); // d = 5 cm
        let base = scene().ee([0.05, 0.5, RESTING_CUBE_Z + 0.05]);
        assert_close(base.reward(Task::Reach, STILL), tanh_term);
        for (green_z, penalty) in [(0.1445, 0.0), (0.1455, 0.0), (0.1435, -0.1), (0.1465, -0.1)] {
            assert_close(base.green_z(green_z).reward(Task::Reach, STILL), tanh_term + penalty);
        }
        // Within 5 mm of x max: only outward x pushes count, clipped to 1.
        let at_x_max = scene().ee([0.148, 0.5, 0.25]).blue([0.148, 0.5, 0.2]);
        assert_close(at_x_max.reward(Task::Reach, [0.5, 0.0, 0.0, 0.0]), tanh_term - 0.05);
        assert_close(at_x_max.reward(Task::Reach, [-0.5, 0.0, 0.0, 0.0]), tanh_term);
        assert_close(at_x_max.reward(Task::Reach, [1.0, 0.0, -1.0, 0.0]), tanh_term - 0.1);
        // At y min and z min together: both outward pushes add up.
        let at_corner = scene().ee([0.0, 0.352, 0.147]).blue([0.0, 0.402, 0.147]);
        assert_close(at_corner.reward(Task::Reach, [0.0, -1.0, -0.5, 0.0]), tanh_term - 0.15);
    }

    #[test]
    fn stack_reward_hand_computed() {
        let stacked_blue = [-0.05, 0.5, RESTING_CUBE_Z + 0.0455]; // 4.5 mm above the goal
        let stacked = scene().blue(stacked_blue).ee(offset_x(stacked_blue, 0.02)).fingers(0.55);
        // 1.5 (at goal) + 0.5 (settled, arm away 2/4 cm) + 0.007 (buggy clip) + 2 (opening).
        let mut facts = stacked.facts(OPEN);
        facts.obs = scene().obs(); // Stack reads the pre-step observation
        assert_close(reward(Task::Stack, &facts), 4.007);
        assert_close(reward(Task::UnstackStack, &facts), 4.007);
        // Grasping blue on the tray: only the 0.1 grasp bonus, and only when commanding up.
        let grasp = scene().ee([0.05, 0.5, 0.15]).fingers(0.55);
        assert_close(grasp.reward(Task::Stack, [0.0, 0.0, 0.5, 1.0]), 0.1);
        assert_close(grasp.reward(Task::Stack, [0.0, 0.0, 0.05, 1.0]), 0.0);
        // EE beyond R and green off the tray: all gated off but the unstack penalty.
        let far = stacked.ee([0.1, 0.6, 0.28]).green_z(0.2);
        assert_close(far.reward(Task::Stack, OPEN), -0.1);
    }

    #[test]
    fn bring_and_insert_rewards_hand_computed() {
        let near_goal = |goal: Vec3, dx: f32, ee_dz: f32| {
            let blue = offset_x(goal, dx);
            scene().blue(blue).ee([blue[0], blue[1], blue[2] + ee_dz])
        };
        // Inside 2 cm: 1.5, plus 0.3 × (2 cm / 4 cm) when opening.
        assert_close(near_goal(BLUE_BRING_GOAL, 0.01, 0.02).reward(Task::Bring, OPEN), 1.65);
        assert_close(near_goal(BLUE_BRING_GOAL, 0.01, 0.02).reward(Task::Bring, STILL), 1.5);
        let outside = near_goal(BLUE_BRING_GOAL, 0.05, 0.02);
        assert_close(outside.reward(Task::Bring, OPEN), 1.0 - 0.5f32.tanh());
        // EE beyond R: the bring term is gated off, the brought bonus is not (quirk).
        assert_close(near_goal(BLUE_BRING_GOAL, 0.0, 0.12).reward(Task::Bring, OPEN), 0.3);
        let inserted = near_goal(BLUE_SLOT_CUBE_POS, 0.0005, 0.04);
        assert_close(inserted.reward(Task::Insert, OPEN), 1.8);
        let not_inserted = near_goal(BLUE_SLOT_CUBE_POS, 0.002, 0.04);
        assert_close(not_inserted.reward(Task::Insert, OPEN), 1.0 - 0.02f32.tanh());
    }

    #[test]
    fn lift_reward_is_piecewise_in_height_and_gated_by_fingers() {
        let lift = |height: f32, fingers: f32, up: f32| {
            let blue = [0.05, 0.5, RESTING_CUBE_Z + height];
            scene().blue(blue).ee(blue).fingers(fingers).reward(Task::Lift, [0.0, 0.0, up, 1.0])
        };
        // Lift term + 0.1 (d ≤ R) + 0.3 (in hand, fingers in (0.4, 0.7), high or rising).
        assert_close(lift(0.04, 0.55, 0.0), 0.5 + 0.1 + 0.3);
        assert_close(lift(0.1, 0.55, 0.0), 1.5 + 0.1 + 0.3);
        assert_close(lift(0.003, 0.55, 0.0), 0.1);
        assert_close(lift(0.003, 0.55, 0.5), 0.1 + 0.3);
        assert_close(lift(0.04, 0.72, 0.0), 0.5 + 0.1);
        assert_close(lift(0.04, 0.9, 0.0), 0.1);
    }

    #[test]
    fn move_reward_uses_blue_speed_and_blue_acceleration_only() {
        let moving = Scene { blue_vel: [0.1, 0.0, 0.0], ..scene() };
        let mut facts = moving.ee([0.05, 0.5, 0.165]).facts(STILL);
        (facts.blue_acc, facts.green_acc) = ([1.0, 0.0, 0.0], [50.0, 0.0, 0.0]);
        assert_close(reward(Task::MoveObject, &facts), 5.0 * 0.1 + 0.1 - 0.1 * 1.0);
        facts.blue_acc = [2.0, 0.0, 0.0]; // clipped to 1.5
        assert_close(reward(Task::MoveObject, &facts), 5.0 * 0.1 + 0.1 - 0.1 * 1.5);
        let mut facts = moving.ee([0.05, 0.5, 0.195]).facts(STILL); // 5 cm: not at blue
        facts.blue_acc = [2.0, 0.0, 0.0];
        assert_close(reward(Task::MoveObject, &facts), 0.1);
    }

    #[test]
    fn open_close_and_unstack_rewards() {
        let near = scene().ee([0.05, 0.5, 0.2]);
        let open_moving = [0.6, 0.0, 0.8, -1.0]; // ‖a_xyz‖ = 1
        assert_close(near.reward(Task::OpenGripper, open_moving), 0.5);
        assert_close(near.reward(Task::CloseGripper, open_moving), -0.5);
        assert_close(near.reward(Task::CloseGripper, STILL), 0.0);
        assert_close(scene().reward(Task::OpenGripper, open_moving), 0.0);
        let over_green = scene().ee([-0.05, 0.5, 0.2]);
        assert_close(over_green.reward(Task::Unstack, STILL), 1.1);
        assert_close(over_green.green_z(0.19).reward(Task::Unstack, STILL), 0.1);
        let far = over_green.green_z(0.19).ee([0.1, 0.6, 0.28]);
        assert_close(far.reward(Task::Unstack, STILL), 0.0);
    }
}
