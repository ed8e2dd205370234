//! The multitask DAC discriminator (reference `ActionConditionedFullyConnectedDiscriminator`):
//! a tanh MLP over `concat(obs, action)` with one logit per task, its loss, and the two-sided
//! gradient penalty.
//!
//! Loss, for a policy batch `P` (all `T` logits labelled 0) and per-task expert batches `E_i`
//! (only logit `i` labelled 1):
//! `½ [mean softplus(ℓ(P)) + mean_i softplus(−ℓ_i(E_i))] + λ · mean((‖∇ₓ Σ_t ℓ_t(x̂)‖₂ − 1)²)`,
//! with `x̂ = u ⊙ x_P + (1 − u) ⊙ x_E`, the policy rows tiled `T` times to line up with the `T`
//! stacked expert batches and `u ~ U(0, 1)` drawn separately for every element.
//!
//! candle's `backward` detaches gradients (no double backward; a penalty written with it would be
//! silently wrong), so the input gradient of the tanh MLP is written out as ordinary tensor ops
//! ([`Discriminator::input_grad_of_sum`]) and the penalty's weight gradient comes from one normal
//! backward pass through them.

use crate::error::{LearnerError, Result};
use candle_core::{DType, Device, Tensor, Var};
use lfgp_policy::{Activation, Mlp, Weights, mul_row, softplus, tanh};
use rand_chacha::ChaCha8Rng;

/// Sizes of the discriminator; `Default` is the paper's 64-256-256-6.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DiscriminatorConfig {
    /// Input width: observation (with absorbing flag) plus action (default 60 + 4).
    pub input_dim: usize,
    /// Width of both hidden layers (default 256).
    pub hidden: usize,
    /// Number of tasks, one logit each (default 6).
    pub tasks: usize,
}

impl Default for DiscriminatorConfig {
    fn default() -> Self {
        Self { input_dim: 64, hidden: 256, tasks: 6 }
    }
}

/// The discriminator network.
#[derive(Debug, Clone)]
pub struct Discriminator {
    mlp: Mlp,
    tasks: usize,
}

/// The discriminator loss and its parts (scalars, as tensors so the total can be backpropagated).
#[derive(Debug, Clone)]
pub struct DiscriminatorLoss {
    /// `bce + gradient_penalty`.
    pub total: Tensor,
    /// `½ (policy BCE + expert BCE)`.
    pub bce: Tensor,
    /// `λ · mean((‖∇‖ − 1)²)`.
    pub gradient_penalty: Tensor,
    /// Mean sigmoid output on expert rows at their own task (for logging).
    pub expert_accuracy: Tensor,
}

impl Discriminator {
    /// A fresh discriminator (PyTorch default init from `rng`).
    pub fn new(config: DiscriminatorConfig, rng: &mut ChaCha8Rng, dtype: DType, device: &Device) -> Result<Self> {
        let DiscriminatorConfig { input_dim, hidden, tasks } = config;
        if input_dim == 0 || hidden == 0 || tasks == 0 {
            return Err(LearnerError::Config(format!("discriminator sizes must be positive, got {config:?}")));
        }
        let mlp = Mlp::new(rng, &[input_dim, hidden, hidden, tasks], Activation::Tanh, dtype, device)?;
        Ok(Self { mlp, tasks })
    }

    /// A discriminator from ready layers (tests set weights by hand this way).
    pub fn from_mlp(mlp: Mlp) -> Result<Self> {
        if mlp.activation() != Activation::Tanh {
            return Err(LearnerError::Config("the discriminator is a tanh MLP".into()));
        }
        let tasks = mlp.layers().last().map(|l| l.out_dim()).unwrap_or(0);
        Ok(Self { mlp, tasks })
    }

    /// Number of tasks (logits).
    pub fn tasks(&self) -> usize {
        self.tasks
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.mlp.layers()[0].in_dim()
    }

