//! `lfgp`: the suite's command-line tool.
//!
//! ROS arguments (`--ros-args ... [--]`) are split off first, as every ROS 2 executable does;
//! the rest is parsed by clap.

mod bag;
mod bag_play;
mod bag_record;
mod bag_types;
mod bench_dds;
mod bench_experts;
mod bench_learner;
mod bench_loop;
mod bench_sim;
mod demo;
mod driver_check;
mod eval;
mod expert;
mod launch;
mod launch_seeds;
mod learn;
mod policy;
mod report;
mod toy;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Learning from Guided Play on ROS 2: simulator, policy, learner, expert and tools.
#[derive(Debug, Parser)]
#[command(
    name = "lfgp",
    version,
    about,
    after_help = "ROS arguments go after --ros-args, e.g. `lfgp bench dds --ros-args -r __ns:=/actor_1 --log-level debug`."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The simulator node (same as `sim_node`), or `lfgp sim render` for a picture of an episode.
    #[command(after_help = lfgp_runtime::help_text(&lfgp_sim_node::param_specs()))]
    Sim {
        #[command(subcommand)]
        action: Option<SimAction>,
    },
    /// Start the simulator node and drive it over DDS with a scripted stacking motion; draw the episode.
    Demo(demo::DemoArgs),
    /// Guided-play collection with the scripted experts into a bag directory.
    Expert(expert::ExpertArgs),
    /// Check that a node claiming to be an environment (simulator or robot driver) speaks the contract.
    DriverCheck(driver_check::DriverCheckArgs),
    /// Inspect and verify rosbag2 MCAP bags.
    #[command(subcommand)]
    Bag(bag::BagCommand),
    /// Measure the suite's figures (release build); the last line is `key=value` pairs.
    #[command(subcommand)]
    Bench(Bench),
    /// Worked toy examples of the paper (the six-state MDP).
    #[command(subcommand)]
    Toy(toy::ToyCommand),
    /// The policy node (same as `policy_node`): observations in, commands and intentions out.
    #[command(after_help = lfgp_runtime::help_text(&lfgp_policy_node::param_specs()))]
    Policy,
    /// The learner node (same as `learner_node`): transitions from the actors' topics in, policy checkpoints and evaluations out.
    #[command(after_help = lfgp_runtime::help_text(&lfgp_learner_node::param_specs()))]
    Learn,
    /// A whole experiment from a parameter file: expert data, actors, learner, evaluation.
    Launch(launch::LaunchArgs),
    /// Evaluate a saved actor under the reference protocol (50 deterministic episodes per task,
    /// ending at success); table, eval.csv and learning-curve PNGs.
    Eval(eval::EvalArgs),
    /// Compare finished runs as the paper does: figure4.png (main-task success, mean ± std over
    /// seeds, a panel per main task), summary.csv (one row per run) and summary.md.
    Report(report::ReportArgs),
}

#[derive(Debug, Subcommand)]
enum SimAction {
    /// Run a scripted stacking episode and write a PNG of it (top and side views).
    Render {
        /// Reset seed of the episode.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Where to write the picture.
        #[arg(long, default_value = "episode.png")]
        out: std::path::PathBuf,
    },
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Observation out, command back, over DDS on loopback: median and p99 round trip.
    Dds(bench_dds::DdsArgs),
    /// Control steps per second of the simulator, one core and the parallel batch.
    Sim(bench_sim::SimBenchArgs),
    /// Bag recording and reading speed.
    Bag(bag::BagBenchArgs),
    /// Success rate of every scripted expert at an action-noise level.
    Experts(bench_experts::ExpertBenchArgs),
    /// Learner updates per second (LfGP or DAC, paper size), optionally against PyTorch.
    Learner(bench_learner::LearnerBenchArgs),
    /// Simulator and policy node in lockstep over DDS on loopback: control steps per second.
    Loop(bench_loop::LoopArgs),
}

fn main() -> ExitCode {
    let (app_args, ros_args) = match lfgp_runtime::init_from_env_args() {
        Ok(split) => split,
        Err(e) => {
            eprintln!("lfgp: {e}");
            return ExitCode::from(2);
        }
    };
    let cli = Cli::parse_from(app_args);
    let result = match cli.command {
        Command::Bench(Bench::Dds(args)) => bench_dds::run(args, ros_args),
        Command::Bench(Bench::Sim(args)) => bench_sim::run(args),
        Command::Bench(Bench::Bag(args)) => bag::bench(args),
        Command::Bench(Bench::Experts(args)) => bench_experts::run(args),
        Command::Bench(Bench::Learner(args)) => bench_learner::run(args),
        Command::Bag(command) => bag::run(command, ros_args),
        Command::Sim { action: None } => lfgp_sim_node::run(ros_args).map(|()| ExitCode::SUCCESS),
        Command::Sim { action: Some(SimAction::Render { seed, out }) } => render(seed, &out),
        Command::DriverCheck(args) => driver_check::run(args, ros_args),
        Command::Demo(args) => demo::run(args, ros_args),
        Command::Expert(args) => expert::run(args, ros_args),
        Command::Toy(command) => toy::run(command),
        Command::Policy => policy::run(ros_args),
        Command::Learn => learn::run(ros_args),
        Command::Launch(args) => launch::run(args, ros_args),
        Command::Eval(args) => eval::run(args),
        Command::Report(args) => report::run(args),
        Command::Bench(Bench::Loop(args)) => bench_loop::run(args, ros_args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("lfgp: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn render(seed: u64, out: &std::path::Path) -> anyhow::Result<ExitCode> {
    let mut env = lfgp_sim::PlayEnv::new(lfgp_sim::EnvConfig::default(), seed)?;
    let trace = lfgp_sim::motion::record_stack_demonstration(&mut env, seed);
    lfgp_report::render_png(&trace, out)?;
    let events: Vec<String> = trace.events.iter().map(|(step, what)| format!("{what} at step {step}")).collect();
    eprintln!(
        "wrote {} ({} steps; {})",
        out.display(),
        trace.ee.len().saturating_sub(1),
        if events.is_empty() { "no task succeeded".into() } else { events.join(", ") }
    );
    Ok(ExitCode::SUCCESS)
}
