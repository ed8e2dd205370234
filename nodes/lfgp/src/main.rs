//! `lfgp`: the suite's command-line tool.
//!
//! ROS arguments (`--ros-args ... [--]`) are split off first, as every ROS 2 executable does;
//! the rest is parsed by clap.

mod bench_dds;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Learning from Guided Play on ROS 2: simulator, policy, learner, expert and tools.
#[derive(Debug, Parser)]
#[command(name = "lfgp", version, about, after_help = "ROS arguments go after --ros-args, e.g. `lfgp bench dds --ros-args -r __ns:=/actor_1 --log-level debug`.")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Measure the suite's figures (release build); the last line is `key=value` pairs.
    #[command(subcommand)]
    Bench(Bench),
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Observation out, command back, over DDS on loopback: median and p99 round trip.
    Dds(bench_dds::DdsArgs),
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
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("lfgp: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
