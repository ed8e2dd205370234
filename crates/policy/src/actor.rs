//! The acting half of an actor-critic, [`PolicyActor`]: what a policy node, the learner's
//! evaluation and an in-process actor run to turn an observation into an action.
//!
//! Actor weight files ([`PolicyActor::to_safetensors`]) are safetensors holding the trunk and
//! the policy heads under the names of the multitask network (`trunk.0.weight`,
//! `policy.3.1.bias`, ...); the learner's checkpoint names (`net/trunk.0.weight`, ...) are read
//! too, so a learner's `tensors.safetensors` loads directly. Critic tensors are ignored.
//! The multitask network without a shared trunk (heads `policy.<task>.<layer>` reading the
//! observation, no `trunk.*`) loads as an actor of those heads alone.
//! The single-task DAC policy network (one MLP `policy.0`, `policy.1`, `policy.2`, no trunk)
//! loads as a one-head actor: its last layer is the head, the layers before it the trunk. The
//! node serves such an actor (weight file or checkpoint) only with the `fixed` scheduler, the one
//! that always acts for the main task, which is the only task it knows.
//! A policy node serves such an actor only with the `fixed` scheduler, the one that always acts
//! for the main task, which is the only task a single-task actor knows
//! ([`check_single_task_scheduler`]).

use crate::layers::{Activation, Linear, Mlp, Weights};
use crate::obs_norm::ObsNormalizer;
use crate::schedulers::SchedulerKind;
use crate::{ActorCritic as _, ActorCriticConfig, MultitaskActorCritic, Noise};
use anyhow::{Context as _, Result, anyhow, bail};
use candle_core::{DType, Device, Tensor};
use lfgp_core::{ACTION_DIM, OBS_DIM as STATE_DIM};
use rand::SeedableRng as _;
use std::collections::HashMap;
use std::path::Path;

/// How an actor's tensors are named, as found in the weights it was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActorLayout {
    /// The multitask network: trunk `trunk.<layer>`, heads `policy.<task>.<layer>`.
    SharedTrunk,
    /// The multitask network without a trunk: heads `policy.<task>.<layer>` that read the
    /// observation.
    HeadsOnly,
    /// The single-task DAC policy network: one MLP `policy.<layer>`, read as a trunk of every
    /// layer but the last and a one-layer head.
    SingleMlp,
}

/// The acting half of an actor-critic: trunk (ReLU after every layer; none in the
/// [`ActorLayout::HeadsOnly`] layout) and one policy head per task (ReLU between its layers,
/// none after the last, which gives mean and pre-softplus std).
#[derive(Debug, Clone)]
pub struct PolicyActor {
    layout: ActorLayout,
    trunk: Option<Mlp>,
    heads: Vec<Mlp>,
    obs_dim: usize,
    /// Host copies of the same weights: for one observation at a time, plain loops avoid
    /// candle's per-op overhead (about half the policy's time per step in `lfgp bench loop`).
    host_trunk: Vec<HostLayer>,
    host_heads: Vec<Vec<HostLayer>>,
    /// The observation normaliser the networks were trained with, if any.
    normalizer: Option<ObsNormalizer>,
}

/// One layer's weights as host vectors, PyTorch layout (`weight` row-major `(out, in)`).
#[derive(Debug, Clone)]
pub(crate) struct HostLayer {
    weight: Vec<f32>,
    pub(crate) bias: Vec<f32>,
    pub(crate) inputs: usize,
}

impl HostLayer {
    pub(crate) fn new(layer: &Linear) -> Result<HostLayer> {
        Ok(HostLayer {
            weight: layer.weight(Weights::Detached).flatten_all()?.to_vec1::<f32>()?,
            bias: layer.bias(Weights::Detached).to_vec1::<f32>()?,
            inputs: layer.in_dim(),
        })
    }

    fn layers(mlp: &Mlp) -> Result<Vec<HostLayer>> {
        mlp.layers().iter().map(HostLayer::new).collect()
    }

    pub(crate) fn forward(&self, x: &[f32], relu: bool) -> Vec<f32> {
        self.weight
            .chunks_exact(self.inputs)
            .zip(&self.bias)
            .map(|(row, b)| {
                let v = b + dot(row, x);
                if relu { v.max(0.0) } else { v }
            })
            .collect()
    }
}

