//! `lfgp bag record DIR`: records topics of a running system into a rosbag2 bag with the
//! suite's writer (zstd chunks, `ros2msg` schemas, offered QoS, type hashes, splits).
//!
//! Topics: `--topics a b c` (relative names live in the recorder's namespace, default `/lfgp`,
//! moved with `--ros-args -r __ns:=...`), or `--all`, every topic of the interface contract
//! in that namespace plus the global `/tf`, `/tf_static` and `/clock`. A topic's type is the one
//! the contract gives it; for any other topic it is learnt from DDS discovery. Each topic is
//! subscribed with the contract's QoS (what our publishers offer), which is also what the bag
//! stores as offered QoS, so a replay re-creates the same publishers.
//!
//! SIGINT/SIGTERM (or `--duration-s`, `--max-messages`) stop it and finish the bag; a recorder
//! killed harder leaves chunks that `lfgp bag check --recover` salvages.

use crate::bag_types::{self, RawStream};
use anyhow::{Context as _, Result, bail};
use futures::StreamExt as _;
use lfgp_bags::{BagWriter, Qos, Topic, WriterOptions};
use lfgp_runtime::{DdsConfig, NodeSpec, RosArgs, RosNode};
use lfgp_teleop_expert::cli::BagWriteArgs;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Options of `lfgp bag record`.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// The bag directory to create (must not exist).
    pub out: PathBuf,
    /// Topics to record (relative names are in the recorder's namespace).
    #[arg(long, num_args = 1.., required_unless_present = "all", conflicts_with = "all")]
    pub topics: Vec<String>,
    /// Every topic of the interface contract in the recorder's namespace, and /tf, /tf_static, /clock.
    #[arg(long)]
    pub all: bool,
    /// Chunk compression and file splits.
    #[command(flatten)]
    pub bag: BagWriteArgs,
    /// A `custom_data` entry of metadata.yaml, KEY=VALUE (repeatable).
    #[arg(long = "custom", value_name = "KEY=VALUE")]
    pub custom: Vec<String>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Stop after this many messages.
    #[arg(long)]
    pub max_messages: Option<u64>,
    /// How long to look in DDS discovery for the type of a topic the contract does not name (s).
    #[arg(long, default_value_t = 5.0)]
    pub discovery_timeout_s: f64,
}

fn writer_options(args: &RecordArgs) -> Result<WriterOptions> {
    let mut options = args.bag.writer_options()?;
    for entry in &args.custom {
        match entry.split_once('=') {
            Some((key, value)) if !key.trim().is_empty() => options = options.custom(key.trim(), value),
            _ => bail!("--custom '{entry}' is not KEY=VALUE"),
        }
    }
    Ok(options)
}

/// DDS topic names carry the `rt` prefix; type names are `pkg::msg::dds_::Name_`.
fn discovered_type(context: &ros2_client::Context, resolved: &str) -> Option<String> {
    let wanted = format!("rt{resolved}");
    let found = context.discovered_topics().into_iter().find(|t| t.name == wanted)?;
    let (pkg, rest) = found.type_name.split_once("::")?;
    let (kind, rest) = rest.split_once("::dds_::")?;
    Some(format!("{pkg}/{kind}/{}", rest.strip_suffix('_').unwrap_or(rest)))
}

/// Entry point of `lfgp bag record`.
pub fn run(args: RecordArgs, ros_args: RosArgs) -> Result<ExitCode> {
    let options = writer_options(&args)?;
    if args.out.exists() {
        bail!("{} exists: a recording never overwrites a bag", args.out.display());
    }
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(record(args, options, ros_args))
}