    /// Trainable variables, `<layer>.weight|bias`, sorted by name.
    pub fn vars(&self) -> Vec<(String, Var)> {
        let mut v = self.mlp.vars("disc");
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// Logits `(n, T)` for inputs `(n, input_dim)`. The LfGP reward for task `t` is column `t`
    /// (`log D − log(1 − D)`, reward scale 1).
    pub fn logits(&self, x: &Tensor, view: Weights) -> Result<Tensor> {
        Ok(self.mlp.forward(x, view)?)
    }

    /// `∇ₓ Σ_t ℓ_t(x)` `(n, input_dim)`, written out layer by layer so it stays differentiable
    /// with respect to the weights: for `h_k = tanh(z_k)`, `z_k = h_{k−1} W_kᵀ + b_k`, the output
    /// layer contributes the column sums of `W_L`, and each tanh layer multiplies by `1 − h_k²`
    /// and then by `W_k`.
    pub fn input_grad_of_sum(&self, x: &Tensor, view: Weights) -> Result<Tensor> {
        let layers = self.mlp.layers();
        let mut hidden = Vec::with_capacity(layers.len() - 1);
        let mut h = x.clone();
        for layer in &layers[..layers.len() - 1] {
            h = tanh(&layer.forward(&h, view)?)?;
            hidden.push(h.clone());
        }
        let last = &layers[layers.len() - 1];
        // d(Σ_t out_t)/dh_{L−1} = Σ_t W_L[t, :], the same row for every sample.
        let mut g = last.weight(view).sum_keepdim(0)?;
        for (k, layer) in layers[..layers.len() - 1].iter().enumerate().rev() {
            let hk = &hidden[k];
            let dz = if g.dim(0)? == 1 { mul_row(&(1.0 - hk.sqr()?)?, &g)? } else { (&g * (1.0 - hk.sqr()?)?)? };
            g = dz.matmul(layer.weight(view))?;
        }
        Ok(g)
    }

    /// The loss of one discriminator batch.
    ///
    /// `policy` `(n, input_dim)`; `experts[i]` `(n, input_dim)` for task `i` (the same `n`);
    /// `mix` `(T·n, input_dim)` uniform [0, 1) interpolation weights; `gp_lambda` is λ (10).
    pub fn loss(&self, policy: &Tensor, experts: &[Tensor], mix: &Tensor, gp_lambda: f64) -> Result<DiscriminatorLoss> {
        let t = self.tasks;
        let (n, width) = policy.dims2()?;
        if experts.len() != t {
            return Err(LearnerError::Batch(format!("the discriminator has {t} tasks but got {} expert batches", experts.len())));
        }
        for (i, e) in experts.iter().enumerate() {
            if e.dims() != [n, width] {
                return Err(LearnerError::Batch(format!("expert batch {i} has shape {:?}, expected [{n}, {width}] like the policy batch", e.dims())));
            }
        }
        if mix.dims() != [t * n, width] {
            return Err(LearnerError::Batch(format!("interpolation weights have shape {:?}, expected [{}, {width}]", mix.dims(), t * n)));
        }
        let expert = Tensor::cat(experts, 0)?;
        let logits = self.logits(&Tensor::cat(&[policy, &expert], 0)?, Weights::Online)?;
        let policy_logits = logits.narrow(0, 0, n)?;
        // Expert rows of task i sit at n·i .. n·(i+1); each keeps only logit i.
        let expert_logits = logits.narrow(0, n, t * n)?.reshape((t, n, t))?;
        let own: Vec<Tensor> = (0..t).map(|i| expert_logits.get(i)?.narrow(1, i, 1)).collect::<candle_core::Result<_>>()?;
        let own = Tensor::cat(&own, 0)?;
        let bce_policy = softplus(&policy_logits)?.mean_all()?;
        let bce_expert = softplus(&own.neg()?)?.mean_all()?;
        let bce = ((bce_policy + bce_expert)? * 0.5)?;

        let tiled = policy.repeat((t, 1))?;
        let x_hat = ((mix * &tiled)? + ((1.0 - mix)? * &expert)?)?;
        let grad = self.input_grad_of_sum(&x_hat, Weights::Online)?;
        let norm = grad.sqr()?.sum(1)?.sqrt()?;
        let gradient_penalty = ((norm - 1.0)?.sqr()?.mean_all()? * gp_lambda)?;
        let total = (&bce + &gradient_penalty)?;
        let expert_accuracy = (own.neg()?.exp()? + 1.0)?.recip()?.mean_all()?.detach();
        Ok(DiscriminatorLoss { total, bce, gradient_penalty, expert_accuracy })
    }
}
