//! The paper's six-state toy MDP ("Local Maximum with Off-Policy AIL"), exactly as the
//! reference script computes it, and the "go-right" auxiliary task that breaks the local
//! maximum ("Breaking Out of Local Maxima with LfGP").
//!
//! States are 1–6 and an action is named by its destination: `(s, s')` goes from s to s'.
//! Allowed moves: 1 → {2, 5}, 2 → {3, 6}, 3 → {4, 6}, 4 → {5, 6}, 5 → {1, 5}, 6 → {1, 6}.
//! The learner never sees the true reward (R(5,5) = +1, R(1,5) = −5, 0 otherwise, horizon 5);
//! it gets a perfect discriminator's AIRL reward instead: +1 for the expert's pairs
//! (1,2), (2,3), (3,4), (4,5), (5,5) and −1 for every other pair.
//!
//! After each episode k the first 5k stored transitions are swept until convergence: each
//! sweep visits the transitions in stored order and updates in place (later updates in the
//! sweep see earlier ones) with the undiscounted SARSA target
//! Q(s,a) += α·(r + Q(s',a') − Q(s,a)) (r alone at an episode's end), α = 0.1, up to 5000
//! sweeps, stopping when the summed |change| of the table over one sweep is below 1e-5. The
//! update order matters: a synchronous sweep gives other numbers (2.44 / 0 after the first
//! episode instead of 2.6999 / 0).

use std::fmt;

/// A state, 1–6.
pub type State = u8;
/// A state-action pair `(s, s')`: from s, go to s'.
pub type Pair = (State, State);

/// Moves from each state, in the order ties are broken (the first listed wins).
pub const MOVES: [(State, [State; 2]); 6] = [(1, [2, 5]), (2, [3, 6]), (3, [4, 6]), (4, [5, 6]), (5, [1, 5]), (6, [1, 6])];

/// Horizon of an episode (actions).
pub const HORIZON: usize = 5;

/// The expert's (optimal) pairs: 1 → 2 → 3 → 4 → 5 → 5.
pub const MAIN_EXPERT: [Pair; 5] = [(1, 2), (2, 3), (3, 4), (4, 5), (5, 5)];

/// The go-right auxiliary task's expert pairs (the paper's D_go-right).
pub const GO_RIGHT_EXPERT: [Pair; 3] = [(1, 2), (2, 3), (3, 4)];

/// The three episodes of the paper's example, as visited states from the start state.
pub const REFERENCE_EPISODES: [[State; HORIZON + 1]; 3] = [[1, 5, 5, 5, 5, 5], [1, 2, 6, 1, 5, 5], [1, 2, 3, 6, 1, 5]];

/// The allowed destinations from `state` (empty for a state outside 1–6).
pub fn moves(state: State) -> &'static [State] {
    MOVES.iter().find(|(s, _)| *s == state).map_or(&[], |(_, m)| m)
}

/// Whether `pair` is a move of the MDP.
pub fn is_move(pair: Pair) -> bool {
    moves(pair.0).contains(&pair.1)
}

/// The true reward of the MDP, which the imitation learner never sees.
pub fn true_reward(pair: Pair) -> f64 {
    match pair {
        (5, 5) => 1.0,
        (1, 5) => -5.0,
        _ => 0.0,
    }
}

/// A perfect discriminator's AIRL reward for the demonstration `expert`: +1 on its pairs,
/// −1 elsewhere.
pub fn discriminator_reward(expert: &[Pair], pair: Pair) -> f64 {
    if expert.contains(&pair) { 1.0 } else { -1.0 }
}

/// One stored transition ((s, a), (s', a')); `next == None` ends the episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transition {
    /// (s, a).
    pub pair: Pair,
    /// (s', a'), the pair taken next in the same episode, or `None` at the episode's end.
    pub next: Option<Pair>,
}

