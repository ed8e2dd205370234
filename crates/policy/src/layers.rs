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
        let (w, b) = (self.weight(view), self.bias(view));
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

/// `tanh x`; on the CPU its backward is one fused pass `g · (1 − y²)` (bit for bit what candle
/// computes with four separate temporaries). On the CPU, f64 values are those of `f64::tanh`
/// and f32 values come from the vectorised [`tanh_f32_in_place`] (within one ulp of the exact
/// tanh, almost always the correctly rounded value; libm's scalar `tanhf` dominated the
/// discriminator's time); elsewhere this is candle's `Tensor::tanh`.
pub fn tanh(x: &Tensor) -> Result<Tensor> {
    if x.device().is_cpu() && matches!(x.dtype(), DType::F32 | DType::F64) { x.contiguous()?.apply_op1(Tanh) } else { x.tanh() }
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
            CpuStorage::F32(x) => {
                let Some((o0, o1)) = l.contiguous_offsets() else { candle_core::bail!("tanh of a non-contiguous tensor") };
                let mut y = x[o0..o1].to_vec();
                tanh_f32_in_place(&mut y);
                CpuStorage::F32(y)
            }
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

/// `x Wᵀ + b`, then a ReLU if `relu`, for `x` `(n, in)`, `W` `(out, in)` (rows may be strided,
/// e.g. a column block of a wider weight) and `b` `(out,)` or a full `(n, out)` addend (CPU).
struct LinearOp {
    relu: bool,
}

/// Contiguous slice of a CPU tensor's storage.
fn slice_of<'a, T: candle_core::WithDType>(s: &'a [T], l: &Layout, what: &str) -> Result<&'a [T]> {
    let Some((o0, o1)) = l.contiguous_offsets() else { candle_core::bail!("{what} must be contiguous") };
    Ok(&s[o0..o1])
}

fn linear_fwd<T: HostFloat>(x: &[T], xl: &Layout, w: &[T], wl: &Layout, b: &[T], bl: &Layout, relu: bool) -> Result<(Vec<T>, Shape)> {
    let (x, b) = (slice_of(x, xl, "linear input")?, slice_of(b, bl, "linear bias")?);
    let (n, input) = xl.shape().dims2()?;
    let (out, w_in) = wl.shape().dims2()?;
    if w_in != input || (b.len() != out && b.len() != n * out) {
        candle_core::bail!("linear layer: input {:?}, weight {:?}, bias {:?}", xl.shape(), wl.shape(), bl.shape());
    }
    let (w_rs, w_cs) = (wl.stride()[0], wl.stride()[1]);
    if w_cs != 1 && input > 1 {
        candle_core::bail!("linear layer: weight rows must be contiguous, strides {:?}", wl.stride());
    }
    let w = HostMat::with_row_stride(&w[wl.start_offset()..], out, input, w_rs)?;
    let mut y = Vec::with_capacity(n * out);
    if b.len() == n * out {
        y.extend_from_slice(b);
    } else {
        for _ in 0..n {
            y.extend_from_slice(b);
        }
    }
    host_matmul(&mut y, true, HostMat::new(x, n, input)?, w.t())?;
    if relu {
        // A select, not a conditional store: this vectorises (and maps NaN to 0 like candle's).
        y.iter_mut().for_each(|v| *v = if *v > T::zero() { *v } else { T::zero() });
    }
    Ok((y, Shape::from((n, out))))
}

