//! Fully connected layers and MLPs with PyTorch's default initialisation, drawn from a seeded
//! host RNG, and the three weight views every network offers: the trainable variables, detached
//! views of them (same storage, no gradient), and separate target copies.

mod heads;
mod matmul;
mod ops;
mod stacked_ops;
mod tanh;

pub use heads::{HEAD_INDEX, HeadStack, StackedLinear, gather_heads, split_heads};
pub use matmul::{HostFloat, HostMat, host_matmul, host_matmul_strided, multiply_adds_on_this_thread, with_matmul_threads};
pub use ops::{add_row, mul_row, tanh};
pub use tanh::tanh_f32_in_place;

use crate::actor_critic::{LayerTensors, StackTensors};
use candle_core::{DType, Device, Result, Tensor, Var};
use ops::*;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Which copy of a network's weights a forward pass reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Weights {
    /// The trainable variables: a backward pass reaches them.
    Online,
    /// The same storage as `Online`, but not variables: no weight gradient is recorded (the
    /// equivalent of PyTorch's `requires_grad_(False)`). Optimizer steps write in place, so these
    /// views always see the current weights.
    Detached,
    /// The target copy (separate storage, moved towards `Online` by Polyak averaging). Networks
    /// without targets answer `Detached` here.
    Target,
}

/// A layer's trainable weight and bias, detached views of them and an optional target copy: the
/// three [`Weights`] views every layer kind ([`Linear`], [`StackedLinear`]) offers.
#[derive(Debug, Clone)]
struct LayerParams {
    weight: Var,
    bias: Var,
    weight_view: Tensor,
    bias_view: Tensor,
    target: Option<(Tensor, Tensor)>,
}

impl LayerParams {
    /// Variables holding contiguous copies of `weight` and `bias`, without a target.
    fn new(weight: &Tensor, bias: &Tensor) -> Result<Self> {
        let weight = Var::from_tensor(&weight.contiguous()?)?;
        let bias = Var::from_tensor(&bias.contiguous()?)?;
        Ok(Self { weight_view: weight.as_detached_tensor(), bias_view: bias.as_detached_tensor(), weight, bias, target: None })
    }

    fn add_target(&mut self) -> Result<()> {
        self.target = Some((self.weight.as_tensor().copy()?.detach(), self.bias.as_tensor().copy()?.detach()));
        Ok(())
    }

    fn weight(&self, view: Weights) -> &Tensor {
        match (view, &self.target) {
            (Weights::Online, _) => self.weight.as_tensor(),
            (Weights::Target, Some((w, _))) => w,
            _ => &self.weight_view,
        }
    }

    fn bias(&self, view: Weights) -> &Tensor {
        match (view, &self.target) {
            (Weights::Online, _) => self.bias.as_tensor(),
            (Weights::Target, Some((_, b))) => b,
            _ => &self.bias_view,
        }
    }

    /// The variables under the names `[weight, bias]`.
    fn vars(&self, [weight, bias]: [String; 2]) -> Vec<(String, Var)> {
        vec![(weight, self.weight.clone()), (bias, self.bias.clone())]
    }

    /// Online and target tensors; the sizes from the weight's last two dimensions.
    fn tensors(&self) -> LayerTensors<'_> {
        let dims = self.weight.dims();
        LayerTensors {
            weight: self.weight(Weights::Online),
            bias: self.bias(Weights::Online),
            target_weight: self.weight(Weights::Target),
            target_bias: self.bias(Weights::Target),
            in_dim: dims[dims.len() - 1],
            out_dim: dims[dims.len() - 2],
        }
    }

    fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        match &self.target {
            Some((w, b)) => vec![(self.weight.as_tensor().clone(), w.clone()), (self.bias.as_tensor().clone(), b.clone())],
            None => Vec::new(),
        }
    }

    /// The target tensors under the names `[weight, bias]`; empty without a target.
    fn target_tensors(&self, [weight, bias]: [String; 2]) -> Vec<(String, Tensor)> {
        match &self.target {
            Some((w, b)) => vec![(weight, w.clone()), (bias, b.clone())],
            None => Vec::new(),
        }
    }
}

/// One `y = x Wᵀ + b` layer, PyTorch layout: `weight` is `(out, in)`, `bias` is `(out,)`.
#[derive(Debug, Clone)]
pub struct Linear {
    params: LayerParams,
}

