//! Prints one expert episode step by step, to see where an expert loses time or fails: the
//! running skill, the tool, the blue block's position and yaw, the finger reading and the
//! task's latched success.
//!
//! `cargo run --release -p lfgp-expert --example expert_trace -- TASK SEED [NOISE]`

use anyhow::Context;
use lfgp_expert::evaluation::EpisodeProtocol;
use lfgp_expert::expert_for;
use lfgp_expert::scene_view::SceneView;
use lfgp_sim::{PlayEnv, Task};

/// Mixed into the episode seed to seed the expert's noise, as `evaluation::run_episodes` does.
const NOISE_SEED_MIX: u64 = 0x9E37_79B9_7F4A_7C15;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let name = args.next().context("usage: expert_trace TASK SEED [NOISE]")?;
    let task = Task::from_name(&name).with_context(|| format!("unknown task '{name}'"))?;
    let seed: u64 = args.next().context("SEED is required")?.parse().context("SEED must be a number")?;
    let noise: f32 = args.next().map(|a| a.parse()).transpose().context("NOISE must be a number")?.unwrap_or(0.0);
    let protocol = EpisodeProtocol::for_task(task);
    let index = protocol.task_index();
    let mut env = PlayEnv::new(protocol.env_config(), seed)?;
    let mut observation = env.reset(seed, protocol.variant);
    let mut expert = expert_for(task, noise, seed ^ NOISE_SEED_MIX);
    expert.reset(&observation);
    let view = SceneView::new(&observation);
    println!("green at [{:.4}, {:.4}] yaw {:.1}°", view.green.position[0], view.green.position[1], view.green.yaw().to_degrees());
    for step in 1..=protocol.steps {
        let action = expert.act(&observation);
        let result = env.step(action)?;
        observation = result.observation;
        let view = SceneView::new(&observation);
        let b = view.blue;
        let activity: String = expert.activity().chars().take(60).collect();
        println!(
            "{step:3} tool [{:.4} {:.4} {:.4}] blue [{:.4} {:.4} {:.4}] yaw {:6.2}° tilt {:4.1}° grip {:.2} | {activity}",
            view.tool[0],
            view.tool[1],
            view.tool[2],
            b.position[0],
            b.position[1],
            b.position[2],
            b.yaw().to_degrees(),
            b.tilt().to_degrees(),
            view.finger_opening()
        );
        if result.status.success.get(index).copied().unwrap_or(false) {
            println!("success at step {step}");
            return Ok(());
        }
    }
    println!("no success in {} steps", protocol.steps);
    Ok(())
}