impl candle_core::CustomOp3 for LinearOp {
    fn name(&self) -> &'static str {
        if self.relu { "lfgp-linear-relu" } else { "lfgp-linear" }
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        match (s1, s2, s3) {
            (CpuStorage::F32(x), CpuStorage::F32(w), CpuStorage::F32(b)) => {
                let (y, shape) = linear_fwd(x, l1, w, l2, b, l3, self.relu)?;
                Ok((CpuStorage::F32(y), shape))
            }
            (CpuStorage::F64(x), CpuStorage::F64(w), CpuStorage::F64(b)) => {
                let (y, shape) = linear_fwd(x, l1, w, l2, b, l3, self.relu)?;
                Ok((CpuStorage::F64(y), shape))
            }
            _ => candle_core::bail!("{}: input, weight and bias must all be f32 or all f64", self.name()),
        }
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        y: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let mut g = grad.contiguous()?;
        if self.relu {
            g = g.apply_op2_no_bwd(y, &ReluMask)?;
        }
        // Only what some variable can receive: detached weights and untracked inputs get none.
        let gx =
            if x.track_op() { Some(g.apply_op2_no_bwd(&w.contiguous()?, &HostMatmulOp { lhs_t: false, rhs_t: false })?) } else { None };
        let gw = if w.track_op() { Some(g.apply_op2_no_bwd(&x.contiguous()?, &HostMatmulOp { lhs_t: true, rhs_t: false })?) } else { None };
        let gb = match b.track_op() {
            false => None,
            true if b.dims() == y.dims() => Some(g.clone()),
            true => Some(g.apply_op1_no_bwd(&ColumnSum)?.reshape(b.shape())?),
        };
        Ok((gx, gw, gb))
    }
}

/// `g` where `y > 0`, else 0: the ReLU backward from its output.
struct ReluMask;

impl CustomOp2 for ReluMask {
    fn name(&self) -> &'static str {
        "lfgp-relu-mask"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        if l1.shape() != l2.shape() {
            candle_core::bail!("relu mask: shapes {:?} and {:?} differ", l1.shape(), l2.shape());
        }
        fn mask<T: candle_core::WithDType>(g: &[T], gl: &Layout, y: &[T], yl: &Layout) -> Result<Vec<T>> {
            let (g, y) = (slice_of(g, gl, "gradient")?, slice_of(y, yl, "relu output")?);
            Ok(g.iter().zip(y).map(|(&g, &y)| if y > T::zero() { g } else { T::zero() }).collect())
        }
        let storage = match (s1, s2) {
            (CpuStorage::F32(g), CpuStorage::F32(y)) => CpuStorage::F32(mask(g, l1, y, l2)?),
            (CpuStorage::F64(g), CpuStorage::F64(y)) => CpuStorage::F64(mask(g, l1, y, l2)?),
            _ => candle_core::bail!("relu mask: needs two f32 or two f64 operands"),
        };
        Ok((storage, l1.shape().clone()))
    }
}

/// `op(a) · op(b)` of two contiguous 2-D CPU tensors, `op` transposing where asked.
struct HostMatmulOp {
    lhs_t: bool,
    rhs_t: bool,
}

impl CustomOp2 for HostMatmulOp {
    fn name(&self) -> &'static str {
        "lfgp-host-matmul"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        fn run<T: HostFloat>(a: &[T], al: &Layout, b: &[T], bl: &Layout, lhs_t: bool, rhs_t: bool) -> Result<(Vec<T>, Shape)> {
            let (a, b) = (slice_of(a, al, "matmul operand")?, slice_of(b, bl, "matmul operand")?);
            let (ar, ac) = al.shape().dims2()?;
            let (br, bc) = bl.shape().dims2()?;
            let mut ma = HostMat::new(a, ar, ac)?;
            let mut mb = HostMat::new(b, br, bc)?;
            if lhs_t {
                ma = ma.t();
            }
            if rhs_t {
                mb = mb.t();
            }
            let (m, n) = (ma.dims().0, mb.dims().1);
            let mut out = vec![T::zero(); m * n];
            host_matmul(&mut out, false, ma, mb)?;
            Ok((out, Shape::from((m, n))))
        }
        match (s1, s2) {
            (CpuStorage::F32(a), CpuStorage::F32(b)) => {
                let (v, shape) = run(a, l1, b, l2, self.lhs_t, self.rhs_t)?;
                Ok((CpuStorage::F32(v), shape))
            }
            (CpuStorage::F64(a), CpuStorage::F64(b)) => {
                let (v, shape) = run(a, l1, b, l2, self.lhs_t, self.rhs_t)?;
                Ok((CpuStorage::F64(v), shape))
            }
            _ => candle_core::bail!("host matmul: needs two f32 or two f64 operands"),
        }
    }
}

// ── Host kernels: vectorised f32 tanh and a plain-slice matmul ──
//
// The discriminator's fused loss-and-gradient pass (lfgp-learner) runs on host buffers with these
// instead of candle tensor ops: every candle op allocates a fresh output and every backward node
// adds into a zeroed gradient, which cost more than the arithmetic at the paper's sizes.

