//! The environment a learner or an expert sees: `reset(seed, variant) -> observation`,
//! `step(action) -> (observation, task status)`, at 20 Hz, 360 steps per episode.
//!
//! Control follows the reference: an action in [-1, 1]⁴ moves the *desired* tool position
//! open-loop by 1 cm per step per unit on each axis, clipped to the EE box, with the tool held
//! pointing down; our IK turns it into joint targets, which the physics steps interpolate. The
//! gripper closes for `grip ≥ 0` and opens for `grip < 0`.

use crate::layout::{self, OBS_DIM};
use crate::robot::{ARM_DOF, IkConfig, PandaModel, RESET_JOINTS, solve_ik, tool_target};
use crate::scene::*;
use crate::tasks::{Contacts, StepFacts, Task, TaskTracker, task_list};
use crate::world::{BlockState, PhysicsConfig, SimWorld};
use crate::{Result, SimError};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

pub use lfgp_core::EPISODE_STEPS;
/// Metres the tool target moves per control step for a unit translation command.
pub const ACTION_STEP: f64 = lfgp_core::action::TRANSLATION_STEP;

/// How blocks are placed at reset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ResetVariant {
    /// Both blocks dropped independently in the 15 × 15 cm square (Stack, Bring, Insert).
    #[default]
    Default,
    /// Green dropped on blue (Unstack-Stack).
    UnstackStack,
}

impl ResetVariant {
    /// Parses the contract's variant strings: `""` or `"unstack_stack"`.
    pub fn parse(text: &str) -> Result<ResetVariant> {
        match text {
            "" | "default" => Ok(ResetVariant::Default),
            "unstack_stack" => Ok(ResetVariant::UnstackStack),
            other => Err(SimError::UnknownVariant(other.to_string())),
        }
    }

    /// The variant a main task's episodes reset with: green on blue for Unstack-Stack, the
    /// default for every other task (the original's `PandaPlayInsertTrayUnstackStack` environment).
    pub fn of_main_task(main: Task) -> ResetVariant {
        if main == Task::UnstackStack { ResetVariant::UnstackStack } else { ResetVariant::Default }
    }

    /// The contract's name (`""` for the default).
    pub fn name(self) -> &'static str {
        match self {
            ResetVariant::Default => "",
            ResetVariant::UnstackStack => "unstack_stack",
        }
    }
}

/// Settings of one environment.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvConfig {
    /// Physics settings.
    pub physics: PhysicsConfig,
    /// The task list judged every step (index 2 is the main task); Stack's by default.
    pub tasks: Vec<Task>,
    /// Episode length in control steps; 360 by default.
    pub episode_steps: u32,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig { physics: PhysicsConfig::default(), tasks: task_list(Task::Stack), episode_steps: EPISODE_STEPS }
    }
}

/// Success and reward of every task after a step.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskStatus {
    /// The tasks, in the configured order.
    pub tasks: Vec<Task>,
    /// Latched success per task.
    pub success: Vec<bool>,
    /// Hand-crafted dense reward per task.
    pub reward: Vec<f32>,
}

/// What a step returns.
#[derive(Clone, Debug, PartialEq)]
pub struct StepResult {
    /// The observation after the step.
    pub observation: [f32; OBS_DIM],
    /// Step index of that observation within the episode (1 after the first step).
    pub step: u32,
    /// True when the episode's time limit is reached with this observation.
    pub truncated: bool,
    /// Task success and rewards.
    pub status: TaskStatus,
    /// Whether the action had to be clipped into [-1, 1].
    pub clipped: bool,
}

/// One LfGP play environment.
pub struct PlayEnv {
    cfg: EnvConfig,
    model: Arc<PandaModel>,
    ik: IkConfig,
    world: SimWorld,
    variant: ResetVariant,
    desired_tcp: Vector3<f64>,
    q_command: [f64; ARM_DOF],
    gripper_closed: bool,
    finger_history: [[f32; 2]; 2],
    observation: [f32; OBS_DIM],
    step: u32,
    tracker: TaskTracker,
    rng: ChaCha8Rng,
    block_acceleration: [Vector3<f64>; 2],
}

fn uniform(rng: &mut ChaCha8Rng, centre: f64, half: f64) -> f64 {
    centre + rng.random_range(-half..=half)
}

fn block_pose(xy: [f64; 2], z: f64, yaw: f64) -> Isometry3<f64> {
    // The reference spawns every cube upside down (a quaternion-order quirk): euler (π, 0, yaw).
    Isometry3::from_parts(Translation3::new(xy[0], xy[1], z), UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, yaw))
}

