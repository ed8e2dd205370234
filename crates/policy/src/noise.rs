//! Host-side randomness for networks: every Gaussian sample and uniform draw the learner and the
//! policy use comes from one seeded [`ChaCha8Rng`] and is uploaded as a tensor. candle's own CPU
//! RNG can be neither seeded per stream nor saved, so it is never used; this one can be restored
//! exactly from a [`NoiseState`].

use candle_core::{DType, Device, Result, Shape, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A seeded noise stream that hands out tensors.
#[derive(Debug, Clone)]
pub struct Noise {
    rng: ChaCha8Rng,
}

/// Everything needed to continue a [`Noise`] stream exactly where it was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NoiseState {
    /// The ChaCha seed.
    pub seed: [u8; 32],
    /// The ChaCha stream number.
    pub stream: u64,
    /// Position in the stream, in 32-bit words.
    pub word_pos: u128,
}

impl Noise {
    /// A stream seeded from a `u64` (ChaCha8's `seed_from_u64`).
    pub fn from_seed(seed: u64) -> Self {
        Self { rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// The stream continued from a saved state.
    pub fn from_state(state: &NoiseState) -> Self {
        let mut rng = ChaCha8Rng::from_seed(state.seed);
        rng.set_stream(state.stream);
        rng.set_word_pos(state.word_pos);
        Self { rng }
    }

    /// The current state (save it to resume bit for bit).
    pub fn state(&self) -> NoiseState {
        NoiseState { seed: self.rng.get_seed(), stream: self.rng.get_stream(), word_pos: self.rng.get_word_pos() }
    }

    /// The underlying RNG, for other host-side draws (batch indices, initialisation).
    pub fn rng(&mut self) -> &mut ChaCha8Rng {
        &mut self.rng
    }

    /// Standard-normal samples of `shape`, row-major.
    pub fn normal(&mut self, shape: impl Into<Shape>, dtype: DType, device: &Device) -> Result<Tensor> {
        let shape = shape.into();
        let n = shape.elem_count();
        match dtype {
            DType::F64 => Tensor::from_vec((0..n).map(|_| self.rng.sample::<f64, _>(StandardNormal)).collect::<Vec<_>>(), shape, device),
            _ => Tensor::from_vec((0..n).map(|_| self.rng.sample::<f32, _>(StandardNormal)).collect::<Vec<_>>(), shape, device)?
                .to_dtype(dtype),
        }
    }

    /// Samples uniform in [0, 1) of `shape`, row-major.
    pub fn uniform(&mut self, shape: impl Into<Shape>, dtype: DType, device: &Device) -> Result<Tensor> {
        let shape = shape.into();
        let n = shape.elem_count();
        match dtype {
            DType::F64 => Tensor::from_vec((0..n).map(|_| self.rng.random::<f64>()).collect::<Vec<_>>(), shape, device),
            _ => Tensor::from_vec((0..n).map(|_| self.rng.random::<f32>()).collect::<Vec<_>>(), shape, device)?.to_dtype(dtype),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restored_stream_continues_identically() -> Result<()> {
        let dev = Device::Cpu;
        let mut a = Noise::from_seed(7);
        let _ = a.normal((3, 5), DType::F32, &dev)?;
        let saved = a.state();
        let x = a.normal((4, 4), DType::F32, &dev)?.to_vec2::<f32>()?;
        let u = a.uniform(9, DType::F64, &dev)?.to_vec1::<f64>()?;
        let mut b = Noise::from_state(&saved);
        assert_eq!(b.normal((4, 4), DType::F32, &dev)?.to_vec2::<f32>()?, x);
        assert_eq!(b.uniform(9, DType::F64, &dev)?.to_vec1::<f64>()?, u);
        assert!(u.iter().all(|v| (0.0..1.0).contains(v)));
        Ok(())
    }
}
