//! Learner checkpoints: a directory with `tensors.safetensors` (every network, the target critic,
//! the discriminator, log α and every optimizer's m and v) and `state.json` (method, sizes,
//! hyperparameters, dtype, optimizer step counts, counters, the noise RNG state and the
//! scheduler's opaque state). Loading into a learner built from the same `state.json` and
//! continuing gives, on the CPU, bit-for-bit the same numbers as never stopping.
//!
//! Tensor names: `net/<name>` (e.g. `net/trunk.0.weight`, `net/q1.3.1.bias`), `target/<name>`,
//! `disc/<name>`, `log_alpha`, `opt/<group>/m/<name>` and `opt/<group>/v/<name>` for the groups
//! `policy`, `critic`, `alpha`, `disc`. Stacked heads are stored one tensor per head under these
//! names (`net/q1.3.1.bias`, `opt/critic/m/q1.3.1.bias`), and stacked again when loaded.

use crate::error::{LearnerError, Result};
use crate::learner::{Counters, Learner, LearnerConfig, LearnerNetworks, NetworkSizes};
use crate::optimizer::Adam;
use candle_core::{DType, Device, Tensor};
use lfgp_policy::{Noise, NoiseState};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// The tensor file inside a checkpoint directory.
pub const TENSORS_FILE: &str = "tensors.safetensors";
/// The state file inside a checkpoint directory.
pub const STATE_FILE: &str = "state.json";
const FORMAT: &str = "lfgp-learner-checkpoint/1";

/// The JSON half of a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointState {
    /// Format tag, `lfgp-learner-checkpoint/1`.
    pub format: String,
    /// `lfgp` or `dac`.
    pub method: String,
    /// Network sizes.
    pub sizes: NetworkSizes,
    /// Hyperparameters.
    pub config: LearnerConfig,
    /// `f32` or `f64`.
    pub dtype: String,
    /// Step count of each optimizer (`policy`, `critic`, `alpha`, `disc`).
    pub optimizer_steps: HashMap<String, u64>,
    /// Counters.
    pub counters: Counters,
    /// ChaCha8 seed as hex.
    pub rng_seed: String,
    /// ChaCha8 stream.
    pub rng_stream: u64,
    /// ChaCha8 word position (decimal string: it is a u128).
    pub rng_word_pos: String,
    /// The scheduler's opaque state.
    pub scheduler_state: Vec<u8>,
}

fn dtype_name(d: DType) -> &'static str {
    match d {
        DType::F64 => "f64",
        _ => "f32",
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> LearnerError + '_ {
    move |source| LearnerError::Io { path: path.to_path_buf(), source }
}

impl<M: LearnerNetworks> Learner<M> {
    fn named_optimizers(&self) -> Vec<(&'static str, &Adam)> {
        let mut v: Vec<(&'static str, &Adam)> = self.sac.optimizers().into_iter().collect();
        v.push(("disc", &self.disc_opt));
        v
    }

    /// Every tensor a checkpoint holds, by checkpoint name (one tensor per head: views of the
    /// stacked heads, no copies).
    pub fn checkpoint_tensors(&self) -> Vec<(String, Tensor)> {
        lfgp_policy::split_heads(self.stacked_checkpoint_tensors()).expect("stacked heads have a head dimension")
    }

    /// [`Learner::checkpoint_tensors`] before the stacked heads are split (names with `*`).
    fn stacked_checkpoint_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (name, var) in self.model.critic_vars().into_iter().chain(self.model.policy_vars()) {
            out.push((format!("net/{name}"), var.as_tensor().clone()));
        }
        out.extend(self.model.target_tensors().into_iter().map(|(n, t)| (format!("target/{n}"), t)));
        out.extend(self.disc.vars().into_iter().map(|(n, v)| (format!("disc/{n}"), v.as_tensor().clone())));
        out.push(("log_alpha".into(), self.sac.log_alpha().as_tensor().clone()));
        for (group, opt) in self.named_optimizers() {
            out.extend(opt.state_tensors().into_iter().map(|(n, t)| (format!("opt/{group}/{n}"), t)));
        }
        out
    }

    /// The JSON half of a checkpoint of the current state.
    pub fn checkpoint_state(&self) -> CheckpointState {
        let NoiseState { seed, stream, word_pos } = self.noise.state();
        CheckpointState {
            format: FORMAT.into(),
            method: M::METHOD.into(),
            sizes: self.sizes,
            config: self.config,
            dtype: dtype_name(self.dtype).into(),
            optimizer_steps: self.named_optimizers().into_iter().map(|(g, o)| (g.to_string(), o.steps())).collect(),
            counters: self.counters,
            rng_seed: seed.iter().map(|b| format!("{b:02x}")).collect(),
            rng_stream: stream,
            rng_word_pos: word_pos.to_string(),
            scheduler_state: self.scheduler_state.clone(),
        }
    }

