//! The multitask actor-critic of LfGP (the reference's `MultiTaskFullyConnectedSquashedGaussianSAC`
//! with branched outputs) and the interface the SAC update drives.
//!
//! ```text
//! obs (60) ─ trunk: Linear(60,H)─ReLU─Linear(H,H)─ReLU ─ f (H)
//!   f ─ policy head i: Linear(H,H)─ReLU─Linear(H,2A)  → mean, raw std   (one per task)
//!   [f, a] ─ Q1 head i, Q2 head i: Linear(H+A,H)─ReLU─Linear(H,1)      (one pair per task)
//! ```
//! The trunk belongs to the critic's parameter group: only the Q loss trains it, so the policy
//! always reads it through [`Weights::Detached`]. Target copies exist for the trunk and the Q
//! heads (the only parts Polyak averaging moves); the target policy is never used.
//!
//! The T heads of each kind are one [`HeadStack`]: a layer of every head is one batched
//! operation, and the SAC losses see every task at once as `(T, n, …)` tensors.
//!
//! Without the shared trunk ([`ActorCriticConfig::shared_trunk`] false) every task has networks
//! of its own, DAC's separate MLPs once per task: policy `obs → H → H → 2A`, twin Q
//! `[obs, a] → H → H → 1`. The heads then read the observation itself, so no feature is shared
//! between tasks and the policy loss trains every layer its policy reads (in the shared network the
//! policy reads a trunk only the critic trains); the tasks still share the data, the scheduler and
//! the discriminator's hidden layers.

use crate::layers::{HeadStack, Mlp, Weights, split_heads};
use crate::squashed_gaussian::SquashedGaussian;
use candle_core::{DType, Device, Result, Tensor, Var};
use rand_chacha::ChaCha8Rng;

/// What the SAC update needs from an actor-critic: the policies and twin Q values of every task
/// over a shared feature map, the two parameter groups and the target pairs.
pub trait ActorCritic {
    /// Number of tasks (intentions); 1 for a single-task network.
    fn tasks(&self) -> usize;
    /// Action width `A`.
    fn action_dim(&self) -> usize;
    /// Observation width (60: 59-D observation plus the absorbing flag).
    fn obs_dim(&self) -> usize;
    /// The features the heads read, `(n, F)`. Networks without a shared trunk return `obs`.
    fn features(&self, obs: &Tensor, view: Weights) -> Result<Tensor>;
    /// Every task's policy over features `(n, F)`, as one distribution of `(T, n, A)`; features
    /// `(T, n, F)` give task `i`'s policy on its own rows `i` (multitask BC's batches).
    fn policy(&self, features: &Tensor, view: Weights) -> Result<SquashedGaussian>;
    /// Task `task`'s policy distribution alone, `(n, A)` (one head's work).
    fn policy_head(&self, features: &Tensor, task: usize, view: Weights) -> Result<SquashedGaussian>;
    /// Twin Q values `(q1, q2)`, each `(T, n)`, of every task `i` on `(features, actions_i)`;
    /// `actions` is `(T, n, A)`, one action per task, or `(n, A)` shared by all tasks.
    fn q_values(&self, features: &Tensor, actions: &Tensor, view: Weights) -> Result<(Tensor, Tensor)>;
    /// The critic's parameter group (Q heads, plus the shared trunk if any), sorted by name;
    /// stacked heads are one variable each, named with `*` for the head.
    fn critic_vars(&self) -> Vec<(String, Var)>;
    /// The policy's parameter group (policy heads only), sorted by name.
    fn policy_vars(&self) -> Vec<(String, Var)>;
    /// The target tensors, named like the critic variables they follow.
    fn target_tensors(&self) -> Vec<(String, Tensor)>;
    /// `(online, target)` pairs in the order of [`ActorCritic::target_tensors`].
    fn target_pairs(&self) -> Vec<(Tensor, Tensor)>;
    /// The networks as plain layer tensors ([`NetworkTensors`]), for passes that form the losses'
    /// gradients by hand instead of through autograd (the learner's CPU update); `None` where a
    /// network has no such form.
    fn layer_tensors(&self) -> Option<NetworkTensors<'_>> {
        None
    }
    /// Every network tensor (critic and policy groups) with one tensor per head, named as
    /// checkpoints and actor files name them (`trunk.0.weight`, `policy.3.1.bias`, …).
    fn named_tensors(&self) -> Result<Vec<(String, Tensor)>> {
        split_heads(self.critic_vars().into_iter().chain(self.policy_vars()).map(|(n, v)| (n, v.as_tensor().clone())).collect())
    }
}