/// The transitions of an episode given by its visited states (`states[0]` is the start), or
/// an error naming the first impossible move.
pub fn episode(states: &[State]) -> Result<Vec<Transition>, SixStateError> {
    let pairs: Vec<Pair> = states.windows(2).map(|w| (w[0], w[1])).collect();
    if let Some(&bad) = pairs.iter().find(|p| !is_move(**p)) {
        return Err(SixStateError::NotAMove { from: bad.0, to: bad.1 });
    }
    Ok(pairs.iter().enumerate().map(|(i, &pair)| Transition { pair, next: pairs.get(i + 1).copied() }).collect())
}

/// The reference buffer: the three episodes of [`REFERENCE_EPISODES`], 15 transitions.
pub fn reference_buffer() -> Vec<Transition> {
    REFERENCE_EPISODES.iter().flat_map(|states| episode(states).expect("reference episodes are moves")).collect()
}

/// Errors of the toy.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SixStateError {
    /// A pair that is not a move of the MDP.
    #[error("({from}, {to}) is not a move of the six-state MDP")]
    NotAMove {
        /// Where the move starts.
        from: State,
        /// Where it goes.
        to: State,
    },
}

/// The action values of the twelve moves, in [`MOVES`] order.
#[derive(Clone, Debug, PartialEq)]
pub struct QTable {
    values: [f64; 12],
}

impl Default for QTable {
    fn default() -> Self {
        QTable { values: [0.0; 12] }
    }
}

impl QTable {
    fn slot(pair: Pair) -> usize {
        let row = MOVES.iter().position(|(s, _)| *s == pair.0).expect("stored pairs are moves");
        row * 2 + MOVES[row].1.iter().position(|&d| d == pair.1).expect("stored pairs are moves")
    }

    /// Q(s, a) of a move.
    ///
    /// # Panics
    /// If `pair` is not one of [`MOVES`] (like indexing out of bounds); [`episode`] checks
    /// pairs before they reach a table.
    pub fn get(&self, pair: Pair) -> f64 {
        self.values[Self::slot(pair)]
    }

    fn set(&mut self, pair: Pair, value: f64) {
        self.values[Self::slot(pair)] = value;
    }

    /// Every move with its value, in [`MOVES`] order.
    pub fn entries(&self) -> Vec<(Pair, f64)> {
        MOVES.iter().flat_map(|(s, ds)| ds.iter().map(move |&d| (*s, d))).map(|p| (p, self.get(p))).collect()
    }

    /// The greedy move from `state` (the first listed move on ties).
    ///
    /// # Panics
    /// If `state` is not 1–6.
    pub fn greedy(&self, state: State) -> State {
        let [a, b] = MOVES.iter().find(|(s, _)| *s == state).expect("state 1-6").1;
        if self.get((state, b)) > self.get((state, a)) { b } else { a }
    }

    /// The greedy episode from state 1: the visited states, `HORIZON` moves.
    pub fn greedy_episode(&self) -> Vec<State> {
        let mut states = vec![1];
        for _ in 0..HORIZON {
            states.push(self.greedy(*states.last().expect("non-empty")));
        }
        states
    }
}

impl fmt::Display for QTable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for ((s, d), v) in self.entries() {
            writeln!(f, "  Q({s},{d}) = {v:>8.4}")?;
        }
        Ok(())
    }
}

/// The sweep settings of the reference script.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepParams {
    /// Step size α (0.1).
    pub alpha: f64,
    /// Stop when one sweep changes the table by less than this in total (1e-5).
    pub tolerance: f64,
    /// Sweeps at most (5000).
    pub max_sweeps: usize,
}

impl Default for SweepParams {
    fn default() -> Self {
        SweepParams { alpha: 0.1, tolerance: 1e-5, max_sweeps: 5000 }
    }
}

/// Sweeps `buffer` in order, in place, until the table converges; returns the 0-based index
/// of the last sweep (the one whose change fell below the tolerance, or the last allowed).
pub fn update_to_convergence(q: &mut QTable, buffer: &[Transition], reward: impl Fn(Pair) -> f64, params: SweepParams) -> usize {
    let mut last = 0;
    for sweep in 0..params.max_sweeps {
        last = sweep;
        let before = q.clone();
        for t in buffer {
            let target = reward(t.pair) + t.next.map_or(0.0, |next| q.get(next));
            let old = q.get(t.pair);
            q.set(t.pair, old + params.alpha * (target - old));
        }
        let change: f64 = q.values.iter().zip(&before.values).map(|(a, b)| (a - b).abs()).sum();
        if change < params.tolerance {
            break;
        }
    }
    last
}

