//! `lfgp bag play DIR`: publishes a bag's messages onto their topics, with the types and the
//! offered QoS they were recorded with (a latched topic latches again), so that subscribers
//! cannot tell a replay from a live run.
//!
//! Timing: by default at the recorded pace (log times), scaled by `--rate`; `--loop` repeats.
//! Names: a bag's topics under its namespace (the one holding its `observation` or `command`
//! topic, e.g. `/lfgp`) are relative to the player node, whose default namespace is the bag's;
//! so `--ros-args -r __ns:=/actor_2` moves them to `/actor_2/...`, global topics (`/tf`) stay,
//! `--remap FROM:=TO` (bag names) and `--ros-args -r FROM:=TO` rename single topics.
//!
//! `--lockstep` plays the bag as the environment of a live agent: recorded timing is ignored,
//! and after every observation that the bag's own commands answered, the player waits for a
//! *live* command carrying that observation's `id` before it goes on. The recorded commands are
//! not published then (the live ones take their place; publishing both would put two answers
//! on the topic). A learner listening to such a replay therefore gets the recorded states with
//! the live agent's actions: lockstep is for driving a policy through recorded states (or for
//! pacing a replay by a consumer). To feed recorded demonstrations to a learner, play without
//! `--lockstep` (with `--rate` to speed it up): the recorded commands are the labels.

use crate::bag_types::{self, RawPublisher};
use anyhow::{Context as _, Result, bail};
use futures::StreamExt as _;
use lfgp_bags::{BagReader, Qos};
use lfgp_msgs::RosMessage;
use lfgp_msgs::msg::{Command, Observation, StepId};
use lfgp_runtime::{DdsConfig, NodeSpec, RosArgs, RosNode, qos};
use std::collections::{BTreeMap, HashSet};
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// A `StepId` as a set key (the generated message types are not `Hash`).
type StepKey = (String, u64, u32);

fn key(id: &StepId) -> StepKey {
    (id.env.clone(), id.episode, id.step)
}

/// Options of `lfgp bag play`.
#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// A bag directory or a lone .mcap file.
    pub path: PathBuf,
    /// Speed factor of the recorded timing (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Play the bag again and again until interrupted.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// Play as the environment of a live agent: after each observation the bag's commands
    /// answered, wait for a live command with its id; recorded commands are not published.
    #[arg(long)]
    pub lockstep: bool,
    /// Lockstep: give up when no live command answers an observation within this time (s).
    #[arg(long, default_value_t = 30.0)]
    pub lockstep_timeout_s: f64,
    /// Only these topics (as recorded).
    #[arg(long, num_args = 1..)]
    pub topics: Vec<String>,
    /// Rename a recorded topic: FROM:=TO (applied before the namespace and --ros-args remaps).
    #[arg(long = "remap", value_name = "FROM:=TO")]
    pub remaps: Vec<String>,
    /// Skip the first seconds of the bag.
    #[arg(long, default_value_t = 0.0)]
    pub start_offset_s: f64,
    /// Before the first message, wait (at most this long, s) until every publisher has matched
    /// a subscriber, so nothing published is lost to discovery; 0 to start at once.
    #[arg(long, default_value_t = 0.0)]
    pub wait_for_subscribers_s: f64,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

/// A bag topic as it will be published.
struct PlayTopic {
    recorded: String,
    type_name: String,
    publisher: Box<dyn RawPublisher>,
}

/// The bag's namespace: the parent of its observation (or command) topic, else `/`.
fn bag_namespace(channels: &[(String, String)]) -> String {
    let parent = |topic: &str| topic.rsplit_once('/').map(|(p, _)| if p.is_empty() { "/".to_string() } else { p.to_string() });
    for wanted in [Observation::TYPE_NAME, Command::TYPE_NAME] {
        if let Some((topic, _)) = channels.iter().find(|(_, ty)| lfgp_msgs::registry::normalize(ty) == wanted)
            && let Some(p) = parent(topic)
        {
            return p;
        }
    }
    "/".into()
}

/// The name handed to the node for a recorded topic: relative to the bag's namespace when
/// under it (so `__ns` moves it), absolute otherwise.
fn node_relative(topic: &str, namespace: &str) -> String {
    if namespace != "/"
        && let Some(rest) = topic.strip_prefix(namespace).and_then(|r| r.strip_prefix('/'))
    {
        return rest.to_string();
    }
    topic.to_string()
}

fn parse_remaps(rules: &[String]) -> Result<BTreeMap<String, String>> {
    rules
        .iter()
        .map(|r| match r.split_once(":=") {
            Some((from, to)) if !from.is_empty() && !to.is_empty() => Ok((from.to_string(), to.to_string())),
            _ => bail!("--remap '{r}' is not FROM:=TO"),
        })
        .collect()
}

