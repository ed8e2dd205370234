//! [`Learner`]: everything one LfGP (or single-task DAC) learner holds — networks, target
//! critic, discriminator, temperatures, optimizers, the noise RNG and counters — and the full
//! update: discriminator step, rewards from the stepped discriminator, SAC step.

use crate::discriminator::{Discriminator, DiscriminatorConfig};
use crate::error::{LearnerError, Result};
use crate::optimizer::{Adam, AdamConfig};
use crate::sac::{SacBatch, SacConfig, SacMetrics, SacState};
use candle_core::{DType, Device, Tensor};
use lfgp_policy::{ActorCritic, ActorCriticConfig, DacNets, DacNetsConfig, MultitaskActorCritic, Noise, Weights};
use serde::{Deserialize, Serialize};

/// Network sizes shared by both methods; `Default` is the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetworkSizes {
    /// Observation width including the absorbing flag (60).
    pub obs_dim: usize,
    /// Action width (4).
    pub action_dim: usize,
    /// Hidden width of the actor-critic (256).
    pub hidden: usize,
    /// Hidden width of the discriminator (256).
    pub disc_hidden: usize,
    /// Number of tasks (6 for LfGP; DAC always uses 1).
    pub tasks: usize,
    /// Whether LfGP's heads read a trunk shared by all tasks (true, the paper's network; false:
    /// every task has DAC's separate networks). DAC's networks never share one.
    #[serde(default = "shared_trunk_default")]
    pub shared_trunk: bool,
}

/// Checkpoints from before the choice existed hold the shared-trunk network.
fn shared_trunk_default() -> bool {
    true
}

impl Default for NetworkSizes {
    fn default() -> Self {
        Self { obs_dim: 60, action_dim: 4, hidden: 256, disc_hidden: 256, tasks: 6, shared_trunk: true }
    }
}

/// The actor-critic kinds a [`Learner`] can hold.
pub trait LearnerNetworks: ActorCritic + Sized + Sync {
    /// The method's name in checkpoints and benchmarks (`lfgp`, `dac`).
    const METHOD: &'static str;
    /// Builds fresh networks from `rng`.
    fn build(sizes: &NetworkSizes, noise: &mut Noise, dtype: DType, device: &Device) -> Result<Self>;
    /// Number of discriminator logits for these sizes.
    fn disc_tasks(sizes: &NetworkSizes) -> usize;
}

impl LearnerNetworks for MultitaskActorCritic {
    const METHOD: &'static str = "lfgp";
    fn build(s: &NetworkSizes, noise: &mut Noise, dtype: DType, device: &Device) -> Result<Self> {
        let cfg = ActorCriticConfig {
            obs_dim: s.obs_dim,
            action_dim: s.action_dim,
            hidden: s.hidden,
            tasks: s.tasks,
            shared_trunk: s.shared_trunk,
        };
        Ok(MultitaskActorCritic::new(cfg, noise.rng(), dtype, device)?)
    }
    fn disc_tasks(s: &NetworkSizes) -> usize {
        s.tasks
    }
}

impl LearnerNetworks for DacNets {
    const METHOD: &'static str = "dac";
    fn build(s: &NetworkSizes, noise: &mut Noise, dtype: DType, device: &Device) -> Result<Self> {
        let cfg = DacNetsConfig { obs_dim: s.obs_dim, action_dim: s.action_dim, hidden: s.hidden };
        Ok(DacNets::new(cfg, noise.rng(), dtype, device)?)
    }
    fn disc_tasks(_: &NetworkSizes) -> usize {
        1
    }
}

/// Learner hyperparameters; `Default` is LfGP's (`rl_sandbox/examples/lfgp/run_lfgp.py`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LearnerConfig {
    /// The SAC part.
    pub sac: SacConfig,
    /// Discriminator: AdamW lr 3e-4, weight decay 0.01, not clipped.
    pub disc_optimizer: AdamConfig,
    /// Gradient-penalty weight λ (10).
    pub gp_lambda: f64,
    /// Rewards (the discriminator's logits) are clipped to ±this; 0 (the reference) does not
    /// clip. A discriminator that keeps winning drives the policy's rewards ever lower and the
    /// critic's targets with them; a bound keeps the critic's scale.
    #[serde(default)]
    pub reward_clip: f64,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        Self { sac: SacConfig::default(), disc_optimizer: AdamConfig::adamw(3e-4, 0.01), gp_lambda: 10.0, reward_clip: 0.0 }
    }
}

/// One discriminator batch: the policy's rows and, per task, as many expert rows.
#[derive(Debug, Clone)]
pub struct DiscBatch {
    /// Policy observations `(n, obs_dim)`.
    pub policy_obs: Tensor,
    /// Policy actions `(n, A)`.
    pub policy_action: Tensor,
    /// Expert observations of every task, each `(n, obs_dim)`.
    pub expert_obs: Vec<Tensor>,
    /// Expert actions of every task, each `(n, A)`.
    pub expert_action: Vec<Tensor>,
}

