//! The simulator as a ROS 2 node, checked from outside: `lfgp driver-check` (the contract check a
//! robot driver must also pass) against the lockstep and the real-time simulator, a Cyclone DDS
//! peer that drives it with NaN, huge and wrong-id commands, parameter errors, and the picture.

use crate::common::*;
use std::time::Duration;

fn spawn_sim(domain: u16, extra: &[&str]) -> std::process::Child {
    let mut args = vec!["sim", "--ros-args"];
    args.extend_from_slice(extra);
    lfgp(domain, &args).spawn().unwrap()
}

#[test]
fn driver_check_passes_against_the_lockstep_simulator() {
    let domain = lfgp_test_support::domain();
    let sim = spawn_sim(domain, &["-p", "seed:=3"]);
    let check =
        wait_bounded(lfgp(domain, &["driver-check", "--timeout-s", "20"]).spawn().unwrap(), Duration::from_secs(60), "driver-check");
    let (sim_out, sim_err) = terminate(sim);
    let (out, err) = text(&check);
    assert!(check.status.success(), "driver-check failed:\n{out}\n{err}\nsim:\n{sim_out}\n{sim_err}");
    assert!(out.contains("driver-check ok=true"), "{out}");
    for needed in [
        "[ ok ] lockstep",
        "[ ok ] commands: 40 of 40",
        "[ ok ] reset: ok=true",
        "[ ok ] reset rejects a bad variant",
        "[ ok ] robot_description",
    ] {
        assert!(err.contains(needed), "missing '{needed}' in:\n{err}");
    }
    assert!(sim_err.contains("steps: 40"), "the simulator stepped once per command: {sim_err}");
}

#[test]
fn driver_check_passes_against_a_real_time_simulator_in_a_namespace() {
    let domain = lfgp_test_support::domain();
    let sim = spawn_sim(domain, &["-r", "__ns:=/actor_2", "-p", "mode:=realtime", "-p", "rate_hz:=20.0"]);
    let check = wait_bounded(
        lfgp(domain, &["driver-check", "--ros-args", "-r", "__ns:=/actor_2"]).spawn().unwrap(),
        Duration::from_secs(60),
        "driver-check",
    );
    let (_, sim_err) = terminate(sim);
    let (out, err) = text(&check);
    assert!(check.status.success(), "{out}\n{err}\nsim:\n{sim_err}");
    assert!(err.contains("[ ok ] control rate: real time"), "{err}");
    assert!(sim_err.contains("missing:"), "real-time mode counts steps without a command: {sim_err}");
}

#[test]
fn driver_check_fails_clearly_without_an_environment() {
    let out = wait_bounded(
        lfgp(lfgp_test_support::domain(), &["driver-check", "--timeout-s", "2"]).spawn().unwrap(),
        Duration::from_secs(30),
        "driver-check",
    );
    let (stdout, stderr) = text(&out);
    assert!(!out.status.success());
    assert!(stdout.contains("driver-check ok=false") && stderr.contains("no observation"), "{stdout}\n{stderr}");
}

#[test]
fn fuzzed_commands_never_crash_the_simulator_and_are_never_applied_blindly() {
    // Also: with publish_clock the simulator publishes rosgraph_msgs/Clock, one 50 ms tick a step.
    let domain = lfgp_test_support::domain();
    let sim = spawn_sim(domain, &["-p", "publish_clock:=true"]);
    let driver = peer(domain, &["drive", "--count", "80", "--seconds", "40", "--clock"]).spawn().unwrap();
    let peer_out = wait_bounded(driver, Duration::from_secs(60), "cyclone driver");
    let (_, sim_err) = terminate(sim);
    let (pout, perr) = text(&peer_out);
    assert!(peer_out.status.success(), "{pout}\n{perr}\nsim:\n{sim_err}");
    assert_eq!(peer_result(&pout)["steps"], 80, "{pout}");
    // The simulator survived to a clean shutdown and counted every kind of bad command.
    let counters = sim_err.lines().find(|l| l.contains("sim stopping")).unwrap_or_else(|| panic!("no clean shutdown:\n{sim_err}"));
    let count = |key: &str| -> u64 {
        let rest = &counters[counters.find(&format!("{key}: ")).unwrap_or_else(|| panic!("{key} in {counters}")) + key.len() + 2..];
        rest.split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
    };
    assert!(count("non_finite") >= 10, "{counters}");
    assert!(count("clipped") >= 5, "{counters}");
    assert!(count("wrong_id") >= 20, "{counters}");
}

#[test]
fn wrong_simulator_parameters_stop_it_with_a_clear_message() {
    for (param, needle) in [
        ("mode:=fast", "parameter 'mode' = fast"),
        ("rate_hz:=0.0", "parameter 'rate_hz' = 0.0"),
        ("variant:=upside_down", "'unstack_stack'"),
    ] {
        let out = wait_bounded(lfgp(75, &["sim", "--ros-args", "-p", param]).spawn().unwrap(), Duration::from_secs(20), "lfgp sim");
        let (_, err) = text(&out);
        assert!(!out.status.success() && err.contains(needle), "{param}: {err}");
    }
}

#[test]
fn render_draws_an_episode() {
    let dir_scratch = lfgp_test_support::scratch("render");
    let dir = dir_scratch.path().to_path_buf();
    let png = dir.join("episode.png");
    let out = wait_bounded(
        lfgp(lfgp_test_support::domain(), &["sim", "render", "--seed", "3", "--out", png.to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(60),
        "render",
    );
    let (_, err) = text(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("stack success"), "the scripted stack succeeds and says so: {err}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(bytes.len() > 20_000, "a real picture, not an empty canvas: {} bytes", bytes.len());
}

#[test]
fn demo_drives_the_simulator_over_dds_to_a_stack() {
    let dir_scratch = lfgp_test_support::scratch("demo");
    let dir = dir_scratch.path().to_path_buf();
    let png = dir.join("demo.png");
    let out = wait_bounded(
        lfgp(lfgp_test_support::domain(), &["demo", "--seed", "3", "--out", png.to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(180),
        "demo",
    );
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("demo steps=360 stack_success=true"), "{stdout}");
    assert!(std::fs::metadata(&png).unwrap().len() > 20_000);
}
