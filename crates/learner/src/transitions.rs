//! Joining observation and command streams into transitions, per environment, without loss.
//!
//! A transition (s, a, s') of environment `env` needs three messages: the observation with id
//! (episode e, step t), the command answering that id, and the observation (e, t + 1). They come
//! over two topics with no ordering between them (a command can overtake the observation it
//! answers, or arrive after the next one), and a lockstep simulator re-publishes an observation
//! until its command arrives. So the [`TransitionAssembler`] keeps, per environment, the
//! observations and commands of the last few steps keyed by id, drops repeats, and emits a
//! transition as soon as all three parts are there.
//!
//! Nothing is bridged: a transition whose parts did not all arrive within
//! [`AssemblerConfig::window`] steps of the newest observation of its environment is counted in
//! [`GapCounts`] and never guessed. An episode that ends without its truncated observation, a
//! jump in step numbers and a command for an observation never seen are counted too. Each
//! environment is independent, so an actor that stops sending only stops its own transitions.

use std::collections::{BTreeMap, HashMap};

/// Floats of an observation's state and of an action.
pub use lfgp_core::{ACTION_DIM, OBS_DIM as STATE_DIM};

/// One joined transition.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// The environment instance (`StepId.env`).
    pub env: String,
    /// Episode of s.
    pub episode: u64,
    /// Step of s (s' is step + 1).
    pub step: u32,
    /// s.
    pub obs: [f32; STATE_DIM],
    /// a: the command's action, clipped into [-1, 1] as the simulator applied it.
    pub action: [f32; ACTION_DIM],
    /// s'.
    pub next_obs: [f32; STATE_DIM],
    /// The task label of the command (the acting intention or demonstrated task).
    pub task: String,
    /// s' is the episode's last (truncated) observation.
    pub last: bool,
}

/// Transitions that could not be formed, by cause.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct GapCounts {
    /// Observations missing inside an episode (the step numbers jumped).
    pub missing_observations: u64,
    /// Observations whose command never arrived within the window.
    pub missing_commands: u64,
    /// Episodes that ended (a later episode began) without their truncated observation.
    pub unfinished_episodes: u64,
    /// Commands for an observation that was never seen (or arrived after the window).
    pub orphan_commands: u64,
    /// Observations or commands of an episode older than the environment's current one.
    pub stale_messages: u64,
    /// Commands with a non-finite action (the simulator applies zero motion; not learned from).
    pub invalid_commands: u64,
}

impl GapCounts {
    /// Sum of every transition-losing cause.
    pub fn total(&self) -> u64 {
        self.missing_observations
            + self.missing_commands
            + self.unfinished_episodes
            + self.orphan_commands
            + self.stale_messages
            + self.invalid_commands
    }
}

/// Counts per environment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EnvCounts {
    /// Distinct observations received.
    pub observations: u64,
    /// Repeated observations (same id) dropped.
    pub repeated_observations: u64,
    /// Distinct commands received.
    pub commands: u64,
    /// Repeated commands dropped.
    pub repeated_commands: u64,
    /// Transitions emitted.
    pub transitions: u64,
    /// Episodes whose truncated observation was seen.
    pub episodes: u64,
    /// Times the environment started over (a restarted simulator: step 0 again).
    pub restarts: u64,
    /// Commands for steps before the assembler joined the environment's first episode.
    pub before_join: u64,
    /// What was lost.
    pub gaps: GapCounts,
}

/// Settings of the assembler.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AssemblerConfig {
    /// How many steps behind its environment's newest observation a part may still complete a
    /// transition. Lockstep never runs more than one step ahead, so a small window suffices; a
    /// real-time driver at 20 Hz and a 64-step window tolerate 3 s of reordering.
    pub window: u32,
}

impl Default for AssemblerConfig {
    fn default() -> Self {
        AssemblerConfig { window: 64 }
    }
}

