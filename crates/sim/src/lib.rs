//! `lfgp-sim`: the paper's play environment — a Franka Panda over a tray with sloped walls, two
//! 4 cm blocks (blue, green) and two zones over 4.1 cm insertion slots — simulated with rapier3d,
//! as a library that knows nothing of ROS (the `lfgp-sim-node` crate is its ROS 2 adapter, the
//! `sim_node` executable).
//!
//! - [`robot`]: the Panda model from our own URDF, forward kinematics, Jacobian, f64 DLS IK;
//! - [`scene`]: every number of the scene, in the robot base frame;
//! - [`world`]: the rapier world (multibody arm, fingers, tray, blocks) and its sensing;
//! - [`layout`]: the 59-D observation and the invariants any driver's observation satisfies;
//! - [`tasks`]: success rules (hold and latching) and hand-crafted rewards of every task (the
//!   vocabulary itself is `lfgp_core::tasks`);
//! - [`PlayEnv`]: `reset(seed, variant) -> observation`, `step(action) -> (observation, status)`;
//! - [`batch`]: N environments stepped on T threads;
//! - [`scene_messages`]: the scene as the ROS messages a viewer needs (`lfgp_msgs` structs:
//!   joint states, tf, markers, URDF), built from a [`scene_messages::SceneState`];
//! - [`motion`]: scripted waypoint motions; [`trace`]: an episode's record for a picture
//!   (`lfgp-report` draws it).
//!
//! ```
//! use lfgp_sim::{EnvConfig, PlayEnv, ResetVariant};
//! let mut env = PlayEnv::new(EnvConfig::default(), 0).unwrap();
//! let obs = env.reset(3, ResetVariant::Default);
//! let next = env.step([0.0, 0.0, -1.0, -1.0]).unwrap(); // 1 cm down, gripper open
//! assert!(next.observation[2] < obs[2]);
//! assert_eq!(next.status.tasks.len(), 6); // the Stack task list
//! ```
#![warn(missing_docs)]

pub mod batch;
mod env;
mod error;
pub mod layout;
pub mod motion;
pub mod robot;
pub mod scene;
pub mod scene_messages;
pub mod tasks;
pub mod trace;
pub mod world;

pub use env::{ACCELERATION_INTERVAL, ACTION_STEP, EPISODE_STEPS, EnvConfig, PlayEnv, ResetVariant, StepResult, TaskStatus};
pub use error::{Result, SimError};
pub use layout::OBS_DIM;
pub use tasks::Task;
