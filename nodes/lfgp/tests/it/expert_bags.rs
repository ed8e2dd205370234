//! Expert collections seen from outside: Python `mcap` + `mcap-ros2-support` and `rosbags`
//! decode every message of an `lfgp expert` bag to the values lfgp-bags reads, and guided play
//! over DDS against a running simulator (`lfgp expert --live`, what the `teleop_expert`
//! executable runs) records labelled commands and intentions that pass `lfgp bag check`.

use crate::common::*;
use lfgp_bags::BagReader;
use lfgp_msgs::msg::{Command, Intention, Observation, TaskStatus};
use lfgp_msgs::sensor_msgs::msg::JointState;
use lfgp_msgs::std_msgs::msg::String as StringMsg;
use lfgp_msgs::tf2_msgs::msg::TFMessage;
use lfgp_msgs::visualization_msgs::msg::MarkerArray;
use std::time::Duration;

/// Every message of the bag as lfgp-bags decodes it, in the Python checker's JSON form.
fn expected_json(bag: &std::path::Path) -> serde_json::Value {
    let reader = BagReader::open(bag).unwrap();
    let mut out = Vec::new();
    for m in reader.messages().unwrap() {
        let m = m.unwrap();
        let msg = match m.type_name() {
            "lfgp_msgs/msg/Observation" => serde_json::to_value(m.decode::<Observation>().unwrap()),
            "lfgp_msgs/msg/Command" => serde_json::to_value(m.decode::<Command>().unwrap()),
            "lfgp_msgs/msg/Intention" => serde_json::to_value(m.decode::<Intention>().unwrap()),
            "lfgp_msgs/msg/TaskStatus" => serde_json::to_value(m.decode::<TaskStatus>().unwrap()),
            "sensor_msgs/msg/JointState" => serde_json::to_value(m.decode::<JointState>().unwrap()),
            "tf2_msgs/msg/TFMessage" => serde_json::to_value(m.decode::<TFMessage>().unwrap()),
            "visualization_msgs/msg/MarkerArray" => serde_json::to_value(m.decode::<MarkerArray>().unwrap()),
            "std_msgs/msg/String" => serde_json::to_value(m.decode::<StringMsg>().unwrap()),
            other => panic!("unexpected type {other} in an expert bag"),
        }
        .unwrap();
        out.push(serde_json::json!({"topic": m.topic(), "type": m.type_name(), "log_time": m.log_time, "publish_time": m.publish_time, "msg": msg}));
    }
    serde_json::Value::Array(out)
}

fn run_python_checker(bag: &std::path::Path, expected: &std::path::Path) -> serde_json::Value {
    let script = workspace().join("crates/bags/tests/read_with_python.py");
    let child = std::process::Command::new(python())
        .arg(&script)
        .arg(bag)
        .arg("--expected")
        .arg(expected)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_bounded(child, Duration::from_secs(180), "the Python bag readers");
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "the Python readers disagree with lfgp-bags:\n{stdout}\n{stderr}");
    serde_json::from_str(stdout.lines().last().unwrap_or("{}")).unwrap_or_else(|e| panic!("{stdout}: {e}"))
}

