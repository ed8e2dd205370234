//! Helpers shared by the integration tests: real processes (the `lfgp` binary, the Python Cyclone
//! DDS peer) on loopback, each bounded by a timeout, each test on its own DDS domain.
#![allow(dead_code)]

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A fresh scratch directory named after the test, removed when dropped.
pub struct Scratch(tempfile::TempDir);

impl Scratch {
    pub fn new(what: &str) -> Scratch {
        Scratch(lfgp_test_support::scratch(what))
    }
    pub fn join(&self, name: &str) -> PathBuf {
        self.0.path().join(name)
    }
}

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

pub fn python() -> PathBuf {
    let path = std::env::var_os("LFGP_TEST_PYTHON").map(PathBuf::from).unwrap_or_else(|| workspace().join(".venv/bin/python"));
    assert!(
        path.exists(),
        "{} not found: the interop tests need the Python Cyclone DDS peer; run the README's test command (tests/run.sh), which creates .venv",
        path.display()
    );
    path
}

/// Collects an in-process expert bag into `out`: `lfgp expert` with `args` (main task, sizes,
/// seed, flags), failing the test with its output unless it succeeds.
pub fn collect_expert_bag(out: &Path, args: &[&str]) {
    let mut all = vec!["expert"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--out", out.to_str().unwrap()]);
    let run = wait_bounded(lfgp(0, &all).spawn().unwrap(), Duration::from_secs(120), "lfgp expert");
    assert!(run.status.success(), "{:?}", text(&run));
}

/// Applies the loopback-only DDS environment of one test.
pub fn dds_env(cmd: &mut Command, domain: u16) -> &mut Command {
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("CYCLONEDDS_URI", format!("file://{}", workspace().join("tests/interop/cyclonedds.xml").display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
}

pub fn lfgp(domain: u16, args: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_lfgp"));
    cmd.args(args);
    dds_env(&mut cmd, domain);
    cmd
}

pub fn peer(domain: u16, args: &[&str]) -> Command {
    let mut cmd = Command::new(python());
    cmd.arg(workspace().join("tests/interop/peer.py")).args(args);
    dds_env(&mut cmd, domain);
    cmd
}

/// Waits for a child, killing it if it outlives `limit`.
pub fn wait_bounded(mut child: Child, limit: Duration, what: &str) -> Output {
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
pub fn terminate(mut child: Child) -> (String, String) {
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

pub fn send_sigterm(pid: u32) {
    // `kill` from procps: portable, no libc dependency for one call.
    let _ = Command::new("kill").args(["-TERM", &pid.to_string()]).status();
}

pub fn text(out: &Output) -> (String, String) {
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The peer's one-line JSON result.
pub fn peer_result(stdout: &str) -> serde_json::Value {
    let line =
        stdout.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or_else(|| panic!("peer printed no result:\n{stdout}"));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("peer result is not JSON ({e}): {line}"))
}

/// A DDS participant of the test itself on `domain` (loopback only), as node `name` in `ns`.
pub fn test_node(domain: u16, ns: &str, name: &str) -> lfgp_runtime::RosNode {
    let domain = domain.to_string();
    let context = lfgp_runtime::DdsConfig::from_vars(|k| match k {
        "ROS_DOMAIN_ID" => Some(domain.clone()),
        "ROS_AUTOMATIC_DISCOVERY_RANGE" => Some("LOCALHOST".into()),
        _ => None,
    })
    .unwrap()
    .context()
    .unwrap();
    let args = lfgp_runtime::RosArgs::split(["--ros-args", "-r", &format!("__ns:={ns}")]).unwrap().1;
    lfgp_runtime::RosNode::start(&context, lfgp_runtime::NodeSpec::new(name, Vec::new()), args).unwrap()
}
