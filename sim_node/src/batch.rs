//! N environments stepped in parallel on a fixed number of threads: the same code a learner's
//! vectorised actors use. Each environment is independent and deterministic, so a batch gives
//! the same trajectories whatever the thread count.

use crate::env::{EnvConfig, PlayEnv, ResetVariant, StepResult};
use crate::robot::PandaModel;
use crate::{Result, SimError, OBS_DIM};
use rayon::prelude::*;
use std::sync::Arc;

/// A batch of environments with its own thread pool.
pub struct BatchEnv {
    envs: Vec<PlayEnv>,
    pool: rayon::ThreadPool,
}

impl BatchEnv {
    /// `n` environments reset with seeds `seed, seed + 1, …`, stepped on `threads` threads.
    pub fn new(cfg: EnvConfig, n: usize, threads: usize, seed: u64) -> Result<BatchEnv> {
        let model = Arc::new(PandaModel::load()?);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|i| format!("lfgp-sim-{i}"))
            .build()
            .map_err(|e| SimError::Urdf(format!("cannot start {threads} simulation threads: {e}")))?;
        let envs = pool.install(|| (0..n).into_par_iter().map(|i| PlayEnv::with_model(cfg.clone(), model.clone(), seed + i as u64)).collect());
        Ok(BatchEnv { envs, pool })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The environments.
    pub fn envs(&self) -> &[PlayEnv] {
        &self.envs
    }

    /// Resets every environment, environment `i` with `seeds[i]`.
    pub fn reset(&mut self, seeds: &[u64], variant: ResetVariant) -> Vec<[f32; OBS_DIM]> {
        let envs = &mut self.envs;
        self.pool.install(|| envs.par_iter_mut().zip(seeds).map(|(env, seed)| env.reset(*seed, variant)).collect())
    }

    /// Steps environment `i` with `actions[i]`, all in parallel.
    pub fn step(&mut self, actions: &[[f32; 4]]) -> Vec<Result<StepResult>> {
        let envs = &mut self.envs;
        self.pool.install(|| envs.par_iter_mut().zip(actions).map(|(env, action)| env.step(*action)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_match_single_environments_whatever_the_thread_count() {
        let cfg = EnvConfig::default();
        let actions: Vec<[f32; 4]> = (0..3).map(|i| [0.5 - i as f32 * 0.4, 0.3, -0.6, if i == 1 { 1.0 } else { -1.0 }]).collect();
        let mut one = BatchEnv::new(cfg.clone(), 3, 1, 40).unwrap();
        let mut two = BatchEnv::new(cfg.clone(), 3, 2, 40).unwrap();
        for _ in 0..10 {
            let a: Vec<_> = one.step(&actions).into_iter().map(|r| r.unwrap().observation).collect();
            let b: Vec<_> = two.step(&actions).into_iter().map(|r| r.unwrap().observation).collect();
            assert_eq!(a, b);
        }
        let mut single = PlayEnv::new(cfg, 41).unwrap();
        for _ in 0..10 {
            single.step(actions[1]).unwrap();
        }
        assert_eq!(single.observation(), one.envs()[1].observation(), "environment 1 of the batch is seed 41");
        assert!(one.step(&[[f32::NAN, 0.0, 0.0, 0.0], [0.0; 4], [0.0; 4]])[0].is_err());
    }
}
