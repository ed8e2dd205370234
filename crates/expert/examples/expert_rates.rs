//! Prints the success table of every scripted expert under the reference expert-data protocol
//! (90-step episodes, 120 for Unstack-Stack, success = the environment's latched success), with
//! and without action noise.
//!
//! `cargo run --release -p lfgp-expert --example expert_rates [-- EPISODES [FIRST_SEED]]`

use anyhow::Context;
use lfgp_expert::evaluation::{EpisodeProtocol, run_episodes};
use lfgp_sim::Task;
use std::time::Instant;

/// Episodes per task and noise level unless given on the command line.
const DEFAULT_EPISODES: u32 = 100;
/// Noise levels measured (action standard deviation, action units).
const NOISE_LEVELS: [f32; 2] = [0.0, 0.1];

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let episodes: u32 = args.next().map(|a| a.parse()).transpose().context("EPISODES must be a number")?.unwrap_or(DEFAULT_EPISODES);
    let first_seed: u64 = args.next().map(|a| a.parse()).transpose().context("FIRST_SEED must be a number")?.unwrap_or(0);
    let tasks: Vec<Task> = match args.next() {
        Some(name) => vec![Task::from_name(&name).with_context(|| format!("unknown task '{name}'"))?],
        None => Task::ALL.to_vec(),
    };
    println!("| task | steps | noise 0 | noise 0.1 | mean steps to success (noise 0) |");
    println!("|---|---|---|---|---|");
    let started = Instant::now();
    for task in tasks {
        let protocol = EpisodeProtocol::for_task(task);
        let mut cells = Vec::new();
        let mut mean_steps = 0.0;
        for (k, noise) in NOISE_LEVELS.iter().enumerate() {
            let outcomes = run_episodes(task, episodes, first_seed, *noise)?;
            let successes = outcomes.iter().filter(|o| o.success).count();
            if outcomes.iter().any(|o| !o.actions_valid) {
                anyhow::bail!("{task}: an action was outside [-1, 1] or not finite");
            }
            if k == 0 {
                let steps: Vec<u32> = outcomes.iter().filter_map(|o| o.success_step).collect();
                mean_steps = steps.iter().sum::<u32>() as f64 / steps.len().max(1) as f64;
                let failed: Vec<u64> =
                    outcomes.iter().enumerate().filter(|(_, o)| !o.success).map(|(i, _)| first_seed + i as u64).collect();
                if !failed.is_empty() {
                    eprintln!("{task}: failed seeds (noise 0) {failed:?}");
                }
            }
            cells.push(format!("{:.0}% ({successes}/{episodes})", 100.0 * successes as f64 / episodes as f64));
        }
        println!("| {task} | {} | {} | {} | {mean_steps:.1} |", protocol.steps, cells[0], cells[1]);
    }
    eprintln!("{:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}