/// `1.5 · 2⁵²`: adding it to a double of magnitude below 2⁵¹ rounds it to an integer held in
/// the low mantissa bits.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// ln 2 split so that `k · LN2_HI` is exact for the small `k` used here.
const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// Below this |x| the odd Taylor polynomial is used: `(e^{2x} − 1)` would lose relative
/// accuracy there, and the polynomial's first omitted term (62/2835 x⁹) is far below 1e-20.
const TANH_TAYLOR_BELOW: f64 = 0.004;
/// tanh rounds to ±1 in f32 from |x| ≈ 9.01 on; clamping 2|x| at 40 keeps e^{2|x|} finite.
const TANH_ARG_CLAMP: f64 = 40.0;

/// tanh of one f32, computed in f64: `(e^{2|x|} − 1) / (e^{2|x|} + 1)` with `e^y = 2^k e^r`,
/// `|r| ≤ ln2/2` and a degree-11 Taylor polynomial for `e^r` (relative error below 1e-14),
/// or the Taylor series of tanh for tiny |x|; the sign is copied back. NaN stays NaN, ±∞ gives ±1.
/// Straight-line code, so the loops below vectorise.
#[inline(always)]
fn tanh_f32_via_f64(x: f32) -> f32 {
    let a = (x as f64).abs();
    let y = 2.0 * a;
    // Not f64::min: that would turn NaN into the clamp value.
    let y = if y > TANH_ARG_CLAMP { TANH_ARG_CLAMP } else { y };
    let z = y * std::f64::consts::LOG2_E + ROUND_MAGIC;
    let k = z - ROUND_MAGIC;
    let r = (y - k * LN2_HI) - k * LN2_LO;
    let mut p = 1.0 / 39_916_800.0;
    for c in
        [1.0 / 3_628_800.0, 1.0 / 362_880.0, 1.0 / 40_320.0, 1.0 / 5_040.0, 1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0]
    {
        p = p * r + c;
    }
    // 2^k from the integer in z's low bits (0 ≤ k ≤ 58 here).
    let scale = f64::from_bits(z.to_bits().wrapping_sub(ROUND_MAGIC.to_bits()).wrapping_add(1023) << 52);
    let e = p * scale;
    let big = (e - 1.0) / (e + 1.0);
    let a2 = a * a;
    let small = a + a * a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0)));
    let t = if a < TANH_TAYLOR_BELOW { small } else { big };
    (t as f32).copysign(x)
}