async fn record(args: RecordArgs, options: WriterOptions, ros_args: RosArgs) -> Result<ExitCode> {
    let context = DdsConfig::from_env()?.context()?;
    let mut node = RosNode::start(&context, NodeSpec::new("bag_recorder", Vec::new()), ros_args)?;
    let names: Vec<String> =
        if args.all { bag_types::CONTRACT_TOPICS.iter().map(|s| s.to_string()).collect() } else { args.topics.clone() };
    let shutdown = lfgp_runtime::shutdown_signal();
    tokio::pin!(shutdown);

    // Resolve every name and find its type before anything is created on disk.
    let mut plan: Vec<(String, String, String)> = Vec::new();
    for name in &names {
        let resolved = node.resolve(name)?;
        if plan.iter().any(|(_, r, _)| *r == resolved) {
            continue;
        }
        let type_name = match bag_types::contract_type(&resolved) {
            Some(t) => t.to_string(),
            None => {
                let deadline = Instant::now() + Duration::from_secs_f64(args.discovery_timeout_s.max(0.0));
                loop {
                    if let Some(t) = discovered_type(&context, &resolved) {
                        break t;
                    }
                    if Instant::now() > deadline {
                        bail!(
                            "{resolved} is not a contract topic and no publisher of it was discovered within {} s, so its type is unknown",
                            args.discovery_timeout_s
                        );
                    }
                    tokio::select! {
                        _ = &mut shutdown => return Ok(ExitCode::SUCCESS),
                        _ = tokio::time::sleep(Duration::from_millis(100)) => {}
                    }
                }
            }
        };
        plan.push((name.clone(), resolved, type_name));
    }

    let mut writer = BagWriter::create(&args.out, options).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut streams: Vec<futures::stream::LocalBoxStream<'static, (usize, Result<bag_types::RawSample>)>> = Vec::new();
    let mut resolved_names = Vec::new();
    for (index, (name, resolved, type_name)) in plan.iter().enumerate() {
        let qos = Qos::for_lfgp_topic(resolved);
        let schema = lfgp_msgs::schema::ros2msg(type_name).with_context(|| format!("no schema for {type_name}"))?;
        let type_hash = lfgp_msgs::type_hash::rihs01(type_name).with_context(|| format!("no type hash for {type_name}"))?;
        writer.add_topic_raw(Topic {
            name: resolved.clone(),
            type_name: lfgp_msgs::registry::normalize(type_name),
            schema,
            type_hash,
            qos,
        })?;
        let stream: RawStream = bag_types::subscription(&mut node, type_name, name, bag_types::deep_history(bag_types::profile(&qos)))
            .with_context(|| format!("cannot record {resolved}"))?;
        streams.push(stream.map(move |s| (index, s)).boxed_local());
        resolved_names.push(resolved.clone());
        eprintln!("recording {resolved} ({type_name})");
    }
    let mut all = futures::stream::select_all(streams);
    let deadline = args.duration_s.map(|s| tokio::time::Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let started = Instant::now();
    let mut last_report = Instant::now();
    let mut counts = vec![0u64; plan.len()];
    let mut total = 0u64;
    let mut reason = "SIGINT/SIGTERM";
    let mut failure = None;
    loop {
        if args.max_messages.is_some_and(|n| total >= n) {
            reason = "--max-messages";
            break;
        }
        let sleep = async {
            match deadline {
                Some(d) => tokio::time::sleep_until(d).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = &mut shutdown => break,
            _ = sleep => { reason = "--duration-s"; break; }
            item = all.next() => {
                let Some((index, sample)) = item else { break };
                match sample {
                    Ok(sample) => {
                        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
                        if let Err(e) = writer.write_cdr(&resolved_names[index], &sample.cdr, now, sample.source_time.unwrap_or(now)) {
                            failure = Some(anyhow::Error::from(e).context(format!("writing {}", resolved_names[index])));
                            break;
                        }
                        counts[index] += 1;
                        total += 1;
                    }
                    Err(e) => log::warn!("{}: {e:#}", resolved_names[index]),
                }
            }
        }
        if last_report.elapsed() > Duration::from_secs(2) {
            last_report = Instant::now();
            log::info!("{total} messages recorded in {:.0} s", started.elapsed().as_secs_f64());
        }
    }
    drop(all);
    let metadata = writer.finish().with_context(|| format!("cannot finish {}", args.out.display()))?;
    if let Some(e) = failure {
        return Err(e);
    }
    for (name, n) in resolved_names.iter().zip(&counts) {
        eprintln!("  {name}: {n} messages");
    }
    eprintln!(
        "stopped by {reason}: {} messages in {} file(s) → {}",
        metadata.message_count,
        metadata.relative_file_paths.len(),
        args.out.display()
    );
    println!(
        "bag record messages={} files={} seconds={:.3}",
        metadata.message_count,
        metadata.relative_file_paths.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}
