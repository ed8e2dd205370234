//! The LfGP play environment: a Franka Panda over a tray with sloped walls, two 4 cm blocks
//! (blue, green), two zones over 4.1 cm insertion slots, simulated with rapier3d.
#![warn(missing_docs)]

pub mod batch;
mod env;
mod error;
pub mod layout;
pub mod motion;
pub mod node;
pub mod render;
pub mod robot;
pub mod scene;
pub mod tasks;
pub mod world;

pub use env::{EnvConfig, PlayEnv, ResetVariant, StepResult, TaskStatus, ACTION_STEP, EPISODE_STEPS};
pub use error::{Result, SimError};
pub use layout::OBS_DIM;
pub use tasks::Task;
