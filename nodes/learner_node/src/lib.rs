//! `lfgp-learner-node`: the learner as a ROS 2 node, and whole experiments in one process.
//!
//! - [`settings`]: the learner's parameters (node `learner`) and the checked [`RunSettings`].
//! - [`experts`]: expert buffers from demonstration bags, or collected first with the scripted
//!   experts into a bag when none is given (so a run always learns from a bag).
//! - [`experiment`]: a whole run in one process (environment, scheduler, actor, learner and
//!   evaluation stepped together, the reference's synchronous schedule), used by
//!   `lfgp launch` in its in-process mode and by the quick start.
//! - [`report`]: the evaluation actor of a run: evaluates each actor it is given, appends
//!   `eval.csv`, redraws the learning curves and writes the per-task table.
//! - [`node`]: the `learner_node` over DDS: observations and commands from one or many actors
//!   joined into transitions ([`lfgp_learner::transitions`]), updates at the configured
//!   update-to-data ratio, `policy_checkpoint` and `eval` out, run checkpoints for restarts.
#![warn(missing_docs)]

pub mod experiment;
pub mod experts;
pub mod node;
pub mod report;
pub mod settings;

pub use settings::{RunSettings, param_specs};
