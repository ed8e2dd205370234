//! The SAC-X intention update (`rl_sandbox/algorithms/sac_x/intentions_update/sac_intentions.py`), for any [`ActorCritic`]: LfGP's multitask network
//! (T tasks over a shared trunk) and DAC's separate networks (T = 1) run the same code.
//!
//! For a batch of `n` rows and per-task rewards `r` `(n, T)`:
//! ```text
//! a'_i, log π_i(a'_i|s') ~ π_i(s')                                  (current policy, no grad)
//! y_i = r_i + γ · (min_j Q_targ,j,i(s', a'_i) − α_i · log π_i(a'_i|s'))   (no done masking)
//! critic_loss = Σ_{b,i} [(Q1_i(s,a) − y_i)² + (Q2_i(s,a) − y_i)²] / n      → critic group (Q heads + trunk)
//! ã_i ~ π_i(s) (reparameterised), Q through detached weights
//! policy_loss = Σ_{b,i} (α_i · log π_i(ã_i|s) − min_j Q_j,i(s, ã_i)) / n  → policy heads
//! alpha_loss  = Σ_{b,i} −α_i · (log π_i(ã_i|s) + H̄) / n, α_i = exp(log α_i) → log α
//! targets ← (1 − τ) targets + τ online (trunk and Q heads)
//! ```
//! The critic steps first; the policy and α losses are then built on the stepped critic.
//! Each group is clipped to gradient norm 10 separately.
//!
//! [`critic_loss`] and [`actor_losses`] build these losses as candle tensors for autograd (the
//! path of CUDA and the reference the tests hold everything to). On the CPU (f32, f64)
//! [`SacState::update`] takes the same losses and gradients from the fused host pass of
//! `crate::sac_host` instead, which forms them without a graph.

use crate::error::{LearnerError, Result};
use crate::optimizer::{Adam, AdamConfig, StepReport, polyak_update};
use crate::parallel;
use crate::sac_host;
use candle_core::{DType, Device, Tensor, Var};
use lfgp_policy::{ActorCritic, HostFloat, NetworkTensors, Noise, Weights};

/// SAC hyperparameters; `Default` is LfGP's (`run_lfgp.py`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SacConfig {
    /// Discount γ (0.99).
    pub gamma: f64,
    /// Polyak rate τ for the target critic (1e-4).
    pub tau: f64,
    /// Target entropy H̄, the same for every task (−4 = −action width).
    pub target_entropy: f64,
    /// Initial temperature α of every task (0.01).
    pub initial_alpha: f64,
    /// Policy heads: AdamW lr 1e-5, weight decay 0.01, clipped to norm 10.
    pub policy_optimizer: AdamConfig,
    /// Q heads and trunk: AdamW lr 3e-4, weight decay 0.01, clipped to norm 10.
    pub critic_optimizer: AdamConfig,
    /// log α: Adam lr 3e-4, no weight decay, clipped to norm 10.
    pub alpha_optimizer: AdamConfig,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            gamma: 0.99,
            tau: 1e-4,
            target_entropy: -4.0,
            initial_alpha: 0.01,
            policy_optimizer: AdamConfig::adamw(1e-5, 0.01).clipped(10.0),
            critic_optimizer: AdamConfig::adamw(3e-4, 0.01).clipped(10.0),
            alpha_optimizer: AdamConfig::adam(3e-4, 0.0).clipped(10.0),
        }
    }
}

/// One SAC batch: `obs` and `next_obs` `(n, obs_dim)`, `action` `(n, A)`.
#[derive(Debug, Clone)]
pub struct SacBatch {
    /// Observations (with the absorbing flag as the last column).
    pub obs: Tensor,
    /// Actions taken.
    pub action: Tensor,
    /// Next observations.
    pub next_obs: Tensor,
}

impl SacBatch {
    /// Uploads row-major host arrays of `rows` rows.
    pub fn from_host(obs: &[f32], action: &[f32], next_obs: &[f32], rows: usize, dtype: DType, device: &Device) -> Result<Self> {
        let width = |len: usize, what: &str| -> Result<usize> {
            if rows == 0 || !len.is_multiple_of(rows) {
                return Err(LearnerError::Batch(format!("{what} has {len} values, not a multiple of {rows} rows")));
            }
            Ok(len / rows)
        };
        let (o, a, no) = (width(obs.len(), "obs")?, width(action.len(), "action")?, width(next_obs.len(), "next_obs")?);
        if o != no {
            return Err(LearnerError::Batch(format!("obs rows have {o} values but next_obs rows {no}")));
        }
        let up = |v: &[f32], w: usize| -> Result<Tensor> { Ok(Tensor::from_slice(v, (rows, w), device)?.to_dtype(dtype)?) };
        Ok(Self { obs: up(obs, o)?, action: up(action, a)?, next_obs: up(next_obs, o)? })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.obs.dims()[0]
    }
}

