//! Keyboard teleop through a pseudo-terminal: `lfgp expert --teleop` runs inside a detached tmux
//! session; the test reads the screen with `capture-pane` and types with `send-keys`, like a
//! person: it closes the gripper and steers the tool over the nearest block until the prompted
//! close_gripper task succeeds, checks that the screen showed the task, the clock and the
//! success, quits with `q`, and reads the bag back: a labelled episode from `teleop:keyboard`.
//! The same again against a live simulator node over DDS (`--live --teleop`), and a reach prompt
//! at the default teleop pace (5 steps per second) whose bag keeps 20 Hz simulation times.
//!
//! tmux is a requirement of the test command (tests/run.sh installs it): without it this test
//! fails rather than skips.

use lfgp_bags::BagReader;
use lfgp_msgs::msg::{Command as CommandMsg, Intention};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Whole-test limit: each episode is at most 18 s of steps (90 at the default 5 per second) plus
/// 2.5 s of pauses.
const SESSION_LIMIT: Duration = Duration::from_secs(240);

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
/// (what the demonstrator queues), none within `deadband` metres; and the most presses on one
/// axis (the steps they take to play out).
fn steering_keys(tool: [f32; 3], target: [f32; 3], deadband: f32) -> (String, u32) {
    let mut keys = String::new();
    let mut steps = 0;
    for (axis, (plus, minus)) in [('d', 'a'), ('w', 's'), ('r', 'f')].into_iter().enumerate() {
        let error = target[axis] - tool[axis];
        if error.abs() < deadband {
            continue;
        }
        let presses = ((error.abs() / 0.01).round() as usize).clamp(1, 3);
        keys.extend(std::iter::repeat_n(if error > 0.0 { plus } else { minus }, presses));
        steps = steps.max(presses as u32);
    }
    (keys, steps)
}

fn scratch(name: &str) -> tempfile::TempDir {
    lfgp_test_support::scratch(&format!("teleop-{name}"))
}

fn shell_quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// What the screen showed while [`solve`] drove it.
struct Seen {
    prompt: bool,
    clock: bool,
    success: bool,
    /// The `clock:` row of a running episode (step, seconds, pace).
    clock_row: String,
    /// The `last:` row that reported a kept episode.
    kept_line: String,
    last_screen: String,
}

/// A prompt the test solves like a person: its name on the screen, whether to close the gripper,
/// where to steer the tool (from the tool and the blue and green blocks) and how close.
struct Goal {
    task: &'static str,
    close_gripper: bool,
    target: fn(tool: [f32; 3], blue: [f32; 3], green: [f32; 3]) -> [f32; 3],
    deadband: f32,
}

/// Close: the gripper closed with the tool still within 10 cm of a block (steered 5 cm above the
/// nearer one).
const CLOSE_GRIPPER: Goal = Goal {
    task: "close_gripper",
    close_gripper: true,
    target: |tool, blue, green| {
        let cube = if distance(tool, blue) <= distance(tool, green) { blue } else { green };
        [cube[0], cube[1], cube[2] + 0.05]
    },
    deadband: 0.012,
};

/// Reach: the tool within 1.5 cm of the blue block's centre, gripper open.
const REACH: Goal = Goal { task: "reach", close_gripper: false, target: |_, blue, _| blue, deadband: 0.005 };