impl PlayEnv {
    /// Creates an environment and resets it with `seed` and the default variant.
    pub fn new(cfg: EnvConfig, seed: u64) -> Result<PlayEnv> {
        let model = Arc::new(PandaModel::load()?);
        Ok(Self::with_model(cfg, model, seed))
    }

    /// Like [`PlayEnv::new`], sharing an already parsed robot model.
    pub fn with_model(cfg: EnvConfig, model: Arc<PandaModel>, seed: u64) -> PlayEnv {
        let blocks = [block_pose([0.05, 0.5], BLOCK_REST_Z, 0.0), block_pose([-0.05, 0.5], BLOCK_REST_Z, 0.0)];
        let world = SimWorld::new(&cfg.physics, &model, &RESET_JOINTS, blocks);
        let tracker = TaskTracker::new(cfg.tasks.clone());
        let mut env = PlayEnv {
            cfg,
            model,
            ik: IkConfig::default(),
            world,
            variant: ResetVariant::Default,
            desired_tcp: Vector3::zeros(),
            q_command: RESET_JOINTS,
            gripper_closed: false,
            finger_history: [[1.0; 2]; 2],
            observation: [0.0; OBS_DIM],
            step: 0,
            tracker,
            rng: ChaCha8Rng::seed_from_u64(seed),
            block_acceleration: [Vector3::zeros(); 2],
        };
        env.reset(seed, ResetVariant::Default);
        env
    }

    /// Starts a new episode: a fresh world, the EE at a random pose in a 15 × 15 × 6 cm box, the
    /// blocks dropped at random and settled. The same seed gives the same episode, bit for bit.
    pub fn reset(&mut self, seed: u64, variant: ResetVariant) -> [f32; OBS_DIM] {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.variant = variant;
        let rng = &mut self.rng;
        let ee = Point3::new(
            uniform(rng, RESET_EE_CENTRE[0], RESET_EE_HALF_RANGE[0]),
            uniform(rng, RESET_EE_CENTRE[1], RESET_EE_HALF_RANGE[1]),
            uniform(rng, RESET_EE_CENTRE[2], RESET_EE_HALF_RANGE[2]),
        );
        let mut block_xy = || {
            [rng.random_range(RESET_BLOCK_XY[0][0]..=RESET_BLOCK_XY[0][1]), rng.random_range(RESET_BLOCK_XY[1][0]..=RESET_BLOCK_XY[1][1])]
        };
        let blue_xy = block_xy();
        let green_xy = block_xy();
        let (blue_yaw, green_yaw) = (rng.random_range(0.0..std::f64::consts::TAU), rng.random_range(0.0..std::f64::consts::TAU));
        let (green_xy, green_z) = match variant {
            ResetVariant::Default => (green_xy, RESET_BLOCK_DROP_Z),
            ResetVariant::UnstackStack => (blue_xy, RESET_BLOCK_DROP_Z + RESET_STACK_OFFSET_Z),
        };
        let blocks = [block_pose(blue_xy, RESET_BLOCK_DROP_Z, blue_yaw), block_pose(green_xy, green_z, green_yaw)];

        let solution = solve_ik(&self.model, &tool_target(ee), &RESET_JOINTS, &RESET_JOINTS, &IkConfig { max_iterations: 200, ..self.ik });
        self.q_command = solution.q;
        self.world = SimWorld::new(&self.cfg.physics, &self.model, &solution.q, blocks);
        self.gripper_closed = false;
        self.world.set_gripper(false);
        let settle_steps = (RESET_SETTLE_S / self.cfg.physics.dt).round() as usize;
        for _ in 0..settle_steps {
            self.world.step();
        }
        self.desired_tcp = ee.coords;
        self.step = 0;
        self.tracker.reset();
        self.block_acceleration = [Vector3::zeros(); 2];
        let fingers = self.finger_readings();
        self.finger_history = [fingers, fingers];
        self.observation = self.compose_observation(fingers);
        self.observation
    }

    fn finger_readings(&self) -> [f32; 2] {
        let travel = self.world.finger_travel();
        let q = self.world.finger_positions();
        [(q[0] / travel).clamp(0.0, 1.0) as f32, (q[1] / travel).clamp(0.0, 1.0) as f32]
    }