/// Counters carried through checkpoints.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Full updates done.
    pub updates: u64,
    /// Environment steps seen (set by the caller).
    pub env_steps: u64,
    /// Episodes seen (set by the caller).
    pub episodes: u64,
}

/// Scalars of one full update.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateMetrics {
    /// The SAC part.
    pub sac: SacMetrics,
    /// Discriminator BCE (½ policy + ½ expert).
    pub disc_bce: f64,
    /// Gradient penalty (λ included).
    pub disc_gradient_penalty: f64,
    /// Mean D(expert) at each row's own task.
    pub disc_expert_accuracy: f64,
    /// Mean reward (logit) over the SAC batch and tasks.
    pub reward_mean: f64,
}

/// An LfGP (`Learner<MultitaskActorCritic>`) or DAC (`Learner<DacNets>`) learner.
#[derive(Debug)]
pub struct Learner<M: LearnerNetworks> {
    pub(crate) sizes: NetworkSizes,
    pub(crate) config: LearnerConfig,
    pub(crate) dtype: DType,
    pub(crate) device: Device,
    pub(crate) model: M,
    pub(crate) disc: Discriminator,
    pub(crate) sac: SacState,
    pub(crate) disc_opt: Adam,
    pub(crate) noise: Noise,
    pub(crate) counters: Counters,
    pub(crate) scheduler_state: Vec<u8>,
    pub(crate) threads: usize,
}

/// The LfGP learner.
pub type LfgpLearner = Learner<MultitaskActorCritic>;
/// The single-task DAC learner.
pub type DacLearner = Learner<DacNets>;

/// `action · (1 − absorbing flag)`: absorbing rows carry a zero action into the discriminator.
pub fn zero_absorbing_actions(obs: &Tensor, action: &Tensor) -> Result<Tensor> {
    let width = obs.dims2()?.1;
    let flag = obs.narrow(1, width - 1, 1)?;
    Ok(action.broadcast_mul(&(1.0 - flag)?)?)
}

impl<M: LearnerNetworks> Learner<M> {
    /// A fresh learner: networks initialised from a ChaCha8 stream seeded with `seed` (actor-critic
    /// first, then the discriminator); the same stream then supplies all update noise.
    pub fn new(sizes: NetworkSizes, config: LearnerConfig, seed: u64, dtype: DType, device: &Device) -> Result<Self> {
        if sizes.tasks == 0 {
            return Err(LearnerError::Config("a learner needs at least one task".into()));
        }
        if !matches!(dtype, DType::F32 | DType::F64) {
            return Err(LearnerError::Config(format!("networks run in f32 or f64, not {dtype:?}")));
        }
        let mut noise = Noise::from_seed(seed);
        let model = M::build(&sizes, &mut noise, dtype, device)?;
        let disc_cfg =
            DiscriminatorConfig { input_dim: sizes.obs_dim + sizes.action_dim, hidden: sizes.disc_hidden, tasks: M::disc_tasks(&sizes) };
        let disc = Discriminator::new(disc_cfg, noise.rng(), dtype, device)?;
        let sac = SacState::new(&model, config.sac, dtype, device)?;
        let disc_opt = Adam::new(disc.vars(), config.disc_optimizer)?;
        Ok(Self {
            sizes,
            config,
            dtype,
            device: device.clone(),
            model,
            disc,
            sac,
            disc_opt,
            noise,
            counters: Counters::default(),
            scheduler_state: Vec::new(),
            threads: 1,
        })
    }

    /// Runs every update on `threads` threads (at least 1; 1 by default): each loss's batch is
    /// cut into that many row parts, formed on their own threads and summed
    /// ([`crate::parallel`]). Results are deterministic for a given seed and thread count; a
    /// different count changes only the order of floating-point sums. Not saved in checkpoints:
    /// a resume continues bit for bit when it runs on the same count.
    pub fn set_threads(&mut self, threads: usize) {
        self.threads = threads.max(1);
    }

    /// The update threads.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The networks.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The discriminator.
    pub fn discriminator(&self) -> &Discriminator {
        &self.disc
    }

    /// Temperatures, optimizers.
    pub fn sac_state(&self) -> &SacState {
        &self.sac
    }

    /// The sizes.
    pub fn sizes(&self) -> &NetworkSizes {
        &self.sizes
    }

    /// The hyperparameters.
    pub fn config(&self) -> &LearnerConfig {
        &self.config
    }

