//! The SAC losses of [`crate::sac`] and their gradients in one host pass on the CPU, instead of
//! candle's autograd: the same critic, policy and temperature losses, written out layer by layer
//! over the networks' own storage ([`lfgp_policy::NetworkTensors`]), with every matrix product
//! on candle's gemm kernels ([`host_matmul`]) and no graph, no per-op tensors, no zeroed
//! gradient stores: per-op work that the autograd path paid on every op, and once more in every
//! row part of a batch. The module tests check every loss and gradient against the autograd path
//! ([`crate::sac::critic_loss`], [`crate::sac::actor_losses`]) in f64 and f32, whose gradients
//! the finite-difference tests (`tests/it/gradients.rs`) check.
//!
//! Notation (one row part of `n` rows, the batch's `N` rows normalising every sum, `T` tasks,
//! `A` action columns, `F` feature columns): the trunk's features `f = relu(trunk(s))` (`f = s`
//! without a trunk), the policy heads' output `(μ, ρ)`, `σ = softplus(ρ) + MIN_STD`,
//! `u = μ + σ ε`, `a = tanh u`, `log π = Σ_d [−ε²/2 − ln σ − 2 (ln 2 − u − softplus(−2u)) −
//! ln √(2π)]`, the Q heads reading `[f, a]`.

use crate::discriminator::{sigmoid, softplus_scalar as softplus};
use crate::error::{LearnerError, Result};
use crate::sac::SacBatch;
use candle_core::{DType, Tensor, TensorId};
use lfgp_policy::{HostFloat, HostMat, NetworkTensors, StackTensors, host_matmul, host_matmul_strided};

/// A row-major host matrix of the part's rows.
fn mat<T>(data: &[T], rows: usize, cols: usize) -> Result<HostMat<'_, T>> {
    Ok(HostMat::new(data, rows, cols)?)
}

/// The values of a contiguous CPU tensor, borrowed from its storage for the life of the guard
/// (the optimizers write the weights only after the pass has given every borrow back).
pub(crate) struct Borrowed<'a> {
    guards: Vec<(candle_core::StorageRef<'a>, usize, usize)>,
}

impl<'a> Borrowed<'a> {
    pub(crate) fn new(tensors: &[&'a Tensor]) -> Result<Self> {
        let guards = tensors
            .iter()
            .map(|t| {
                let (storage, layout) = t.storage_and_layout();
                let (start, end) =
                    layout.contiguous_offsets().ok_or_else(|| LearnerError::Config("the host SAC pass needs contiguous weights".into()))?;
                Ok((storage, start, end))
            })
            .collect::<Result<_>>()?;
        Ok(Self { guards })
    }

    pub(crate) fn slices<T: HostFloat>(&self) -> Result<Vec<&[T]>> {
        self.guards
            .iter()
            .map(|(g, start, end)| match &**g {
                candle_core::Storage::Cpu(cpu) => Ok(&cpu.as_slice::<T>()?[*start..*end]),
                _ => Err(LearnerError::Config("the host SAC pass runs on the CPU only".into())),
            })
            .collect()
    }
}

/// One layer's weights as host slices: `w` `(heads, out, in)`, `b` `(heads, out)`.
#[derive(Clone, Copy)]
struct Layer<'a, T> {
    w: &'a [T],
    b: &'a [T],
    din: usize,
    dout: usize,
}

impl<'a, T> Layer<'a, T> {
    fn w_head(&self, h: usize) -> &'a [T] {
        &self.w[h * self.dout * self.din..(h + 1) * self.dout * self.din]
    }
    fn b_head(&self, h: usize) -> &'a [T] {
        &self.b[h * self.dout..(h + 1) * self.dout]
    }
}

/// A stack of `heads` ReLU MLPs as host slices.
#[derive(Clone)]
struct Stack<'a, T> {
    heads: usize,
    layers: Vec<Layer<'a, T>>,
}

/// Every network of the actor-critic as host slices of one weight view.
#[derive(Clone)]
pub(crate) struct HostNets<'a, T> {
    trunk: Option<Stack<'a, T>>,
    policy: Stack<'a, T>,
    q1: Stack<'a, T>,
    q2: Stack<'a, T>,
}

/// The tensors of `nets` a pass reads, in a fixed order: trunk, policy, Q1, Q2, layer by layer,
/// weight then bias, online (and, for the trunk and the Q heads, target after them).
pub(crate) fn pass_tensors<'a>(nets: &NetworkTensors<'a>, targets: bool) -> Vec<&'a Tensor> {
    let mut out = Vec::new();
    let mut stack = |s: &StackTensors<'a>, with_target: bool| {
        for l in &s.layers {
            out.extend([l.weight, l.bias]);
        }
        if with_target {
            for l in &s.layers {
                out.extend([l.target_weight, l.target_bias]);
            }
        }
    };
    if let Some(t) = &nets.trunk {
        stack(t, targets);
    }
    stack(&nets.policy, false);
    stack(&nets.q1, targets);
    stack(&nets.q2, targets);
    out
}

/// Borrows what [`pass_tensors`] lists.
pub(crate) fn borrow<'a>(nets: &NetworkTensors<'a>, targets: bool) -> Result<Borrowed<'a>> {
    Borrowed::new(&pass_tensors(nets, targets))
}

