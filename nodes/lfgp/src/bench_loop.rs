//! `lfgp bench loop`: the whole control loop over DDS on loopback. The simulator node (in this
//! process, on its own thread and DDS participant) and the policy node (this thread, another
//! participant) run in lockstep in a namespace of their own; the figure is control steps per
//! second between the policy's first and last command, episode resets included.
//!
//! The whole actor is pinned to one CPU by default, as `lfgp launch` runs its actors (see
//! `lfgp_runtime::affinity` for why); `--no-pin` measures it spread over every CPU.
//!
//! Both nodes are private to this process, so unless `ROS_AUTOMATIC_DISCOVERY_RANGE` or
//! `ROS_LOCALHOST_ONLY` says otherwise their participants only use 127.0.0.1. With the ROS
//! default (SUBNET) each participant advertises every interface's address, and RustDDS sends
//! every ACKNACK once to each: a second datagram per acknowledgement that this host receives and
//! drops again, three per control step (about 10 % of the loop's rate on the development VM).

use anyhow::{Context as _, Result, anyhow};
use lfgp_runtime::{DdsConfig, DiscoveryRange, NodeSpec, RosArgs, RosNode};
use std::process::ExitCode;

/// Options of `lfgp bench loop`.
#[derive(Debug, clap::Args)]
pub struct LoopArgs {
    /// Episodes (360 control steps each) to time.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    episodes: u64,
    /// Policy mode: eval (tanh(mean)) or train (sampled actions).
    #[arg(long, default_value = "eval", value_parser = ["eval", "train"])]
    mode: String,
    /// Hidden units of the policy network.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u64).range(1..=65_536))]
    hidden: u64,
    /// The CPU to pin the actor to (default: the last one this process may use).
    #[arg(long, conflicts_with = "no_pin")]
    cpu: Option<usize>,
    /// Do not pin: let the scheduler spread the actor's threads over every CPU.
    #[arg(long)]
    no_pin: bool,
}

fn node_args(ns: &str, params: &[String]) -> Result<RosArgs> {
    let mut args = vec!["--ros-args".to_string(), "-r".into(), format!("__ns:={ns}"), "--log-level".into(), "warn".into()];
    for p in params {
        args.push("-p".into());
        args.push(p.clone());
    }
    Ok(RosArgs::split(args)?.1)
}

/// Entry point of the subcommand.
pub fn run(args: LoopArgs, _ros_args: RosArgs) -> Result<ExitCode> {
    // Before any thread starts: the simulator's and both DDS participants' threads inherit it.
    let pinned = if args.no_pin {
        None
    } else {
        let allowed = lfgp_runtime::affinity::allowed_cpus().context("cannot read this process's CPU affinity")?;
        let cpu = match args.cpu {
            Some(cpu) if !allowed.contains(&cpu) => return Err(anyhow!("--cpu {cpu}: this process may only run on CPUs {allowed:?}")),
            Some(cpu) => cpu,
            None => *allowed.last().ok_or_else(|| anyhow!("this process may run on no CPU"))?,
        };
        lfgp_runtime::affinity::pin_current_thread(cpu).with_context(|| format!("cannot pin to CPU {cpu}"))?;
        Some(cpu)
    };
    let pinned_text = pinned.map(|c| c.to_string()).unwrap_or_else(|| "none".into());
    let ns = format!("/lfgp_bench_loop_{}", std::process::id());
    let steps = args.episodes * lfgp_policy::schedulers::EPISODE_STEPS as u64;
    // One more episode than timed, so the simulator is still waiting when the policy stops.
    let sim_args = node_args(&ns, &[format!("max_episodes:={}", args.episodes + 1), "visual_rate_hz:=20.0".into()])?;
    // Loopback-only unless the environment chose a range (see the module documentation).
    let dds = DdsConfig::from_env_or_range(DiscoveryRange::Localhost)?;
    let discovery = match dds.range {
        DiscoveryRange::Localhost => "localhost",
        DiscoveryRange::Subnet => "subnet",
    };
    let sim = std::thread::Builder::new()
        .name("sim".into())
        .spawn(move || lfgp_sim_node::run_with(dds, sim_args))
        .context("cannot start the simulator thread")?;
    let policy_args = node_args(&ns, &[format!("mode:={}", args.mode), format!("hidden:={}", args.hidden), "scheduler:=wrs_hc".into()])?;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let stats = runtime.block_on(async move {
        let context = dds.context()?;
        let mut node = RosNode::start(&context, NodeSpec::new("policy", lfgp_policy_node::param_specs()), policy_args)?;
        lfgp_policy_node::serve(&mut node, Some(steps)).await
    })?;
    if sim.is_finished() {
        sim.join().map_err(|_| anyhow!("the simulator thread panicked"))??;
        return Err(anyhow!("the simulator stopped before the policy finished"));
    }
    let (Some(first), Some(last)) = (stats.first_command, stats.last_command) else { return Err(anyhow!("no command was sent")) };
    let seconds = (last - first).as_secs_f64().max(1e-9);
    let rate = (stats.commands.saturating_sub(1)) as f64 / seconds;
    let compute_us = stats.compute.as_secs_f64() * 1e6 / stats.commands.max(1) as f64;
    eprintln!(
        "{} steps in {seconds:.3} s over DDS ({discovery} discovery, {} commands re-sent, {} intentions), hidden {}, mode {}, {}; the policy computed for {compute_us:.0} µs per step",
        stats.commands,
        stats.resent,
        stats.intentions,
        args.hidden,
        args.mode,
        pinned.map(|c| format!("pinned to CPU {c}")).unwrap_or_else(|| "not pinned".into())
    );
    println!(
        "loop steps_per_s={rate:.0} steps={} episodes={} mode={} hidden={} policy_us={compute_us:.0} pinned_cpu={pinned_text} discovery={discovery}",
        stats.commands, args.episodes, args.mode, args.hidden
    );
    Ok(ExitCode::SUCCESS)
}