/// One layer of a stack of `heads` networks of the same widths, as tensors: weights
/// `(heads, out, in)` and biases `(heads, out)` (`(out, in)` and `(out,)` for one network: the
/// same row-major values), online (the variables' own tensors, whose ids key their gradients)
/// and target (the online ones again where the layer has no target copy).
#[derive(Debug, Clone, Copy)]
pub struct LayerTensors<'a> {
    /// Online weight.
    pub weight: &'a Tensor,
    /// Online bias.
    pub bias: &'a Tensor,
    /// Target weight.
    pub target_weight: &'a Tensor,
    /// Target bias.
    pub target_bias: &'a Tensor,
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
}

/// `heads` ReLU MLPs of the same widths, layer by layer, input first (a ReLU between layers).
#[derive(Debug, Clone)]
pub struct StackTensors<'a> {
    /// Number of networks in the stack (1 for a plain MLP).
    pub heads: usize,
    /// The layers, input first.
    pub layers: Vec<LayerTensors<'a>>,
}

/// An actor-critic as layer stacks: an optional shared trunk (one network, ReLU after every
/// layer, its last included), the policy heads (output `(mean, raw std)` of width `2A`) and
/// the twin Q heads (input `[features, action]`, output width 1), one head per task.
#[derive(Debug, Clone)]
pub struct NetworkTensors<'a> {
    /// The shared trunk, if any.
    pub trunk: Option<StackTensors<'a>>,
    /// Policy heads.
    pub policy: StackTensors<'a>,
    /// First Q heads.
    pub q1: StackTensors<'a>,
    /// Second Q heads.
    pub q2: StackTensors<'a>,
}

/// Sizes of the multitask actor-critic; `Default` is the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActorCriticConfig {
    /// Observation width including the absorbing flag (default 60).
    pub obs_dim: usize,
    /// Action width (default 4).
    pub action_dim: usize,
    /// Hidden width of the trunk and of every head (default 256).
    pub hidden: usize,
    /// Number of tasks, one policy head and one Q pair each (default 6).
    pub tasks: usize,
    /// Whether the heads read a trunk shared by all tasks (default true, the paper's network);
    /// false: every head reads the observation and has one hidden layer more (module docs).
    pub shared_trunk: bool,
}

impl Default for ActorCriticConfig {
    fn default() -> Self {
        Self { obs_dim: 60, action_dim: 4, hidden: 256, tasks: 6, shared_trunk: true }
    }
}

/// The LfGP network: shared trunk (or none), per-task policy heads and per-task twin Q heads.
#[derive(Debug, Clone)]
pub struct MultitaskActorCritic {
    config: ActorCriticConfig,
    trunk: Option<Mlp>,
    policy_heads: HeadStack,
    q1_heads: HeadStack,
    q2_heads: HeadStack,
}