/// The online and (with `targets`) target views over the borrowed slices.
pub(crate) fn host_nets<'b, T: HostFloat>(
    nets: &NetworkTensors<'_>,
    slices: &[&'b [T]],
    targets: bool,
) -> (HostNets<'b, T>, Option<HostNets<'b, T>>) {
    let mut i = 0;
    let mut take = |s: &StackTensors<'_>, with_target: bool| -> (Stack<'b, T>, Option<Stack<'b, T>>) {
        let mut read = || {
            let layers = s
                .layers
                .iter()
                .map(|l| {
                    let layer = Layer { w: slices[i], b: slices[i + 1], din: l.in_dim, dout: l.out_dim };
                    i += 2;
                    layer
                })
                .collect();
            Stack { heads: s.heads, layers }
        };
        let online = read();
        let target = if with_target { Some(read()) } else { None };
        (online, target)
    };
    let trunk = nets.trunk.as_ref().map(|t| take(t, targets));
    let (policy, _) = take(&nets.policy, false);
    let (q1, q1t) = take(&nets.q1, targets);
    let (q2, q2t) = take(&nets.q2, targets);
    let target = targets.then(|| HostNets {
        trunk: trunk.as_ref().map(|t| t.1.clone().expect("trunk target")),
        policy: policy.clone(),
        q1: q1t.expect("q1 target"),
        q2: q2t.expect("q2 target"),
    });
    (HostNets { trunk: trunk.map(|t| t.0), policy, q1, q2 }, target)
}

/// The gradients of one stack, layer by layer, `(weight, bias)`, zero-initialised.
#[derive(Clone)]
struct StackGrads<T> {
    layers: Vec<(Vec<T>, Vec<T>)>,
}

impl<T: HostFloat> StackGrads<T> {
    fn zeros(s: &Stack<'_, T>) -> Self {
        Self { layers: s.layers.iter().map(|l| (vec![T::zero(); l.w.len()], vec![T::zero(); l.b.len()])).collect() }
    }

    fn add(&mut self, other: &Self) {
        for ((w, b), (ow, ob)) in self.layers.iter_mut().zip(&other.layers) {
            w.iter_mut().zip(ow).for_each(|(x, &y)| *x += y);
            b.iter_mut().zip(ob).for_each(|(x, &y)| *x += y);
        }
    }
}

/// The activations of a stack's forward pass, after each layer's ReLU (the last layer's
/// without). Layer 0 reads one input shared by every head, so all heads' first layers are one
/// product `x · [W_0 … W_{T−1}]ᵀ` and its output is *wide*: `(n, heads · out)`, head `h` in
/// columns `h · out ..`; the later layers' outputs are `(heads, n, out)`, one block per head.
/// (With one head the two layouts are the same.)
struct Activations<T> {
    acts: Vec<Vec<T>>,
}

impl<T> Activations<T> {
    /// The last layer's output `(heads, n, out)` (stacks of one head, or of two layers or more).
    fn output(&self) -> &[T] {
        self.acts.last().expect("a stack has layers")
    }
}

/// Head `h`'s input of layer `l ≥ 1`: a column block of the wide layer 0, or its own block.
fn head_input<'x, T>(s: &Stack<'_, T>, acts: &'x [Vec<T>], l: usize, h: usize, n: usize) -> Result<HostMat<'x, T>> {
    let din = s.layers[l].din;
    if l == 1 {
        Ok(HostMat::with_row_stride(&acts[0][h * din..], n, din, s.heads * din)?)
    } else {
        mat(&acts[l - 1][h * n * din..], n, din)
    }
}

/// `max(0, x)` in place, written as a select (not a conditional store) so that it vectorises.
fn relu_in_place<T: HostFloat>(x: &mut [T]) {
    x.iter_mut().for_each(|v| *v = if *v > T::zero() { *v } else { T::zero() });
}

fn init_bias<T: HostFloat>(dst: &mut [T], b: &[T]) {
    for row in dst.chunks_exact_mut(b.len()) {
        row.copy_from_slice(b);
    }
}

/// A stack's forward pass on `n` rows of `x` `(n, in)` (or, with `actions` `(heads, n, A)`, one
/// block per head, of the input `[x, a_h]`: `x` `(n, F)` and the first layer's product taken in
/// two parts, so that the per-head actions need no concatenated copy), a ReLU after every layer but the last (and after the
/// last too with `relu_last`).
fn forward<T: HostFloat>(s: &Stack<'_, T>, n: usize, x: &[T], actions: Option<&[T]>, relu_last: bool) -> Result<Activations<T>> {
    let last = s.layers.len() - 1;
    let heads = s.heads;
    let mut acts: Vec<Vec<T>> = Vec::with_capacity(s.layers.len());
    // Layer 0, every head at once.
    let first = s.layers[0];
    let (din, wide) = (first.din, heads * first.dout);
    let mut out = vec![T::zero(); n * wide];
    init_bias(&mut out, first.b);
    match actions {
        None => host_matmul(&mut out, true, mat(x, n, din)?, mat(first.w, wide, din)?.t())?,
        Some(a) => {
            let fx = x.len() / n.max(1);
            let a_dim = din - fx;
            host_matmul(&mut out, true, mat(x, n, fx)?, HostMat::with_row_stride(first.w, wide, fx, din)?.t())?;
            for h in 0..heads {
                let w_a = HostMat::with_row_stride(&first.w_head(h)[fx..], first.dout, a_dim, din)?;
                host_matmul_strided(&mut out[h * first.dout..], wide, true, mat(&a[h * n * a_dim..], n, a_dim)?, w_a.t())?;
            }
        }
    }
    if last > 0 || relu_last {
        relu_in_place(&mut out);
    }
    acts.push(out);
    // Later layers, head by head.
    for l in 1..s.layers.len() {
        let layer = s.layers[l];
        let (din, dout) = (layer.din, layer.dout);
        let mut out = vec![T::zero(); heads * n * dout];
        for h in 0..heads {
            let dst = &mut out[h * n * dout..(h + 1) * n * dout];
            init_bias(dst, layer.b_head(h));
            host_matmul(dst, true, head_input(s, &acts, l, h, n)?, mat(layer.w_head(h), dout, din)?.t())?;
        }
        if l < last || relu_last {
            relu_in_place(&mut out);
        }
        acts.push(out);
    }
    Ok(Activations { acts })
}