impl Linear {
    /// A layer with PyTorch's default init: weight and bias both uniform in ±1/√in (this is what
    /// kaiming-uniform with a = √5 reduces to), drawn from `rng` row by row, weight then bias.
    pub fn new(rng: &mut ChaCha8Rng, in_dim: usize, out_dim: usize, dtype: DType, device: &Device) -> Result<Self> {
        let bound = 1.0 / (in_dim as f64).sqrt();
        let w: Vec<f64> = (0..in_dim * out_dim).map(|_| rng.random_range(-bound..bound)).collect();
        let b: Vec<f64> = (0..out_dim).map(|_| rng.random_range(-bound..bound)).collect();
        let weight = Tensor::from_vec(w, (out_dim, in_dim), device)?.to_dtype(dtype)?;
        let bias = Tensor::from_vec(b, out_dim, device)?.to_dtype(dtype)?;
        Self::from_tensors(&weight, &bias)
    }

    /// A layer holding copies of the given weight `(out, in)` and bias `(out,)`.
    pub fn from_tensors(weight: &Tensor, bias: &Tensor) -> Result<Self> {
        let (out_dim, _) = weight.dims2()?;
        if bias.dims1()? != out_dim {
            candle_core::bail!("bias has {} entries for a weight with {out_dim} rows", bias.dims1()?);
        }
        Ok(Self { params: LayerParams::new(weight, bias)? })
    }

    /// Gives this layer a target copy (initialised equal to the current weights).
    pub fn add_target(&mut self) -> Result<()> {
        self.params.add_target()
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.params.weight.dims()[1]
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.params.weight.dims()[0]
    }

    /// The weight `(out, in)` as read by `view`.
    pub fn weight(&self, view: Weights) -> &Tensor {
        self.params.weight(view)
    }

    /// The bias `(out,)` as read by `view`.
    pub fn bias(&self, view: Weights) -> &Tensor {
        self.params.bias(view)
    }

    /// `x Wᵀ + b` for `x` of shape `(n, in)`.
    pub fn forward(&self, x: &Tensor, view: Weights) -> Result<Tensor> {
        self.forward_then(x, view, false)
    }

    /// `max(0, x Wᵀ + b)`: the layer and its ReLU as one op on the CPU.
    pub fn forward_relu(&self, x: &Tensor, view: Weights) -> Result<Tensor> {
        self.forward_then(x, view, true)
    }

    /// `max(0, [x, a] Wᵀ + b)` for `x` `(n, F)` and `a` `(n, in − F)`, the same as
    /// `forward_relu(&cat([x, a], 1))`. When neither `x` nor the weights need a gradient (the
    /// policy loss reads the critic on detached features; target critics need none), the
    /// product is split as `x W_xᵀ + a W_aᵀ` so the backward forms the gradient of the narrow
    /// `a` alone instead of the whole concatenated input.
    pub fn forward_relu_concat(&self, x: &Tensor, a: &Tensor, view: Weights) -> Result<Tensor> {
        let (w, b) = (self.weight(view), self.bias(view));
        let (_, fx) = x.dims2()?;
        let split = x.device().is_cpu()
            && matches!(x.dtype(), DType::F32 | DType::F64)
            && x.dtype() == w.dtype()
            && a.rank() == 2
            && !x.track_op()
            && !w.track_op()
            && !b.track_op()
            && fx < self.in_dim()
            && w.is_contiguous()
            && b.is_contiguous();
        if !split {
            return self.forward_relu(&Tensor::cat(&[x, a], 1)?, view);
        }
        let pre = x.contiguous()?.apply_op3(&w.narrow(1, 0, fx)?, b, LinearOp { relu: false })?;
        a.contiguous()?.apply_op3(&w.narrow(1, fx, self.in_dim() - fx)?, &pre, LinearOp { relu: true })
    }

    /// On the CPU (f32, f64) one custom op: gemm straight into bias-initialised rows, the ReLU in
    /// place, and a backward that computes only the gradients some variable needs (candle's
    /// matmul backward also forms the weight gradient of detached weights and the input
    /// gradient of untracked inputs) with the ReLU mask fused in. Elsewhere candle's ops.
    fn forward_then(&self, x: &Tensor, view: Weights, relu: bool) -> Result<Tensor> {
        linear(x, self.weight(view), self.bias(view), relu)
    }