/// `Σ aᵢ·bᵢ` over eight independent partial sums: a plain left-to-right sum is one dependency
/// chain the compiler may not reorder (float addition is not associative), so it runs a scalar
/// multiply-add per cycle at best; eight lanes vectorise (about 4× faster for the policy here).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    const LANES: usize = 8;
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0f32; LANES];
    for (ra, rb) in a.chunks_exact(LANES).zip(b.chunks_exact(LANES)) {
        for k in 0..LANES {
            acc[k] += ra[k] * rb[k];
        }
    }
    let tail = n - n % LANES;
    let mut sum = (acc[0] + acc[4]) + (acc[1] + acc[5]) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for i in tail..n {
        sum += a[i] * b[i];
    }
    sum
}

fn softplus_host(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

impl PolicyActor {
    /// Fresh weights for `tasks` tasks and `hidden` units, the initial weights the learner's
    /// network of the same seed has.
    pub fn random(tasks: usize, hidden: usize, seed: u64) -> Result<PolicyActor> {
        let config = ActorCriticConfig { hidden, tasks, ..ActorCriticConfig::default() };
        let net = MultitaskActorCritic::new(config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed), DType::F32, &Device::Cpu)?;
        let tensors: HashMap<String, Tensor> = net.named_tensors()?.into_iter().collect();
        Self::from_tensors(&tensors, tasks)
    }

    /// The actor in `tensors` (names as in the module docs), which must have `tasks` heads
    /// (1 for the single-task DAC network). The layout is told by the names: a `trunk.0.weight`
    /// means the multitask network, otherwise `policy.0.0.weight` the multitask network without
    /// a trunk, and `policy.0.weight` the DAC one.
    pub fn from_tensors(tensors: &HashMap<String, Tensor>, tasks: usize) -> Result<PolicyActor> {
        let find = |name: &str| tensors.get(name).or_else(|| tensors.get(&format!("net/{name}")));
        let get = |name: &str| -> Result<Tensor> {
            let t = find(name).ok_or_else(|| anyhow!("tensor {name} is missing"))?;
            Ok(t.to_device(&Device::Cpu)?.to_dtype(DType::F32)?)
        };
        // Layers `<prefix>.0`, `<prefix>.1`, ... up to the first missing weight.
        let layers = |prefix: &str| -> Result<Vec<Linear>> {
            let mut layers = Vec::new();
            while find(&format!("{prefix}.{}.weight", layers.len())).is_some() {
                let i = layers.len();
                layers.push(Linear::from_tensors(&get(&format!("{prefix}.{i}.weight"))?, &get(&format!("{prefix}.{i}.bias"))?)?);
            }
            if layers.is_empty() {
                bail!("tensor {prefix}.0.weight is missing");
            }
            Ok(layers)
        };
        let shared_trunk = find("trunk.0.weight").is_some();
        let (layout, trunk, heads) = if shared_trunk || find("policy.0.0.weight").is_some() {
            let heads = (0..tasks).map(|i| layers(&format!("policy.{i}"))).collect::<Result<Vec<_>>>()?;
            if tensors.keys().any(|k| k.trim_start_matches("net/").starts_with(&format!("policy.{tasks}."))) {
                bail!("the weights have more than {tasks} policy heads");
            }
            if shared_trunk { (ActorLayout::SharedTrunk, layers("trunk")?, heads) } else { (ActorLayout::HeadsOnly, Vec::new(), heads) }
        } else if find("policy.0.weight").is_some() {
            if tasks != 1 {
                bail!("the weights are a single-task policy network (policy.0, policy.1, ...; no trunk), not an actor with {tasks} heads");
            }
            let mut trunk = layers("policy")?;
            if trunk.len() < 2 {
                bail!("the single-task policy network has {} layer; at least 2 are needed", trunk.len());
            }
            let head = trunk.pop().into_iter().collect();
            (ActorLayout::SingleMlp, trunk, vec![head])
        } else {
            bail!(
                "no actor in the weights: neither trunk.0.weight (multitask network), policy.0.0.weight (multitask network without a trunk) nor policy.0.weight (single-task policy network)"
            );
        };
        let obs_dim = trunk.first().unwrap_or(&heads[0][0]).in_dim();
        let reader = if trunk.is_empty() { "policy head 0" } else { "the trunk" };
        if obs_dim != STATE_DIM && obs_dim != STATE_DIM + 1 {
            bail!("{reader} reads {obs_dim} inputs; expected {} (observation plus absorbing flag) or {STATE_DIM}", STATE_DIM + 1);
        }
        let chained = |layers: &[Linear]| layers.windows(2).all(|w| w[1].in_dim() == w[0].out_dim());
        if !chained(&trunk) {
            bail!("the trunk's layers do not fit together");
        }
        let features = trunk.last().map_or(obs_dim, Linear::out_dim);
        for (i, head) in heads.iter().enumerate() {
            if head[0].in_dim() != features || !chained(head) || head[head.len() - 1].out_dim() != 2 * ACTION_DIM {
                bail!("policy head {i} does not fit its {features} inputs and a {ACTION_DIM}-D action");
            }
        }
        let trunk = (!trunk.is_empty()).then(|| Mlp::from_layers(trunk, Activation::Relu));
        let heads: Vec<Mlp> = heads.into_iter().map(|h| Mlp::from_layers(h, Activation::Relu)).collect();
        let host_trunk = trunk.as_ref().map(HostLayer::layers).transpose()?.unwrap_or_default();
        let host_heads = heads.iter().map(HostLayer::layers).collect::<Result<Vec<_>>>()?;
        let normalizer = ObsNormalizer::from_tensors(tensors)?;
        Ok(PolicyActor { layout, trunk, heads, obs_dim, host_trunk, host_heads, normalizer })
    }

    /// Whether `tensors` hold the single-task policy network (no trunk, `policy.0.weight`).
    fn single_mlp(tensors: &HashMap<String, Tensor>) -> bool {
        let has = |name: &str| tensors.contains_key(name) || tensors.contains_key(&format!("net/{name}"));
        !has("trunk.0.weight") && has("policy.0.weight")
    }

    /// Parses the actor a node with a task list of `tasks` tasks can serve: a multitask actor with
    /// `tasks` heads, or a single-task policy network (one head).
    pub fn from_safetensors_for_list(bytes: &[u8], tasks: usize) -> Result<PolicyActor> {
        let tensors = candle_core::safetensors::load_buffer(bytes, &Device::Cpu).context("not a safetensors buffer")?;
        Self::from_tensors(&tensors, if Self::single_mlp(&tensors) { 1 } else { tasks })
    }

    /// The head that acts for intention `task_index`: that one, or a single-task actor's only head.
    pub fn head_for(&self, task_index: usize) -> usize {
        if self.heads.len() == 1 { 0 } else { task_index }
    }

    /// Parses safetensors bytes (a `PolicyCheckpoint`'s data or a weight file's contents).
    pub fn from_safetensors(bytes: &[u8], tasks: usize) -> Result<PolicyActor> {
        let tensors = candle_core::safetensors::load_buffer(bytes, &Device::Cpu).context("not a safetensors buffer")?;
        Self::from_tensors(&tensors, tasks)
    }

    /// Reads a weight file.
    pub fn load(path: &Path, tasks: usize) -> Result<PolicyActor> {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_safetensors(&bytes, tasks).with_context(|| format!("{} holds no usable actor", path.display()))
    }

    /// The actor as safetensors bytes, named in its own [`ActorLayout`].
    pub fn to_safetensors(&self) -> Result<Vec<u8>> {
        let mut tensors: Vec<(String, Tensor)> = match self.layout {
            ActorLayout::SharedTrunk | ActorLayout::HeadsOnly => {
                let mut vars = self.trunk.as_ref().map(|t| t.vars("trunk")).unwrap_or_default();
                for (i, head) in self.heads.iter().enumerate() {
                    vars.extend(head.vars(&format!("policy.{i}")));
                }
                vars.into_iter().map(|(n, v)| (n, v.as_tensor().clone())).collect()
            }
            ActorLayout::SingleMlp => {
                let trunk = self.trunk.as_ref().map(Mlp::layers).unwrap_or_default();
                let layers = trunk.iter().chain(self.heads[0].layers());
                layers.enumerate().flat_map(|(i, l)| l.vars(&format!("policy.{i}"))).map(|(n, v)| (n, v.as_tensor().clone())).collect()
            }
        };
        if let Some(norm) = &self.normalizer {
            tensors.extend(norm.tensors()?);
        }
        tensors.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(safetensors::serialize(tensors, None)?)
    }

    /// Writes the actor to a weight file.
    pub fn save(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_safetensors()?).with_context(|| format!("cannot write {}", path.display()))
    }

    /// Number of policy heads.
    pub fn tasks(&self) -> usize {
        self.heads.len()
    }

    /// How the weights were named: multitask network (with or without trunk) or single-task DAC policy.
    pub fn layout(&self) -> ActorLayout {
        self.layout
    }

    /// The observation normaliser the actor applies, if any.
    pub fn normalizer(&self) -> Option<&ObsNormalizer> {
        self.normalizer.as_ref()
    }

    fn input(&self, state: &[f32; STATE_DIM]) -> Vec<f32> {
        let mut input = state.to_vec();
        if let Some(norm) = &self.normalizer {
            norm.apply(&mut input);
        }
        input.resize(self.obs_dim, 0.0); // the absorbing flag: a live state is never absorbing
        input
    }

    /// The candle forward pass (the learner's code path), kept to check the host one against.
    #[cfg(test)]
    fn distribution(&self, state: &[f32; STATE_DIM], task: usize) -> Result<crate::SquashedGaussian> {
        let head = self.heads.get(task).ok_or_else(|| anyhow!("task {task} out of range: {} heads", self.heads.len()))?;
        let obs = Tensor::from_vec(self.input(state), (1, self.obs_dim), &Device::Cpu)?;
        let features = match &self.trunk {
            Some(trunk) => trunk.forward(&obs, Weights::Detached)?.relu()?,
            None => obs,
        };
        Ok(crate::SquashedGaussian::from_head_output(&head.forward(&features, Weights::Detached)?)?)
    }

    /// Mean and std of task `task`'s pre-squash Gaussian, on the host.
    fn host_distribution(&self, state: &[f32; STATE_DIM], task: usize) -> Result<([f32; ACTION_DIM], [f32; ACTION_DIM])> {
        let head = self.host_heads.get(task).ok_or_else(|| anyhow!("task {task} out of range: {} heads", self.heads.len()))?;
        let mut h = self.input(state);
        for layer in &self.host_trunk {
            h = layer.forward(&h, true); // the trunk's last ReLU belongs to the trunk
        }
        let (last, hidden) = head.split_last().expect("a head has at least one layer");
        for layer in hidden {
            h = layer.forward(&h, true);
        }
        let out = last.forward(&h, false);
        let mean = std::array::from_fn(|i| out[i]);
        let std = std::array::from_fn(|i| softplus_host(out[ACTION_DIM + i]) + crate::MIN_STD as f32);
        Ok((mean, std))
    }

    /// The evaluation action `tanh(mean)` of `task`.
    pub fn mean_action(&self, state: &[f32; STATE_DIM], task: usize) -> Result<[f32; ACTION_DIM]> {
        Ok(self.host_distribution(state, task)?.0.map(f32::tanh))
    }

    /// A stochastic action `tanh(mean + std·ε)` of `task`, ε standard normal from `noise`.
    pub fn sample_action(&self, state: &[f32; STATE_DIM], task: usize, noise: &mut Noise) -> Result<[f32; ACTION_DIM]> {
        let (mean, std) = self.host_distribution(state, task)?;
        let eps = noise.normal(ACTION_DIM, DType::F32, &Device::Cpu)?.to_vec1::<f32>()?;
        Ok(std::array::from_fn(|i| (mean[i] + std[i] * eps[i]).tanh()))
    }
}

