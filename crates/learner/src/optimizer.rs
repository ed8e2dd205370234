//! Adam with coupled (PyTorch `Adam(weight_decay)`, L2) or decoupled (`AdamW`) weight decay,
//! gradient-norm clipping per parameter group, and Polyak averaging.
//!
//! candle-nn's `AdamW` keeps its moments private (no exact resume) and has no coupled mode, and
//! candle has no `clip_grad_norm`, so the learner owns these. On the CPU every step runs in place
//! over the parameter storage (one pass per tensor, no temporaries); on other devices it falls back
//! to tensor ops and `Var::set`. Both paths follow `torch.optim.Adam`/`AdamW` step for step:
//!
//! ```text
//! g ← clip·g;  AdamW: p ← p(1 − lr·wd)   |   Adam: g ← g + wd·p
//! m ← β₁m + (1 − β₁)g;  v ← β₂v + (1 − β₂)g²
//! p ← p − (lr / (1 − β₁ᵗ)) · m / (√v / √(1 − β₂ᵗ) + ε)
//! ```

use crate::error::{LearnerError, Result};
use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, DType, InplaceOp2, Layout, Storage, Tensor, Var};
use std::cell::RefCell;

/// Hyperparameters of one [`Adam`] group.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay β₁ (PyTorch default 0.9).
    pub beta1: f64,
    /// Second-moment decay β₂ (PyTorch default 0.999).
    pub beta2: f64,
    /// Denominator epsilon (PyTorch default 1e-8).
    pub eps: f64,
    /// Weight decay (0 for none).
    pub weight_decay: f64,
    /// `true`: AdamW's decoupled decay `p ← p(1 − lr·wd)`; `false`: L2 decay added to the gradient.
    pub decoupled: bool,
    /// Clip the group's gradient to this global L2 norm first (PyTorch `clip_grad_norm_`), if set.
    pub max_grad_norm: Option<f64>,
}

impl AdamConfig {
    /// PyTorch `AdamW(lr, weight_decay=wd)` defaults otherwise, no clipping.
    pub fn adamw(lr: f64, weight_decay: f64) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay, decoupled: true, max_grad_norm: None }
    }

    /// PyTorch `Adam(lr, weight_decay=wd)` defaults otherwise, no clipping.
    pub fn adam(lr: f64, weight_decay: f64) -> Self {
        Self { decoupled: false, ..Self::adamw(lr, weight_decay) }
    }

    /// The same with gradient-norm clipping at `max_norm`.
    pub fn clipped(self, max_norm: f64) -> Self {
        Self { max_grad_norm: Some(max_norm), ..self }
    }
}

/// One optimizer over a named, ordered group of variables, with its moment estimates.
#[derive(Debug)]
pub struct Adam {
    config: AdamConfig,
    params: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: u64,
}

/// What one [`Adam::step`] saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// The group's gradient L2 norm before clipping.
    pub grad_norm: f64,
    /// The factor the gradients were scaled by (1 when not clipped).
    pub clip_coef: f64,
}

impl Adam {
    /// An optimizer for `params` (their order is the step order and checkpoint order).
    pub fn new(params: Vec<(String, Var)>, config: AdamConfig) -> Result<Self> {
        let m = params.iter().map(|(_, p)| p.as_tensor().zeros_like()).collect::<candle_core::Result<Vec<_>>>()?;
        let v = params.iter().map(|(_, p)| p.as_tensor().zeros_like()).collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Self { config, params, m, v, step: 0 })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// Steps taken so far (PyTorch's `state['step']`).
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The variables, in step order.
    pub fn params(&self) -> &[(String, Var)] {
        &self.params
    }

    /// Applies one step from `grads`. Variables without a gradient are skipped, as PyTorch
    /// skips parameters whose `.grad` is `None`.
    pub fn step(&mut self, grads: &GradStore) -> Result<StepReport> {
        let gs: Vec<Option<Tensor>> = self
            .params
            .iter()
            .map(|(_, p)| grads.get(p.as_tensor()).map(|g| g.contiguous()).transpose())
            .collect::<candle_core::Result<_>>()?;
        self.step_with(gs)
    }