    /// The trainable variables, named `<prefix>.weight` and `<prefix>.bias`.
    pub fn vars(&self, prefix: &str) -> Vec<(String, Var)> {
        self.params.vars(names(prefix))
    }

    /// (online, target) tensor pairs, for Polyak averaging; empty without a target.
    pub fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        self.params.target_pairs()
    }

    /// The layer's tensors as one network of a stack.
    pub fn tensors(&self) -> LayerTensors<'_> {
        self.params.tensors()
    }

    /// The target tensors, named like [`Linear::vars`]; empty without a target.
    pub fn target_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        self.params.target_tensors(names(prefix))
    }
}

/// `<prefix>.weight` and `<prefix>.bias`.
fn names(prefix: &str) -> [String; 2] {
    [format!("{prefix}.weight"), format!("{prefix}.bias")]
}

/// `x wᵀ + b` (then a ReLU if `relu`) for `x` `(n, in)`, `w` `(out, in)`, `b` `(out,)`: the
/// fused CPU op of [`Linear`] where it applies, candle's ops elsewhere.
fn linear(x: &Tensor, w: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
    let fused = x.device().is_cpu()
        && matches!(x.dtype(), DType::F32 | DType::F64)
        && x.dtype() == w.dtype()
        && x.rank() == 2
        && w.is_contiguous()
        && b.is_contiguous();
    if fused {
        return x.contiguous()?.apply_op3(w, b, LinearOp { relu });
    }
    let y = add_row(&x.matmul(&w.t()?)?, b)?;
    if relu { y.relu() } else { Ok(y) }
}

/// Hidden-layer activation of an [`Mlp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// `max(0, x)`: the policy and Q networks.
    Relu,
    /// `tanh x`: the discriminator.
    Tanh,
}

/// Linear layers with an activation between them (none after the last).
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Linear>,
    activation: Activation,
}

impl Mlp {
    /// An MLP through the given widths, e.g. `[60, 256, 256, 8]`, initialised layer by layer.
    pub fn new(rng: &mut ChaCha8Rng, widths: &[usize], activation: Activation, dtype: DType, device: &Device) -> Result<Self> {
        if widths.len() < 2 {
            candle_core::bail!("an MLP needs at least an input and an output width, got {widths:?}");
        }
        let layers = widths.windows(2).map(|w| Linear::new(rng, w[0], w[1], dtype, device)).collect::<Result<_>>()?;
        Ok(Self { layers, activation })
    }

    /// An MLP from ready layers.
    pub fn from_layers(layers: Vec<Linear>, activation: Activation) -> Self {
        Self { layers, activation }
    }

    /// Gives every layer a target copy.
    pub fn add_target(&mut self) -> Result<()> {
        self.layers.iter_mut().try_for_each(Linear::add_target)
    }

    /// The layers, input first.
    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    /// The activation between layers.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// The output of the MLP for `x` of shape `(n, in)`.
    pub fn forward(&self, x: &Tensor, view: Weights) -> Result<Tensor> {
        self.forward_from(0, x, view)
    }

    /// Runs layers `first..` on `x` (the output of layer `first - 1`'s activation, or the input).
    pub fn forward_from(&self, first: usize, x: &Tensor, view: Weights) -> Result<Tensor> {
        self.run(first, x, view, false)
    }

    /// The output for the input `[x, a]` (concatenated along columns), without forming the
    /// concatenation where [`Linear::forward_relu_concat`] can split the first layer.
    pub fn forward_concat(&self, x: &Tensor, a: &Tensor, view: Weights) -> Result<Tensor> {
        if self.activation != Activation::Relu || self.layers.len() < 2 {
            return self.forward(&Tensor::cat(&[x, a], 1)?, view);
        }
        let h = self.layers[0].forward_relu_concat(x, a, view)?;
        self.run(1, &h, view, false)
    }

    /// The output with the activation applied after the last layer too (a trunk whose output
    /// feeds further layers).
    pub fn forward_activated(&self, x: &Tensor, view: Weights) -> Result<Tensor> {
        self.run(0, x, view, true)
    }

