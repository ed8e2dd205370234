//! [`OnlineTrainer`]: the part of a training run that turns transitions into updates, for the
//! two methods that learn from their own experience (LfGP and single-task DAC).
//!
//! It owns the learner, the agent's replay buffer, the expert buffers and the expert share of
//! the SAC batch, and counts env steps and owed updates: after `buffer_warmup` env steps every
//! new transition owes `updates_per_step` updates (1 in the reference, which stepped the
//! environment and the learner in one loop). A caller that steps the environment itself runs
//! the owed updates at once (exact reference schedule); a learner fed over DDS runs them as
//! fast as it can and reports how far behind it is.
//!
//! Run checkpoints ([`OnlineTrainer::save`]) hold the learner checkpoint, the replay buffer and
//! the trainer's own counters, so a run restarted from one continues, on the CPU, exactly as
//! if it had never stopped (given the same transitions afterwards).

use crate::error::{LearnerError, Result};
use crate::learner::{DacLearner, DiscBatch, Learner, LearnerConfig, LearnerNetworks, LfgpLearner, NetworkSizes, UpdateMetrics};
use crate::replay::{Batch, ExpertBuffers, ExpertMix, ROW_DIM, ReplayBuffer, sample_sac_batch};
use crate::sac::SacBatch;
use crate::transitions::Transition;
use candle_core::{DType, Device, Tensor};
use lfgp_policy::{ActorCritic as _, ObsNormalizer};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The methods a run can train.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// LfGP: multitask SAC-X intentions with a multitask discriminator.
    Lfgp,
    /// DAC: single-task SAC with a single-task discriminator.
    Dac,
    /// Multitask behavioural cloning.
    MultitaskBc,
    /// Single-task behavioural cloning.
    Bc,
    /// Single-task behavioural cloning with early stopping.
    BcEarlyStop,
}

impl Method {
    /// Every method, in parameter-file spelling.
    pub const NAMES: [&'static str; 5] = ["lfgp", "dac", "multitask_bc", "bc", "bc_early_stop"];

    /// The parameter-file name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Lfgp => "lfgp",
            Method::Dac => "dac",
            Method::MultitaskBc => "multitask_bc",
            Method::Bc => "bc",
            Method::BcEarlyStop => "bc_early_stop",
        }
    }

    /// Parses a parameter-file name.
    pub fn parse(name: &str) -> Result<Method> {
        Ok(match name {
            "lfgp" => Method::Lfgp,
            "dac" => Method::Dac,
            "multitask_bc" => Method::MultitaskBc,
            "bc" => Method::Bc,
            "bc_early_stop" => Method::BcEarlyStop,
            other => return Err(LearnerError::Config(format!("unknown method {other:?}; expected one of {}", Method::NAMES.join(", ")))),
        })
    }

    /// Whether the method learns every task of the main task's list (else only the main task).
    pub fn multitask(self) -> bool {
        matches!(self, Method::Lfgp | Method::MultitaskBc)
    }

    /// Whether the method learns from its own experience (else only from expert data).
    pub fn online(self) -> bool {
        matches!(self, Method::Lfgp | Method::Dac)
    }
}

/// Settings of an [`OnlineTrainer`]; `Default` is the reference's LfGP.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineConfig {
    /// Network sizes (`tasks` is the task-list length for LfGP, 1 for DAC).
    pub sizes: NetworkSizes,
    /// Hyperparameters of the updates.
    pub learner: LearnerConfig,
    /// Index of the main task in the task list (2 for LfGP; 0 for DAC).
    pub main_index: usize,
    /// Rows of every batch (256).
    pub batch_size: usize,
    /// Env steps before the first update (25 000).
    pub buffer_warmup: u64,
    /// Updates owed per env step after the warm-up (1).
    pub updates_per_step: f64,
    /// Replay capacity in transitions (4 M; no overwrite).
    pub replay_capacity: usize,
    /// Share of each discriminator expert batch drawn from final transitions (0.95).
    pub final_proportion: f64,
    /// Draw the discriminator's expert rows uniformly from each task's whole buffer instead
    /// (`final_proportion` unused): the paper's expert-sampling ablation. Off in the reference.
    #[serde(default)]
    pub uniform_expert_sampling: bool,
    /// Initial share of expert rows in each SAC batch (0.1; decays by 0.99999 per update).
    pub expert_rate: f64,
    /// Normalise observations with the expert data's mean and spread before every network
    /// (not in the reference; see `lfgp_policy::obs_norm`). The actor checkpoints carry it.
    pub normalize_obs: bool,
    /// Seed of the networks and of every update's noise.
    pub seed: u64,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            sizes: NetworkSizes::default(),
            learner: LearnerConfig::default(),
            main_index: 2,
            batch_size: crate::replay::BATCH_SIZE,
            buffer_warmup: 25_000,
            updates_per_step: 1.0,
            replay_capacity: crate::replay::REFERENCE_CAPACITY,
            final_proportion: crate::replay::FINAL_SAMPLE_PROPORTION,
            uniform_expert_sampling: false,
            expert_rate: crate::replay::EXPERT_RATE,
            normalize_obs: false,
            seed: 0,
        }
    }
}