    /// Advances one control step. Non-finite actions are rejected (the caller decides what to
    /// do instead); values outside [-1, 1] are clipped and reported.
    pub fn step(&mut self, action: [f32; 4]) -> Result<StepResult> {
        if action.iter().any(|a| !a.is_finite()) {
            return Err(SimError::NonFiniteAction(action));
        }
        let clipped_action = action.map(|a| a.clamp(-1.0, 1.0));
        let clipped = clipped_action != action;
        let obs_before = self.observation;

        // Open-loop desired position, clipped to the EE box.
        for axis in 0..3 {
            let [lo, hi] = EE_LIMITS[axis];
            self.desired_tcp[axis] = (self.desired_tcp[axis] + ACTION_STEP * clipped_action[axis] as f64).clamp(lo, hi);
        }
        let target = tool_target(Point3::from(self.desired_tcp));
        let q_start = self.q_command;
        let q_goal = solve_ik(&self.model, &target, &q_start, &RESET_JOINTS, &self.ik).q;
        self.gripper_closed = lfgp_core::action::closes(clipped_action[lfgp_core::action::GRIP]);
        self.world.set_gripper(self.gripper_closed);

        let n = self.cfg.physics.steps_per_control;
        let control_dt = self.cfg.physics.control_dt();
        let qd: [f64; ARM_DOF] = std::array::from_fn(|i| (q_goal[i] - q_start[i]) / control_dt);
        // The blocks' velocities before every physics step and after the last, for the
        // acceleration below.
        let mut velocities = Vec::with_capacity(n + 1);
        velocities.push(self.block_velocities());
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let q: [f64; ARM_DOF] = std::array::from_fn(|i| q_start[i] + (q_goal[i] - q_start[i]) * s);
            self.world.set_arm_targets(&q, &qd);
            self.world.step();
            velocities.push(self.block_velocities());
        }
        self.block_acceleration = block_accelerations(&velocities, self.cfg.physics.dt);
        self.q_command = q_goal;
        self.step += 1;

        let fingers = self.finger_readings();
        self.finger_history = [self.finger_history[1], self.observation_fingers()];
        self.observation = self.compose_observation(fingers);
        let touching = self.world.touching();
        let facts = StepFacts {
            obs_before,
            obs: self.observation,
            action: clipped_action,
            contacts: Contacts {
                blue_green: touching.blue_green,
                blue_tray: touching.blue_tray,
                blue_robot: touching.blue_robot,
                green_tray: touching.green_tray,
                green_robot: touching.green_robot,
            },
            blue_acc: self.block_acceleration[0].map(|a| a as f32).into(),
            green_acc: self.block_acceleration[1].map(|a| a as f32).into(),
        };
        let (success, reward) = self.tracker.update(&facts);
        Ok(StepResult {
            observation: self.observation,
            step: self.step,
            truncated: self.step >= self.cfg.episode_steps,
            status: TaskStatus { tasks: self.tracker.tasks().to_vec(), success, reward },
            clipped,
        })
    }

    fn block_velocities(&self) -> [Vector3<f64>; 2] {
        [self.world.block(0).linvel, self.world.block(1).linvel]
    }

    fn observation_fingers(&self) -> [f32; 2] {
        [self.observation[layout::GRIP.start], self.observation[layout::GRIP.start + 1]]
    }

    fn compose_observation(&self, fingers: [f32; 2]) -> [f32; OBS_DIM] {
        let tcp = self.world.tcp_pose().translation.vector;
        let vel = self.world.tcp_velocity();
        let blocks = [self.world.block(0), self.world.block(1)];
        let (force, torque) = self.world.wrist_wrench();
        layout::compose(&layout::ObservationParts {
            ee_position: tcp,
            ee_velocity: vel,
            fingers,
            finger_history: self.finger_history,
            blocks: blocks.map(|b| (b.position, self.block_orientation(&b), b.linvel, b.angvel)),
            zones: [Vector3::from(ZONE_CENTRES[0]), Vector3::from(ZONE_CENTRES[1])],
            force,
            torque,
        })
    }

    fn block_orientation(&self, block: &BlockState) -> UnitQuaternion<f64> {
        match self.variant {
            ResetVariant::Default => block.rotation,
            ResetVariant::UnstackStack => layout::canonical_cube_rotation(&block.rotation),
        }
    }

    /// Teleports a block (0 blue, 1 green) to a pose, at rest, and refreshes the observation.
    /// For scenario set-up and tests; learning never needs it.
    pub fn set_block_pose(&mut self, index: usize, pose: &Isometry3<f64>) {
        self.world.set_block_pose(index, pose);
        let fingers = self.finger_readings();
        self.observation = self.compose_observation(fingers);
    }

    /// The current observation.
    pub fn observation(&self) -> &[f32; OBS_DIM] {
        &self.observation
    }

    /// Steps taken in this episode.
    pub fn step_index(&self) -> u32 {
        self.step
    }

    /// The reset variant of this episode.
    pub fn variant(&self) -> ResetVariant {
        self.variant
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The simulated world (for visualisation and tests).
    pub fn world(&self) -> &SimWorld {
        &self.world
    }

    /// The robot model.
    pub fn model(&self) -> &PandaModel {
        &self.model
    }

    /// Whether the gripper is being driven closed.
    pub fn gripper_closed(&self) -> bool {
        self.gripper_closed
    }

    /// The arm joint targets of the last step (rad).
    pub fn commanded_joints(&self) -> [f64; ARM_DOF] {
        self.q_command
    }

    /// The desired (commanded) tool position.
    pub fn desired_tcp(&self) -> Vector3<f64> {
        self.desired_tcp
    }
}

