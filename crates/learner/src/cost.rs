//! The matmul work of one update, counted from the layer sizes: the multiply-adds of every matrix
//! product the update runs, forward, backward and the gradient penalty's second-order pass, so
//! a timing can be set against the machine's arithmetic limit (`lfgp bench learner` prints
//! `gflop_per_update` = 2 × these / 10⁹). Element-wise work (activations, the optimizer, Polyak
//! averaging, sampling) is left out: on these sizes it is a few per cent of the flops.
//!
//! A layer `in → out` on `n` rows costs `n·in·out` forward; its backward forms the weight
//! gradient (`n·in·out`) only when its weights are trained by the loss, and the input gradient
//! (`n·in·out`) only when something below it needs one, as the layers' custom backward does
//! ([`lfgp_policy::Linear`]). The tests check every count against the multiply-adds that the
//! host matmul kernel actually ran ([`lfgp_policy::multiply_adds_on_this_thread`]).

use crate::learner::NetworkSizes;

/// `n` rows through an MLP of `widths` (`widths[0]` in, `widths.last()` out).
fn forward(n: u64, widths: &[usize]) -> u64 {
    widths.windows(2).map(|w| n * (w[0] * w[1]) as u64).sum()
}

/// What the backward through an MLP forms.
#[derive(Clone, Copy)]
enum Grad {
    /// The loss trains the weights (weight gradients of every layer); `input` says whether the
    /// MLP's input needs a gradient too.
    Weights { input: bool },
    /// Weights read detached; the gradient flows to the last `cols` input columns only (the
    /// actions of a critic read on detached features: the first layer's product is split).
    InputColumns(usize),
}

/// The backward through an MLP of `widths` on `n` rows.
fn backward(n: u64, widths: &[usize], grad: Grad) -> u64 {
    widths
        .windows(2)
        .enumerate()
        .map(|(i, w)| {
            let full = n * (w[0] * w[1]) as u64;
            match grad {
                Grad::Weights { input } => full + if i > 0 || input { full } else { 0 },
                Grad::InputColumns(cols) if i == 0 => n * (cols * w[1]) as u64,
                Grad::InputColumns(_) => full,
            }
        })
        .sum()
}

/// The discriminator step (the fused pass) on `n` policy rows and `n` expert rows per task, and
/// the reward logits on the SAC batch's `n` rows: widths `[obs + action, D, D, T]`.
fn discriminator(n: u64, sizes: &NetworkSizes, tasks: usize) -> u64 {
    let d = [sizes.obs_dim + sizes.action_dim, sizes.disc_hidden, sizes.disc_hidden, tasks];
    let t = tasks as u64;
    let (bce_rows, gp_rows) = ((t + 1) * n, t * n);
    let rows = bce_rows + gp_rows;
    let hidden = forward(1, &d[..3]); // d0·d1 + d1·d2
    let top = (d[2] * d[3]) as u64;
    // Forward of all rows, logits of the BCE rows; the penalty's input-gradient chain down
    // (one product a layer) and its backward up (two); the output layer's weight and input
    // gradients; the hidden layers' weight gradients and the input gradient of the upper one.
    rows * hidden + bce_rows * top + 3 * gp_rows * hidden + 2 * bce_rows * top + rows * hidden + rows * (d[1] * d[2]) as u64
}

