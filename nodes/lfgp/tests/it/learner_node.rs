//! The learner node end to end over DDS on loopback: `lfgp sim`, `lfgp policy` and `lfgp learn`
//! as processes. A short run exchanges observations, commands, intentions, checkpoints and
//! evaluation reports; two actors feed one learner without losing a transition; a learner
//! killed mid-run resumes from its checkpoint; a restarted simulator is picked up again.

use crate::common::*;
use futures::StreamExt as _;
use lfgp_msgs::msg::{EvalReport, Intention, PolicyCheckpoint};
use lfgp_policy::PolicyActor;
use lfgp_runtime::{RosNode, qos};
use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

const REACH_TASKS: [&str; 5] = ["open_gripper", "close_gripper", "reach", "lift", "move_object"];

/// `-p` pairs for a tiny learner on reach.
pub(crate) fn learner_args(ns: &str, actors: &str, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = ["learn", "--ros-args", "-r", &format!("__ns:={ns}")].iter().map(|s| s.to_string()).collect();
    let params = [
        "main_task:=reach".to_string(),
        "method:=lfgp".into(),
        "scheduler:=wrs".into(),
        "hidden:=16".into(),
        "disc_hidden:=16".into(),
        "batch_size:=16".into(),
        format!("actors:={actors}"),
        format!("out_dir:={}", out.display()),
        "expert_pairs_per_task:=4".into(),
        "expert_extra_final_pairs:=1".into(),
    ];
    for p in params.iter().map(String::as_str).chain(extra.iter().copied()) {
        v.push("-p".into());
        v.push(p.to_string());
    }
    v
}

fn sim(domain: u16, ns: &str, extra: &[&str]) -> Child {
    let ns_arg = format!("__ns:={ns}");
    let mut args = vec!["sim", "--ros-args", "-r", &ns_arg, "-p", "main_task:=reach"];
    for p in extra {
        args.push("-p");
        args.push(p);
    }
    lfgp(domain, &args).spawn().unwrap()
}

/// A DDS participant of the test on `domain`, in namespace `ns`.
fn watcher(domain: u16, ns: &str) -> RosNode {
    test_node(domain, ns, "learner_watcher")
}

/// Blocks until the learner has published its starting actor into `ns` (it subscribes to the
/// actors' topics before that), so a simulator started afterwards loses nothing to discovery.
fn wait_until_learning(domain: u16, ns: &str, learner: &mut Child) {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    runtime.block_on(async {
        let mut node = watcher(domain, ns);
        let sub = node.subscription::<PolicyCheckpoint>("policy_checkpoint", qos::policy_checkpoint()).unwrap();
        let mut stream = Box::pin(sub.async_stream());
        let start = Instant::now();
        loop {
            assert!(start.elapsed() < Duration::from_secs(180), "the learner published no starting actor in 180 s");
            if let Some(status) = learner.try_wait().unwrap() {
                panic!("the learner exited early ({status})");
            }
            if let Ok(Some(Ok(_))) = tokio::time::timeout(Duration::from_millis(500), stream.next()).await {
                return;
            }
        }
    });
}

/// Starts a simulator, gives the learner's readers time to match it (the lockstep simulator
/// re-publishes its first observation until a command comes), then its policy node.
fn actor(domain: u16, ns: &str, sim_params: &[&str], seed: u32) -> (Child, Child) {
    let s = sim(domain, ns, sim_params);
    std::thread::sleep(Duration::from_secs(3));
    (s, policy(domain, ns, seed))
}

fn policy(domain: u16, ns: &str, seed: u32) -> Child {
    let ns_arg = format!("__ns:={ns}");
    let seed_arg = format!("seed:={seed}");
    lfgp(
        domain,
        &[
            "policy",
            "--ros-args",
            "-r",
            &ns_arg,
            "-p",
            "main_task:=reach",
            "-p",
            "scheduler:=wrs",
            "-p",
            "hidden:=16",
            "-p",
            "exploration_steps:=100",
            "-p",
            &seed_arg,
        ],
    )
    .spawn()
    .unwrap()
}

/// Waits for `child` with a limit, returning its exit status and stderr.
fn wait_stderr(child: Child, limit: Duration, what: &str) -> (bool, String) {
    let out = wait_bounded(child, limit, what);
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The `transitions` list of the learner's final stats line, e.g. `[("/a1", 360)]`, and its gaps.
pub(crate) fn final_stats(log: &str) -> (Vec<(String, u64)>, u64) {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("learner stopping: LearnerStats"))
        .unwrap_or_else(|| panic!("no final stats in the learner's log:\n{log}"));
    let list = &line[line.find("transitions: [").unwrap() + 14..];
    let list = &list[..list.find(']').unwrap()];
    let mut out = Vec::new();
    for item in list.split("), (").filter(|s| !s.is_empty()) {
        let item = item.trim_matches(|c| c == '(' || c == ')');
        let (env, n) = item.split_once(", ").unwrap();
        out.push((env.trim_matches('"').to_string(), n.parse().unwrap()));
    }
    let gaps = &line[line.find("gaps: ").unwrap() + 6..];
    let gaps: u64 = gaps[..gaps.find(',').unwrap()].parse().unwrap();
    (out, gaps)
}

