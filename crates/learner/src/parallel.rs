//! Data-parallel updates: a batch cut into contiguous row parts, one per update thread, each
//! part's loss and gradients formed on its own thread, the gradients summed in part order.
//!
//! Every loss of the update (the discriminator's BCE and gradient penalty, the critic's squared
//! errors, the policy and temperature losses) is a mean over rows of terms that each read one
//! row, so a part's loss normalised by the whole batch's rows is its share of the whole, and the
//! parts' gradients add up to the whole batch's. Only the order of the floating-point sums
//! changes with the number of parts: an update is deterministic for a given seed and thread
//! count, and with one thread it runs the undivided batch exactly as before.
//!
//! Each part runs with one gemm thread ([`lfgp_policy::with_matmul_threads`]): the parallelism
//! is across parts, not inside each product, where the small matrices of these networks keep a
//! second core mostly waiting.

use crate::error::{LearnerError, Result};
use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

/// The environment a process running updates on `threads` threads sets before candle starts
/// (candle sizes its pools from it on first use): rayon, which the products use outside the row
/// parts, gets `threads`; candle's own pool for large elementwise ops gets 1. That pool serves
/// one caller at a time behind a lock and keeps a worker spinning between calls, so with the
/// row parts on every core it made the parts wait for each other and took a core from them (the
/// SAC half of a paper-size update gained nothing from a second thread until it was off). Its
/// elementwise results do not depend on it.
pub fn thread_environment(threads: usize) -> [(&'static str, String); 2] {
    [("RAYON_NUM_THREADS", threads.max(1).to_string()), ("CANDLE_NUM_THREADS", "1".to_string())]
}

/// `(start, len)` of `parts` contiguous row ranges covering `0..rows`, sizes differing by at most
/// one (the first ones longer); fewer parts when there are fewer rows than parts.
pub fn row_parts(rows: usize, parts: usize) -> Vec<(usize, usize)> {
    let parts = parts.clamp(1, rows.max(1));
    let (base, extra) = (rows / parts, rows % parts);
    let mut start = 0;
    (0..parts)
        .map(|i| {
            let len = base + usize::from(i < extra);
            let range = (start, len);
            start += len;
            range
        })
        .collect()
}

/// `f(i)` for every part `i < parts`, in part order: part 0 on the calling thread, the others
/// on scoped threads started for the call, every part with one gemm thread. One part runs on
/// the calling thread alone, with its gemm thread count untouched.
pub fn run_parts<R: Send>(parts: usize, f: impl Fn(usize) -> Result<R> + Sync) -> Result<Vec<R>> {
    if parts <= 1 {
        return Ok(vec![f(0)?]);
    }
    let one = |i: usize| lfgp_policy::with_matmul_threads(1, || f(i));
    std::thread::scope(|s| {
        let others: Vec<_> = (1..parts).map(|i| s.spawn(move || one(i))).collect();
        let mut out = vec![one(0)];
        for h in others {
            out.push(h.join().unwrap_or_else(|_| Err(LearnerError::Batch("an update thread panicked".into()))));
        }
        out.into_iter().collect()
    })
}

/// Rows `start..start + len` of `t` (dimension `dim`), or `t` itself when that is all of it.
pub fn rows_of(t: &Tensor, dim: usize, (start, len): (usize, usize)) -> Result<Tensor> {
    if start == 0 && len == t.dim(dim)? {
        return Ok(t.clone());
    }
    Ok(t.narrow(dim, start, len)?)
}

/// The sum of `terms` in their order, or `None` when there are none.
pub fn sum_in_order<'a>(terms: impl IntoIterator<Item = &'a Tensor>) -> Result<Option<Tensor>> {
    let mut sum: Option<Tensor> = None;
    for t in terms {
        sum = Some(match sum {
            None => t.clone(),
            Some(acc) => (acc + t)?,
        });
    }
    Ok(sum)
}

/// The gradient of each variable summed over the parts' stores, in part order; variables no
/// part reached are left out (an optimizer skips them).
pub fn summed_grads(vars: &[(String, Var)], stores: &[GradStore]) -> Result<Vec<(String, Tensor)>> {
    let mut out = Vec::with_capacity(vars.len());
    for (name, var) in vars {
        if let Some(g) = sum_in_order(stores.iter().filter_map(|s| s.get(var.as_tensor())))? {
            out.push((name.clone(), g));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_parts_cover_the_rows_in_order() {
        assert_eq!(row_parts(10, 1), vec![(0, 10)]);
        assert_eq!(row_parts(10, 3), vec![(0, 4), (4, 3), (7, 3)]);
        assert_eq!(row_parts(2, 4), vec![(0, 1), (1, 1)]);
        assert_eq!(row_parts(0, 2), vec![(0, 0)]);
        for (rows, parts) in [(256, 2), (255, 2), (64, 3), (7, 7)] {
            let p = row_parts(rows, parts);
            assert_eq!(p.iter().map(|r| r.1).sum::<usize>(), rows);
            assert!(p.windows(2).all(|w| w[0].0 + w[0].1 == w[1].0 && w[0].1 >= w[1].1 && w[0].1 - w[1].1 <= 1));
        }
    }

    #[test]
    fn parts_run_on_their_own_threads_and_errors_come_back() {
        let main = std::thread::current().id();
        let ids = run_parts(3, |_| Ok(std::thread::current().id())).unwrap();
        assert_eq!(ids[0], main);
        assert!(ids[1] != main && ids[2] != main && ids[1] != ids[2]);
        let err = run_parts(2, |i| if i == 1 { Err(LearnerError::Batch("part one".into())) } else { Ok(i) });
        assert!(err.unwrap_err().to_string().contains("part one"));
    }
}
