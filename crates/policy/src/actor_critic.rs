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
//! Heads are separate small MLPs run in a Rust loop (on the CPU this beats one batched matmul
//! over stacked head weights); callers only see per-task outputs, so the layout can change.

use crate::layers::{Activation, Mlp, Weights};
use crate::squashed_gaussian::SquashedGaussian;
use candle_core::{DType, Device, Result, Tensor, Var};
use rand_chacha::ChaCha8Rng;

/// What the SAC update needs from an actor-critic: per-task policies and twin Q values over a
/// shared feature map, the two parameter groups and the target pairs.
pub trait ActorCritic {
    /// Number of tasks (intentions); 1 for a single-task network.
    fn tasks(&self) -> usize;
    /// Action width `A`.
    fn action_dim(&self) -> usize;
    /// Observation width (60: 59-D observation plus the absorbing flag).
    fn obs_dim(&self) -> usize;
    /// The features the heads read, `(n, F)`. Networks without a shared trunk return `obs`.
    fn features(&self, obs: &Tensor, view: Weights) -> Result<Tensor>;
    /// Every task's policy distribution over features `(n, F)`.
    fn policy(&self, features: &Tensor, view: Weights) -> Result<Vec<SquashedGaussian>>;
    /// Task `task`'s policy distribution alone (one head's work).
    fn policy_head(&self, features: &Tensor, task: usize, view: Weights) -> Result<SquashedGaussian>;
    /// Twin Q values `(q1[i], q2[i])`, each `(n,)`, for every task `i` on `(features, actions[i])`;
    /// `actions` holds one `(n, A)` tensor per task, or a single one shared by all tasks.
    fn q_values(&self, features: &Tensor, actions: &[Tensor], view: Weights) -> Result<(Vec<Tensor>, Vec<Tensor>)>;
    /// The critic's parameter group (Q heads, plus the shared trunk if any), sorted by name.
    fn critic_vars(&self) -> Vec<(String, Var)>;
    /// The policy's parameter group (policy heads only), sorted by name.
    fn policy_vars(&self) -> Vec<(String, Var)>;
    /// The target tensors, named like the critic variables they follow.
    fn target_tensors(&self) -> Vec<(String, Tensor)>;
    /// `(online, target)` pairs in the order of [`ActorCritic::target_tensors`].
    fn target_pairs(&self) -> Vec<(Tensor, Tensor)>;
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
}

impl Default for ActorCriticConfig {
    fn default() -> Self {
        Self { obs_dim: 60, action_dim: 4, hidden: 256, tasks: 6 }
    }
}

/// The LfGP network: shared trunk, per-task policy heads and per-task twin Q heads.
#[derive(Debug, Clone)]
pub struct MultitaskActorCritic {
    config: ActorCriticConfig,
    trunk: Mlp,
    policy_heads: Vec<Mlp>,
    q1_heads: Vec<Mlp>,
    q2_heads: Vec<Mlp>,
}

impl MultitaskActorCritic {
    /// A freshly initialised network (PyTorch default init from `rng`: trunk, then policy heads,
    /// then Q1 heads, then Q2 heads), with targets equal to the online critic.
    pub fn new(config: ActorCriticConfig, rng: &mut ChaCha8Rng, dtype: DType, device: &Device) -> Result<Self> {
        let ActorCriticConfig { obs_dim, action_dim, hidden, tasks } = config;
        if obs_dim == 0 || action_dim == 0 || hidden == 0 || tasks == 0 {
            candle_core::bail!("actor-critic sizes must be positive, got {config:?}");
        }
        let relu = Activation::Relu;
        // The trunk's ReLU after its last layer is part of the trunk: build it as
        // obs → H → H and apply the final ReLU in `features`.
        let mut trunk = Mlp::new(rng, &[obs_dim, hidden, hidden], relu, dtype, device)?;
        let policy_heads =
            (0..tasks).map(|_| Mlp::new(rng, &[hidden, hidden, 2 * action_dim], relu, dtype, device)).collect::<Result<Vec<_>>>()?;
        let mut q1_heads =
            (0..tasks).map(|_| Mlp::new(rng, &[hidden + action_dim, hidden, 1], relu, dtype, device)).collect::<Result<Vec<_>>>()?;
        let mut q2_heads =
            (0..tasks).map(|_| Mlp::new(rng, &[hidden + action_dim, hidden, 1], relu, dtype, device)).collect::<Result<Vec<_>>>()?;
        trunk.add_target()?;
        q1_heads.iter_mut().chain(q2_heads.iter_mut()).try_for_each(Mlp::add_target)?;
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
        let head = self
            .policy_heads
            .get(task)
            .ok_or_else(|| candle_core::Error::Msg(format!("task {task} out of range: the network has {} tasks", self.config.tasks)))?;
        let f = self.features(obs, Weights::Detached)?;
        SquashedGaussian::from_head_output(&head.forward(&f, Weights::Detached)?)
    }

    fn named_mlps(&self) -> Vec<(String, &Mlp)> {
        let mut out = vec![("trunk".to_string(), &self.trunk)];
        out.extend(self.policy_heads.iter().enumerate().map(|(i, m)| (format!("policy.{i}"), m)));
        out.extend(self.q1_heads.iter().enumerate().map(|(i, m)| (format!("q1.{i}"), m)));
        out.extend(self.q2_heads.iter().enumerate().map(|(i, m)| (format!("q2.{i}"), m)));
        out
    }
}

