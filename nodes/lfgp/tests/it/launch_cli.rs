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

/// The quick start's three methods on one bag, two at a time and then one at a time: the same
/// files either way, byte for byte (each run depends only on its own settings and seed).
#[test]
fn the_quickstart_file_runs_its_three_methods_in_process() {
    let scratch = Scratch::new("launch-in-process");
    let file = workspace().join("params/quickstart.yaml");
    let run = |dir: &str, at_once: u32| {
        let out = scratch.join(dir);
        let mut args =
            vec!["launch".to_string(), file.display().to_string(), "--out".into(), out.display().to_string(), "--ros-args".into()];
        args.extend(TINY.iter().map(|s| s.to_string()));
        args.extend(["-p".to_string(), format!("launch:parallel_runs:={at_once}")]);
        let child = lfgp(0, &args.iter().map(String::as_str).collect::<Vec<_>>()).spawn().unwrap();
        let output = wait_bounded(child, Duration::from_secs(600), "lfgp launch");
        let (stdout, stderr) = text(&output);
        assert!(output.status.success(), "{stdout}\n{stderr}");
        (out, stdout, stderr)
    };
    let (out, stdout, stderr) = run("side-by-side", 2);
    assert!(stderr.contains("3 methods, 2 at a time"), "{stderr}");
    let last = stdout.lines().last().unwrap_or_default();
    assert!(last.starts_with("launch main_task=lift lfgp=") && last.contains(" dac=") && last.contains(" multitask_bc="), "{last}");
    for (method, tasks) in [("lfgp", 5), ("dac", 1), ("multitask_bc", 5)] {
        let csv = std::fs::read_to_string(out.join(method).join("eval.csv")).unwrap();
        // Two evaluations (200 and 400) of every task the method learns (DAC: the main task),
        // plus the header.
        assert_eq!(csv.lines().count(), 1 + 2 * tasks, "{method}: {csv}");
        for f in ["learning_curves.png", "eval_table.md", "actor.safetensors"] {
            assert!(out.join(method).join(f).is_file(), "{method}/{f} is missing");
        }
    }
    assert!(out.join("comparison.png").is_file());
    assert!(out.join("expert_bag/metadata.yaml").is_file());
    assert!(out.join("lfgp/checkpoint/trainer.json").is_file());

    let (alone, alone_stdout, alone_stderr) = run("one-at-a-time", 1);
    assert!(!alone_stderr.contains("at a time"), "{alone_stderr}");
    let fields =
        |line: &str| line.split(' ').filter(|f| !f.starts_with("collect_s=") && !f.starts_with("total_s=")).collect::<Vec<_>>().join(" ");
    assert_eq!(fields(alone_stdout.lines().last().unwrap_or_default()), fields(last));
    for method in ["lfgp", "dac", "multitask_bc"] {
        for f in ["eval.csv", "actor.safetensors"] {
            let (a, b) = (std::fs::read(out.join(method).join(f)).unwrap(), std::fs::read(alone.join(method).join(f)).unwrap());
            assert!(a == b, "{method}/{f} differs between the methods run side by side and one at a time");
        }
    }
}

