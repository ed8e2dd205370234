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
//! ([`Discriminator::input_grad_of_sum`]) and, in [`Discriminator::loss`], the penalty's weight
//! gradient comes from one normal backward pass through them. The learner's CPU step uses
//! [`Discriminator::loss_and_grads`] instead: the same loss with that second-order gradient
//! written out by hand in one fused pass over reused host buffers (tested against the autograd
//! path and finite differences), about twice as fast.

use crate::error::{LearnerError, Result};
use candle_core::{DType, Device, Tensor, Var};
use lfgp_policy::{Activation, HostFloat, HostMat, Mlp, Weights, host_matmul, mul_row, softplus, tanh};
use rand_chacha::ChaCha8Rng;
use std::sync::Mutex;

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
    scratch: HostScratch,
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
        Ok(Self { mlp, tasks, scratch: HostScratch::default() })
    }

    /// A discriminator from ready layers (tests set weights by hand this way).
    pub fn from_mlp(mlp: Mlp) -> Result<Self> {
        if mlp.activation() != Activation::Tanh {
            return Err(LearnerError::Config("the discriminator is a tanh MLP".into()));
        }
        let tasks = mlp.layers().last().map(|l| l.out_dim()).unwrap_or(0);
        Ok(Self { mlp, tasks, scratch: HostScratch::default() })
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
        self.check_loss_inputs(policy, experts, mix)?;
        let t = self.tasks;
        let n = policy.dims2()?.0;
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

/// What [`Discriminator::loss_and_grads`] computes: the loss parts and the gradient of the total
/// with respect to every variable.
#[derive(Debug, Clone)]
pub struct DiscriminatorGrads {
    /// `bce + gradient_penalty`.
    pub total: f64,
    /// `½ (policy BCE + expert BCE)`.
    pub bce: f64,
    /// `λ · mean((‖∇‖ − 1)²)`.
    pub gradient_penalty: f64,
    /// Mean sigmoid output on expert rows at their own task.
    pub expert_accuracy: f64,
    /// `∂ total / ∂ v` for every variable of [`Discriminator::vars`], in that order and named alike.
    pub grads: Vec<(String, Tensor)>,
}

/// Reusable host buffers of the fused pass (the same sizes every update: no fresh allocations,
/// no page faults): one set per pass running at the same time (the learner's row chunks run
/// concurrently), each taken whole and given back whole. Clones start empty.
#[derive(Default)]
pub(crate) struct HostScratch {
    f32: Mutex<Vec<Vec<Vec<f32>>>>,
    f64: Mutex<Vec<Vec<Vec<f64>>>>,
}

impl Clone for HostScratch {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl std::fmt::Debug for HostScratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HostScratch").finish_non_exhaustive()
    }
}

/// f32 and f64, with their buffer pool in [`HostScratch`].
trait ScratchFloat: HostFloat {
    fn pool(scratch: &HostScratch) -> &Mutex<Vec<Vec<Vec<Self>>>>;
}

impl ScratchFloat for f32 {
    fn pool(scratch: &HostScratch) -> &Mutex<Vec<Vec<Vec<Self>>>> {
        &scratch.f32
    }
}

impl ScratchFloat for f64 {
    fn pool(scratch: &HostScratch) -> &Mutex<Vec<Vec<Vec<Self>>>> {
        &scratch.f64
    }
}

/// Buffers taken from a pool for one pass and given back when dropped.
struct Buffers<'a, T: ScratchFloat> {
    pool: &'a Mutex<Vec<Vec<Vec<T>>>>,
    free: Vec<Vec<T>>,
    taken: Vec<Vec<T>>,
}

impl<'a, T: ScratchFloat> Buffers<'a, T> {
    fn new(scratch: &'a HostScratch) -> Self {
        let pool = T::pool(scratch);
        let free = pool.lock().unwrap_or_else(|e| e.into_inner()).pop().unwrap_or_default();
        Self { pool, free, taken: Vec::new() }
    }

