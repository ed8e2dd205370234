//! Behavioural cloning baselines: multitask BC, single-task BC, and BC with early stopping.
//!
//! The paper's objective is a squared error between the deterministic policy output and the
//! expert action, per task, summed over tasks:
//! L = Σ_tasks MSE(tanh(μ_task(s)), a) over a batch from that task's expert buffer. Each task's
//! term is the mean over its batch rows and action dimensions (PyTorch's default `mse_loss`),
//! and the terms are summed, so one task's weight does not depend on the number of tasks.
//!
//! - Multitask BC trains [`lfgp_policy::MultitaskActorCritic`]: the shared trunk and every policy
//!   head (the Q heads are unused and stay as initialised). The network is the one LfGP serves,
//!   so the policy node runs a BC policy unchanged.
//! - Single-task BC trains the policy of [`lfgp_policy::DacNets`] on the main task's buffer.
//! - Both use the paper's BC settings ([`BcConfig::default`]): batch 256 per task, AdamW with
//!   learning rate 1e-5 and weight decay 1e-2, the same number of updates as LfGP and DAC (2 M,
//!   4 M for Insert) and evaluation every 100k updates ([`BcLearner::train`]).
//! - Early stopping ([`BcLearner::train_early_stopping`]): every expert buffer is split 70 % /
//!   30 % into train and validation transitions; training runs in full epochs over the training
//!   transitions and stops once the validation loss has not improved for 100 epochs; the
//!   weights of the best validation epoch are restored.
//!
//! Each task's batch goes through the trunk and that task's head only
//! ([`ActorCritic::policy_head`]), in the loss and in the early-stopping validation loss alike.

use crate::error::{LearnerError, Result};
use crate::optimizer::{Adam, AdamConfig};
use crate::replay::{ACTION_DIM, Batch, ExpertBuffers, ROW_DIM};
use candle_core::{DType, Device, Tensor, Var};
use lfgp_policy::{ActorCritic, Weights};
use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// BC hyperparameters; `Default` is the paper's table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BcConfig {
    /// Rows per task per update (256).
    pub batch_size: usize,
    /// AdamW learning rate (1e-5).
    pub lr: f64,
    /// AdamW decoupled weight decay (1e-2).
    pub weight_decay: f64,
    /// Updates of a full run (2 M; 4 M for Insert), as for LfGP and DAC.
    pub total_updates: u64,
    /// Updates between evaluations (100k), as for LfGP and DAC; a run also ends with one.
    /// 0: only at the end.
    pub eval_every: u64,
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig { batch_size: 256, lr: 1e-5, weight_decay: 1e-2, total_updates: 2_000_000, eval_every: 100_000 }
    }
}

/// Early-stopping settings; `Default` is the paper's ablation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EarlyStopping {
    /// Share of each expert buffer used for training (0.7); the rest validates.
    pub train_fraction: f64,
    /// Epochs without a validation improvement before stopping (100).
    pub patience: usize,
    /// Stop after this many epochs at most, whatever the validation loss does.
    pub max_epochs: usize,
}

impl Default for EarlyStopping {
    fn default() -> Self {
        EarlyStopping { train_fraction: 0.7, patience: 100, max_epochs: 100_000 }
    }
}

/// What an early-stopped run did.
#[derive(Clone, Debug, PartialEq)]
pub struct EarlyStoppingReport {
    /// Validation loss after every epoch (index 0 = after the first epoch).
    pub validation_losses: Vec<f64>,
    /// The epoch (0-based) whose weights were kept.
    pub best_epoch: usize,
    /// Its validation loss.
    pub best_validation_loss: f64,
    /// Whether it stopped for lack of improvement (rather than at `max_epochs`).
    pub stopped_early: bool,
    /// Updates done.
    pub updates: u64,
}

/// A BC learner over any actor-critic network (its policy part).
pub struct BcLearner<N: ActorCritic> {
    net: N,
    optimizer: Adam,
    config: BcConfig,
    updates: u64,
    dtype: DType,
    device: Device,
}

