//! `lfgp bag play` and `lfgp bag record` over DDS: a replay recorded again gives every message
//! of every topic, in order, with the same bytes, at the asked-for rate and in the asked-for
//! namespace; a recording of a live simulator stopped with SIGINT is a valid bag.

use crate::common::*;
use lfgp_bags::BagReader;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

/// Per topic, the payloads in log-time order.
fn payloads(bag: &Path) -> BTreeMap<String, Vec<Vec<u8>>> {
    let reader = BagReader::open(bag).unwrap();
    let mut out: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    for m in reader.messages().unwrap() {
        let m = m.unwrap();
        out.entry(m.topic().to_string()).or_default().push(m.data.clone());
    }
    out
}

fn log_span_s(bag: &Path) -> f64 {
    let reader = BagReader::open(bag).unwrap();
    let times: Vec<u64> = reader.messages().unwrap().map(|m| m.unwrap().log_time).collect();
    (times[times.len() - 1] - times[0]) as f64 / 1e9
}

fn value(line: &str, key: &str) -> f64 {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("no {key} in {line}"))
        .parse()
        .unwrap()
}

/// Collects a reach bag with the scripted experts, in process: `pairs` pairs per task, `seed`;
/// the four contract topics only (`--no-scene`), the ones a recorder of the contract takes.
fn collect_reach_bag(out: &Path, pairs: u32, seed: u32) {
    let (pairs, seed) = (pairs.to_string(), seed.to_string());
    collect_expert_bag(out, &["--main-task", "reach", "--pairs-per-task", &pairs, "--seed", &seed, "--no-scene"]);
}

