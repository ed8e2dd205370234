//! `lfgp expert`: a reference-protocol collection with the scripted experts gives a bag that
//! passes `lfgp bag check` and reads back as per-task expert buffers with the asked-for sizes.

use crate::common::*;
use std::time::Duration;

#[test]
fn scripted_collection_records_labelled_per_task_data() {
    let root_scratch = lfgp_test_support::scratch("expert");
    let root = root_scratch.path().to_path_buf();
    let out = root.join("reach_data");
    let run = wait_bounded(
        lfgp(0, &["expert", "--main-task", "reach", "--pairs-per-task", "25", "--seed", "4", "--out", out.to_str().unwrap()])
            .spawn()
            .unwrap(),
        Duration::from_secs(120),
        "lfgp expert",
    );
    let (stdout, stderr) = text(&run);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.starts_with("expert episodes="), "{stdout}");

    let data = lfgp_bags::read_expert_buffers(&[&out]).unwrap();
    let expected = ["open_gripper", "close_gripper", "reach", "lift", "move_object"];
    assert_eq!(data.tasks.keys().map(String::as_str).collect::<std::collections::BTreeSet<_>>(), expected.into_iter().collect());
    for (task, buffer) in &data.tasks {
        // 20 regular pairs (one or more successful episodes, the last cut at the limit) and 5
        // extra final pairs, each its own one-transition run; the main task five times as many
        // (the single-task baselines' share: as many as the multitask methods get in all).
        let (regular, extra) = if task == "reach" { (100, 25) } else { (20, 5) };
        assert_eq!(buffer.len(), regular + extra, "{task}");
        assert!(buffer.final_indices().len() >= extra, "{task}: {} finals", buffer.final_indices().len());
        assert!(buffer.is_final[regular..].iter().all(|f| *f), "{task}: the extra pairs are final transitions");
        // The multitask methods' share of it: the first 20 regular pairs and 5 extra finals.
        let share = buffer.protocol_share(20, 5);
        assert_eq!((share.regular, share.extra_finals, share.buffer.len()), (20, 5, 25), "{task}");
    }
    let check = wait_bounded(lfgp(0, &["bag", "check", out.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag check");
    assert!(check.status.success(), "{:?}", text(&check));

    // The collector never overwrites a bag.
    let again = wait_bounded(
        lfgp(0, &["expert", "--main-task", "reach", "--pairs-per-task", "5", "--out", out.to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(60),
        "lfgp expert",
    );
    assert!(!again.status.success() && text(&again).1.contains("exists"), "{:?}", text(&again));
}

#[test]
fn free_play_chains_intentions_without_resets() {
    let root_scratch = lfgp_test_support::scratch("freeplay");
    let root = root_scratch.path().to_path_buf();
    let out = root.join("play");
    let run = wait_bounded(
        lfgp(
            0,
            &[
                "expert",
                "--main-task",
                "lift",
                "--protocol",
                "free-play",
                "--pairs-per-task",
                "10",
                "--free-play-steps",
                "90",
                "--out",
                out.to_str().unwrap(),
            ],
        )
        .spawn()
        .unwrap(),
        Duration::from_secs(120),
        "lfgp expert",
    );
    assert!(run.status.success(), "{:?}", text(&run));
    let data = lfgp_bags::read_expert_buffers(&[&out]).unwrap();
    // Every task got data, in whole 45-step intentions (90-step episodes hold two).
    assert!(data.tasks.len() >= 4, "{:?}", data.tasks.keys().collect::<Vec<_>>());
    for (task, buffer) in &data.tasks {
        assert!(buffer.len() >= 45 && buffer.len() % 45 == 0, "{task}: {} pairs", buffer.len());
        assert_eq!(buffer.final_indices().len(), buffer.len() / 45, "{task}: one final per intention");
    }
}

#[test]
fn sigterm_stops_a_collection_with_a_finished_bag() {
    let root_scratch = lfgp_test_support::scratch("expert-term");
    let root = root_scratch.path().to_path_buf();
    let out = root.join("big");
    let child = lfgp(0, &["expert", "--main-task", "stack", "--pairs-per-task", "100000", "--out", out.to_str().unwrap()]).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let (stdout, stderr) = terminate(child);
    assert!(stdout.starts_with("expert episodes="), "the collection reports what it kept: {stdout}\n{stderr}");
    assert!(stderr.contains("SIGTERM"), "{stderr}");
    // Finished normally: it passes the check without recovery.
    let check = wait_bounded(lfgp(0, &["bag", "check", out.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag check");
    assert!(check.status.success(), "{:?}", text(&check));
}
