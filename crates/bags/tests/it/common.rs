//! Shared test helpers: temporary directories, a demonstration bag with known contents, and
//! the Python interpreter of the interop venv.
#![allow(dead_code)]

use lfgp_bags::{BagWriter, Qos, WriterOptions};
use lfgp_msgs::msg::{Command, Intention, Observation, StepId, TaskStatus};
use lfgp_msgs::std_msgs::msg::Header;
use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::time::{Duration, Instant};

/// A fresh directory under the system temp dir, removed when dropped (kept, for a look at the
/// files, when `LFGP_KEEP_TEST_DIRS` is set).
pub struct TempDir(Option<tempfile::TempDir>);

impl TempDir {
    pub fn new(name: &str) -> Self {
        TempDir(Some(lfgp_test_support::scratch(&format!("bags-{name}"))))
    }
    pub fn path(&self) -> &Path {
        self.0.as_ref().expect("present until dropped").path()
    }
    pub fn join(&self, p: &str) -> PathBuf {
        self.path().join(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if let Some(dir) = self.0.take()
            && std::env::var_os("LFGP_KEEP_TEST_DIRS").is_some()
        {
            eprintln!("kept {}", dir.keep().display());
        }
    }
}

pub const OBS: &str = "/lfgp/observation";
pub const CMD: &str = "/lfgp/command";
pub const INTENTION: &str = "/lfgp/intention";
pub const STATUS: &str = "/lfgp/task_status";
pub const ENV: &str = "/lfgp";
pub const TASKS: [&str; 6] = ["open_gripper", "close_gripper", "stack", "lift", "reach", "move_object"];

/// One message as written, with its JSON form (for the Python readers).
#[derive(Clone, Debug)]
pub struct Written {
    pub topic: &'static str,
    pub type_name: &'static str,
    pub log_time: u64,
    pub publish_time: u64,
    pub cdr: Vec<u8>,
    pub json: serde_json::Value,
}

/// The demonstration: episode 0 has 30 steps (reach for steps 0–14, then lift), and reaches
/// lift's success; episode 1 has 20 steps of stack and fails. Each episode has `steps + 1`
/// observations (the last one truncated), one command per step but the last observation,
/// an intention at each switch and a task_status per observation.
pub struct Demo {
    pub messages: Vec<Written>,
}

pub fn state(episode: u64, step: u32) -> [f32; 59] {
    std::array::from_fn(|i| episode as f32 * 100.0 + step as f32 + i as f32 * 0.001 + 0.25)
}

fn stamp(t: u64) -> Header {
    let mut h = Header { frame_id: "base_link".into(), ..Default::default() };
    h.stamp.sec = (t / 1_000_000_000) as i32;
    h.stamp.nanosec = (t % 1_000_000_000) as u32;
    h
}

pub const T0: u64 = 1_760_000_000_000_000_000;

/// (episode, steps, [(first step, task)]).
pub type Plan = Vec<(u64, u32, Vec<(u32, &'static str)>)>;

pub fn demo_plan() -> Plan {
    vec![(0, 30, vec![(0, "reach"), (15, "lift")]), (1, 20, vec![(0, "stack")])]
}

impl Demo {
    pub fn build() -> Demo {
        let mut messages = Vec::new();
        let mut t = T0;
        let mut push = |topic, type_name, log: u64, publish: u64, cdr: Vec<u8>, json| {
            messages.push(Written { topic, type_name, log_time: log, publish_time: publish, cdr, json })
        };
        for (episode, steps, plan) in demo_plan() {
            for step in 0..=steps {
                let id = StepId { env: ENV.into(), episode, step };
                let task = plan.iter().rev().find(|(s, _)| *s <= step).map(|(_, t)| *t).unwrap_or("");
                if let Some((_, switch)) = plan.iter().find(|(s, _)| *s == step) {
                    let i = Intention {
                        header: stamp(t),
                        id: id.clone(),
                        task: switch.to_string(),
                        tasks: TASKS.iter().map(|s| s.to_string()).collect(),
                        index: TASKS.iter().position(|x| x == switch).unwrap_or(0) as u8,
                        scheduler: "fixed".into(),
                        probabilities: vec![0.1, 0.1, 0.5, 0.1, 0.1, 0.1],
                    };
                    push(
                        INTENTION,
                        "lfgp_msgs/msg/Intention",
                        t + 50_000,
                        t,
                        lfgp_msgs::cdr::to_bytes(&i).unwrap(),
                        serde_json::to_value(&i).unwrap(),
                    );
                }
                let o = Observation { header: stamp(t), id: id.clone(), state: state(episode, step), truncated: step == steps };
                push(
                    OBS,
                    "lfgp_msgs/msg/Observation",
                    t + 100_000,
                    t,
                    lfgp_msgs::cdr::to_bytes(&o).unwrap(),
                    serde_json::to_value(&o).unwrap(),
                );
                let lift_done = episode == 0 && step >= 25;
                let s = TaskStatus {
                    header: stamp(t),
                    id: id.clone(),
                    tasks: TASKS.iter().map(|s| s.to_string()).collect(),
                    success: TASKS.iter().map(|x| (*x == "lift" && lift_done) || (*x == "reach" && episode == 0 && step >= 10)).collect(),
                    reward: TASKS.iter().enumerate().map(|(i, _)| i as f32 * 0.5 + step as f32 * 0.01).collect(),
                };
                push(
                    STATUS,
                    "lfgp_msgs/msg/TaskStatus",
                    t + 150_000,
                    t,
                    lfgp_msgs::cdr::to_bytes(&s).unwrap(),
                    serde_json::to_value(&s).unwrap(),
                );
                if step < steps {
                    let c = Command {
                        header: stamp(t),
                        id,
                        action: [0.1 * step as f32, -0.5, episode as f32, if step.is_multiple_of(2) { -1.0 } else { 1.0 }],
                        task: task.to_string(),
                        source: "expert:scripted".into(),
                    };
                    push(
                        CMD,
                        "lfgp_msgs/msg/Command",
                        t + 200_000,
                        t + 10_000,
                        lfgp_msgs::cdr::to_bytes(&c).unwrap(),
                        serde_json::to_value(&c).unwrap(),
                    );
                }
                t += 20_000_000;
            }
        }
        Demo { messages }
    }

    pub fn count(&self, topic: &str) -> usize {
        self.messages.iter().filter(|m| m.topic == topic).count()
    }

    /// Writes the demonstration through the typed API (topics added with the contract's QoS).
    pub fn write(&self, dir: &Path, options: WriterOptions) -> lfgp_bags::BagMetadata {
        let mut bag = BagWriter::create(dir, options).expect("create bag");
        bag.add_topic::<Observation>(OBS, Qos::for_lfgp_topic(OBS)).unwrap();
        bag.add_topic::<Command>(CMD, Qos::for_lfgp_topic(CMD)).unwrap();
        bag.add_topic::<Intention>(INTENTION, Qos::for_lfgp_topic(INTENTION)).unwrap();
        bag.add_topic::<TaskStatus>(STATUS, Qos::for_lfgp_topic(STATUS)).unwrap();
        for m in &self.messages {
            match m.topic {
                OBS => bag.write(OBS, &lfgp_msgs::cdr::from_bytes::<Observation>(&m.cdr).unwrap(), m.log_time, m.publish_time),
                CMD => bag.write(CMD, &lfgp_msgs::cdr::from_bytes::<Command>(&m.cdr).unwrap(), m.log_time, m.publish_time),
                INTENTION => bag.write(INTENTION, &lfgp_msgs::cdr::from_bytes::<Intention>(&m.cdr).unwrap(), m.log_time, m.publish_time),
                _ => bag.write_cdr(m.topic, &m.cdr, m.log_time, m.publish_time),
            }
            .expect("write");
        }
        bag.finish().expect("finish")
    }

    /// The JSON the Python checker compares against.
    pub fn expected_json(&self) -> serde_json::Value {
        serde_json::Value::Array(
            self.messages
                .iter()
                .map(|m| serde_json::json!({"topic": m.topic, "type": m.type_name, "log_time": m.log_time, "publish_time": m.publish_time, "msg": m.json}))
                .collect(),
        )
    }
}

pub fn demo_options() -> WriterOptions {
    WriterOptions::default()
        .custom("environment", "lfgp_play_sim")
        .custom("main_task", "stack")
        .custom("protocol", "reset_based_single_intention")
        .custom("seed", "1")
}

/// The interop venv's interpreter: `LFGP_TEST_PYTHON`, else `<workspace>/.venv/bin/python`.
/// Panics with instructions when neither exists: these tests must not pass silently.
pub fn python() -> PathBuf {
    let p = std::env::var_os("LFGP_TEST_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python"));
    assert!(
        p.exists(),
        "the Python test peers are not installed ({} does not exist): run tests/run.sh from the workspace root, \
         which creates .venv with tests/interop/requirements.txt (or set LFGP_TEST_PYTHON)",
        p.display()
    );
    p
}

/// Runs the Python checker on `bag`, bounded by a timeout; returns its stdout, panics with its
/// output when it fails.
pub fn run_python_checker(bag: &Path, args: &[&str]) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_with_python.py");
    let out_path = bag.with_extension("python-out.txt");
    let err_path = bag.with_extension("python-err.txt");
    let out = std::fs::File::create(&out_path).unwrap();
    let err = std::fs::File::create(&err_path).unwrap();
    let mut child =
        Process::new(python()).arg(&script).arg(bag).args(args).stdin(Stdio::null()).stdout(out).stderr(err).spawn().expect("start python");
    let deadline = Instant::now() + Duration::from_secs(180);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the Python checker did not finish within 180 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    let _ = std::fs::remove_file(&out_path);
    let _ = std::fs::remove_file(&err_path);
    assert!(status.success(), "the Python checker failed ({status}) on {}:\n{stdout}\n{stderr}", bag.display());
    stdout
}
