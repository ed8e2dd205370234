//! `lfgp bag info|check|play|record|export`: inspect and verify rosbag2 MCAP bags (and salvage a
//! killed recording), replay them onto topics, record a running system, export an expert bag as
//! a LeRobot dataset.

use anyhow::{Context as _, Result};
use std::path::PathBuf;
use std::process::ExitCode;

/// `lfgp bag ...`
#[derive(Debug, clap::Subcommand)]
pub enum BagCommand {
    /// Like `ros2 bag info`, plus per-task pair and episode counts and success rates.
    Info {
        /// A bag directory or a lone .mcap file.
        path: PathBuf,
    },
    /// Decode every message and verify the rules ROS 2 Jazzy's reader enforces; report the first
    /// problem with its file and byte offset.
    Check {
        /// A bag directory or a lone .mcap file.
        path: PathBuf,
        /// First salvage every complete chunk of a recording that was killed (rewrites the bag
        /// directory in place, keeping damaged originals as `.mcap.damaged`).
        #[arg(long)]
        recover: bool,
    },
    /// Publish a bag's messages onto their topics (recorded timing and QoS; --rate, --loop,
    /// --lockstep, --topics, remaps).
    Play(crate::bag_play::PlayArgs),
    /// Record topics of a running system (--topics ... or --all) into a new bag directory.
    Record(crate::bag_record::RecordArgs),
    /// Write an expert bag as a dataset in another format: `--format lerobot` writes a
    /// LeRobotDataset v3 (parquet frames of observation.state, action and task; episodes,
    /// tasks, stats and meta/info.json) that `lerobot.datasets.LeRobotDataset(repo_id, root=OUT)`
    /// loads.
    Export {
        /// The dataset format.
        #[arg(long, value_parser = ["lerobot"])]
        format: String,
        /// An expert bag (directory or lone .mcap file).
        bag: PathBuf,
        /// The dataset directory to create (must not exist).
        out: PathBuf,
    },
}

/// Entry point of `lfgp bag`.
pub fn run(command: BagCommand, ros_args: lfgp_runtime::RosArgs) -> Result<ExitCode> {
    match command {
        BagCommand::Play(args) => crate::bag_play::run(args, ros_args),
        BagCommand::Record(args) => crate::bag_record::run(args, ros_args),
        BagCommand::Export { format, bag, out } => {
            debug_assert_eq!(format, "lerobot", "clap allows no other value");
            let summary = lfgp_lerobot::export(&bag, &out)?;
            if summary.skipped_commands > 0 {
                eprintln!("left out {} commands with no recorded observation for their step (or repeated)", summary.skipped_commands);
            }
            eprintln!(
                "LeRobotDataset {}: {} episodes, {} frames at 20 Hz, tasks {} → {}",
                lfgp_lerobot::CODEBASE_VERSION,
                summary.episodes,
                summary.frames,
                summary.tasks.join(", "),
                out.display()
            );
            println!("export format=lerobot episodes={} frames={} tasks={}", summary.episodes, summary.frames, summary.tasks.len());
            Ok(ExitCode::SUCCESS)
        }
        BagCommand::Info { path } => {
            let reader = lfgp_bags::BagReader::open(&path).with_context(|| format!("cannot open {}", path.display()))?;
            print!("{}", reader.info()?);
            Ok(ExitCode::SUCCESS)
        }
        BagCommand::Check { path, recover } => {
            if recover {
                let report = lfgp_bags::recover(&path)?;
                for f in &report.files {
                    eprintln!(
                        "{}: {:?}, kept {} chunks / {} messages, dropped {} bytes{}",
                        f.path.display(),
                        f.action,
                        f.chunks_kept,
                        f.messages_kept,
                        f.bytes_dropped,
                        if f.problems.is_empty() { String::new() } else { format!(" ({})", f.problems.join("; ")) }
                    );
                }
                eprintln!("recovered {} messages; at least {} lost", report.messages_kept(), report.messages_dropped());
            }
            match lfgp_bags::check(&path) {
                Ok(report) => {
                    println!("bag ok: {} file(s), {} messages, {} decoded", report.files.len(), report.messages, report.decoded);
                    for (t, n) in &report.undecoded_types {
                        println!("  not decoded (type not compiled in): {t} × {n}");
                    }
                    Ok(ExitCode::SUCCESS)
                }
                Err(e) => {
                    eprintln!("lfgp: bag check failed: {e}");
                    Ok(ExitCode::from(1))
                }
            }
        }
    }
}

/// Options of `lfgp bench bag`.
#[derive(Debug, clap::Args)]
pub struct BagBenchArgs {
    /// Messages to record (half observations, half commands).
    #[arg(long, default_value_t = 1_000_000)]
    messages: u64,
}

/// `lfgp bench bag`: recording and reading speed on this disk.
pub fn bench(args: BagBenchArgs) -> Result<ExitCode> {
    let dir = std::env::temp_dir().join(format!("lfgp-bench-bag-{}", std::process::id()));
    let result = (|| -> Result<(f64, u64, f64)> {
        let (record, bytes) = lfgp_bags::bench::record(args.messages, &dir)?;
        eprintln!("recorded {} messages ({:.1} MB, zstd) at {record:.0} messages/s", args.messages, bytes as f64 / 1e6);
        let read = lfgp_bags::bench::read(&dir)?;
        eprintln!("decoded observations into expert buffers at {read:.0} observations/s");
        Ok((record, bytes, read))
    })();
    let _ = std::fs::remove_dir_all(&dir);
    let (record, bytes, read) = result?;
    println!("bag record_messages_per_s={record:.0} read_observations_per_s={read:.0} messages={} bytes={bytes}", args.messages);
    Ok(ExitCode::SUCCESS)
}