#[cfg(test)]
fn to_action(t: &Tensor) -> Result<[f32; ACTION_DIM]> {
    let v = t.flatten_all()?.to_vec1::<f32>()?;
    v.try_into().map_err(|v: Vec<f32>| anyhow!("the head gave {} action values", v.len()))
}

/// A single-task actor knows only the main task: only the `fixed` scheduler, which always picks
/// it, may drive it (any other would label its commands with intentions it never learnt).
pub fn check_single_task_scheduler(actor: &PolicyActor, tasks: usize, kind: SchedulerKind) -> Result<()> {
    if actor.tasks() == 1 && tasks > 1 && kind != SchedulerKind::Fixed {
        bail!("a single-task actor acts only for the main task: it needs scheduler fixed, not {}", kind.name());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actor_round_trips_through_safetensors() {
        let actor = PolicyActor::random(6, 16, 3).unwrap();
        let bytes = actor.to_safetensors().unwrap();
        let back = PolicyActor::from_safetensors(&bytes, 6).unwrap();
        let state = [0.1f32; STATE_DIM];
        for task in 0..6 {
            assert_eq!(actor.mean_action(&state, task).unwrap(), back.mean_action(&state, task).unwrap());
        }
        let other = PolicyActor::random(6, 16, 4).unwrap();
        assert_ne!(actor.mean_action(&state, 2).unwrap(), other.mean_action(&state, 2).unwrap());
    }

    #[test]
    fn a_network_without_trunk_acts_as_its_heads_alone() {
        let config = ActorCriticConfig { hidden: 16, tasks: 3, shared_trunk: false, ..ActorCriticConfig::default() };
        let net = MultitaskActorCritic::new(config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5), DType::F32, &Device::Cpu).unwrap();
        // A learner checkpoint's names (`net/…`, critic included) load as they are.
        let tensors: HashMap<String, Tensor> = net.named_tensors().unwrap().into_iter().map(|(n, t)| (format!("net/{n}"), t)).collect();
        let actor = PolicyActor::from_tensors(&tensors, 3).unwrap();
        assert_eq!(actor.layout(), ActorLayout::HeadsOnly);
        let state: [f32; STATE_DIM] = std::array::from_fn(|i| (i as f32 * 0.21).cos());
        let mut obs = state.to_vec();
        obs.push(0.0);
        let obs = Tensor::from_vec(obs, (1, STATE_DIM + 1), &Device::Cpu).unwrap();
        for task in 0..3 {
            let learner_side = to_action(&net.mean_action(&obs, task).unwrap()).unwrap();
            let host = actor.mean_action(&state, task).unwrap();
            assert!(learner_side.iter().zip(host).all(|(a, b)| (a - b).abs() < 1e-5), "task {task}: {learner_side:?} vs {host:?}");
        }
        // What a policy node with a task list of 3 reads from a weight file or the learner's topic.
        let back = PolicyActor::from_safetensors_for_list(&actor.to_safetensors().unwrap(), 3).unwrap();
        assert_eq!((back.layout(), back.tasks()), (ActorLayout::HeadsOnly, 3));
        assert_eq!(back.mean_action(&state, 2).unwrap(), actor.mean_action(&state, 2).unwrap());
        let names = candle_core::safetensors::load_buffer(&actor.to_safetensors().unwrap(), &Device::Cpu).unwrap();
        assert!(names.contains_key("policy.2.2.weight") && !names.keys().any(|n| n.starts_with("trunk.")), "{:?}", names.keys());
        assert!(PolicyActor::from_tensors(&tensors, 2).unwrap_err().to_string().contains("more than 2"));
        assert!(PolicyActor::from_tensors(&tensors, 4).unwrap_err().to_string().contains("policy.3"));
    }

    #[test]
    fn bad_weights_are_refused() {
        let bytes = PolicyActor::random(6, 8, 0).unwrap().to_safetensors().unwrap();
        assert!(PolicyActor::from_safetensors(&bytes, 7).unwrap_err().to_string().contains("policy.6"));
        assert!(PolicyActor::from_safetensors(&bytes, 5).unwrap_err().to_string().contains("more than 5"));
        assert!(PolicyActor::from_safetensors(b"not safetensors", 6).is_err());
    }

    #[test]
    fn a_normalising_actor_acts_on_normalised_states_and_keeps_its_normaliser() {
        let plain = PolicyActor::random(5, 32, 4).unwrap();
        let rows: Vec<Vec<f32>> =
            (0..8).map(|k| (0..STATE_DIM).map(|i| ((i * 7 + k * 13) as f32 * 0.11).sin() * (1.0 + i as f32)).collect()).collect();
        let norm = ObsNormalizer::fit(rows.iter().map(|r| r.as_slice())).unwrap();
        let mut tensors: HashMap<String, Tensor> =
            candle_core::safetensors::load_buffer(&plain.to_safetensors().unwrap(), &Device::Cpu).unwrap();
        tensors.extend(norm.tensors().unwrap());
        let normalising = PolicyActor::from_tensors(&tensors, 5).unwrap();
        assert_eq!(normalising.normalizer(), Some(&norm));
        let state: [f32; STATE_DIM] = std::array::from_fn(|i| rows[3][i]);
        let mut normalised = state;
        norm.apply(&mut normalised);
        for task in 0..5 {
            assert_eq!(normalising.mean_action(&state, task).unwrap(), plain.mean_action(&normalised, task).unwrap());
            // The candle path (the learner's) normalises the same way.
            let d = normalising.distribution(&state, task).unwrap();
            let candle_mean = to_action(&d.deterministic().unwrap()).unwrap();
            assert!(candle_mean.iter().zip(normalising.mean_action(&state, task).unwrap()).all(|(a, b)| (a - b).abs() < 1e-5));
        }
        assert_ne!(normalising.mean_action(&state, 0).unwrap(), plain.mean_action(&state, 0).unwrap());
        // Saved and loaded, the normaliser stays with the weights.
        let again = PolicyActor::from_safetensors(&normalising.to_safetensors().unwrap(), 5).unwrap();
        assert_eq!(again.normalizer(), Some(&norm));
        assert_eq!(plain.normalizer(), None);
    }

    #[test]
    fn dot_products_match_a_plain_sum() {
        for n in [0usize, 1, 7, 8, 9, 60, 64, 257] {
            let a: Vec<f32> = (0..n).map(|i| (i as f32 * 0.3).cos()).collect();
            let b: Vec<f32> = (0..n).map(|i| (i as f32 * 0.7).sin()).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| *x as f64 * *y as f64).sum();
            assert!((dot(&a, &b) as f64 - plain).abs() < 1e-5 * (1.0 + n as f64), "n = {n}");
        }
    }

    #[test]
    fn host_forward_matches_candle() {
        let actor = PolicyActor::random(6, 64, 2).unwrap();
        let state: [f32; STATE_DIM] = std::array::from_fn(|i| (i as f32 * 0.37).sin());
        for task in 0..6 {
            let d = actor.distribution(&state, task).unwrap();
            let candle_mean = to_action(&d.deterministic().unwrap()).unwrap();
            let host_mean = actor.mean_action(&state, task).unwrap();
            assert!(candle_mean.iter().zip(host_mean).all(|(a, b)| (a - b).abs() < 1e-5), "{candle_mean:?} vs {host_mean:?}");
            let eps = Tensor::new(&[[0.3f32, -1.1, 0.8, 0.05]], &Device::Cpu).unwrap();
            let candle_sample = to_action(&d.rsample(&eps).unwrap().action).unwrap();
            let mut noise = Noise::from_seed(11);
            let drawn = noise.normal(ACTION_DIM, DType::F32, &Device::Cpu).unwrap().to_vec1::<f32>().unwrap();
            let (mean, std) = actor.host_distribution(&state, task).unwrap();
            let host_sample: [f32; ACTION_DIM] = std::array::from_fn(|i| (mean[i] + std[i] * [0.3f32, -1.1, 0.8, 0.05][i]).tanh());
            assert!(candle_sample.iter().zip(host_sample).all(|(a, b)| (a - b).abs() < 1e-5), "{candle_sample:?} vs {host_sample:?}");
            let mut again = Noise::from_seed(11);
            let sampled = actor.sample_action(&state, task, &mut again).unwrap();
            let expected: [f32; ACTION_DIM] = std::array::from_fn(|i| (mean[i] + std[i] * drawn[i]).tanh());
            assert_eq!(sampled, expected);
        }
    }

    fn dac_policy_tensors(hidden: usize, seed: u64, prefix: &str) -> (crate::DacNets, HashMap<String, Tensor>) {
        let config = crate::DacNetsConfig { hidden, ..crate::DacNetsConfig::default() };
        let nets = crate::DacNets::new(config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed), DType::F32, &Device::Cpu).unwrap();
        let tensors = nets
            .critic_vars()
            .into_iter()
            .chain(nets.policy_vars())
            .map(|(n, v)| (format!("{prefix}{n}"), v.as_tensor().clone()))
            .collect();
        (nets, tensors)
    }

    #[test]
    fn dac_policy_network_acts_like_dac_nets() {
        let (nets, tensors) = dac_policy_tensors(32, 7, "net/");
        assert!(tensors.contains_key("net/policy.2.weight") && !tensors.keys().any(|k| k.contains("trunk")), "{:?}", tensors.keys());
        let actor = PolicyActor::from_tensors(&tensors, 1).unwrap();
        assert_eq!((actor.tasks(), actor.layout()), (1, ActorLayout::SingleMlp));
        let mut state: [f32; STATE_DIM] = std::array::from_fn(|i| (i as f32 * 0.61).cos());
        for round in 0..3 {
            state[round] += 0.5;
            let mut input = state.to_vec();
            input.push(0.0);
            let reference = to_action(&nets.mean_action(&Tensor::from_vec(input, (1, 60), &Device::Cpu).unwrap()).unwrap()).unwrap();
            let host = actor.mean_action(&state, 0).unwrap();
            assert!(reference.iter().zip(host).all(|(a, b)| (a - b).abs() < 1e-5), "{reference:?} vs {host:?}");
        }
        // Written back under the DAC names, and read again to the same actions.
        let back = PolicyActor::from_safetensors(&actor.to_safetensors().unwrap(), 1).unwrap();
        let names: Vec<String> =
            candle_core::safetensors::load_buffer(&actor.to_safetensors().unwrap(), &Device::Cpu).unwrap().into_keys().collect();
        assert!(names.iter().all(|n| n.starts_with("policy.") && n.matches('.').count() == 2), "{names:?}");
        assert_eq!(back.layout(), ActorLayout::SingleMlp);
        assert_eq!(back.mean_action(&state, 0).unwrap(), actor.mean_action(&state, 0).unwrap());
        assert!(actor.mean_action(&state, 1).is_err());
    }

    #[test]
    fn dac_policy_network_is_refused_where_it_does_not_fit() {
        let (_, tensors) = dac_policy_tensors(16, 1, "");
        assert!(PolicyActor::from_tensors(&tensors, 6).unwrap_err().to_string().contains("single-task"));
        let mut one_layer = tensors.clone();
        one_layer.retain(|k, _| k.starts_with("policy.0."));
        assert!(PolicyActor::from_tensors(&one_layer, 1).unwrap_err().to_string().contains("at least 2"));
        let mut gap = tensors.clone();
        gap.remove("policy.1.weight");
        // A missing middle layer ends the network at policy.0: too short to act.
        assert!(PolicyActor::from_tensors(&gap, 1).is_err());
        let critic_only: HashMap<String, Tensor> = tensors.into_iter().filter(|(k, _)| k.starts_with('q')).collect();
        assert!(PolicyActor::from_tensors(&critic_only, 1).unwrap_err().to_string().contains("no actor"));
    }

    #[test]
    fn heads_may_have_any_number_of_layers() {
        // Multitask layout with three-layer heads: trunk 60→8→8, heads 8→5→5→8.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let trunk = Mlp::new(&mut rng, &[60, 8, 8], Activation::Relu, DType::F32, &Device::Cpu).unwrap();
        let heads: Vec<Mlp> =
            (0..2).map(|_| Mlp::new(&mut rng, &[8, 5, 5, 8], Activation::Relu, DType::F32, &Device::Cpu).unwrap()).collect();
        let mut tensors: HashMap<String, Tensor> = trunk.vars("trunk").into_iter().map(|(n, v)| (n, v.as_tensor().clone())).collect();
        for (i, head) in heads.iter().enumerate() {
            tensors.extend(head.vars(&format!("policy.{i}")).into_iter().map(|(n, v)| (n, v.as_tensor().clone())));
        }
        let actor = PolicyActor::from_tensors(&tensors, 2).unwrap();
        assert_eq!(actor.layout(), ActorLayout::SharedTrunk);
        let state: [f32; STATE_DIM] = std::array::from_fn(|i| (i as f32 * 0.2).sin());
        for task in 0..2 {
            let candle_mean = to_action(&actor.distribution(&state, task).unwrap().deterministic().unwrap()).unwrap();
            let host_mean = actor.mean_action(&state, task).unwrap();
            assert!(candle_mean.iter().zip(host_mean).all(|(a, b)| (a - b).abs() < 1e-5), "{candle_mean:?} vs {host_mean:?}");
        }
        let back = PolicyActor::from_safetensors(&actor.to_safetensors().unwrap(), 2).unwrap();
        assert_eq!(back.mean_action(&state, 1).unwrap(), actor.mean_action(&state, 1).unwrap());
    }

    #[test]
    fn actions_are_in_range() {
        let actor = PolicyActor::random(6, 32, 1).unwrap();
        let mut noise = Noise::from_seed(0);
        let state = [0.5f32; STATE_DIM];
        for task in 0..6 {
            let a = actor.sample_action(&state, task, &mut noise).unwrap();
            assert!(a.iter().all(|x| x.abs() <= 1.0 && x.is_finite()), "{a:?}");
        }
    }
}