#[inline(always)]
fn tanh_f32_loop(x: &mut [f32]) {
    for v in x {
        *v = tanh_f32_via_f64(*v);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn tanh_f32_avx512(x: &mut [f32]) {
    tanh_f32_loop(x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn tanh_f32_avx2(x: &mut [f32]) {
    tanh_f32_loop(x)
}

/// `x ← tanh x` elementwise, vectorised (AVX-512 or AVX2 when the CPU has them, checked at run
/// time; the arithmetic is the same on every path, so so are the results: no FMA contraction).
/// Within one ulp of the exact tanh; almost always the correctly rounded value.
pub fn tanh_f32_in_place(x: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked just above).
            return unsafe { tanh_f32_avx512(x) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { tanh_f32_avx2(x) };
        }
    }
    tanh_f32_loop(x)
}

/// The element types of the host kernels: f32 and f64 (conversions and arithmetic come from
/// candle's [`candle_core::WithDType`]).
pub trait HostFloat: candle_core::WithDType + std::ops::Neg<Output = Self> + std::iter::Sum {
    /// `x ← tanh x` elementwise ([`tanh_f32_in_place`] for f32, `f64::tanh` for f64).
    fn tanh_in_place(x: &mut [Self]);
    /// `eˣ`.
    fn exp(self) -> Self;
    /// `ln x`.
    fn ln(self) -> Self;
    /// `√x`.
    fn sqrt(self) -> Self;
    /// `|x|`.
    fn abs(self) -> Self;
}

macro_rules! host_float {
    ($t:ty, $tanh:expr) => {
        impl HostFloat for $t {
            fn tanh_in_place(x: &mut [Self]) {
                $tanh(x)
            }
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
        }
    };
}

host_float!(f32, tanh_f32_in_place);
host_float!(f64, |x: &mut [f64]| x.iter_mut().for_each(|v| *v = v.tanh()));

/// A row-major host matrix (`rows × cols` values in `data`), read as is or transposed by
/// [`host_matmul`].
#[derive(Debug, Clone, Copy)]
pub struct HostMat<'a, T> {
    data: &'a [T],
    rows: usize,
    cols: usize,
    row_stride: usize,
    transposed: bool,
}

impl<'a, T> HostMat<'a, T> {
    /// The row-major `rows × cols` matrix in `data[..rows · cols]`.
    pub fn new(data: &'a [T], rows: usize, cols: usize) -> Result<Self> {
        if data.len() < rows * cols {
            candle_core::bail!("a {rows}×{cols} host matrix needs {} values, got {}", rows * cols, data.len());
        }
        Ok(Self { data, rows, cols, row_stride: cols, transposed: false })
    }

    /// The `rows × cols` matrix whose row `i` is `data[i · row_stride ..][..cols]` (a column
    /// block of a wider row-major matrix).
    pub fn with_row_stride(data: &'a [T], rows: usize, cols: usize, row_stride: usize) -> Result<Self> {
        let needed = if rows == 0 { 0 } else { (rows - 1) * row_stride + cols };
        if row_stride < cols || data.len() < needed {
            candle_core::bail!("a {rows}×{cols} host matrix with row stride {row_stride} needs {needed} values, got {}", data.len());
        }
        Ok(Self { data, rows, cols, row_stride, transposed: false })
    }

    /// The transpose (no copy).
    pub fn t(self) -> Self {
        Self { transposed: !self.transposed, ..self }
    }

    /// Logical (rows, cols) after any transpose.
    pub fn dims(&self) -> (usize, usize) {
        if self.transposed { (self.cols, self.rows) } else { (self.rows, self.cols) }
    }

    /// (row stride, column stride) of the logical matrix in `data`.
    fn strides(&self) -> (isize, isize) {
        if self.transposed { (1, self.row_stride as isize) } else { (self.row_stride as isize, 1) }
    }
}

/// `dst ← a·b` (or `dst ← dst + a·b` with `accumulate`) for `a` `m × k`, `b` `k × n` and `dst`
/// the row-major `m × n` values in `dst[..m · n]`, with candle's gemm kernels and thread count.
/// Transposed operands are read in place.
pub fn host_matmul<T: HostFloat>(dst: &mut [T], accumulate: bool, a: HostMat<'_, T>, b: HostMat<'_, T>) -> Result<()> {
    let ((m, k), (k2, n)) = (a.dims(), b.dims());
    if k != k2 {
        candle_core::bail!("host matmul of {m}×{k} by {k2}×{n}");
    }
    if dst.len() < m * n {
        candle_core::bail!("host matmul needs a {m}×{n} destination, got {} values", dst.len());
    }
    if m == 0 || n == 0 {
        return Ok(());
    }
    if k == 0 {
        if !accumulate {
            dst[..m * n].iter_mut().for_each(|v| *v = T::zero());
        }
        return Ok(());
    }
    let (a_rs, a_cs) = a.strides();
    let (b_rs, b_cs) = b.strides();
    let threads = candle_core::utils::get_num_threads();
    let parallelism = if threads > 1 { gemm::Parallelism::Rayon(threads) } else { gemm::Parallelism::None };
    // SAFETY: the destination holds m·n values (checked), written row-major with strides (n, 1);
    // `a` reads only indices i·a_rs + p·a_cs < rows·cols ≤ data.len() for i < m, p < k (the
    // logical shape is the stored one, possibly transposed), and likewise `b`. The slices do not
    // overlap: dst is borrowed mutably while a and b are shared borrows.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.data.as_ptr(),
            a_cs,
            a_rs,
            b.data.as_ptr(),
            b_cs,
            b_rs,
            T::one(),
            T::one(),
            false,
            false,
            false,
            parallelism,
        );
    }
    Ok(())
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
