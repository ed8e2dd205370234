//! The f32 update against a reference written before the policy and Q heads of a layer became
//! one batched operation: three LfGP updates from a fixed seed and fixed batches, every
//! checkpoint tensor (weights, targets, optimizer moments, temperatures, discriminator) and every
//! metric of every update within 1e-5 of the reference, relative to the tensor's largest value
//! (a metric: to its own size). The batched heads sum the heads' input gradients in another order
//! than the looped heads did, so the values are not bit for bit the same.
//!
//! `LFGP_WRITE_REFERENCE_FILES=1` rewrites the reference from the code as it is (only do that
//! when a change of the numbers is intended).

use candle_core::{DType, Device, Tensor};
use lfgp_learner::{Learner, LearnerConfig, NetworkSizes};
use lfgp_policy::MultitaskActorCritic;
use std::collections::HashMap;
use std::path::PathBuf;

const SIZES: NetworkSizes = NetworkSizes { obs_dim: 10, action_dim: 4, hidden: 16, disc_hidden: 12, tasks: 6, shared_trunk: true };
const ROWS: usize = 20;
const UPDATES: u64 = 3;

fn reference_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/lfgp_f32_updates.safetensors")
}

/// The checkpoint tensors after the updates, plus `metrics/<k>` for update k (f64).
fn outcome(threads: usize) -> HashMap<String, Tensor> {
    let mut learner = Learner::<MultitaskActorCritic>::new(SIZES, LearnerConfig::default(), 21, DType::F32, &Device::Cpu).unwrap();
    learner.set_threads(threads);
    let mut out = HashMap::new();
    for k in 0..UPDATES {
        let (s, d) = crate::batches::batches(900 + k, SIZES, SIZES.tasks, ROWS, 3, DType::F32);
        let m = learner.update(&s, &d).unwrap();
        out.insert(format!("metrics/{k}"), Tensor::new(&crate::batches::metrics(&m)[..], &Device::Cpu).unwrap());
    }
    out.extend(learner.checkpoint_tensors().into_iter().map(|(n, t)| (n, t.contiguous().unwrap())));
    out
}

fn values(t: &Tensor) -> Vec<f64> {
    t.flatten_all().unwrap().to_dtype(DType::F64).unwrap().to_vec1().unwrap()
}

#[test]
fn f32_updates_match_the_looped_heads_reference() {
    let now = outcome(1);
    if std::env::var_os("LFGP_WRITE_REFERENCE_FILES").is_some() {
        candle_core::safetensors::save(&now, reference_file()).unwrap();
    }
    let reference = candle_core::safetensors::load(reference_file(), &Device::Cpu).unwrap();
    let mut names: Vec<&String> = reference.keys().collect();
    names.sort();
    assert_eq!(names.len(), now.len(), "the same tensors: {:?}", {
        now.keys().filter(|k| !reference.contains_key(*k)).collect::<Vec<_>>()
    });
    for name in names {
        let want = values(&reference[name]);
        let got = values(now.get(name).unwrap_or_else(|| panic!("no tensor {name} now")));
        assert_eq!(want.len(), got.len(), "{name}");
        let scale = want.iter().fold(0f64, |m, v| m.max(v.abs()));
        for (i, (w, g)) in want.iter().zip(&got).enumerate() {
            let tolerance = if name.starts_with("metrics/") { 1e-5 * w.abs().max(1e-6) } else { 1e-5 * scale };
            assert!((w - g).abs() <= tolerance, "{name}[{i}]: {g} now, {w} in the reference");
        }
    }
}