/// Entry point of `lfgp bag play`.
pub fn run(args: PlayArgs, ros_args: RosArgs) -> Result<ExitCode> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!("--rate must be a positive number, not {}", args.rate);
    }
    if !(args.start_offset_s.is_finite() && args.start_offset_s >= 0.0) {
        bail!("--start-offset-s must be zero or positive, not {}", args.start_offset_s);
    }
    let reader = BagReader::open(&args.path).with_context(|| format!("cannot open {}", args.path.display()))?;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(play(args, ros_args, reader))
}

async fn play(args: PlayArgs, ros_args: RosArgs, reader: BagReader) -> Result<ExitCode> {
    let remaps = parse_remaps(&args.remaps)?;
    let mut channels: Vec<(String, String, String)> = Vec::new();
    for c in reader.channels() {
        if !channels.iter().any(|(t, _, _)| *t == c.topic) {
            channels.push((c.topic.clone(), c.type_name.clone(), c.offered_qos_profiles.clone()));
        }
    }
    for wanted in &args.topics {
        if !channels.iter().any(|(t, _, _)| t == wanted) {
            bail!("the bag has no topic {wanted} (it has {})", channels.iter().map(|(t, _, _)| t.as_str()).collect::<Vec<_>>().join(", "));
        }
    }
    let namespace = bag_namespace(&channels.iter().map(|(t, ty, _)| (t.clone(), ty.clone())).collect::<Vec<_>>());
    let context = DdsConfig::from_env()?.context()?;
    let spec = NodeSpec { namespace: namespace.clone(), ..NodeSpec::new("bag_player", Vec::new()) };
    let mut node = RosNode::start(&context, spec, ros_args)?;

    let command_topic =
        channels.iter().find(|(_, ty, _)| lfgp_msgs::registry::normalize(ty) == Command::TYPE_NAME).map(|(t, _, _)| t.clone());
    let mut topics: BTreeMap<String, PlayTopic> = BTreeMap::new();
    for (recorded, type_name, offered) in &channels {
        let selected = args.topics.is_empty() || args.topics.contains(recorded);
        // In lockstep the live agent answers on the command topic; the recorded answers stay in the bag.
        let replaced = args.lockstep && command_topic.as_deref() == Some(recorded.as_str());
        if !selected || replaced {
            continue;
        }
        let qos = Qos::parse_offered(offered)
            .map_err(|e| anyhow::anyhow!("{recorded}: {e}"))?
            .into_iter()
            .next()
            .unwrap_or_else(|| Qos::for_lfgp_topic(recorded));
        let renamed = remaps.get(recorded).cloned().unwrap_or_else(|| recorded.clone());
        let name = node_relative(&renamed, &namespace);
        let publisher = bag_types::publisher(&mut node, type_name, &name, bag_types::deep_history(bag_types::profile(&qos)))
            .with_context(|| format!("cannot play {recorded}"))?;
        eprintln!("{recorded} ({type_name}) → {}", node.resolve(&name)?);
        topics.insert(recorded.clone(), PlayTopic { recorded: recorded.clone(), type_name: type_name.clone(), publisher });
    }
    if topics.is_empty() {
        bail!("nothing to play: no topic selected");
    }

    // Lockstep: the live agent's commands, and the ids the bag's commands answered.
    let mut live_commands = None;
    let mut answered: HashSet<StepKey> = HashSet::new();
    if args.lockstep {
        let Some(recorded) = &command_topic else { bail!("--lockstep needs a bag with a command topic (lfgp_msgs/msg/Command)") };
        let renamed = remaps.get(recorded).cloned().unwrap_or_else(|| recorded.clone());
        let name = node_relative(&renamed, &namespace);
        eprintln!("lockstep: waiting for live commands on {}", node.resolve(&name)?);
        live_commands = Some(node.subscription::<Command>(&name, qos::control_stream())?);
        for m in reader.messages_on(&[recorded.as_str()])? {
            answered.insert(key(&m?.decode::<Command>()?.id));
        }
    }
    let mut live_stream = live_commands.as_ref().map(|s| Box::pin(s.async_stream()));

    let shutdown = lfgp_runtime::shutdown_signal();
    tokio::pin!(shutdown);
    if args.wait_for_subscribers_s > 0.0 {
        let deadline = Instant::now() + Duration::from_secs_f64(args.wait_for_subscribers_s);
        loop {
            let missing: Vec<&str> = topics.values().filter(|t| t.publisher.subscribers(&node) == 0).map(|t| t.recorded.as_str()).collect();
            if missing.is_empty() {
                break;
            }
            if Instant::now() > deadline {
                log::warn!("no subscriber yet for {}; playing anyway", missing.join(", "));
                break;
            }
            tokio::select! {
                _ = &mut shutdown => return Ok(ExitCode::SUCCESS),
                _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            }
        }
    }

    let selected: Vec<&str> = topics.keys().map(String::as_str).collect();
    let total = reader.messages_on(&selected)?.count() as u64;
    let first_time = reader.messages_on(&selected)?.next().transpose()?.map_or(0, |m| m.log_time);
    let offset_ns = (args.start_offset_s * 1e9) as u64;
    let start_time = first_time + offset_ns;
    let started = Instant::now();
    let mut published = 0u64;
    let mut loops = 0u64;
    let mut last_progress = Instant::now();
    let mut interrupted = false;
    'playback: loop {
        let loop_start = tokio::time::Instant::now();
        let mut seen: HashSet<StepKey> = HashSet::new();
        let mut index = 0u64;
        for message in reader.messages_on(&selected)? {
            let message = message?;
            index += 1;
            if message.log_time < start_time {
                continue;
            }
            if !args.lockstep {
                let due = loop_start + Duration::from_nanos(((message.log_time - start_time) as f64 / args.rate) as u64);
                tokio::select! {
                    _ = &mut shutdown => { interrupted = true; break 'playback; }
                    _ = tokio::time::sleep_until(due) => {}
                }
            }
            let topic = &topics[message.topic()];
            topic.publisher.publish(&message.data).await.with_context(|| format!("{} at log time {}", topic.recorded, message.log_time))?;
            published += 1;
            if let Some(stream) = live_stream.as_mut()
                && lfgp_msgs::registry::normalize(&topic.type_name) == Observation::TYPE_NAME
            {
                let id = message.decode::<Observation>()?.id;
                if answered.contains(&key(&id)) {
                    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(args.lockstep_timeout_s);
                    while !seen.contains(&key(&id)) {
                        tokio::select! {
                            _ = &mut shutdown => { interrupted = true; break 'playback; }
                            _ = tokio::time::sleep_until(deadline) => bail!("no live command answered observation {}/{}/{} within {} s", id.env, id.episode, id.step, args.lockstep_timeout_s),
                            cmd = stream.next() => match cmd {
                                Some(Ok((cmd, _))) => { seen.insert(key(&cmd.id)); }
                                Some(Err(e)) => log::warn!("a live command did not decode: {e:?}"),
                                None => bail!("the command subscription ended"),
                            }
                        }
                    }
                }
            }
            if !args.quiet && last_progress.elapsed() > Duration::from_millis(250) {
                last_progress = Instant::now();
                let bag_s = message.log_time.saturating_sub(first_time) as f64 / 1e9;
                eprint!(
                    "\r[play] loop {} · {index}/{total} messages · bag time {bag_s:.1} s · {:.1} s elapsed   ",
                    loops + 1,
                    started.elapsed().as_secs_f64()
                );
                let _ = std::io::stderr().flush();
            }
        }
        loops += 1;
        if !args.repeat {
            break;
        }
    }
    if !args.quiet {
        eprintln!();
    }
    // Reliable subscribers may still need retransmissions of the last samples.
    if !interrupted {
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    eprintln!(
        "{}played {published} messages ({loops} loop(s)) in {:.1} s",
        if interrupted { "interrupted: " } else { "" },
        started.elapsed().as_secs_f64()
    );
    println!("bag play messages={published} loops={loops} seconds={:.3} interrupted={interrupted}", started.elapsed().as_secs_f64());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_under_the_bag_namespace_become_relative() {
        let channels = vec![
            ("/tf".to_string(), "tf2_msgs/msg/TFMessage".to_string()),
            ("/actor_2/observation".to_string(), "lfgp_msgs/msg/Observation".to_string()),
        ];
        let ns = bag_namespace(&channels);
        assert_eq!(ns, "/actor_2");
        assert_eq!(node_relative("/actor_2/observation", &ns), "observation");
        assert_eq!(node_relative("/tf", &ns), "/tf");
        assert_eq!(node_relative("/actor_20/observation", &ns), "/actor_20/observation");
        assert_eq!(bag_namespace(&[("/chatter".into(), "std_msgs/msg/String".into())]), "/");
    }

    #[test]
    fn remap_rules_need_both_sides() {
        assert_eq!(parse_remaps(&["/a:=/b".into()]).unwrap()["/a"], "/b");
        assert!(parse_remaps(&["/a".into()]).is_err());
        assert!(parse_remaps(&[":=/b".into()]).is_err());
    }
}