impl MultitaskActorCritic {
    /// A freshly initialised network (PyTorch default init from `rng`: trunk, then policy heads,
    /// then Q1 heads, then Q2 heads), with targets equal to the online critic.
    pub fn new(config: ActorCriticConfig, rng: &mut ChaCha8Rng, dtype: DType, device: &Device) -> Result<Self> {
        let ActorCriticConfig { obs_dim, action_dim, hidden, tasks, shared_trunk } = config;
        if obs_dim == 0 || action_dim == 0 || hidden == 0 || tasks == 0 {
            candle_core::bail!("actor-critic sizes must be positive, got {config:?}");
        }
        // The trunk's ReLU after its last layer is part of the trunk: build it as
        // obs → H → H and apply the final ReLU in `features`. Without it every head reads the
        // observation and has one hidden layer more: DAC's obs → H → H → out.
        let (mut trunk, head_input, head_widths): (_, _, &[usize]) = if shared_trunk {
            let trunk = Mlp::new(rng, &[obs_dim, hidden, hidden], crate::layers::Activation::Relu, dtype, device)?;
            (Some(trunk), hidden, &[hidden])
        } else {
            (None, obs_dim, &[hidden, hidden])
        };
        let widths = |input: usize, out: usize| [&[input], head_widths, &[out]].concat();
        let policy_heads = HeadStack::new(rng, tasks, &widths(head_input, 2 * action_dim), dtype, device)?;
        let mut q1_heads = HeadStack::new(rng, tasks, &widths(head_input + action_dim, 1), dtype, device)?;
        let mut q2_heads = HeadStack::new(rng, tasks, &widths(head_input + action_dim, 1), dtype, device)?;
        if let Some(trunk) = &mut trunk {
            trunk.add_target()?;
        }
        q1_heads.add_target()?;
        q2_heads.add_target()?;
        Ok(Self { config, trunk, policy_heads, q1_heads, q2_heads })
    }

    /// The sizes.
    pub fn config(&self) -> ActorCriticConfig {
        self.config
    }

    /// The deterministic evaluation action `tanh(mean)` of task `task` for observations `(n, 60)`.
    pub fn mean_action(&self, obs: &Tensor, task: usize) -> Result<Tensor> {
        self.head_distribution(obs, task)?.deterministic()
    }

    /// A stochastic action of task `task`, from standard-normal noise `eps` `(n, A)`.
    pub fn sample_action(&self, obs: &Tensor, task: usize, eps: &Tensor) -> Result<Tensor> {
        Ok(self.head_distribution(obs, task)?.rsample(eps)?.action)
    }

    fn head_distribution(&self, obs: &Tensor, task: usize) -> Result<SquashedGaussian> {
        self.policy_head(&self.features(obs, Weights::Detached)?, task, Weights::Detached)
    }
}

