//! The learned scheduler's reward on the acting side: the main task's discriminator logit,
//! computed on the host from the weights a checkpoint carries.

use crate::actor::HostLayer;
use crate::layers::Linear;
use crate::obs_norm::ObsNormalizer;
use anyhow::{Context as _, Result, bail};
use candle_core::{DType, Device};
use lfgp_core::{ACTION_DIM, OBS_DIM as STATE_DIM};

/// The main task's reward, the raw logit of the multitask discriminator (a tanh MLP over the
/// observation, the absorbing flag and the action), computed on the host like the actor. The
/// learner ships the discriminator inside `PolicyCheckpoint.data` (tensors `disc/disc.<i>.*`)
/// when the scheduler is `learned`, whose Q-table needs these rewards at each episode end.
#[derive(Debug, Clone)]
pub struct MainTaskReward {
    layers: Vec<HostLayer>,
    main: usize,
    normalizer: Option<ObsNormalizer>,
}

impl MainTaskReward {
    /// The discriminator in `bytes` (safetensors), if it holds one; `main` is the main task's
    /// logit index.
    pub fn from_safetensors(bytes: &[u8], main: usize) -> Result<Option<MainTaskReward>> {
        let tensors = candle_core::safetensors::load_buffer(bytes, &Device::Cpu).context("not a safetensors buffer")?;
        let mut layers = Vec::new();
        while let (Some(w), Some(b)) =
            (tensors.get(&format!("disc/disc.{}.weight", layers.len())), tensors.get(&format!("disc/disc.{}.bias", layers.len())))
        {
            layers.push(HostLayer::new(&Linear::from_tensors(&w.to_dtype(DType::F32)?, &b.to_dtype(DType::F32)?)?)?);
        }
        if layers.is_empty() {
            return Ok(None);
        }
        let inputs = layers[0].inputs;
        if inputs != STATE_DIM + 1 + ACTION_DIM {
            bail!("the discriminator reads {inputs} inputs, not observation + flag + action ({})", STATE_DIM + 1 + ACTION_DIM);
        }
        let outputs = layers.last().map(|l| l.bias.len()).unwrap_or(0);
        if main >= outputs {
            bail!("the discriminator has {outputs} logits; the main task is logit {main}");
        }
        Ok(Some(MainTaskReward { layers, main, normalizer: ObsNormalizer::from_tensors(&tensors)? }))
    }

    /// The main task's logit for (s, a).
    pub fn reward(&self, state: &[f32; STATE_DIM], action: &[f32; ACTION_DIM]) -> f32 {
        let mut x: Vec<f32> = state.iter().copied().chain(std::iter::once(0.0)).chain(action.iter().copied()).collect();
        if let Some(norm) = &self.normalizer {
            norm.apply(&mut x);
        }
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(&x, false);
            if i < last {
                x.iter_mut().for_each(|v| *v = v.tanh());
            }
        }
        x[self.main]
    }
}
