//! The `teleop_expert` executable: guided play against a simulator node over DDS (the node runs
//! in this test's process, on its own domain), free play, with ROS arguments for the namespace.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn teleop_expert_collects_free_play_from_a_simulator_node() {
    let domain = lfgp_test_support::domain();
    let (_, sim_args) = lfgp_runtime::RosArgs::split(["--ros-args", "-r", "__ns:=/bin_1", "-p", "main_task:=lift"]).unwrap();
    let dds = lfgp_runtime::DdsConfig { domain_id: domain, range: lfgp_runtime::DiscoveryRange::Localhost };
    std::thread::spawn(move || lfgp_sim_node::run_with(dds, sim_args));

    let dir_scratch = lfgp_test_support::scratch("teleop-expert-bin");
    let dir = dir_scratch.path().to_path_buf();
    let out = dir.join("play");
    let mut child = Command::new(env!("CARGO_BIN_EXE_teleop_expert"))
        .args(["--main-task", "lift", "--protocol", "free-play", "--free-play-steps", "90", "--pairs-per-task", "10", "--seed", "2"])
        .arg("--out")
        .arg(&out)
        .args(["--ros-args", "-r", "__ns:=/bin_1", "--log-level", "warn"])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(150) {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let output = child.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.starts_with("expert episodes="), "{stdout}");

    // Free play: every task in whole 45-step intentions, one intention message per switch.
    let data = lfgp_bags::read_expert_buffers(&[&out]).unwrap();
    assert!(data.tasks.len() >= 3, "{:?}", data.tasks.keys().collect::<Vec<_>>());
    let mut pairs = 0;
    for (task, buffer) in &data.tasks {
        assert!(buffer.len() >= 45 && buffer.len() % 45 == 0, "{task}: {} pairs", buffer.len());
        pairs += buffer.len();
    }
    let reader = lfgp_bags::BagReader::open(&out).unwrap();
    let intentions = reader.messages_on(&["/bin_1/intention"]).unwrap().count();
    assert_eq!(intentions, pairs / 45, "one intention per 45-step switch");
    assert!(lfgp_bags::check(&out).is_ok());
}
