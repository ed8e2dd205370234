//! `lfgp eval`: small random actors (a weight file, a learner checkpoint of each method) through
//! the whole command: table, eval.csv appended across runs, PNGs, the key=value last line, and
//! clear errors for checkpoints that are missing, corrupt or ambiguous.

use candle_core::{DType, Device};
use lfgp_learner::{DacLearner, LearnerConfig, LfgpLearner, NetworkSizes};
use lfgp_policy::PolicyActor;
use std::path::Path;
use std::process::{Command, Output};

fn scratch(name: &str) -> tempfile::TempDir {
    lfgp_test_support::scratch(&format!("eval-cli-{name}"))
}

fn lfgp_eval(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lfgp")).arg("eval").args(args).output().expect("run lfgp eval")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The last stdout line of a successful run.
fn last_line(out: &Output) -> String {
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "exit {:?}\nstdout:\n{stdout}\nstderr:\n{}", out.status, text(&out.stderr));
    stdout.lines().last().unwrap_or_default().to_string()
}

fn value<'a>(line: &'a str, key: &str) -> &'a str {
    line.split(' ').find_map(|kv| kv.strip_prefix(&format!("{key}="))).unwrap_or_else(|| panic!("no {key}= in {line}"))
}

fn assert_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(bytes.len() > 1000 && bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{} is no PNG", path.display());
}

