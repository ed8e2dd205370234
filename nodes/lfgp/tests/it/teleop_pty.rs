//! Keyboard teleop through a pseudo-terminal: `lfgp expert --teleop` runs inside a detached tmux
//! session; the test reads the screen with `capture-pane` and types with `send-keys`, like a
//! person: it closes the gripper and steers the tool over the nearest block until the prompted
//! close_gripper task succeeds, checks that the screen showed the task, the clock and the
//! success, quits with `q`, and reads the bag back: a labelled episode from `teleop:keyboard`.
//! The same again against a live simulator node over DDS (`--live --teleop`).
//!
//! tmux is a requirement of the test command (tests/run.sh installs it): without it this test
//! fails rather than skips.

use lfgp_bags::BagReader;
use lfgp_msgs::msg::{Command as CommandMsg, Intention};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Whole-test limit: each episode is at most 4.5 s of steps plus 2.5 s of pauses.
const SESSION_LIMIT: Duration = Duration::from_secs(180);

/// A private tmux server (its socket in the test's scratch directory), killed when dropped.
struct Tmux {
    socket: PathBuf,
}

impl Tmux {
    fn run(&self, args: &[&str]) -> Output {
        Command::new("tmux").arg("-S").arg(&self.socket).args(args).stdin(Stdio::null()).output().expect("tmux runs")
    }

    fn capture(&self) -> String {
        let out = self.run(&["capture-pane", "-p", "-t", "teleop"]);
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn keys(&self, keys: &str) {
        let out = self.run(&["send-keys", "-t", "teleop", "-l", keys]);
        assert!(out.status.success(), "send-keys failed: {}", String::from_utf8_lossy(&out.stderr));
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.run(&["kill-server"]);
    }
}

fn require_tmux() {
    let found = Command::new("tmux").arg("-V").output();
    assert!(
        found.as_ref().is_ok_and(|o| o.status.success()),
        "tmux is needed for the teleop pseudo-terminal test and missing; tests/run.sh installs it (apt-get install tmux)"
    );
}

/// The numbers after `x`, `y` and `z` on the screen row that starts with `label`.
fn position(screen: &str, label: &str) -> Option<[f32; 3]> {
    let row = screen.lines().find(|l| l.starts_with(label))?;
    let words: Vec<&str> = row.split_whitespace().collect();
    let value = |axis: &str| words.iter().position(|w| *w == axis).and_then(|i| words.get(i + 1)).and_then(|v| v.parse::<f32>().ok());
    Some([value("x")?, value("y")?, value("z")?])
}

/// The step shown by the `clock:` row.
fn clock_step(screen: &str) -> Option<u32> {
    let row = screen.lines().find(|l| l.starts_with("clock:"))?;
    let words: Vec<&str> = row.split_whitespace().collect();
    let i = words.iter().position(|w| *w == "step")?;
    words.get(i + 1)?.split('/').next()?.parse().ok()
}

fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    a.iter().zip(&b).map(|(p, q)| (p - q).powi(2)).sum::<f32>().sqrt()
}

/// Keys that move the tool towards `target`: one press per centimetre, at most three per axis
/// (what the demonstrator queues), none within 1.2 cm.
fn steering_keys(tool: [f32; 3], target: [f32; 3]) -> String {
    let mut keys = String::new();
    for (axis, (plus, minus)) in [('d', 'a'), ('w', 's'), ('r', 'f')].into_iter().enumerate() {
        let error = target[axis] - tool[axis];
        if error.abs() < 0.012 {
            continue;
        }
        let presses = ((error.abs() / 0.01).round() as usize).clamp(1, 3);
        keys.extend(std::iter::repeat_n(if error > 0.0 { plus } else { minus }, presses));
    }
    keys
}

fn scratch(name: &str) -> tempfile::TempDir {
    lfgp_test_support::scratch(&format!("teleop-{name}"))
}

fn shell_quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// What the screen showed while [`solve_close_gripper`] drove it.
struct Seen {
    prompt: bool,
    clock: bool,
    success: bool,
    /// The `last:` row that reported a kept episode.
    kept_line: String,
    last_screen: String,
}