/// What a stack's backward forms besides what flows through it.
struct Backward<'g, T> {
    /// Weight and bias gradients, accumulated (`None`: the weights are read detached).
    grads: Option<&'g mut StackGrads<T>>,
    /// The gradient of the first layer's input.
    input: InputGrad<'g, T>,
}

/// Which gradient of the first layer's input a backward forms.
enum InputGrad<'g, T> {
    /// None (the input is data).
    None,
    /// All columns, summed over heads, into `(n, in)`.
    Shared(&'g mut [T]),
    /// The last `cols` columns (the actions of a Q stack on detached features), one block per
    /// head, into `(heads, n, cols)`.
    LastColumns(&'g mut [T], usize),
}

/// The whole input's gradient into `dx` where something below needs it.
fn input_grad<T>(needed: bool, dx: &mut [T]) -> InputGrad<'_, T> {
    if needed { InputGrad::Shared(dx) } else { InputGrad::None }
}

/// The backward of a stack whose layer 0 read `x` `(n, in)` (needed only for weight gradients):
/// `d_out` `(heads, n, out)` is the gradient of the last layer's output (consumed); the ReLU
/// masks come from the stored activations.
fn backward<T: HostFloat>(
    s: &Stack<'_, T>,
    n: usize,
    x: &[T],
    acts: &Activations<T>,
    mut d_out: Vec<T>,
    back: Backward<'_, T>,
) -> Result<()> {
    let Backward { mut grads, input } = back;
    let heads = s.heads;
    for l in (1..s.layers.len()).rev() {
        let layer = s.layers[l];
        let (din, dout) = (layer.din, layer.dout);
        // Layer l − 1's output gradient: wide for layer 0, per head above.
        let mut d_in = vec![T::zero(); heads * n * din];
        for h in 0..heads {
            let dz = &d_out[h * n * dout..(h + 1) * n * dout];
            if let Some(g) = grads.as_deref_mut() {
                let (gw, gb) = &mut g.layers[l];
                host_matmul(
                    &mut gw[h * dout * din..(h + 1) * dout * din],
                    true,
                    mat(dz, n, dout)?.t(),
                    head_input(s, &acts.acts, l, h, n)?,
                )?;
                let gb = &mut gb[h * dout..(h + 1) * dout];
                for row in dz.chunks_exact(dout) {
                    gb.iter_mut().zip(row).for_each(|(b, &v)| *b += v);
                }
            }
            let w = mat(layer.w_head(h), dout, din)?;
            if l == 1 {
                host_matmul_strided(&mut d_in[h * din..], heads * din, false, mat(dz, n, dout)?, w)?;
            } else {
                host_matmul(&mut d_in[h * n * din..(h + 1) * n * din], false, mat(dz, n, dout)?, w)?;
            }
        }
        // Through the ReLU of layer l − 1: zero where its output was clamped (same layout).
        for (d, &y) in d_in.iter_mut().zip(&acts.acts[l - 1]) {
            *d = if y > T::zero() { *d } else { T::zero() };
        }
        d_out = d_in;
    }
    // Layer 0, every head at once: d_out is wide (n, heads · out).
    let first = s.layers[0];
    let (din, wide) = (first.din, heads * first.dout);
    if let Some(g) = grads {
        let (gw, gb) = &mut g.layers[0];
        host_matmul(gw, true, mat(&d_out, n, wide)?.t(), mat(x, n, din)?)?;
        for row in d_out.chunks_exact(wide) {
            gb.iter_mut().zip(row).for_each(|(b, &v)| *b += v);
        }
    }
    match input {
        InputGrad::None => {}
        InputGrad::Shared(dst) => host_matmul(dst, false, mat(&d_out, n, wide)?, mat(first.w, wide, din)?)?,
        InputGrad::LastColumns(dst, cols) => {
            for h in 0..heads {
                let dz = HostMat::with_row_stride(&d_out[h * first.dout..], n, first.dout, wide)?;
                let w_a = HostMat::with_row_stride(&first.w_head(h)[din - cols..], first.dout, cols, din)?;
                host_matmul(&mut dst[h * n * cols..(h + 1) * n * cols], false, dz, w_a)?;
            }
        }
    }
    Ok(())
}

/// Squashed-Gaussian samples of every head: the head outputs `(T, n, 2A)` and noise `ε`
/// `(T, n, A)` give actions `a` `(T, n, A)`, `log π` `(T, n)`, and (for the backward) `u`, `σ`.
struct Samples<T> {
    action: Vec<T>,
    log_prob: Vec<T>,
    u: Vec<T>,
    std: Vec<T>,
}