#[test]
fn actor_file_is_evaluated_and_logged() {
    let dir = scratch("file");
    let dir = dir.path();
    let actor_path = dir.join("actor.safetensors");
    PolicyActor::random(6, 16, 3).unwrap().save(&actor_path).unwrap();
    let out_dir = dir.join("out");
    let actor = actor_path.to_str().unwrap();
    let out = out_dir.to_str().unwrap();
    let common = ["--main-task", "stack", "--method", "lfgp", "--episodes", "2", "--episode-steps", "12", "--out", out];
    let first = lfgp_eval(&[&[actor, "--threads", "2", "--env-steps", "100000", "--updates", "75000"][..], &common].concat());
    let line = last_line(&first);
    assert!(line.starts_with("eval main_task=stack method=lfgp "), "{line}");
    assert_eq!(value(&line, "episodes"), "12");
    assert_eq!(value(&line, "tasks"), "6");
    assert_eq!(value(&line, "env_steps"), "100000");
    for task in ["open_gripper", "close_gripper", "stack", "lift", "reach", "move_object"] {
        let rate: f64 = value(&line, &format!("rate_{task}")).parse().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{line}");
    }
    assert_eq!(value(&line, "success_rate"), value(&line, "rate_stack"));
    assert!(text(&first.stderr).contains("| **stack** (main) |"), "{}", text(&first.stderr));

    // A second evaluation appends to the same CSV; one thread gives the same numbers.
    let second = lfgp_eval(&[&[actor, "--threads", "1", "--env-steps", "200000"][..], &common].concat());
    let line2 = last_line(&second);
    assert_eq!(value(&line2, "rate_stack"), value(&line, "rate_stack"));
    let csv = std::fs::read_to_string(out_dir.join("eval.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 13, "{csv}");
    assert_eq!(lines[0], "env_steps,updates,method,task,success_rate,mean_return,mean_success_step,episodes");
    assert!(lines[1].starts_with("100000,75000,lfgp,open_gripper,"), "{csv}");
    assert!(lines[12].starts_with("200000,0,lfgp,move_object,"), "{csv}");
    assert!(lines[1..].iter().all(|l| l.ends_with(",2")), "{csv}");
    // Same episodes, same returns.
    let field = |l: &str, i: usize| l.split(',').nth(i).unwrap().to_string();
    assert_eq!(field(lines[3], 5), field(lines[9], 5));
    assert_png(&out_dir.join("learning_curves.png"));
    assert_png(&out_dir.join("eval_bars.png"));
    assert!(std::fs::read_to_string(out_dir.join("eval_table.md")).unwrap().contains("| move_object |"));
    assert!(!out_dir.join("cross_tasks.md").exists());

    // Full episodes: the same protocol figures, and the table of what each head brings about.
    let full = lfgp_eval(&[&[actor, "--full-episodes", "--env-steps", "300000"][..], &common].concat());
    let line3 = last_line(&full);
    for task in ["open_gripper", "close_gripper", "stack", "lift", "reach", "move_object"] {
        let key = format!("rate_{task}");
        assert_eq!(value(&line3, &key), value(&line, &key), "{line3}");
    }
    let cross = std::fs::read_to_string(out_dir.join("cross_tasks.md")).unwrap();
    assert!(cross.contains("| acting head | open_gripper | close_gripper | stack | lift | reach | move_object |"), "{cross}");
    assert_eq!(cross.lines().filter(|l| l.starts_with("| ") && l.contains("** |")).count(), 6, "{cross}");
    assert!(text(&full.stderr).contains("full episodes of 12 steps"), "{}", text(&full.stderr));

    // A corrupt eval.csv is refused before any episode runs.
    std::fs::write(out_dir.join("eval.csv"), "not,an,eval,log\n").unwrap();
    let refused = lfgp_eval(&[&[actor][..], &common].concat());
    assert!(!refused.status.success());
    assert!(text(&refused.stderr).contains("eval.csv:1: header"), "{}", text(&refused.stderr));
}

#[test]
fn learner_checkpoints_of_both_methods_are_evaluated() {
    let dir = scratch("ckpt");
    let dir = dir.path();
    let sizes = NetworkSizes { hidden: 16, disc_hidden: 16, ..NetworkSizes::default() };
    let lfgp_dir = dir.join("lfgp");
    LfgpLearner::new(sizes, LearnerConfig::default(), 1, DType::F32, &Device::Cpu).unwrap().save(&lfgp_dir).unwrap();
    let lfgp = lfgp_dir.to_str().unwrap();
    let ambiguous = lfgp_eval(&[lfgp, "--episodes", "1", "--episode-steps", "5"]);
    assert!(!ambiguous.status.success());
    assert!(
        text(&ambiguous.stderr).contains("--main-task is needed: 6 policy heads fit stack, unstack_stack, bring"),
        "{}",
        text(&ambiguous.stderr)
    );
    let line = last_line(&lfgp_eval(&[lfgp, "--main-task", "bring", "--episodes", "1", "--episode-steps", "5", "--tasks", "bring,reach"]));
    assert!(line.starts_with("eval main_task=bring method=lfgp "), "{line}");
    assert_eq!((value(&line, "tasks"), value(&line, "episodes")), ("2", "2"));

    let dac_dir = dir.join("dac");
    DacLearner::new(NetworkSizes { tasks: 1, ..sizes }, LearnerConfig::default(), 2, DType::F32, &Device::Cpu)
        .unwrap()
        .save(&dac_dir)
        .unwrap();
    let dac = dac_dir.to_str().unwrap();
    let line = last_line(&lfgp_eval(&[dac, "--main-task", "stack", "--episodes", "2", "--episode-steps", "5", "--threads", "1"]));
    assert!(line.starts_with("eval main_task=stack method=dac "), "{line}");
    assert_eq!((value(&line, "tasks"), value(&line, "episodes")), ("1", "2"));
    let wrong_task = lfgp_eval(&[dac, "--main-task", "stack", "--tasks", "lift", "--episodes", "1"]);
    assert!(text(&wrong_task.stderr).contains("only for the main task stack"), "{}", text(&wrong_task.stderr));
}

#[test]
fn missing_and_corrupt_checkpoints_are_clear_errors() {
    let dir = scratch("bad");
    let dir = dir.path();
    let err = |args: &[&str]| {
        let out = lfgp_eval(args);
        assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
        text(&out.stderr)
    };
    let missing = dir.join("missing.safetensors");
    let message = err(&[missing.to_str().unwrap(), "--main-task", "stack", "--method", "lfgp"]);
    assert!(message.contains("missing.safetensors") && message.contains("No such file"), "{message}");
    let corrupt = dir.join("corrupt.safetensors");
    std::fs::write(&corrupt, b"these are not weights").unwrap();
    let message = err(&[corrupt.to_str().unwrap(), "--main-task", "stack", "--method", "lfgp"]);
    assert!(message.contains("is not a safetensors actor file"), "{message}");
    let message = err(&[dir.to_str().unwrap(), "--main-task", "stack"]);
    assert!(message.contains("is not a checkpoint"), "{message}");
    std::fs::write(dir.join("state.json"), b"{ not json").unwrap();
    let message = err(&[dir.to_str().unwrap(), "--main-task", "stack"]);
    assert!(message.contains("state.json"), "{message}");
    let actor = dir.join("actor.safetensors");
    PolicyActor::random(6, 8, 0).unwrap().save(&actor).unwrap();
    let message = err(&[actor.to_str().unwrap(), "--main-task", "stack"]);
    assert!(message.contains("--method is needed"), "{message}");
    let message = err(&[actor.to_str().unwrap(), "--main-task", "insert", "--method", "lfgp"]);
    assert!(message.contains("6 policy heads") && message.contains("7 tasks"), "{message}");
}
