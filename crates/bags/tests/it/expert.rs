//! Expert buffers for the learner: joining commands with s and s', final marking, per-task
//! grouping, several bags, and the errors a learner must get instead of silent garbage.

use crate::common::*;
use lfgp_bags::{BagWriter, Error, OBS_DIM, Qos, Topic, WriterOptions, read_expert_buffers, read_expert_buffers_with};
use lfgp_msgs::RosMessage;
use lfgp_msgs::msg::{Command, Observation, StepId};
use std::path::Path;

fn action(episode: u64, step: u32) -> [f32; 4] {
    [0.1 * step as f32, -0.5, episode as f32, if step.is_multiple_of(2) { -1.0 } else { 1.0 }]
}

#[test]
fn demo_bag_gives_per_task_transitions_with_finals() {
    let tmp = TempDir::new("expert-demo");
    let dir = tmp.join("demo");
    Demo::build().write(&dir, demo_options().chunk_size(4096));
    for threads in [1, 3] {
        let data = read_expert_buffers_with(&[&dir], threads).unwrap();
        assert_eq!(data.tasks.keys().collect::<Vec<_>>(), ["lift", "reach", "stack"]);
        // (task, episode, first step, transitions)
        for (task, episode, first, n) in [("reach", 0u64, 0u32, 15usize), ("lift", 0, 15, 15), ("stack", 1, 0, 20)] {
            let buf = data.task(task).unwrap();
            assert_eq!(buf.len(), n, "{task}");
            assert_eq!(buf.observations.len(), n * OBS_DIM);
            assert_eq!(buf.next_observations.len(), n * OBS_DIM);
            assert_eq!(buf.actions.len(), n * 4);
            for i in 0..n {
                let step = first + i as u32;
                assert_eq!(buf.observation(i), &state(episode, step)[..], "{task} s[{i}]");
                assert_eq!(buf.next_observation(i), &state(episode, step + 1)[..], "{task} s'[{i}]");
                assert_eq!(buf.action(i), &action(episode, step)[..], "{task} a[{i}]");
            }
            // Only the last transition of each run is final: reach ends where lift starts,
            // lift and stack where their episode ends.
            assert_eq!(buf.final_indices(), vec![n - 1], "{task}");
        }
        assert_eq!(data.stats.observations, 31 + 21);
        assert_eq!(data.stats.commands, 50);
        assert_eq!(data.stats.unpaired_commands, 0);
        assert_eq!(data.transitions(), 50);
    }
}

/// Writes observations and commands by hand: `steps` per (env, episode), labels from `label`.
fn write_bag(
    dir: &Path,
    plan: &[(&str, u64, u32)],
    label: impl Fn(&str, u64, u32) -> Option<&'static str>,
    skip_cmd: &[u32],
    repeat_obs: bool,
) {
    let mut bag = BagWriter::create(dir, WriterOptions::default().chunk_size(2048)).unwrap();
    let mut t = T0;
    for &(env, episode, steps) in plan {
        for step in 0..=steps {
            let id = StepId { env: env.into(), episode, step };
            let o = Observation { id: id.clone(), state: state(episode, step), ..Default::default() };
            bag.write(OBS, &o, t, t).unwrap();
            if repeat_obs {
                // Lockstep re-publishes the pending observation with the same id.
                let mut again = o.clone();
                again.state[0] = -999.0;
                bag.write(OBS, &again, t + 1, t + 1).unwrap();
            }
            if step < steps && !skip_cmd.contains(&step) {
                let c = Command {
                    id,
                    action: action(episode, step),
                    task: label(env, episode, step).unwrap_or("").into(),
                    ..Default::default()
                };
                bag.write(CMD, &c, t + 2, t + 2).unwrap();
                if repeat_obs {
                    let mut again = c.clone();
                    again.action[0] = 99.0;
                    bag.write(CMD, &again, t + 3, t + 3).unwrap();
                }
            }
            t += 1000;
        }
    }
    bag.finish().unwrap();
}

#[test]
fn gaps_unlabelled_commands_duplicates_and_several_envs() {
    let tmp = TempDir::new("expert-gaps");
    let dir = tmp.join("gaps");
    // Two envs with the same episode number; in env a, no command at step 5, step 8 unlabelled.
    let label = |env: &str, _ep: u64, step: u32| match (env, step) {
        ("a", 8) => None,
        ("a", _) => Some("reach"),
        _ => Some("lift"),
    };
    write_bag(&dir, &[("a", 3, 12), ("b", 3, 4)], label, &[5], true);
    let data = read_expert_buffers(&[&dir]).unwrap();
    let reach = data.task("reach").unwrap();
    // Steps 0-4, 6-7, 9-11 of env a.
    assert_eq!(reach.len(), 10);
    assert_eq!(reach.final_indices(), vec![4, 6, 9], "runs end before the gap, before the unlabelled step and at the end");
    // The first observation with an id wins over the re-published one.
    assert_eq!(reach.observation(0), &state(3, 0)[..]);
    assert_eq!(reach.action(0), &action(3, 0)[..]);
    let lift = data.task("lift").unwrap();
    assert_eq!(lift.len(), 4);
    assert_eq!(lift.final_indices(), vec![3]);
    assert_eq!(data.stats.unlabelled_commands, 1);
    assert_eq!(data.stats.duplicate_observations, 13 + 5);
    assert_eq!(data.stats.duplicate_commands, 11 + 4);
    assert_eq!(data.stats.unpaired_commands, 0);
}

