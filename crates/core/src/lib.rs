//! The facts every lfgp crate shares, each declared once: the task vocabulary and the task list of
//! every main task ([`tasks`]), the 59-D observation layout ([`observation`]), the 4-D action
//! layout ([`action`]), the episode length and the scheduler period ([`episode`]), and the small
//! progress interface long work in a core reports through ([`progress`]).
//!
//! This crate has no dependencies, so the networks, the bag codec and the experts can use the
//! environment's vocabulary without linking the physics engine.
#![warn(missing_docs)]

pub mod action;
pub mod episode;
pub mod observation;
pub mod progress;
pub mod tasks;

pub use action::ACTION_DIM;
pub use episode::{EPISODE_STEPS, SCHEDULER_PERIOD};
pub use observation::{OBS_DIM, ROW_DIM};
pub use progress::Progress;
pub use tasks::Task;
