//! Fully connected layers and MLPs with PyTorch's default initialisation, drawn from a seeded
//! host RNG, and the three weight views every network offers: the trainable variables, detached
//! views of them (same storage, no gradient), and separate target copies.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, DType, Device, Layout, Result, Shape, Tensor, Var};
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

/// One `y = x Wᵀ + b` layer, PyTorch layout: `weight` is `(out, in)`, `bias` is `(out,)`.
#[derive(Debug, Clone)]
pub struct Linear {
    weight: Var,
    bias: Var,
    weight_view: Tensor,
    bias_view: Tensor,
    target: Option<(Tensor, Tensor)>,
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
        let weight = Var::from_tensor(&weight.contiguous()?)?;
        let bias = Var::from_tensor(&bias.contiguous()?)?;
        Ok(Self { weight_view: weight.as_detached_tensor(), bias_view: bias.as_detached_tensor(), weight, bias, target: None })
    }

    /// Gives this layer a target copy (initialised equal to the current weights).
    pub fn add_target(&mut self) -> Result<()> {
        self.target = Some((self.weight.as_tensor().copy()?.detach(), self.bias.as_tensor().copy()?.detach()));
        Ok(())
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.weight.dims()[1]
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.weight.dims()[0]
    }

    /// The weight `(out, in)` as read by `view`.
    pub fn weight(&self, view: Weights) -> &Tensor {
        match (view, &self.target) {
            (Weights::Online, _) => self.weight.as_tensor(),
            (Weights::Target, Some((w, _))) => w,
            _ => &self.weight_view,
        }
    }

    /// The bias `(out,)` as read by `view`.
    pub fn bias(&self, view: Weights) -> &Tensor {
        match (view, &self.target) {
            (Weights::Online, _) => self.bias.as_tensor(),
            (Weights::Target, Some((_, b))) => b,
            _ => &self.bias_view,
        }
    }

    /// `x Wᵀ + b` for `x` of shape `(n, in)`.
    pub fn forward(&self, x: &Tensor, view: Weights) -> Result<Tensor> {
        add_row(&x.matmul(&self.weight(view).t()?)?, self.bias(view))
    }

    /// The trainable variables, named `<prefix>.weight` and `<prefix>.bias`.
    pub fn vars(&self, prefix: &str) -> Vec<(String, Var)> {
        vec![(format!("{prefix}.weight"), self.weight.clone()), (format!("{prefix}.bias"), self.bias.clone())]
    }

    /// (online, target) tensor pairs, for Polyak averaging; empty without a target.
    pub fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        match &self.target {
            Some((w, b)) => vec![(self.weight.as_tensor().clone(), w.clone()), (self.bias.as_tensor().clone(), b.clone())],
            None => Vec::new(),
        }
    }

    /// The target tensors, named like [`Linear::vars`]; empty without a target.
    pub fn target_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        match &self.target {
            Some((w, b)) => vec![(format!("{prefix}.weight"), w.clone()), (format!("{prefix}.bias"), b.clone())],
            None => Vec::new(),
        }
    }
}

/// Hidden-layer activation of an [`Mlp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// `max(0, x)`: the policy and Q networks.
    Relu,
    /// `tanh x`: the discriminator.
    Tanh,
}