    /// Writes a checkpoint directory (created if missing; the two files are replaced through
    /// temporary names so a crash never leaves a half-written file under the final name).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let tensors: HashMap<String, Tensor> = self.checkpoint_tensors().into_iter().collect();
        let tmp = dir.join(format!("{TENSORS_FILE}.tmp"));
        candle_core::safetensors::save(&tensors, &tmp)?;
        std::fs::rename(&tmp, dir.join(TENSORS_FILE)).map_err(io(&tmp))?;
        let json = serde_json::to_vec_pretty(&self.checkpoint_state()).map_err(|e| LearnerError::Checkpoint(e.to_string()))?;
        let tmp = dir.join(format!("{STATE_FILE}.tmp"));
        std::fs::write(&tmp, json).map_err(io(&tmp))?;
        std::fs::rename(&tmp, dir.join(STATE_FILE)).map_err(io(&tmp))?;
        Ok(())
    }

    /// Reads `state.json` of a checkpoint directory.
    pub fn read_state(dir: &Path) -> Result<CheckpointState> {
        let path = dir.join(STATE_FILE);
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        let state: CheckpointState =
            serde_json::from_slice(&bytes).map_err(|e| LearnerError::Checkpoint(format!("{}: {e}", path.display())))?;
        if state.format != FORMAT {
            return Err(LearnerError::Checkpoint(format!("{}: format {:?}, expected {FORMAT:?}", path.display(), state.format)));
        }
        if state.method != M::METHOD {
            return Err(LearnerError::Checkpoint(format!("{}: a {} checkpoint, not {}", path.display(), state.method, M::METHOD)));
        }
        Ok(state)
    }

    /// Builds a learner from a checkpoint directory on `device` and restores it.
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        let state = Self::read_state(dir)?;
        let dtype = match state.dtype.as_str() {
            "f32" => DType::F32,
            "f64" => DType::F64,
            other => return Err(LearnerError::Checkpoint(format!("unknown dtype {other:?}"))),
        };
        let mut learner = Self::new(state.sizes, state.config, 0, dtype, device)?;
        learner.restore(dir)?;
        Ok(learner)
    }

    /// Overwrites this learner's state with a checkpoint made by a learner of the same sizes
    /// (this learner keeps its own hyperparameters).
    pub fn restore(&mut self, dir: &Path) -> Result<()> {
        let state = Self::read_state(dir)?;
        if state.sizes != self.sizes {
            return Err(LearnerError::Checkpoint(format!("checkpoint sizes {:?} differ from the learner's {:?}", state.sizes, self.sizes)));
        }
        let path = dir.join(TENSORS_FILE);
        if !path.exists() {
            return Err(LearnerError::Checkpoint(format!("{} is missing", path.display())));
        }
        let mut tensors = candle_core::safetensors::load(&path, &self.device)?;
        // The stacked heads from their per-head tensors, under the stacked names.
        for (name, t) in self.stacked_checkpoint_tensors() {
            if name.contains(lfgp_policy::HEAD_INDEX) {
                let stacked = lfgp_policy::gather_heads(&tensors, &name, t.dim(0)?)
                    .map_err(|e| LearnerError::Checkpoint(format!("{}: {e}", path.display())))?;
                tensors.insert(name, stacked);
            }
        }
        let get = |name: &str| -> Result<&Tensor> {
            tensors.get(name).ok_or_else(|| LearnerError::Checkpoint(format!("{} has no tensor {name}", path.display())))
        };
        let put = |dst: &Tensor, name: &str| -> Result<()> {
            let src = get(name)?;
            if src.dims() != dst.dims() {
                return Err(LearnerError::Checkpoint(format!(
                    "tensor {name} has shape {:?}, the network has {:?}",
                    src.dims(),
                    dst.dims()
                )));
            }
            crate::optimizer::hard_update(&[(src.to_dtype(dst.dtype())?, dst.clone())])
        };
        for (name, var) in self.model.critic_vars().into_iter().chain(self.model.policy_vars()) {
            put(var.as_tensor(), &format!("net/{name}"))?;
        }
        for (name, t) in self.model.target_tensors() {
            put(&t, &format!("target/{name}"))?;
        }
        for (name, var) in self.disc.vars() {
            put(var.as_tensor(), &format!("disc/{name}"))?;
        }
        put(self.sac.log_alpha().as_tensor(), "log_alpha")?;
        let steps = |g: &str| -> Result<u64> {
            state.optimizer_steps.get(g).copied().ok_or_else(|| LearnerError::Checkpoint(format!("no step count for optimizer {g}")))
        };
        for (group, opt) in self.sac.optimizers_mut() {
            opt.load_state(&tensors, &format!("opt/{group}/"), steps(group)?)?;
        }
        self.disc_opt.load_state(&tensors, "opt/disc/", steps("disc")?)?;
        let seed_bytes: Vec<u8> = (0..state.rng_seed.len() / 2)
            .map(|i| u8::from_str_radix(&state.rng_seed[2 * i..2 * i + 2], 16))
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| LearnerError::Checkpoint(format!("bad rng_seed: {e}")))?;
        let seed: [u8; 32] = seed_bytes.try_into().map_err(|_| LearnerError::Checkpoint("rng_seed must be 32 bytes".into()))?;
        let word_pos: u128 = state.rng_word_pos.parse().map_err(|e| LearnerError::Checkpoint(format!("bad rng_word_pos: {e}")))?;
        self.noise = Noise::from_state(&NoiseState { seed, stream: state.rng_stream, word_pos });
        self.counters = state.counters;
        self.scheduler_state = state.scheduler_state;
        Ok(())
    }
}