    /// Applies one step from gradients given by variable name (e.g. computed without autograd);
    /// variables not named are skipped as in [`Adam::step`]. A name that is not a variable of
    /// this group, or a gradient of the wrong shape, is an error and nothing is stepped.
    pub fn step_named(&mut self, grads: &[(String, Tensor)]) -> Result<StepReport> {
        let mut gs: Vec<Option<Tensor>> = vec![None; self.params.len()];
        for (name, g) in grads {
            let i = self
                .params
                .iter()
                .position(|(n, _)| n == name)
                .ok_or_else(|| LearnerError::Batch(format!("gradient for {name}, which is not a variable of this optimizer")))?;
            if g.dims() != self.params[i].1.dims() {
                return Err(LearnerError::Batch(format!(
                    "gradient for {name} has shape {:?}, the variable has {:?}",
                    g.dims(),
                    self.params[i].1.dims()
                )));
            }
            gs[i] = Some(g.contiguous()?);
        }
        self.step_with(gs)
    }

    fn step_with(&mut self, gs: Vec<Option<Tensor>>) -> Result<StepReport> {
        let grad_norm = gs.iter().flatten().map(sum_of_squares).sum::<Result<f64>>()?.sqrt();
        let clip_coef = match self.config.max_grad_norm {
            // torch.nn.utils.clip_grad_norm_: coef = max / (norm + 1e-6), clamped to 1.
            Some(max) => (max / (grad_norm + 1e-6)).min(1.0),
            None => 1.0,
        };
        self.step += 1;
        let c = &self.config;
        let t = self.step as i32;
        let kernel = AdamKernel {
            lr: c.lr,
            beta1: c.beta1,
            beta2: c.beta2,
            eps: c.eps,
            weight_decay: c.weight_decay,
            decoupled: c.decoupled,
            clip: clip_coef,
            bias1: 1.0 - c.beta1.powi(t),
            bias2_sqrt: (1.0 - c.beta2.powi(t)).sqrt(),
            moments: RefCell::new(None),
        };
        for (i, g) in gs.iter().enumerate() {
            let Some(g) = g else { continue };
            let p = &self.params[i].1;
            if p.device().is_cpu() && self.m[i].is_contiguous() && p.is_contiguous() {
                kernel.step_cpu(p, g, &self.m[i], &self.v[i])?;
            } else {
                kernel.step_tensors(p, g, &self.m[i], &self.v[i])?;
            }
        }
        Ok(StepReport { grad_norm, clip_coef })
    }

    /// The state to checkpoint: `m/<name>` and `v/<name>` for every variable. The step count is
    /// separate ([`Adam::steps`]).
    pub fn state_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::with_capacity(2 * self.params.len());
        for (i, (name, _)) in self.params.iter().enumerate() {
            out.push((format!("m/{name}"), self.m[i].clone()));
            out.push((format!("v/{name}"), self.v[i].clone()));
        }
        out
    }

    /// Restores moments and step count saved by [`Adam::state_tensors`] / [`Adam::steps`].
    pub fn load_state(&mut self, tensors: &std::collections::HashMap<String, Tensor>, prefix: &str, steps: u64) -> Result<()> {
        for (i, (name, p)) in self.params.iter().enumerate() {
            for (kind, slot) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let key = format!("{prefix}{kind}/{name}");
                let t = tensors.get(&key).ok_or_else(|| LearnerError::Checkpoint(format!("missing optimizer tensor {key}")))?;
                if t.dims() != p.dims() {
                    return Err(LearnerError::Checkpoint(format!(
                        "optimizer tensor {key} has shape {:?}, the parameter has {:?}",
                        t.dims(),
                        p.dims()
                    )));
                }
                *slot = t.to_dtype(p.dtype())?.to_device(p.device())?.contiguous()?.copy()?;
            }
        }
        self.step = steps;
        Ok(())
    }
}

/// Σ g² of one tensor, read straight from CPU storage when possible.
fn sum_of_squares(g: &Tensor) -> Result<f64> {
    if g.device().is_cpu() && g.is_contiguous() {
        let (storage, layout) = g.storage_and_layout();
        let (start, end) = layout.contiguous_offsets().expect("contiguous");
        match &*storage {
            Storage::Cpu(CpuStorage::F32(v)) => return Ok(v[start..end].iter().map(|x| (*x as f64) * (*x as f64)).sum()),
            Storage::Cpu(CpuStorage::F64(v)) => return Ok(v[start..end].iter().map(|x| x * x).sum()),
            _ => {}
        }
    }
    Ok(g.to_dtype(DType::F64)?.sqr()?.sum_all()?.to_scalar::<f64>()?)
}

struct AdamKernel {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    weight_decay: f64,
    decoupled: bool,
    clip: f64,
    bias1: f64,
    bias2_sqrt: f64,
    /// The (m, v) tensors of the parameter being stepped, for the in-place kernel.
    moments: RefCell<Option<(Tensor, Tensor)>>,
}

