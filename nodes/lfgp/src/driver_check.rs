//! `lfgp driver-check`: checks that a node claiming to be an LfGP environment (the simulator, or
//! a real-robot driver) speaks the contract: its topics and their types, QoS that a contract-QoS
//! peer matches, the control loop (lockstep or real time, and the rate), the observation layout
//! invariants, and the `reset` service. It drives the environment with small commands, so run it
//! against a driver whose robot may move.

use anyhow::{Context as _, Result};
use futures::StreamExt as _;
use lfgp_msgs::RosMessage;
use lfgp_msgs::msg::{Command, Observation, TaskStatus};
use lfgp_msgs::srv::{ResetEnv, ResetEnvRequest};
use lfgp_msgs::std_msgs::msg::{Header, String as StringMsg};
use lfgp_runtime::{DdsConfig, NodeSpec, RosArgs, RosNode, qos};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Options of `lfgp driver-check`.
#[derive(Debug, clap::Args)]
pub struct DriverCheckArgs {
    /// How long to wait for the driver's first observation (s).
    #[arg(long, default_value_t = 15.0)]
    timeout_s: f64,
    /// Commands to send while checking the loop.
    #[arg(long, default_value_t = 40)]
    steps: u32,
    /// Skip the reset service checks (for drivers that reset by other means).
    #[arg(long)]
    no_reset: bool,
}

struct Report {
    rows: Vec<(bool, String, String)>,
}

impl Report {
    fn check(&mut self, ok: bool, what: &str, detail: impl Into<String>) {
        let detail = detail.into();
        eprintln!("[{}] {what}: {detail}", if ok { " ok " } else { "FAIL" });
        self.rows.push((ok, what.to_string(), detail));
    }
    fn failures(&self) -> usize {
        self.rows.iter().filter(|r| !r.0).count()
    }
}

async fn next_observation<S>(stream: &mut S, limit: Duration) -> Option<Observation>
where
    S: futures::Stream<Item = ros2_client::ReadResult<(Observation, ros2_client::MessageInfo)>> + Unpin,
{
    match tokio::time::timeout(limit, stream.next()).await {
        Ok(Some(Ok((obs, _)))) => Some(obs),
        _ => None,
    }
}

/// Entry point of the subcommand.
pub fn run(args: DriverCheckArgs, ros_args: RosArgs) -> Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(check(args, ros_args))
}

