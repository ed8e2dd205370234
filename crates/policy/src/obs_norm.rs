//! Observation normalisation: a fixed per-dimension shift and scale, fitted once on the expert
//! data, applied before every network (actor, critics, discriminator).
//!
//! Why: the observation is in SI units. The quantities a reaching policy must act on (block
//! minus tool, 1–10 cm) enter as 0.01–0.1, while force–torque readings enter as tens, so a
//! network with PyTorch's default initialisation sees almost nothing of the positions, and its
//! weights must grow a hundredfold before the policy can steer to within a centimetre. The
//! reference does not normalise (its runs are 2 M steps long); the quick start's short runs do.
//!
//! The statistics are fitted once and never updated, so rewards and targets stay stationary,
//! a resumed run is bit for bit the same, and the acting policy needs nothing but the two
//! vectors, which travel in its checkpoint as `obs_norm.shift` and `obs_norm.scale`. Without
//! them a checkpoint acts on raw observations, as before.

use anyhow::{Result, bail};
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;

/// Floats of a state the normaliser covers: the observation (the absorbing flag after it is left
/// alone).
pub const NORM_DIM: usize = lfgp_core::OBS_DIM;
/// Tensor name of the shift (the expert mean).
pub const SHIFT_TENSOR: &str = "obs_norm.shift";
/// Tensor name of the scale (1 / standard deviation).
pub const SCALE_TENSOR: &str = "obs_norm.scale";
/// Least standard deviation a dimension is divided by: a dimension that barely moves in the
/// demonstrations (the other block's position in a reach demonstration, say) is scaled at most
/// 50×, so the agent moving it does not produce huge inputs.
pub const MIN_OBS_STD: f32 = 0.02;
/// Normalised values are clipped to ±10, as common practice (e.g. SB3's `VecNormalize`) does.
pub const CLIP: f32 = 10.0;

/// A fixed per-dimension affine map of the first [`NORM_DIM`] floats of a row.
#[derive(Clone, Debug, PartialEq)]
pub struct ObsNormalizer {
    shift: Vec<f32>,
    scale: Vec<f32>,
}