    /// A buffer of `len` values (contents unspecified: every user overwrites it first, except
    /// where noted). Prefers the smallest free buffer that is large enough.
    fn take(&mut self, len: usize) -> Vec<T> {
        let best = (0..self.free.len()).filter(|&i| self.free[i].capacity() >= len).min_by_key(|&i| self.free[i].capacity());
        let mut v = match best.or_else(|| (0..self.free.len()).max_by_key(|&i| self.free[i].capacity())) {
            Some(i) => self.free.swap_remove(i),
            None => Vec::new(),
        };
        v.resize(len, T::zero());
        v
    }

    fn give(&mut self, v: Vec<T>) {
        self.taken.push(v);
    }
}

impl<T: ScratchFloat> Drop for Buffers<'_, T> {
    fn drop(&mut self) {
        let mut set = std::mem::take(&mut self.free);
        set.append(&mut self.taken);
        self.pool.lock().unwrap_or_else(|e| e.into_inner()).push(set);
    }
}

fn host_vec<T: HostFloat>(t: &Tensor) -> Result<Vec<T>> {
    Ok(t.flatten_all()?.to_vec1::<T>()?)
}

fn mat<T>(data: &[T], rows: usize, cols: usize) -> Result<HostMat<'_, T>> {
    Ok(HostMat::new(data, rows, cols)?)
}

/// `dst[j] += Σ_i x[i, j]` over the rows of the row-major `x` with `dst.len()` columns.
fn add_column_sums<T: HostFloat>(dst: &mut [T], x: &[T]) {
    for row in x.chunks_exact(dst.len()) {
        for (d, &v) in dst.iter_mut().zip(row) {
            *d += v;
        }
    }
}

/// The logistic function, without overflow for large |x|.
pub(crate) fn sigmoid<T: HostFloat>(x: T) -> T {
    if x >= T::zero() {
        T::one() / (T::one() + (-x).exp())
    } else {
        let e = x.exp();
        e / (T::one() + e)
    }
}

/// `log(1 + eˣ)` as [`softplus`] computes it.
pub(crate) fn softplus_scalar<T: HostFloat>(x: T) -> T {
    let relu = if x > T::zero() { x } else { T::zero() };
    relu + ((-x.abs()).exp() + T::one()).ln()
}

impl Discriminator {
    /// The loss of [`Discriminator::loss`] and its gradient with respect to every variable, in one
    /// fused host pass on the CPU (f32 or f64) instead of candle's autograd: the policy and
    /// expert rows and the interpolated rows go through the hidden layers together, the input
    /// gradient of the penalty is formed layer by layer as in [`Discriminator::input_grad_of_sum`],
    /// and its weight gradient (second order, through `1 − h²`) is written out by hand; matmuls
    /// use candle's gemm kernels on reused buffers. At a zero input gradient the penalty's
    /// gradient is taken as 0 (PyTorch's norm subgradient). The finite-difference test
    /// `fused_discriminator_gradients_match_autograd_and_finite_differences` checks it against
    /// the autograd path. Other devices and dtypes answer an error: use [`Discriminator::loss`].
    pub fn loss_and_grads(&self, policy: &Tensor, experts: &[Tensor], mix: &Tensor, gp_lambda: f64) -> Result<DiscriminatorGrads> {
        self.loss_and_grads_part(policy, experts, mix, gp_lambda, policy.dims2()?.0)
    }