/// One LfGP update ([`crate::LfgpLearner::update`]) on batches of `n` rows (the SAC batch, the
/// policy rows and every task's expert rows of the discriminator batch).
pub fn lfgp_update_multiply_adds(sizes: &NetworkSizes, n: usize) -> u64 {
    let (n, t) = (n as u64, sizes.tasks as u64);
    let (h, a) = (sizes.hidden, sizes.action_dim);
    let rewards = forward(n, &[sizes.obs_dim + a, sizes.disc_hidden, sizes.disc_hidden, sizes.tasks]);
    if !sizes.shared_trunk {
        // Every task's own networks on every row: DAC's SAC part once per task.
        return discriminator(n, sizes, sizes.tasks) + rewards + t * dac_sac_multiply_adds(sizes, n);
    }
    let trunk = [sizes.obs_dim, h, h];
    let policy = [h, h, 2 * a];
    let q = [h + a, h, 1];
    // Critic loss: the trunk on s' (detached and target) and on s; every policy head on s';
    // the target and the online twin Q heads. Backward: the online Q heads (their input, the
    // trunk's features, needs a gradient) and the trunk.
    let critic = 3 * forward(n, &trunk)
        + t * forward(n, &policy)
        + 4 * t * forward(n, &q)
        + 2 * t * backward(n, &q, Grad::Weights { input: true })
        + backward(n, &trunk, Grad::Weights { input: false });
    // Policy and α losses: detached trunk, the policy heads, the detached twin Q heads on the
    // sampled actions; backward through the Q heads to the actions, then the policy heads.
    let actor = forward(n, &trunk)
        + t * forward(n, &policy)
        + 2 * t * forward(n, &q)
        + 2 * t * backward(n, &q, Grad::InputColumns(a))
        + t * backward(n, &policy, Grad::Weights { input: false });
    discriminator(n, sizes, sizes.tasks) + rewards + critic + actor
}

/// One DAC update ([`crate::DacLearner::update`]): separate policy `[obs, H, H, 2A]` and twin Q
/// `[obs + A, H, H, 1]` networks, one task.
pub fn dac_update_multiply_adds(sizes: &NetworkSizes, n: usize) -> u64 {
    let rows = n as u64;
    let rewards = forward(rows, &[sizes.obs_dim + sizes.action_dim, sizes.disc_hidden, sizes.disc_hidden, 1]);
    discriminator(rows, sizes, 1) + rewards + dac_sac_multiply_adds(sizes, rows)
}

/// The SAC part (critic, policy and α losses) of one task's separate networks on `n` rows.
fn dac_sac_multiply_adds(sizes: &NetworkSizes, n: u64) -> u64 {
    let (h, a) = (sizes.hidden, sizes.action_dim);
    let policy = [sizes.obs_dim, h, h, 2 * a];
    let q = [sizes.obs_dim + a, h, h, 1];
    // The critic's input (s, a) needs no gradient: there is no trunk.
    let critic = forward(n, &policy) + 4 * forward(n, &q) + 2 * backward(n, &q, Grad::Weights { input: false });
    let actor = forward(n, &policy)
        + 2 * forward(n, &q)
        + 2 * backward(n, &q, Grad::InputColumns(a))
        + backward(n, &policy, Grad::Weights { input: false });
    critic + actor
}