/// The learner of either online method.
#[derive(Debug)]
pub enum AnyLearner {
    /// LfGP.
    Lfgp(LfgpLearner),
    /// DAC.
    Dac(DacLearner),
}

/// What the trainer keeps besides the learner and the buffers (`trainer.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainerState {
    /// Method name.
    pub method: String,
    /// Env steps (transitions) taken in.
    pub env_steps: u64,
    /// Episodes whose last transition was taken in.
    pub episodes: u64,
    /// Updates owed and not yet run.
    pub owed_updates: f64,
    /// Expert share of the SAC batch.
    pub expert_mix: Option<ExpertMix>,
    /// Replay stream id of every environment seen.
    pub streams: BTreeMap<String, u32>,
    /// Anything the caller wants carried (e.g. the evaluation schedule), as JSON.
    pub extra: serde_json::Value,
}

/// File names inside a run checkpoint directory.
const LEARNER_DIR: &str = "learner";
const REPLAY_FILE: &str = "replay.bin";
const TRAINER_FILE: &str = "trainer.json";
/// The actor (with the observation normaliser) inside a run checkpoint.
pub const ACTOR_FILE: &str = "actor.safetensors";

/// Turns transitions into LfGP or DAC updates.
pub struct OnlineTrainer {
    config: OnlineConfig,
    learner: AnyLearner,
    replay: ReplayBuffer,
    experts: ExpertBuffers,
    state: TrainerState,
    mix: ExpertMix,
    sac_rows: Batch,
    policy_rows: Batch,
    expert_rows: Batch,
    normalizer: Option<ObsNormalizer>,
    last_metrics: Option<UpdateMetrics>,
}

impl OnlineTrainer {
    /// A fresh run of `method` (LfGP or DAC) with `experts` in task order (one buffer for DAC).
    pub fn new(method: Method, config: OnlineConfig, experts: ExpertBuffers, device: &Device) -> Result<OnlineTrainer> {
        let learner = match method {
            Method::Lfgp => AnyLearner::Lfgp(Learner::new(config.sizes, config.learner, config.seed, DType::F32, device)?),
            Method::Dac => {
                AnyLearner::Dac(Learner::new(NetworkSizes { tasks: 1, ..config.sizes }, config.learner, config.seed, DType::F32, device)?)
            }
            other => return Err(LearnerError::Config(format!("{} learns from expert data only; it has no online trainer", other.name()))),
        };
        let tasks = if method == Method::Dac { 1 } else { config.sizes.tasks };
        if experts.tasks() != tasks {
            return Err(LearnerError::Config(format!("{} needs {tasks} expert buffer(s), got {}", method.name(), experts.tasks())));
        }
        if config.main_index >= tasks {
            return Err(LearnerError::Config(format!("main task index {} is outside the {tasks} task(s)", config.main_index)));
        }
        let valid = config.batch_size > 0
            && config.updates_per_step >= 0.0
            && config.updates_per_step.is_finite()
            && (0.0..=1.0).contains(&config.final_proportion)
            && (0.0..=1.0).contains(&config.expert_rate);
        if !valid {
            return Err(LearnerError::Config(format!(
                "batch_size > 0, a finite updates_per_step ≥ 0, and final_proportion and expert_rate in [0, 1] are needed, got {config:?}"
            )));
        }
        let replay = ReplayBuffer::new(config.replay_capacity).map_err(|e| LearnerError::Config(e.to_string()))?;
        let state = TrainerState { method: method.name().into(), ..TrainerState::default() };
        // Fitted on every expert state (all tasks): a pure function of the expert data, so a
        // resumed run given the same data gets the same map.
        let normalizer = match config.normalize_obs {
            true => {
                let rows = (0..experts.tasks()).flat_map(|t| {
                    let buffer = experts.task(t).buffer();
                    (0..buffer.len()).map(move |i| buffer.obs(i))
                });
                Some(ObsNormalizer::fit(rows).map_err(|e| LearnerError::Config(format!("observation normaliser: {e:#}")))?)
            }
            false => None,
        };
        Ok(OnlineTrainer {
            config,
            learner,
            replay,
            experts,
            state,
            mix: ExpertMix { rate: config.expert_rate, ..ExpertMix::default() },
            sac_rows: Batch::with_capacity(config.batch_size),
            policy_rows: Batch::with_capacity(config.batch_size),
            expert_rows: Batch::with_capacity(config.batch_size * tasks),
            normalizer,
            last_metrics: None,
        })
    }