#[test]
fn several_bags_append_and_each_ends_with_a_final() {
    let tmp = TempDir::new("expert-bags");
    let a = tmp.join("a");
    let b = tmp.join("b");
    write_bag(&a, &[("e", 0, 6)], |_, _, _| Some("stack"), &[], false);
    write_bag(&b, &[("e", 0, 4)], |_, _, _| Some("stack"), &[], false);
    let data = read_expert_buffers(&[&a, &b]).unwrap();
    let stack = data.task("stack").unwrap();
    assert_eq!(stack.len(), 6 + 4);
    assert_eq!(stack.final_indices(), vec![5, 9]);
    assert_eq!(data.stats.bags, 2);
    // A lone .mcap is a bag too.
    let lone = read_expert_buffers(&[a.join("a_0.mcap")]).unwrap();
    assert_eq!(lone.task("stack").unwrap().len(), 6);
}

#[test]
fn a_bag_without_commands_or_labels_is_an_error_naming_it() {
    let tmp = TempDir::new("expert-errors");
    let no_cmd = tmp.join("no_cmd");
    let mut bag = BagWriter::create(&no_cmd, WriterOptions::default()).unwrap();
    bag.write(OBS, &Observation::default(), 1, 1).unwrap();
    bag.finish().unwrap();
    let err = read_expert_buffers(&[&no_cmd]).unwrap_err();
    assert!(matches!(err, Error::NoCommands { .. }), "{err}");
    assert!(err.to_string().contains("no_cmd"), "{err}");

    let unlabelled = tmp.join("unlabelled");
    write_bag(&unlabelled, &[("e", 0, 5)], |_, _, _| None, &[], false);
    let err = read_expert_buffers(&[&unlabelled]).unwrap_err();
    assert!(matches!(err, Error::NoLabels { commands: 5, .. }), "{err}");
    assert!(err.to_string().contains("unlabelled"), "{err}");

    let no_obs = tmp.join("no_obs");
    let mut bag = BagWriter::create(&no_obs, WriterOptions::default()).unwrap();
    bag.write(CMD, &Command { task: "reach".into(), ..Default::default() }, 1, 1).unwrap();
    bag.finish().unwrap();
    let err = read_expert_buffers(&[&no_obs]).unwrap_err();
    assert!(matches!(err, Error::Layout { .. }), "{err}");
}

/// A bag whose observation topic has another layout: schema with `float32[60] state`.
#[test]
fn an_observation_layout_that_is_not_59_floats_is_refused() {
    let tmp = TempDir::new("expert-layout");
    let wrong_schema = Observation::ros2msg_schema().replace("float32[59] state", "float32[60] state");
    let dir = tmp.join("sixty");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    bag.add_topic_raw(Topic {
        name: OBS.into(),
        type_name: "lfgp_msgs/msg/Observation".into(),
        schema: wrong_schema,
        type_hash: String::new(),
        qos: Qos::reliable(100),
    })
    .unwrap();
    // 60 floats on the wire: header (8 + 4 + 1 → 16), env "" (4 + 1 → 24), episode 8, step 4, 60 × 4, bool.
    let mut cdr = vec![0, 1, 0, 0];
    cdr.extend_from_slice(&[0; 8]);
    cdr.extend_from_slice(&1u32.to_le_bytes());
    cdr.extend_from_slice(&[0, 0, 0, 0]);
    cdr.extend_from_slice(&1u32.to_le_bytes());
    cdr.extend_from_slice(&[0, 0, 0, 0]);
    cdr.extend_from_slice(&[0; 8]);
    cdr.extend_from_slice(&[0; 4]);
    cdr.extend_from_slice(&[0; 240]);
    cdr.push(0);
    bag.write_cdr(OBS, &cdr, 1, 1).unwrap();
    bag.write(CMD, &Command { task: "reach".into(), ..Default::default() }, 2, 2).unwrap();
    bag.finish().unwrap();
    let err = read_expert_buffers(&[&dir]).unwrap_err();
    assert!(matches!(err, Error::Layout { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("sixty") && text.contains(OBS) && text.contains("float32[60] state"), "{text}");

    // The right schema, but payloads of another layout: the decode fails, naming the bag.
    let dir = tmp.join("short");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    bag.add_topic::<Observation>(OBS, Qos::reliable(100)).unwrap();
    let mut short = lfgp_msgs::cdr::to_bytes(&Observation::default()).unwrap();
    short.truncate(short.len() - 40);
    bag.write_cdr(OBS, &short, 1, 1).unwrap();
    bag.write(CMD, &Command { task: "reach".into(), ..Default::default() }, 2, 2).unwrap();
    bag.finish().unwrap();
    let err = read_expert_buffers(&[&dir]).unwrap_err();
    assert!(matches!(err, Error::Layout { .. }), "{err}");
    assert!(err.to_string().contains("short") && err.to_string().contains("does not decode"), "{err}");

    // A topic called observation with an unrelated type.
    let dir = tmp.join("string");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    bag.write(OBS, &lfgp_msgs::std_msgs::msg::String { data: "hi".into() }, 1, 1).unwrap();
    bag.write(CMD, &Command { task: "reach".into(), ..Default::default() }, 2, 2).unwrap();
    bag.finish().unwrap();
    let err = read_expert_buffers(&[&dir]).unwrap_err();
    assert!(err.to_string().contains("std_msgs/msg/String"), "{err}");
}