impl AdamKernel {
    /// Generic path: tensor ops, then `Var::set` (any device).
    fn step_tensors(&self, p: &Var, g: &Tensor, m: &Tensor, v: &Tensor) -> Result<()> {
        let mut g = (g * self.clip)?;
        let mut param = p.as_tensor().detach();
        if self.weight_decay != 0.0 {
            if self.decoupled {
                param = (param * (1.0 - self.lr * self.weight_decay))?;
            } else {
                g = (g + (&param * self.weight_decay)?)?;
            }
        }
        let m_new = ((m * self.beta1)? + (&g * (1.0 - self.beta1))?)?;
        let v_new = ((v * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?;
        let denom = ((v_new.sqrt()? / self.bias2_sqrt)? + self.eps)?;
        let param = (param - ((&m_new / denom)? * (self.lr / self.bias1))?)?;
        p.set(&param)?;
        copy_into(m, &m_new)?;
        copy_into(v, &v_new)?;
        Ok(())
    }

    /// CPU path: one in-place pass over p, m and v. The parameter is the destination of the
    /// custom op; m and v are written through their own storage locks inside it.
    fn step_cpu(&self, p: &Var, g: &Tensor, m: &Tensor, v: &Tensor) -> Result<()> {
        *self.moments.borrow_mut() = Some((m.clone(), v.clone()));
        let r = p.as_tensor().inplace_op2(g, self);
        *self.moments.borrow_mut() = None;
        Ok(r?)
    }

    fn update<T: num_like::Float>(&self, p: &mut [T], g: &[T], m: &mut [T], v: &mut [T]) {
        let (b1, b2, eps, wd, clip) = (T::of(self.beta1), T::of(self.beta2), T::of(self.eps), T::of(self.weight_decay), T::of(self.clip));
        let one = T::of(1.0);
        let decay = T::of(1.0 - self.lr * self.weight_decay);
        let step_size = T::of(self.lr / self.bias1);
        let bias2_sqrt = T::of(self.bias2_sqrt);
        let apply_decay = self.weight_decay != 0.0;
        for i in 0..p.len() {
            let mut gi = g[i] * clip;
            let mut pi = p[i];
            if apply_decay {
                if self.decoupled {
                    pi = pi * decay;
                } else {
                    gi = gi + wd * pi;
                }
            }
            let mi = b1 * m[i] + (one - b1) * gi;
            let vi = b2 * v[i] + (one - b2) * gi * gi;
            m[i] = mi;
            v[i] = vi;
            p[i] = pi - step_size * (mi / (vi.sqrt() / bias2_sqrt + eps));
        }
    }
}

/// Mutable access to one contiguous CPU tensor's elements.
fn with_cpu_slice_mut<R>(t: &Tensor, f: impl FnOnce(&mut CpuStorage, usize, usize) -> R) -> candle_core::Result<R> {
    struct Grab<'a, R, F: FnOnce(&mut CpuStorage, usize, usize) -> R>(RefCell<Option<F>>, &'a RefCell<Option<R>>);
    impl<R, F: FnOnce(&mut CpuStorage, usize, usize) -> R> candle_core::InplaceOp1 for Grab<'_, R, F> {
        fn name(&self) -> &'static str {
            "lfgp-grab-cpu-slice"
        }
        fn cpu_fwd(&self, s: &mut CpuStorage, l: &Layout) -> candle_core::Result<()> {
            let (start, end) =
                l.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg("in-place optimizer state must be contiguous".into()))?;
            let f = self.0.borrow_mut().take().expect("called once");
            *self.1.borrow_mut() = Some(f(s, start, end));
            Ok(())
        }
    }
    let out = RefCell::new(None);
    t.inplace_op1(&Grab(RefCell::new(Some(f)), &out))?;
    Ok(out.into_inner().expect("the op ran"))
}

impl InplaceOp2 for AdamKernel {
    fn name(&self) -> &'static str {
        "lfgp-adam"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> candle_core::Result<()> {
        let moments = self.moments.borrow();
        let (m, v) = moments.as_ref().ok_or_else(|| candle_core::Error::Msg("adam kernel run without moments".into()))?;
        let (ps, pe) = l1.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg("parameter must be contiguous".into()))?;
        let (gs, ge) = l2.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg("gradient must be contiguous".into()))?;
        with_cpu_slice_mut(m, |ms, m0, m1| {
            with_cpu_slice_mut(v, |vs, v0, v1| match (&mut *s1, s2, ms, vs) {
                (CpuStorage::F32(p), CpuStorage::F32(g), CpuStorage::F32(m), CpuStorage::F32(v)) => {
                    self.update(&mut p[ps..pe], &g[gs..ge], &mut m[m0..m1], &mut v[v0..v1]);
                    Ok(())
                }
                (CpuStorage::F64(p), CpuStorage::F64(g), CpuStorage::F64(m), CpuStorage::F64(v)) => {
                    self.update(&mut p[ps..pe], &g[gs..ge], &mut m[m0..m1], &mut v[v0..v1]);
                    Ok(())
                }
                _ => Err(candle_core::Error::Msg("adam: parameter, gradient and moments must all be f32 or all f64".into())),
            })
        })??
    }
}