#[derive(Default)]
struct EnvState {
    episode: Option<u64>,
    /// Observations of the current episode by step: (state, truncated).
    observations: BTreeMap<u32, ([f32; STATE_DIM], bool)>,
    /// Commands of the current episode by step: (action, task).
    commands: BTreeMap<u32, ([f32; ACTION_DIM], String)>,
    /// Steps whose transition was emitted (kept inside the window to drop repeats).
    done: BTreeMap<u32, ()>,
    /// Observation steps seen in the current episode, from `accounted` on.
    observed: std::collections::BTreeSet<u32>,
    /// Steps below this are settled: used, or counted as lost.
    accounted: u32,
    /// While still in the first episode seen: the step at which this assembler joined it
    /// (`u32::MAX` until its first observation); parts before it are ignored, not lost.
    joined_at: Option<u32>,
    /// Highest observation step seen in the current episode.
    newest: Option<u32>,
    /// The current episode's truncated observation was seen.
    finished: bool,
    counts: EnvCounts,
}

/// Joins observations and commands into [`Transition`]s, per environment.
#[derive(Default)]
pub struct TransitionAssembler {
    config: AssemblerConfig,
    envs: HashMap<String, EnvState>,
}

impl TransitionAssembler {
    /// An assembler with `config`.
    pub fn new(config: AssemblerConfig) -> TransitionAssembler {
        TransitionAssembler { config, envs: HashMap::new() }
    }

    /// Takes an observation; returns the transitions it completes (zero, one or two: the one
    /// ending in it and, when its command came early, none starting from it yet).
    pub fn observe(&mut self, env: &str, episode: u64, step: u32, state: &[f32; STATE_DIM], truncated: bool) -> Vec<Transition> {
        let window = self.config.window;
        let e = self.envs.entry(env.to_string()).or_default();
        if !e.enter_episode(episode, Some(step)) {
            return Vec::new();
        }
        if e.observed.contains(&step) {
            e.counts.repeated_observations += 1;
            return Vec::new();
        }
        if e.joined_at == Some(u32::MAX) {
            e.joined_at = Some(step);
            e.accounted = step;
        }
        if step < e.accounted {
            // Arrived after its step was settled (and counted missing): too late to use.
            e.counts.gaps.stale_messages += 1;
            return Vec::new();
        }
        e.counts.observations += 1;
        e.observed.insert(step);
        e.newest = Some(e.newest.map_or(step, |n| n.max(step)));
        e.observations.insert(step, (*state, truncated));
        if truncated {
            e.finished = true;
            e.counts.episodes += 1;
        }
        let mut out = Vec::new();
        if step > 0 {
            e.try_emit(env, episode, step - 1, &mut out);
        }
        e.try_emit(env, episode, step, &mut out);
        e.expire(window);
        out
    }

    /// Takes a command; returns the transition it completes, if any.
    pub fn command(&mut self, env: &str, episode: u64, step: u32, action: &[f32; ACTION_DIM], task: &str) -> Vec<Transition> {
        let window = self.config.window;
        let e = self.envs.entry(env.to_string()).or_default();
        if !e.enter_episode(episode, None) {
            return Vec::new();
        }
        if e.commands.contains_key(&step) || e.done.contains_key(&step) {
            e.counts.repeated_commands += 1;
            return Vec::new();
        }
        if !action.iter().all(|a| a.is_finite()) {
            e.counts.gaps.invalid_commands += 1;
            e.done.insert(step, ());
            e.observations.remove(&step);
            return Vec::new();
        }
        if e.joined_at.is_some_and(|j| j != u32::MAX && step < j) {
            e.counts.before_join += 1;
            return Vec::new();
        }
        if e.newest.is_some_and(|n| step + window < n) {
            e.counts.gaps.orphan_commands += 1;
            return Vec::new();
        }
        e.counts.commands += 1;
        let clipped = action.map(|a| a.clamp(-1.0, 1.0));
        e.commands.insert(step, (clipped, task.to_string()));
        let mut out = Vec::new();
        e.try_emit(env, episode, step, &mut out);
        e.expire(window);
        out
    }

    /// Counts of one environment.
    pub fn counts(&self, env: &str) -> Option<EnvCounts> {
        self.envs.get(env).map(|e| e.counts)
    }