fn sample<T: HostFloat>(out: &[T], eps: &[T], rows: usize, a_dim: usize) -> Samples<T> {
    let mut s = Samples {
        action: vec![T::zero(); rows * a_dim],
        log_prob: vec![T::zero(); rows],
        u: vec![T::zero(); rows * a_dim],
        std: vec![T::zero(); rows * a_dim],
    };
    let (min_std, ln2, half_log_2pi) =
        (T::from_f64(lfgp_policy::MIN_STD), T::from_f64(std::f64::consts::LN_2), T::from_f64(lfgp_policy::HALF_LOG_TWO_PI));
    let (half, two) = (T::from_f64(0.5), T::from_f64(2.0));
    for r in 0..rows {
        let mut lp = T::zero();
        for d in 0..a_dim {
            let (mean, raw, e) = (out[r * 2 * a_dim + d], out[r * 2 * a_dim + a_dim + d], eps[r * a_dim + d]);
            let std = softplus(raw) + min_std;
            let u = mean + std * e;
            let gaussian = -(e * e) * half - std.ln();
            let log_det = -u - softplus(-(u * two)) + ln2;
            lp += gaussian - log_det * two - half_log_2pi;
            // In f64, then rounded.
            s.action[r * a_dim + d] = T::from_f64(u.to_f64().tanh());
            s.u[r * a_dim + d] = u;
            s.std[r * a_dim + d] = std;
        }
        s.log_prob[r] = lp;
    }
    s
}

/// What one row part's critic pass gives back.
pub(crate) struct CriticPart<T> {
    /// Its share of the critic loss (summed over its rows, divided by the batch's rows).
    pub loss: f64,
    /// Σ Q1 over its rows and tasks.
    pub q1_sum: f64,
    trunk: Option<StackGrads<T>>,
    q1: StackGrads<T>,
    q2: StackGrads<T>,
}

/// One row part's inputs: `obs`, `next_obs` `(n, obs)`, `action` `(n, A)`, `rewards` `(n, T)`,
/// noise `(T, n, A)`.
pub(crate) struct PartRows<'x, T> {
    pub n: usize,
    pub obs: &'x [T],
    pub action: &'x [T],
    pub next_obs: &'x [T],
    pub rewards: &'x [T],
    pub eps: &'x [T],
}

/// A SAC batch and its rewards as host values, cut into row parts on demand.
pub(crate) struct HostBatch<T> {
    obs: Vec<T>,
    action: Vec<T>,
    next_obs: Vec<T>,
    rewards: Vec<T>,
    n: usize,
    tasks: usize,
    obs_dim: usize,
    action_dim: usize,
}

impl<T: HostFloat> HostBatch<T> {
    /// The batch's values; `rewards` `(n, T)`.
    pub(crate) fn new(batch: &SacBatch, rewards: &Tensor, tasks: usize) -> Result<Self> {
        let (n, obs_dim) = batch.obs.dims2()?;
        let action_dim = batch.action.dims2()?.1;
        Ok(Self {
            obs: host_values(&batch.obs)?,
            action: host_values(&batch.action)?,
            next_obs: host_values(&batch.next_obs)?,
            rewards: host_values(rewards)?,
            n,
            tasks,
            obs_dim,
            action_dim,
        })
    }

    /// The rows `start..start + len` of every task's block of `(T, n, A)` noise.
    pub(crate) fn part_noise(&self, eps: &[T], (start, len): (usize, usize)) -> Vec<T> {
        let (n, a) = (self.n, self.action_dim);
        (0..self.tasks).flat_map(|i| eps[(i * n + start) * a..(i * n + start + len) * a].iter().copied()).collect()
    }

    /// The rows `start..start + len`, with that part's noise `eps` ([`HostBatch::part_noise`]).
    pub(crate) fn part_rows<'x>(&'x self, (start, len): (usize, usize), eps: &'x [T]) -> PartRows<'x, T> {
        let (o, a, t) = (self.obs_dim, self.action_dim, self.tasks);
        PartRows {
            n: len,
            obs: &self.obs[start * o..(start + len) * o],
            action: &self.action[start * a..(start + len) * a],
            next_obs: &self.next_obs[start * o..(start + len) * o],
            rewards: &self.rewards[start * t..(start + len) * t],
            eps,
        }
    }
}

/// The features the heads read: the trunk's ReLU output, or the observations themselves.
fn features<T: HostFloat>(trunk: Option<&Stack<'_, T>>, obs: &[T], n: usize) -> Result<(Option<Activations<T>>, Vec<T>)> {
    match trunk {
        Some(t) => {
            let acts = forward(t, n, obs, None, true)?;
            let f = acts.output().to_vec();
            Ok((Some(acts), f))
        }
        None => Ok((None, obs.to_vec())),
    }
}

