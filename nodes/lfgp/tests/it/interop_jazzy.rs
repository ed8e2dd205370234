//! A real ROS 2 Jazzy beside the suite: rclpy on rmw_fastrtps_cpp (Jazzy's default RMW), from
//! the `ros-jazzy-*` wheels the test command installs (`tests/jazzy/setup.sh`), with
//! lfgp_msgs and tf2_msgs built by colcon against Jazzy's rosidl. The rclpy peer
//! (`tests/jazzy/peer.py`) drives sim_node, feeds policy_node and learner_node, calls reset
//! and uses rclpy's parameter client; rosidl's own type hashes are checked against ours.

use crate::common::*;
use crate::learner_node::{final_stats, learner_args};
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

/// The colcon workspace `tests/jazzy/setup.sh` built (`LFGP_JAZZY_WS` overrides).
fn jazzy_ws() -> PathBuf {
    let ws = std::env::var_os("LFGP_JAZZY_WS").map(PathBuf::from).unwrap_or_else(|| workspace().join("target/jazzy-ws"));
    assert!(
        ws.join("python").exists() && ws.join("install").exists(),
        "{} has no Jazzy workspace: run the README's test command (tests/run.sh), or tests/jazzy/setup.sh alone",
        ws.display()
    );
    ws
}

/// The rclpy peer running `args`, on `domain` over loopback with Fast DDS.
fn jazzy_peer(domain: u16, args: &[&str]) -> Command {
    let mut cmd = Command::new(jazzy_ws().join("python"));
    cmd.arg(workspace().join("tests/jazzy/peer.py")).args(args);
    dds_env(&mut cmd, domain).env("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp");
    cmd
}

/// Runs the peer to its end beside `node`, stops the node and returns the peer's JSON result
/// with the node's log, failing with both unless every check of the peer passed.
fn run_peer_beside(node: std::process::Child, domain: u16, args: &[&str], limit: Duration) -> (serde_json::Value, String) {
    let out = wait_bounded(jazzy_peer(domain, args).spawn().unwrap(), limit, "rclpy peer");
    std::thread::sleep(Duration::from_millis(500));
    let (_, log) = terminate(node);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "the rclpy peer found problems:\n{stdout}\n{stderr}\nthe node's log:\n{log}");
    let result = peer_result(&stdout);
    println!("rclpy peer {}: {result}", args[0]);
    (result, log)
}

fn expected_hash(type_name: &str) -> String {
    let (package_kind, name) = type_name.rsplit_once('/').unwrap();
    if package_kind.ends_with("/srv") && !name.ends_with("_Request") && !name.ends_with("_Response") {
        return match name.strip_suffix("_Event") {
            Some(service) => lfgp_msgs::type_hash::service_rihs01(&format!("{package_kind}/{service}")).unwrap().event,
            None => lfgp_msgs::type_hash::service_rihs01(type_name).unwrap().service,
        };
    }
    lfgp_msgs::type_hash::rihs01(type_name).unwrap_or_else(|e| panic!("{type_name}: {e}"))
}

#[test]
fn rosidl_of_jazzy_writes_the_type_hashes_the_suite_announces() {
    let share = jazzy_ws().join("install");
    let mut checked = Vec::new();
    for (package, kind, count) in [("lfgp_msgs", "msg", 7), ("lfgp_msgs", "srv", 1), ("tf2_msgs", "msg", 1)] {
        let dir = share.join(package).join("share").join(package).join(kind);
        let mut files: Vec<PathBuf> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "json")).collect();
        files.sort();
        assert_eq!(files.len(), count, "{}: {files:?}", dir.display());
        for file in files {
            let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
            for entry in json["type_hashes"].as_array().unwrap() {
                let name = entry["type_name"].as_str().unwrap();
                let theirs = entry["hash_string"].as_str().unwrap();
                assert_eq!(expected_hash(name), theirs, "{name} in {}", file.display());
                checked.push(name.to_string());
            }
        }
    }
    checked.sort();
    checked.dedup();
    for name in ["lfgp_msgs/msg/Observation", "lfgp_msgs/srv/ResetEnv", "lfgp_msgs/srv/ResetEnv_Event", "tf2_msgs/msg/TFMessage"] {
        assert!(checked.iter().any(|c| c == name), "{name} not among rosidl's hashes: {checked:?}");
    }
}