fn sorted<T>(mut v: Vec<(String, T)>) -> Vec<(String, T)> {
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Q values of twin head lists on `(features, actions[i])`; shared by both network kinds.
pub(crate) fn twin_q(q1: &[Mlp], q2: &[Mlp], features: &Tensor, actions: &[Tensor], view: Weights) -> Result<(Vec<Tensor>, Vec<Tensor>)> {
    let tasks = q1.len();
    if actions.len() != tasks && actions.len() != 1 {
        candle_core::bail!("q_values needs one action tensor per task ({tasks}) or one shared, got {}", actions.len());
    }
    let mut out1 = Vec::with_capacity(tasks);
    let mut out2 = Vec::with_capacity(tasks);
    // Untracked features into a critic read without weight gradients (the policy loss, the
    // targets): no concatenation, and only the actions' gradient is formed.
    if !features.track_op() && view != Weights::Online {
        for i in 0..tasks {
            let a = if actions.len() == 1 { &actions[0] } else { &actions[i] };
            out1.push(q1[i].forward_concat(features, a, view)?.squeeze(1)?);
            out2.push(q2[i].forward_concat(features, a, view)?.squeeze(1)?);
        }
        return Ok((out1, out2));
    }
    let shared = if actions.len() == 1 { Some(Tensor::cat(&[features, &actions[0]], 1)?) } else { None };
    for i in 0..tasks {
        let x = match &shared {
            Some(x) => x.clone(),
            None => Tensor::cat(&[features, &actions[i]], 1)?,
        };
        out1.push(q1[i].forward(&x, view)?.squeeze(1)?);
        out2.push(q2[i].forward(&x, view)?.squeeze(1)?);
    }
    Ok((out1, out2))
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
        self.trunk.forward_activated(obs, view)
    }

    fn policy(&self, features: &Tensor, view: Weights) -> Result<Vec<SquashedGaussian>> {
        self.policy_heads.iter().map(|h| SquashedGaussian::from_head_output(&h.forward(features, view)?)).collect()
    }

    fn policy_head(&self, features: &Tensor, task: usize, view: Weights) -> Result<SquashedGaussian> {
        let head = self
            .policy_heads
            .get(task)
            .ok_or_else(|| candle_core::Error::Msg(format!("task {task} out of range: the network has {} tasks", self.config.tasks)))?;
        SquashedGaussian::from_head_output(&head.forward(features, view)?)
    }

    fn q_values(&self, features: &Tensor, actions: &[Tensor], view: Weights) -> Result<(Vec<Tensor>, Vec<Tensor>)> {
        twin_q(&self.q1_heads, &self.q2_heads, features, actions, view)
    }

    fn critic_vars(&self) -> Vec<(String, Var)> {
        sorted(self.named_mlps().into_iter().filter(|(n, _)| !n.starts_with("policy")).flat_map(|(n, m)| m.vars(&n)).collect())
    }

    fn policy_vars(&self) -> Vec<(String, Var)> {
        sorted(self.named_mlps().into_iter().filter(|(n, _)| n.starts_with("policy")).flat_map(|(n, m)| m.vars(&n)).collect())
    }

    fn target_tensors(&self) -> Vec<(String, Tensor)> {
        sorted(self.named_mlps().into_iter().flat_map(|(n, m)| m.target_tensors(&n)).collect())
    }

    fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        let online: std::collections::HashMap<String, Tensor> =
            self.critic_vars().into_iter().map(|(n, v)| (n, v.as_tensor().clone())).collect();
        self.target_tensors().into_iter().map(|(n, t)| (online[&n].clone(), t)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn tiny() -> MultitaskActorCritic {
        let cfg = ActorCriticConfig { obs_dim: 5, action_dim: 2, hidden: 3, tasks: 2 };
        MultitaskActorCritic::new(cfg, &mut ChaCha8Rng::seed_from_u64(1), DType::F64, &Device::Cpu).unwrap()
    }

    #[test]
    fn groups_split_trunk_into_critic() {
        let net = tiny();
        let critic: Vec<String> = net.critic_vars().into_iter().map(|(n, _)| n).collect();
        let policy: Vec<String> = net.policy_vars().into_iter().map(|(n, _)| n).collect();
        assert!(critic.contains(&"trunk.0.weight".to_string()) && critic.contains(&"q2.1.1.bias".to_string()));
        assert_eq!(critic.len(), 4 + 2 * 2 * 4);
        assert_eq!(policy.len(), 2 * 4);
        assert!(policy.iter().all(|n| n.starts_with("policy.")));
        assert_eq!(net.target_tensors().len(), critic.len());
    }

    #[test]
    fn init_bounds_follow_fan_in() -> Result<()> {
        let net = MultitaskActorCritic::new(ActorCriticConfig::default(), &mut ChaCha8Rng::seed_from_u64(3), DType::F32, &Device::Cpu)?;
        for (name, v) in net.critic_vars().iter().chain(net.policy_vars().iter()) {
            let fan_in = if name.ends_with("weight") { v.dims()[1] } else { 0 };
            let max = v.as_tensor().abs()?.max_all()?.to_scalar::<f32>()? as f64;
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
        let pis = net.policy(&f, Weights::Detached)?;
        assert_eq!(pis.len(), 2);
        assert_eq!(pis[0].mean.dims(), &[4, 2]);
        let a = Tensor::zeros((4, 2), DType::F64, &Device::Cpu)?;
        let (q1, q2) = net.q_values(&f, std::slice::from_ref(&a), Weights::Online)?;
        let (t1, _) = net.q_values(&net.features(&obs, Weights::Target)?, &[a.clone(), a], Weights::Target)?;
        assert_eq!(q1.len(), 2);
        assert_eq!(q2[1].dims(), &[4]);
        // Targets start equal to the online critic.
        assert_eq!(q1[0].to_vec1::<f64>()?, t1[0].to_vec1::<f64>()?);
        assert!(net.mean_action(&obs, 2).is_err());
        Ok(())
    }
}