impl Activation {
    fn apply(self, x: &Tensor) -> Result<Tensor> {
        match self {
            Activation::Relu => x.relu(),
            Activation::Tanh => tanh(x),
        }
    }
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
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate().skip(first) {
            h = layer.forward(&h, view)?;
            if i < last {
                h = self.activation.apply(&h)?;
            }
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
}

/// `x + row` for `x` `(n, m)` and `row` `(m,)` or `(1, m)`, with the same values as
/// `x.broadcast_add(row)`. On the CPU its backward sums the row gradient with one contiguous pass
/// over the rows instead of candle's generic reduction over dimension 0, which spends a
/// division per element and dominated the bias gradients of every layer.
pub fn add_row(x: &Tensor, row: &Tensor) -> Result<Tensor> {
    if x.device().is_cpu() && x.rank() == 2 && row.elem_count() == x.dim(1)? {
        x.apply_op2(&row.flatten_all()?, RowOp::Add)
    } else {
        x.broadcast_add(row)
    }
}

/// `x ⊙ row` (every row of `x` `(n, m)` scaled elementwise by `row`, `(m,)` or `(1, m)`), with
/// the same values as `x.broadcast_mul(row)` and the fast row-gradient sum of [`add_row`].
pub fn mul_row(x: &Tensor, row: &Tensor) -> Result<Tensor> {
    if x.device().is_cpu() && x.rank() == 2 && row.elem_count() == x.dim(1)? {
        x.apply_op2(&row.flatten_all()?, RowOp::Mul)
    } else {
        x.broadcast_mul(row)
    }
}

/// The elementwise operation of [`add_row`] / [`mul_row`].
#[derive(Debug, Clone, Copy)]
enum RowOp {
    Add,
    Mul,
}

/// Applies `f(x[i, j], row[j])` over a contiguous copy of the operands.
fn row_map<T: candle_core::WithDType>(x: &[T], xl: &Layout, row: &[T], rl: &Layout, f: impl Fn(T, T) -> T) -> Result<Vec<T>> {
    let (Some((x0, x1)), Some((r0, r1))) = (xl.contiguous_offsets(), rl.contiguous_offsets()) else {
        candle_core::bail!("row op on non-contiguous operands");
    };
    let (x, row) = (&x[x0..x1], &row[r0..r1]);
    let m = row.len();
    let mut out = Vec::with_capacity(x.len());
    for chunk in x.chunks_exact(m) {
        out.extend(chunk.iter().zip(row).map(|(&a, &b)| f(a, b)));
    }
    Ok(out)
}

impl CustomOp2 for RowOp {
    fn name(&self) -> &'static str {
        match self {
            RowOp::Add => "add-row",
            RowOp::Mul => "mul-row",
        }
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        // The operands of a layer are contiguous already; copy otherwise (rare).
        if !l1.is_contiguous() || !l2.is_contiguous() {
            candle_core::bail!("{}: operands must be contiguous", self.name());
        }
        let op = *self;
        let storage = match (s1, s2) {
            (CpuStorage::F32(x), CpuStorage::F32(r)) => CpuStorage::F32(match op {
                RowOp::Add => row_map(x, l1, r, l2, |a, b| a + b)?,
                RowOp::Mul => row_map(x, l1, r, l2, |a, b| a * b)?,
            }),
            (CpuStorage::F64(x), CpuStorage::F64(r)) => CpuStorage::F64(match op {
                RowOp::Add => row_map(x, l1, r, l2, |a, b| a + b)?,
                RowOp::Mul => row_map(x, l1, r, l2, |a, b| a * b)?,
            }),
            _ => candle_core::bail!("{}: needs two f32 or two f64 operands", self.name()),
        };
        Ok((storage, l1.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, row: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        match self {
            RowOp::Add => {
                let row_grad = grad.apply_op1_no_bwd(&ColumnSum)?.reshape(row.shape())?;
                Ok((Some(grad), Some(row_grad)))
            }
            RowOp::Mul => {
                let x_grad = grad.apply_op2_no_bwd(&row.contiguous()?, &RowOp::Mul)?;
                let row_grad = (&grad * x)?.apply_op1_no_bwd(&ColumnSum)?.reshape(row.shape())?;
                Ok((Some(x_grad), Some(row_grad)))
            }
        }
    }
}

/// Column sums `(m,)` of a contiguous `(n, m)` tensor, accumulated row after row from zero (the
/// order candle's own reduction uses, so the sums are bit for bit the same).
struct ColumnSum;

fn column_sum<T: candle_core::WithDType>(x: &[T], l: &Layout) -> Result<Vec<T>> {
    let Some((o0, o1)) = l.contiguous_offsets() else { candle_core::bail!("column sum of a non-contiguous tensor") };
    let (_, m) = l.shape().dims2()?;
    let mut out = vec![T::zero(); m];
    for chunk in x[o0..o1].chunks_exact(m) {
        for (o, &v) in out.iter_mut().zip(chunk) {
            *o += v;
        }
    }
    Ok(out)
}

impl CustomOp1 for ColumnSum {
    fn name(&self) -> &'static str {
        "column-sum"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let m = l.shape().dims2()?.1;
        let storage = match s {
            CpuStorage::F32(x) => CpuStorage::F32(column_sum(x, l)?),
            CpuStorage::F64(x) => CpuStorage::F64(column_sum(x, l)?),
            _ => candle_core::bail!("column-sum: needs f32 or f64"),
        };
        Ok((storage, Shape::from(m)))
    }
}

/// `tanh x` with the values of candle's `Tensor::tanh`; on the CPU its backward is one fused pass
/// `g · (1 − y²)` (bit for bit what candle computes with four separate temporaries).
pub fn tanh(x: &Tensor) -> Result<Tensor> {
    if x.device().is_cpu() && matches!(x.dtype(), DType::F32 | DType::F64) {
        x.contiguous()?.apply_op1(Tanh)
    } else {
        x.tanh()
    }
}

/// The CPU tanh of [`tanh`].
struct Tanh;

fn map_contiguous<T: candle_core::WithDType>(x: &[T], l: &Layout, f: impl Fn(T) -> T) -> Result<Vec<T>> {
    let Some((o0, o1)) = l.contiguous_offsets() else { candle_core::bail!("elementwise op on a non-contiguous tensor") };
    Ok(x[o0..o1].iter().map(|&v| f(v)).collect())
}

impl CustomOp1 for Tanh {
    fn name(&self) -> &'static str {
        "tanh"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let storage = match s {
            CpuStorage::F32(x) => CpuStorage::F32(map_contiguous(x, l, f32::tanh)?),
            CpuStorage::F64(x) => CpuStorage::F64(map_contiguous(x, l, f64::tanh)?),
            _ => candle_core::bail!("tanh: needs f32 or f64"),
        };
        Ok((storage, l.shape().clone()))
    }