    /// Element type of every network.
    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// The device every tensor lives on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The noise stream (batch samplers draw their indices from it so a resume is exact).
    pub fn noise(&mut self) -> &mut Noise {
        &mut self.noise
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Mutable counters (the caller keeps `env_steps` and `episodes`).
    pub fn counters_mut(&mut self) -> &mut Counters {
        &mut self.counters
    }

    /// The scheduler's saved state (opaque bytes, e.g. JSON), carried through checkpoints.
    pub fn scheduler_state(&self) -> &[u8] {
        &self.scheduler_state
    }

    /// Replaces the scheduler's saved state.
    pub fn set_scheduler_state(&mut self, state: Vec<u8>) {
        self.scheduler_state = state;
    }

    /// The discriminator input `concat(obs, action)` with actions zeroed on absorbing rows.
    pub fn disc_input(&self, obs: &Tensor, action: &Tensor) -> Result<Tensor> {
        Ok(Tensor::cat(&[obs, &zero_absorbing_actions(obs, action)?], 1)?)
    }

    /// Rewards `(n, T)`: the discriminator's logits on the batch's `(s, a)`, clipped to
    /// ±[`LearnerConfig::reward_clip`] when that is positive.
    pub fn rewards(&self, batch: &SacBatch) -> Result<Tensor> {
        let logits = self.disc.logits(&self.disc_input(&batch.obs, &batch.action)?, Weights::Detached)?;
        let c = self.config.reward_clip;
        Ok(if c > 0.0 { logits.clamp(-c, c)? } else { logits })
    }

    /// One discriminator step (loss with gradient penalty, AdamW, no clipping). On the CPU the
    /// gradients come from [`Discriminator::loss_and_grads`], elsewhere from autograd through
    /// [`Discriminator::loss`].
    pub fn update_discriminator(&mut self, batch: &DiscBatch) -> Result<(f64, f64, f64)> {
        let t = self.disc.tasks();
        if batch.expert_obs.len() != t || batch.expert_action.len() != t {
            return Err(LearnerError::Batch(format!(
                "{} expert observation and {} action batches for {t} tasks",
                batch.expert_obs.len(),
                batch.expert_action.len()
            )));
        }
        let policy = self.disc_input(&batch.policy_obs, &batch.policy_action)?;
        let experts = batch.expert_obs.iter().zip(&batch.expert_action).map(|(o, a)| self.disc_input(o, a)).collect::<Result<Vec<_>>>()?;
        let (n, width) = policy.dims2()?;
        let mix = self.noise.uniform((t * n, width), self.dtype, &self.device)?;
        if self.device.is_cpu() {
            // The fused host pass: the same loss and gradients as autograd, about twice as fast;
            // one part of the rows per update thread.
            let parts = crate::parallel::row_parts(n, self.threads);
            let (disc, lambda) = (&self.disc, self.config.gp_lambda);
            let steps = crate::parallel::run_parts(parts.len(), |i| {
                let rows = parts[i];
                if parts.len() == 1 {
                    return disc.loss_and_grads(&policy, &experts, &mix, lambda);
                }
                let part = |x: &Tensor| crate::parallel::rows_of(x, 0, rows);
                let expert_part = experts.iter().map(part).collect::<Result<Vec<_>>>()?;
                // The interpolation weights are task by task: this part's rows of every task.
                let mix_part = (0..t).map(|k| crate::parallel::rows_of(&mix, 0, (k * n + rows.0, rows.1))).collect::<Result<Vec<_>>>()?;
                disc.loss_and_grads_part(&part(&policy)?, &expert_part, &Tensor::cat(&mix_part, 0)?, lambda, n)
            })?;
            // Every part names the same variables in the same order.
            let mut grads = Vec::with_capacity(steps[0].grads.len());
            for (j, (name, _)) in steps[0].grads.iter().enumerate() {
                if let Some(sum) = crate::parallel::sum_in_order(steps.iter().map(|s| &s.grads[j].1))? {
                    grads.push((name.clone(), sum));
                }
            }
            self.disc_opt.step_named(&grads)?;
            let total = |f: fn(&crate::DiscriminatorGrads) -> f64| steps.iter().map(f).sum::<f64>();
            return Ok((total(|s| s.bce), total(|s| s.gradient_penalty), total(|s| s.expert_accuracy)));
        }
        let loss = self.disc.loss(&policy, &experts, &mix, self.config.gp_lambda)?;
        let grads = loss.total.backward()?;
        self.disc_opt.step(&grads)?;
        let s = |x: &Tensor| -> Result<f64> { Ok(x.to_dtype(DType::F64)?.to_scalar::<f64>()?) };
        Ok((s(&loss.bce)?, s(&loss.gradient_penalty)?, s(&loss.expert_accuracy)?))
    }

    /// The full update: discriminator step, then rewards from the stepped discriminator, then
    /// the SAC step. Noise order: GP interpolation, next-action samples, policy samples.
    pub fn update(&mut self, sac_batch: &SacBatch, disc_batch: &DiscBatch) -> Result<UpdateMetrics> {
        // Refuse a bad SAC batch before the discriminator steps, so an error changes nothing.
        crate::sac::check_batch(&self.model, sac_batch, None)?;
        let (disc_bce, disc_gradient_penalty, disc_expert_accuracy) = self.update_discriminator(disc_batch)?;
        let rewards = self.rewards(sac_batch)?;
        let reward_mean = rewards.to_dtype(DType::F64)?.mean_all()?.to_scalar::<f64>()?;
        let sac = self.sac.update(&self.model, sac_batch, &rewards, &mut self.noise, self.threads)?;
        self.counters.updates += 1;
        Ok(UpdateMetrics { sac, disc_bce, disc_gradient_penalty, disc_expert_accuracy, reward_mean })
    }
}