/// One multitask BC update ([`crate::bc::BcLearner::update`]) with `n` rows of every task: per
/// task the trunk and that task's policy head, both trained.
pub fn multitask_bc_update_multiply_adds(sizes: &NetworkSizes, n: usize) -> u64 {
    let (n, t) = (n as u64, sizes.tasks as u64);
    let h = sizes.hidden;
    if !sizes.shared_trunk {
        let policy = [sizes.obs_dim, h, h, 2 * sizes.action_dim];
        return t * (forward(n, &policy) + backward(n, &policy, Grad::Weights { input: false }));
    }
    let trunk = [sizes.obs_dim, h, h];
    let policy = [h, h, 2 * sizes.action_dim];
    t * (forward(n, &trunk)
        + forward(n, &policy)
        + backward(n, &policy, Grad::Weights { input: true })
        + backward(n, &trunk, Grad::Weights { input: false }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bc::{BcConfig, BcLearner};
    use crate::replay::{ExpertBuffer, ExpertBuffers, ReplayBuffer};
    use crate::{DiscBatch, Learner, LearnerConfig, LearnerNetworks, SacBatch};
    use candle_core::{DType, Device};
    use lfgp_policy::{ActorCriticConfig, MultitaskActorCritic, Noise, multiply_adds_on_this_thread};

    /// Odd sizes, so that a width counted in the wrong place shows.
    fn sizes(tasks: usize) -> NetworkSizes {
        NetworkSizes { obs_dim: 60, action_dim: 4, hidden: 24, disc_hidden: 20, tasks, shared_trunk: true }
    }

    fn batches(sizes: &NetworkSizes, tasks: usize, n: usize) -> (SacBatch, DiscBatch) {
        let dev = Device::Cpu;
        let mut g = Noise::from_seed(3);
        let mut t = |w: usize| g.uniform((n, w), DType::F32, &dev).unwrap().affine(2.0, -1.0).unwrap();
        let sac = SacBatch { obs: t(sizes.obs_dim), action: t(sizes.action_dim), next_obs: t(sizes.obs_dim) };
        let disc = DiscBatch {
            policy_obs: t(sizes.obs_dim),
            policy_action: t(sizes.action_dim),
            expert_obs: (0..tasks).map(|_| t(sizes.obs_dim)).collect(),
            expert_action: (0..tasks).map(|_| t(sizes.action_dim)).collect(),
        };
        (sac, disc)
    }

    fn measured<M: LearnerNetworks>(sizes: NetworkSizes, n: usize) -> u64 {
        let mut learner = Learner::<M>::new(sizes, LearnerConfig::default(), 0, DType::F32, &Device::Cpu).unwrap();
        let (sac, disc) = batches(&sizes, sizes.tasks, n);
        learner.update(&sac, &disc).unwrap(); // the first update allocates; count the second
        let before = multiply_adds_on_this_thread();
        learner.update(&sac, &disc).unwrap();
        multiply_adds_on_this_thread() - before
    }

    #[test]
    fn lfgp_count_is_what_the_update_multiplies() {
        for (tasks, n, shared_trunk) in [(3, 7, true), (6, 16, true), (3, 7, false), (6, 16, false)] {
            let s = NetworkSizes { shared_trunk, ..sizes(tasks) };
            let counted = lfgp_update_multiply_adds(&s, n);
            assert_eq!(counted, measured::<MultitaskActorCritic>(s, n), "{tasks} tasks, {n} rows, shared trunk {shared_trunk}");
        }
    }

    #[test]
    fn dac_count_is_what_the_update_multiplies() {
        let s = sizes(1);
        assert_eq!(dac_update_multiply_adds(&s, 9), measured::<lfgp_policy::DacNets>(s, 9));
    }

    #[test]
    fn multitask_bc_count_is_what_the_update_multiplies() {
        multitask_bc_count(true);
        multitask_bc_count(false);
    }

    fn multitask_bc_count(shared_trunk: bool) {
        let s = NetworkSizes { shared_trunk, ..sizes(3) };
        let mut g = Noise::from_seed(5);
        let buffers = (0..s.tasks)
            .map(|_| {
                let mut buffer = ReplayBuffer::new(64).unwrap();
                for _ in 0..64 {
                    let mut v = |w: usize| g.normal(w, DType::F32, &Device::Cpu).unwrap().to_vec1::<f32>().unwrap();
                    let (obs, act, next) = (v(s.obs_dim - 1), v(s.action_dim), v(s.obs_dim - 1));
                    buffer.push(&obs, &act, &next).unwrap();
                }
                ExpertBuffer::new(buffer)
            })
            .collect();
        let experts = ExpertBuffers::new(buffers).unwrap();
        let cfg = ActorCriticConfig { obs_dim: s.obs_dim, action_dim: s.action_dim, hidden: s.hidden, tasks: s.tasks, shared_trunk };
        let net = MultitaskActorCritic::new(cfg, g.rng(), DType::F32, &Device::Cpu).unwrap();
        let mut learner = BcLearner::new(net, BcConfig { batch_size: 11, ..BcConfig::default() }).unwrap();
        learner.update(&experts, g.rng()).unwrap();
        let before = multiply_adds_on_this_thread();
        learner.update(&experts, g.rng()).unwrap();
        assert_eq!(multitask_bc_update_multiply_adds(&s, 11), multiply_adds_on_this_thread() - before, "shared trunk {shared_trunk}");
    }
}