    /// The method.
    pub fn method(&self) -> Method {
        match self.learner {
            AnyLearner::Lfgp(_) => Method::Lfgp,
            AnyLearner::Dac(_) => Method::Dac,
        }
    }

    /// The settings.
    pub fn config(&self) -> &OnlineConfig {
        &self.config
    }

    /// The learner.
    pub fn learner(&self) -> &AnyLearner {
        &self.learner
    }

    /// Runs the updates on `threads` threads ([`crate::Learner::set_threads`]).
    pub fn set_update_threads(&mut self, threads: usize) {
        match &mut self.learner {
            AnyLearner::Lfgp(l) => l.set_threads(threads),
            AnyLearner::Dac(l) => l.set_threads(threads),
        }
    }

    /// The agent's replay buffer.
    pub fn replay(&self) -> &ReplayBuffer {
        &self.replay
    }

    /// The counters and carried state.
    pub fn state(&self) -> &TrainerState {
        &self.state
    }

    /// Sets the caller's carried JSON (saved with the next checkpoint).
    pub fn set_extra(&mut self, extra: serde_json::Value) {
        self.state.extra = extra;
    }

    /// Updates run so far.
    pub fn updates(&self) -> u64 {
        match &self.learner {
            AnyLearner::Lfgp(l) => l.counters().updates,
            AnyLearner::Dac(l) => l.counters().updates,
        }
    }

    /// Whole updates owed now.
    pub fn owed_updates(&self) -> u64 {
        self.state.owed_updates.floor() as u64
    }

    /// The scalars of the latest update.
    pub fn last_metrics(&self) -> Option<&UpdateMetrics> {
        self.last_metrics.as_ref()
    }

    /// Stores a transition; returns the updates it made owed.
    pub fn add(&mut self, t: &Transition) -> Result<u64> {
        let next = self.state.streams.len() as u32;
        let stream = *self.state.streams.entry(t.env.clone()).or_insert(next);
        let before = self.owed_updates();
        self.replay.push_from(stream, &t.obs, &t.action, &t.next_obs).map_err(|e| LearnerError::Batch(e.to_string()))?;
        if t.last {
            self.replay.end_episode(stream);
            self.state.episodes += 1;
        }
        self.state.env_steps += 1;
        if self.state.env_steps > self.config.buffer_warmup {
            self.state.owed_updates += self.config.updates_per_step;
        }
        self.sync_counters();
        Ok(self.owed_updates() - before)
    }

    fn sync_counters(&mut self) {
        let (steps, episodes) = (self.state.env_steps, self.state.episodes);
        let c = match &mut self.learner {
            AnyLearner::Lfgp(l) => l.counters_mut(),
            AnyLearner::Dac(l) => l.counters_mut(),
        };
        c.env_steps = steps;
        c.episodes = episodes;
    }

    /// Runs one owed update, if any is owed; returns its scalars.
    pub fn update_once(&mut self) -> Result<Option<UpdateMetrics>> {
        if self.state.owed_updates < 1.0 {
            return Ok(None);
        }
        let metrics = match &mut self.learner {
            AnyLearner::Lfgp(l) => Self::update_with(
                l,
                &self.config,
                &self.replay,
                &self.experts,
                &mut self.mix,
                &mut self.sac_rows,
                &mut self.policy_rows,
                &mut self.expert_rows,
                self.normalizer.as_ref(),
            )?,
            AnyLearner::Dac(l) => Self::update_with(
                l,
                &self.config,
                &self.replay,
                &self.experts,
                &mut self.mix,
                &mut self.sac_rows,
                &mut self.policy_rows,
                &mut self.expert_rows,
                self.normalizer.as_ref(),
            )?,
        };
        self.state.owed_updates -= 1.0;
        self.last_metrics = Some(metrics);
        Ok(Some(metrics))
    }