/// The main task's values after one episode of the example.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeResult {
    /// The episode's visited states.
    pub states: Vec<State>,
    /// 0-based index of the sweep at which the update stopped.
    pub last_sweep: usize,
    /// The table after the update.
    pub q: QTable,
}

/// The paper's off-policy AIL example: the main task's values after each of the three
/// episodes, each followed by an update to convergence on the whole buffer so far.
pub fn off_policy_ail_example() -> Vec<EpisodeResult> {
    let buffer = reference_buffer();
    let mut q = QTable::default();
    let reward = |p| discriminator_reward(&MAIN_EXPERT, p);
    (1..=REFERENCE_EPISODES.len())
        .map(|k| {
            let last_sweep = update_to_convergence(&mut q, &buffer[..5 * k], reward, SweepParams::default());
            EpisodeResult { states: REFERENCE_EPISODES[k - 1].to_vec(), last_sweep, q: q.clone() }
        })
        .collect()
}

/// What adding the go-right auxiliary task does after the three episodes.
#[derive(Clone, Debug, PartialEq)]
pub struct GoRightResult {
    /// The go-right intention's values, learned on the shared buffer plus its own
    /// demonstration with the go-right discriminator's reward.
    pub go_right_q: QTable,
    /// The episode the go-right intention acts greedily.
    pub go_right_episode: Vec<State>,
    /// The main task's values after updating on the shared buffer including that episode.
    pub main_q: QTable,
    /// 0-based index of the sweep at which the main update stopped.
    pub main_last_sweep: usize,
    /// The main task's greedy episode afterwards.
    pub main_episode: Vec<State>,
}

/// Continues [`off_policy_ail_example`] with LfGP's go-right auxiliary task.
///
/// The go-right intention learns on the shared buffer (the three episodes) plus its
/// demonstration 1 → 2 → 3 → 4 (LfGP mixes every task's expert data into every intention's
/// batch), rewarded by its own discriminator, so it learns R(5,5) = −1 and has no reason to
/// exploit (5,5). When the scheduler picks it for an episode it acts greedily and walks right:
/// 1 → 2 → 3 → 4 (at 4 neither move was ever seen, 0 = 0, the first listed move 4 → 5 wins),
/// then 5 → 1. That episode joins the shared buffer, and the main task's values, updated on the
/// shared buffer alone (no expert rows, so only the new episode changed), now rank (1,2) above
/// (1,5): the main policy follows the expert and gets the optimal true return of +1.
pub fn go_right_example(main_after_three: &QTable) -> GoRightResult {
    let mut shared = reference_buffer();
    let mut go_right_batch = shared.clone();
    go_right_batch.extend(episode(&[1, 2, 3, 4]).expect("go-right demonstration is moves"));
    let mut go_right_q = QTable::default();
    update_to_convergence(&mut go_right_q, &go_right_batch, |p| discriminator_reward(&GO_RIGHT_EXPERT, p), SweepParams::default());
    let go_right_episode = go_right_q.greedy_episode();
    shared.extend(episode(&go_right_episode).expect("greedy episodes are moves"));
    let mut main_q = main_after_three.clone();
    let main_last_sweep = update_to_convergence(&mut main_q, &shared, |p| discriminator_reward(&MAIN_EXPERT, p), SweepParams::default());
    let main_episode = main_q.greedy_episode();
    GoRightResult { go_right_q, go_right_episode, main_q, main_last_sweep, main_episode }
}

/// The true return of an episode given by its visited states.
pub fn true_return(states: &[State]) -> f64 {
    states.windows(2).map(|w| true_reward((w[0], w[1]))).sum()
}