#[test]
fn a_short_run_exchanges_transitions_checkpoints_and_evaluations() {
    let domain = lfgp_test_support::domain();
    let scratch = Scratch::new("learner-short");
    let out = scratch.join("run");
    let learner = lfgp(
        domain,
        &learner_args(
            "/lfgp",
            "[/a1]",
            &out,
            &[
                "buffer_warmup:=100",
                "exploration_steps:=100",
                "total_env_steps:=500",
                "publish_every_updates:=100",
                "checkpoint_every_updates:=150",
                "eval_every_steps:=250",
                "eval_episodes:=1",
                "eval_episode_steps:=30",
            ],
        )
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>(),
    )
    .spawn()
    .unwrap();
    let mut learner = learner;
    wait_until_learning(domain, "/a1", &mut learner);
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let (checkpoints, evals, intentions, learner_log, mut sim, policy) = runtime.block_on(async {
        let mut node = watcher(domain, "/a1");
        let ckpt = node.subscription::<PolicyCheckpoint>("policy_checkpoint", qos::policy_checkpoint()).unwrap();
        let eval = node.subscription::<EvalReport>("/lfgp/eval", qos::eval_report()).unwrap();
        let intention = node.subscription::<Intention>("intention", qos::intention()).unwrap();
        let (mut c, mut e, mut i) = (Box::pin(ckpt.async_stream()), Box::pin(eval.async_stream()), Box::pin(intention.async_stream()));
        let (mut checkpoints, mut evals, mut intentions) = (Vec::new(), Vec::new(), Vec::new());
        let (sim, policy) = actor(domain, "/a1", &["seed:=3"], 4);
        let mut learner = Some(learner);
        let start = Instant::now();
        // An interval, not a fresh sleep per iteration: messages arriving faster than the period
        // would otherwise win every select and the exit check would never run.
        let mut poll = tokio::time::interval(Duration::from_millis(200));
        let log;
        loop {
            assert!(start.elapsed() < Duration::from_secs(300), "the short run did not finish in 300 s");
            tokio::select! {
                Some(Ok((m, _))) = c.next() => checkpoints.push(m),
                Some(Ok((m, _))) = e.next() => evals.push(m),
                Some(Ok((m, _))) = i.next() => intentions.push(m),
                _ = poll.tick() => {
                    if learner.as_mut().unwrap().try_wait().unwrap().is_some() {
                        let until = Instant::now() + Duration::from_secs(1);
                        while let Ok(Some(Ok((m, _)))) = tokio::time::timeout_at(until.into(), e.next()).await { evals.push(m); }
                        let (ok, stderr) = wait_stderr(learner.take().unwrap(), Duration::from_secs(5), "learner");
                        assert!(ok, "the learner failed:\n{stderr}");
                        log = stderr;
                        break;
                    }
                }
            }
        }
        (checkpoints, evals, intentions, log, sim, policy)
    });
    let _ = sim.kill();
    let (_, policy_log) = terminate(policy);
    let _ = sim.wait();
    // Transitions: every step the sim made while the learner listened, none lost.
    let (transitions, gaps) = final_stats(&learner_log);
    assert_eq!(gaps, 0, "{learner_log}");
    assert_eq!(transitions.len(), 1, "{transitions:?}");
    assert_eq!(transitions[0].0, "/a1");
    assert!(transitions[0].1 >= 500, "{transitions:?}");
    // Checkpoints: the starting actor, one per 100 updates (400 updates), the final one; each
    // loads as the policy node would load it, with the reach task list.
    assert!(checkpoints.len() >= 5, "{} checkpoints", checkpoints.len());
    for (k, ckpt) in checkpoints.iter().enumerate() {
        assert_eq!(ckpt.tasks, REACH_TASKS, "checkpoint {k}");
        assert_eq!(ckpt.format, "safetensors");
        PolicyActor::from_safetensors(&ckpt.data, 5).unwrap();
        if k > 0 {
            assert!(ckpt.version > checkpoints[k - 1].version);
        }
    }
    assert!(policy_log.contains("applied policy checkpoint"), "the policy node never swapped weights in:\n{policy_log}");
    // Evaluations at 250 and 500 env steps, on the reach task list.
    let steps: Vec<u64> = evals.iter().map(|e| e.env_steps).collect();
    assert_eq!(steps, [250, 500], "{evals:?}");
    for e in &evals {
        assert_eq!(e.tasks, REACH_TASKS);
        assert_eq!((e.success_rate.len(), e.mean_return.len(), e.episodes_per_task), (5, 5, 1));
        assert!(e.success_rate.iter().all(|r| (0.0..=1.0).contains(r)));
    }
    assert!(intentions.iter().all(|i| i.tasks == REACH_TASKS && i.scheduler == "wrs"));
    assert!(!intentions.is_empty());
    // Files: CSV rows (2 evaluations × 5 tasks), curves, table, run checkpoint, actor.
    let csv = std::fs::read_to_string(out.join("eval.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 10, "{csv}");
    for f in [
        "learning_curves.png",
        "eval_table.md",
        "actor.safetensors",
        "checkpoint/trainer.json",
        "checkpoint/replay.bin",
        "checkpoint/learner/tensors.safetensors",
        "expert_bag/metadata.yaml",
    ] {
        assert!(out.join(f).is_file(), "{f} is missing");
    }
    let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("checkpoint/trainer.json")).unwrap()).unwrap();
    assert_eq!(state["env_steps"], 500);
}