async fn check(args: DriverCheckArgs, ros_args: RosArgs) -> Result<ExitCode> {
    let context = DdsConfig::from_env()?.context()?;
    let mut node = RosNode::start(&context, NodeSpec::new("driver_check", Vec::new()), ros_args)?;
    let ns = node.identity().namespace.clone();
    let mut report = Report { rows: Vec::new() };
    let observations = node.subscription::<Observation>("observation", qos::control_stream())?;
    let best_effort = node.subscription::<Observation>("observation", qos::joint_states())?;
    let statuses = node.subscription::<TaskStatus>("task_status", qos::control_stream())?;
    let description = node.subscription::<StringMsg>("robot_description", qos::latched())?;
    let commands = node.publisher::<Command>("command", qos::control_stream())?;
    let reset = node.client::<ResetEnv>("reset")?;
    let mut obs_stream = Box::pin(observations.async_stream());
    eprintln!("checking the environment in namespace {ns} (observation on {})", node.resolve("observation")?);

    // 1. Observations arrive with the contract's type and QoS.
    let Some(first) = next_observation(&mut obs_stream, Duration::from_secs_f64(args.timeout_s)).await else {
        let reason = match best_effort.take() {
            Ok(Some(_)) => "observations arrive only best-effort: the contract requires a reliable, volatile publisher",
            _ => "no observation: no driver in this namespace and domain, a different type name, or incompatible QoS",
        };
        report.check(false, "observation", format!("{reason} (waited {} s on {})", args.timeout_s, node.resolve("observation")?));
        return finish(&report);
    };
    report.check(
        true,
        "observation",
        format!("received {} from env '{}' (reliable, volatile reader)", Observation::TYPE_NAME, first.id.env),
    );
    let problems = lfgp_sim::layout::check_invariants(&first.state);
    report.check(
        problems.is_empty(),
        "observation layout",
        if problems.is_empty() { "59-D invariants hold".to_string() } else { problems.join("; ") },
    );
    report.check(!first.header.frame_id.is_empty(), "observation frame", format!("frame_id '{}'", first.header.frame_id));

    // 2. Which loop: without commands, a lockstep driver repeats the pending id; a real-time one advances.
    let window = Instant::now();
    let (mut repeats, mut advanced) = (0u32, 0u32);
    let mut last_id = first.id.clone();
    while window.elapsed() < Duration::from_millis(1500) {
        if let Some(obs) = next_observation(&mut obs_stream, Duration::from_millis(1500)).await {
            if obs.id == last_id {
                repeats += 1
            } else {
                advanced += 1
            }
            last_id = obs.id;
        }
    }
    let realtime = advanced > 0;
    if realtime {
        let rate = advanced as f64 / 1.5;
        report.check((rate - 20.0).abs() < 4.0, "control rate", format!("real time, {rate:.1} steps/s without commands (contract: 20 Hz)"));
    } else {
        report.check(repeats > 0, "lockstep", format!("pending observation re-published {repeats} times in 1.5 s while no command came"));
    }

    // 3. Commands are answered: each matching command gives the next step.
    let mut current = next_observation(&mut obs_stream, Duration::from_secs(2)).await.unwrap_or(first.clone());
    let mut answered = 0u32;
    let mut layout_problems = Vec::new();
    let mut latencies = Vec::new();
    for k in 0..args.steps {
        let action = [0.3 * ((k % 8) as f32 / 4.0 - 1.0), 0.0, 0.0, if k % 10 < 5 { -1.0 } else { 1.0 }];
        let cmd = Command {
            header: Header { stamp: node.clock().now(), frame_id: current.header.frame_id.clone() },
            id: current.id.clone(),
            action,
            task: "reach".into(),
            source: "driver-check".into(),
        };
        let sent = Instant::now();
        commands.async_publish(cmd).await.map_err(|e| anyhow::anyhow!("cannot publish a command: {e:?}"))?;
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut next = None;
        while Instant::now() < deadline {
            match next_observation(&mut obs_stream, Duration::from_millis(200)).await {
                Some(obs) if obs.id != current.id => {
                    next = Some(obs);
                    break;
                }
                _ => {}
            }
        }
        let Some(obs) = next else { break };
        latencies.push(sent.elapsed());
        let expected_step = current.id.step + 1;
        let fresh_episode = obs.id.episode != current.id.episode && obs.id.step == 0;
        if !realtime && obs.id.step != expected_step && !fresh_episode {
            layout_problems.push(format!("after step {} came step {}", current.id.step, obs.id.step));
        }
        layout_problems.extend(lfgp_sim::layout::check_invariants(&obs.state).into_iter().map(|p| format!("step {}: {p}", obs.id.step)));
        answered += 1;
        current = obs;
    }
    report.check(answered == args.steps, "commands", format!("{answered} of {} commands answered with a new observation", args.steps));
    if !latencies.is_empty() {
        latencies.sort();
        report.check(
            true,
            "step latency",
            format!("median {:.2} ms command → next observation", latencies[latencies.len() / 2].as_secs_f64() * 1e3),
        );
    }
    report.check(
        layout_problems.is_empty(),
        "loop invariants",
        if layout_problems.is_empty() {
            "ids advance by one; every observation valid".to_string()
        } else {
            layout_problems[..layout_problems.len().min(5)].join("; ")
        },
    );

    // 4. Optional privileged and description topics.
    let status = tokio::time::timeout(Duration::from_secs(1), Box::pin(statuses.async_stream()).next()).await;
    match status {
        Ok(Some(Ok((s, _)))) => report.check(
            s.tasks.len() == s.success.len() && s.tasks.len() == s.reward.len(),
            "task_status",
            format!("{} tasks: {}", s.tasks.len(), s.tasks.join(", ")),
        ),
        _ => eprintln!("[info] task_status: not published (optional: only simulators know task success)"),
    }
    match tokio::time::timeout(Duration::from_secs(2), Box::pin(description.async_stream()).next()).await {
        Ok(Some(Ok((urdf, _)))) => {
            report.check(urdf.data.contains("<robot"), "robot_description", format!("latched URDF, {} bytes", urdf.data.len()))
        }
        _ => report.check(false, "robot_description", "no latched (transient-local) URDF received"),
    }
    let topics = context.discovered_topics();
    let type_of = |name: &str| {
        topics.iter().find(|t| t.name == format!("rt{ns}/{name}") || t.name == format!("{ns}/{name}")).map(|t| t.type_name.clone())
    };
    for (topic, expected) in
        [("observation", Observation::dds_type_name()), ("joint_states", lfgp_msgs::sensor_msgs::msg::JointState::dds_type_name())]
    {
        match type_of(topic) {
            Some(t) => report.check(t == expected, "topic type", format!("{topic}: {t}")),
            None => eprintln!("[info] {topic}: not seen in discovery"),
        }
    }

    // 5. The reset service.
    if !args.no_reset {
        let call =
            tokio::time::timeout(Duration::from_secs(5), reset.async_call_service(ResetEnvRequest { seed: 7, variant: String::new() }))
                .await;
        match call {
            Ok(Ok(resp)) => {
                report.check(
                    resp.ok && resp.observation.id.step == 0,
                    "reset",
                    format!("ok={}, '{}', first step {}", resp.ok, resp.message, resp.observation.id.step),
                );
                let problems = lfgp_sim::layout::check_invariants(&resp.observation.state);
                report.check(
                    problems.is_empty(),
                    "reset observation",
                    if problems.is_empty() { "valid".to_string() } else { problems.join("; ") },
                );
            }
            Ok(Err(e)) => report.check(false, "reset", format!("call failed: {e:?}")),
            Err(_) => report.check(false, "reset", format!("no answer within 5 s on {}", node.resolve("reset")?)),
        }
        let bad = tokio::time::timeout(
            Duration::from_secs(5),
            reset.async_call_service(ResetEnvRequest { seed: 7, variant: "no_such_variant".into() }),
        )
        .await;
        match bad {
            Ok(Ok(resp)) => report.check(
                !resp.ok && !resp.message.is_empty(),
                "reset rejects a bad variant",
                format!("ok={}, '{}'", resp.ok, resp.message),
            ),
            _ => report.check(false, "reset rejects a bad variant", "no answer"),
        }
    }
    finish(&report).context("writing the report")
}

fn finish(report: &Report) -> Result<ExitCode> {
    let failed = report.failures();
    println!("driver-check ok={} checks={} failed={failed}", failed == 0, report.rows.len());
    Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