    /// Runs every owed update; returns how many ran.
    pub fn update_owed(&mut self) -> Result<u64> {
        let mut n = 0;
        while self.update_once()?.is_some() {
            n += 1;
        }
        Ok(n)
    }

    #[allow(clippy::too_many_arguments)]
    fn update_with<M: LearnerNetworks>(
        learner: &mut Learner<M>,
        config: &OnlineConfig,
        replay: &ReplayBuffer,
        experts: &ExpertBuffers,
        mix: &mut ExpertMix,
        sac_rows: &mut Batch,
        policy_rows: &mut Batch,
        expert_rows: &mut Batch,
        normalizer: Option<&ObsNormalizer>,
    ) -> Result<UpdateMetrics> {
        let n = config.batch_size;
        let batch_err = |e: crate::replay::ReplayError| LearnerError::Batch(e.to_string());
        // Draw order (fixed, so a resumed run draws the same batches): discriminator policy
        // rows, discriminator expert rows, SAC batch.
        policy_rows.clear();
        expert_rows.clear();
        let rng = learner.noise().rng();
        replay.sample_uniform(n, rng, policy_rows).map_err(batch_err)?;
        if config.uniform_expert_sampling {
            experts.sample_discriminator_batch_uniform(n, rng, expert_rows).map_err(batch_err)?;
        } else {
            experts.sample_discriminator_batch(n, config.final_proportion, rng, expert_rows).map_err(batch_err)?;
        }
        sample_sac_batch(replay, experts, config.main_index, mix, n, rng, sac_rows).map_err(batch_err)?;
        if let Some(norm) = normalizer {
            for rows in [&mut policy_rows.obs, &mut expert_rows.obs, &mut sac_rows.obs, &mut sac_rows.next_obs] {
                norm.apply_rows(rows, ROW_DIM);
            }
        }
        let (dtype, device) = (learner.dtype(), learner.device().clone());
        let up = |v: &[f32], rows: usize, width: usize| -> Result<Tensor> {
            Ok(Tensor::from_slice(v, (rows, width), &device)?.to_dtype(dtype)?)
        };
        let tasks = experts.tasks();
        let mut expert_obs = Vec::with_capacity(tasks);
        let mut expert_action = Vec::with_capacity(tasks);
        for i in 0..tasks {
            expert_obs.push(up(&expert_rows.obs[i * n * ROW_DIM..(i + 1) * n * ROW_DIM], n, ROW_DIM)?);
            expert_action.push(up(&expert_rows.actions[i * n * 4..(i + 1) * n * 4], n, 4)?);
        }
        let disc = DiscBatch {
            policy_obs: up(&policy_rows.obs, n, ROW_DIM)?,
            policy_action: up(&policy_rows.actions, n, 4)?,
            expert_obs,
            expert_action,
        };
        let sac = SacBatch::from_host(&sac_rows.obs, &sac_rows.actions, &sac_rows.next_obs, n, dtype, &device)?;
        learner.update(&sac, &disc)
    }

    /// The discriminator's raw logit of the main task for each (s, a) (`obs`: 59-D states,
    /// `actions`: 4-D, row-major): the rewards the learned scheduler's Monte-Carlo returns use.
    pub fn main_task_rewards(&self, obs: &[f32], actions: &[f32]) -> Result<Vec<f32>> {
        let rows = actions.len() / 4;
        if rows == 0 {
            return Ok(Vec::new());
        }
        if obs.len() != rows * crate::transitions::STATE_DIM || actions.len() != rows * 4 {
            return Err(LearnerError::Batch(format!("{} state values and {} action values are not {rows} rows", obs.len(), actions.len())));
        }
        let mut with_flag = Vec::with_capacity(rows * ROW_DIM);
        for row in obs.chunks_exact(crate::transitions::STATE_DIM) {
            with_flag.extend_from_slice(row);
            with_flag.push(0.0);
        }
        if let Some(norm) = &self.normalizer {
            norm.apply_rows(&mut with_flag, ROW_DIM);
        }
        let main = self.config.main_index;
        let logits = match &self.learner {
            AnyLearner::Lfgp(l) => l.rewards(&SacBatch::from_host(&with_flag, actions, &with_flag, rows, l.dtype(), l.device())?)?,
            AnyLearner::Dac(l) => l.rewards(&SacBatch::from_host(&with_flag, actions, &with_flag, rows, l.dtype(), l.device())?)?,
        };
        let column = if logits.dims2()?.1 == 1 { 0 } else { main };
        Ok(logits.narrow(1, column, 1)?.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?)
    }