#[test]
fn python_readers_decode_every_message_of_an_expert_bag_to_the_same_values() {
    let tmp = Scratch::new("expert-python");
    let out = tmp.join("reach");
    // Split by duration (collection clock: 50 ms a step), LZ4 chunks: the flags reach the writer.
    let run = wait_bounded(
        lfgp(
            0,
            &[
                "expert",
                "--main-task",
                "reach",
                "--pairs-per-task",
                "10",
                "--seed",
                "3",
                "--split-duration-s",
                "3",
                "--compression",
                "lz4",
                "--out",
                out.to_str().unwrap(),
            ],
        )
        .spawn()
        .unwrap(),
        Duration::from_secs(120),
        "lfgp expert",
    );
    assert!(run.status.success(), "{:?}", text(&run));
    let reader = BagReader::open(&out).unwrap();
    let files = reader.metadata().unwrap().relative_file_paths.clone();
    assert!(files.len() >= 2, "--split-duration-s 3 splits the bag: {files:?}");
    let expected = expected_json(&out);
    let count = expected.as_array().unwrap().len();
    let expected_path = tmp.join("expected.json");
    std::fs::write(&expected_path, serde_json::to_vec(&expected).unwrap()).unwrap();
    let summary = run_python_checker(&out, &expected_path);
    assert_eq!(summary["mcap"].as_u64(), Some(count as u64), "{summary}");
    assert_eq!(summary["rosbags"].as_u64(), Some(count as u64), "{summary}");
    for topic in ["/lfgp/observation", "/lfgp/command", "/lfgp/intention", "/lfgp/task_status"] {
        assert!(summary["topics"][topic].as_u64().unwrap_or(0) > 0, "{topic}: {summary}");
    }
    // The scene a viewer needs, by default: one joint_states, /tf and markers per observation.
    let observations = summary["topics"]["/lfgp/observation"].as_u64().unwrap();
    for topic in ["/lfgp/joint_states", "/tf", "/lfgp/markers"] {
        assert_eq!(summary["topics"][topic].as_u64(), Some(observations), "{topic}: {summary}");
    }
    for topic in ["/lfgp/robot_description", "/tf_static"] {
        assert_eq!(summary["topics"][topic].as_u64(), Some(1), "{topic}: {summary}");
    }
    assert_eq!(summary["qos"]["/lfgp/intention"][0].as_str(), Some("RELIABLE TRANSIENT_LOCAL KEEP_LAST(10)"), "{summary}");
    // Bad flag values are refused before anything is written.
    let bad = wait_bounded(
        lfgp(0, &["expert", "--main-task", "reach", "--split-size-mb=-1", "--out", tmp.join("bad").to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(30),
        "lfgp expert",
    );
    assert!(!bad.status.success() && text(&bad).1.contains("--split-size-mb"), "{:?}", text(&bad));
    assert!(!tmp.join("bad").exists());
}

/// An in-process reach collection of `pairs` pairs a task into `out`, with `extra` flags.
fn collect_reach(out: &std::path::Path, pairs: &str, extra: &[&str]) {
    let mut args = vec!["--main-task", "reach", "--pairs-per-task", pairs, "--main-task-pairs", pairs, "--seed", "4"];
    args.extend_from_slice(extra);
    collect_expert_bag(out, &args);
}

fn stamp_ns(t: &lfgp_msgs::builtin_interfaces::msg::Time) -> i64 {
    t.sec as i64 * 1_000_000_000 + t.nanosec as i64
}

#[test]
fn an_expert_bag_opens_in_rerun_with_the_robot_and_both_blocks_moving() {
    let tmp = Scratch::new("expert-rerun");
    let out = tmp.join("reach");
    collect_reach(&out, "4", &[]);
    let reader = BagReader::open(&out).unwrap();
    // Every scene message carries the simulation time of an observation's step.
    let observed: std::collections::BTreeSet<i64> = reader
        .messages_on(&["/lfgp/observation"])
        .unwrap()
        .map(|m| stamp_ns(&m.unwrap().decode::<Observation>().unwrap().header.stamp))
        .collect();
    let mut blue = std::collections::BTreeSet::new();
    let mut tf_count = 0;
    for m in reader.messages_on(&["/tf"]).unwrap() {
        let m = m.unwrap();
        let tf = m.decode::<TFMessage>().unwrap();
        let at = stamp_ns(&tf.transforms[0].header.stamp);
        assert!(observed.contains(&at), "a /tf message at {at} ns matches no observation");
        assert_eq!(m.log_time as i64, at, "logged at its step's time");
        let b = tf.transforms.iter().find(|t| t.child_frame_id == "blue_block").unwrap();
        blue.insert(format!("{:.4} {:.4} {:.4}", b.transform.translation.x, b.transform.translation.y, b.transform.translation.z));
        tf_count += 1;
    }
    assert_eq!(tf_count, observed.len());
    assert!(blue.len() > 3, "the blue block moves (reach, lift and move_object are in the list): {blue:?}");
    for m in reader.messages_on(&["/lfgp/joint_states"]).unwrap() {
        assert!(observed.contains(&stamp_ns(&m.unwrap().decode::<JointState>().unwrap().header.stamp)));
    }

    // Rerun's MCAP import turns robot_description into the Panda's geometry and /tf into frames.
    let mcap = reader.metadata().unwrap().relative_file_paths[0].clone();
    let rerun = python().parent().unwrap().join("rerun");
    let rrd = tmp.join("reach.rrd");
    let convert = std::process::Command::new(&rerun)
        .args(["mcap", "convert", out.join(&mcap).to_str().unwrap(), "-o", rrd.to_str().unwrap()])
        .output()
        .unwrap();
    let (_, log) = text(&convert);
    assert!(convert.status.success() && rrd.exists(), "rerun mcap convert failed:\n{log}");
    let print = std::process::Command::new(&rerun).args(["rrd", "print", "-vvv", rrd.to_str().unwrap()]).output().unwrap();
    let (contents, err) = text(&print);
    assert!(print.status.success(), "rerun rrd print failed: {err}");
    for link in ["panda_link1", "panda_link4", "panda_link7", "panda_hand", "panda_leftfinger"] {
        assert!(
            contents.lines().any(|l| l.contains("/panda/collision_geometries/") && l.contains(link)),
            "no URDF geometry entity for {link}; entities:\n{log}"
        );
    }
    assert!(contents.contains("Transform3D:child_frame"), "no transforms decoded from /tf");
    for frame in ["panda_link1", "panda_link7", "panda_grasptarget", "blue_block", "green_block"] {
        let rows = contents.matches(&format!("\"{frame}\"")).count().max(contents.matches(frame).count());
        assert!(rows >= tf_count, "{frame}: {rows} transforms in the recording, {tf_count} /tf messages in the bag");
    }

    // --no-scene: the four contract topics only.
    let bare = tmp.join("bare");
    collect_reach(&bare, "4", &["--no-scene"]);
    let topics: Vec<String> = BagReader::open(&bare)
        .unwrap()
        .metadata()
        .unwrap()
        .topics_with_message_count
        .iter()
        .map(|t| t.topic_metadata.name.clone())
        .collect();
    let mut sorted = topics.clone();
    sorted.sort();
    assert_eq!(sorted, ["/lfgp/command", "/lfgp/intention", "/lfgp/observation", "/lfgp/task_status"], "{topics:?}");
}

#[test]
fn guided_play_over_dds_records_labelled_commands_and_intentions() {
    let domain = lfgp_test_support::domain();
    let tmp = Scratch::new("expert-live");
    // The scene of every step, not at most 20 per second: the collection runs far faster.
    let sim = lfgp(
        domain,
        &["sim", "--ros-args", "-r", "__ns:=/live_1", "-p", "main_task:=reach", "-p", "visual_rate_hz:=1000", "--log-level", "warn"],
    )
    .spawn()
    .unwrap();
    let out = tmp.join("live");
    let run = wait_bounded(
        lfgp(
            domain,
            &[
                "expert",
                "--live",
                // Discovery of the reset service took over the default 20 s once on a loaded
                // 2-core CI run (the other interop tests start DDS participants beside it).
                "--live-timeout-s",
                "60",
                "--main-task",
                "reach",
                "--pairs-per-task",
                "5",
                // As many main-task pairs as the others, not the single-task baselines' 5 × 5.
                "--main-task-pairs",
                "5",
                "--seed",
                "6",
                "--out",
                out.to_str().unwrap(),
                "--ros-args",
                "-r",
                "__ns:=/live_1",
            ],
        )
        .spawn()
        .unwrap(),
        Duration::from_secs(150),
        "lfgp expert --live",
    );
    let (sim_out, sim_err) = terminate(sim);
    let (stdout, stderr) = text(&run);
    assert!(run.status.success(), "{stdout}\n{stderr}\nsim:\n{sim_out}\n{sim_err}");
    assert!(stdout.starts_with("expert episodes="), "{stdout}");

    let check = wait_bounded(lfgp(0, &["bag", "check", out.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag check");
    assert!(check.status.success(), "{:?}", text(&check));
    let reader = BagReader::open(&out).unwrap();
    assert_eq!(reader.custom_data().get("collection").map(String::as_str), Some("live"));
    let tasks = ["open_gripper", "close_gripper", "reach", "lift", "move_object"];
    let mut intentions = Vec::new();
    for m in reader.messages_on(&["/live_1/intention"]).unwrap() {
        let i = m.unwrap().decode::<Intention>().unwrap();
        assert_eq!(i.scheduler, "guide");
        assert_eq!(i.tasks, tasks);
        assert_eq!(i.id.env, "/live_1", "stamped with the simulator's StepId");
        intentions.push(i.task);
    }
    let mut commands = 0;
    for m in reader.messages_on(&["/live_1/command"]).unwrap() {
        let c = m.unwrap().decode::<Command>().unwrap();
        assert!(tasks.contains(&c.task.as_str()), "labelled: {}", c.task);
        assert!(c.source.starts_with("expert:scripted"), "{}", c.source);
        assert!(intentions.contains(&c.task), "every label was announced first");
        commands += 1;
    }
    assert!(commands > 0 && !intentions.is_empty());
    // The scene the simulator published, matched to the kept steps by its stamps.
    let observed: std::collections::BTreeSet<i64> = reader
        .messages_on(&["/live_1/observation"])
        .unwrap()
        .map(|m| stamp_ns(&m.unwrap().decode::<Observation>().unwrap().header.stamp))
        .collect();
    let mut scene = 0;
    for m in reader.messages_on(&["/tf"]).unwrap() {
        let tf = m.unwrap().decode::<TFMessage>().unwrap();
        assert!(observed.contains(&stamp_ns(&tf.transforms[0].header.stamp)), "a /tf of a step that was not kept");
        scene += 1;
    }
    let kept = reader.messages_on(&["/live_1/observation"]).unwrap().count();
    assert!(scene * 2 >= kept, "{scene} /tf messages for {kept} kept observations");
    assert!(reader.messages_on(&["/live_1/joint_states"]).unwrap().count() > 0);
    let description = reader.messages_on(&["/live_1/robot_description"]).unwrap().next().expect("the URDF").unwrap();
    assert!(description.decode::<StringMsg>().unwrap().data.contains("<robot"));
    // The reader joins observations and commands over the wire ids: 4 regular + 1 final pair a task.
    let data = lfgp_bags::read_expert_buffers(&[&out]).unwrap();
    assert_eq!(data.tasks.keys().map(String::as_str).collect::<Vec<_>>(), {
        let mut t = tasks.to_vec();
        t.sort();
        t
    });
    for (task, buffer) in &data.tasks {
        assert_eq!(buffer.len(), 5, "{task}");
    }
    assert!(!sim_err.contains("panicked"), "{sim_err}");
}

#[test]
fn guided_play_over_dds_without_an_environment_fails_clearly() {
    let tmp = Scratch::new("expert-live-none");
    let out = tmp.join("none");
    let run = wait_bounded(
        lfgp(
            147,
            &[
                "expert",
                "--live",
                "--live-timeout-s",
                "2",
                "--main-task",
                "reach",
                "--out",
                out.to_str().unwrap(),
                "--ros-args",
                "-r",
                "__ns:=/nobody",
            ],
        )
        .spawn()
        .unwrap(),
        Duration::from_secs(60),
        "lfgp expert --live",
    );
    let (_, stderr) = text(&run);
    assert!(!run.status.success() && stderr.contains("no environment answered") && stderr.contains("/nobody/task_status"), "{stderr}");
    assert!(!out.exists(), "no bag without an environment");
}