/// Plays the person: closes the gripper and steers the tool 5 cm above the nearer block (Close
/// needs it still within 10 cm of a block) until the screen reports a kept episode.
fn solve_close_gripper(tmux: &Tmux, rc_file: &Path, err_file: &Path) -> Seen {
    let start = Instant::now();
    let mut seen = Seen { prompt: false, clock: false, success: false, kept_line: String::new(), last_screen: String::new() };
    loop {
        if start.elapsed() > SESSION_LIMIT || rc_file.exists() {
            panic!(
                "no kept episode within {:?} (lfgp exited: {}); last screen:\n{}\nstderr:\n{}",
                SESSION_LIMIT,
                rc_file.exists(),
                seen.last_screen,
                std::fs::read_to_string(err_file).unwrap_or_default()
            );
        }
        let screen = tmux.capture();
        seen.prompt |= screen.contains("PROMPT: CLOSE_GRIPPER");
        seen.success |= screen.contains("success: close_gripper YES");
        if let Some(step) = clock_step(&screen) {
            seen.clock |= step > 0 && screen.contains(&format!("step {step}/90"));
        }
        if let Some(line) = screen.lines().find(|l| l.starts_with("last:") && l.contains("SUCCESS, kept")) {
            seen.kept_line = line.to_string();
            seen.last_screen = screen;
            return seen;
        }
        if let (Some(tool), Some(blue), Some(green)) =
            (position(&screen, "tool  "), position(&screen, "blue  "), position(&screen, "green "))
        {
            let mut keys = String::new();
            if screen.contains("gripper: open") {
                keys.push('c');
            }
            let cube = if distance(tool, blue) <= distance(tool, green) { blue } else { green };
            keys += &steering_keys(tool, [cube[0], cube[1], cube[2] + 0.05]);
            if !keys.is_empty() {
                tmux.keys(&keys);
            }
        }
        seen.last_screen = screen;
        std::thread::sleep(Duration::from_millis(120));
    }
}

/// Quits with `q` and returns lfgp's exit status and stderr once the shell reported it.
fn quit(tmux: &Tmux, rc_file: &Path, err_file: &Path) -> (String, String) {
    tmux.keys("q");
    let start = Instant::now();
    while !rc_file.exists() {
        assert!(start.elapsed() < Duration::from_secs(60), "lfgp did not exit after q; screen:\n{}", tmux.capture());
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(100));
    (std::fs::read_to_string(rc_file).unwrap().trim().to_string(), std::fs::read_to_string(err_file).unwrap_or_default())
}

/// The bag holds one labelled close_gripper episode from the keyboard, as many pairs as the
/// screen said were kept.
fn assert_teleop_bag(bag: &Path, namespace: &str, seen: &Seen) {
    let report = lfgp_bags::check(bag).expect("the bag checks");
    assert!(report.messages > 0);
    let reader = BagReader::open(bag).unwrap();
    let custom = reader.custom_data();
    assert_eq!(custom.get("main_task").map(String::as_str), Some("stack"));
    assert_eq!(custom.get("tasks").map(String::as_str), Some("close_gripper"));
    let topic = |name: &str| format!("{namespace}/{name}");
    let commands: Vec<CommandMsg> =
        reader.messages_on(&[topic("command").as_str()]).unwrap().map(|m| m.unwrap().decode().unwrap()).collect();
    assert!(!commands.is_empty(), "no commands recorded");
    assert!(commands.iter().all(|c| c.task == "close_gripper"), "every command carries the close_gripper label");
    assert!(
        commands.iter().all(|c| c.source.starts_with("teleop:keyboard")),
        "sources: {:?}",
        commands.iter().map(|c| &c.source).collect::<Vec<_>>()
    );
    assert!(commands.iter().any(|c| c.source == "teleop:keyboard"), "the prompted task's own steps are the keyboard's");
    assert!(commands.iter().any(|c| c.action[3] > 0.0), "the gripper key was recorded");
    assert!(commands.iter().any(|c| c.action[..3].iter().any(|a| *a != 0.0)), "motion keys were recorded");
    let intentions: Vec<Intention> =
        reader.messages_on(&[topic("intention").as_str()]).unwrap().map(|m| m.unwrap().decode().unwrap()).collect();
    assert!(intentions.iter().any(|i| i.task == "close_gripper"), "the intention was announced");

    let data = lfgp_bags::read_expert_buffers(&[bag]).unwrap();
    let close = data.task("close_gripper").expect("a close_gripper buffer");
    assert_eq!(close.len(), commands.len(), "one transition per command");
    assert!(close.is_final.last().copied().unwrap_or(false), "the episode's last transition is final");
    let kept: usize = seen.kept_line.split_whitespace().skip_while(|w| *w != "kept").nth(1).and_then(|w| w.parse().ok()).unwrap_or(0);
    assert!(kept > 0 && close.len() >= kept, "the screen said '{}', the bag has {} pairs", seen.kept_line, close.len());
}