    /// The acting networks as safetensors bytes (trunk and policy heads, or DAC's policy
    /// network), the payload of a `PolicyCheckpoint` and a policy node's weight file.
    pub fn actor_safetensors(&self) -> Result<Vec<u8>> {
        actor_safetensors_from(self.tensors_with_normalizer()?)
    }

    /// The acting policy with the learner's current weights and the run's normaliser: the actor
    /// of [`OnlineTrainer::actor_safetensors`], built from the tensors in memory (no
    /// serialisation), so an in-process actor can follow every update.
    pub fn actor(&self) -> Result<lfgp_policy::PolicyActor> {
        let tasks = match &self.learner {
            AnyLearner::Lfgp(l) => l.sizes().tasks,
            AnyLearner::Dac(_) => 1,
        };
        let tensors: std::collections::HashMap<String, Tensor> = actor_tensors(self.tensors_with_normalizer()?).collect();
        lfgp_policy::PolicyActor::from_tensors(&tensors, tasks).map_err(|e| LearnerError::Checkpoint(format!("the actor: {e:#}")))
    }

    /// The networks (`net/…`, one tensor per head) and the discriminator (`disc/…`) plus the
    /// observation normaliser (as `net/obs_norm.*`): no targets or optimizer moments, which the
    /// in-process actor, rebuilt after every update, would only filter out again.
    fn tensors_with_normalizer(&self) -> Result<Vec<(String, Tensor)>> {
        let (networks, disc) = match &self.learner {
            AnyLearner::Lfgp(l) => (l.model().named_tensors()?, l.disc.vars()),
            AnyLearner::Dac(l) => (l.model().named_tensors()?, l.disc.vars()),
        };
        let mut tensors: Vec<(String, Tensor)> = networks.into_iter().map(|(n, t)| (format!("net/{n}"), t)).collect();
        tensors.extend(disc.into_iter().map(|(n, v)| (format!("disc/{n}"), v.as_tensor().clone())));
        if let Some(norm) = &self.normalizer {
            let norm = norm.tensors().map_err(|e| LearnerError::Checkpoint(format!("{e:#}")))?;
            tensors.extend(norm.into_iter().map(|(n, t)| (format!("net/{n}"), t)));
        }
        Ok(tensors)
    }

    /// The observation normaliser of the run, if it normalises.
    pub fn normalizer(&self) -> Option<&ObsNormalizer> {
        self.normalizer.as_ref()
    }

    /// The acting networks and the discriminator (`disc/disc.<i>.*`) as safetensors: what a
    /// policy node with the learned scheduler needs, whose Q-table learns from the main task's
    /// discriminator rewards.
    pub fn actor_and_discriminator_safetensors(&self) -> Result<Vec<u8>> {
        let tensors = self.tensors_with_normalizer()?;
        serialise_sorted(
            tensors
                .into_iter()
                .filter_map(|(name, t)| {
                    let keep = name.starts_with("disc/");
                    match name.strip_prefix("net/").filter(|n| is_actor_tensor(n)) {
                        Some(n) => Some((n.to_string(), t)),
                        None if keep => Some((name, t)),
                        None => None,
                    }
                })
                .collect(),
        )
    }