impl<N: ActorCritic> BcLearner<N> {
    /// A learner training `net`'s policy heads and, if it has one, its shared trunk.
    pub fn new(net: N, config: BcConfig) -> Result<Self> {
        if config.batch_size == 0 || config.lr < 0.0 || config.weight_decay < 0.0 {
            return Err(LearnerError::Config(format!("BC needs batch_size > 0, lr >= 0 and weight_decay >= 0, got {config:?}")));
        }
        if net.obs_dim() != ROW_DIM || net.action_dim() != ACTION_DIM {
            return Err(LearnerError::Config(format!(
                "BC trains on {ROW_DIM}-D rows and {ACTION_DIM}-D actions; the network has {} and {}",
                net.obs_dim(),
                net.action_dim()
            )));
        }
        let vars = Self::trained_vars(&net);
        let first = vars.first().ok_or_else(|| LearnerError::Config("the network has no policy variables".into()))?;
        let (dtype, device) = (first.1.dtype(), first.1.device().clone());
        let optimizer = Adam::new(vars, AdamConfig::adamw(config.lr, config.weight_decay))?;
        Ok(BcLearner { net, optimizer, config, updates: 0, dtype, device })
    }

    /// The variables BC trains: the policy heads and the shared trunk (`trunk.*`), if any.
    pub fn trained_vars(net: &N) -> Vec<(String, Var)> {
        let mut vars = net.policy_vars();
        vars.extend(net.critic_vars().into_iter().filter(|(name, _)| name.starts_with("trunk.")));
        vars
    }

    /// The network.
    pub fn net(&self) -> &N {
        &self.net
    }

    /// The network, giving up the learner.
    pub fn into_net(self) -> N {
        self.net
    }

    /// Updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The settings.
    pub fn config(&self) -> &BcConfig {
        &self.config
    }

    fn upload(&self, values: &[f32], width: usize) -> Result<Tensor> {
        let rows = values.len() / width;
        Ok(Tensor::from_slice(values, (rows, width), &Device::Cpu)?.to_dtype(self.dtype)?.to_device(&self.device)?)
    }

    /// The BC loss of one batch per task (`batches[i]` from task i's expert data), through the
    /// weights `view`: Σ_i mean((tanh(μ_i(s)) − a)²). With several tasks whose batches have the
    /// same length (every update's), the trunk runs once over all their rows and the stacked
    /// heads once over every task's own rows; otherwise task by task, each batch through its
    /// own head only.
    pub fn loss(&self, batches: &[Batch], view: Weights) -> Result<Tensor> {
        if batches.len() != self.net.tasks() {
            return Err(LearnerError::Batch(format!("{} task batches for a {}-task network", batches.len(), self.net.tasks())));
        }
        if let Some(task) = batches.iter().position(|b| b.is_empty()) {
            return Err(LearnerError::Batch(format!("the batch of task {task} is empty")));
        }
        let rows = batches[0].len();
        if batches.len() > 1 && batches.iter().all(|b| b.len() == rows) {
            let t = batches.len();
            let obs: Vec<f32> = batches.iter().flat_map(|b| b.obs.iter().copied()).collect();
            let actions: Vec<f32> = batches.iter().flat_map(|b| b.actions.iter().copied()).collect();
            let features = self.net.features(&self.upload(&obs, ROW_DIM)?, view)?;
            let features = features.reshape((t, rows, features.dim(1)?))?;
            let predicted = self.net.policy(&features, view)?.deterministic()?;
            let action = self.upload(&actions, ACTION_DIM)?.reshape((t, rows, ACTION_DIM))?;
            return Ok(((predicted - action)?.sqr()?.sum_all()? / (rows * ACTION_DIM) as f64)?);
        }
        let mut total: Option<Tensor> = None;
        for (task, batch) in batches.iter().enumerate() {
            let obs = self.upload(&batch.obs, ROW_DIM)?;
            let action = self.upload(&batch.actions, ACTION_DIM)?;
            let features = self.net.features(&obs, view)?;
            // Only this task's head: the others' outputs would be thrown away.
            let predicted = self.net.policy_head(&features, task, view)?.deterministic()?;
            let term = (predicted - action)?.sqr()?.mean_all()?;
            total = Some(match total {
                None => term,
                Some(t) => (t + term)?,
            });
        }
        total.ok_or_else(|| LearnerError::Batch("no task batches".into()))
    }