#[test]
fn two_actors_feed_one_learner_without_losing_a_transition() {
    let domain = lfgp_test_support::domain();
    let scratch = Scratch::new("learner-two");
    let out = scratch.join("run");
    // No updates (warm-up beyond the run): this test is about the data path.
    let learner = lfgp(
        domain,
        &learner_args(
            "/lfgp",
            "[/a1,/a2]",
            &out,
            &["buffer_warmup:=100000", "total_env_steps:=100000", "eval_episodes:=0", "checkpoint_every_updates:=0"],
        )
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>(),
    )
    .spawn()
    .unwrap();
    let mut learner = learner;
    wait_until_learning(domain, "/a2", &mut learner);
    let sims = [sim(domain, "/a1", &["seed:=1", "max_episodes:=2"]), sim(domain, "/a2", &["seed:=2", "max_episodes:=2"])];
    std::thread::sleep(Duration::from_secs(3));
    let policies = [policy(domain, "/a1", 11), policy(domain, "/a2", 12)];
    for (k, s) in sims.into_iter().enumerate() {
        let (ok, log) = wait_stderr(s, Duration::from_secs(240), "simulator");
        assert!(ok, "simulator {k} failed:\n{log}");
    }
    std::thread::sleep(Duration::from_secs(2));
    for p in policies {
        terminate(p);
    }
    let (_, log) = terminate(learner);
    let (transitions, gaps) = final_stats(&log);
    assert_eq!(gaps, 0, "{log}");
    // Two episodes of 360 steps per actor: 720 transitions each, the truncated observation last.
    assert_eq!(transitions, vec![("/a1".to_string(), 720), ("/a2".to_string(), 720)], "{log}");
    let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("checkpoint/trainer.json")).unwrap()).unwrap();
    assert_eq!((state["env_steps"].as_u64(), state["episodes"].as_u64()), (Some(1440), Some(4)));
}

#[test]
fn a_killed_learner_resumes_and_a_restarted_simulator_is_picked_up() {
    let domain = lfgp_test_support::domain();
    let scratch = Scratch::new("learner-restart");
    let out = scratch.join("run");
    let args = learner_args(
        "/lfgp",
        "[/a1]",
        &out,
        &[
            "buffer_warmup:=50",
            "exploration_steps:=50",
            "total_env_steps:=100000",
            "checkpoint_every_updates:=50",
            "eval_episodes:=0",
            "publish_every_updates:=50",
        ],
    );
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut first = lfgp(domain, &args).spawn().unwrap();
    wait_until_learning(domain, "/a1", &mut first);
    let (sim1, policy) = actor(domain, "/a1", &["seed:=5"], 6);
    let state_file = out.join("checkpoint/trainer.json");
    let read_steps = || -> Option<u64> {
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&state_file).ok()?).ok()?["env_steps"].as_u64()
    };
    let wait_steps = |at_least: u64, what: &str| {
        let start = Instant::now();
        while read_steps().is_none_or(|s| s < at_least) {
            assert!(
                start.elapsed() < Duration::from_secs(240),
                "{what}: no checkpoint at {at_least} env steps within 240 s (last {:?})",
                read_steps()
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    };
    wait_steps(150, "first simulator");
    // The simulator dies mid-episode and a new one starts over (episode 0, step 0): the policy
    // node and the learner both take it up.
    let mut sim1 = sim1;
    sim1.kill().unwrap();
    let _ = sim1.wait();
    let before = read_steps().unwrap();
    let sim2 = sim(domain, "/a1", &["seed:=7"]);
    wait_steps(before + 150, "restarted simulator");
    // SIGKILL: no chance to checkpoint; the last periodic checkpoint must do.
    first.kill().unwrap();
    let _ = first.wait();
    let saved = read_steps().unwrap();
    let second = lfgp(domain, &args).spawn().unwrap();
    wait_steps(saved + 150, "resumed learner");
    let (_, log) = terminate(second);
    terminate(sim2);
    terminate(policy);
    assert!(log.contains(&format!("resumed the run in {} at {saved} env steps", out.display())), "{log}");
    let (transitions, _) = final_stats(&log);
    assert!(transitions[0].1 >= 150, "{transitions:?}");
    let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&state_file).unwrap()).unwrap();
    assert!(state["env_steps"].as_u64().unwrap() >= saved + 150);
}
