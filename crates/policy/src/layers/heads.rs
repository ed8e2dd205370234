//! The per-task heads of a multitask network as one stack: T MLPs of the same widths whose
//! layer `l` is one `(T, out, in)` weight and one `(T, out)` bias, so that a layer of every head
//! is one operation forward and one backward (on the CPU the custom ops of `stacked_ops`; on
//! other devices candle's batched matmul), instead of a loop of T small ones.
//!
//! Names: a stacked variable is named with `*` in the head's place (`policy.*.0.weight`), and
//! [`split_heads`] turns it into one tensor per head (`policy.0.0.weight`, `policy.1.0.weight`,
//! …), the names checkpoints and actor files hold; [`gather_heads`] stacks them back.

use super::stacked_ops::StackedLinearOp;
use super::*;
use std::collections::HashMap;

/// The stand-in for the head index in the names of stacked variables.
pub const HEAD_INDEX: &str = "*";

/// One layer of T heads: `y_t = x_t W_tᵀ + b_t`, `W` `(T, out, in)`, `b` `(T, out)`.
#[derive(Debug, Clone)]
pub struct StackedLinear {
    params: LayerParams,
}

impl StackedLinear {
    /// The stack of the given layers (same sizes), head `t` from `layers[t]`.
    pub fn from_layers(layers: &[&Linear]) -> Result<Self> {
        let Some(first) = layers.first() else { candle_core::bail!("a stacked layer needs at least one head") };
        if layers.iter().any(|l| l.in_dim() != first.in_dim() || l.out_dim() != first.out_dim()) {
            candle_core::bail!("stacked heads must have the same sizes");
        }
        let stack =
            |f: &dyn Fn(&Linear) -> Tensor| -> Result<Tensor> { Tensor::stack(&layers.iter().map(|l| f(l)).collect::<Vec<_>>(), 0) };
        let weight = stack(&|l| l.weight(Weights::Online).clone())?;
        let bias = stack(&|l| l.bias(Weights::Online).clone())?;
        Ok(Self { params: LayerParams::new(&weight, &bias)? })
    }

    /// Gives the layer a target copy (equal to the current weights).
    pub fn add_target(&mut self) -> Result<()> {
        self.params.add_target()
    }

    /// Number of heads.
    pub fn heads(&self) -> usize {
        self.params.weight.dims()[0]
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.params.weight.dims()[2]
    }

    /// The weights `(T, out, in)` as read by `view`.
    pub fn weight(&self, view: Weights) -> &Tensor {
        self.params.weight(view)
    }

    /// The biases `(T, out)` as read by `view`.
    pub fn bias(&self, view: Weights) -> &Tensor {
        self.params.bias(view)
    }

    /// Every head on `x`: `(n, in)` read by all heads, or `(T, n, in)`, one slice per head;
    /// the result is `(T, n, out)`, with a ReLU if `relu`.
    pub fn forward(&self, x: &Tensor, view: Weights, relu: bool) -> Result<Tensor> {
        stacked(x, self.weight(view), self.bias(view), relu)
    }

    /// `max(0, [f, a_t] W_tᵀ + b_t)` for features `f` `(n, F)` shared by all heads and actions
    /// `a` `(n, A)` (shared) or `(T, n, A)` (one per head). When neither `f` nor the weights need
    /// a gradient, the product is split as `f W_fᵀ + a W_aᵀ`, as [`Linear::forward_relu_concat`]
    /// does, so the backward forms only the narrow actions' gradient.
    pub fn forward_relu_concat(&self, f: &Tensor, a: &Tensor, view: Weights) -> Result<Tensor> {
        let (w, b) = (self.weight(view), self.bias(view));
        let (n, fx) = f.dims2()?;
        let split = fused(f, w, b) && !f.track_op() && !w.track_op() && !b.track_op() && fx < self.in_dim();
        if split {
            let pre = f.contiguous()?.apply_op3(&w.narrow(2, 0, fx)?, b, StackedLinearOp { relu: false })?;
            return a.contiguous()?.apply_op3(&w.narrow(2, fx, self.in_dim() - fx)?, &pre, StackedLinearOp { relu: true });
        }
        let x = match a.rank() {
            2 => Tensor::cat(&[f, a], 1)?,
            _ => Tensor::cat(&[&f.unsqueeze(0)?.broadcast_as((self.heads(), n, fx))?, a], 2)?,
        };
        self.forward(&x, view, true)
    }