impl ObsNormalizer {
    /// Fits the mean and standard deviation of `rows` (each at least [`NORM_DIM`] floats; later
    /// floats are ignored), in f64.
    pub fn fit<'a>(rows: impl IntoIterator<Item = &'a [f32]>) -> Result<ObsNormalizer> {
        let mut n = 0u64;
        let mut sum = vec![0f64; NORM_DIM];
        let mut sum_sq = vec![0f64; NORM_DIM];
        for row in rows {
            if row.len() < NORM_DIM {
                bail!("a row of {} floats has no {NORM_DIM}-D state", row.len());
            }
            n += 1;
            for (i, &x) in row[..NORM_DIM].iter().enumerate() {
                sum[i] += x as f64;
                sum_sq[i] += (x as f64) * (x as f64);
            }
        }
        if n == 0 {
            bail!("no rows to fit the observation normaliser on");
        }
        let mean: Vec<f64> = sum.iter().map(|s| s / n as f64).collect();
        let scale =
            sum_sq.iter().zip(&mean).map(|(sq, m)| 1.0 / ((sq / n as f64 - m * m).max(0.0).sqrt() as f32).max(MIN_OBS_STD)).collect();
        Ok(ObsNormalizer { shift: mean.into_iter().map(|m| m as f32).collect(), scale })
    }

    /// The identity map.
    pub fn identity() -> ObsNormalizer {
        ObsNormalizer { shift: vec![0.0; NORM_DIM], scale: vec![1.0; NORM_DIM] }
    }

    /// Normalises the first [`NORM_DIM`] floats of `row` in place.
    pub fn apply(&self, row: &mut [f32]) {
        for ((x, s), k) in row.iter_mut().zip(&self.shift).zip(&self.scale) {
            *x = ((*x - s) * k).clamp(-CLIP, CLIP);
        }
    }

    /// Normalises every row of row-major `rows` of `width` floats.
    pub fn apply_rows(&self, rows: &mut [f32], width: usize) {
        for row in rows.chunks_exact_mut(width) {
            self.apply(row);
        }
    }

    /// The two tensors a checkpoint carries.
    pub fn tensors(&self) -> Result<Vec<(String, Tensor)>> {
        Ok(vec![
            (SHIFT_TENSOR.to_string(), Tensor::from_slice(&self.shift, NORM_DIM, &Device::Cpu)?),
            (SCALE_TENSOR.to_string(), Tensor::from_slice(&self.scale, NORM_DIM, &Device::Cpu)?),
        ])
    }

    /// The normaliser in `tensors` (plain or `net/`-prefixed names), if they hold one.
    pub fn from_tensors(tensors: &HashMap<String, Tensor>) -> Result<Option<ObsNormalizer>> {
        let find = |name: &str| tensors.get(name).or_else(|| tensors.get(&format!("net/{name}")));
        let vector = |t: &Tensor, name: &str| -> Result<Vec<f32>> {
            let v = t.to_device(&Device::Cpu)?.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
            if v.len() != NORM_DIM || v.iter().any(|x| !x.is_finite()) {
                bail!("{name} must hold {NORM_DIM} finite floats, not {} values", v.len());
            }
            Ok(v)
        };
        match (find(SHIFT_TENSOR), find(SCALE_TENSOR)) {
            (None, None) => Ok(None),
            (Some(shift), Some(scale)) => {
                Ok(Some(ObsNormalizer { shift: vector(shift, SHIFT_TENSOR)?, scale: vector(scale, SCALE_TENSOR)? }))
            }
            _ => bail!("the weights hold only one of {SHIFT_TENSOR} and {SCALE_TENSOR}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows() -> Vec<Vec<f32>> {
        (0..4)
            .map(|k| {
                (0..NORM_DIM + 1)
                    .map(|i| {
                        if i == 0 {
                            k as f32
                        } else if i == 1 {
                            5.0
                        } else {
                            (i * k) as f32 * 0.1
                        }
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn fitted_rows_have_zero_mean_and_unit_spread_and_the_flag_is_left_alone() {
        let rows = rows();
        let norm = ObsNormalizer::fit(rows.iter().map(|r| r.as_slice())).unwrap();
        let mut flat: Vec<f32> = rows.concat();
        norm.apply_rows(&mut flat, NORM_DIM + 1);
        let column = |i: usize| flat.chunks_exact(NORM_DIM + 1).map(|r| r[i]).collect::<Vec<_>>();
        // Column 0 is 0, 1, 2, 3: mean 1.5, std sqrt(1.25).
        let c0 = column(0);
        assert!((c0[0] + 1.5 / 1.25f32.sqrt()).abs() < 1e-5, "{c0:?}");
        assert!(c0.iter().sum::<f32>().abs() < 1e-5);
        // A constant column is shifted to 0 and scaled by 1 / MIN_OBS_STD at most.
        assert!(column(1).iter().all(|&x| x == 0.0));
        // The absorbing flag column is untouched.
        assert_eq!(column(NORM_DIM), rows.iter().map(|r| r[NORM_DIM]).collect::<Vec<_>>());
        let mut far = vec![0.0; NORM_DIM];
        far[1] = 1000.0;
        norm.apply(&mut far);
        assert_eq!(far[1], CLIP);
    }

    #[test]
    fn the_tensors_round_trip_and_half_a_normaliser_is_refused() {
        let rows = rows();
        let norm = ObsNormalizer::fit(rows.iter().map(|r| r.as_slice())).unwrap();
        let mut map: HashMap<String, Tensor> = norm.tensors().unwrap().into_iter().collect();
        assert_eq!(ObsNormalizer::from_tensors(&map).unwrap(), Some(norm));
        map.remove(SCALE_TENSOR);
        assert!(ObsNormalizer::from_tensors(&map).is_err());
        map.clear();
        assert_eq!(ObsNormalizer::from_tensors(&map).unwrap(), None);
        assert!(ObsNormalizer::fit(std::iter::empty()).is_err());
        assert_eq!(ObsNormalizer::identity().scale, vec![1.0; NORM_DIM]);
    }
}
