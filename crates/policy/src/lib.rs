//! `lfgp-policy` owns the multitask actor (a policy head per task, tanh-squashed Gaussian,
//! deterministic `tanh(mean)` in evaluation) and every intention scheduler of the paper
//! (weighted random, weighted random + handcrafted, learned Q-table, conditional, fixed,
//! recycle; 45-step period), as a library that knows nothing of ROS: [`PolicyActor`] acts, the
//! schedulers pick the intention, [`MainTaskReward`] gives the learned scheduler its rewards. The
//! `lfgp-policy-node` crate is its ROS 2 adapter (`policy_node`).
//!
//! Networks (candle, CPU by default; the `cuda` feature adds candle's CUDA backend):
//! - [`MultitaskActorCritic`]: LfGP's shared trunk, per-task policy heads and twin Q heads;
//! - [`DacNets`]: the single-task DAC baseline's separate policy and Q networks;
//! - [`SquashedGaussian`]: the tanh-squashed Gaussian both output;
//! - [`Noise`]: the seeded, checkpointable host RNG every stochastic draw comes from.
#![warn(missing_docs)]

mod actor;
mod actor_critic;
mod dac_nets;
mod device;
mod layers;
mod main_task_reward;
mod noise;
pub mod obs_norm;
pub mod schedulers;
mod squashed_gaussian;

pub use actor::{ActorLayout, PolicyActor, check_single_task_scheduler};
pub use actor_critic::{ActorCritic, ActorCriticConfig, LayerTensors, MultitaskActorCritic, NetworkTensors, StackTensors};
pub use dac_nets::{DacNets, DacNetsConfig};
pub use device::select_device;
pub use layers::{
    Activation, HEAD_INDEX, HeadStack, HostFloat, HostMat, Linear, Mlp, StackedLinear, Weights, add_row, gather_heads, host_matmul,
    host_matmul_strided, mul_row, multiply_adds_on_this_thread, split_heads, tanh, tanh_f32_in_place, with_matmul_threads,
};
pub use main_task_reward::MainTaskReward;
pub use noise::{Noise, NoiseState};
pub use obs_norm::ObsNormalizer;
pub use squashed_gaussian::{HALF_LOG_TWO_PI, MIN_STD, SquashedGaussian, SquashedSample, softplus};