/// Starts `command` (a shell command line) in a detached 100×30 tmux session of its own server.
fn tmux_session(root: &Path, command: &str) -> Tmux {
    let tmux = Tmux { socket: root.join("tmux.sock") };
    let started = tmux.run(&["new-session", "-d", "-s", "teleop", "-x", "100", "-y", "30", command]);
    assert!(started.status.success(), "tmux new-session failed: {}", String::from_utf8_lossy(&started.stderr));
    tmux
}

#[test]
fn teleop_through_a_pseudo_terminal_records_a_labelled_episode() {
    require_tmux();
    let root = scratch("pty");
    let root = root.path();
    let (bag, rc_file, err_file) = (root.join("bag"), root.join("rc"), root.join("stderr"));
    // stderr goes to a file so log lines cannot disturb the screen; the shell keeps the pane
    // open after lfgp exits so the summary stays readable.
    let script = format!(
        "{} expert --teleop --main-task stack --tasks close_gripper --pairs-per-task 100 --seed 7 --out {} 2>{}; echo $? >{}; sleep 120",
        shell_quote(Path::new(env!("CARGO_BIN_EXE_lfgp"))),
        shell_quote(&bag),
        shell_quote(&err_file),
        shell_quote(&rc_file)
    );
    let tmux = tmux_session(root, &script);
    let seen = solve_close_gripper(&tmux, &rc_file, &err_file);
    assert!(seen.prompt, "the screen never prompted close_gripper:\n{}", seen.last_screen);
    assert!(seen.clock, "the screen never showed a running episode clock:\n{}", seen.last_screen);
    assert!(seen.success, "the screen never showed close_gripper's success:\n{}", seen.last_screen);
    let (rc, stderr) = quit(&tmux, &rc_file, &err_file);
    assert_eq!(rc, "0", "lfgp expert --teleop failed; stderr:\n{stderr}");
    let after = tmux.capture();
    assert!(after.contains("expert episodes="), "no summary after quitting:\n{after}");
    assert_teleop_bag(&bag, "/lfgp", &seen);
    drop(tmux); // its socket lives in root
}

/// Kills the simulator node when the test ends, however it ends.
struct Node(std::process::Child);

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn teleop_drives_a_live_simulator_node_over_dds() {
    require_tmux();
    let domain = lfgp_test_support::domain().to_string();
    let root = scratch("live");
    let root = root.path();
    let (bag, rc_file, err_file) = (root.join("bag"), root.join("rc"), root.join("stderr"));
    let lfgp = Path::new(env!("CARGO_BIN_EXE_lfgp"));
    let _sim = Node(
        Command::new(lfgp)
            .args(["sim", "--ros-args", "-r", "__ns:=/tele_1", "-p", "main_task:=stack", "--log-level", "warn"])
            .env("ROS_DOMAIN_ID", &domain)
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let script = format!(
        "ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST {} expert --live --teleop --main-task stack --tasks close_gripper --pairs-per-task 100 --seed 7 --live-timeout-s 60 --out {} --ros-args -r __ns:=/tele_1 --log-level warn 2>{}; echo $? >{}; sleep 120",
        shell_quote(lfgp),
        shell_quote(&bag),
        shell_quote(&err_file),
        shell_quote(&rc_file)
    );
    let tmux = tmux_session(root, &script);
    let seen = solve_close_gripper(&tmux, &rc_file, &err_file);
    assert!(seen.prompt && seen.clock, "the live screen showed no prompt or clock:\n{}", seen.last_screen);
    let (rc, stderr) = quit(&tmux, &rc_file, &err_file);
    assert_eq!(rc, "0", "lfgp expert --live --teleop failed; stderr:\n{stderr}");
    assert_teleop_bag(&bag, "/tele_1", &seen);
    drop(tmux); // its socket lives in root
}

#[test]
fn teleop_without_a_terminal_fails_clearly() {
    let root = scratch("notty");
    let root = root.path();
    let bag = root.join("bag");
    let out = Command::new(env!("CARGO_BIN_EXE_lfgp"))
        .args(["expert", "--teleop", "--out"])
        .arg(&bag)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "teleop without a terminal must fail");
    assert!(stderr.contains("needs an interactive terminal"), "unclear error: {stderr}");
    assert!(!bag.exists(), "no bag is created when teleop cannot start");
    let out = Command::new(env!("CARGO_BIN_EXE_lfgp")).args(["expert", "--tasks", "reach", "--out"]).arg(&bag).output().unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--tasks applies to keyboard teleop"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
