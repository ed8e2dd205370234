//! The policy node over DDS: `lfgp sim` and `lfgp policy` as processes in one namespace, watched
//! (and sent checkpoints) by this test's own DDS participant.

use crate::common::*;
use futures::StreamExt as _;
use lfgp_msgs::msg::{Command, Intention, Observation, PolicyCheckpoint};
use lfgp_policy::PolicyActor;
use lfgp_runtime::qos;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// The DDS domain of this module's tests (each test has its own namespace).
static DOMAIN: std::sync::LazyLock<u16> = std::sync::LazyLock::new(lfgp_test_support::domain);
const NS: &str = "/policy_test";
const HIDDEN: usize = 32;
const EPISODE_STEPS: u32 = 360;

#[derive(Default)]
struct Seen {
    observations: HashMap<(u64, u32), Observation>,
    commands: HashMap<(u64, u32), Vec<Command>>,
    intentions: Vec<Intention>,
}

/// Watches the loop until the simulator's two episodes are over, publishing a bad and then a
/// good checkpoint in the middle of episode 0.
async fn watch(sim: &mut std::process::Child, checkpoint: Vec<u8>) -> Seen {
    let mut node = test_node(*DOMAIN, NS, "policy_watcher");
    let observations = node.subscription::<Observation>("observation", qos::control_stream()).unwrap();
    let commands = node.subscription::<Command>("command", qos::control_stream()).unwrap();
    let intentions = node.subscription::<Intention>("intention", qos::intention()).unwrap();
    let checkpoints = node.publisher::<PolicyCheckpoint>("policy_checkpoint", qos::policy_checkpoint()).unwrap();
    let (mut obs_s, mut cmd_s, mut int_s) =
        (Box::pin(observations.async_stream()), Box::pin(commands.async_stream()), Box::pin(intentions.async_stream()));
    let mut seen = Seen::default();
    let mut sent = false;
    let start = Instant::now();
    // An interval, not a fresh sleep per iteration: messages arriving faster than the period
    // would otherwise win every select and the exit check would never run.
    let mut poll = tokio::time::interval(Duration::from_millis(200));
    loop {
        assert!(start.elapsed() < Duration::from_secs(120), "the loop did not finish two episodes in 120 s");
        tokio::select! {
            Some(Ok((o, _))) = obs_s.next() => { seen.observations.insert((o.id.episode, o.id.step), o); }
            Some(Ok((c, _))) = cmd_s.next() => {
                let key = (c.id.episode, c.id.step);
                if !sent && key.0 == 0 && key.1 >= 20 {
                    sent = true;
                    let base = PolicyCheckpoint { version: 6, env_steps: 20, tasks: Vec::new(), format: "safetensors".into(), data: b"garbage".to_vec(), ..Default::default() };
                    checkpoints.async_publish(base.clone()).await.unwrap();
                    checkpoints.async_publish(PolicyCheckpoint { version: 7, data: checkpoint.clone(), ..base }).await.unwrap();
                }
                seen.commands.entry(key).or_default().push(c);
            }
            Some(Ok((i, _))) = int_s.next() => seen.intentions.push(i),
            _ = poll.tick() => {
                if sim.try_wait().unwrap().is_some() {
                    // Let the last messages arrive.
                    let until = Instant::now() + Duration::from_millis(500);
                    while let Ok(Some(Ok((c, _)))) = tokio::time::timeout_at(until.into(), cmd_s.next()).await {
                        seen.commands.entry((c.id.episode, c.id.step)).or_default().push(c);
                    }
                    return seen;
                }
            }
        }
    }
}