    /// [`Discriminator::loss_and_grads`] on a part of a batch of `batch_rows` rows per task: the
    /// part's `n ≤ batch_rows` policy rows, the same rows of every task's expert batch, and the
    /// interpolation weights of those rows (`(T·n, width)`, task by task). Every mean is taken
    /// over the whole batch, so the parts' losses and gradients add up to the whole batch's
    /// (the learner runs the parts on separate threads and sums them).
    pub fn loss_and_grads_part(
        &self,
        policy: &Tensor,
        experts: &[Tensor],
        mix: &Tensor,
        gp_lambda: f64,
        batch_rows: usize,
    ) -> Result<DiscriminatorGrads> {
        if !policy.device().is_cpu() {
            return Err(LearnerError::Config("the fused discriminator pass runs on the CPU only".into()));
        }
        self.check_loss_inputs(policy, experts, mix)?;
        if batch_rows < policy.dims2()?.0 {
            return Err(LearnerError::Batch(format!("a part of {} rows of a batch of {batch_rows}", policy.dims2()?.0)));
        }
        let (parts, grads) = match policy.dtype() {
            DType::F32 => {
                let (p, g) = self.fused::<f32>(policy, experts, mix, gp_lambda, batch_rows)?;
                (p, g.into_iter().map(|(v, shape)| Tensor::from_vec(v, shape, policy.device())).collect::<candle_core::Result<Vec<_>>>()?)
            }
            DType::F64 => {
                let (p, g) = self.fused::<f64>(policy, experts, mix, gp_lambda, batch_rows)?;
                (p, g.into_iter().map(|(v, shape)| Tensor::from_vec(v, shape, policy.device())).collect::<candle_core::Result<Vec<_>>>()?)
            }
            other => return Err(LearnerError::Config(format!("the fused discriminator pass needs f32 or f64, not {other:?}"))),
        };
        // `grads` follows the layers (weight, bias per layer); `vars()` is sorted by name.
        let mut by_name: std::collections::HashMap<String, Tensor> = self.mlp.vars("disc").into_iter().map(|(n, _)| n).zip(grads).collect();
        let grads = self
            .vars()
            .into_iter()
            .map(|(n, _)| {
                let g = by_name.remove(&n).expect("every variable has a gradient");
                (n, g)
            })
            .collect();
        let [bce, gradient_penalty, expert_accuracy] = parts;
        Ok(DiscriminatorGrads { total: bce + gradient_penalty, bce, gradient_penalty, expert_accuracy, grads })
    }

    fn check_loss_inputs(&self, policy: &Tensor, experts: &[Tensor], mix: &Tensor) -> Result<()> {
        let t = self.tasks;
        let (n, width) = policy.dims2()?;
        if experts.len() != t {
            return Err(LearnerError::Batch(format!("the discriminator has {t} tasks but got {} expert batches", experts.len())));
        }
        for (i, e) in experts.iter().enumerate() {
            if e.dims() != [n, width] {
                return Err(LearnerError::Batch(format!(
                    "expert batch {i} has shape {:?}, expected [{n}, {width}] like the policy batch",
                    e.dims()
                )));
            }
        }
        if mix.dims() != [t * n, width] {
            return Err(LearnerError::Batch(format!("interpolation weights have shape {:?}, expected [{}, {width}]", mix.dims(), t * n)));
        }
        if width != self.input_dim() {
            return Err(LearnerError::Batch(format!("discriminator rows have {width} columns, the network takes {}", self.input_dim())));
        }
        Ok(())
    }

