//! How close a trained actor's reach head gets to the blue block, episode by episode.
//!
//! `cargo run --release -p lfgp-learner-node --example reach_trace -- ACTOR.safetensors [EPISODES]`
//!
//! Runs the reach head deterministically (tanh of the mean) for 90-step episodes of the quick
//! start's reach resets and prints, per episode, the closest tool–block distance, the longest run
//! of steps inside the 1.5 cm success radius (success needs 12) and, every 10 steps, the distance
//! and the block-minus-tool offset. It tells apart a policy that never approaches, one that
//! approaches and drifts away, and one that stalls just outside the radius.

use anyhow::{Context as _, Result};
use lfgp_policy::PolicyActor;
use lfgp_sim::layout::BLUE_REL_EE;
use lfgp_sim::tasks::task_list;
use lfgp_sim::{EnvConfig, PlayEnv, ResetVariant, Task};

const EPISODE_STEPS: u32 = 90;
const SUCCESS_RADIUS: f32 = 0.015;

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let path = args.next().context("usage: reach_trace ACTOR.safetensors [EPISODES]")?;
    let episodes: u64 = args.next().map(|n| n.parse()).transpose().context("EPISODES must be a number")?.unwrap_or(20);
    let tasks = task_list(Task::Reach);
    let head = tasks.iter().position(|&t| t == Task::Reach).expect("reach is in its own task list");
    let actor = PolicyActor::load(std::path::Path::new(&path), tasks.len())?;
    let mut env = PlayEnv::new(EnvConfig { tasks, episode_steps: EPISODE_STEPS, ..EnvConfig::default() }, 0)?;
    let mut holds = 0;
    for episode in 0..episodes {
        let mut obs = env.reset(1000 + episode, ResetVariant::of_main_task(Task::Reach));
        let (mut closest, mut run, mut longest) = (f32::MAX, 0, 0);
        let mut trace = String::new();
        for step in 0..EPISODE_STEPS {
            obs = env.step(actor.mean_action(&obs, head)?)?.observation;
            let rel = &obs[BLUE_REL_EE];
            let d = rel.iter().map(|x| x * x).sum::<f32>().sqrt();
            closest = closest.min(d);
            run = if d < SUCCESS_RADIUS { run + 1 } else { 0 };
            longest = longest.max(run);
            if step % 10 == 9 {
                trace += &format!(" {:.1}({:+.1},{:+.1},{:+.1})", d * 100.0, rel[0] * 100.0, rel[1] * 100.0, rel[2] * 100.0);
            }
        }
        holds += usize::from(longest >= 12);
        println!(
            "episode {episode}: closest {:.1} cm, longest run inside 1.5 cm {longest} steps; every 10 steps, cm (block - tool):{trace}",
            closest * 100.0
        );
    }
    println!("{holds}/{episodes} episodes held 12 steps inside 1.5 cm");
    Ok(())
}
