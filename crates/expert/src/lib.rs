//! `lfgp-expert` owns the expert side of guided play: scripted controllers that solve every
//! task from the observation alone, with optional Gaussian action noise for diverse data.
//!
//! - [`scene_view`]: the 59-D observation decoded (tool, fingers, block poses, yaw, footprints);
//! - [`motion`]: the position servo and the gripper's geometry;
//! - [`skills`]: grasp, carry, release, hover, push, sweep — closed-loop state machines;
//! - [`planning`]: where fingers can go down, clearing pushes, free spots on the tray;
//! - [`experts`]: one expert per task ([`expert_for`]), behind the [`Expert`] trait;
//! - [`evaluation`]: the reference expert-data episode protocol and [`measure_success`].
//!
//! - [`guide`]: guided play, the reference protocol and free play, over any environment and demonstrator;
//! - [`scripted`]: the experts as the guide's demonstrator; [`collect`]: in-process collection into a bag.
//!
//! This crate knows nothing of ROS. The `lfgp-teleop-expert` crate runs the guide against a live
//! environment over DDS, puts a person at the keyboard in the demonstrator's place, and holds the
//! collection's command line (`teleop_expert`, `lfgp expert`).
#![warn(missing_docs)]

pub mod collect;
pub mod evaluation;
pub mod experts;
pub mod guide;
pub mod motion;
pub mod planning;
pub mod scene_view;
pub mod scripted;
pub mod skills;

pub use evaluation::{EpisodeOutcome, EpisodeProtocol, measure_success};
pub use experts::{ActionNoise, DEFAULT_NOISE, Expert, NoisyExpert, SkillExpert, SkillPolicy, expert_for};
pub use scene_view::{Block, Observation, SceneView};