    /// Head `head` alone on `x` `(n, in)`: `(n, out)`, its ReLU if `relu` (a view of the head's
    /// slice of the weights; with the online view its gradient reaches that slice only).
    pub fn forward_head(&self, head: usize, x: &Tensor, view: Weights, relu: bool) -> Result<Tensor> {
        if head >= self.heads() {
            candle_core::bail!("head {head} out of range: the stack has {} heads", self.heads());
        }
        linear(x, &self.weight(view).get(head)?, &self.bias(view).get(head)?, relu)
    }

    /// The variables, named `<prefix>.*.<layer>.weight|bias`.
    fn vars(&self, prefix: &str, layer: usize) -> Vec<(String, Var)> {
        self.params.vars(stacked_names(prefix, layer))
    }

    fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        self.params.target_pairs()
    }

    fn target_tensors(&self, prefix: &str, layer: usize) -> Vec<(String, Tensor)> {
        self.params.target_tensors(stacked_names(prefix, layer))
    }
}

fn stacked_names(prefix: &str, layer: usize) -> [String; 2] {
    [format!("{prefix}.{HEAD_INDEX}.{layer}.weight"), format!("{prefix}.{HEAD_INDEX}.{layer}.bias")]
}

/// Whether the CPU custom op runs these operands (f32 or f64 on the CPU, one dtype, weight rows
/// and bias contiguous); otherwise candle's ops do.
fn fused(x: &Tensor, w: &Tensor, b: &Tensor) -> bool {
    x.device().is_cpu()
        && matches!(x.dtype(), DType::F32 | DType::F64)
        && x.dtype() == w.dtype()
        && w.dtype() == b.dtype()
        && b.is_contiguous()
        && w.stride().last() == Some(&1)
}

/// One stacked layer on `x` `(n, in)` or `(T, n, in)` with weights `w` `(T, out, in)` and bias
/// `b` `(T, out)`: the CPU op, or candle's batched matmul elsewhere.
fn stacked(x: &Tensor, w: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
    if fused(x, w, b) && w.is_contiguous() {
        return x.contiguous()?.apply_op3(w, b, StackedLinearOp { relu });
    }
    candle_stacked(x, w, b, relu)
}

/// [`stacked`] with candle's own ops (the path of CUDA and of dtypes the CPU op lacks).
pub(crate) fn candle_stacked(x: &Tensor, w: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
    let wt = w.transpose(1, 2)?;
    let y = if x.rank() == 2 {
        // One copy of the shared input per head: a batch stride of 0 is not a layout every
        // backend's batched matmul takes.
        let (n, input) = x.dims2()?;
        x.unsqueeze(0)?.broadcast_as((w.dim(0)?, n, input))?.contiguous()?.matmul(&wt)?
    } else {
        x.matmul(&wt)?
    };
    let y = y.broadcast_add(&b.unsqueeze(1)?)?;
    if relu { y.relu() } else { Ok(y) }
}

/// T MLPs of the same widths with a ReLU between layers (none after the last), stacked layer by
/// layer: the policy heads or one set of Q heads of the multitask network.
#[derive(Debug, Clone)]
pub struct HeadStack {
    layers: Vec<StackedLinear>,
}

