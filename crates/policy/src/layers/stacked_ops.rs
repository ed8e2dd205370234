//! candle custom ops of the stacked heads on the CPU: a layer of T heads as one op, forward
//! `y_t = x_t W_tᵀ + b_t` (ReLU optional) for every head t, and the three products of its
//! backward, each one op over all heads. Inside, one host matmul per head (the heads' products
//! are independent and as large as before); what the batching saves is candle's per-op work,
//! T times over, forward and backward.

use super::ops::{host_fwd3, output_grad, slice_of};
use super::*;
use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Shape};

/// `x` `(n, in)` read by every head (`shared`), or `(T, n, in)`, one slice per head.
fn head_input<'a, T: candle_core::WithDType>(x: &'a [T], xl: &Layout, heads: usize, input: usize) -> Result<(bool, usize, &'a [T])> {
    let x = slice_of(x, xl, "stacked linear input")?;
    match *xl.dims() {
        [n, i] if i == input => Ok((true, n, x)),
        [h, n, i] if h == heads && i == input => Ok((false, n, x)),
        _ => candle_core::bail!("stacked linear layer of {heads} heads × {input} inputs given an input of shape {:?}", xl.shape()),
    }
}

/// Head `t`'s `(out, in)` weight of a `(T, out, in)` weight whose rows are contiguous (the
/// weight may be a column block of a wider one).
fn head_weight<'a, T>(w: &'a [T], wl: &Layout, t: usize) -> Result<HostMat<'a, T>> {
    let (_, out, input) = wl.shape().dims3()?;
    let stride = wl.stride();
    if stride[2] != 1 && input > 1 {
        candle_core::bail!("stacked linear layer: weight rows must be contiguous, strides {stride:?}");
    }
    HostMat::with_row_stride(&w[wl.start_offset() + t * stride[0]..], out, input, stride[1])
}

/// `x Wᵀ + b` per head, then a ReLU if `relu`: `x` `(n, in)` or `(T, n, in)`, `W` `(T, out, in)`,
/// `b` `(T, out)` or a full `(T, n, out)` addend; the result is `(T, n, out)`.
pub(super) struct StackedLinearOp {
    pub(super) relu: bool,
}

fn stacked_fwd<T: HostFloat>(x: &[T], xl: &Layout, w: &[T], wl: &Layout, b: &[T], bl: &Layout, relu: bool) -> Result<(Vec<T>, Shape)> {
    let (heads, out, input) = wl.shape().dims3()?;
    let (shared, n, x) = head_input(x, xl, heads, input)?;
    let b = slice_of(b, bl, "stacked linear bias")?;
    let mut y = Vec::with_capacity(heads * n * out);
    if b.len() == heads * n * out {
        y.extend_from_slice(b);
    } else if b.len() == heads * out {
        for bias in b.chunks_exact(out.max(1)) {
            for _ in 0..n {
                y.extend_from_slice(bias);
            }
        }
    } else {
        candle_core::bail!("stacked linear layer: bias {:?} for weight {:?} and input {:?}", bl.shape(), wl.shape(), xl.shape());
    }
    for t in 0..heads {
        let xt = if shared { HostMat::new(x, n, input)? } else { HostMat::new(&x[t * n * input..], n, input)? };
        host_matmul(&mut y[t * n * out..], true, xt, head_weight(w, wl, t)?.t())?;
    }
    if relu {
        y.iter_mut().for_each(|v| *v = if *v > T::zero() { *v } else { T::zero() });
    }
    Ok((y, Shape::from((heads, n, out))))
}

impl candle_core::CustomOp3 for StackedLinearOp {
    fn name(&self) -> &'static str {
        if self.relu { "lfgp-stacked-linear-relu" } else { "lfgp-stacked-linear" }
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
        host_fwd3(self.name(), [(s1, l1), (s2, l2), (s3, l3)], self.relu, stacked_fwd::<f32>, stacked_fwd::<f64>)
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
        // Only what some variable can receive, as the single-head layer does.
        let gx = if x.track_op() { Some(g.apply_op2_no_bwd(&w.contiguous()?, &StackedInputGrad { shared: x.rank() == 2 })?) } else { None };
        let gw = if w.track_op() { Some(g.apply_op2_no_bwd(&x.contiguous()?, &StackedWeightGrad)?) } else { None };
        let gb = match b.track_op() {
            false => None,
            true if b.dims() == y.dims() => Some(g.clone()),
            true => Some(g.apply_op1_no_bwd(&HeadColumnSum)?),
        };
        Ok((gx, gw, gb))
    }
}

/// The input gradient of a stacked layer from `g` `(T, n, out)` and `W` `(T, out, in)`:
/// `g_t W_t` per head `(T, n, in)`, or their sum over heads `(n, in)` for a shared input.
struct StackedInputGrad {
    shared: bool,
}

