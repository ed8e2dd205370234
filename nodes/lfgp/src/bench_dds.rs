//! `lfgp bench dds`: the transport cost of one control step. An initiator node publishes an
//! `Observation` and waits for the `Command` that answers it (same `StepId`), 10,000 times, over
//! DDS on loopback; an echo node answers each observation. Both are real ros2-client nodes in
//! separate processes, with the contract's QoS.
//!
//! The echo node (`--serve`) is also the Rust end of the interop tests: it answers with
//! `action = clamp(state[0..4] * action_scale)`, `task` and `source` from its parameters, so a
//! foreign DDS peer can check that namespace remaps and parameter values took effect.

use anyhow::{Context as _, Result, bail};
use futures::StreamExt as _;
use lfgp_core::{ACTION_DIM, OBS_DIM};
use lfgp_msgs::msg::{Command, Observation, StepId};
use lfgp_msgs::std_msgs::msg::Header;
use lfgp_runtime::{DdsConfig, NodeSpec, ParamSpec, RosArgs, RosNode, qos};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Options of `lfgp bench dds`.
#[derive(Debug, clap::Args)]
pub struct DdsArgs {
    /// Timed round trips.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(1..))]
    round_trips: u32,
    /// Untimed round trips first (discovery, caches, reliable handshakes).
    #[arg(long, default_value_t = 200)]
    warmup: u32,
    /// Run the echo node instead (answers observations until SIGINT/SIGTERM).
    #[arg(long)]
    serve: bool,
    /// Do not start an echo process: another peer (e.g. a Cyclone DDS one) answers.
    #[arg(long)]
    external_responder: bool,
    /// Check every command: its id must equal the observation's and its action must be
    /// clamp(state[0..4] * SCALE); fail on the first mismatch.
    #[arg(long, value_name = "SCALE")]
    verify_scale: Option<f32>,
    /// With --verify-scale: the task every command must carry.
    #[arg(long)]
    verify_task: Option<String>,
    /// Give up on a round trip after this many milliseconds (the observation is re-sent every 100 ms meanwhile).
    #[arg(long, default_value_t = 10_000)]
    timeout_ms: u64,
}

/// The value of observation `k`'s state entry `i`: distinct, exactly representable, and easy
/// for a foreign peer to recompute.
pub fn state_value(k: u32, i: usize) -> f32 {
    (k % 256) as f32 * 0.25 + i as f32 * 0.5 - 14.0
}

/// The echo rule: the action a responder sends for an observation.
pub fn echo_action(state: &[f32; OBS_DIM], scale: f32) -> [f32; ACTION_DIM] {
    std::array::from_fn(|j| (state[j] * scale).clamp(-1.0, 1.0))
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread().enable_all().build().context("cannot start the async runtime")
}

/// Entry point of the subcommand.
pub fn run(args: DdsArgs, ros_args: RosArgs) -> Result<ExitCode> {
    if args.serve { runtime()?.block_on(serve(ros_args)) } else { runtime()?.block_on(initiate(args, ros_args)) }
}

fn echo_spec() -> NodeSpec {
    NodeSpec::new(
        "dds_echo",
        vec![
            ParamSpec::string("task", "reach", "task label written into every command"),
            ParamSpec::string("source", "bench:echo", "source written into every command"),
            ParamSpec::double("action_scale", 1.0, "action = clamp(state[0..4] * action_scale, -1, 1)").range(0.0, 1.0),
        ],
    )
}

async fn serve(ros_args: RosArgs) -> Result<ExitCode> {
    let context = DdsConfig::from_env()?.context()?;
    let mut node = RosNode::start(&context, echo_spec(), ros_args)?;
    let observations = node.subscription::<Observation>("observation", qos::control_stream())?;
    let commands = node.publisher::<Command>("command", qos::control_stream())?;
    let (task, source, scale) = (node.params().string("task"), node.params().string("source"), node.params().double("action_scale") as f32);
    log::info!(
        "{} echoing {} -> {} (task '{task}', action_scale {scale})",
        node.identity().fully_qualified_name(),
        node.resolve("observation")?,
        node.resolve("command")?
    );
    let mut stream = Box::pin(observations.async_stream());
    let mut answered = 0u64;
    let shutdown = lfgp_runtime::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            item = stream.next() => {
                let Some(item) = item else { break };
                let obs = match item {
                    Ok((obs, _)) => obs,
                    Err(e) => {
                        log::warn!("dropping an observation that does not decode: {e:?}");
                        continue;
                    }
                };
                let cmd = Command {
                    header: Header { stamp: node.clock().now(), frame_id: obs.header.frame_id.clone() },
                    action: echo_action(&obs.state, scale),
                    id: obs.id,
                    task: task.clone(),
                    source: source.clone(),
                };
                if let Err(e) = commands.async_publish(cmd).await {
                    log::warn!("command not sent: {e:?}");
                }
                answered += 1;
            }
        }
    }
    log::info!("echo node answered {answered} observations");
    Ok(ExitCode::SUCCESS)
}