    /// Writes a run checkpoint into `dir` (learner, replay buffer, trainer state). The new
    /// checkpoint is written beside the old one and swapped in by renames, so a kill at any
    /// moment leaves a complete checkpoint (the old or the new).
    pub fn save(&self, dir: &Path) -> Result<()> {
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| LearnerError::Io { path: p, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let (current, tmp, old) = checkpoint_paths(dir);
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
        }
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        match &self.learner {
            AnyLearner::Lfgp(l) => l.save(&tmp.join(LEARNER_DIR))?,
            AnyLearner::Dac(l) => l.save(&tmp.join(LEARNER_DIR))?,
        }
        self.replay.save(&tmp.join(REPLAY_FILE)).map_err(|e| LearnerError::Checkpoint(e.to_string()))?;
        // The acting policy with its observation normaliser, which the learner's tensors lack:
        // what `lfgp eval` and a policy node load from a run checkpoint.
        std::fs::write(tmp.join(ACTOR_FILE), self.actor_safetensors()?).map_err(io(&tmp))?;
        let mut state = self.state.clone();
        state.expert_mix = Some(self.mix);
        let json = serde_json::to_vec_pretty(&state).map_err(|e| LearnerError::Checkpoint(e.to_string()))?;
        // Written last: its presence marks a complete checkpoint.
        std::fs::write(tmp.join(TRAINER_FILE), json).map_err(io(&tmp))?;
        if current.exists() {
            if old.exists() {
                std::fs::remove_dir_all(&old).map_err(io(&old))?;
            }
            std::fs::rename(&current, &old).map_err(io(&current))?;
        }
        std::fs::rename(&tmp, &current).map_err(io(&tmp))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        Ok(())
    }

    /// The complete run checkpoint in `dir`, if there is one (the current one, or the previous
    /// one when a save was interrupted between its renames).
    pub fn find_checkpoint(dir: &Path) -> Option<PathBuf> {
        let (current, tmp, old) = checkpoint_paths(dir);
        [current, old, tmp].into_iter().find(|p| p.join(TRAINER_FILE).is_file())
    }

    /// Restores the run saved in `dir` (see [`save`](Self::save)) into this trainer, which
    /// must have been built with the same method and sizes. Returns the restored state.
    pub fn restore(&mut self, dir: &Path) -> Result<&TrainerState> {
        let found = Self::find_checkpoint(dir)
            .ok_or_else(|| LearnerError::Checkpoint(format!("{} holds no complete run checkpoint", dir.display())))?;
        let bytes =
            std::fs::read(found.join(TRAINER_FILE)).map_err(|source| LearnerError::Io { path: found.join(TRAINER_FILE), source })?;
        let state: TrainerState =
            serde_json::from_slice(&bytes).map_err(|e| LearnerError::Checkpoint(format!("{}: {e}", found.join(TRAINER_FILE).display())))?;
        if state.method != self.method().name() {
            return Err(LearnerError::Checkpoint(format!("{} is a {} run, not {}", found.display(), state.method, self.method().name())));
        }
        match &mut self.learner {
            AnyLearner::Lfgp(l) => l.restore(&found.join(LEARNER_DIR))?,
            AnyLearner::Dac(l) => l.restore(&found.join(LEARNER_DIR))?,
        }
        self.replay = ReplayBuffer::load(&found.join(REPLAY_FILE)).map_err(|e| LearnerError::Checkpoint(e.to_string()))?;
        self.mix = state.expert_mix.unwrap_or_default();
        self.state = state;
        self.last_metrics = None;
        Ok(&self.state)
    }
}

fn checkpoint_paths(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    (dir.join("checkpoint"), dir.join("checkpoint.tmp"), dir.join("checkpoint.old"))
}

/// The acting tensors among a learner's checkpoint tensors (`net/trunk.*`, `net/policy.*`),
/// renamed without the `net/` prefix and serialised as safetensors.
pub fn actor_safetensors_from(tensors: Vec<(String, Tensor)>) -> Result<Vec<u8>> {
    serialise_sorted(actor_tensors(tensors).collect())
}

/// The acting tensors among `net/…` checkpoint tensors, named without the prefix.
fn actor_tensors(tensors: Vec<(String, Tensor)>) -> impl Iterator<Item = (String, Tensor)> {
    tensors.into_iter().filter_map(|(name, t)| name.strip_prefix("net/").filter(|n| is_actor_tensor(n)).map(|n| (n.to_string(), t)))
}

/// Whether a network tensor belongs to the acting policy: the trunk, the policy heads and the
/// observation normaliser.
fn is_actor_tensor(name: &str) -> bool {
    name.starts_with("trunk.") || name.starts_with("policy.") || name.starts_with("obs_norm.")
}