/// A methods list naming a method twice is refused before anything runs: both would write
/// out_dir/<method>.
#[test]
fn a_methods_list_naming_a_method_twice_is_refused() {
    let scratch = Scratch::new("launch-methods-twice");
    let out = scratch.join("run");
    let file = scratch.join("twice.yaml");
    std::fs::write(&file, "launch:\n  ros__parameters:\n    methods: [dac, multitask_bc, dac]\n").unwrap();
    let args = ["launch", file.to_str().unwrap(), "--out", out.to_str().unwrap()];
    let output = wait_bounded(lfgp(0, &args).spawn().unwrap(), Duration::from_secs(60), "lfgp launch");
    let (stdout, stderr) = text(&output);
    assert!(!output.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("methods name dac twice (entries 1 and 3)"), "{stderr}");
    assert!(!out.join("expert_bag").exists(), "nothing was collected");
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

/// `--seeds`: one run per seed in its own directory (two at a time), each with its own expert
/// collection, then the report of them all: summary.csv with one row per run, summary.md and
/// figure4.png; `lfgp report` on the directory gives the same summary.
#[test]
fn seeds_run_in_their_own_directories_and_are_reported_together() {
    let scratch = Scratch::new("launch-seeds");
    let out = scratch.join("run");
    let file = workspace().join("params/quickstart.yaml");
    let mut args =
        vec!["launch".to_string(), file.display().to_string(), "--out".into(), out.display().to_string(), "--seeds".into(), "1,2".into()];
    args.push("--ros-args".into());
    args.extend(TINY.iter().map(|s| s.to_string()));
    let child = lfgp(0, &args.iter().map(String::as_str).collect::<Vec<_>>()).spawn().unwrap();
    let output = wait_bounded(child, Duration::from_secs(600), "lfgp launch --seeds");
    let (stdout, stderr) = text(&output);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    let last = stdout.lines().last().unwrap_or_default();
    assert!(last.starts_with("launch seeds=1,2 failed=0 ") && last.contains("lift:lfgp=") && last.contains("(n=2)"), "{last}");
    for seed in [1, 2] {
        let dir = out.join(format!("seed_{seed}"));
        // The quick start's LfGP acts with the wrs_hc scheduler: its runs are labelled as
        // params/<task>_lfgp.yaml's would be.
        for (method, label) in [("lfgp", "lfgp"), ("dac", "dac"), ("multitask_bc", "multitask_bc")] {
            let info: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join(method).join("run.json")).unwrap()).unwrap();
            assert_eq!((info["seed"].as_u64(), info["method"].as_str()), (Some(seed), Some(label)));
            assert!(dir.join(method).join("eval.csv").is_file());
        }
        assert!(dir.join("expert_bag/metadata.yaml").is_file());
        let log = std::fs::read_to_string(dir.join("launch.log")).unwrap();
        assert!(log.contains("launch main_task=lift"));
        // The two seeds at once take the CPUs' lanes (one per CPU at one update thread); each
        // seed's three methods share what is left.
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let methods_at_once = (cpus / 2).clamp(1, 3);
        if methods_at_once > 1 {
            assert!(log.contains(&format!("3 methods, {methods_at_once} at a time")), "{log}");
        } else {
            assert!(!log.contains("at a time"), "two seeds fill {cpus} CPUs: {log}");
        }
    }
    let bag = |seed: u64| lfgp_bags::read_expert_buffers(&[out.join(format!("seed_{seed}/expert_bag"))]).unwrap();
    assert_ne!(bag(1).task("lift").unwrap().actions, bag(2).task("lift").unwrap().actions, "each seed collects its own data");
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let lines: Vec<&str> = summary.lines().collect();
    assert_eq!(lines[0], "main_task,method,seed,env_steps,updates,success_rate");
    assert_eq!(lines.len(), 1 + 6, "three methods × two seeds: {summary}");
    assert!(
        lines[1].starts_with("lift,dac,1,400,") && lines[3].starts_with("lift,lfgp,1,400,") && lines[5].starts_with("lift,multitask_bc,1,"),
        "{summary}"
    );
    assert!(std::fs::read_to_string(out.join("summary.md")).unwrap().contains("| lift | lfgp | 1, 2 | "));
    assert!(out.join("figure4.png").is_file());
    // The report command alone, on the same directory, into another.
    let again = scratch.join("again");
    let output = lfgp(0, &["report", &out.display().to_string(), "--out", &again.display().to_string()]).output().unwrap();
    assert!(output.status.success(), "{}", text(&output).1);
    assert_eq!(std::fs::read_to_string(again.join("summary.csv")).unwrap(), summary);
    assert!(text(&output).0.lines().last().unwrap().starts_with("report runs=6 "));
    // A directory without runs is an error that says what a run directory holds.
    let empty = scratch.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let output = lfgp(0, &["report", &empty.display().to_string()]).output().unwrap();
    assert!(!output.status.success() && text(&output).1.contains("run.json"), "{}", text(&output).1);
    // A seed run again over its directory (it resumes from its checkpoints) adds to its log.
    let log = |seed: u64| std::fs::read_to_string(out.join(format!("seed_{seed}/launch.log"))).unwrap();
    let before = log(2);
    let seeds = args.iter().position(|a| a == "1,2").unwrap();
    args[seeds] = "2".into();
    let child = lfgp(0, &args.iter().map(String::as_str).collect::<Vec<_>>()).spawn().unwrap();
    let output = wait_bounded(child, Duration::from_secs(600), "lfgp launch --seeds 2, again");
    assert!(output.status.success(), "{}", text(&output).1);
    let after = log(2);
    assert!(after.starts_with(&before) && after.matches("launch main_task=lift").count() == 2, "{after}");
}