/// Plays the person until the screen reports a kept episode of `goal`'s prompt. New keys go out
/// only once the steps of the previous ones have been taken (the clock moved on), as a person
/// watching the tool would, so a slow pace does not pile up presses.
fn solve(tmux: &Tmux, rc_file: &Path, err_file: &Path, goal: &Goal) -> Seen {
    let start = Instant::now();
    let mut seen = Seen {
        prompt: false,
        clock: false,
        success: false,
        clock_row: String::new(),
        kept_line: String::new(),
        last_screen: String::new(),
    };
    let prompt = format!("PROMPT: {}", goal.task.to_uppercase());
    let success = format!("success: {} YES", goal.task);
    let mut wait_until_step: Option<u32> = None;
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
        seen.prompt |= screen.contains(&prompt);
        seen.success |= screen.contains(&success);
        let step = clock_step(&screen);
        if let Some(step) = step
            && step > 0
            && screen.contains(&format!("step {step}/90"))
        {
            seen.clock = true;
            seen.clock_row = screen.lines().find(|l| l.starts_with("clock:")).unwrap_or_default().to_string();
        }
        if let Some(line) = screen.lines().find(|l| l.starts_with("last:") && l.contains("SUCCESS, kept")) {
            seen.kept_line = line.to_string();
            seen.last_screen = screen;
            return seen;
        }
        // The steps of the last keys taken, or a new episode (the clock went back further than
        // those keys could have taken it forward): look again.
        let settled = match (wait_until_step, step) {
            (Some(until), Some(now)) => now >= until || until > now + 6,
            _ => true,
        };
        if let (true, Some(now), Some(tool), Some(blue), Some(green)) =
            (settled, step, position(&screen, "tool  "), position(&screen, "blue  "), position(&screen, "green "))
        {
            let mut keys = String::new();
            if goal.close_gripper && screen.contains("gripper: open") {
                keys.push('c');
            }
            let (steer, steps) = steering_keys(tool, (goal.target)(tool, blue, green), goal.deadband);
            keys += &steer;
            if !keys.is_empty() {
                tmux.keys(&keys);
                // The position shown lags the step taken by one redraw: one step more.
                wait_until_step = Some(now + steps.max(1) + 1);
            }
        }
        seen.last_screen = screen;
        std::thread::sleep(Duration::from_millis(60));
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

/// The bag holds one labelled episode of `task` from the keyboard, as many pairs as the screen
/// said were kept.
fn assert_teleop_bag(bag: &Path, namespace: &str, seen: &Seen, task: &str) {
    let report = lfgp_bags::check(bag).expect("the bag checks");
    assert!(report.messages > 0);
    let reader = BagReader::open(bag).unwrap();
    let custom = reader.custom_data();
    assert_eq!(custom.get("main_task").map(String::as_str), Some("stack"));
    assert_eq!(custom.get("tasks").map(String::as_str), Some(task));
    let topic = |name: &str| format!("{namespace}/{name}");
    let commands: Vec<CommandMsg> =
        reader.messages_on(&[topic("command").as_str()]).unwrap().map(|m| m.unwrap().decode().unwrap()).collect();
    assert!(!commands.is_empty(), "no commands recorded");
    assert!(commands.iter().all(|c| c.task == task), "every command carries the {task} label");
    assert!(
        commands.iter().all(|c| c.source.starts_with("teleop:keyboard")),
        "sources: {:?}",
        commands.iter().map(|c| &c.source).collect::<Vec<_>>()
    );
    assert!(commands.iter().any(|c| c.source == "teleop:keyboard"), "the prompted task's own steps are the keyboard's");
    assert!(commands.iter().any(|c| c.action[..3].iter().any(|a| *a != 0.0)), "motion keys were recorded");
    let intentions: Vec<Intention> =
        reader.messages_on(&[topic("intention").as_str()]).unwrap().map(|m| m.unwrap().decode().unwrap()).collect();
    assert!(intentions.iter().any(|i| i.task == task), "the intention was announced");

    let data = lfgp_bags::read_expert_buffers(&[bag]).unwrap();
    let close = data.task(task).expect("a buffer of the task");
    assert_eq!(close.len(), commands.len(), "one transition per command");
    assert!(close.is_final.last().copied().unwrap_or(false), "the episode's last transition is final");
    let kept: usize = seen.kept_line.split_whitespace().skip_while(|w| *w != "kept").nth(1).and_then(|w| w.parse().ok()).unwrap_or(0);
    assert!(kept > 0 && close.len() >= kept, "the screen said '{}', the bag has {} pairs", seen.kept_line, close.len());
}

/// Whether some recorded command closes the gripper.
fn commands_close_the_gripper(bag: &Path, namespace: &str) -> bool {
    let reader = BagReader::open(bag).unwrap();
    let topic = format!("{namespace}/command");
    reader.messages_on(&[topic.as_str()]).unwrap().any(|m| m.unwrap().decode::<CommandMsg>().unwrap().action[3] > 0.0)
}

/// The shell command line of an in-process `lfgp expert --teleop` for Stack with `args`: stderr
/// goes to a file so log lines cannot disturb the screen, and the shell keeps the pane open after
/// lfgp exits so the summary stays readable.
fn expert_script(args: &str, bag: &Path, err_file: &Path, rc_file: &Path) -> String {
    format!(
        "{} expert --teleop --main-task stack {args} --pairs-per-task 100 --out {} 2>{}; echo $? >{}; sleep 120",
        shell_quote(Path::new(env!("CARGO_BIN_EXE_lfgp"))),
        shell_quote(bag),
        shell_quote(err_file),
        shell_quote(rc_file)
    )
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
    let script = expert_script("--tasks close_gripper --seed 7", &bag, &err_file, &rc_file);
    let tmux = tmux_session(root, &script);
    let seen = solve(&tmux, &rc_file, &err_file, &CLOSE_GRIPPER);
    assert!(seen.prompt, "the screen never prompted close_gripper:\n{}", seen.last_screen);
    assert!(seen.clock, "the screen never showed a running episode clock:\n{}", seen.last_screen);
    assert!(seen.success, "the screen never showed close_gripper's success:\n{}", seen.last_screen);
    let (rc, stderr) = quit(&tmux, &rc_file, &err_file);
    assert_eq!(rc, "0", "lfgp expert --teleop failed; stderr:\n{stderr}");
    let after = tmux.capture();
    assert!(after.contains("expert episodes="), "no summary after quitting:\n{after}");
    assert!(commands_close_the_gripper(&bag, "/lfgp"), "the gripper key was recorded");
    assert_teleop_bag(&bag, "/lfgp", &seen, "close_gripper");
    drop(tmux); // its socket lives in root
}

/// A reach prompt at the default pace (5 steps per wall-clock second, not the 20 Hz control
/// rate): the screen says the pace and counts its seconds, and the bag's observations are 50 ms
/// of simulation time apart, not the 200 ms between the person's steps.
#[test]
fn teleop_completes_a_reach_prompt_at_the_default_pace() {
    require_tmux();
    let root = scratch("reach");
    let root = root.path();
    let (bag, rc_file, err_file) = (root.join("bag"), root.join("rc"), root.join("stderr"));
    let script = expert_script("--tasks reach --seed 3", &bag, &err_file, &rc_file);
    let tmux = tmux_session(root, &script);
    let started = Instant::now();
    let seen = solve(&tmux, &rc_file, &err_file, &REACH);
    assert!(seen.prompt && seen.clock && seen.success, "prompt, clock or success missing:\n{}", seen.last_screen);
    // 90 steps at 5 per second: an 18 s episode on the clock.
    assert!(seen.clock_row.contains("/18.0 s @5/s"), "the clock does not show the pace: {:?}", seen.clock_row);
    let (rc, stderr) = quit(&tmux, &rc_file, &err_file);
    assert_eq!(rc, "0", "lfgp expert --teleop failed; stderr:\n{stderr}");
    assert_teleop_bag(&bag, "/lfgp", &seen, "reach");
    let reader = BagReader::open(&bag).unwrap();
    let times: Vec<u64> = reader.messages_on(&["/lfgp/observation"]).unwrap().map(|m| m.unwrap().log_time).collect();
    let steps: Vec<u64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d < 1_000_000_000).collect();
    assert!(steps.len() >= 5 && steps.iter().all(|d| *d == 50_000_000), "observation spacing (ns): {steps:?}");
    // The person's steps took 200 ms each: the episode ran longer in wall-clock time than the
    // simulation time it recorded.
    let recorded_s = steps.len() as f64 * 0.05;
    assert!(started.elapsed().as_secs_f64() > 3.0 * recorded_s, "{:?} for {recorded_s} s of steps", started.elapsed());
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
    let seen = solve(&tmux, &rc_file, &err_file, &CLOSE_GRIPPER);
    assert!(seen.prompt && seen.clock, "the live screen showed no prompt or clock:\n{}", seen.last_screen);
    let (rc, stderr) = quit(&tmux, &rc_file, &err_file);
    assert_eq!(rc, "0", "lfgp expert --live --teleop failed; stderr:\n{stderr}");
    assert!(commands_close_the_gripper(&bag, "/tele_1"), "the gripper key was recorded");
    assert_teleop_bag(&bag, "/tele_1", &seen, "close_gripper");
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
    // A pace faster than the control rate, or one without --teleop, is refused before anything
    // starts.
    for (args, message) in [
        (&["expert", "--teleop", "--teleop-hz", "30", "--out"][..], "at most the control rate 20 Hz"),
        (&["expert", "--teleop-hz", "3", "--out"][..], "--teleop-hz applies to keyboard teleop"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_lfgp")).args(args).arg(&bag).stdin(Stdio::null()).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(message), "{args:?}: {stderr}");
        assert!(!bag.exists());
    }
}
