//! `lfgp launch`: a whole (tiny) experiment in one process, and the same as separate processes
//! over DDS with two actors.

use crate::common::*;
use std::time::Duration;

/// Overrides that shrink the quick start to seconds.
const TINY: [&str; 24] = [
    "-p",
    "total_env_steps:=400",
    "-p",
    "bc_updates:=0",
    "-p",
    "buffer_warmup:=100",
    "-p",
    "exploration_steps:=100",
    "-p",
    "eval_every_steps:=200",
    "-p",
    "eval_episodes:=1",
    "-p",
    "eval_episode_steps:=20",
    "-p",
    "expert_pairs_per_task:=4",
    "-p",
    "expert_extra_final_pairs:=1",
    "-p",
    "hidden:=16",
    "-p",
    "disc_hidden:=16",
    "-p",
    "batch_size:=16",
];

#[test]
fn the_quickstart_file_runs_both_methods_in_process() {
    let scratch = Scratch::new("launch-in-process");
    let out = scratch.join("run");
    let file = workspace().join("params/quickstart.yaml");
    let mut args = vec!["launch".to_string(), file.display().to_string(), "--out".into(), out.display().to_string(), "--ros-args".into()];
    args.extend(TINY.iter().map(|s| s.to_string()));
    let child = lfgp(0, &args.iter().map(String::as_str).collect::<Vec<_>>()).spawn().unwrap();
    let output = wait_bounded(child, Duration::from_secs(600), "lfgp launch");
    let (stdout, stderr) = text(&output);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    let last = stdout.lines().last().unwrap_or_default();
    assert!(last.starts_with("launch main_task=reach lfgp=") && last.contains(" multitask_bc="), "{last}");
    for method in ["lfgp", "multitask_bc"] {
        let csv = std::fs::read_to_string(out.join(method).join("eval.csv")).unwrap();
        // Two evaluations (200 and 400) × 5 tasks, plus the header.
        assert_eq!(csv.lines().count(), 11, "{method}: {csv}");
        for f in ["learning_curves.png", "eval_table.md", "actor.safetensors"] {
            assert!(out.join(method).join(f).is_file(), "{method}/{f} is missing");
        }
    }
    assert!(out.join("comparison.png").is_file());
    assert!(out.join("expert_bag/metadata.yaml").is_file());
    assert!(out.join("lfgp/checkpoint/trainer.json").is_file());
}

#[test]
fn an_experiment_runs_as_separate_processes_with_two_actors() {
    let scratch = Scratch::new("launch-processes");
    let out = scratch.join("run");
    let file = scratch.join("two_actors.yaml");
    std::fs::write(
        &file,
        format!(
            "/**:\n  ros__parameters:\n    main_task: reach\nlaunch:\n  ros__parameters:\n    mode: processes\n    actors: 2\n/**/learner:\n  ros__parameters:\n    method: lfgp\n    scheduler: wrs\n    out_dir: {}\n",
            out.display()
        ),
    )
    .unwrap();
    let mut args = vec!["launch".to_string(), file.display().to_string(), "--ros-args".into()];
    args.extend(TINY.iter().map(|s| s.replacen("total_env_steps:=400", "total_env_steps:=800", 1)).flat_map(|s| {
        // Plain overrides reach the learner section in process; the learner node takes its own.
        if s == "-p" { vec![s] } else { vec![format!("learner:{s}")] }
    }));
    let child = lfgp(lfgp_test_support::domain(), &args.iter().map(String::as_str).collect::<Vec<_>>()).spawn().unwrap();
    let output = wait_bounded(child, Duration::from_secs(600), "lfgp launch --mode processes");
    let (stdout, stderr) = text(&output);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    let last = stdout.lines().last().unwrap_or_default();
    assert!(last.contains("mode=processes") && last.contains("actors=2") && last.contains("learner_ok=true"), "{last}");
    // Each actor's simulator and policy node share a CPU (pin_actors defaults to true).
    for actor in ["/actor_1", "/actor_2"] {
        assert!(stderr.contains(&format!("actor {actor} (simulator and policy node) pinned to CPU")), "{stderr}");
    }
    let csv = std::fs::read_to_string(out.join("eval.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4 * 5, "{csv}");
    let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("checkpoint/trainer.json")).unwrap()).unwrap();
    assert_eq!(state["env_steps"], 800);
    let streams = state["streams"].as_object().unwrap();
    assert!(streams.contains_key("/actor_1") && streams.contains_key("/actor_2"), "{streams:?}");
}