    fn bwd(&self, _x: &Tensor, y: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad.contiguous()?.apply_op2_no_bwd(&y.contiguous()?, &TanhGrad)?))
    }
}

/// `0 − g · (y² − 1)` elementwise: the tanh backward in candle's own order of operations.
struct TanhGrad;

fn tanh_grad<T: candle_core::WithDType>(g: &[T], gl: &Layout, y: &[T], yl: &Layout) -> Result<Vec<T>> {
    let (Some((g0, g1)), Some((y0, y1))) = (gl.contiguous_offsets(), yl.contiguous_offsets()) else {
        candle_core::bail!("tanh gradient of non-contiguous tensors");
    };
    let one = T::one();
    Ok(g[g0..g1].iter().zip(&y[y0..y1]).map(|(&g, &y)| T::zero() - g * (y * y - one)).collect())
}

impl CustomOp2 for TanhGrad {
    fn name(&self) -> &'static str {
        "tanh-grad"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        if l1.shape() != l2.shape() {
            candle_core::bail!("tanh-grad: shapes {:?} and {:?} differ", l1.shape(), l2.shape());
        }
        let storage = match (s1, s2) {
            (CpuStorage::F32(g), CpuStorage::F32(y)) => CpuStorage::F32(tanh_grad(g, l1, y, l2)?),
            (CpuStorage::F64(g), CpuStorage::F64(y)) => CpuStorage::F64(tanh_grad(g, l1, y, l2)?),
            _ => candle_core::bail!("tanh-grad: needs two f32 or two f64 operands"),
        };
        Ok((storage, l1.shape().clone()))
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
            assert_eq!((y, gx), (y0, gx0), "tanh {dtype:?}");
            assert!(run(|x, r| tanh(&add_row(x, r)?), dtype)?.2.iter().any(|&g| g != 0.0));
        }
        Ok(())
    }
}
