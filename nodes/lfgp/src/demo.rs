//! `lfgp demo`: the nodes that exist, working together over DDS. It starts the simulator node in
//! its own process (lockstep), then acts as the policy: a scripted stacking motion that sees only
//! the `observation` topic and answers each with a `command`. It reads `task_status`, reports
//! which tasks succeeded, and draws the episode it saw as a PNG.

use anyhow::{Context as _, Result, bail};
use futures::StreamExt as _;
use lfgp_msgs::msg::{Command, Observation, TaskStatus};
use lfgp_msgs::std_msgs::msg::Header;
use lfgp_report::render_png;
use lfgp_runtime::{DdsConfig, NodeSpec, RosArgs, RosNode, qos};
use lfgp_sim::layout;
use lfgp_sim::motion::{WaypointFollower, pick_and_place};
use lfgp_sim::trace::EpisodeTrace;
use std::process::ExitCode;
use std::time::Duration;

/// Options of `lfgp demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Reset seed of the episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the picture of the episode.
    #[arg(long, default_value = "episode.png")]
    out: std::path::PathBuf,
}

struct SimProcess(std::process::Child);

impl Drop for SimProcess {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Entry point of the subcommand.
pub fn run(args: DemoArgs, ros_args: RosArgs) -> Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(demo(args, ros_args))
}

async fn demo(args: DemoArgs, ros_args: RosArgs) -> Result<ExitCode> {
    let context = DdsConfig::from_env()?.context()?;
    // A namespace of its own (unless remapped), so a demo never drives someone else's robot.
    let spec = NodeSpec { namespace: format!("/lfgp_demo_{}", std::process::id()), ..NodeSpec::new("demo_policy", Vec::new()) };
    let mut node = RosNode::start(&context, spec, ros_args)?;
    let ns = node.identity().namespace.clone();
    let observations = node.subscription::<Observation>("observation", qos::control_stream())?;
    let statuses = node.subscription::<TaskStatus>("task_status", qos::control_stream())?;
    let commands = node.publisher::<Command>("command", qos::control_stream())?;

    let exe = std::env::current_exe().context("cannot find the lfgp executable to start the simulator")?;
    let sim = std::process::Command::new(exe)
        .args([
            "sim",
            "--ros-args",
            "-r",
            &format!("__ns:={ns}"),
            "-p",
            &format!("seed:={}", args.seed),
            "-p",
            "max_episodes:=1",
            "--log-level",
            "warn",
        ])
        .spawn()
        .context("cannot start the simulator node")?;
    let mut sim = SimProcess(sim);
    eprintln!("simulator started in {ns}; driving it over DDS with a scripted stacking motion");

    let mut obs_stream = Box::pin(observations.async_stream());
    let mut status_stream = Box::pin(statuses.async_stream());
    let mut follower: Option<WaypointFollower> = None;
    let mut trace = EpisodeTrace { title: format!("seed {} · scripted stack over DDS · {ns}", args.seed), ..EpisodeTrace::default() };
    let mut last_step = None;
    let mut tasks: Vec<String> = Vec::new();
    let mut fired: Vec<bool> = Vec::new();
    loop {
        // The first observation waits for the simulator's start-up and DDS discovery, which take
        // seconds on a loaded machine; later ones only for one lockstep re-publication.
        let patience = if last_step.is_none() { Duration::from_secs(90) } else { Duration::from_secs(20) };
        let waiting_since = std::time::Instant::now();
        let obs = loop {
            match tokio::time::timeout(Duration::from_secs(1), obs_stream.next()).await {
                Ok(Some(Ok((obs, _)))) => break obs,
                Ok(Some(Err(e))) => bail!("an observation did not decode: {e:?}"),
                Ok(None) => bail!("the observation subscription on {} closed", node.resolve("observation")?),
                Err(_) => {
                    if let Some(status) = sim.0.try_wait().context("cannot poll the simulator process")? {
                        bail!("the simulator exited ({status}) before the episode ended");
                    }
                    if waiting_since.elapsed() > patience {
                        bail!("no observation from the simulator on {} within {} s", node.resolve("observation")?, patience.as_secs());
                    }
                }
            }
        };
        if last_step == Some(obs.id.step) {
            continue; // the simulator re-published the pending observation
        }
        last_step = Some(obs.id.step);
        while let Ok(Some(Ok((status, _)))) = tokio::time::timeout(Duration::from_millis(1), status_stream.next()).await {
            if tasks.is_empty() {
                tasks = status.tasks.clone();
                fired = vec![false; tasks.len()];
            }
            for (i, ok) in status.success.iter().enumerate() {
                if *ok && !fired.get(i).copied().unwrap_or(true) {
                    fired[i] = true;
                    trace.events.push((status.id.step as usize, format!("{} success", tasks[i])));
                }
            }
        }
        let s = &obs.state;
        let p = |r: std::ops::Range<usize>| [s[r.start], s[r.start + 1], s[r.start + 2]];
        let follower = follower.get_or_insert_with(|| {
            let (blue, green) = (p(layout::BLUE_POS).map(f64::from), p(layout::GREEN_POS).map(f64::from));
            WaypointFollower::new(pick_and_place(blue, 0.08, 2, Some([green[0], green[1], green[2] + lfgp_sim::scene::BLOCK_SIZE + 0.002])))
        });
        let action = if follower.done() { [0.0, 0.0, 0.0, -1.0] } else { follower.action(s) };
        trace.ee.push(p(layout::EE_POS));
        trace.blue.push(p(layout::BLUE_POS));
        trace.green.push(p(layout::GREEN_POS));
        trace.gripper_closed.push(lfgp_core::action::closes(action[lfgp_core::action::GRIP]));
        if obs.truncated {
            break;
        }
        let cmd = Command {
            header: Header { stamp: node.clock().now(), frame_id: obs.header.frame_id.clone() },
            id: obs.id.clone(),
            action,
            task: "stack".into(),
            source: "expert:scripted".into(),
        };
        commands.async_publish(cmd).await.map_err(|e| anyhow::anyhow!("cannot publish a command: {e:?}"))?;
    }
    render_png(&trace, &args.out)?;
    let succeeded: Vec<&str> = tasks.iter().zip(&fired).filter(|(_, f)| **f).map(|(t, _)| t.as_str()).collect();
    eprintln!("episode done: {} steps over DDS; picture in {}", trace.ee.len() - 1, args.out.display());
    println!(
        "demo steps={} stack_success={} succeeded={}",
        trace.ee.len() - 1,
        fired.get(2).copied().unwrap_or(false),
        succeeded.join(",")
    );
    Ok(ExitCode::SUCCESS)
}
