//! The DAC baseline's separate networks (the reference's `FullyConnectedSeparate`): a policy MLP
//! `obs → H → H → 2A` and twin Q MLPs `(obs, a) → H → H → 1`, no shared trunk, one task.

use crate::actor_critic::{ActorCritic, NetworkTensors};
use crate::layers::{Activation, Mlp, Weights};
use crate::squashed_gaussian::SquashedGaussian;
use candle_core::{DType, Device, Result, Tensor, Var};
use rand_chacha::ChaCha8Rng;

/// Sizes of the DAC networks; `Default` is the paper's (60-256-256-8 and 64-256-256-1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DacNetsConfig {
    /// Observation width including the absorbing flag (default 60).
    pub obs_dim: usize,
    /// Action width (default 4).
    pub action_dim: usize,
    /// Width of both hidden layers of every network (default 256).
    pub hidden: usize,
}

impl Default for DacNetsConfig {
    fn default() -> Self {
        Self { obs_dim: 60, action_dim: 4, hidden: 256 }
    }
}

/// Policy and twin Q networks of single-task DAC, with target copies of both Q networks.
#[derive(Debug, Clone)]
pub struct DacNets {
    config: DacNetsConfig,
    policy: Mlp,
    q1: Mlp,
    q2: Mlp,
}

impl DacNets {
    /// Fresh networks (PyTorch default init from `rng`: policy, Q1, Q2), targets equal to Q1, Q2.
    pub fn new(config: DacNetsConfig, rng: &mut ChaCha8Rng, dtype: DType, device: &Device) -> Result<Self> {
        let DacNetsConfig { obs_dim, action_dim, hidden } = config;
        if obs_dim == 0 || action_dim == 0 || hidden == 0 {
            candle_core::bail!("DAC network sizes must be positive, got {config:?}");
        }
        let relu = Activation::Relu;
        let policy = Mlp::new(rng, &[obs_dim, hidden, hidden, 2 * action_dim], relu, dtype, device)?;
        let mut q1 = Mlp::new(rng, &[obs_dim + action_dim, hidden, hidden, 1], relu, dtype, device)?;
        let mut q2 = Mlp::new(rng, &[obs_dim + action_dim, hidden, hidden, 1], relu, dtype, device)?;
        q1.add_target()?;
        q2.add_target()?;
        Ok(Self { config, policy, q1, q2 })
    }

    /// The sizes.
    pub fn config(&self) -> DacNetsConfig {
        self.config
    }

    /// The deterministic evaluation action `tanh(mean)` for observations `(n, 60)`.
    pub fn mean_action(&self, obs: &Tensor) -> Result<Tensor> {
        SquashedGaussian::from_head_output(&self.policy.forward(obs, Weights::Detached)?)?.deterministic()
    }

    /// A stochastic action from standard-normal noise `eps` `(n, A)`.
    pub fn sample_action(&self, obs: &Tensor, eps: &Tensor) -> Result<Tensor> {
        Ok(SquashedGaussian::from_head_output(&self.policy.forward(obs, Weights::Detached)?)?.rsample(eps)?.action)
    }
}

impl ActorCritic for DacNets {
    fn tasks(&self) -> usize {
        1
    }

    fn action_dim(&self) -> usize {
        self.config.action_dim
    }

    fn obs_dim(&self) -> usize {
        self.config.obs_dim
    }

    fn features(&self, obs: &Tensor, _view: Weights) -> Result<Tensor> {
        Ok(obs.clone())
    }

    fn policy(&self, features: &Tensor, view: Weights) -> Result<SquashedGaussian> {
        SquashedGaussian::from_head_output(&self.policy.forward(features, view)?.unsqueeze(0)?)
    }

    fn policy_head(&self, features: &Tensor, task: usize, view: Weights) -> Result<SquashedGaussian> {
        if task != 0 {
            candle_core::bail!("task {task} out of range: the DAC networks have one task");
        }
        SquashedGaussian::from_head_output(&self.policy.forward(features, view)?)
    }

    fn q_values(&self, features: &Tensor, actions: &Tensor, view: Weights) -> Result<(Tensor, Tensor)> {
        let a = match actions.rank() {
            3 if actions.dim(0)? == 1 => actions.squeeze(0)?,
            2 => actions.clone(),
            _ => candle_core::bail!("the DAC networks have one task: actions must be (n, A) or (1, n, A), got {:?}", actions.dims()),
        };
        // (n, 1) → (1, n): the task dimension of one task.
        let q = |m: &Mlp| m.forward_concat(features, &a, view)?.t();
        Ok((q(&self.q1)?, q(&self.q2)?))
    }

    fn critic_vars(&self) -> Vec<(String, Var)> {
        let mut v = self.q1.vars("q1");
        v.extend(self.q2.vars("q2"));
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    fn policy_vars(&self) -> Vec<(String, Var)> {
        self.policy.vars("policy")
    }

    fn target_tensors(&self) -> Vec<(String, Tensor)> {
        let mut v = self.q1.target_tensors("q1");
        v.extend(self.q2.target_tensors("q2"));
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    fn target_pairs(&self) -> Vec<(Tensor, Tensor)> {
        let online: std::collections::HashMap<String, Tensor> =
            self.critic_vars().into_iter().map(|(n, v)| (n, v.as_tensor().clone())).collect();
        self.target_tensors().into_iter().map(|(n, t)| (online[&n].clone(), t)).collect()
    }

    fn layer_tensors(&self) -> Option<NetworkTensors<'_>> {
        Some(NetworkTensors { trunk: None, policy: self.policy.stack_tensors(), q1: self.q1.stack_tensors(), q2: self.q2.stack_tensors() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn paper_sizes() -> Result<()> {
        let nets = DacNets::new(DacNetsConfig::default(), &mut ChaCha8Rng::seed_from_u64(0), DType::F32, &Device::Cpu)?;
        let count = |v: Vec<(String, Var)>| v.iter().map(|(_, v)| v.elem_count()).sum::<usize>();
        assert_eq!(count(nets.policy_vars()), 60 * 256 + 256 + 256 * 256 + 256 + 256 * 8 + 8);
        assert_eq!(count(nets.critic_vars()), 2 * (64 * 256 + 256 + 256 * 256 + 256 + 256 + 1));
        let obs = Tensor::zeros((3, 60), DType::F32, &Device::Cpu)?;
        assert_eq!(nets.mean_action(&obs)?.dims(), &[3, 4]);
        Ok(())
    }
}
