//! `lfgp expert`: guided-play collection with the scripted experts into a rosbag2 bag directory.

use anyhow::{bail, Result};
use lfgp_expert::collect::{collect, Collection};
use lfgp_expert::guide::Protocol;
use lfgp_expert::scripted::ScriptedDemonstrator;
use lfgp_sim::Task;
use std::process::ExitCode;

/// Options of `lfgp expert`.
#[derive(Debug, clap::Args)]
pub struct ExpertArgs {
    /// The main task; its whole task list is demonstrated (stack, unstack_stack, bring, insert, lift, reach, move_object).
    #[arg(long, default_value = "stack")]
    main_task: String,
    /// Pairs per task: in the reference protocol 80 % regular pairs and 20 % extra final pairs (800 + 200 by default).
    #[arg(long, default_value_t = 1000)]
    pairs_per_task: usize,
    /// Extra final pairs per task (reference protocol); default 20 % of --pairs-per-task.
    #[arg(long)]
    extra_final_pairs: Option<usize>,
    /// reference: reset between intentions, successful episodes only; free-play: tasks chained in long episodes.
    #[arg(long, default_value = "reference", value_parser = ["reference", "free-play"])]
    protocol: String,
    /// Steps per free-play episode.
    #[arg(long, default_value_t = lfgp_expert::guide::FREE_PLAY_EPISODE)]
    free_play_steps: u32,
    /// Action noise of the experts (standard deviation, 0 for none).
    #[arg(long, default_value_t = 0.0)]
    noise: f32,
    /// Seed of task draws, resets and expert noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop after this many episodes even if some task lacks data.
    #[arg(long, default_value_t = 100_000)]
    max_episodes: u64,
    /// The bag directory to create (must not exist).
    #[arg(long)]
    out: std::path::PathBuf,
}

/// Entry point of `lfgp expert`.
pub fn run(args: ExpertArgs) -> Result<ExitCode> {
    let Some(main) = Task::from_name(&args.main_task) else { bail!("unknown main task '{}'", args.main_task) };
    if matches!(main, Task::OpenGripper | Task::CloseGripper | Task::Unstack) {
        bail!("'{}' is an auxiliary task; choose a main task such as stack, bring, insert or unstack_stack", args.main_task);
    }
    let protocol = match args.protocol.as_str() {
        "reference" => {
            let extra = args.extra_final_pairs.unwrap_or(args.pairs_per_task / 5);
            Protocol::Reference { regular_pairs: args.pairs_per_task.saturating_sub(extra), extra_final_pairs: extra }
        }
        _ => Protocol::FreePlay { pairs_per_task: args.pairs_per_task, episode_steps: args.free_play_steps },
    };
    // SIGINT/SIGTERM stop the collection after the current episode and finish the bag.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    std::thread::Builder::new().name("signals".into()).spawn(move || {
        if let Ok(rt) = tokio::runtime::Builder::new_current_thread().enable_all().build() {
            rt.block_on(lfgp_runtime::shutdown_signal());
            flag.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    })?;
    let collection = Collection { main, protocol, out: args.out.clone(), seed: args.seed, max_episodes: args.max_episodes, stop };
    let mut experts = ScriptedDemonstrator::new(args.noise, args.seed);
    let summary = collect(&collection, &mut experts)?;
    let p = &summary.progress;
    for (task, (regular, extra)) in summary.tasks.iter().zip(&p.pairs) {
        eprintln!("  {:<14} {regular} regular + {extra} final pairs", task.name());
    }
    eprintln!("{} episodes ({} kept), {} steps, {} messages in {:.1} s → {}", p.episodes, p.kept, p.steps, summary.messages, summary.seconds, args.out.display());
    println!("expert episodes={} kept={} steps={} messages={} seconds={:.1}", p.episodes, p.kept, p.steps, summary.messages, summary.seconds);
    Ok(ExitCode::SUCCESS)
}