/// The interval of the blocks' acceleration finite difference (s): the original environment
/// (`manipulator_learning`, PyBullet with `time_step=0.01`) differences the velocity against the
/// one a physics substep earlier. Independent of this simulator's own time step.
pub const ACCELERATION_INTERVAL: f64 = 0.01;

/// `(v(t) − v(t − ACCELERATION_INTERVAL)) / ACCELERATION_INTERVAL` for each block at the end of a
/// control step, from `velocities` sampled every `dt` (the first before the control step's first
/// physics step, the last after its last). The earlier velocity is interpolated linearly
/// between the two samples around it (1/160 s steps: 1.6 steps back); a control step shorter
/// than the interval differences over the whole step instead.
fn block_accelerations(velocities: &[[Vector3<f64>; 2]], dt: f64) -> [Vector3<f64>; 2] {
    let last = velocities.len() - 1;
    let steps_back = (ACCELERATION_INTERVAL / dt).min(last as f64);
    if steps_back <= 0.0 {
        return [Vector3::zeros(); 2];
    }
    let whole = steps_back.floor() as usize;
    let frac = steps_back - whole as f64;
    let later = velocities[last - whole];
    let earlier = if frac > 0.0 { velocities[last - whole - 1] } else { later };
    let interval = steps_back * dt;
    std::array::from_fn(|b| {
        let v_back = later[b] + (earlier[b] - later[b]) * frac;
        (velocities[last][b] - v_back) / interval
    })
}

#[cfg(test)]
mod acceleration_tests {
    use super::*;

    fn samples(v: impl Fn(f64) -> f64, dt: f64, n: usize) -> Vec<[Vector3<f64>; 2]> {
        (0..=n).map(|k| [Vector3::new(v(k as f64 * dt), 0.0, 0.0), Vector3::new(0.0, 0.0, -v(k as f64 * dt))]).collect()
    }

    #[test]
    fn accelerations_difference_over_the_originals_interval() {
        // A velocity that jumps by 1 m/s 0.013 s before the end of the step (more than two
        // physics steps of 1/160 s back): neither a one-step difference nor a 0.01 s one sees
        // it; a jump 0.008 s before the end (between one and two steps back) is seen, spread
        // over the 0.01 s.
        let dt = 1.0 / 160.0;
        let end = 8.0 * dt;
        let jump_at = |t0: f64| move |t: f64| if t >= t0 { 1.0 } else { 0.0 };
        let a = block_accelerations(&samples(jump_at(end - 0.013), dt, 8), dt);
        assert_eq!(a[0], Vector3::zeros());
        let a = block_accelerations(&samples(jump_at(end - 0.008), dt, 8), dt);
        // Linear interpolation between the samples 1 and 2 steps back (0.4 of the way to 2).
        assert!((a[0].x - 0.6 / ACCELERATION_INTERVAL).abs() < 1e-9, "{a:?}");
        assert!((a[1].z + 0.6 / ACCELERATION_INTERVAL).abs() < 1e-9);
        // A uniform acceleration comes out exact at any time step.
        for dt in [1.0f64 / 160.0, 0.01, 1.0 / 240.0, 0.002] {
            let n = (0.05 / dt).round() as usize;
            let a = block_accelerations(&samples(|t| 3.0 * t, dt, n), dt);
            assert!((a[0].x - 3.0).abs() < 1e-9, "dt {dt}: {a:?}");
        }
        // A control step shorter than the interval: the difference over the whole step.
        let a = block_accelerations(&samples(|t| 2.0 * t, 0.004, 1), 0.004);
        assert!((a[0].x - 2.0).abs() < 1e-9);
    }
}