    fn run(&self, first: usize, x: &Tensor, view: Weights, activate_last: bool) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate().skip(first) {
            let activate = i < last || activate_last;
            h = match (activate, self.activation) {
                (true, Activation::Relu) => layer.forward_relu(&h, view)?,
                (true, Activation::Tanh) => tanh(&layer.forward(&h, view)?)?,
                (false, _) => layer.forward(&h, view)?,
            };
        }
        Ok(h)
    }

    /// Trainable variables named `<prefix>.<layer index>.weight|bias` (PyTorch `Sequential` names
    /// with the activations skipped).
    pub fn vars(&self, prefix: &str) -> Vec<(String, Var)> {
        self.layers.iter().enumerate().flat_map(|(i, l)| l.vars(&format!("{prefix}.{i}"))).collect()
    }

    /// Target tensors named like [`Mlp::vars`].
    pub fn target_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        self.layers.iter().enumerate().flat_map(|(i, l)| l.target_tensors(&format!("{prefix}.{i}"))).collect()
    }

    /// (online, target) pairs of every layer with a target.
    pub fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        self.layers.iter().flat_map(Linear::target_pairs).collect()
    }

    /// The layers as a stack of one network.
    pub fn stack_tensors(&self) -> StackTensors<'_> {
        StackTensors { heads: 1, layers: self.layers.iter().map(Linear::tensors).collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::backprop::GradStore;

    /// Values and gradients of `f(x, row)` summed against fixed weights, for comparing ops.
    fn run(f: impl Fn(&Tensor, &Tensor) -> Result<Tensor>, dtype: DType) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        let dev = Device::Cpu;
        let xs: Vec<f64> = (0..35).map(|i| ((i * 37 % 11) as f64 - 5.3) * 0.37).collect();
        let rs: Vec<f64> = (0..7).map(|i| (i as f64 - 2.9) * 0.61).collect();
        let ws: Vec<f64> = (0..35).map(|i| ((i * 13 % 7) as f64 - 3.1) * 0.23).collect();
        let x = Var::from_tensor(&Tensor::from_vec(xs, (5, 7), &dev)?.to_dtype(dtype)?)?;
        let row = Var::from_tensor(&Tensor::from_vec(rs, 7, &dev)?.to_dtype(dtype)?)?;
        let w = Tensor::from_vec(ws, (5, 7), &dev)?.to_dtype(dtype)?;
        let y = f(x.as_tensor(), row.as_tensor())?;
        let grads: GradStore = (&y * &w)?.sum_all()?.backward()?;
        let flat = |t: &Tensor| -> Result<Vec<f64>> { t.flatten_all()?.to_dtype(DType::F64)?.to_vec1() };
        let gx = grads.get(x.as_tensor()).map(flat).transpose()?.unwrap_or_default();
        let gr = grads.get(row.as_tensor()).map(flat).transpose()?.unwrap_or_default();
        Ok((flat(&y)?, gx, gr))
    }

    #[test]
    fn row_ops_and_tanh_match_candles_broadcast_ops_bit_for_bit() -> Result<()> {
        for dtype in [DType::F32, DType::F64] {
            assert_eq!(run(add_row, dtype)?, run(|x, r| x.broadcast_add(r), dtype)?, "add_row {dtype:?}");
            assert_eq!(run(mul_row, dtype)?, run(|x, r| x.broadcast_mul(r), dtype)?, "mul_row {dtype:?}");
            let (y, gx, _) = run(|x, r| tanh(&add_row(x, r)?), dtype)?;
            let (y0, gx0, _) = run(|x, r| x.broadcast_add(r)?.tanh(), dtype)?;
            if dtype == DType::F64 {
                assert_eq!((y, gx), (y0, gx0), "tanh {dtype:?}");
            } else {
                // The vectorised f32 tanh may differ from libm's tanhf in the last bit; the
                // gradient w·(1 − y²) then differs by about w·2|y|·ulp(y) (absolute).
                for (a, b) in y.iter().zip(&y0) {
                    assert!((a - b).abs() <= f32::EPSILON as f64 * b.abs(), "tanh {dtype:?}: {a} vs {b}");
                }
                for (a, b) in gx.iter().zip(&gx0) {
                    assert!((a - b).abs() <= 4.0 * f32::EPSILON as f64, "tanh gradient {dtype:?}: {a} vs {b}");
                }
            }
            assert!(run(|x, r| tanh(&add_row(x, r)?), dtype)?.2.iter().any(|&g| g != 0.0));
        }
        Ok(())
    }

    /// f32 bits `b` as the ordered integer line (adjacent floats differ by 1).
    fn ordered(x: f32) -> i64 {
        let b = x.to_bits() as i32;
        (if b < 0 { i32::MIN - b } else { b }) as i64
    }

    #[test]
    fn vectorised_tanh_is_within_one_ulp_of_the_exact_value() {
        // Every 97th f32 from −12 to 12 (about 5.6 million values, all magnitudes down to the
        // subnormals), plus the special values.
        let mut xs: Vec<f32> = Vec::new();
        let mut b = 0u32;
        while b < 0x4140_0000 {
            let x = f32::from_bits(b);
            xs.push(x);
            xs.push(-x);
            b += 97;
        }
        xs.extend([
            0.0,
            -0.0,
            1e-30,
            0.004,
            -0.004,
            0.0039999,
            9.0,
            9.1,
            20.0,
            1e30,
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE,
        ]);
        let mut ys = xs.clone();
        tanh_f32_in_place(&mut ys);
        let mut off_by_one = 0usize;
        for (&x, &y) in xs.iter().zip(&ys) {
            let exact = (x as f64).tanh() as f32;
            let ulps = (ordered(y) - ordered(exact)).abs();
            assert!(ulps <= 1, "tanh({x:e}) = {y:e}, correctly rounded {exact:e}");
            off_by_one += ulps as usize;
            assert_eq!(y.is_sign_negative(), x.is_sign_negative(), "sign of tanh({x:e})");
        }
        // Almost always the correctly rounded value.
        assert!(off_by_one * 10_000 < xs.len(), "{off_by_one} of {} values one ulp off", xs.len());
        let mut nan = [f32::NAN, 1.0];
        tanh_f32_in_place(&mut nan);
        assert!(nan[0].is_nan());
        assert_eq!(nan[1], 1f32.tanh());
        // Lengths that are not a multiple of any vector width.
        for len in 0..40 {
            let mut v: Vec<f32> = (0..len).map(|i| i as f32 * 0.37 - 3.0).collect();
            let want: Vec<f32> = v.iter().map(|&x| (x as f64).tanh() as f32).collect();
            tanh_f32_in_place(&mut v);
            for (a, b) in v.iter().zip(&want) {
                assert!((ordered(*a) - ordered(*b)).abs() <= 1);
            }
        }
    }

    #[test]
    fn host_matmul_matches_candle_with_transposes_and_accumulation() -> Result<()> {
        let dev = Device::Cpu;
        let a: Vec<f64> = (0..15).map(|i| (i as f64 * 0.7).sin()).collect(); // 3 × 5
        let b: Vec<f64> = (0..20).map(|i| (i as f64 * 0.3).cos()).collect(); // 5 × 4 (or 4 × 5)
        let ta = Tensor::from_vec(a.clone(), (3, 5), &dev)?;
        let tb = Tensor::from_vec(b.clone(), (5, 4), &dev)?;
        let mut out = vec![0.0; 12];
        host_matmul(&mut out, false, HostMat::new(&a, 3, 5)?, HostMat::new(&b, 5, 4)?)?;
        let want: Vec<f64> = ta.matmul(&tb)?.flatten_all()?.to_vec1()?;
        assert!(out.iter().zip(&want).all(|(x, y)| (x - y).abs() < 1e-14));
        // Accumulate aᵀ-style: (b viewed 4 × 5)ᵀ is 5 × 4; dst (3 × 4) += a · that.
        let tb2 = Tensor::from_vec(b.clone(), (4, 5), &dev)?;
        host_matmul(&mut out, true, HostMat::new(&a, 3, 5)?, HostMat::new(&b, 4, 5)?.t())?;
        let want2: Vec<f64> = (ta.matmul(&tb)? + ta.matmul(&tb2.t()?)?)?.flatten_all()?.to_vec1()?;
        assert!(out.iter().zip(&want2).all(|(x, y)| (x - y).abs() < 1e-14));
        // A transposed left operand: (a viewed 3 × 5)ᵀ (5 × 3) times 3 × 4.
        let c: Vec<f64> = (0..12).map(|i| i as f64 - 5.5).collect();
        let mut out2 = vec![0.0; 20];
        host_matmul(&mut out2, false, HostMat::new(&a, 3, 5)?.t(), HostMat::new(&c, 3, 4)?)?;
        let want3: Vec<f64> = ta.t()?.matmul(&Tensor::from_vec(c, (3, 4), &dev)?)?.flatten_all()?.to_vec1()?;
        assert!(out2.iter().zip(&want3).all(|(x, y)| (x - y).abs() < 1e-13));
        // Shape errors are errors.
        assert!(host_matmul(&mut out2, false, HostMat::new(&a, 3, 5)?, HostMat::new(&a, 3, 5)?).is_err());
        assert!(HostMat::new(&a, 4, 5).is_err());
        assert!(host_matmul(&mut [0.0; 2], false, HostMat::new(&a, 3, 5)?, HostMat::new(&b, 5, 4)?).is_err());
        Ok(())
    }

    /// The fused layer ops against candle's own ops: values, and the gradients of input,
    /// weight and bias (f64, so the comparison is tight).
    #[test]
    fn fused_linear_ops_match_candle_ops() -> Result<()> {
        let dev = Device::Cpu;
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(7);
        let mlp = Mlp::new(&mut rng, &[6, 5, 3], Activation::Relu, DType::F64, &dev)?;
        let xs: Vec<f64> = (0..24).map(|i| ((i * 7 % 11) as f64 - 5.0) * 0.3).collect();
        let x = Var::from_tensor(&Tensor::from_vec(xs, (4, 6), &dev)?)?;
        let w = Tensor::from_vec((0..12).map(|i| (i as f64 * 0.9).sin()).collect::<Vec<_>>(), (4, 3), &dev)?;
        // Reference: candle ops on the same weights.
        let reference = |x: &Tensor| -> Result<Tensor> {
            let l = &mlp.layers()[0];
            let h = x.matmul(&l.weight(Weights::Online).t()?)?.broadcast_add(l.bias(Weights::Online))?.relu()?;
            let l = &mlp.layers()[1];
            h.matmul(&l.weight(Weights::Online).t()?)?.broadcast_add(l.bias(Weights::Online))
        };
        let y = mlp.forward(x.as_tensor(), Weights::Online)?;
        let y0 = reference(x.as_tensor())?;
        let g = (&y * &w)?.sum_all()?.backward()?;
        let g0 = (&y0 * &w)?.sum_all()?.backward()?;
        let flat = |t: &Tensor| -> Result<Vec<f64>> { t.flatten_all()?.to_vec1() };
        let close = |a: Vec<f64>, b: Vec<f64>| a.len() == b.len() && a.iter().zip(&b).all(|(p, q)| (p - q).abs() < 1e-12);
        assert!(close(flat(&y)?, flat(&y0)?));
        assert!(close(flat(g.get(x.as_tensor()).unwrap())?, flat(g0.get(x.as_tensor()).unwrap())?));
        for (_, v) in mlp.vars("m") {
            assert!(close(flat(g.get(v.as_tensor()).unwrap())?, flat(g0.get(v.as_tensor()).unwrap())?));
        }
        // Detached weights get no gradient; the input still does.
        let g = mlp.forward(x.as_tensor(), Weights::Detached)?.sum_all()?.backward()?;
        assert!(g.get(x.as_tensor()).is_some());
        assert!(mlp.vars("m").iter().all(|(_, v)| g.get(v.as_tensor()).is_none()));
        // The split first layer: [f, a] with untracked f and detached weights.
        let f = Tensor::from_vec((0..16).map(|i| (i as f64 * 0.4).cos()).collect::<Vec<_>>(), (4, 4), &dev)?;
        let a = Var::from_tensor(&Tensor::from_vec((0..8).map(|i| i as f64 * 0.25 - 1.0).collect::<Vec<_>>(), (4, 2), &dev)?)?;
        let ys = mlp.forward_concat(&f, a.as_tensor(), Weights::Detached)?;
        let yc = mlp.forward(&Tensor::cat(&[&f, a.as_tensor()], 1)?, Weights::Detached)?;
        assert!(close(flat(&ys)?, flat(&yc)?));
        let gs = (&ys * &w)?.sum_all()?.backward()?;
        let gc = (&yc * &w)?.sum_all()?.backward()?;
        assert!(close(flat(gs.get(a.as_tensor()).unwrap())?, flat(gc.get(a.as_tensor()).unwrap())?));
        assert!(flat(gs.get(a.as_tensor()).unwrap())?.iter().any(|v| *v != 0.0));
        Ok(())
    }
}
