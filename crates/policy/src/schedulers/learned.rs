//! The learned (Q-table) scheduler of SAC-X as LfGP's reference ran it.
//!
//! The state of a decision is the tuple of tasks chosen before it in the episode, padded with
//! −1 to length 7 (so the first decision's key is seven −1s). Each key holds one value per
//! task, 0 until updated. Choices are Categorical(logits = Q/temperature); the temperature
//! starts at 360, is multiplied by 0.9995 after every decision and never falls below 0.1
//! (reached after 16 373 decisions, about 2.05k episodes).
//!
//! At episode end each decision's Monte-Carlo return G is the discounted (γ = 0.99) sum of the
//! main task's rewards (its discriminator logits) from that decision's step to the end of the
//! episode, i.e. the per-step returns taken every 45 steps, and
//! Q(h, a) ← (1 − τ)·Q(h, a) + τ·G with τ = 0.6.

use super::{DECISIONS_PER_EPISODE, Decision, PERIOD, Scheduler, SchedulerError, check_decision_count, sample_index, task_names};
use lfgp_core::tasks::Task;
use rand::RngCore;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Length of a history key: the decisions that can precede the last one.
pub const HISTORY_KEY_LEN: usize = DECISIONS_PER_EPISODE - 1;

/// A history key: previously chosen task indices, padded with −1.
pub type HistoryKey = [i32; HISTORY_KEY_LEN];

/// The learned scheduler's constants (reference values by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnedParams {
    /// Starting temperature (360).
    pub initial_temperature: f64,
    /// Factor applied after every decision (0.9995).
    pub temperature_decay: f64,
    /// Floor of the temperature (0.1).
    pub min_temperature: f64,
    /// Q-table update rate τ (0.6).
    pub tau: f64,
    /// Discount of the Monte-Carlo returns (0.99).
    pub gamma: f64,
}

impl Default for LearnedParams {
    fn default() -> Self {
        LearnedParams { initial_temperature: 360.0, temperature_decay: 0.9995, min_temperature: 0.1, tau: 0.6, gamma: 0.99 }
    }
}

/// The Q-table scheduler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Learned {
    #[serde(with = "task_names")]
    tasks: Vec<Task>,
    params: LearnedParams,
    temperature: f64,
    /// Sorted entries so the JSON form is deterministic (JSON keys cannot be arrays).
    #[serde(with = "q_entries")]
    q_table: BTreeMap<HistoryKey, Vec<f64>>,
    history: Vec<usize>,
}

impl Learned {
    /// A learned scheduler over `tasks` with an empty (all-zero) Q-table.
    pub fn new(tasks: Vec<Task>, params: LearnedParams) -> Result<Learned, SchedulerError> {
        if tasks.is_empty() {
            return Err(SchedulerError::InvalidParameter("the learned scheduler needs at least one task".into()));
        }
        let valid = params.initial_temperature > 0.0
            && params.min_temperature > 0.0
            && params.temperature_decay > 0.0
            && params.temperature_decay <= 1.0
            && (0.0..=1.0).contains(&params.tau)
            && (0.0..=1.0).contains(&params.gamma);
        if !valid {
            return Err(SchedulerError::InvalidParameter(format!(
                "learned scheduler parameters out of range: {params:?} (temperatures > 0, decay in (0, 1], tau and gamma in [0, 1])"
            )));
        }
        Ok(Learned { tasks, temperature: params.initial_temperature, params, q_table: BTreeMap::new(), history: Vec::new() })
    }

    /// The temperature the next decision uses.
    pub fn temperature(&self) -> f64 {
        self.temperature
    }

    /// The parameters.
    pub fn params(&self) -> &LearnedParams {
        &self.params
    }

    /// The key of a decision taken after `previous` choices (at most 7).
    pub fn key(previous: &[usize]) -> HistoryKey {
        let mut key = [-1; HISTORY_KEY_LEN];
        for (slot, &task) in key.iter_mut().zip(previous) {
            *slot = task as i32;
        }
        key
    }

