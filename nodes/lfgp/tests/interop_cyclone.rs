//! Wire compatibility against an independent DDS: the Cyclone DDS peer in `tests/interop/peer.py`
//! (Python `cyclonedds`, installed into `.venv` by the test command) talks to real `lfgp` nodes
//! over loopback. Every process is bounded by a timeout; each test uses its own domain id so
//! tests can run in parallel without hearing each other.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

fn python() -> PathBuf {
    let path = std::env::var_os("LFGP_TEST_PYTHON").map(PathBuf::from).unwrap_or_else(|| workspace().join(".venv/bin/python"));
    assert!(
        path.exists(),
        "{} not found: the interop tests need the Python Cyclone DDS peer; run the README's test command (tests/run.sh), which creates .venv",
        path.display()
    );
    path
}

/// Applies the loopback-only DDS environment of one test.
fn dds_env(cmd: &mut Command, domain: u16) -> &mut Command {
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("CYCLONEDDS_URI", format!("file://{}", workspace().join("tests/interop/cyclonedds.xml").display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
}

fn lfgp(domain: u16, args: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_lfgp"));
    cmd.args(args);
    dds_env(&mut cmd, domain);
    cmd
}

fn peer(domain: u16, args: &[&str]) -> Command {
    let mut cmd = Command::new(python());
    cmd.arg(workspace().join("tests/interop/peer.py")).args(args);
    dds_env(&mut cmd, domain);
    cmd
}

/// Waits for a child, killing it if it outlives `limit`.
fn wait_bounded(mut child: Child, limit: Duration, what: &str) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "{what} did not finish within {limit:?}\nstdout:\n{}\nstderr:\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Stops a long-running node with SIGTERM (a clean shutdown) and returns its output.
fn terminate(mut child: Child) -> (String, String) {
    send_sigterm(child.id());
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut out = String::new();
    let mut err = String::new();
    child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    (out, err)
}

fn send_sigterm(pid: u32) {
    // `kill` from procps: portable, no libc dependency for one call.
    let _ = Command::new("kill").args(["-TERM", &pid.to_string()]).status();
}

fn text(out: &Output) -> (String, String) {
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The peer's one-line JSON result.
fn peer_result(stdout: &str) -> serde_json::Value {
    let line = stdout.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or_else(|| panic!("peer printed no result:\n{stdout}"));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("peer result is not JSON ({e}): {line}"))
}

#[test]
fn rust_observations_reach_cyclone_and_its_commands_come_back_exactly() {
    let domain = 61;
    let responder = peer(domain, &["respond", "--count", "60", "--seconds", "40", "--scale", "0.5", "--task", "peer"]).spawn().unwrap();
    let bench = lfgp(domain, &["bench", "dds", "--external-responder", "--verify-scale", "0.5", "--verify-task", "peer", "--round-trips", "50", "--warmup", "10"])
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
    let domain = 62;
    let dir = std::env::temp_dir().join(format!("lfgp-interop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let params = dir.join("echo.yaml");
    std::fs::write(&params, "/**:\n  ros__parameters:\n    task: lift\n    action_scale: 0.75\n").unwrap();
    let echo = lfgp(
        domain,
        &["bench", "dds", "--serve", "--ros-args", "-r", "__ns:=/actor_1", "--params-file", params.to_str().unwrap(), "-p", "action_scale:=0.25", "-p", "source:=echo:test"],
    )
    .spawn()
    .unwrap();
    let initiator = peer(
        domain,
        &["initiate", "--ns", "/actor_1", "--scale", "0.25", "--task", "lift", "--source", "echo:test", "--count", "20", "--seconds", "40", "--expect-log", "actor_1.dds_echo: /actor_1/dds_echo echoing /actor_1/observation"],
    )
    .spawn()
    .unwrap();
    let peer_out = wait_bounded(initiator, Duration::from_secs(60), "cyclone initiator");
    let (eout, eerr) = terminate(echo);
    let (pout, perr) = text(&peer_out);
    assert!(peer_out.status.success(), "Cyclone side found problems:\n{pout}\n{perr}\necho node:\n{eout}\n{eerr}");
    assert_eq!(peer_result(&pout)["commands"], 20, "{pout}");
    assert!(eerr.contains("SIGTERM received") && eerr.contains("answered 20 observations"), "clean shutdown expected:\n{eerr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn misspelt_type_names_and_mismatched_qos_do_not_match() {
    let domain = 63;
    // Nobody answers, so the Rust node re-sends its observation every 100 ms until it gives up.
    let bench = lfgp(domain, &["bench", "dds", "--external-responder", "--round-trips", "1", "--warmup", "0", "--timeout-ms", "9000"]).spawn().unwrap();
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
    let start = Instant::now();
    let out = wait_bounded(lfgp(64, &["bench", "dds", "--serve", "--ros-args", "-p", "action_scale:=3"]).spawn().unwrap(), Duration::from_secs(20), "lfgp");
    let (_, err) = text(&out);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("parameter 'action_scale' = 3") && err.contains("out of range [0, 1]") && err.contains("-p action_scale:=3"), "{err}");
    let out = wait_bounded(lfgp(64, &["bench", "dds", "--serve", "--ros-args", "-p", "task:=[1, 2]"]).spawn().unwrap(), Duration::from_secs(20), "lfgp");
    assert!(text(&out).1.contains("parameter 'task'"), "{}", text(&out).1);
    let out = wait_bounded(lfgp(64, &["bench", "dds", "--serve", "--ros-args", "--params-file", "/nonexistent/x.yaml"]).spawn().unwrap(), Duration::from_secs(20), "lfgp");
    assert!(text(&out).1.contains("/nonexistent/x.yaml") && text(&out).1.contains("cannot read"), "{}", text(&out).1);
    let out = wait_bounded(lfgp(300, &["bench", "dds", "--serve"]).spawn().unwrap(), Duration::from_secs(20), "lfgp");
    assert!(text(&out).1.contains("ROS_DOMAIN_ID=300"), "{}", text(&out).1);
    assert!(start.elapsed() < Duration::from_secs(20));
}
