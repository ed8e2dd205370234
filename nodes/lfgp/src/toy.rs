//! `lfgp toy`: small worked examples of the paper.

use anyhow::Result;
use clap::Subcommand;
use lfgp_learner::six_state::{
    GO_RIGHT_EXPERT, MAIN_EXPERT, Pair, QTable, format_states, go_right_example, off_policy_ail_example, true_return,
};
use std::process::ExitCode;

/// Toy problems.
#[derive(Debug, Subcommand)]
pub enum ToyCommand {
    /// The six-state MDP: off-policy AIL's local maximum, and how LfGP's go-right task breaks it.
    SixState,
}

/// Runs a toy subcommand.
pub fn run(command: ToyCommand) -> Result<ExitCode> {
    match command {
        ToyCommand::SixState => {
            print!("{}", six_state_report());
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn pairs(pairs: &[Pair]) -> String {
    pairs.iter().map(|(s, d)| format!("({s},{d})")).collect::<Vec<_>>().join(" ")
}

fn q_line(q: &QTable) -> String {
    format!("Q(1,5) = {:.4}  Q(1,2) = {:.4}", q.get((1, 5)), q.get((1, 2)))
}

/// The whole report, as printed.
fn six_state_report() -> String {
    let mut out = String::new();
    let mut line = |s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    line("Six-state MDP (paper: \"Local Maximum with Off-Policy AIL\")".into());
    line("  moves: 1→{2,5} 2→{3,6} 3→{4,6} 4→{5,6} 5→{1,5} 6→{1,6}; start 1, horizon 5, no discount".into());
    line("  true reward (never seen by the learner): R(5,5) = +1, R(1,5) = -5, 0 otherwise".into());
    line(format!("  learner's reward: a perfect discriminator for the expert {}: +1 on its pairs, -1 elsewhere", pairs(&MAIN_EXPERT)));
    line("  after each episode: SARSA sweeps over the whole buffer, in stored order, in place, alpha = 0.1,".into());
    line("  until one sweep changes the table by less than 1e-5 in total (at most 5000 sweeps)".into());
    line(String::new());
    let episodes = off_policy_ail_example();
    for (k, e) in episodes.iter().enumerate() {
        line(format!("after episode {} ({}): {}  [stopped at sweep {}]", k + 1, format_states(&e.states), q_line(&e.q), e.last_sweep));
    }
    let dac = &episodes.last().expect("three episodes").q;
    line(String::new());
    line("Q table after the three episodes:".into());
    out_table(&mut line, dac);
    let dac_episode = dac.greedy_episode();
    line(format!(
        "greedy main policy: {}, true return {:+}: the local maximum (skip 2 and 3, exploit (5,5))",
        format_states(&dac_episode),
        true_return(&dac_episode)
    ));
    line(String::new());
    line(format!("LfGP adds the go-right auxiliary task, expert {}, with its own discriminator.", pairs(&GO_RIGHT_EXPERT)));
    line("  Its intention learns on the shared buffer plus its demonstration (LfGP mixes every task's expert".into());
    line("  data into every intention's batch), with +1 on its pairs and -1 elsewhere, so R(5,5) = -1 for it.".into());
    let g = go_right_example(dac);
    line(format!(
        "  go-right values: Q(1,2) = {:.4} > Q(1,5) = {:.4}, Q(2,3) = {:.4} > Q(2,6) = {:.4}, Q(3,4) = {:.4} > Q(3,6) = {:.4}, Q(5,5) = {:.4}",
        g.go_right_q.get((1, 2)),
        g.go_right_q.get((1, 5)),
        g.go_right_q.get((2, 3)),
        g.go_right_q.get((2, 6)),
        g.go_right_q.get((3, 4)),
        g.go_right_q.get((3, 6)),
        g.go_right_q.get((5, 5)),
    ));
    line(format!(
        "episode 4, the scheduler picks go-right: {} (at 4 both moves are unseen, 0 = 0, the first listed wins;",
        format_states(&g.go_right_episode)
    ));
    line("  at 5 go-right avoids the (5,5) the main task exploits)".into());
    line(format!(
        "main task updated on the shared buffer with that episode (no expert rows): {}  [stopped at sweep {}]",
        q_line(&g.main_q),
        g.main_last_sweep
    ));
    line("main Q table with the go-right episode:".into());
    out_table(&mut line, &g.main_q);
    line(format!(
        "greedy main policy: {}, true return {:+}: the expert's trajectory, the optimum; the local maximum is gone",
        format_states(&g.main_episode),
        true_return(&g.main_episode)
    ));
    out
}

fn out_table(line: &mut impl FnMut(String), q: &QTable) {
    for ((s, d), v) in q.entries() {
        line(format!("  Q({s},{d}) = {v:>8.4}"));
    }
}