    /// The fused pass; returns `[bce, penalty, expert accuracy]` and `(values, shape)` of the
    /// gradients layer by layer, weight then bias, every mean over `total` rows per task.
    ///
    /// Notation: rows `0..N` are the policy rows then every task's expert rows (BCE), rows
    /// `N..N+M` the interpolated rows x̂ (penalty); `h_0` is the input, `h_k = tanh(h_{k−1}W_{k−1}ᵀ
    /// + b_{k−1})` for the `K` hidden layers, `s_k = 1 − h_k²`. Penalty chain on the x̂ rows:
    /// `g_K = c = Σ_t W_K[t, :]`, `d_k = s_k ⊙ g_k`, `g_{k−1} = d_k W_{k−1}`, penalty on `‖g_0‖`.
    /// Its backward runs the chain upwards (`W̄_{k−1} += d_kᵀ ḡ_{k−1}`, `d̄_k = ḡ_{k−1} W_{k−1}ᵀ`,
    /// `ḡ_k = d̄_k ⊙ s_k`, `s̄_k = d̄_k ⊙ g_k`, so `h̄_k += −2 h_k ⊙ s̄_k`; at the top
    /// `c̄ = colsum(d̄_K ⊙ s_K)` goes to every row of `W̄_K`), then one ordinary backward through
    /// the hidden layers carries the BCE rows' and the x̂ rows' `h̄` together.
    #[allow(clippy::type_complexity)]
    fn fused<T: ScratchFloat>(
        &self,
        policy: &Tensor,
        experts: &[Tensor],
        mix: &Tensor,
        gp_lambda: f64,
        total: usize,
    ) -> Result<([f64; 3], Vec<(Vec<T>, Vec<usize>)>)> {
        let t = self.tasks;
        let (n, width) = policy.dims2()?;
        let total_gp = t * total; // the interpolated rows of the whole batch
        let layers = self.mlp.layers();
        let hidden_layers = layers.len() - 1; // K
        let dims: Vec<usize> = std::iter::once(width).chain(layers.iter().map(|l| l.out_dim())).collect(); // d_0 ..= d_{K+1} = T
        let weights: Vec<Vec<T>> = layers.iter().map(|l| host_vec(l.weight(Weights::Online))).collect::<Result<_>>()?;
        let biases: Vec<Vec<T>> = layers.iter().map(|l| host_vec(l.bias(Weights::Online))).collect::<Result<_>>()?;
        let rows_bce = (t + 1) * n; // N
        let rows_gp = t * n; // M
        let rows = rows_bce + rows_gp; // R
        let mut buf = Buffers::<T>::new(&self.scratch);

        // h_0: policy rows, expert rows, x̂ = u ⊙ tiled policy + (1 − u) ⊙ expert.
        let policy_v: Vec<T> = host_vec(policy)?;
        let mix_v: Vec<T> = host_vec(mix)?;
        let mut h0 = buf.take(rows * width);
        h0[..n * width].copy_from_slice(&policy_v);
        for (i, e) in experts.iter().enumerate() {
            let e: Vec<T> = host_vec(e)?;
            h0[(1 + i) * n * width..(2 + i) * n * width].copy_from_slice(&e);
            let base = rows_bce * width + i * n * width;
            for j in 0..n * width {
                let u = mix_v[i * n * width + j];
                h0[base + j] = u * policy_v[j] + (T::one() - u) * e[j];
            }
        }

        // Forward through the hidden layers, all rows.
        let mut h: Vec<Vec<T>> = vec![h0];
        for k in 0..hidden_layers {
            let (din, dout) = (dims[k], dims[k + 1]);
            let mut out = buf.take(rows * dout);
            host_matmul(&mut out, false, mat(&h[k], rows, din)?, mat(&weights[k], dout, din)?.t())?;
            for row in out.chunks_exact_mut(dout) {
                row.iter_mut().zip(&biases[k]).for_each(|(v, &b)| *v += b);
                T::tanh_in_place(row);
            }
            h.push(out);
        }
        let top = dims[hidden_layers]; // d_K
        let h_top = &h[hidden_layers];

        // Logits of the BCE rows and the BCE gradient dL (N × T).
        let mut logits = buf.take(rows_bce * t);
        host_matmul(&mut logits, false, mat(&h_top[..rows_bce * top], rows_bce, top)?, mat(&weights[hidden_layers], t, top)?.t())?;
        for row in logits.chunks_exact_mut(t) {
            row.iter_mut().zip(&biases[hidden_layers]).for_each(|(v, &b)| *v += b);
        }
        let mut dl = buf.take(rows_bce * t);
        dl.iter_mut().for_each(|v| *v = T::zero());
        let (mut sp_policy, mut sp_expert, mut accuracy) = (0.0f64, 0.0f64, 0.0f64);
        let policy_scale = T::from_f64(0.5 / (total * t) as f64);
        for j in 0..n * t {
            sp_policy += softplus_scalar(logits[j]).to_f64();
            dl[j] = policy_scale * sigmoid(logits[j]);
        }
        let expert_scale = T::from_f64(0.5 / (t * total) as f64);
        for i in 0..t {
            for r in 0..n {
                let at = (n + i * n + r) * t + i;
                let own = logits[at];
                sp_expert += softplus_scalar(-own).to_f64();
                accuracy += sigmoid(own).to_f64();
                dl[at] = -(expert_scale * sigmoid(-own));
            }
        }
        let bce = 0.5 * (sp_policy / (total * t) as f64 + sp_expert / (t * total) as f64);
        let expert_accuracy = accuracy / (t * total) as f64;

        // Penalty chain downwards on the x̂ rows: d_k, g_{k−1}.
        let gp_rows = |d: usize| -> std::ops::Range<usize> { rows_bce * d..rows * d };
        let mut c = vec![T::zero(); top];
        add_column_sums(&mut c, &weights[hidden_layers]);
        let mut d_bufs: Vec<Vec<T>> = vec![Vec::new(); hidden_layers + 1]; // d_k at index k (1..=K)
        let mut g_bufs: Vec<Vec<T>> = vec![Vec::new(); hidden_layers + 1]; // g_k at index k (0..K)
        for k in (1..=hidden_layers).rev() {
            let dk_dim = dims[k];
            let hk = &h[k][gp_rows(dk_dim)];
            let mut d = buf.take(rows_gp * dk_dim);
            if k == hidden_layers {
                for (drow, hrow) in d.chunks_exact_mut(dk_dim).zip(hk.chunks_exact(dk_dim)) {
                    for ((dv, &hv), &cv) in drow.iter_mut().zip(hrow).zip(&c) {
                        *dv = (T::one() - hv * hv) * cv;
                    }
                }
            } else {
                for ((dv, &hv), &gv) in d.iter_mut().zip(hk).zip(&g_bufs[k]) {
                    *dv = (T::one() - hv * hv) * gv;
                }
            }
            let mut g = buf.take(rows_gp * dims[k - 1]);
            host_matmul(&mut g, false, mat(&d, rows_gp, dk_dim)?, mat(&weights[k - 1], dk_dim, dims[k - 1])?)?;
            d_bufs[k] = d;
            g_bufs[k - 1] = g;
        }

        // The penalty and ḡ_0 = ∂P/∂g_0.
        let lambda = gp_lambda;
        let mut penalty = 0.0f64;
        let mut gbar = std::mem::take(&mut g_bufs[0]);
        for row in gbar.chunks_exact_mut(width) {
            let norm = row.iter().map(|&v| v * v).sum::<T>().sqrt();
            let gap = norm.to_f64() - 1.0;
            penalty += gap * gap;
            let scale = if norm > T::zero() { T::from_f64(2.0 * lambda / total_gp as f64) * (norm - T::one()) / norm } else { T::zero() };
            row.iter_mut().for_each(|v| *v *= scale);
        }
        let gradient_penalty = lambda * penalty / total_gp as f64;

        // Gradients, layer by layer (weight, bias).
        let mut w_grads: Vec<Vec<T>> = (0..layers.len()).map(|k| vec![T::zero(); dims[k + 1] * dims[k]]).collect();
        let mut b_grads: Vec<Vec<T>> = (0..layers.len()).map(|k| vec![T::zero(); dims[k + 1]]).collect();

        // Penalty chain upwards: ḡ_{k−1} → W̄_{k−1}, d̄_k → ḡ_k, s̄_k (kept in g_bufs[k]).
        let mut c_bar = vec![T::zero(); top];
        for k in 1..=hidden_layers {
            let (dk_dim, dprev) = (dims[k], dims[k - 1]);
            host_matmul(&mut w_grads[k - 1], true, mat(&d_bufs[k], rows_gp, dk_dim)?.t(), mat(&gbar, rows_gp, dprev)?)?;
            let mut dbar = buf.take(rows_gp * dk_dim);
            host_matmul(&mut dbar, false, mat(&gbar, rows_gp, dprev)?, mat(&weights[k - 1], dk_dim, dprev)?.t())?;
            buf.give(std::mem::take(&mut gbar));
            let hk = &h[k][gp_rows(dk_dim)];
            if k == hidden_layers {
                // s̄_K = d̄_K ⊙ c (kept in d̄'s place), c̄ = colsum(d̄_K ⊙ s_K).
                for (drow, hrow) in dbar.chunks_exact_mut(dk_dim).zip(hk.chunks_exact(dk_dim)) {
                    for (((dv, &hv), &cv), cb) in drow.iter_mut().zip(hrow).zip(&c).zip(c_bar.iter_mut()) {
                        *cb += *dv * (T::one() - hv * hv);
                        *dv *= cv;
                    }
                }
                g_bufs[k] = dbar;
            } else {
                // ḡ_k = d̄_k ⊙ s_k (into d̄'s place), s̄_k = d̄_k ⊙ g_k (into g_k's place).
                for ((dv, &hv), gv) in dbar.iter_mut().zip(hk).zip(g_bufs[k].iter_mut()) {
                    *gv = *dv * *gv;
                    *dv *= T::one() - hv * hv;
                }
                gbar = dbar;
            }
        }
        for row in w_grads[hidden_layers].chunks_exact_mut(top) {
            row.iter_mut().zip(&c_bar).for_each(|(w, &cb)| *w += cb);
        }

        // Output layer: W̄_K += dLᵀ h_K (BCE rows), b̄_K = colsum(dL); h̄_K on every row.
        host_matmul(&mut w_grads[hidden_layers], true, mat(&dl, rows_bce, t)?.t(), mat(&h_top[..rows_bce * top], rows_bce, top)?)?;
        add_column_sums(&mut b_grads[hidden_layers], &dl);
        let mut hbar = buf.take(rows * top);
        host_matmul(&mut hbar[..rows_bce * top], false, mat(&dl, rows_bce, t)?, mat(&weights[hidden_layers], t, top)?)?;

        // Hidden layers downwards: z̄_k = (h̄_k − 2 h_k ⊙ s̄_k [x̂ rows]) ⊙ s_k.
        for k in (1..=hidden_layers).rev() {
            let (dk_dim, dprev) = (dims[k], dims[k - 1]);
            let two = T::from_f64(2.0);
            let split = rows_bce * dk_dim;
            let (bce_part, gp_part) = hbar.split_at_mut(split);
            for (zv, &hv) in bce_part.iter_mut().zip(&h[k][..split]) {
                *zv *= T::one() - hv * hv;
            }
            let direct = &g_bufs[k];
            if k == hidden_layers {
                // The x̂ rows get no BCE gradient: h̄ there is the direct term alone.
                for ((zv, &hv), &sb) in gp_part.iter_mut().zip(&h[k][split..]).zip(direct) {
                    let s = T::one() - hv * hv;
                    *zv = -(two * hv * sb) * s;
                }
            } else {
                for ((zv, &hv), &sb) in gp_part.iter_mut().zip(&h[k][split..]).zip(direct) {
                    let s = T::one() - hv * hv;
                    *zv = (*zv - two * hv * sb) * s;
                }
            }
            host_matmul(&mut w_grads[k - 1], true, mat(&hbar, rows, dk_dim)?.t(), mat(&h[k - 1], rows, dprev)?)?;
            add_column_sums(&mut b_grads[k - 1], &hbar);
            if k > 1 {
                let mut next = buf.take(rows * dprev);
                host_matmul(&mut next, false, mat(&hbar, rows, dk_dim)?, mat(&weights[k - 1], dk_dim, dprev)?)?;
                buf.give(std::mem::replace(&mut hbar, next));
            }
        }
        buf.give(hbar);
        buf.give(logits);
        buf.give(dl);
        for v in h.into_iter().chain(d_bufs).chain(g_bufs).chain(std::iter::once(gbar)) {
            if v.capacity() > 0 {
                buf.give(v);
            }
        }

        let mut out = Vec::with_capacity(2 * layers.len());
        for (k, (w, b)) in w_grads.into_iter().zip(b_grads).enumerate() {
            out.push((w, vec![dims[k + 1], dims[k]]));
            out.push((b, vec![dims[k + 1]]));
        }
        Ok(([bce, gradient_penalty, expert_accuracy], out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::backprop::GradStore;
    use lfgp_policy::{Linear, Noise};
    use rand::SeedableRng;

    fn scalar(t: &Tensor) -> f64 {
        t.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap()
    }

    fn flat(t: &Tensor) -> Vec<f64> {
        t.flatten_all().unwrap().to_dtype(DType::F64).unwrap().to_vec1().unwrap()
    }

    /// A batch for `disc` with `n` rows per source.
    fn batch(disc: &Discriminator, n: usize, seed: u64, dtype: DType) -> (Tensor, Vec<Tensor>, Tensor) {
        let mut noise = Noise::from_seed(seed);
        let w = disc.input_dim();
        let policy = noise.normal((n, w), dtype, &Device::Cpu).unwrap();
        let experts = (0..disc.tasks()).map(|_| noise.normal((n, w), dtype, &Device::Cpu).unwrap()).collect();
        let mix = noise.uniform((disc.tasks() * n, w), dtype, &Device::Cpu).unwrap();
        (policy, experts, mix)
    }

    /// The fused pass against the autograd path: same loss parts, same gradients, for one and two
    /// hidden layers.
    #[test]
    fn fused_discriminator_gradients_match_autograd_and_finite_differences() {
        let configs =
            [DiscriminatorConfig { input_dim: 5, hidden: 6, tasks: 3 }, DiscriminatorConfig { input_dim: 4, hidden: 7, tasks: 1 }];
        for (c, cfg) in configs.into_iter().enumerate() {
            let disc = Discriminator::new(cfg, &mut ChaCha8Rng::seed_from_u64(11 + c as u64), DType::F64, &Device::Cpu).unwrap();
            let (policy, experts, mix) = batch(&disc, 4, 2 + c as u64, DType::F64);
            let reference = disc.loss(&policy, &experts, &mix, 10.0).unwrap();
            assert!(scalar(&reference.gradient_penalty) > 0.1, "the penalty must matter in this test");
            let grads: GradStore = reference.total.backward().unwrap();
            // Twice: the second pass reuses the first one's buffers.
            for _ in 0..2 {
                let fused = disc.loss_and_grads(&policy, &experts, &mix, 10.0).unwrap();
                assert!((fused.bce - scalar(&reference.bce)).abs() < 1e-13, "bce {} vs {}", fused.bce, scalar(&reference.bce));
                assert!((fused.gradient_penalty - scalar(&reference.gradient_penalty)).abs() < 1e-12);
                assert!((fused.total - scalar(&reference.total)).abs() < 1e-12);
                assert!((fused.expert_accuracy - scalar(&reference.expert_accuracy)).abs() < 1e-13);
                let vars = disc.vars();
                assert_eq!(
                    fused.grads.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(),
                    vars.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>()
                );
                for ((name, g), (_, v)) in fused.grads.iter().zip(&vars) {
                    let want = grads.get(v.as_tensor()).map(flat).unwrap_or_else(|| vec![0.0; v.elem_count()]);
                    let got = flat(g);
                    for (j, (a, b)) in got.iter().zip(&want).enumerate() {
                        assert!((a - b).abs() <= 1e-11 * (1.0 + b.abs()), "{name}[{j}]: fused {a} vs autograd {b}");
                    }
                }
            }
            // And one finite difference per variable, on the fused loss itself.
            let fused = disc.loss_and_grads(&policy, &experts, &mix, 10.0).unwrap();
            for ((name, g), (_, v)) in fused.grads.iter().zip(&disc.vars()) {
                let base = flat(v.as_tensor());
                let j = base.len() / 2;
                let set = |x: f64| {
                    let mut p = base.clone();
                    p[j] = x;
                    v.set(&Tensor::from_vec(p, v.shape().clone(), &Device::Cpu).unwrap()).unwrap();
                };
                let h = 1e-5;
                set(base[j] + h);
                let plus = disc.loss_and_grads(&policy, &experts, &mix, 10.0).unwrap().total;
                set(base[j] - h);
                let minus = disc.loss_and_grads(&policy, &experts, &mix, 10.0).unwrap().total;
                set(base[j]);
                let fd = (plus - minus) / (2.0 * h);
                let got = flat(g)[j];
                assert!((fd - got).abs() < 1e-7 * (1.0 + fd.abs()), "{name}[{j}]: fused {got} vs finite difference {fd}");
            }
        }
    }

    /// The paper's sizes in f32: the fused pass agrees with autograd to f32 rounding.
    #[test]
    fn fused_discriminator_matches_autograd_in_f32_at_paper_width() {
        let cfg = DiscriminatorConfig { input_dim: 64, hidden: 256, tasks: 6 };
        let disc = Discriminator::new(cfg, &mut ChaCha8Rng::seed_from_u64(3), DType::F32, &Device::Cpu).unwrap();
        let (policy, experts, mix) = batch(&disc, 16, 4, DType::F32);
        let reference = disc.loss(&policy, &experts, &mix, 10.0).unwrap();
        let grads = reference.total.backward().unwrap();
        let fused = disc.loss_and_grads(&policy, &experts, &mix, 10.0).unwrap();
        assert!((fused.total - scalar(&reference.total)).abs() < 1e-4 * (1.0 + fused.total.abs()));
        for ((name, g), (_, v)) in fused.grads.iter().zip(&disc.vars()) {
            let want = flat(grads.get(v.as_tensor()).unwrap());
            let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let worst = flat(g).iter().zip(&want).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(worst <= 1e-4 * scale.max(1e-3), "{name}: worst difference {worst} at scale {scale}");
        }
    }

    /// A zero output layer: zero input gradient, penalty exactly λ, and (by the norm's
    /// subgradient) no NaN in the fused gradients.
    #[test]
    fn fused_pass_at_zero_input_gradient_is_finite() {
        let dev = Device::Cpu;
        let l1 =
            Linear::from_tensors(&Tensor::new(&[[0.5f64, -0.3], [0.2, 0.8]], &dev).unwrap(), &Tensor::new(&[0.1f64, -0.2], &dev).unwrap())
                .unwrap();
        let l2 = Linear::from_tensors(&Tensor::zeros((3, 2), DType::F64, &dev).unwrap(), &Tensor::new(&[0.5f64, -1.0, 2.0], &dev).unwrap())
            .unwrap();
        let disc = Discriminator::from_mlp(Mlp::from_layers(vec![l1, l2], Activation::Tanh)).unwrap();
        let x = Tensor::new(&[[1.0f64, 2.0]], &dev).unwrap();
        let step = disc.loss_and_grads(&x, &[x.clone(), x.clone(), x.clone()], &Tensor::full(0.5f64, (3, 2), &dev).unwrap(), 10.0).unwrap();
        assert_eq!(step.gradient_penalty, 10.0);
        assert!(step.grads.iter().all(|(_, g)| flat(g).iter().all(|v| v.is_finite())));
        assert!(disc.loss_and_grads(&x, std::slice::from_ref(&x), &Tensor::full(0.5f64, (3, 2), &dev).unwrap(), 10.0).is_err());
    }
}