impl CustomOp2 for StackedInputGrad {
    fn name(&self) -> &'static str {
        "lfgp-stacked-input-grad"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        fn run<T: HostFloat>(g: &[T], gl: &Layout, w: &[T], wl: &Layout, shared: bool) -> Result<(Vec<T>, Shape)> {
            let g = slice_of(g, gl, "stacked gradient")?;
            let (heads, n, out) = gl.shape().dims3()?;
            let (wh, wo, input) = wl.shape().dims3()?;
            if (wh, wo) != (heads, out) {
                candle_core::bail!("stacked input gradient: gradient {:?}, weight {:?}", gl.shape(), wl.shape());
            }
            let mut dx = vec![T::zero(); if shared { n * input } else { heads * n * input }];
            for t in 0..heads {
                let gt = HostMat::new(&g[t * n * out..], n, out)?;
                let dst = if shared { &mut dx[..] } else { &mut dx[t * n * input..] };
                host_matmul(dst, shared && t > 0, gt, head_weight(w, wl, t)?)?;
            }
            let shape = if shared { Shape::from((n, input)) } else { Shape::from((heads, n, input)) };
            Ok((dx, shape))
        }
        match (s1, s2) {
            (CpuStorage::F32(g), CpuStorage::F32(w)) => run(g, l1, w, l2, self.shared).map(|(v, s)| (CpuStorage::F32(v), s)),
            (CpuStorage::F64(g), CpuStorage::F64(w)) => run(g, l1, w, l2, self.shared).map(|(v, s)| (CpuStorage::F64(v), s)),
            _ => candle_core::bail!("{}: needs two f32 or two f64 operands", self.name()),
        }
    }
}

/// The weight gradient of a stacked layer from `g` `(T, n, out)` and the input `x` `(n, in)` or
/// `(T, n, in)`: `g_tᵀ x_t` per head, `(T, out, in)`.
struct StackedWeightGrad;

impl CustomOp2 for StackedWeightGrad {
    fn name(&self) -> &'static str {
        "lfgp-stacked-weight-grad"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        fn run<T: HostFloat>(g: &[T], gl: &Layout, x: &[T], xl: &Layout) -> Result<(Vec<T>, Shape)> {
            let g = slice_of(g, gl, "stacked gradient")?;
            let (heads, n, out) = gl.shape().dims3()?;
            let input = *xl.dims().last().unwrap_or(&0);
            let (shared, xn, x) = head_input(x, xl, heads, input)?;
            if xn != n {
                candle_core::bail!("stacked weight gradient: gradient {:?}, input {:?}", gl.shape(), xl.shape());
            }
            let mut dw = vec![T::zero(); heads * out * input];
            for t in 0..heads {
                let xt = if shared { HostMat::new(x, n, input)? } else { HostMat::new(&x[t * n * input..], n, input)? };
                host_matmul(&mut dw[t * out * input..], false, HostMat::new(&g[t * n * out..], n, out)?.t(), xt)?;
            }
            Ok((dw, Shape::from((heads, out, input))))
        }
        match (s1, s2) {
            (CpuStorage::F32(g), CpuStorage::F32(x)) => run(g, l1, x, l2).map(|(v, s)| (CpuStorage::F32(v), s)),
            (CpuStorage::F64(g), CpuStorage::F64(x)) => run(g, l1, x, l2).map(|(v, s)| (CpuStorage::F64(v), s)),
            _ => candle_core::bail!("{}: needs two f32 or two f64 operands", self.name()),
        }
    }
}

/// Per-head column sums `(T, out)` of a contiguous `(T, n, out)` tensor (the bias gradients),
/// each accumulated row after row from zero as [`super::ops::ColumnSum`] does.
struct HeadColumnSum;

impl CustomOp1 for HeadColumnSum {
    fn name(&self) -> &'static str {
        "lfgp-head-column-sum"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        fn run<T: candle_core::WithDType>(x: &[T], l: &Layout) -> Result<Vec<T>> {
            let x = slice_of(x, l, "stacked gradient")?;
            let (heads, n, out) = l.shape().dims3()?;
            let mut sums = vec![T::zero(); heads * out];
            for t in 0..heads {
                let dst = &mut sums[t * out..(t + 1) * out];
                for row in x[t * n * out..(t + 1) * n * out].chunks_exact(out.max(1)) {
                    dst.iter_mut().zip(row).for_each(|(d, &v)| *d += v);
                }
            }
            Ok(sums)
        }
        let (heads, _, out) = l.shape().dims3()?;
        let storage = match s {
            CpuStorage::F32(x) => CpuStorage::F32(run(x, l)?),
            CpuStorage::F64(x) => CpuStorage::F64(run(x, l)?),
            _ => candle_core::bail!("{}: needs f32 or f64", self.name()),
        };
        Ok((storage, Shape::from((heads, out))))
    }
}