/// The critic loss of [`crate::sac::critic_loss`] and its gradients in the critic group, on one
/// row part; `alpha` `(T,)` detached, `batch_rows` the whole batch's rows.
pub(crate) fn critic_part<T: HostFloat>(
    online: &HostNets<'_, T>,
    target: &HostNets<'_, T>,
    rows: &PartRows<'_, T>,
    alpha: &[T],
    gamma: f64,
    batch_rows: usize,
) -> Result<CriticPart<T>> {
    let n = rows.n;
    let t = online.q1.heads;
    let a_dim = rows.action.len() / n;
    // Targets: next actions from the current policy on online (detached) features, target twin Q.
    let (_, f_next) = features(online.trunk.as_ref(), rows.next_obs, n)?;
    let pi = forward(&online.policy, n, &f_next, None, false)?;
    let next = sample(pi.output(), rows.eps, t * n, a_dim);
    let (_, f_next_target) = features(target.trunk.as_ref(), rows.next_obs, n)?;
    let next_actions = Some(&next.action[..]);
    let q1n = forward(&target.q1, n, &f_next_target, next_actions, false)?;
    let q2n = forward(&target.q2, n, &f_next_target, next_actions, false)?;
    let (q1n, q2n) = (q1n.output(), q2n.output());
    let gamma = T::from_f64(gamma);
    let mut y = vec![T::zero(); t * n];
    for (i, &alpha_i) in alpha.iter().enumerate().take(t) {
        for r in 0..n {
            let k = i * n + r;
            let min_q = if q1n[k] < q2n[k] { q1n[k] } else { q2n[k] };
            y[k] = rows.rewards[r * t + i] + (min_q - next.log_prob[k] * alpha_i) * gamma;
        }
    }

    // Online twin Q on [f, a] (a shared by every task), and the squared errors.
    let (trunk_acts, f) = features(online.trunk.as_ref(), rows.obs, n)?;
    let fx = f.len() / n;
    let mut x = vec![T::zero(); n * (fx + a_dim)];
    for r in 0..n {
        x[r * (fx + a_dim)..r * (fx + a_dim) + fx].copy_from_slice(&f[r * fx..(r + 1) * fx]);
        x[r * (fx + a_dim) + fx..(r + 1) * (fx + a_dim)].copy_from_slice(&rows.action[r * a_dim..(r + 1) * a_dim]);
    }
    let q1 = forward(&online.q1, n, &x, None, false)?;
    let q2 = forward(&online.q2, n, &x, None, false)?;
    let scale = T::from_f64(2.0 / batch_rows as f64);
    let (mut loss, mut q1_sum) = (0.0f64, 0.0f64);
    let mut d1 = vec![T::zero(); t * n];
    let mut d2 = vec![T::zero(); t * n];
    {
        let (v1, v2) = (q1.output(), q2.output());
        for k in 0..t * n {
            let (e1, e2) = (v1[k] - y[k], v2[k] - y[k]);
            loss += (e1 * e1).to_f64() + (e2 * e2).to_f64();
            q1_sum += v1[k].to_f64();
            d1[k] = e1 * scale;
            d2[k] = e2 * scale;
        }
    }
    loss /= batch_rows as f64;

    // Backward: both Q stacks (their weights and the gradient of their input), then the trunk.
    let mut g1 = StackGrads::zeros(&online.q1);
    let mut g2 = StackGrads::zeros(&online.q2);
    let width = fx + a_dim;
    let needs_features = online.trunk.is_some();
    let mut dx = if needs_features { vec![T::zero(); n * width] } else { Vec::new() };
    let mut dx2 = if needs_features { vec![T::zero(); n * width] } else { Vec::new() };
    backward(&online.q1, n, &x, &q1, d1, Backward { grads: Some(&mut g1), input: input_grad(needs_features, &mut dx) })?;
    backward(&online.q2, n, &x, &q2, d2, Backward { grads: Some(&mut g2), input: input_grad(needs_features, &mut dx2) })?;
    let trunk = match (&online.trunk, trunk_acts) {
        (Some(stack), Some(acts)) => {
            // ∂/∂f: the feature columns of both stacks' input gradients, through the trunk's last ReLU.
            let mut df = vec![T::zero(); n * fx];
            for r in 0..n {
                for c in 0..fx {
                    let v = dx[r * width + c] + dx2[r * width + c];
                    df[r * fx + c] = if f[r * fx + c] > T::zero() { v } else { T::zero() };
                }
            }
            let mut g = StackGrads::zeros(stack);
            backward(stack, n, rows.obs, &acts, df, Backward { grads: Some(&mut g), input: InputGrad::None })?;
            Some(g)
        }
        _ => None,
    };
    Ok(CriticPart { loss, q1_sum, trunk, q1: g1, q2: g2 })
}

/// What one row part's actor pass gives back.
pub(crate) struct ActorPart<T> {
    /// Its share of the policy loss.
    pub policy_loss: f64,
    /// Its share of the temperature loss.
    pub alpha_loss: f64,
    /// Σ log π over its rows and tasks.
    pub log_prob_sum: f64,
    policy: StackGrads<T>,
    log_alpha: Vec<T>,
}