#[test]
fn policy_answers_every_step_announces_intentions_and_swaps_weights_between_episodes() {
    let hidden = HIDDEN.to_string();
    let policy = lfgp(
        *DOMAIN,
        &[
            "policy",
            "--ros-args",
            "-r",
            &format!("__ns:={NS}"),
            "-p",
            "mode:=eval",
            "-p",
            "scheduler:=wrs",
            "-p",
            &format!("hidden:={hidden}"),
            "-p",
            "seed:=5",
        ],
    )
    .spawn()
    .unwrap();
    // The policy and this watcher discover each other before the first observation goes out.
    std::thread::sleep(Duration::from_secs(2));
    let mut sim =
        lfgp(*DOMAIN, &["sim", "--ros-args", "-r", &format!("__ns:={NS}"), "-p", "max_episodes:=2", "-p", "seed:=3"]).spawn().unwrap();
    let new_actor = PolicyActor::random(6, HIDDEN, 99).unwrap();
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let seen = runtime.block_on(watch(&mut sim, new_actor.to_safetensors().unwrap()));
    let sim_out = wait_bounded(sim, Duration::from_secs(10), "sim");
    let (_, policy_err) = terminate(policy);
    assert!(sim_out.status.success(), "sim failed: {}", text(&sim_out).1);

    // Every step of episode 1 (and of episode 0 from the first one seen) answered, with one answer per id.
    let first0 = (0..EPISODE_STEPS).find(|s| seen.commands.contains_key(&(0, *s))).expect("no command in episode 0");
    assert!(first0 < 20, "the watcher missed the first {first0} commands of episode 0");
    for (episode, from) in [(0u64, first0), (1, 0)] {
        for step in from..EPISODE_STEPS {
            let answers =
                seen.commands.get(&(episode, step)).unwrap_or_else(|| panic!("no command for episode {episode} step {step}\n{policy_err}"));
            assert!(
                answers.iter().all(|c| c.action == answers[0].action && c.task == answers[0].task),
                "different answers for one id: {answers:?}"
            );
            assert_eq!(answers[0].source, "policy");
        }
    }
    assert!(!seen.commands.contains_key(&(0, EPISODE_STEPS)), "the truncated last observation needs no command");

    // Intentions at steps 0, 45, ..., 315 of each episode, from the wrs scheduler; commands carry them.
    let mut by_step: HashMap<(u64, u32), &Intention> = HashMap::new();
    for i in &seen.intentions {
        assert_eq!(i.scheduler, "wrs");
        assert_eq!(i.tasks, ["open_gripper", "close_gripper", "stack", "lift", "reach", "move_object"]);
        assert_eq!(i.task, i.tasks[i.index as usize]);
        assert_eq!(i.probabilities.len(), 6);
        assert!((i.probabilities.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        assert!(i.id.step % 45 == 0, "an intention at step {}", i.id.step);
        assert!(by_step.insert((i.id.episode, i.id.step), i).is_none(), "two intentions at {:?}", i.id);
    }
    for episode in 0..2u64 {
        for step in (0..EPISODE_STEPS).filter(|s| s % 45 == 0) {
            if episode == 0 && step < first0 {
                continue;
            }
            let intention = by_step.get(&(episode, step)).unwrap_or_else(|| panic!("no intention at episode {episode} step {step}"));
            for s in step..step + 45 {
                assert_eq!(seen.commands[&(episode, s)][0].task, intention.task, "episode {episode} step {s}");
            }
        }
    }

    // Eval actions: the seed-5 weights for all of episode 0 (the checkpoint came mid-episode), the
    // checkpoint's from step 0 of episode 1; the garbage checkpoint was refused.
    let old_actor = PolicyActor::random(6, HIDDEN, 5).unwrap();
    for episode in 0..2u64 {
        let actor = if episode == 0 { &old_actor } else { &new_actor };
        let from = if episode == 0 { first0 } else { 0 };
        for step in from..EPISODE_STEPS {
            let Some(obs) = seen.observations.get(&(episode, step)) else { continue };
            let cmd = &seen.commands[&(episode, step)][0];
            let index = by_step[&(episode, step - step % 45)].index as usize;
            let expected = actor.mean_action(&obs.state, index).unwrap();
            assert!(
                cmd.action.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-5),
                "episode {episode} step {step}: {:?} vs {expected:?}",
                cmd.action
            );
        }
    }
    assert!(policy_err.contains("rejected policy checkpoint version 6"), "{policy_err}");
    assert!(policy_err.contains("applied policy checkpoint version 7 at episode 1 step 0"), "{policy_err}");
}

#[test]
fn policy_refuses_a_bad_checkpoint_file() {
    let out = wait_bounded(
        lfgp(*DOMAIN, &["policy", "--ros-args", "-r", "__ns:=/policy_bad", "-p", "checkpoint_file:=/nonexistent/actor.safetensors"])
            .spawn()
            .unwrap(),
        Duration::from_secs(60),
        "policy",
    );
    assert!(!out.status.success());
    assert!(text(&out).1.contains("cannot read /nonexistent/actor.safetensors"), "{}", text(&out).1);
}

/// The last line of `lfgp bench loop` with the given environment changes.
fn bench_loop_line(configure: impl FnOnce(&mut std::process::Command)) -> String {
    let mut cmd = lfgp(*DOMAIN, &["bench", "loop", "--episodes", "1", "--hidden", "16"]);
    configure(&mut cmd);
    let out = wait_bounded(cmd.spawn().unwrap(), Duration::from_secs(120), "lfgp bench loop");
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    stdout.lines().last().unwrap_or_default().to_string()
}

#[test]
fn bench_loop_runs_one_episode_in_lockstep_and_stays_on_loopback_unless_told() {
    // No discovery range in the environment: the bench's private nodes stay on 127.0.0.1.
    let line = bench_loop_line(|cmd| {
        cmd.env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE").env_remove("ROS_LOCALHOST_ONLY");
    });
    let fields: HashMap<&str, &str> = line.split_whitespace().skip(1).filter_map(|kv| kv.split_once('=')).collect();
    assert!(line.starts_with("loop "), "{line}");
    assert_eq!(fields.get("steps"), Some(&EPISODE_STEPS.to_string().as_str()), "{line}");
    assert_eq!((fields.get("hidden"), fields.get("mode")), (Some(&"16"), Some(&"eval")), "{line}");
    assert_eq!(fields.get("discovery"), Some(&"localhost"), "{line}");
    assert!(fields.get("steps_per_s").and_then(|v| v.parse::<f64>().ok()).is_some_and(|r| r > 0.0), "{line}");
    assert!(fields.get("pinned_cpu").is_some_and(|c| c.parse::<usize>().is_ok()), "{line}");
    // A range the user sets is honoured.
    let line = bench_loop_line(|cmd| {
        cmd.env("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET").arg("--no-pin");
    });
    assert!(line.contains("discovery=subnet") && line.contains("pinned_cpu=none"), "{line}");
}
