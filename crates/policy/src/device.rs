//! The one place the compute device is chosen (CPU unless asked otherwise).

use candle_core::{Device, Result};

/// The device for `cuda_ordinal`: `None` is the CPU; `Some(i)` is CUDA device `i`, which needs the
/// crate built with the `cuda` feature (otherwise candle answers "not compiled with CUDA support").
pub fn select_device(cuda_ordinal: Option<usize>) -> Result<Device> {
    match cuda_ordinal {
        None => Ok(Device::Cpu),
        Some(i) => Device::new_cuda(i),
    }
}
