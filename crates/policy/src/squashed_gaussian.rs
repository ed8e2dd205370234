//! The tanh-squashed diagonal Gaussian every LfGP and DAC policy head outputs.
//!
//! A head emits `2·A` numbers per row: the mean and the raw standard deviation of a Gaussian over
//! the pre-squash action `u`; `std = softplus(raw) + 1e-7` and the action is `tanh u`. The
//! log-density of the action uses PyTorch's `TanhTransform` correction
//! `log|d tanh u / du| = 2 (log 2 − u − softplus(−2u))`, summed over action dimensions.

use candle_core::{D, Result, Tensor};

/// Added to `softplus(raw)` so the standard deviation never reaches zero (reference value).
pub const MIN_STD: f64 = 1e-7;

/// `ln √(2π)`, the Gaussian log-density's constant per dimension.
pub const HALF_LOG_TWO_PI: f64 = 0.918_938_533_204_672_7;

/// `log(1 + eˣ)`, computed without overflow as `max(x, 0) + log(1 + e^{−|x|})`.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

/// One batch of squashed Gaussians: `mean` and `std` are `(n, A)`, or `(T, n, A)` for the
/// policies of all T tasks at once (every operation is elementwise over the leading
/// dimensions and reduces over the last).
#[derive(Debug, Clone)]
pub struct SquashedGaussian {
    /// Mean of the pre-squash Gaussian, `(…, A)`.
    pub mean: Tensor,
    /// Standard deviation of the pre-squash Gaussian, `(…, A)`, always > 0.
    pub std: Tensor,
}

/// An action sampled with the reparameterisation trick and its log-density.
#[derive(Debug, Clone)]
pub struct SquashedSample {
    /// `tanh(mean + std·ε)`, `(…, A)`, inside (−1, 1).
    pub action: Tensor,
    /// `log π(action)`, `(…)`, summed over action dimensions.
    pub log_prob: Tensor,
}

impl SquashedGaussian {
    /// Splits a head's `(…, 2A)` output into mean (first `A` columns) and std (softplus of the
    /// last `A`, plus [`MIN_STD`]).
    pub fn from_head_output(out: &Tensor) -> Result<Self> {
        let last = out
            .rank()
            .checked_sub(1)
            .ok_or_else(|| candle_core::Error::Msg("a squashed-Gaussian head output needs a column dimension".into()))?;
        let width = out.dim(last)?;
        if width % 2 != 0 {
            candle_core::bail!("a squashed-Gaussian head needs an even output width, got {width}");
        }
        let a = width / 2;
        let mean = out.narrow(last, 0, a)?;
        let std = (softplus(&out.narrow(last, a, a)?)? + MIN_STD)?;
        Ok(Self { mean, std })
    }

    /// The deterministic action used in evaluation: `tanh(mean)`.
    pub fn deterministic(&self) -> Result<Tensor> {
        self.mean.tanh()
    }

    /// A reparameterised sample from standard-normal noise `eps` (the shape of `mean`): gradients flow to
    /// `mean` and `std` through the action and the log-density.
    pub fn rsample(&self, eps: &Tensor) -> Result<SquashedSample> {
        let u = (&self.mean + (&self.std * eps)?)?;
        // log N(u; mean, std) with (u − mean)/std = ε exactly.
        let gaussian = ((eps.sqr()? * -0.5)? - self.std.log()?)?;
        let log_det = ((u.neg()? - softplus(&(&u * -2.0)?)?)? + std::f64::consts::LN_2)?;
        let per_dim = ((gaussian - (log_det * 2.0)?)? - HALF_LOG_TWO_PI)?;
        Ok(SquashedSample { action: u.tanh()?, log_prob: per_dim.sum(D::Minus1)? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn log_prob_matches_closed_form() -> Result<()> {
        let dev = Device::Cpu;
        // One row, A = 2: mean (0.3, −1.2), raw std (0.5, −2.0), ε (0.7, −0.4).
        let out = Tensor::new(&[[0.3f64, -1.2, 0.5, -2.0]], &dev)?;
        let eps = Tensor::new(&[[0.7f64, -0.4]], &dev)?;
        let d = SquashedGaussian::from_head_output(&out)?;
        let s = d.rsample(&eps)?;
        let mut expected = 0.0;
        let mut actions = Vec::new();
        for (m, raw, e) in [(0.3f64, 0.5f64, 0.7f64), (-1.2, -2.0, -0.4)] {
            let std = (1.0 + raw.exp()).ln() + 1e-7;
            let u = m + std * e;
            let gauss = -0.5 * e * e - std.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
            expected += gauss - (1.0 - u.tanh().powi(2)).ln();
            actions.push(u.tanh());
        }
        let lp = s.log_prob.to_vec1::<f64>()?[0];
        assert!((lp - expected).abs() < 1e-12, "{lp} vs {expected}");
        let a = s.action.to_vec2::<f64>()?;
        assert!((a[0][0] - actions[0]).abs() < 1e-15 && (a[0][1] - actions[1]).abs() < 1e-15);
        let det = d.deterministic()?.to_vec2::<f64>()?;
        assert!((det[0][0] - 0.3f64.tanh()).abs() < 1e-15);
        Ok(())
    }

    #[test]
    fn softplus_is_stable_for_large_inputs() -> Result<()> {
        let x = Tensor::new(&[-800.0f64, 0.0, 800.0], &Device::Cpu)?;
        let y = softplus(&x)?.to_vec1::<f64>()?;
        assert_eq!(y[0], 0.0);
        assert!((y[1] - 2f64.ln()).abs() < 1e-15);
        assert_eq!(y[2], 800.0);
        Ok(())
    }

    #[test]
    fn odd_head_width_is_an_error() {
        let out = Tensor::zeros((2, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(SquashedGaussian::from_head_output(&out).is_err());
    }
}