/// The SAC learner state besides the networks: temperatures and the three optimizers.
#[derive(Debug)]
pub struct SacState {
    config: SacConfig,
    log_alpha: Var,
    policy_opt: Adam,
    critic_opt: Adam,
    alpha_opt: Adam,
}

/// Scalars of one SAC update.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SacMetrics {
    /// Critic loss (both Q nets).
    pub critic_loss: f64,
    /// Policy loss.
    pub policy_loss: f64,
    /// Temperature loss.
    pub alpha_loss: f64,
    /// Mean α over tasks, after the step.
    pub alpha_mean: f64,
    /// Mean log π of the reparameterised samples.
    pub log_prob_mean: f64,
    /// Mean online Q1 on the batch.
    pub q_mean: f64,
    /// Critic group gradient norm before clipping.
    pub critic_grad_norm: f64,
    /// Policy group gradient norm before clipping.
    pub policy_grad_norm: f64,
}

impl SacState {
    /// Temperatures at `initial_alpha` and fresh optimizers for `model`'s groups.
    pub fn new<M: ActorCritic>(model: &M, config: SacConfig, dtype: DType, device: &Device) -> Result<Self> {
        if config.initial_alpha.is_nan()
            || config.initial_alpha <= 0.0
            || !(0.0..=1.0).contains(&config.tau)
            || !(0.0..=1.0).contains(&config.gamma)
        {
            return Err(LearnerError::Config(format!("need α > 0, τ and γ in [0, 1], got {config:?}")));
        }
        let t = model.tasks();
        let log_alpha = Var::from_tensor(&Tensor::full(config.initial_alpha.ln(), t, device)?.to_dtype(dtype)?)?;
        Ok(Self {
            policy_opt: Adam::new(model.policy_vars(), config.policy_optimizer)?,
            critic_opt: Adam::new(model.critic_vars(), config.critic_optimizer)?,
            alpha_opt: Adam::new(vec![("log_alpha".into(), log_alpha.clone())], config.alpha_optimizer)?,
            log_alpha,
            config,
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &SacConfig {
        &self.config
    }

    /// log α per task `(T,)`.
    pub fn log_alpha(&self) -> &Var {
        &self.log_alpha
    }

    /// The optimizers, named `policy`, `critic`, `alpha`.
    pub fn optimizers(&self) -> [(&'static str, &Adam); 3] {
        [("policy", &self.policy_opt), ("critic", &self.critic_opt), ("alpha", &self.alpha_opt)]
    }

    /// Mutable optimizers, in the order of [`SacState::optimizers`].
    pub fn optimizers_mut(&mut self) -> [(&'static str, &mut Adam); 3] {
        [("policy", &mut self.policy_opt), ("critic", &mut self.critic_opt), ("alpha", &mut self.alpha_opt)]
    }

    /// One full SAC update of `model` on `batch` with rewards `(n, T)`; noise from `noise`
    /// (next-action samples first, then the policy's reparameterised samples, each `(T, n, A)`).
    /// The batch's rows are cut into `threads` parts whose losses and gradients are formed on
    /// separate threads and summed ([`crate::parallel`]); one thread runs the batch whole.
    pub fn update<M: ActorCritic + Sync>(
        &mut self,
        model: &M,
        batch: &SacBatch,
        rewards: &Tensor,
        noise: &mut Noise,
        threads: usize,
    ) -> Result<SacMetrics> {
        check_batch(model, batch, Some(rewards))?;
        let parts = parallel::row_parts(batch.rows(), threads);
        if let Some(nets) = model.layer_tensors().filter(|nets| sac_host::applies(nets, &batch.obs)) {
            return match batch.obs.dtype() {
                DType::F32 => self.update_on_host::<f32, M>(model, &nets, batch, rewards, noise, &parts),
                _ => self.update_on_host::<f64, M>(model, &nets, batch, rewards, noise, &parts),
            };
        }
        let t = model.tasks();
        let n = batch.rows();
        let a_dim = model.action_dim();
        let (dtype, device) = (batch.obs.dtype(), batch.obs.device().clone());
        let cfg = self.config;
        let alpha = self.log_alpha.as_tensor().exp()?.detach().reshape((t, 1))?;

        let eps_next = noise.normal((t, n, a_dim), dtype, &device)?;
        let critic = parallel::run_parts(parts.len(), |i| {
            let rows = parts[i];
            let part = SacBatch {
                obs: parallel::rows_of(&batch.obs, 0, rows)?,
                action: parallel::rows_of(&batch.action, 0, rows)?,
                next_obs: parallel::rows_of(&batch.next_obs, 0, rows)?,
            };
            let loss = critic_loss(
                model,
                &part,
                &parallel::rows_of(rewards, 0, rows)?,
                &alpha,
                &parallel::rows_of(&eps_next, 1, rows)?,
                cfg.gamma,
                n,
            )?;
            let grads = loss.loss.backward()?;
            Ok((scalar(&loss.loss)?, scalar(&loss.q1.sum_all()?)?, grads))
        })?;
        let (critic_loss, q_sum) = critic.iter().fold((0.0, 0.0), |(l, q), c| (l + c.0, q + c.1));
        let stores: Vec<_> = critic.into_iter().map(|c| c.2).collect();
        let critic_step = self.critic_opt.step_named(&parallel::summed_grads(self.critic_opt.params(), &stores)?)?;
        drop(stores);

        // Built on the stepped critic (the optimizer wrote the weights in place).
        let eps = noise.normal((t, n, a_dim), dtype, &device)?;
        let log_alpha = self.log_alpha.as_tensor();
        let actor = parallel::run_parts(parts.len(), |i| {
            let rows = parts[i];
            let obs = parallel::rows_of(&batch.obs, 0, rows)?;
            let losses = actor_losses(model, &obs, log_alpha, &parallel::rows_of(&eps, 1, rows)?, cfg.target_entropy, n)?;
            let grads = (&losses.policy_loss + &losses.alpha_loss)?.backward()?;
            Ok(([scalar(&losses.policy_loss)?, scalar(&losses.alpha_loss)?, scalar(&losses.log_prob.sum_all()?)?], grads))
        })?;
        let [policy_loss, alpha_loss, log_prob_sum] =
            actor.iter().fold([0.0; 3], |acc, (v, _)| [acc[0] + v[0], acc[1] + v[1], acc[2] + v[2]]);
        let stores: Vec<_> = actor.into_iter().map(|a| a.1).collect();
        let policy_step = self.policy_opt.step_named(&parallel::summed_grads(self.policy_opt.params(), &stores)?)?;
        self.alpha_opt.step_named(&parallel::summed_grads(self.alpha_opt.params(), &stores)?)?;
        drop(stores);

        let sums = LossSums { critic_loss, q_sum, policy_loss, alpha_loss, log_prob_sum };
        self.finish(model, sums, t * n, critic_step, policy_step)
    }

    /// Polyak averaging of the targets, then the metrics of an update over `rows` (task, row) pairs.
    fn finish<M: ActorCritic>(&self, model: &M, sums: LossSums, rows: usize, critic: StepReport, policy: StepReport) -> Result<SacMetrics> {
        polyak_update(&model.target_pairs(), self.config.tau)?;
        let rows = rows as f64;
        Ok(SacMetrics {
            critic_loss: sums.critic_loss,
            policy_loss: sums.policy_loss,
            alpha_loss: sums.alpha_loss,
            alpha_mean: scalar(&self.log_alpha.as_tensor().exp()?.mean_all()?)?,
            log_prob_mean: sums.log_prob_sum / rows,
            q_mean: sums.q_sum / rows,
            critic_grad_norm: critic.grad_norm,
            policy_grad_norm: policy.grad_norm,
        })
    }

    /// [`SacState::update`] on the CPU: the same losses, gradients and steps from the fused host
    /// pass ([`crate::sac_host`]), the row parts `parts` on their own threads as in the autograd
    /// path.
    fn update_on_host<T: HostFloat, M: ActorCritic + Sync>(
        &mut self,
        model: &M,
        nets: &NetworkTensors<'_>,
        batch: &SacBatch,
        rewards: &Tensor,
        noise: &mut Noise,
        parts: &[(usize, usize)],
    ) -> Result<SacMetrics> {
        let (t, n, a_dim) = (model.tasks(), batch.rows(), model.action_dim());
        let (dtype, device) = (batch.obs.dtype(), batch.obs.device().clone());
        let cfg = self.config;
        let host = sac_host::HostBatch::<T>::new(batch, rewards, t)?;
        let alpha: Vec<T> = sac_host::host_values(&self.log_alpha.as_tensor().exp()?)?;

        let eps_next: Vec<T> = sac_host::host_values(&noise.normal((t, n, a_dim), dtype, &device)?)?;
        let critic = {
            let borrowed = sac_host::borrow(nets, true)?;
            let slices = borrowed.slices::<T>()?;
            let (online, target) = sac_host::host_nets(nets, &slices, true);
            let target = target.ok_or_else(|| LearnerError::Config("no target networks".into()))?;
            parallel::run_parts(parts.len(), |i| {
                let eps = host.part_noise(&eps_next, parts[i]);
                sac_host::critic_part(&online, &target, &host.part_rows(parts[i], &eps), &alpha, cfg.gamma, n)
            })?
        };
        let (critic_loss, q_sum) = critic.iter().fold((0.0, 0.0), |(l, q), c| (l + c.loss, q + c.q1_sum));
        let grads = sac_host::critic_grads(nets, critic)?;
        let critic_step = self.critic_opt.step_named(&named(self.critic_opt.params(), grads))?;

        // On the stepped critic, read again.
        let eps: Vec<T> = sac_host::host_values(&noise.normal((t, n, a_dim), dtype, &device)?)?;
        let log_alpha: Vec<T> = sac_host::host_values(self.log_alpha.as_tensor())?;
        let actor = {
            let borrowed = sac_host::borrow(nets, false)?;
            let slices = borrowed.slices::<T>()?;
            let (online, _) = sac_host::host_nets(nets, &slices, false);
            parallel::run_parts(parts.len(), |i| {
                let eps = host.part_noise(&eps, parts[i]);
                let rows = host.part_rows(parts[i], &eps);
                sac_host::actor_part(&online, rows.obs, &eps, rows.n, &log_alpha, cfg.target_entropy, n)
            })?
        };
        let [policy_loss, alpha_loss, log_prob_sum] =
            actor.iter().fold([0.0; 3], |acc, a| [acc[0] + a.policy_loss, acc[1] + a.alpha_loss, acc[2] + a.log_prob_sum]);
        let (grads, alpha_grad) = sac_host::actor_grads(nets, self.log_alpha.as_tensor(), actor)?;
        let policy_step = self.policy_opt.step_named(&named(self.policy_opt.params(), grads))?;
        self.alpha_opt.step_named(&[("log_alpha".to_string(), alpha_grad)])?;

        let sums = LossSums { critic_loss, q_sum, policy_loss, alpha_loss, log_prob_sum };
        self.finish(model, sums, t * n, critic_step, policy_step)
    }
}

/// The losses of an update summed over its row parts (and Σ Q1, Σ log π for the metrics).
struct LossSums {
    critic_loss: f64,
    q_sum: f64,
    policy_loss: f64,
    alpha_loss: f64,
    log_prob_sum: f64,
}

/// Gradients keyed by their variable's tensor, named as the optimizer names its variables.
pub(crate) fn named(vars: &[(String, Var)], grads: Vec<(candle_core::TensorId, Tensor)>) -> Vec<(String, Tensor)> {
    let mut by_id: std::collections::HashMap<_, _> = grads.into_iter().collect();
    vars.iter().filter_map(|(name, v)| by_id.remove(&v.as_tensor().id()).map(|g| (name.clone(), g))).collect()
}

fn scalar(x: &Tensor) -> Result<f64> {
    Ok(x.to_dtype(DType::F64)?.to_scalar::<f64>()?)
}

/// The critic loss and what it was built from.
#[derive(Debug, Clone)]
pub struct CriticLoss {
    /// `Σ_{b,i} [(Q1_i − y_i)² + (Q2_i − y_i)²] / n`, differentiable in the critic group.
    pub loss: Tensor,
    /// Online Q1 `(T, n)`.
    pub q1: Tensor,
    /// The detached targets `y` `(T, n)`.
    pub next_q: Tensor,
}

/// The critic loss for rewards `(n, T)`, temperatures `alpha` `(T, 1)` (detached) and
/// next-action noise `eps_next` `(T, n, A)`, on a batch or on a part of a batch of `batch_rows`
/// rows: the sum over its rows divided by `batch_rows`, so the parts' losses add up to the whole
/// batch's (pass `batch.rows()` for a whole batch).
pub fn critic_loss<M: ActorCritic>(
    model: &M,
    batch: &SacBatch,
    rewards: &Tensor,
    alpha: &Tensor,
    eps_next: &Tensor,
    gamma: f64,
    batch_rows: usize,
) -> Result<CriticLoss> {
    let n = batch_rows;
    let next_features = model.features(&batch.next_obs, Weights::Detached)?;
    // Every task at once: (T, n, A) actions, (T, n) log-densities and Q values.
    let next = model.policy(&next_features, Weights::Detached)?.rsample(eps_next)?;
    let target_features = model.features(&batch.next_obs, Weights::Target)?;
    let (q1_next, q2_next) = model.q_values(&target_features, &next.action, Weights::Target)?;
    let min_q_next_target = q1_next.minimum(&q2_next)?;
    let soft_next = (min_q_next_target - next.log_prob.broadcast_mul(alpha)?)?;
    let next_q = (rewards.t()? + (soft_next * gamma)?)?.detach();

    let features = model.features(&batch.obs, Weights::Online)?;
    let (q1, q2) = model.q_values(&features, &batch.action, Weights::Online)?;
    let loss = (((&q1 - &next_q)?.sqr()?.sum_all()? + (&q2 - &next_q)?.sqr()?.sum_all()?)? / n as f64)?;
    Ok(CriticLoss { loss, q1, next_q })
}

/// The policy and temperature losses.
#[derive(Debug, Clone)]
pub struct ActorLosses {
    /// `Σ_{b,i} (α_i log π_i − min_j Q_j,i) / n`, differentiable in the policy heads only.
    pub policy_loss: Tensor,
    /// `Σ_{b,i} −α_i (log π_i + H̄) / n`, differentiable in log α only.
    pub alpha_loss: Tensor,
    /// log π of the reparameterised samples `(T, n)`.
    pub log_prob: Tensor,
}

/// The policy and temperature losses on observations `(n, obs_dim)` with policy noise `eps`
/// `(T, n, A)`, normalised by `batch_rows` like [`critic_loss`] (`n` for a whole batch). The
/// trunk and the critic are read through detached weights.
pub fn actor_losses<M: ActorCritic>(
    model: &M,
    obs: &Tensor,
    log_alpha: &Tensor,
    eps: &Tensor,
    target_entropy: f64,
    batch_rows: usize,
) -> Result<ActorLosses> {
    let n = batch_rows;
    let t = model.tasks();
    let features = model.features(obs, Weights::Detached)?;
    let sample = model.policy(&features, Weights::Online)?.rsample(eps)?;
    let log_prob = sample.log_prob; // (T, n)
    let (q1_pi, q2_pi) = model.q_values(&features, &sample.action, Weights::Detached)?;
    let min_q_pi = q1_pi.minimum(&q2_pi)?;
    let alpha = log_alpha.exp()?.reshape((t, 1))?;
    let policy_loss = ((log_prob.broadcast_mul(&alpha.detach())? - min_q_pi)?.sum_all()? / n as f64)?;
    let alpha_loss = ((alpha.broadcast_mul(&(log_prob.detach() + target_entropy)?)?.sum_all()? * -1.0)? / n as f64)?;
    Ok(ActorLosses { policy_loss, alpha_loss, log_prob })
}

/// Checks a SAC batch (and rewards `(n, T)`, when given) against the network's widths.
pub fn check_batch<M: ActorCritic>(model: &M, batch: &SacBatch, rewards: Option<&Tensor>) -> Result<()> {
    let n = batch.rows();
    let expect = |t: &Tensor, shape: [usize; 2], what: &str| -> Result<()> {
        if t.dims() != shape {
            return Err(LearnerError::Batch(format!("{what} has shape {:?}, expected {shape:?}", t.dims())));
        }
        Ok(())
    };
    if n == 0 {
        return Err(LearnerError::Batch("empty SAC batch".into()));
    }
    expect(&batch.obs, [n, model.obs_dim()], "obs")?;
    expect(&batch.next_obs, [n, model.obs_dim()], "next_obs")?;
    expect(&batch.action, [n, model.action_dim()], "action")?;
    match rewards {
        Some(r) => expect(r, [n, model.tasks()], "rewards"),
        None => Ok(()),
    }
}