#[test]
fn a_jazzy_node_drives_sim_node_resets_it_and_sets_its_parameters() {
    let domain = lfgp_test_support::domain();
    let sim = lfgp(domain, &["sim", "--ros-args", "-p", "main_task:=reach"]).spawn().unwrap();
    let (result, log) = run_peer_beside(sim, domain, &["sim", "--steps", "40", "--node", "/lfgp/sim"], Duration::from_secs(150));
    assert_eq!(result["last_step"], 40, "{result}");
    assert!(log.contains("parameter 'lockstep_repeat_ms' set to 20"), "{log}");
    assert!(log.contains("refused to set 'seed'"), "{log}");
}

#[test]
fn a_jazzy_node_slows_a_realtime_sim_node_down() {
    let domain = lfgp_test_support::domain();
    let sim = lfgp(domain, &["sim", "--ros-args", "-r", "__ns:=/rt", "-p", "main_task:=reach", "-p", "mode:=realtime"]).spawn().unwrap();
    let (result, log) = run_peer_beside(sim, domain, &["sim-rate", "--ns", "/rt", "--node", "/rt/sim"], Duration::from_secs(90));
    assert!(log.contains("parameter 'rate_hz' set to 4"), "{result}\n{log}");
}

/// A reach actor (five heads) whose std is about 0.01: its train-mode samples lie within a few
/// hundredths of its eval action (and are not equal to it), so a uniform exploration action
/// stands out.
fn near_deterministic_actor(path: &std::path::Path) {
    use candle_core::{Device, Tensor};
    let bytes = lfgp_policy::PolicyActor::random(5, 16, 3).unwrap().to_safetensors().unwrap();
    let mut tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).unwrap();
    let last = (0..).take_while(|l| tensors.contains_key(&format!("policy.0.{l}.weight"))).last().unwrap();
    for head in 0..5 {
        let (w, b) = (format!("policy.{head}.{last}.weight"), format!("policy.{head}.{last}.bias"));
        let (rows, cols) = tensors[&w].dims2().unwrap();
        assert_eq!(rows, 8, "mean and std of four action dimensions");
        let mut weight = tensors[&w].to_vec2::<f32>().unwrap();
        let mut bias = tensors[&b].to_vec1::<f32>().unwrap();
        for row in 4..8 {
            weight[row] = vec![0.0; cols];
            bias[row] = -4.6; // softplus(-4.6) = 0.01
        }
        tensors.insert(w, Tensor::new(weight, &Device::Cpu).unwrap());
        tensors.insert(b, Tensor::new(bias, &Device::Cpu).unwrap());
    }
    lfgp_policy::PolicyActor::from_tensors(&tensors, 5).unwrap().save(path).unwrap();
}

#[test]
fn policy_node_answers_a_jazzy_node_and_follows_its_mode_and_exploration() {
    let domain = lfgp_test_support::domain();
    let scratch = Scratch::new("jazzy-policy");
    let actor = scratch.join("actor.safetensors");
    near_deterministic_actor(&actor);
    let checkpoint = format!("checkpoint_file:={}", actor.display());
    let policy =
        lfgp(domain, &["policy", "--ros-args", "-p", "main_task:=reach", "-p", "scheduler:=fixed", "-p", "mode:=eval", "-p", &checkpoint])
            .spawn()
            .unwrap();
    let (result, log) = run_peer_beside(policy, domain, &["policy", "--steps", "20", "--node", "/lfgp/policy"], Duration::from_secs(120));
    assert_eq!(result["answered"], 60, "{result}");
    assert!(log.contains("parameter 'mode' set to 'train'") && log.contains("now in train mode"), "{log}");
}

#[test]
fn learner_node_joins_jazzy_observation_and_command_streams_without_a_gap() {
    let domain = lfgp_test_support::domain();
    let scratch = Scratch::new("jazzy-learner");
    let out = scratch.join("run");
    let args = learner_args(
        "/lfgp",
        "[/j1]",
        &out,
        &["buffer_warmup:=100000", "total_env_steps:=100000", "eval_episodes:=0", "checkpoint_every_updates:=0"],
    );
    let learner = lfgp(domain, &args.iter().map(String::as_str).collect::<Vec<_>>()).spawn().unwrap();
    let (result, log) =
        run_peer_beside(learner, domain, &["streams", "--ns", "/j1", "--episodes", "3", "--steps", "50"], Duration::from_secs(150));
    assert_eq!(result["commands_sent"], 150, "{result}");
    let (transitions, gaps) = final_stats(&log);
    assert_eq!(gaps, 0, "{log}");
    assert_eq!(transitions, vec![("/j1".to_string(), 150)], "{log}");
}
