//! candle custom ops for the layers' hot paths on the CPU: row-broadcast add and multiply with
//! a contiguous backward, column sums, tanh and its gradient, the fused linear layer (with ReLU)
//! and a host matmul, each with the values of the plain candle ops it replaces.

use super::*;
use candle_core::{CpuStorage, CustomOp1, CustomOp2, DType, Layout, Result, Shape, Tensor};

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
pub(super) enum RowOp {
    Add,
    Mul,
}

/// Applies `f(x[i, j], row[j])` over a contiguous copy of the operands.
pub(super) fn row_map<T: candle_core::WithDType>(x: &[T], xl: &Layout, row: &[T], rl: &Layout, f: impl Fn(T, T) -> T) -> Result<Vec<T>> {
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
pub(super) struct ColumnSum;

pub(super) fn column_sum<T: candle_core::WithDType>(x: &[T], l: &Layout) -> Result<Vec<T>> {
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
pub(super) struct Tanh;

pub(super) fn map_contiguous<T: candle_core::WithDType>(x: &[T], l: &Layout, f: impl Fn(T) -> T) -> Result<Vec<T>> {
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
pub(super) struct TanhGrad;

pub(super) fn tanh_grad<T: candle_core::WithDType>(g: &[T], gl: &Layout, y: &[T], yl: &Layout) -> Result<Vec<T>> {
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
pub(super) struct LinearOp {
    pub(super) relu: bool,
}

/// Contiguous slice of a CPU tensor's storage.
pub(super) fn slice_of<'a, T: candle_core::WithDType>(s: &'a [T], l: &Layout, what: &str) -> Result<&'a [T]> {
    let Some((o0, o1)) = l.contiguous_offsets() else { candle_core::bail!("{what} must be contiguous") };
    Ok(&s[o0..o1])
}

pub(super) fn linear_fwd<T: HostFloat>(
    x: &[T],
    xl: &Layout,
    w: &[T],
    wl: &Layout,
    b: &[T],
    bl: &Layout,
    relu: bool,
) -> Result<(Vec<T>, Shape)> {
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

/// A layer's forward on host slices: input, weight and bias with their layouts, and the ReLU flag.
pub(super) type HostLayerFwd<T> = fn(&[T], &Layout, &[T], &Layout, &[T], &Layout, bool) -> Result<(Vec<T>, Shape)>;

/// The `cpu_fwd` of a layer op: `f32` or `f64` on (input, weight, bias) storages of one dtype.
pub(super) fn host_fwd3(
    name: &str,
    [(s1, l1), (s2, l2), (s3, l3)]: [(&CpuStorage, &Layout); 3],
    relu: bool,
    f32: HostLayerFwd<f32>,
    f64: HostLayerFwd<f64>,
) -> Result<(CpuStorage, Shape)> {
    match (s1, s2, s3) {
        (CpuStorage::F32(x), CpuStorage::F32(w), CpuStorage::F32(b)) => {
            f32(x, l1, w, l2, b, l3, relu).map(|(y, s)| (CpuStorage::F32(y), s))
        }
        (CpuStorage::F64(x), CpuStorage::F64(w), CpuStorage::F64(b)) => {
            f64(x, l1, w, l2, b, l3, relu).map(|(y, s)| (CpuStorage::F64(y), s))
        }
        _ => candle_core::bail!("{name}: input, weight and bias must all be f32 or all f64"),
    }
}

/// The gradient at a layer's output before its ReLU (`relu`: masked where the output `y` is 0).
pub(super) fn output_grad(grad: &Tensor, y: &Tensor, relu: bool) -> Result<Tensor> {
    let g = grad.contiguous()?;
    if relu { g.apply_op2_no_bwd(y, &ReluMask) } else { Ok(g) }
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
        host_fwd3(self.name(), [(s1, l1), (s2, l2), (s3, l3)], self.relu, linear_fwd::<f32>, linear_fwd::<f64>)
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        y: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let g = output_grad(grad, y, self.relu)?;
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
pub(super) struct ReluMask;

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
pub(super) struct HostMatmulOp {
    pub(super) lhs_t: bool,
    pub(super) rhs_t: bool,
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