/// The policy and temperature losses of [`crate::sac::actor_losses`] and their gradients (policy
/// heads, log α) on one row part, the trunk and the critic read detached.
pub(crate) fn actor_part<T: HostFloat>(
    nets: &HostNets<'_, T>,
    obs: &[T],
    eps: &[T],
    n: usize,
    log_alpha: &[T],
    target_entropy: f64,
    batch_rows: usize,
) -> Result<ActorPart<T>> {
    let t = nets.policy.heads;
    let a_dim = eps.len() / (t * n);
    let (_, f) = features(nets.trunk.as_ref(), obs, n)?;
    let pi = forward(&nets.policy, n, &f, None, false)?;
    let out = pi.output();
    let s = sample(out, eps, t * n, a_dim);
    let actions = Some(&s.action[..]);
    let q1 = forward(&nets.q1, n, &f, actions, false)?;
    let q2 = forward(&nets.q2, n, &f, actions, false)?;
    let alpha: Vec<T> = log_alpha.iter().map(|&l| l.exp()).collect();
    let inv_n = T::from_f64(1.0 / batch_rows as f64);
    let (half, two, four) = (T::from_f64(0.5), T::from_f64(2.0), T::from_f64(4.0));
    let (mut policy_loss, mut alpha_loss, mut log_prob_sum) = (0.0f64, 0.0f64, 0.0f64);
    let mut d1 = vec![T::zero(); t * n];
    let mut d2 = vec![T::zero(); t * n];
    let mut log_alpha_grad = vec![T::zero(); t];
    {
        let (v1, v2) = (q1.output(), q2.output());
        for i in 0..t {
            let mut alpha_term = 0.0f64;
            for r in 0..n {
                let k = i * n + r;
                let lp = s.log_prob[k];
                let min_q = if v1[k] < v2[k] { v1[k] } else { v2[k] };
                policy_loss += (lp * alpha[i] - min_q).to_f64();
                alpha_term += (lp + T::from_f64(target_entropy)).to_f64();
                log_prob_sum += lp.to_f64();
                // candle's minimum sends the gradient to the smaller side, half to each on a tie.
                let g = -inv_n;
                (d1[k], d2[k]) = if v1[k] < v2[k] {
                    (g, T::zero())
                } else if v2[k] < v1[k] {
                    (T::zero(), g)
                } else {
                    (g * half, g * half)
                };
            }
            alpha_loss += -alpha[i].to_f64() * alpha_term;
            log_alpha_grad[i] = T::from_f64(-alpha[i].to_f64() * alpha_term / batch_rows as f64);
        }
    }
    policy_loss /= batch_rows as f64;
    alpha_loss /= batch_rows as f64;

    // ∂/∂a through both critics (detached weights, action columns only).
    let mut da = vec![T::zero(); t * n * a_dim];
    let mut da2 = vec![T::zero(); t * n * a_dim];
    backward(&nets.q1, n, &f, &q1, d1, Backward { grads: None, input: InputGrad::LastColumns(&mut da, a_dim) })?;
    backward(&nets.q2, n, &f, &q2, d2, Backward { grads: None, input: InputGrad::LastColumns(&mut da2, a_dim) })?;
    // Through the squashed Gaussian to the head outputs (μ, ρ).
    let mut d_out = vec![T::zero(); t * n * 2 * a_dim];
    for (i, &alpha_i) in alpha.iter().enumerate().take(t) {
        let d_lp = alpha_i * inv_n;
        for r in 0..n {
            let row = i * n + r;
            for d in 0..a_dim {
                let k = row * a_dim + d;
                let (a, u, std, e) = (s.action[k], s.u[k], s.std[k], eps[k]);
                let du = (da[k] + da2[k]) * (T::one() - a * a) + d_lp * (two - four * sigmoid(-(u * two)));
                let dstd = du * e - d_lp / std;
                let raw = out[row * 2 * a_dim + a_dim + d];
                d_out[row * 2 * a_dim + d] = du;
                d_out[row * 2 * a_dim + a_dim + d] = dstd * sigmoid(raw);
            }
        }
    }
    let mut g = StackGrads::zeros(&nets.policy);
    backward(&nets.policy, n, &f, &pi, d_out, Backward { grads: Some(&mut g), input: InputGrad::None })?;
    Ok(ActorPart { policy_loss, alpha_loss, log_prob_sum, policy: g, log_alpha: log_alpha_grad })
}

/// The parts' critic gradients summed in part order, as tensors keyed by the variable they
/// belong to.
pub(crate) fn critic_grads<T: HostFloat>(nets: &NetworkTensors<'_>, parts: Vec<CriticPart<T>>) -> Result<Vec<(TensorId, Tensor)>> {
    let mut parts = parts.into_iter();
    let mut sum = parts.next().ok_or_else(|| LearnerError::Batch("no critic parts".into()))?;
    for p in parts {
        if let (Some(a), Some(b)) = (sum.trunk.as_mut(), p.trunk.as_ref()) {
            a.add(b);
        }
        sum.q1.add(&p.q1);
        sum.q2.add(&p.q2);
    }
    let mut out = Vec::new();
    if let (Some(stack), Some(g)) = (&nets.trunk, sum.trunk) {
        out.extend(tensors_of(stack, g)?);
    }
    out.extend(tensors_of(&nets.q1, sum.q1)?);
    out.extend(tensors_of(&nets.q2, sum.q2)?);
    Ok(out)
}

/// The parts' policy and log α gradients summed in part order.
pub(crate) fn actor_grads<T: HostFloat>(
    nets: &NetworkTensors<'_>,
    log_alpha: &Tensor,
    parts: Vec<ActorPart<T>>,
) -> Result<(Vec<(TensorId, Tensor)>, Tensor)> {
    let mut parts = parts.into_iter();
    let mut sum = parts.next().ok_or_else(|| LearnerError::Batch("no actor parts".into()))?;
    for p in parts {
        sum.policy.add(&p.policy);
        sum.log_alpha.iter_mut().zip(&p.log_alpha).for_each(|(x, &y)| *x += y);
    }
    let alpha_grad = Tensor::from_vec(sum.log_alpha, log_alpha.dims(), log_alpha.device())?;
    Ok((tensors_of(&nets.policy, sum.policy)?, alpha_grad))
}