    fn check_tasks(&self, experts: &ExpertBuffers) -> Result<()> {
        if experts.tasks() != self.net.tasks() {
            return Err(LearnerError::Config(format!("{} expert buffers for a {}-task network", experts.tasks(), self.net.tasks())));
        }
        Ok(())
    }

    fn step(&mut self, batches: &[Batch]) -> Result<f64> {
        let loss = self.loss(batches, Weights::Online)?;
        let grads = loss.backward()?;
        self.optimizer.step(&grads)?;
        self.updates += 1;
        Ok(loss.to_dtype(DType::F64)?.to_scalar::<f64>()?)
    }

    /// One update on `batch_size` rows per task drawn uniformly (with replacement) from
    /// `experts`; returns the loss before the step.
    pub fn update<R: Rng + ?Sized>(&mut self, experts: &ExpertBuffers, rng: &mut R) -> Result<f64> {
        self.check_tasks(experts)?;
        let mut batches = vec![Batch::default(); experts.tasks()];
        for (task, batch) in batches.iter_mut().enumerate() {
            experts
                .task(task)
                .buffer()
                .sample_uniform(self.config.batch_size, rng, batch)
                .map_err(|e| LearnerError::Batch(e.to_string()))?;
        }
        self.step(&batches)
    }

    /// Runs updates up to `config.total_updates`, calling `on_update(updates, loss)` after each
    /// (a progress bar's hook) and `on_eval(updates, net)` after every `config.eval_every`
    /// updates (the cadence of LfGP and DAC; 0: none) and after the last update, as an LfGP
    /// run ends with an evaluation. Returns the last loss.
    pub fn train<R: Rng + ?Sized>(
        &mut self,
        experts: &ExpertBuffers,
        rng: &mut R,
        mut on_update: impl FnMut(u64, f64),
        mut on_eval: impl FnMut(u64, &N) -> Result<()>,
    ) -> Result<f64> {
        let mut loss = f64::NAN;
        // Nothing new to evaluate until an update runs (a resumed learner may already be done).
        let mut evaluated = true;
        while self.updates < self.config.total_updates {
            loss = self.update(experts, rng)?;
            on_update(self.updates, loss);
            evaluated = self.config.eval_every > 0 && self.updates.is_multiple_of(self.config.eval_every);
            if evaluated {
                on_eval(self.updates, &self.net)?;
            }
        }
        // A run whose length is no multiple of the cadence (or without one) ends evaluated too.
        if !evaluated {
            on_eval(self.updates, &self.net)?;
        }
        Ok(loss)
    }

    /// The loss over the given transitions of each task (`indices[i]` into task i's buffer),
    /// without gradients, each task's term the mean over all its rows.
    pub fn dataset_loss(&self, experts: &ExpertBuffers, indices: &[Vec<usize>]) -> Result<f64> {
        const CHUNK: usize = 4096;
        self.check_tasks(experts)?;
        let mut total = 0.0;
        for (task, rows) in indices.iter().enumerate() {
            if rows.is_empty() {
                return Err(LearnerError::Batch(format!("no transitions of task {task} to evaluate")));
            }
            let mut sum = 0.0;
            for chunk in rows.chunks(CHUNK) {
                let mut batch = Batch::with_capacity(chunk.len());
                for &i in chunk {
                    experts.task(task).buffer().copy_into(i, &mut batch);
                }
                let obs = self.upload(&batch.obs, ROW_DIM)?;
                let action = self.upload(&batch.actions, ACTION_DIM)?;
                let features = self.net.features(&obs, Weights::Detached)?;
                let predicted = self.net.policy_head(&features, task, Weights::Detached)?.deterministic()?;
                let squared = (predicted - action)?.sqr()?.sum_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
                sum += squared;
            }
            total += sum / (rows.len() * ACTION_DIM) as f64;
        }
        Ok(total)
    }