fn sorted<T>(mut v: Vec<(String, T)>) -> Vec<(String, T)> {
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

impl ActorCritic for MultitaskActorCritic {
    fn tasks(&self) -> usize {
        self.config.tasks
    }

    fn action_dim(&self) -> usize {
        self.config.action_dim
    }

    fn obs_dim(&self) -> usize {
        self.config.obs_dim
    }

    fn features(&self, obs: &Tensor, view: Weights) -> Result<Tensor> {
        match &self.trunk {
            Some(trunk) => trunk.forward_activated(obs, view),
            None => Ok(obs.clone()),
        }
    }

    fn policy(&self, features: &Tensor, view: Weights) -> Result<SquashedGaussian> {
        SquashedGaussian::from_head_output(&self.policy_heads.forward(features, view)?)
    }

    fn policy_head(&self, features: &Tensor, task: usize, view: Weights) -> Result<SquashedGaussian> {
        if task >= self.config.tasks {
            candle_core::bail!("task {task} out of range: the network has {} tasks", self.config.tasks);
        }
        SquashedGaussian::from_head_output(&self.policy_heads.forward_head(task, features, view)?)
    }

    fn q_values(&self, features: &Tensor, actions: &Tensor, view: Weights) -> Result<(Tensor, Tensor)> {
        let tasks = self.config.tasks;
        if actions.rank() == 3 && actions.dim(0)? != tasks {
            candle_core::bail!("q_values needs one action per task ({tasks}) or one shared, got {:?}", actions.dims());
        }
        let q = |heads: &HeadStack| heads.forward_concat(features, actions, view)?.squeeze(2);
        Ok((q(&self.q1_heads)?, q(&self.q2_heads)?))
    }

    fn critic_vars(&self) -> Vec<(String, Var)> {
        let mut v = self.trunk.as_ref().map(|t| t.vars("trunk")).unwrap_or_default();
        v.extend(self.q1_heads.vars("q1"));
        v.extend(self.q2_heads.vars("q2"));
        sorted(v)
    }

    fn policy_vars(&self) -> Vec<(String, Var)> {
        sorted(self.policy_heads.vars("policy"))
    }

    fn target_tensors(&self) -> Vec<(String, Tensor)> {
        let mut v = self.trunk.as_ref().map(|t| t.target_tensors("trunk")).unwrap_or_default();
        v.extend(self.q1_heads.target_tensors("q1"));
        v.extend(self.q2_heads.target_tensors("q2"));
        sorted(v)
    }

    fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        let online: std::collections::HashMap<String, Tensor> =
            self.critic_vars().into_iter().map(|(n, v)| (n, v.as_tensor().clone())).collect();
        self.target_tensors().into_iter().map(|(n, t)| (online[&n].clone(), t)).collect()
    }

    fn layer_tensors(&self) -> Option<NetworkTensors<'_>> {
        Some(NetworkTensors {
            trunk: self.trunk.as_ref().map(Mlp::stack_tensors),
            policy: self.policy_heads.stack_tensors(),
            q1: self.q1_heads.stack_tensors(),
            q2: self.q2_heads.stack_tensors(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::{Activation, Linear};
    use rand::SeedableRng;
    use std::collections::HashMap;

    fn tiny() -> MultitaskActorCritic {
        let cfg = ActorCriticConfig { obs_dim: 5, action_dim: 2, hidden: 3, tasks: 2, shared_trunk: true };
        MultitaskActorCritic::new(cfg, &mut ChaCha8Rng::seed_from_u64(1), DType::F64, &Device::Cpu).unwrap()
    }

    #[test]
    fn groups_split_trunk_into_critic() -> Result<()> {
        let net = tiny();
        let critic: Vec<String> = net.critic_vars().into_iter().map(|(n, _)| n).collect();
        let policy: Vec<String> = net.policy_vars().into_iter().map(|(n, _)| n).collect();
        assert!(critic.contains(&"trunk.0.weight".to_string()) && critic.contains(&"q2.*.1.bias".to_string()), "{critic:?}");
        assert_eq!(critic.len(), 4 + 2 * 4);
        assert_eq!(policy.len(), 4);
        assert!(policy.iter().all(|n| n.starts_with("policy.*.")));
        assert_eq!(net.target_tensors().len(), critic.len());
        // One tensor per head under the names checkpoints and actor files use.
        let named: Vec<String> = net.named_tensors()?.into_iter().map(|(n, _)| n).collect();
        assert_eq!(named.len(), 4 + 2 * 2 * 4 + 2 * 4);
        for name in ["trunk.1.bias", "q1.0.0.weight", "q2.1.1.bias", "policy.1.1.weight"] {
            assert!(named.contains(&name.to_string()), "{name} in {named:?}");
        }
        Ok(())
    }

    #[test]
    fn without_trunk_every_task_has_dac_networks_of_its_own() -> Result<()> {
        let cfg = ActorCriticConfig { obs_dim: 5, action_dim: 2, hidden: 3, tasks: 2, shared_trunk: false };
        let net = MultitaskActorCritic::new(cfg, &mut ChaCha8Rng::seed_from_u64(1), DType::F64, &Device::Cpu)?;
        let names = |v: Vec<(String, Var)>| v.into_iter().map(|(n, _)| n).collect::<Vec<_>>();
        let critic = names(net.critic_vars());
        assert!(critic.iter().all(|n| n.starts_with("q1.*.") || n.starts_with("q2.*.")), "{critic:?}");
        assert_eq!(critic.len(), 2 * 3 * 2, "twin Q heads of three layers each: {critic:?}");
        assert_eq!(names(net.policy_vars()).len(), 3 * 2);
        assert_eq!(net.target_tensors().len(), critic.len());
        let named: HashMap<String, Tensor> = net.named_tensors()?.into_iter().collect();
        // DAC's widths per task: policy obs → H → H → 2A, Q [obs, a] → H → H → 1.
        for (name, dims) in
            [("policy.1.0.weight", [3, 5]), ("policy.1.2.weight", [4, 3]), ("q2.0.0.weight", [3, 7]), ("q1.1.2.weight", [1, 3])]
        {
            assert_eq!(named[name].dims(), &dims, "{name}");
        }
        assert!(!named.keys().any(|n| n.starts_with("trunk.")));
        // The heads read the observation itself.
        let obs = Tensor::arange(0.0, 10.0, &Device::Cpu)?.reshape((2, 5))?;
        assert_eq!(net.features(&obs, Weights::Online)?.to_vec2::<f64>()?, obs.to_vec2::<f64>()?);
        let by_hand = Mlp::from_layers(
            (0..3)
                .map(|l| Linear::from_tensors(&named[&format!("policy.1.{l}.weight")], &named[&format!("policy.1.{l}.bias")]))
                .collect::<Result<_>>()?,
            Activation::Relu,
        );
        let head = net.policy_head(&obs, 1, Weights::Detached)?.mean.to_vec2::<f64>()?;
        let hand = by_hand.forward(&obs, Weights::Detached)?.narrow(1, 0, 2)?.to_vec2::<f64>()?;
        assert_eq!(head, hand);
        Ok(())
    }

    #[test]
    fn init_bounds_follow_fan_in() -> Result<()> {
        let net = MultitaskActorCritic::new(ActorCriticConfig::default(), &mut ChaCha8Rng::seed_from_u64(3), DType::F32, &Device::Cpu)?;
        for (name, v) in net.named_tensors()? {
            let fan_in = if name.ends_with("weight") { v.dims()[1] } else { 0 };
            let max = v.abs()?.max_all()?.to_scalar::<f32>()? as f64;
            if fan_in > 0 {
                assert!(max <= 1.0 / (fan_in as f64).sqrt() + 1e-7, "{name}: {max}");
                assert!(max > 0.9 / (fan_in as f64).sqrt(), "{name}: {max} too small for uniform init");
            }
        }
        Ok(())
    }

    #[test]
    fn shapes_and_targets() -> Result<()> {
        let net = tiny();
        let obs = Tensor::ones((4, 5), DType::F64, &Device::Cpu)?;
        let f = net.features(&obs, Weights::Online)?;
        assert_eq!(f.dims(), &[4, 3]);
        let pi = net.policy(&f, Weights::Detached)?;
        assert_eq!(pi.mean.dims(), &[2, 4, 2]);
        let a = Tensor::zeros((4, 2), DType::F64, &Device::Cpu)?;
        let (q1, q2) = net.q_values(&f, &a, Weights::Online)?;
        let per_task = Tensor::stack(&[&a, &a], 0)?;
        let (t1, _) = net.q_values(&net.features(&obs, Weights::Target)?, &per_task, Weights::Target)?;
        assert_eq!(q1.dims(), &[2, 4]);
        assert_eq!(q2.dims(), &[2, 4]);
        // Targets start equal to the online critic.
        assert_eq!(q1.to_vec2::<f64>()?, t1.to_vec2::<f64>()?);
        // Each head alone gives its slice of all heads.
        for task in 0..2 {
            let head = net.policy_head(&f, task, Weights::Detached)?;
            assert_eq!(head.mean.to_vec2::<f64>()?, pi.mean.get(task)?.to_vec2::<f64>()?);
        }
        assert!(net.mean_action(&obs, 2).is_err());
        assert!(net.q_values(&f, &Tensor::zeros((3, 4, 2), DType::F64, &Device::Cpu)?, Weights::Online).is_err());
        Ok(())
    }
}
