//! Update batches drawn from a stream of their own, so they do not depend on the learner.

use candle_core::{DType, Device, Tensor};
use lfgp_learner::{DiscBatch, NetworkSizes, SacBatch, UpdateMetrics};
use lfgp_policy::Noise;

/// A SAC batch and a discriminator batch of `rows` rows for `tasks` tasks from stream `seed`:
/// normal observations whose last column is the absorbing flag, set on row `absorbing_row`
/// alone (so the zeroing path runs), and actions uniform in [−1, 1].
pub fn batches(seed: u64, sizes: NetworkSizes, tasks: usize, rows: usize, absorbing_row: usize, dtype: DType) -> (SacBatch, DiscBatch) {
    let mut g = Noise::from_seed(seed);
    let dev = Device::Cpu;
    let obs = |g: &mut Noise| {
        let o = g.normal((rows, sizes.obs_dim - 1), dtype, &dev).unwrap();
        let flag: Vec<f64> = (0..rows).map(|r| if r == absorbing_row { 1.0 } else { 0.0 }).collect();
        let flag = Tensor::from_vec(flag, (rows, 1), &dev).unwrap().to_dtype(dtype).unwrap();
        Tensor::cat(&[o, flag], 1).unwrap()
    };
    let act = |g: &mut Noise| g.uniform((rows, sizes.action_dim), dtype, &dev).unwrap().affine(2.0, -1.0).unwrap();
    let sac = SacBatch { obs: obs(&mut g), action: act(&mut g), next_obs: obs(&mut g) };
    let disc = DiscBatch {
        policy_obs: obs(&mut g),
        policy_action: act(&mut g),
        expert_obs: (0..tasks).map(|_| obs(&mut g)).collect(),
        expert_action: (0..tasks).map(|_| act(&mut g)).collect(),
    };
    (sac, disc)
}

/// Every scalar of an update's metrics, SAC part first.
pub fn metrics(m: &UpdateMetrics) -> [f64; 12] {
    let s = &m.sac;
    [
        s.critic_loss,
        s.policy_loss,
        s.alpha_loss,
        s.alpha_mean,
        s.log_prob_mean,
        s.q_mean,
        s.critic_grad_norm,
        s.policy_grad_norm,
        m.disc_bce,
        m.disc_gradient_penalty,
        m.disc_expert_accuracy,
        m.reward_mean,
    ]
}