    /// BC with early stopping (see the module docs), calling `on_epoch(epoch, validation_loss)`
    /// after each epoch. The split and the epoch order come from `rng`. Each epoch has
    /// ⌈(largest training split)/batch⌉ updates; every task's batches run through fresh
    /// shuffles of its training split (smaller splits wrap around).
    pub fn train_early_stopping<R: Rng + ?Sized>(
        &mut self,
        experts: &ExpertBuffers,
        params: EarlyStopping,
        rng: &mut R,
        mut on_epoch: impl FnMut(usize, f64),
    ) -> Result<EarlyStoppingReport> {
        self.check_tasks(experts)?;
        if !(params.train_fraction > 0.0 && params.train_fraction < 1.0) || params.max_epochs == 0 {
            return Err(LearnerError::Config(format!(
                "early stopping needs a train fraction in (0, 1) and max_epochs > 0, got {params:?}"
            )));
        }
        let mut train = Vec::new();
        let mut validation = Vec::new();
        for task in 0..experts.tasks() {
            let n = experts.task(task).len();
            let mut order: Vec<usize> = (0..n).collect();
            order.shuffle(rng);
            let n_train = (params.train_fraction * n as f64) as usize;
            if n_train == 0 || n_train == n {
                return Err(LearnerError::Config(format!(
                    "task {task} has {n} expert transitions: too few for a {} / {} split",
                    params.train_fraction,
                    1.0 - params.train_fraction
                )));
            }
            validation.push(order.split_off(n_train));
            train.push(order);
        }
        let b = self.config.batch_size;
        let batches_per_epoch = train.iter().map(|t| t.len().div_ceil(b)).max().unwrap_or(1);
        let vars = Self::trained_vars(&self.net);
        let snapshot = |vars: &[(String, Var)]| -> Result<Vec<Tensor>> { vars.iter().map(|(_, v)| Ok(v.as_tensor().copy()?)).collect() };
        let mut best = (f64::INFINITY, 0usize, snapshot(&vars)?);
        let mut losses = Vec::new();
        let mut stopped_early = false;
        for epoch in 0..params.max_epochs {
            let streams: Vec<Vec<usize>> = train
                .iter()
                .map(|split| {
                    let mut stream = Vec::with_capacity(batches_per_epoch * b);
                    while stream.len() < batches_per_epoch * b {
                        let mut pass = split.clone();
                        pass.shuffle(rng);
                        stream.extend(pass);
                    }
                    stream.truncate(batches_per_epoch * b);
                    stream
                })
                .collect();
            for j in 0..batches_per_epoch {
                let mut batches = vec![Batch::default(); experts.tasks()];
                for (task, batch) in batches.iter_mut().enumerate() {
                    for &i in &streams[task][j * b..(j + 1) * b] {
                        experts.task(task).buffer().copy_into(i, batch);
                    }
                }
                self.step(&batches)?;
            }
            let loss = self.dataset_loss(experts, &validation)?;
            losses.push(loss);
            on_epoch(epoch, loss);
            if loss < best.0 {
                best = (loss, epoch, snapshot(&vars)?);
            } else if epoch - best.1 >= params.patience {
                stopped_early = true;
                break;
            }
        }
        for ((_, var), value) in vars.iter().zip(&best.2) {
            var.set(value)?;
        }
        Ok(EarlyStoppingReport {
            validation_losses: losses,
            best_epoch: best.1,
            best_validation_loss: best.0,
            stopped_early,
            updates: self.updates,
        })
    }
}

#[cfg(test)]
mod tests;
