//! Wire compatibility against an independent DDS: the Cyclone DDS peer in `tests/interop/peer.py`
//! (Python `cyclonedds`, installed into `.venv` by the test command) talks to real `lfgp` nodes
//! over loopback. Every process is bounded by a timeout; each test uses its own domain id so
//! tests can run in parallel without hearing each other.

use crate::common::*;
use std::time::{Duration, Instant};

#[test]
fn rust_observations_reach_cyclone_and_its_commands_come_back_exactly() {
    let domain = lfgp_test_support::domain();
    let responder = peer(domain, &["respond", "--count", "60", "--seconds", "40", "--scale", "0.5", "--task", "peer"]).spawn().unwrap();
    let bench = lfgp(
        domain,
        &[
            "bench",
            "dds",
            "--external-responder",
            "--verify-scale",
            "0.5",
            "--verify-task",
            "peer",
            "--round-trips",
            "50",
            "--warmup",
            "10",
        ],
    )
    .spawn()
    .unwrap();
    let bench_out = wait_bounded(bench, Duration::from_secs(60), "lfgp bench dds");
    let peer_out = wait_bounded(responder, Duration::from_secs(60), "cyclone responder");
    let (bout, berr) = text(&bench_out);
    let (pout, perr) = text(&peer_out);
    assert!(bench_out.status.success(), "Rust side failed:\n{bout}\n{berr}\npeer:\n{pout}\n{perr}");
    assert!(bout.contains("verified 60 commands exactly"), "{bout}");
    assert!(peer_out.status.success(), "Cyclone side found problems:\n{pout}\n{perr}");
    let result = peer_result(&pout);
    assert_eq!(result["distinct_observations"], 60, "{result}");
    assert_eq!(result["problems"], serde_json::json!([]), "{result}");
}

#[test]
fn namespace_remap_params_file_and_overrides_take_effect_on_the_wire() {
    let domain = lfgp_test_support::domain();
    let dir_scratch = lfgp_test_support::scratch("interop");
    let dir = dir_scratch.path().to_path_buf();
    let params = dir.join("echo.yaml");
    std::fs::write(&params, "/**:\n  ros__parameters:\n    task: lift\n    action_scale: 0.75\n").unwrap();
    let echo = lfgp(
        domain,
        &[
            "bench",
            "dds",
            "--serve",
            "--ros-args",
            "-r",
            "__ns:=/actor_1",
            "--params-file",
            params.to_str().unwrap(),
            "-p",
            "action_scale:=0.25",
            "-p",
            "source:=echo:test",
        ],
    )
    .spawn()
    .unwrap();
    let initiator = peer(
        domain,
        &[
            "initiate",
            "--ns",
            "/actor_1",
            "--scale",
            "0.25",
            "--task",
            "lift",
            "--source",
            "echo:test",
            "--count",
            "20",
            "--seconds",
            "40",
            "--expect-log",
            "actor_1.dds_echo: /actor_1/dds_echo echoing /actor_1/observation",
        ],
    )
    .spawn()
    .unwrap();
    let peer_out = wait_bounded(initiator, Duration::from_secs(60), "cyclone initiator");
    let (eout, eerr) = terminate(echo);
    let (pout, perr) = text(&peer_out);
    assert!(peer_out.status.success(), "Cyclone side found problems:\n{pout}\n{perr}\necho node:\n{eout}\n{eerr}");
    assert_eq!(peer_result(&pout)["commands"], 20, "{pout}");
    // The peer sends an observation again when its answer is 200 ms late, and the echo answers
    // every copy: on a loaded machine it answers more than the 20 distinct ones.
    let answered: u64 = eerr
        .split("answered ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no answer count in the echo's log:\n{eerr}"));
    assert!(eerr.contains("SIGTERM received") && answered >= 20, "clean shutdown expected:\n{eerr}");
}

#[test]
fn misspelt_type_names_and_mismatched_qos_do_not_match() {
    let domain = lfgp_test_support::domain();
    // Nobody answers, so the Rust node re-sends its observation every 100 ms until it gives up.
    let bench = lfgp(domain, &["bench", "dds", "--external-responder", "--round-trips", "1", "--warmup", "0", "--timeout-ms", "9000"])
        .spawn()
        .unwrap();
    let checker = peer(domain, &["negative", "--count", "20", "--seconds", "8"]).spawn().unwrap();
    let peer_out = wait_bounded(checker, Duration::from_secs(40), "cyclone negative checker");
    let bench_out = wait_bounded(bench, Duration::from_secs(40), "lfgp bench dds");
    let (pout, perr) = text(&peer_out);
    assert!(peer_out.status.success(), "{pout}\n{perr}");
    let result = peer_result(&pout);
    assert_eq!(result["misspelt_type"], 0, "a misspelt type name must not match: {result}");
    assert_eq!(result["transient_local_reader"], 0, "a transient-local reader must not match a volatile writer: {result}");
    assert!(result["right"].as_u64().unwrap() >= 20, "the correctly typed reader must receive the re-sent observations: {result}");
    // And the Rust side reports the missing answer clearly instead of hanging.
    let (_, berr) = text(&bench_out);
    assert!(!bench_out.status.success() && berr.contains("no command answered observation 0"), "{berr}");
}

#[test]
fn a_wrong_parameter_value_stops_the_node_before_it_starts() {
    let domain = lfgp_test_support::domain();
    let start = Instant::now();
    let out = wait_bounded(
        lfgp(domain, &["bench", "dds", "--serve", "--ros-args", "-p", "action_scale:=3"]).spawn().unwrap(),
        Duration::from_secs(20),
        "lfgp",
    );
    let (_, err) = text(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("parameter 'action_scale' = 3") && err.contains("out of range [0, 1]") && err.contains("-p action_scale:=3"),
        "{err}"
    );
    let out = wait_bounded(
        lfgp(domain, &["bench", "dds", "--serve", "--ros-args", "-p", "task:=[1, 2]"]).spawn().unwrap(),
        Duration::from_secs(20),
        "lfgp",
    );
    assert!(text(&out).1.contains("parameter 'task'"), "{}", text(&out).1);
    let out = wait_bounded(
        lfgp(domain, &["bench", "dds", "--serve", "--ros-args", "--params-file", "/nonexistent/x.yaml"]).spawn().unwrap(),
        Duration::from_secs(20),
        "lfgp",
    );
    assert!(text(&out).1.contains("/nonexistent/x.yaml") && text(&out).1.contains("cannot read"), "{}", text(&out).1);
    let out = wait_bounded(lfgp(300, &["bench", "dds", "--serve"]).spawn().unwrap(), Duration::from_secs(20), "lfgp");
    assert!(text(&out).1.contains("ROS_DOMAIN_ID=300"), "{}", text(&out).1);
    assert!(start.elapsed() < Duration::from_secs(20));
}
