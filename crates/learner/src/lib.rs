//! `lfgp-learner`: the LfGP learning core, ROS-free.
//!
//! - [`Learner`] ([`LfgpLearner`], [`DacLearner`]): networks, target critic, discriminator,
//!   temperatures, optimizers, noise RNG and counters, with [`Learner::update`] (discriminator
//!   step, rewards = raw logits of the stepped discriminator, SAC-X step) and exact checkpoints
//!   ([`Learner::save`], [`Learner::load`], [`Learner::restore`]).
//! - [`SacState`]: the SAC-X intention update of the original code for any
//!   [`lfgp_policy::ActorCritic`]; on the CPU its losses and gradients come from one fused host
//!   pass over the networks' storage (`sac_host`, checked against the autograd path), elsewhere
//!   from candle's autograd.
//! - [`Discriminator`]: the multitask tanh discriminator, BCE in softplus form and the two-sided
//!   per-element gradient penalty with an analytic input gradient.
//! - [`Adam`], [`polyak_update`]: the optimizer (coupled or decoupled weight decay, per-group
//!   clipping, in place on the CPU) and target averaging.
//! - [`replay`]: replay and per-task expert buffers (observations stored once per chain, 264.67
//!   bytes per transition at 360-step episodes) and the uniform, 0.95-final-biased and
//!   expert-mixed SAC samplers into plain `f32` batches.
//! - [`bc`]: multitask BC, single-task BC and BC with early stopping.
//! - [`cost`]: the matmul work (multiply-adds) of one LfGP, DAC or multitask BC update, counted
//!   from the layer sizes.
//! - [`six_state`]: the paper's six-state toy MDP (`lfgp toy six-state`).
//! - [`evaluation`]: the reference evaluation protocol in the in-process simulator (50
//!   deterministic episodes per task, ending at success), `eval.csv` and learning-curve PNGs.
//!
//! An update runs on as many threads as [`Learner::set_threads`] gives it: the batch's rows are
//! cut into one part per thread, and the parts' gradients summed (deterministic for a given
//! thread count; one thread runs the whole batch).
//!
//! All randomness (policy samples, interpolation weights, batch indices) comes from the
//! learner's seeded ChaCha8 stream ([`Learner::noise`]), never from candle's RNG, so a run
//! resumed from a checkpoint continues bit for bit on the CPU.
#![warn(missing_docs)]

mod checkpoint;
mod discriminator;
mod error;
mod learner;
mod optimizer;
mod sac;
mod sac_host;

pub use checkpoint::{CheckpointState, STATE_FILE, TENSORS_FILE};
pub use discriminator::{Discriminator, DiscriminatorConfig, DiscriminatorGrads, DiscriminatorLoss};
pub use error::{LearnerError, Result};
pub use learner::{
    Counters, DacLearner, DiscBatch, Learner, LearnerConfig, LearnerNetworks, LfgpLearner, NetworkSizes, UpdateMetrics,
    zero_absorbing_actions,
};
pub use optimizer::{Adam, AdamConfig, StepReport, hard_update, polyak_update};
pub use sac::{ActorLosses, CriticLoss, SacBatch, SacConfig, SacMetrics, SacState, actor_losses, check_batch, critic_loss};

pub mod bc;
pub mod cost;
pub mod evaluation;
pub mod parallel;
pub mod replay;
pub mod six_state;
pub mod trainer;
pub mod transitions;