    /// Environments seen, sorted, with their counts.
    pub fn all_counts(&self) -> Vec<(String, EnvCounts)> {
        let mut v: Vec<_> = self.envs.iter().map(|(k, e)| (k.clone(), e.counts)).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// Gaps summed over every environment.
    pub fn total_gaps(&self) -> GapCounts {
        let mut g = GapCounts::default();
        for e in self.envs.values() {
            let c = e.counts.gaps;
            g.missing_observations += c.missing_observations;
            g.missing_commands += c.missing_commands;
            g.unfinished_episodes += c.unfinished_episodes;
            g.orphan_commands += c.orphan_commands;
            g.stale_messages += c.stale_messages;
            g.invalid_commands += c.invalid_commands;
        }
        g
    }

    /// Transitions emitted over every environment.
    pub fn total_transitions(&self) -> u64 {
        self.envs.values().map(|e| e.counts.transitions).sum()
    }
}

impl EnvState {
    /// Moves to `episode` if it is new; false (and counted) for a message of an older episode.
    /// A restarted environment counts its episodes from 0 again: its first observation (an
    /// older episode at step 0 with nothing seen of that episode yet) starts it afresh.
    fn enter_episode(&mut self, episode: u64, observation_step: Option<u32>) -> bool {
        // Only a restart publishes step 0 again after later steps of the same episode: DDS keeps
        // one writer's samples in order.
        let first_step = observation_step == Some(0);
        let restart = first_step && self.episode.is_some_and(|c| episode < c || (episode == c && self.newest.is_some_and(|n| n > 0)));
        match self.episode {
            Some(_) if restart => {
                self.close_episode();
                self.counts.restarts += 1;
                self.episode = Some(episode);
                true
            }
            Some(current) if episode < current => {
                self.counts.gaps.stale_messages += 1;
                false
            }
            Some(current) if episode == current => true,
            previous => {
                if previous.is_some() {
                    self.close_episode();
                } else if let Some(step) = observation_step {
                    // Joining mid-episode: what came before is not ours to miss.
                    self.accounted = step;
                    self.joined_at = Some(step);
                } else {
                    self.joined_at = Some(u32::MAX);
                }
                self.episode = Some(episode);
                true
            }
        }
    }

    /// Counts what the ending episode left incomplete and clears it.
    fn close_episode(&mut self) {
        if !self.finished {
            self.counts.gaps.unfinished_episodes += 1;
        }
        self.count_incomplete(|_| true);
        if let Some(newest) = self.newest {
            self.settle(newest + 1);
        }
        self.observations.clear();
        self.commands.clear();
        self.done.clear();
        self.observed.clear();
        self.accounted = 0;
        self.joined_at = None;
        self.newest = None;
        self.finished = false;
    }

    /// Counts the incomplete parts at steps selected by `which` as lost.
    fn count_incomplete(&mut self, which: impl Fn(u32) -> bool) {
        for (&step, &(_, truncated)) in &self.observations {
            if which(step) && !truncated && !self.commands.contains_key(&step) {
                self.counts.gaps.missing_commands += 1;
            }
        }
        let joined = self.joined_at.filter(|&j| j != u32::MAX).unwrap_or(0);
        for &step in self.commands.keys() {
            if which(step) && !self.observations.contains_key(&step) {
                if step < joined {
                    self.counts.before_join += 1;
                } else {
                    self.counts.gaps.orphan_commands += 1;
                }
            }
        }
    }

    /// Counts the observations never seen among the steps from `accounted` up to `upto`.
    fn settle(&mut self, upto: u32) {
        if upto <= self.accounted {
            return;
        }
        let seen = self.observed.range(self.accounted..upto).count() as u64;
        self.counts.gaps.missing_observations += u64::from(upto - self.accounted) - seen;
        self.observed.retain(|&s| s >= upto);
        self.accounted = upto;
    }

    fn try_emit(&mut self, env: &str, episode: u64, step: u32, out: &mut Vec<Transition>) {
        let (Some(&(obs, truncated)), Some((action, _)), Some(&(next_obs, last))) =
            (self.observations.get(&step), self.commands.get(&step), self.observations.get(&(step + 1)))
        else {
            return;
        };
        if truncated {
            return; // nothing steps from an episode's last observation
        }
        let action = *action;
        let (_, task) = self.commands.remove(&step).expect("present");
        self.observations.remove(&step);
        self.done.insert(step, ());
        self.counts.transitions += 1;
        out.push(Transition { env: env.to_string(), episode, step, obs, action, next_obs, task, last });
    }