/// Formats visited states as `1 → 5 → 5`.
pub fn format_states(states: &[State]) -> String {
    states.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(" → ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-10
    }

    #[test]
    fn reference_buffer_is_the_scripts_fifteen_transitions() {
        let b = reference_buffer();
        assert_eq!(b.len(), 15);
        assert_eq!(b[0], Transition { pair: (1, 5), next: Some((5, 5)) });
        assert_eq!(b[4], Transition { pair: (5, 5), next: None });
        assert_eq!(b[7], Transition { pair: (6, 1), next: Some((1, 5)) });
        assert_eq!(b[14], Transition { pair: (1, 5), next: None });
        assert_eq!(episode(&[1, 3]), Err(SixStateError::NotAMove { from: 1, to: 3 }));
    }

    #[test]
    fn off_policy_ail_example_matches_the_reference_script() {
        let r = off_policy_ail_example();
        assert!(close(r[0].q.get((1, 5)), 2.6999151876825147), "{}", r[0].q.get((1, 5)));
        assert_eq!(r[0].q.get((1, 2)), 0.0);
        assert!(close(r[1].q.get((1, 5)), 1.3537396121904326), "{}", r[1].q.get((1, 5)));
        assert!(close(r[1].q.get((1, 2)), 0.34634713775369613), "{}", r[1].q.get((1, 2)));
        assert!(close(r[2].q.get((1, 5)), 0.4852010099048376), "{}", r[2].q.get((1, 5)));
        assert!(close(r[2].q.get((1, 2)), 0.1336424970491385), "{}", r[2].q.get((1, 2)));
        assert_eq!(r[2].last_sweep, 130);
        let table: Vec<(Pair, f64)> = vec![
            ((1, 2), 0.1336),
            ((1, 5), 0.4852),
            ((2, 3), -0.3948),
            ((2, 6), -1.3903),
            ((3, 4), 0.0),
            ((3, 6), -1.3949),
            ((4, 5), 0.0),
            ((4, 6), 0.0),
            ((5, 1), 0.0),
            ((5, 5), 2.2789),
            ((6, 1), -0.3903),
            ((6, 6), 0.0),
        ];
        for ((pair, value), (expected_pair, expected)) in r[2].q.entries().into_iter().zip(table) {
            assert_eq!(pair, expected_pair);
            assert!((value - expected).abs() < 5e-5, "Q{pair:?} = {value}, reference {expected}");
        }
        assert_eq!(r[2].q.greedy_episode(), vec![1, 5, 5, 5, 5, 5], "the local maximum");
        assert_eq!(true_return(&r[2].q.greedy_episode()), -1.0);
    }

    #[test]
    fn a_synchronous_sweep_would_not_reproduce_the_paper() {
        // The in-place order is what gives 2.6999: with targets from the table as it was before
        // the sweep (synchronous, Jacobi), episode 1 gives 2.44.
        let buffer = reference_buffer();
        let mut q = QTable::default();
        for _ in 0..5000 {
            let before = q.clone();
            for t in &buffer[..5] {
                let target = discriminator_reward(&MAIN_EXPERT, t.pair) + t.next.map_or(0.0, |n| before.get(n));
                let old = q.get(t.pair);
                q.set(t.pair, old + 0.1 * (target - old));
            }
            if q.values.iter().zip(&before.values).map(|(a, b)| (a - b).abs()).sum::<f64>() < 1e-5 {
                break;
            }
        }
        assert!((q.get((1, 5)) - 2.44).abs() < 0.01, "{}", q.get((1, 5)));
    }

    #[test]
    fn go_right_removes_the_local_maximum() {
        let r = off_policy_ail_example();
        let g = go_right_example(&r[2].q);
        assert!(g.go_right_q.get((5, 5)) < 0.0, "go-right does not value (5,5)");
        assert_eq!(g.go_right_episode, vec![1, 2, 3, 4, 5, 1]);
        assert!(g.main_q.get((1, 2)) > g.main_q.get((1, 5)));
        assert!(close(g.main_q.get((1, 5)), r[2].q.get((1, 5))), "no new data at (1,5)");
        assert_eq!(g.main_episode, vec![1, 2, 3, 4, 5, 5]);
        assert_eq!(true_return(&g.main_episode), 1.0);
        assert_eq!(true_return(&MAIN_EXPERT.iter().map(|p| p.0).chain([5]).collect::<Vec<_>>()), 1.0);
    }
}
