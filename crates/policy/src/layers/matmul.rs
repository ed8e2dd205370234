//! Plain-slice host kernels: the element trait [`HostFloat`], borrowed matrices [`HostMat`] and
//! a matmul over them ([`host_matmul`]), for code that runs on host buffers instead of candle
//! tensors (the discriminator's fused loss-and-gradient pass).

use super::*;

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

thread_local! {
    /// Multiply-adds of the host matmuls run on this thread (see [`multiply_adds_on_this_thread`]).
    static MULTIPLY_ADDS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// The multiply-adds (`m·k·n` per product) of every [`host_matmul`] called on this thread so far:
/// every CPU matrix product of the networks, their backward passes and the discriminator's fused
/// pass goes through it, so the difference across an update is that update's matmul work. The
/// tests check the learner's analytic counts (`lfgp_learner::cost`) against it; per thread, so
/// that tests running beside each other do not mix their counts.
pub fn multiply_adds_on_this_thread() -> u64 {
    MULTIPLY_ADDS.with(|c| c.get())
}

thread_local! {
    /// The gemm threads of [`host_matmul`] on this thread, when set by [`with_matmul_threads`].
    static MATMUL_THREADS: std::cell::Cell<Option<usize>> = const { std::cell::Cell::new(None) };
}

/// Runs `f` with [`host_matmul`] on this thread using `threads` gemm threads instead of candle's
/// count. The learner's data-parallel workers run their row chunks with 1, so that two workers
/// do not also split every product between them.
pub fn with_matmul_threads<R>(threads: usize, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<usize>);
    impl Drop for Restore {
        fn drop(&mut self) {
            MATMUL_THREADS.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(MATMUL_THREADS.with(|c| c.replace(Some(threads.max(1)))));
    f()
}

/// `dst ← a·b` (or `dst ← dst + a·b` with `accumulate`) for `a` `m × k`, `b` `k × n` and `dst`
/// the row-major `m × n` values in `dst[..m · n]`, with candle's gemm kernels and thread count
/// (or the count of an enclosing [`with_matmul_threads`]).
/// Transposed operands are read in place.
pub fn host_matmul<T: HostFloat>(dst: &mut [T], accumulate: bool, a: HostMat<'_, T>, b: HostMat<'_, T>) -> Result<()> {
    let n = b.dims().1;
    host_matmul_strided(dst, n, accumulate, a, b)
}

/// [`host_matmul`] into an `m × n` destination whose row `i` is `dst[i · dst_row_stride ..][..n]`
/// (a column block of a wider row-major matrix; `dst_row_stride ≥ n`).
pub fn host_matmul_strided<T: HostFloat>(
    dst: &mut [T],
    dst_row_stride: usize,
    accumulate: bool,
    a: HostMat<'_, T>,
    b: HostMat<'_, T>,
) -> Result<()> {
    let ((m, k), (k2, n)) = (a.dims(), b.dims());
    if k != k2 {
        candle_core::bail!("host matmul of {m}×{k} by {k2}×{n}");
    }
    let needed = if m == 0 { 0 } else { (m - 1) * dst_row_stride + n };
    if dst_row_stride < n || dst.len() < needed {
        candle_core::bail!(
            "host matmul needs a {m}×{n} destination with row stride {dst_row_stride} ({needed} values), got {} values",
            dst.len()
        );
    }
    if m == 0 || n == 0 {
        return Ok(());
    }
    if k == 0 {
        if !accumulate {
            dst.chunks_mut(dst_row_stride).take(m).for_each(|row| row[..n].iter_mut().for_each(|v| *v = T::zero()));
        }
        return Ok(());
    }
    MULTIPLY_ADDS.with(|c| c.set(c.get() + (m * k * n) as u64));
    let (a_rs, a_cs) = a.strides();
    let (b_rs, b_cs) = b.strides();
    let threads = MATMUL_THREADS.with(|c| c.get()).unwrap_or_else(candle_core::utils::get_num_threads);
    let parallelism = if threads > 1 { ::gemm::Parallelism::Rayon(threads) } else { ::gemm::Parallelism::None };
    // SAFETY: the destination holds (m − 1)·dst_row_stride + n values (checked), written with
    // strides (dst_row_stride, 1);
    // `a` reads only indices i·a_rs + p·a_cs < rows·cols ≤ data.len() for i < m, p < k (the
    // logical shape is the stored one, possibly transposed), and likewise `b`. The slices do not
    // overlap: dst is borrowed mutably while a and b are shared borrows.
    unsafe {
        ::gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_row_stride as isize,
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