#[test]
fn a_replay_recorded_again_has_every_message_with_the_same_bytes() {
    let domain = lfgp_test_support::domain();
    let tmp = Scratch::new("play-record");
    let original = tmp.join("original");
    collect_reach_bag(&original, 10, 2);
    let recorded = payloads(&original);
    let total: usize = recorded.values().map(Vec::len).sum();
    let span = log_span_s(&original);

    // The recorder listens in /replay; the player moves the bag's /lfgp topics there.
    let copy = tmp.join("copy");
    let recorder = lfgp(
        domain,
        &[
            "bag",
            "record",
            copy.to_str().unwrap(),
            "--all",
            "--max-messages",
            &total.to_string(),
            "--custom",
            "purpose=replay test",
            "--ros-args",
            "-r",
            "__ns:=/replay",
        ],
    )
    .spawn()
    .unwrap();
    let rate = 4.0;
    let player = lfgp(
        domain,
        &[
            "bag",
            "play",
            original.to_str().unwrap(),
            "--rate",
            &rate.to_string(),
            "--wait-for-subscribers-s",
            "30",
            "--quiet",
            "--ros-args",
            "-r",
            "__ns:=/replay",
        ],
    )
    .spawn()
    .unwrap();
    let played = wait_bounded(player, Duration::from_secs(90), "bag play");
    let (pout, perr) = text(&played);
    let record = wait_bounded(recorder, Duration::from_secs(30), "bag record");
    let (rout, rerr) = text(&record);
    assert!(played.status.success(), "{pout}\n{perr}");
    assert!(record.status.success(), "{rout}\n{rerr}\nplayer:\n{perr}");
    assert_eq!(value(&pout, "messages") as usize, total, "{pout}");

    // Same topics (renamed), same payloads, same order on each.
    let replayed = payloads(&copy);
    let renamed: BTreeMap<String, Vec<Vec<u8>>> = recorded.iter().map(|(t, v)| (t.replacen("/lfgp/", "/replay/", 1), v.clone())).collect();
    assert_eq!(replayed.keys().collect::<Vec<_>>(), renamed.keys().collect::<Vec<_>>(), "{rerr}");
    for (topic, messages) in &renamed {
        let got = &replayed[topic];
        assert_eq!(got.len(), messages.len(), "{topic}");
        for (i, (a, b)) in got.iter().zip(messages).enumerate() {
            assert_eq!(a, b, "{topic} message {i} differs");
        }
    }
    // The recorded timing, four times faster (plus start-up slack on a loaded machine).
    let seconds = value(&pout, "seconds");
    assert!(seconds >= 0.8 * span / rate && seconds <= span / rate + 6.0, "played {span:.1} s of bag at rate {rate} in {seconds:.2} s");
    // The copy is a valid bag with the asked-for custom data and the contract's QoS.
    let check = wait_bounded(lfgp(0, &["bag", "check", copy.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag check");
    assert!(check.status.success(), "{:?}", text(&check));
    let reader = BagReader::open(&copy).unwrap();
    assert_eq!(reader.custom_data().get("purpose").map(String::as_str), Some("replay test"));
    let intention = reader.channels().into_iter().find(|c| c.topic == "/replay/intention").unwrap();
    assert!(intention.offered_qos_profiles.contains("transient_local"), "{}", intention.offered_qos_profiles);

    // As fast as it goes (rate 1000): still nothing lost, in the bag's own namespace.
    let fast = tmp.join("fast");
    let recorder = lfgp(
        domain,
        &[
            "bag",
            "record",
            fast.to_str().unwrap(),
            "--topics",
            "observation",
            "command",
            "intention",
            "task_status",
            "--max-messages",
            &total.to_string(),
        ],
    )
    .spawn()
    .unwrap();
    let player = lfgp(domain, &["bag", "play", original.to_str().unwrap(), "--rate", "1000", "--wait-for-subscribers-s", "30", "--quiet"])
        .spawn()
        .unwrap();
    let played = wait_bounded(player, Duration::from_secs(60), "bag play --rate 1000");
    let record = wait_bounded(recorder, Duration::from_secs(30), "bag record");
    assert!(played.status.success() && record.status.success(), "{:?}\n{:?}", text(&played), text(&record));
    assert_eq!(payloads(&fast), recorded, "a fast replay recorded again is the same bag");

    // One topic (--topics), renamed (--remap) to a name the contract does not know (so the
    // recorder learns its type from discovery), from half-way through (--start-offset-s).
    let reader = BagReader::open(&original).unwrap();
    let observations: Vec<(u64, Vec<u8>)> =
        reader.messages_on(&["/lfgp/observation"]).unwrap().map(|m| m.unwrap()).map(|m| (m.log_time, m.data)).collect();
    let offset_s = (span / 2.0).floor();
    let from = observations[0].0 + (offset_s * 1e9) as u64;
    let tail: Vec<Vec<u8>> = observations.iter().filter(|(t, _)| *t >= from).map(|(_, d)| d.clone()).collect();
    assert!(!tail.is_empty() && tail.len() < observations.len());
    let part = tmp.join("part");
    let recorder = lfgp(
        domain,
        &[
            "bag",
            "record",
            part.to_str().unwrap(),
            "--topics",
            "/copy/states",
            "--discovery-timeout-s",
            "30",
            "--max-messages",
            &tail.len().to_string(),
        ],
    )
    .spawn()
    .unwrap();
    let player = lfgp(
        domain,
        &[
            "bag",
            "play",
            original.to_str().unwrap(),
            "--topics",
            "/lfgp/observation",
            "--remap",
            "/lfgp/observation:=/copy/states",
            "--start-offset-s",
            &offset_s.to_string(),
            "--rate",
            "20",
            "--wait-for-subscribers-s",
            "30",
            "--quiet",
        ],
    )
    .spawn()
    .unwrap();
    let played = wait_bounded(player, Duration::from_secs(60), "bag play --topics --remap --start-offset-s");
    let record = wait_bounded(recorder, Duration::from_secs(30), "bag record");
    assert!(played.status.success() && record.status.success(), "{:?}\n{:?}", text(&played), text(&record));
    let part = payloads(&part);
    assert_eq!(part.keys().collect::<Vec<_>>(), ["/copy/states"]);
    assert_eq!(part["/copy/states"], tail);

    // A looping replay runs until SIGINT, then stops cleanly.
    let looping = lfgp(domain, &["bag", "play", original.to_str().unwrap(), "--loop", "--rate", "50", "--quiet"]).spawn().unwrap();
    std::thread::sleep(Duration::from_secs(3));
    let _ = std::process::Command::new("kill").args(["-INT", &looping.id().to_string()]).status();
    let stopped = wait_bounded(looping, Duration::from_secs(30), "bag play --loop");
    let (lout, lerr) = text(&stopped);
    assert!(stopped.status.success() && lout.contains("interrupted=true"), "{lout}\n{lerr}");
}

#[test]
fn recording_a_live_simulator_and_stopping_with_sigint_leaves_a_valid_bag() {
    let domain = lfgp_test_support::domain();
    let tmp = Scratch::new("record-sim");
    let sim = lfgp(domain, &["sim", "--ros-args", "-p", "seed:=5", "--log-level", "warn"]).spawn().unwrap();
    let out = tmp.join("live");
    let recorder = lfgp(domain, &["bag", "record", out.to_str().unwrap(), "--all", "--compression", "lz4"]).spawn().unwrap();
    // Lockstep without a policy: the pending observation is re-published every 100 ms.
    let deadline = std::time::Instant::now() + Duration::from_secs(40);
    while !out.join("metadata.yaml").exists()
        && std::fs::read_dir(&out).map_or(true, |d| d.count() == 0)
        && std::time::Instant::now() < deadline
    {
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(4));
    let _ = std::process::Command::new("kill").args(["-INT", &recorder.id().to_string()]).status();
    let stopped = wait_bounded(recorder, Duration::from_secs(30), "bag record");
    let (_, sim_err) = terminate(sim);
    let (rout, rerr) = text(&stopped);
    assert!(stopped.status.success(), "{rout}\n{rerr}\nsim:\n{sim_err}");
    assert!(rerr.contains("SIGINT"), "{rerr}");
    let check = wait_bounded(lfgp(0, &["bag", "check", out.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag check");
    assert!(check.status.success(), "{:?}", text(&check));
    let counts: BTreeMap<String, usize> = payloads(&out).into_iter().map(|(t, v)| (t, v.len())).collect();
    assert!(counts.get("/lfgp/observation").copied().unwrap_or(0) >= 5, "{counts:?}\n{rerr}");
    assert!(counts.get("/lfgp/task_status").copied().unwrap_or(0) >= 5, "{counts:?}");
    assert_eq!(counts.get("/lfgp/robot_description").copied(), Some(1), "the latched URDF, once: {counts:?}");
    assert!(counts.contains_key("/tf_static"), "{counts:?}");
    let reader = BagReader::open(&out).unwrap();
    let obs = reader.messages_on(&["/lfgp/observation"]).unwrap().next().unwrap().unwrap().decode::<lfgp_msgs::msg::Observation>().unwrap();
    assert_eq!(obs.id.step, 0, "nobody commanded, so the simulator waits at step 0");
}

#[test]
fn bad_requests_fail_clearly() {
    let domain = lfgp_test_support::domain();
    let tmp = Scratch::new("bag-bad");
    let missing = wait_bounded(
        lfgp(domain, &["bag", "play", tmp.join("nothing").to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(30),
        "bag play",
    );
    assert!(!missing.status.success() && text(&missing).1.contains("cannot open"), "{:?}", text(&missing));
    let out = tmp.join("rec");
    let unknown = wait_bounded(
        lfgp(domain, &["bag", "record", out.to_str().unwrap(), "--topics", "/chatter", "--discovery-timeout-s", "1"]).spawn().unwrap(),
        Duration::from_secs(30),
        "bag record",
    );
    let (_, err) = text(&unknown);
    assert!(!unknown.status.success() && err.contains("/chatter") && err.contains("type is unknown"), "{err}");
    assert!(!out.exists(), "nothing is created for a request that cannot be recorded");
    let custom = wait_bounded(
        lfgp(domain, &["bag", "record", out.to_str().unwrap(), "--all", "--custom", "novalue"]).spawn().unwrap(),
        Duration::from_secs(30),
        "bag record",
    );
    assert!(!custom.status.success() && text(&custom).1.contains("KEY=VALUE"), "{:?}", text(&custom));
}

/// A live agent in this process: answers every observation in `namespace` with a command
/// carrying its id (again every 300 ms while no new observation comes, in case the first was
/// sent before the player matched us). Returns how many distinct observations it answered.
fn answering_agent(domain: u16, namespace: &str, stop: std::sync::Arc<std::sync::atomic::AtomicBool>) -> std::thread::JoinHandle<usize> {
    use futures::StreamExt as _;
    use lfgp_msgs::msg::{Command, Intention, Observation, TaskStatus};
    use lfgp_runtime::{DdsConfig, DiscoveryRange, NodeSpec, RosArgs, RosNode, qos};
    let namespace = namespace.to_string();
    std::thread::spawn(move || {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        runtime.block_on(async move {
            let context = DdsConfig { domain_id: domain, range: DiscoveryRange::Localhost }.context().unwrap();
            let mut node =
                RosNode::start(&context, NodeSpec { namespace, ..NodeSpec::new("agent", Vec::new()) }, RosArgs::default()).unwrap();
            let observations = node.subscription::<Observation>("observation", qos::control_stream()).unwrap();
            // Subscribed only so that the player, waiting for subscribers, sees every topic matched.
            let _intentions = node.subscription::<Intention>("intention", qos::intention()).unwrap();
            let _statuses = node.subscription::<TaskStatus>("task_status", qos::control_stream()).unwrap();
            let commands = node.publisher::<Command>("command", qos::control_stream()).unwrap();
            let mut stream = Box::pin(observations.async_stream());
            let mut answered = std::collections::HashSet::new();
            let mut last: Option<Command> = None;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                match tokio::time::timeout(Duration::from_millis(300), stream.next()).await {
                    Ok(Some(Ok((obs, _)))) => {
                        if answered.insert((obs.id.episode, obs.id.step)) {
                            let cmd = Command {
                                id: obs.id.clone(),
                                action: [0.1, 0.0, 0.0, -1.0],
                                task: "live".into(),
                                source: "test-agent".into(),
                                ..Command::default()
                            };
                            commands.async_publish(cmd.clone()).await.unwrap();
                            last = Some(cmd);
                        }
                    }
                    _ => {
                        if let Some(cmd) = &last {
                            commands.async_publish(cmd.clone()).await.unwrap();
                        }
                    }
                }
            }
            answered.len()
        })
    })
}

#[test]
fn lockstep_play_waits_for_a_live_agent_to_answer_every_observation() {
    let domain = lfgp_test_support::domain();
    let tmp = Scratch::new("play-lockstep");
    let bag = tmp.join("bag");
    collect_reach_bag(&bag, 5, 8);
    let recorded = payloads(&bag);
    let observations = recorded["/lfgp/observation"].len();
    let total: usize = recorded.values().map(Vec::len).sum();
    let commands = recorded["/lfgp/command"].len();

    // Without an agent, lockstep stops at the first answered observation, with a clear error.
    let alone = wait_bounded(
        lfgp(
            domain,
            &[
                "bag",
                "play",
                bag.to_str().unwrap(),
                "--lockstep",
                "--lockstep-timeout-s",
                "2",
                "--quiet",
                "--ros-args",
                "-r",
                "__ns:=/nobody",
            ],
        )
        .spawn()
        .unwrap(),
        Duration::from_secs(60),
        "bag play --lockstep",
    );
    assert!(!alone.status.success() && text(&alone).1.contains("no live command answered"), "{:?}", text(&alone));

    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let agent = answering_agent(domain, "/lock", stop.clone());
    let played = wait_bounded(
        lfgp(
            domain,
            &[
                "bag",
                "play",
                bag.to_str().unwrap(),
                "--lockstep",
                "--wait-for-subscribers-s",
                "30",
                "--quiet",
                "--ros-args",
                "-r",
                "__ns:=/lock",
            ],
        )
        .spawn()
        .unwrap(),
        Duration::from_secs(120),
        "bag play --lockstep",
    );
    std::thread::sleep(Duration::from_millis(500));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let answered = agent.join().unwrap();
    let (pout, perr) = text(&played);
    assert!(played.status.success(), "{pout}\n{perr}");
    // The recorded commands stay in the bag: the live agent's take their place.
    assert_eq!(value(&pout, "messages") as usize, total - commands, "{pout}");
    assert_eq!(answered, observations, "the agent saw every observation");
}