impl HeadStack {
    /// `heads` MLPs through `widths`, initialised head after head exactly as `heads` calls of
    /// [`Mlp::new`] would draw them from `rng` (so the seeds give the weights they always gave).
    pub fn new(rng: &mut ChaCha8Rng, heads: usize, widths: &[usize], dtype: DType, device: &Device) -> Result<Self> {
        let mlps = (0..heads).map(|_| Mlp::new(rng, widths, Activation::Relu, dtype, device)).collect::<Result<Vec<_>>>()?;
        Self::from_mlps(&mlps)
    }

    /// The stack of the given ReLU MLPs (same widths), head `t` from `mlps[t]`.
    pub fn from_mlps(mlps: &[Mlp]) -> Result<Self> {
        let Some(first) = mlps.first() else { candle_core::bail!("a head stack needs at least one head") };
        if mlps.iter().any(|m| m.activation() != Activation::Relu || m.layers().len() != first.layers().len()) {
            candle_core::bail!("stacked heads must be ReLU MLPs of the same depth");
        }
        let layers = (0..first.layers().len())
            .map(|l| StackedLinear::from_layers(&mlps.iter().map(|m| &m.layers()[l]).collect::<Vec<_>>()))
            .collect::<Result<_>>()?;
        Ok(Self { layers })
    }

    /// Gives every layer a target copy.
    pub fn add_target(&mut self) -> Result<()> {
        self.layers.iter_mut().try_for_each(StackedLinear::add_target)
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[StackedLinear] {
        &self.layers
    }

    /// Number of heads.
    pub fn heads(&self) -> usize {
        self.layers[0].heads()
    }

    /// Every head's output `(T, n, out)` for `x` `(n, in)` (shared) or `(T, n, in)`.
    pub fn forward(&self, x: &Tensor, view: Weights) -> Result<Tensor> {
        self.run(0, x, view)
    }

    /// Every head's output `(T, n, out)` for the input `[f, a_t]`: `f` `(n, F)` shared and `a`
    /// `(n, A)` or `(T, n, A)` (see [`StackedLinear::forward_relu_concat`]).
    pub fn forward_concat(&self, f: &Tensor, a: &Tensor, view: Weights) -> Result<Tensor> {
        if self.layers.len() < 2 {
            let x = match a.rank() {
                2 => Tensor::cat(&[f, a], 1)?,
                _ => Tensor::cat(&[&f.unsqueeze(0)?.broadcast_as((self.heads(), f.dim(0)?, f.dim(1)?))?, a], 2)?,
            };
            return self.forward(&x, view);
        }
        let h = self.layers[0].forward_relu_concat(f, a, view)?;
        self.run(1, &h, view)
    }

    /// Head `head` alone on `x` `(n, in)`: `(n, out)`.
    pub fn forward_head(&self, head: usize, x: &Tensor, view: Weights) -> Result<Tensor> {
        let last = self.layers.len() - 1;
        let mut h = x.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward_head(head, &h, view, i < last)?;
        }
        Ok(h)
    }

    fn run(&self, first: usize, x: &Tensor, view: Weights) -> Result<Tensor> {
        let last = self.layers.len() - 1;
        let mut h = x.clone();
        for (i, layer) in self.layers.iter().enumerate().skip(first) {
            h = layer.forward(&h, view, i < last)?;
        }
        Ok(h)
    }

    /// The stacked variables, named `<prefix>.*.<layer>.weight|bias` ([`split_heads`] gives the
    /// per-head names).
    pub fn vars(&self, prefix: &str) -> Vec<(String, Var)> {
        self.layers.iter().enumerate().flat_map(|(i, l)| l.vars(prefix, i)).collect()
    }

    /// Target tensors named like [`HeadStack::vars`].
    pub fn target_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        self.layers.iter().enumerate().flat_map(|(i, l)| l.target_tensors(prefix, i)).collect()
    }

    /// (online, target) pairs of every layer with a target.
    pub fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        self.layers.iter().flat_map(StackedLinear::target_pairs).collect()
    }

    /// The stack's layers as tensors.
    pub fn stack_tensors(&self) -> StackTensors<'_> {
        StackTensors { heads: self.heads(), layers: self.layers.iter().map(|l| l.params.tensors()).collect() }
    }
}