    /// Q-values of a decision taken after `previous` choices (zeros where never updated).
    pub fn q_values(&self, previous: &[usize]) -> Vec<f64> {
        let mut q = self.q_table.get(&Self::key(previous)).cloned().unwrap_or_default();
        // A hand-edited or foreign checkpoint may hold rows of another length: pad or cut.
        q.resize(self.tasks.len(), 0.0);
        q
    }

    /// The greedy (argmax, lowest index on ties) choice after `previous` choices.
    pub fn greedy(&self, previous: &[usize]) -> usize {
        let q = self.q_values(previous);
        let mut best = 0;
        for (i, &v) in q.iter().enumerate() {
            if v > q[best] {
                best = i;
            }
        }
        best
    }

    /// Entries of the Q-table that have been updated.
    pub fn updated_entries(&self) -> usize {
        self.q_table.len()
    }

    /// Per-step discounted returns of `rewards`: G[t] = r[t] + γ·G[t+1], G past the end = 0.
    pub fn returns(&self, rewards: &[f32]) -> Vec<f64> {
        let mut returns = vec![0.0; rewards.len()];
        let mut next = 0.0;
        for t in (0..rewards.len()).rev() {
            next = rewards[t] as f64 + self.params.gamma * next;
            returns[t] = next;
        }
        returns
    }
}

/// Softmax of `q / temperature`, stabilised by the largest logit.
fn boltzmann(q: &[f64], temperature: f64) -> Vec<f64> {
    let logits: Vec<f64> = q.iter().map(|v| v / temperature).collect();
    let max = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let exp: Vec<f64> = logits.iter().map(|l| (l - max).exp()).collect();
    let sum: f64 = exp.iter().sum();
    exp.iter().map(|e| e / sum).collect()
}

impl Scheduler for Learned {
    fn tasks(&self) -> &[Task] {
        &self.tasks
    }
    fn begin_episode(&mut self) {
        self.history.clear();
    }
    fn choose(&mut self, rng: &mut dyn RngCore) -> Result<Decision, SchedulerError> {
        check_decision_count(&self.history)?;
        let probabilities = boltzmann(&self.q_values(&self.history), self.temperature);
        let index = sample_index(&probabilities, rng);
        self.history.push(index);
        self.temperature = (self.temperature * self.params.temperature_decay).max(self.params.min_temperature);
        Ok(Decision { index, probabilities })
    }
    fn end_episode(&mut self, main_task_rewards: &[f32]) -> Result<(), SchedulerError> {
        let decisions = self.history.len();
        if decisions == 0 {
            return Ok(());
        }
        if (decisions - 1) * PERIOD >= main_task_rewards.len() {
            return Err(SchedulerError::MissingRewards { decisions, steps: main_task_rewards.len() });
        }
        let returns = self.returns(main_task_rewards);
        let n_tasks = self.tasks.len();
        let tau = self.params.tau;
        for k in 0..decisions {
            let key = Self::key(&self.history[..k]);
            let q = self.q_table.entry(key).or_insert_with(|| vec![0.0; n_tasks]);
            q.resize(n_tasks, 0.0);
            let action = self.history[k];
            q[action] = (1.0 - tau) * q[action] + tau * returns[k * PERIOD];
        }
        Ok(())
    }
    fn history(&self) -> &[usize] {
        &self.history
    }
}

/// Serde for the Q-table as a list of `{history, q}` entries.
mod q_entries {
    use super::HistoryKey;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::collections::BTreeMap;

    #[derive(Serialize, Deserialize)]
    struct Entry {
        history: HistoryKey,
        q: Vec<f64>,
    }

    pub fn serialize<S: Serializer>(table: &BTreeMap<HistoryKey, Vec<f64>>, s: S) -> Result<S::Ok, S::Error> {
        table.iter().map(|(k, v)| Entry { history: *k, q: v.clone() }).collect::<Vec<_>>().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<HistoryKey, Vec<f64>>, D::Error> {
        Ok(Vec::<Entry>::deserialize(d)?.into_iter().map(|e| (e.history, e.q)).collect())
    }
}