/// `dst ← src` in place (same shape, contiguous).
struct CopyKernel;

impl InplaceOp2 for CopyKernel {
    fn name(&self) -> &'static str {
        "lfgp-copy"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> candle_core::Result<()> {
        let (a0, a1) = l1.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg("copy: destination must be contiguous".into()))?;
        let (b0, b1) = l2.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg("copy: source must be contiguous".into()))?;
        match (s1, s2) {
            (CpuStorage::F32(d), CpuStorage::F32(s)) => d[a0..a1].copy_from_slice(&s[b0..b1]),
            (CpuStorage::F64(d), CpuStorage::F64(s)) => d[a0..a1].copy_from_slice(&s[b0..b1]),
            _ => candle_core::bail!("copy: dtypes differ or are not f32/f64"),
        }
        Ok(())
    }
}

/// `target ← (1 − τ)·target + τ·online` for every pair, in place on the CPU.
pub fn polyak_update(pairs: &[(Tensor, Tensor)], tau: f64) -> Result<()> {
    let kernel = PolyakKernel { tau };
    for (online, target) in pairs {
        if target.device().is_cpu() && target.is_contiguous() && online.is_contiguous() {
            target.inplace_op2(online, &kernel)?;
        } else {
            let mixed = ((target * (1.0 - tau))? + (online * tau)?)?;
            copy_into(target, &mixed)?;
        }
    }
    Ok(())
}

/// `target ← online` for every pair (a hard copy, e.g. after loading online weights).
pub fn hard_update(pairs: &[(Tensor, Tensor)]) -> Result<()> {
    for (online, target) in pairs {
        copy_into(target, online)?;
    }
    Ok(())
}

/// `dst ← src` in place (same shape): a kernel on the CPU, `slice_set` elsewhere.
fn copy_into(dst: &Tensor, src: &Tensor) -> Result<()> {
    if dst.dims() != src.dims() {
        return Err(LearnerError::Batch(format!("in-place copy of shape {:?} into {:?}", src.dims(), dst.dims())));
    }
    let src = src.contiguous()?;
    if dst.device().is_cpu() && dst.is_contiguous() {
        dst.inplace_op2(&src, &CopyKernel)?;
    } else if dst.rank() == 0 {
        dst.reshape(1)?.slice_set(&src.reshape(1)?, 0, 0)?;
    } else {
        dst.slice_set(&src, 0, 0)?;
    }
    Ok(())
}

struct PolyakKernel {
    tau: f64,
}

impl InplaceOp2 for PolyakKernel {
    fn name(&self) -> &'static str {
        "lfgp-polyak"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> candle_core::Result<()> {
        let (a0, a1) = l1.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg("polyak: target must be contiguous".into()))?;
        let (b0, b1) = l2.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg("polyak: online must be contiguous".into()))?;
        match (s1, s2) {
            (CpuStorage::F32(t), CpuStorage::F32(s)) => {
                let (keep, take) = ((1.0 - self.tau) as f32, self.tau as f32);
                t[a0..a1].iter_mut().zip(&s[b0..b1]).for_each(|(t, s)| *t = *t * keep + *s * take);
            }
            (CpuStorage::F64(t), CpuStorage::F64(s)) => {
                let (keep, take) = (1.0 - self.tau, self.tau);
                t[a0..a1].iter_mut().zip(&s[b0..b1]).for_each(|(t, s)| *t = *t * keep + *s * take);
            }
            _ => candle_core::bail!("polyak: dtypes differ or are not f32/f64"),
        }
        Ok(())
    }
}

mod num_like {
    /// The float operations the in-place kernels need, for f32 and f64.
    pub trait Float:
        Copy + std::ops::Add<Output = Self> + std::ops::Sub<Output = Self> + std::ops::Mul<Output = Self> + std::ops::Div<Output = Self>
    {
        fn of(x: f64) -> Self;
        fn sqrt(self) -> Self;
    }
    impl Float for f32 {
        fn of(x: f64) -> Self {
            x as f32
        }
        fn sqrt(self) -> Self {
            f32::sqrt(self)
        }
    }
    impl Float for f64 {
        fn of(x: f64) -> Self {
            x
        }
        fn sqrt(self) -> Self {
            f64::sqrt(self)
        }
    }
}