/// Named tensors with stacked heads (names holding [`HEAD_INDEX`], first dimension the heads)
/// replaced by one tensor per head, `*` replaced by the head's index; other tensors as they are.
/// The per-head tensors are views of the stacked ones (no copy).
pub fn split_heads(named: Vec<(String, Tensor)>) -> Result<Vec<(String, Tensor)>> {
    let mut out = Vec::with_capacity(named.len());
    for (name, t) in named {
        if !name.contains(HEAD_INDEX) {
            out.push((name, t));
            continue;
        }
        for head in 0..t.dim(0)? {
            out.push((name.replacen(HEAD_INDEX, &head.to_string(), 1), t.get(head)?));
        }
    }
    Ok(out)
}

/// The stacked tensor `name` (holding [`HEAD_INDEX`]) of `heads` heads from the per-head
/// tensors of `tensors` ([`split_heads`]' names); an error names the first one missing.
pub fn gather_heads(tensors: &HashMap<String, Tensor>, name: &str, heads: usize) -> Result<Tensor> {
    let parts = (0..heads)
        .map(|head| {
            let part = name.replacen(HEAD_INDEX, &head.to_string(), 1);
            tensors.get(&part).cloned().ok_or_else(|| candle_core::Error::Msg(format!("no tensor {part}")))
        })
        .collect::<Result<Vec<_>>>()?;
    Tensor::stack(&parts, 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    const HEADS: usize = 3;
    const ROWS: usize = 6;

    fn values(t: &Tensor) -> Vec<f64> {
        t.flatten_all().unwrap().to_dtype(DType::F64).unwrap().to_vec1().unwrap()
    }

    fn assert_close(what: &str, a: &Tensor, b: &Tensor, tol: f64) {
        assert_eq!(a.dims(), b.dims(), "{what}");
        let (a, b) = (values(a), values(b));
        let scale = b.iter().fold(0f64, |m, v| m.max(v.abs())).max(1e-12);
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!((x - y).abs() <= tol * scale, "{what}[{i}]: {x} vs {y}");
        }
    }

    fn input(seed: u64, shape: &[usize], dtype: DType) -> Var {
        let n: usize = shape.iter().product();
        let v: Vec<f64> = (0..n).map(|i| ((i as u64 * 31 + seed * 17) % 23) as f64 / 11.0 - 1.0).collect();
        Var::from_tensor(&Tensor::from_vec(v, shape, &Device::Cpu).unwrap().to_dtype(dtype).unwrap()).unwrap()
    }

    /// `Σ y ⊙ c` for a fixed `c`, so every output element's gradient differs.
    fn weighted_sum(y: &Tensor) -> Tensor {
        let c: Vec<f64> = (0..y.elem_count()).map(|i| ((i * 7 % 13) as f64 - 6.0) / 5.0).collect();
        let c = Tensor::from_vec(c, y.shape().clone(), &Device::Cpu).unwrap().to_dtype(y.dtype()).unwrap();
        (y * c).unwrap().sum_all().unwrap()
    }

    /// The same heads as looped MLPs and as a stack.
    fn heads(dtype: DType, widths: &[usize]) -> (Vec<Mlp>, HeadStack) {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mlps: Vec<Mlp> = (0..HEADS).map(|_| Mlp::new(&mut rng, widths, Activation::Relu, dtype, &Device::Cpu).unwrap()).collect();
        let stack = HeadStack::new(&mut ChaCha8Rng::seed_from_u64(4), HEADS, widths, dtype, &Device::Cpu).unwrap();
        (mlps, stack)
    }

    /// The looped heads' gradient of every stacked variable, stacked like it.
    fn looped_grads(mlps: &[Mlp], grads: &candle_core::backprop::GradStore, prefix: &str) -> Vec<(String, Tensor)> {
        let per_head: Vec<Vec<(String, Var)>> = mlps.iter().map(|m| m.vars(prefix)).collect();
        (0..per_head[0].len())
            .map(|k| {
                let gs: Vec<Tensor> = per_head.iter().map(|vars| grads.get(vars[k].1.as_tensor()).unwrap().clone()).collect();
                (per_head[0][k].0.clone(), Tensor::stack(&gs, 0).unwrap())
            })
            .collect()
    }

    /// Forward and backward of every way the networks call the stack, against the looped heads:
    /// values, input gradients and weight gradients (f64 to rounding, f32 within 1e-5).
    #[test]
    fn stacked_heads_match_looped_heads() {
        for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 1e-5)] {
            let (mlps, stack) = heads(dtype, &[5, 4, 3]);
            let shared = input(1, &[ROWS, 5], dtype);
            let per_head = input(2, &[HEADS, ROWS, 5], dtype);
            for (case, x) in [("shared input", shared.as_tensor()), ("per-head input", per_head.as_tensor())] {
                let y = stack.forward(x, Weights::Online).unwrap();
                let looped: Vec<Tensor> = mlps
                    .iter()
                    .enumerate()
                    .map(|(t, m)| m.forward(&if x.rank() == 2 { x.clone() } else { x.get(t).unwrap() }, Weights::Online).unwrap())
                    .collect();
                let y0 = Tensor::stack(&looped, 0).unwrap();
                assert_close(&format!("{dtype:?} {case}: output"), &y, &y0, tol);
                let (g, g0) = (weighted_sum(&y).backward().unwrap(), weighted_sum(&y0).backward().unwrap());
                assert_close(&format!("{dtype:?} {case}: input gradient"), g.get(x).unwrap(), g0.get(x).unwrap(), tol);
                for ((name, v), (_, want)) in stack.vars("h").iter().zip(looped_grads(&mlps, &g0, "h")) {
                    assert_close(&format!("{dtype:?} {case}: {name}"), g.get(v.as_tensor()).unwrap(), &want, tol);
                }
                // Detached weights get no gradient; the input still does.
                let g = weighted_sum(&stack.forward(x, Weights::Detached).unwrap()).backward().unwrap();
                assert!(g.get(x).is_some() && stack.vars("h").iter().all(|(_, v)| g.get(v.as_tensor()).is_none()));
            }
            // Each head alone, with its weight gradient landing in its slice only.
            for (head, mlp) in mlps.iter().enumerate() {
                let y = stack.forward_head(head, shared.as_tensor(), Weights::Online).unwrap();
                let y0 = mlp.forward(shared.as_tensor(), Weights::Online).unwrap();
                assert_close(&format!("{dtype:?} head {head}"), &y, &y0, tol);
                let g = weighted_sum(&y).backward().unwrap();
                let gw = g.get(stack.layers()[0].weight(Weights::Online)).unwrap();
                for other in (0..HEADS).filter(|&o| o != head) {
                    assert!(values(&gw.get(other).unwrap()).iter().all(|&v| v == 0.0));
                }
            }
        }
    }

    /// The Q heads' input `[f, a]`: the split product (untracked features, detached weights) and
    /// the concatenation (online weights), with shared and per-head actions.
    #[test]
    fn concatenated_inputs_match_looped_heads() {
        for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 1e-5)] {
            let (mlps, stack) = heads(dtype, &[5, 4, 1]);
            let f = input(3, &[ROWS, 3], dtype).as_tensor().detach();
            let shared = input(4, &[ROWS, 2], dtype);
            let per_head = input(5, &[HEADS, ROWS, 2], dtype);
            for view in [Weights::Detached, Weights::Online] {
                for (case, a) in [("shared actions", shared.as_tensor()), ("per-head actions", per_head.as_tensor())] {
                    let y = stack.forward_concat(&f, a, view).unwrap();
                    let looped: Vec<Tensor> = mlps
                        .iter()
                        .enumerate()
                        .map(|(t, m)| m.forward_concat(&f, &if a.rank() == 2 { a.clone() } else { a.get(t).unwrap() }, view).unwrap())
                        .collect();
                    let y0 = Tensor::stack(&looped, 0).unwrap();
                    let what = format!("{dtype:?} {view:?} {case}");
                    assert_close(&format!("{what}: output"), &y, &y0, tol);
                    let (g, g0) = (weighted_sum(&y).backward().unwrap(), weighted_sum(&y0).backward().unwrap());
                    assert_close(&format!("{what}: action gradient"), g.get(a).unwrap(), g0.get(a).unwrap(), tol);
                    if view == Weights::Online {
                        for ((name, v), (_, want)) in stack.vars("h").iter().zip(looped_grads(&mlps, &g0, "h")) {
                            assert_close(&format!("{what}: {name}"), g.get(v.as_tensor()).unwrap(), &want, tol);
                        }
                    }
                }
            }
        }
    }

    /// candle's batched matmul (the path on CUDA) gives what the CPU op gives, values and
    /// gradients, and both match central finite differences of the loss in f64.
    #[test]
    fn candle_path_and_finite_differences_agree_with_the_cpu_op() {
        let (_, stack) = heads(DType::F64, &[5, 4, 3]);
        let layer = &stack.layers()[0];
        let (w, b) = (layer.weight(Weights::Online), layer.bias(Weights::Online));
        for shape in [vec![ROWS, 5], vec![HEADS, ROWS, 5]] {
            let x = input(6, &shape, DType::F64);
            let y = stacked(x.as_tensor(), w, b, true).unwrap();
            let y0 = candle_stacked(x.as_tensor(), w, b, true).unwrap();
            assert_close("candle path output", &y, &y0, 1e-12);
            let (g, g0) = (weighted_sum(&y).backward().unwrap(), weighted_sum(&y0).backward().unwrap());
            for t in [x.as_tensor(), w, b] {
                assert_close("candle path gradient", g.get(t).unwrap(), g0.get(t).unwrap(), 1e-12);
            }
            // Central differences in every weight and bias element.
            let loss = || weighted_sum(&stacked(x.as_tensor(), w, b, true).unwrap()).to_scalar::<f64>().unwrap();
            for var in [&layer.params.weight, &layer.params.bias] {
                let base = values(var.as_tensor());
                let grad = values(g.get(var.as_tensor()).unwrap());
                for j in 0..base.len() {
                    let set = |delta: f64| {
                        let mut p = base.clone();
                        p[j] += delta;
                        var.set(&Tensor::from_vec(p, var.shape().clone(), &Device::Cpu).unwrap()).unwrap();
                        loss()
                    };
                    let fd = (set(1e-6) - set(-1e-6)) / 2e-6;
                    set(0.0);
                    assert!((fd - grad[j]).abs() <= 1e-7 * (1.0 + fd.abs()), "element {j}: autograd {} vs finite difference {fd}", grad[j]);
                }
            }
        }
    }

    #[test]
    fn names_split_into_heads_and_gather_back() {
        let (_, stack) = heads(DType::F32, &[5, 4, 3]);
        let named: Vec<(String, Tensor)> = stack.vars("policy").into_iter().map(|(n, v)| (n, v.as_tensor().clone())).collect();
        assert_eq!(named[0].0, "policy.*.0.weight");
        let split = split_heads(named.clone()).unwrap();
        assert_eq!(split.len(), HEADS * named.len());
        let map: HashMap<String, Tensor> = split.into_iter().collect();
        assert_eq!(map["policy.2.1.bias"].dims(), &[3]);
        for (name, t) in &named {
            assert_eq!(values(&gather_heads(&map, name, HEADS).unwrap()), values(t));
        }
        let mut missing = map.clone();
        missing.remove("policy.1.0.weight");
        let err = gather_heads(&missing, "policy.*.0.weight", HEADS).unwrap_err().to_string();
        assert!(err.contains("policy.1.0.weight"), "{err}");
    }
}