/// `f32` CPU copies of `tensors`, sorted by name, as safetensors bytes.
fn serialise_sorted(tensors: Vec<(String, Tensor)>) -> Result<Vec<u8>> {
    let mut out: Vec<(String, Tensor)> = tensors
        .into_iter()
        .map(|(n, t)| t.to_dtype(DType::F32).and_then(|t| t.to_device(&Device::Cpu)).map(|t| (n, t)))
        .collect::<std::result::Result<_, _>>()?;
    out.sort_by(|a, b| a.0.cmp(&b.0));
    safetensors::serialize(out, None).map_err(|e| LearnerError::Checkpoint(format!("cannot serialise the actor: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::ExpertBuffer;
    use crate::transitions::{STATE_DIM, Transition};

    fn sizes() -> NetworkSizes {
        NetworkSizes { obs_dim: 60, action_dim: 4, hidden: 16, disc_hidden: 16, tasks: 3, shared_trunk: true }
    }

    fn transition(env: &str, k: u32, last: bool) -> Transition {
        let s = |k: u32| std::array::from_fn::<f32, STATE_DIM, _>(|i| ((k * 7 + i as u32) % 13) as f32 * 0.1);
        Transition {
            env: env.into(),
            episode: 0,
            step: k,
            obs: s(k),
            action: [0.1, -0.2, 0.3, (k % 2) as f32 * 2.0 - 1.0],
            next_obs: s(k + 1),
            task: "reach".into(),
            last,
        }
    }

    fn experts(tasks: usize) -> ExpertBuffers {
        let buffers = (0..tasks)
            .map(|t| {
                let mut b = ReplayBuffer::new(100).unwrap();
                for k in 0..20 {
                    let tr = transition("e", k + t as u32 * 3, k % 10 == 9);
                    b.push(&tr.obs, &tr.action, &tr.next_obs).unwrap();
                    if tr.last {
                        b.end_episode(0);
                    }
                }
                ExpertBuffer::new(b)
            })
            .collect();
        ExpertBuffers::new(buffers).unwrap()
    }

    fn config() -> OnlineConfig {
        OnlineConfig {
            sizes: sizes(),
            main_index: 2,
            batch_size: 8,
            buffer_warmup: 5,
            replay_capacity: 1000,
            seed: 3,
            ..OnlineConfig::default()
        }
    }

    #[test]
    fn updates_start_after_warmup_one_per_step() {
        let mut t = OnlineTrainer::new(Method::Lfgp, config(), experts(3), &Device::Cpu).unwrap();
        for k in 0..5 {
            assert_eq!(t.add(&transition("/a", k, false)).unwrap(), 0);
        }
        assert_eq!(t.add(&transition("/a", 5, false)).unwrap(), 1);
        assert_eq!(t.update_owed().unwrap(), 1);
        assert_eq!(t.updates(), 1);
        assert!(t.last_metrics().unwrap().sac.critic_loss.is_finite());
        let mut half = OnlineConfig { updates_per_step: 0.5, ..config() };
        half.buffer_warmup = 0;
        let mut t = OnlineTrainer::new(Method::Lfgp, half, experts(3), &Device::Cpu).unwrap();
        let owed: u64 = (0..6).map(|k| t.add(&transition("/a", k, false)).unwrap()).sum();
        assert_eq!(owed, 3);
    }

    #[test]
    fn resumed_run_continues_bit_for_bit() {
        let dir_scratch = lfgp_test_support::scratch("trainer-resume");
        let dir = dir_scratch.path().join("trainer-resume");
        // With the observation normaliser, which a resumed run fits again from the same data.
        let config = || OnlineConfig { normalize_obs: true, ..config() };
        let steps: Vec<Transition> = (0..30).map(|k| transition(if k % 2 == 0 { "/a" } else { "/b" }, k, k % 10 == 9)).collect();
        let mut straight = OnlineTrainer::new(Method::Lfgp, config(), experts(3), &Device::Cpu).unwrap();
        for t in &steps {
            straight.add(t).unwrap();
            straight.update_owed().unwrap();
        }
        let mut first = OnlineTrainer::new(Method::Lfgp, config(), experts(3), &Device::Cpu).unwrap();
        for t in &steps[..15] {
            first.add(t).unwrap();
            first.update_owed().unwrap();
        }
        first.save(&dir).unwrap();
        first.save(&dir).unwrap(); // a second save replaces the first cleanly
        let (current, _, _) = checkpoint_paths(&dir);
        let saved_actor = std::fs::read(current.join(ACTOR_FILE)).unwrap();
        assert_eq!(saved_actor, first.actor_safetensors().unwrap());
        drop(first);
        let mut resumed = OnlineTrainer::new(Method::Lfgp, config(), experts(3), &Device::Cpu).unwrap();
        resumed.restore(&dir).unwrap();
        assert_eq!(resumed.state().env_steps, 15);
        for t in &steps[15..] {
            resumed.add(t).unwrap();
            resumed.update_owed().unwrap();
        }
        assert_eq!(resumed.updates(), straight.updates());
        assert_eq!(resumed.actor_safetensors().unwrap(), straight.actor_safetensors().unwrap());
        assert_eq!(resumed.last_metrics().unwrap(), straight.last_metrics().unwrap());
    }

    #[test]
    fn dac_trains_and_mismatches_are_refused() {
        let cfg = OnlineConfig { main_index: 0, ..config() };
        let mut t = OnlineTrainer::new(Method::Dac, cfg, experts(1), &Device::Cpu).unwrap();
        for k in 0..8 {
            t.add(&transition("/a", k, false)).unwrap();
        }
        assert_eq!(t.update_owed().unwrap(), 3);
        assert!(!t.actor_safetensors().unwrap().is_empty());
        assert!(OnlineTrainer::new(Method::Dac, cfg, experts(3), &Device::Cpu).is_err());
        assert!(OnlineTrainer::new(Method::Bc, cfg, experts(1), &Device::Cpu).is_err());
        assert!(OnlineTrainer::new(Method::Lfgp, OnlineConfig { main_index: 5, ..config() }, experts(3), &Device::Cpu).is_err());
        let dir_scratch = lfgp_test_support::scratch("trainer-mismatch");
        let dir = dir_scratch.path().join("trainer-mismatch");
        t.save(&dir).unwrap();
        let mut lfgp = OnlineTrainer::new(Method::Lfgp, config(), experts(3), &Device::Cpu).unwrap();
        assert!(lfgp.restore(&dir).is_err());
        assert!(lfgp.restore(&dir.join("nothing")).is_err());
    }

    #[test]
    fn policy_nodes_compute_the_same_main_task_rewards_from_a_checkpoint() {
        let rows: Vec<Transition> = (0..5).map(|k| transition("/a", k, false)).collect();
        let obs: Vec<f32> = rows.iter().flat_map(|r| r.obs).collect();
        let actions: Vec<f32> = rows.iter().flat_map(|r| r.action).collect();
        let mut plain_rewards = Vec::new();
        for normalize_obs in [false, true] {
            let t = OnlineTrainer::new(Method::Lfgp, OnlineConfig { normalize_obs, ..config() }, experts(3), &Device::Cpu).unwrap();
            assert_eq!(t.normalizer().is_some(), normalize_obs);
            let expected = t.main_task_rewards(&obs, &actions).unwrap();
            let bytes = t.actor_and_discriminator_safetensors().unwrap();
            let reward = lfgp_policy::MainTaskReward::from_safetensors(&bytes, 2).unwrap().expect("the discriminator is in the checkpoint");
            for (r, e) in rows.iter().zip(&expected) {
                let got = reward.reward(&r.obs, &r.action);
                assert!((got - e).abs() < 1e-4 * (1.0 + e.abs()), "normalize_obs {normalize_obs}: {got} vs {e}");
            }
            // The actor still loads from the same bytes, with the normaliser when the run has one;
            // a plain actor checkpoint has no discriminator.
            let actor = lfgp_policy::PolicyActor::from_safetensors(&bytes, 3).unwrap();
            assert_eq!(actor.normalizer(), t.normalizer());
            let plain = lfgp_policy::PolicyActor::from_safetensors(&t.actor_safetensors().unwrap(), 3).unwrap();
            assert_eq!(plain.normalizer(), t.normalizer());
            assert!(lfgp_policy::MainTaskReward::from_safetensors(&t.actor_safetensors().unwrap(), 2).unwrap().is_none());
            assert!(lfgp_policy::MainTaskReward::from_safetensors(&bytes, 7).is_err());
            if normalize_obs {
                // Same seed, same weights: only the normaliser differs, and it is applied.
                assert!(
                    expected.iter().zip(&plain_rewards).any(|(a, b): (&f32, &f32)| (a - b).abs() > 1e-3),
                    "{expected:?} vs {plain_rewards:?}"
                );
            } else {
                plain_rewards = expected;
            }
        }
    }

    #[test]
    fn method_names_round_trip() {
        for name in Method::NAMES {
            assert_eq!(Method::parse(name).unwrap().name(), name);
        }
        assert!(Method::parse("ppo").is_err());
    }
}