    /// Forgets everything more than `window` steps behind the newest observation, counting
    /// the incomplete parts as lost.
    fn expire(&mut self, window: u32) {
        let Some(newest) = self.newest else { return };
        let Some(limit) = newest.checked_sub(window) else { return };
        // s' of a transition must stay while its s may still complete: keep `limit` itself.
        self.count_incomplete(|s| s < limit);
        self.settle(limit);
        self.observations.retain(|&s, _| s >= limit);
        self.commands.retain(|&s, _| s >= limit);
        self.done.retain(|&s, _| s >= limit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(step: u32) -> [f32; STATE_DIM] {
        std::array::from_fn(|i| step as f32 + i as f32 * 1e-3)
    }

    fn act(step: u32) -> [f32; ACTION_DIM] {
        [step as f32 * 0.01, 0.0, 0.0, -1.0]
    }

    #[test]
    fn lockstep_order_gives_every_transition_once() {
        let mut a = TransitionAssembler::default();
        let mut got = Vec::new();
        for step in 0..=10u32 {
            // Each observation twice, as a lockstep simulator re-publishes it.
            for _ in 0..2 {
                got.extend(a.observe("/a", 0, step, &state(step), step == 10));
            }
            if step < 10 {
                got.extend(a.command("/a", 0, step, &act(step), "reach"));
            }
        }
        assert_eq!(got.len(), 10);
        for (i, t) in got.iter().enumerate() {
            assert_eq!(t.step, i as u32);
            assert_eq!(t.obs, state(i as u32));
            assert_eq!(t.next_obs, state(i as u32 + 1));
            assert_eq!(t.action, act(i as u32));
            assert_eq!(t.last, i == 9);
        }
        let c = a.counts("/a").unwrap();
        assert_eq!(c.gaps, GapCounts::default());
        assert_eq!((c.observations, c.repeated_observations, c.episodes, c.transitions), (11, 11, 1, 10));
    }

    #[test]
    fn reordered_topics_still_join() {
        let mut a = TransitionAssembler::default();
        let mut got = Vec::new();
        // Commands overtake observations, and observation t+1 comes before command t.
        got.extend(a.command("/a", 3, 0, &act(0), "lift"));
        got.extend(a.observe("/a", 3, 0, &state(0), false));
        assert!(got.is_empty());
        got.extend(a.observe("/a", 3, 1, &state(1), false));
        assert_eq!(got.len(), 1);
        got.extend(a.observe("/a", 3, 2, &state(2), true));
        got.extend(a.command("/a", 3, 1, &act(1), "lift"));
        assert_eq!(got.len(), 2);
        assert!(got[1].last && got[1].step == 1 && got[1].episode == 3);
        assert_eq!(a.total_gaps(), GapCounts::default());
    }

    #[test]
    fn environments_are_independent() {
        let mut a = TransitionAssembler::default();
        let mut n = 0;
        for step in 0..5u32 {
            n += a.observe("/a", 0, step, &state(step), false).len();
            n += a.observe("/b", 7, step, &state(step + 100), false).len();
            n += a.command("/b", 7, step, &act(step), "stack").len();
            // /a never sends commands: it stalls only itself.
        }
        assert_eq!(n, 4);
        assert_eq!(a.counts("/b").unwrap().transitions, 4);
        assert_eq!(a.counts("/a").unwrap().transitions, 0);
    }

    #[test]
    fn gaps_are_counted_never_bridged() {
        let mut a = TransitionAssembler::new(AssemblerConfig { window: 4 });
        let mut got = Vec::new();
        for step in [0u32, 1, 2, 5, 6] {
            got.extend(a.observe("/a", 0, step, &state(step), false));
            got.extend(a.command("/a", 0, step, &act(step), "reach"));
        }
        // 0→1, 1→2, 5→6; 2→5 is not a transition.
        assert_eq!(got.iter().map(|t| t.step).collect::<Vec<_>>(), vec![0, 1, 5]);
        // An observation whose command never comes, then the window passes.
        for step in 7..20u32 {
            got.extend(a.observe("/a", 0, step, &state(step), false));
            if step != 9 {
                got.extend(a.command("/a", 0, step, &act(step), "reach"));
            }
        }
        let gaps = a.counts("/a").unwrap().gaps;
        assert_eq!(gaps.missing_observations, 2, "steps 3 and 4, once they left the window");
        assert_eq!(gaps.missing_commands, 1);
        assert!(!got.iter().any(|t| t.step == 9));
        // A new episode before the truncated observation.
        got.extend(a.observe("/a", 1, 0, &state(0), false));
        let gaps = a.counts("/a").unwrap().gaps;
        assert_eq!(gaps.unfinished_episodes, 1);
        // Messages of the old episode are stale now.
        a.command("/a", 0, 30, &act(0), "reach");
        assert_eq!(a.counts("/a").unwrap().gaps.stale_messages, 1);
        a.observe("/a", 0, 31, &state(31), false);
        assert_eq!(a.counts("/a").unwrap().gaps.stale_messages, 2);
    }

    #[test]
    fn joining_mid_episode_is_not_a_loss() {
        let mut a = TransitionAssembler::default();
        let mut n = a.command("/a", 2, 6, &act(6), "reach").len();
        for step in 7..10u32 {
            n += a.observe("/a", 2, step, &state(step), step == 9).len();
            n += a.command("/a", 2, step, &act(step), "reach").len();
        }
        assert_eq!(n, 2);
        // The next episode is complete; leaving it early is a loss again.
        a.observe("/a", 3, 1, &state(1), false);
        a.observe("/a", 4, 0, &state(0), false);
        let c = a.counts("/a").unwrap();
        assert_eq!(c.before_join, 1);
        assert_eq!((c.gaps.missing_observations, c.gaps.unfinished_episodes), (1, 1));
    }

    #[test]
    fn a_restart_within_the_same_episode_number_is_seen() {
        let mut a = TransitionAssembler::default();
        let mut n = 0;
        for step in 0..5u32 {
            n += a.observe("/a", 0, step, &state(step), false).len();
            n += a.command("/a", 0, step, &act(step), "reach").len();
        }
        for step in 0..3u32 {
            n += a.observe("/a", 0, step, &state(step + 50), false).len();
            n += a.command("/a", 0, step, &act(step), "reach").len();
        }
        assert_eq!(n, 4 + 2);
        let c = a.counts("/a").unwrap();
        assert_eq!((c.restarts, c.gaps.unfinished_episodes, c.gaps.missing_commands), (1, 1, 0));
    }

    #[test]
    fn a_restarted_environment_is_picked_up_again() {
        let mut a = TransitionAssembler::default();
        let mut n = 0;
        for episode in [4u64, 5] {
            for step in 0..3u32 {
                n += a.observe("/a", episode, step, &state(step), step == 2).len();
                n += a.command("/a", episode, step, &act(step), "reach").len();
            }
        }
        // The simulator restarts: episode 0 again.
        for step in 0..3u32 {
            n += a.observe("/a", 0, step, &state(step + 10), step == 2).len();
            n += a.command("/a", 0, step, &act(step), "reach").len();
        }
        assert_eq!(n, 6);
        let c = a.counts("/a").unwrap();
        assert_eq!((c.restarts, c.gaps.total()), (1, 0));
    }

    #[test]
    fn bad_actions_are_not_learned_and_big_ones_clipped() {
        let mut a = TransitionAssembler::default();
        a.observe("/a", 0, 0, &state(0), false);
        assert!(a.command("/a", 0, 0, &[f32::NAN, 0.0, 0.0, 0.0], "reach").is_empty());
        assert!(a.observe("/a", 0, 1, &state(1), false).is_empty());
        let t = a.command("/a", 0, 1, &[3.0, -2.0, 0.5, 0.0], "reach");
        assert!(t.is_empty());
        let t = a.observe("/a", 0, 2, &state(2), false);
        assert_eq!(t[0].action, [1.0, -1.0, 0.5, 0.0]);
        assert_eq!(a.counts("/a").unwrap().gaps.invalid_commands, 1);
    }
}