fn tensors_of<T: HostFloat>(stack: &StackTensors<'_>, grads: StackGrads<T>) -> Result<Vec<(TensorId, Tensor)>> {
    let mut out = Vec::with_capacity(2 * stack.layers.len());
    for (l, (w, b)) in stack.layers.iter().zip(grads.layers) {
        out.push((l.weight.id(), Tensor::from_vec(w, l.weight.dims(), l.weight.device())?));
        out.push((l.bias.id(), Tensor::from_vec(b, l.bias.dims(), l.bias.device())?));
    }
    Ok(out)
}

/// Host values of a (small) tensor: the batch, the rewards, the noise, log α.
pub(crate) fn host_values<T: HostFloat>(t: &Tensor) -> Result<Vec<T>> {
    Ok(t.flatten_all()?.to_vec1::<T>()?)
}

/// Whether the host pass runs these networks and batch: CPU, f32 or f64, and stacks of several
/// heads with two layers or more (a one-layer stack's output would be in the wide layout of
/// [`Activations`]).
pub(crate) fn applies(nets: &NetworkTensors<'_>, obs: &Tensor) -> bool {
    let layered = |s: &StackTensors<'_>| s.heads == 1 || s.layers.len() >= 2;
    obs.device().is_cpu()
        && matches!(obs.dtype(), DType::F32 | DType::F64)
        && nets.policy.layers[0].weight.dtype() == obs.dtype()
        && [&nets.policy, &nets.q1, &nets.q2].into_iter().all(layered)
        && nets.trunk.as_ref().is_none_or(|t| t.heads == 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sac::{SacBatch, actor_losses, critic_loss, named};
    use candle_core::{Device, Var};
    use lfgp_policy::{ActorCritic, ActorCriticConfig, DacNets, DacNetsConfig, MultitaskActorCritic, Noise};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The largest |a − b| over the values, relative to the largest |b| (at least 1e-3).
    fn rel_err(a: &Tensor, b: &Tensor) -> f64 {
        let a: Vec<f64> = a.to_dtype(DType::F64).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        let b: Vec<f64> = b.to_dtype(DType::F64).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(1e-3f64, |m, v| m.max(v.abs()));
        a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / scale
    }

    fn scalar(t: &Tensor) -> f64 {
        t.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap()
    }

    struct Case {
        batch: SacBatch,
        rewards: Tensor,
        eps_next: Tensor,
        eps: Tensor,
        log_alpha: Var,
    }

    fn case<M: ActorCritic>(model: &M, n: usize, dtype: DType, seed: u64) -> Case {
        let (t, a, o) = (model.tasks(), model.action_dim(), model.obs_dim());
        let dev = Device::Cpu;
        let mut noise = Noise::from_seed(seed);
        let mut normal = |shape: &[usize]| noise.normal(shape, dtype, &dev).unwrap();
        let batch = SacBatch { obs: normal(&[n, o]), action: normal(&[n, a]).tanh().unwrap(), next_obs: normal(&[n, o]) };
        let rewards = normal(&[n, t]);
        let (eps_next, eps) = (normal(&[t, n, a]), normal(&[t, n, a]));
        let log_alpha = Var::from_tensor(&(normal(&[t]) * 0.5).unwrap()).unwrap();
        Case { batch, rewards, eps_next, eps, log_alpha }
    }

    /// The host passes on `parts` row parts against autograd on the whole batch; returns the
    /// worst relative error over every loss and gradient.
    fn compare<M: ActorCritic, T: HostFloat>(model: &M, c: &Case, parts: usize) -> f64 {
        let (n, t) = (c.batch.rows(), model.tasks());
        let gamma = 0.97;
        let nets = model.layer_tensors().expect("layer form");
        let alpha = c.log_alpha.as_tensor().exp().unwrap();
        let mut worst: f64 = 0.0;
        let mut check = |what: &str, err: f64| {
            assert!(err.is_finite(), "{what}: {err}");
            worst = worst.max(err);
        };

        // Critic.
        let auto = critic_loss(model, &c.batch, &c.rewards, &alpha.reshape((t, 1)).unwrap(), &c.eps_next, gamma, n).unwrap();
        let auto_grads = auto.loss.backward().unwrap();
        let host = HostBatch::<T>::new(&c.batch, &c.rewards, t).unwrap();
        let (eps_next, alpha_v): (Vec<T>, Vec<T>) = (host_values(&c.eps_next).unwrap(), host_values(&alpha).unwrap());
        let split = crate::parallel::row_parts(n, parts);
        let critic = {
            let borrowed = borrow(&nets, true).unwrap();
            let slices = borrowed.slices::<T>().unwrap();
            let (online, target) = host_nets(&nets, &slices, true);
            let target = target.unwrap();
            split
                .iter()
                .map(|&part| {
                    let eps = host.part_noise(&eps_next, part);
                    critic_part(&online, &target, &host.part_rows(part, &eps), &alpha_v, gamma, n).unwrap()
                })
                .collect::<Vec<_>>()
        };
        let loss: f64 = critic.iter().map(|p| p.loss).sum();
        let q1_sum: f64 = critic.iter().map(|p| p.q1_sum).sum();
        check("critic loss", (loss - scalar(&auto.loss)).abs() / scalar(&auto.loss).abs().max(1e-3));
        check("q1 sum", (q1_sum - scalar(&auto.q1.sum_all().unwrap())).abs() / scalar(&auto.q1.sum_all().unwrap()).abs().max(1e-3));
        let grads = named(&model.critic_vars(), critic_grads(&nets, critic).unwrap());
        assert_eq!(grads.len(), model.critic_vars().len(), "a gradient for every critic variable");
        for (name, g) in &grads {
            let var = model.critic_vars().into_iter().find(|(n, _)| n == name).unwrap().1;
            check(name, rel_err(g, auto_grads.get(var.as_tensor()).expect("autograd reaches it")));
        }

        // Policy and temperature.
        let auto = actor_losses(model, &c.batch.obs, c.log_alpha.as_tensor(), &c.eps, -3.0, n).unwrap();
        let auto_grads = (&auto.policy_loss + &auto.alpha_loss).unwrap().backward().unwrap();
        let (eps, log_alpha): (Vec<T>, Vec<T>) = (host_values(&c.eps).unwrap(), host_values(c.log_alpha.as_tensor()).unwrap());
        let actor = {
            let borrowed = borrow(&nets, false).unwrap();
            let slices = borrowed.slices::<T>().unwrap();
            let (online, _) = host_nets(&nets, &slices, false);
            split
                .iter()
                .map(|&part| {
                    let eps = host.part_noise(&eps, part);
                    let rows = host.part_rows(part, &eps);
                    actor_part(&online, rows.obs, &eps, rows.n, &log_alpha, -3.0, n).unwrap()
                })
                .collect::<Vec<_>>()
        };
        for (what, host, auto) in [
            ("policy loss", actor.iter().map(|p| p.policy_loss).sum::<f64>(), scalar(&auto.policy_loss)),
            ("alpha loss", actor.iter().map(|p| p.alpha_loss).sum::<f64>(), scalar(&auto.alpha_loss)),
            ("log prob sum", actor.iter().map(|p| p.log_prob_sum).sum::<f64>(), scalar(&auto.log_prob.sum_all().unwrap())),
        ] {
            check(what, (host - auto).abs() / auto.abs().max(1e-3));
        }
        let (grads, alpha_grad) = actor_grads(&nets, c.log_alpha.as_tensor(), actor).unwrap();
        let grads = named(&model.policy_vars(), grads);
        assert_eq!(grads.len(), model.policy_vars().len(), "a gradient for every policy variable");
        for (name, g) in &grads {
            let var = model.policy_vars().into_iter().find(|(n, _)| n == name).unwrap().1;
            check(name, rel_err(g, auto_grads.get(var.as_tensor()).expect("autograd reaches it")));
        }
        check("log alpha", rel_err(&alpha_grad, auto_grads.get(c.log_alpha.as_tensor()).unwrap()));
        worst
    }

    /// Moves the online critic away from its targets, so that a pass reading the wrong view fails.
    fn shift_critic<M: ActorCritic>(net: &M, dtype: DType) {
        let mut rng = Noise::from_seed(9);
        for (_, var) in net.critic_vars() {
            let shift = (rng.normal(var.dims(), dtype, &Device::Cpu).unwrap() * 0.05).unwrap();
            var.set(&(var.as_tensor() + shift).unwrap()).unwrap();
        }
    }

    fn multitask(shared_trunk: bool, hidden: usize, dtype: DType) -> MultitaskActorCritic {
        let cfg = ActorCriticConfig { obs_dim: 7, action_dim: 3, hidden, tasks: 3, shared_trunk };
        let net = MultitaskActorCritic::new(cfg, &mut ChaCha8Rng::seed_from_u64(5), dtype, &Device::Cpu).unwrap();
        shift_critic(&net, dtype);
        net
    }

    #[test]
    fn host_pass_matches_autograd_in_f64() {
        for shared_trunk in [true, false] {
            let net = multitask(shared_trunk, 6, DType::F64);
            let c = case(&net, 9, DType::F64, 1);
            for parts in [1, 2, 3] {
                let err = compare::<_, f64>(&net, &c, parts);
                assert!(err < 1e-12, "shared trunk {shared_trunk}, {parts} parts: {err}");
            }
        }
        let dac = DacNets::new(
            DacNetsConfig { obs_dim: 7, action_dim: 3, hidden: 6 },
            &mut ChaCha8Rng::seed_from_u64(2),
            DType::F64,
            &Device::Cpu,
        )
        .unwrap();
        shift_critic(&dac, DType::F64);
        let c = case(&dac, 8, DType::F64, 2);
        for parts in [1, 2] {
            let err = compare::<_, f64>(&dac, &c, parts);
            assert!(err < 1e-12, "DAC, {parts} parts: {err}");
        }
    }

    #[test]
    fn host_pass_matches_autograd_in_f32() {
        let net = multitask(true, 32, DType::F32);
        let c = case(&net, 64, DType::F32, 3);
        for parts in [1, 2] {
            let err = compare::<_, f32>(&net, &c, parts);
            assert!(err < 1e-5, "{parts} parts: {err}");
        }
    }
}