/// Kills the echo process when the benchmark ends, however it ends.
struct ChildGuard(std::process::Child);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    let index = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[index.min(sorted.len() - 1)]
}

async fn initiate(args: DdsArgs, ros_args: RosArgs) -> Result<ExitCode> {
    let context = DdsConfig::from_env()?.context()?;
    let mut node = RosNode::start(&context, NodeSpec::new("dds_bench", Vec::new()), ros_args.clone())?;
    let env = node.identity().namespace.clone();
    let observations = node.publisher::<Observation>("observation", qos::control_stream())?;
    let commands = node.subscription::<Command>("command", qos::control_stream())?;

    let _echo = if args.external_responder {
        None
    } else {
        let exe = std::env::current_exe().context("cannot find the lfgp executable to start the echo node")?;
        let mut cmd = std::process::Command::new(exe);
        cmd.args(["bench", "dds", "--serve", "--ros-args", "--log-level", "warn"]);
        // The echo node lives in the same namespace as the benchmark node.
        cmd.args(["-r", &format!("__ns:={env}")]);
        Some(ChildGuard(cmd.spawn().context("cannot start the echo node")?))
    };

    let total = args.warmup + args.round_trips;
    let mut stream = Box::pin(commands.async_stream());
    let mut rtts = Vec::with_capacity(args.round_trips as usize);
    let mut resends = 0u64;
    let mut started_timing = Instant::now();
    let round_trip_limit = Duration::from_millis(args.timeout_ms);
    for k in 0..total {
        if k == args.warmup {
            started_timing = Instant::now();
        }
        let id = StepId { env: env.clone(), episode: 0, step: k };
        let state: [f32; OBS_DIM] = std::array::from_fn(|i| state_value(k, i));
        let obs = Observation {
            header: Header { stamp: node.clock().now(), frame_id: "panda_link0".into() },
            id: id.clone(),
            state,
            truncated: k + 1 == total,
        };
        let sent = Instant::now();
        observations.async_publish(obs.clone()).await.map_err(|e| anyhow::anyhow!("cannot publish observation {k}: {e:?}"))?;
        let cmd = loop {
            if sent.elapsed() > round_trip_limit {
                bail!(
                    "no command answered observation {k} within {} ms ({resends} re-sends so far); is a responder running on {}?",
                    args.timeout_ms,
                    node.resolve("command")?
                );
            }
            // Re-publish the pending observation every 100 ms, as the lockstep contract does.
            match tokio::time::timeout(Duration::from_millis(100), stream.next()).await {
                Err(_) => {
                    resends += 1;
                    observations
                        .async_publish(obs.clone())
                        .await
                        .map_err(|e| anyhow::anyhow!("cannot re-publish observation {k}: {e:?}"))?;
                }
                Ok(None) => bail!("the command subscription closed"),
                Ok(Some(Err(e))) => log::warn!("a command did not decode: {e:?}"),
                Ok(Some(Ok((cmd, _)))) if cmd.id == id => break cmd,
                Ok(Some(Ok(_))) => {} // an answer to a re-sent observation: already counted
            }
        };
        let rtt = sent.elapsed();
        if let Some(scale) = args.verify_scale {
            let expected = echo_action(&state, scale);
            if cmd.action != expected {
                bail!("command {k} has action {:?}, expected {expected:?}", cmd.action);
            }
            if let Some(task) = &args.verify_task
                && &cmd.task != task
            {
                bail!("command {k} has task '{}', expected '{task}'", cmd.task);
            }
        }
        if k >= args.warmup {
            rtts.push(rtt);
        }
        if k > 0 && k % 2000 == 0 {
            log::info!("{k}/{total} round trips");
        }
    }
    let elapsed = started_timing.elapsed();
    rtts.sort();
    let (median, p99) = (percentile(&rtts, 0.5), percentile(&rtts, 0.99));
    let rate = rtts.len() as f64 / elapsed.as_secs_f64();
    if args.verify_scale.is_some() {
        println!("verified {total} commands exactly");
    }
    println!(
        "dds median_us={} p99_us={} round_trips_per_s={:.0} round_trips={} resends={resends}",
        median.as_micros(),
        p99.as_micros(),
        rate,
        rtts.len()
    );
    Ok(ExitCode::SUCCESS)
}
