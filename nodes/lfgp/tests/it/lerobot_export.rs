//! `lfgp bag export --format lerobot`: an expert bag as a LeRobotDataset v3, checked file by file
//! with pyarrow, pandas and numpy (`crates/lerobot/tests/check_with_pyarrow.py`), and, opt-in,
//! loaded and iterated by LeRobot itself (`crates/lerobot/tests/load_with_lerobot.py`).

use crate::common::*;
use lfgp_bags::BagReader;
use lfgp_msgs::msg::Command;
use std::path::Path;
use std::time::Duration;

/// Collects a small reach bag and exports it; returns the expected (episodes, frames).
fn exported(tmp: &Scratch) -> (std::path::PathBuf, u64, u64) {
    let bag = tmp.join("reach");
    collect_expert_bag(&bag, &["--main-task", "reach", "--pairs-per-task", "6", "--main-task-pairs", "6", "--seed", "2"]);
    let mut episodes = std::collections::BTreeSet::new();
    let mut frames = 0;
    for m in BagReader::open(&bag).unwrap().messages_on(&["/lfgp/command"]).unwrap() {
        let c = m.unwrap().decode::<Command>().unwrap();
        episodes.insert((c.id.env, c.id.episode));
        frames += 1;
    }
    let out = tmp.join("dataset");
    let export = wait_bounded(
        lfgp(0, &["bag", "export", "--format", "lerobot", bag.to_str().unwrap(), out.to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(60),
        "lfgp bag export",
    );
    let (stdout, stderr) = text(&export);
    assert!(export.status.success(), "{stdout}\n{stderr}");
    assert_eq!(stdout.trim(), format!("export format=lerobot episodes={} frames={frames} tasks=5", episodes.len()));
    (out, episodes.len() as u64, frames)
}

fn run_script(python: &Path, script: &str, args: &[&str]) -> serde_json::Value {
    let child = std::process::Command::new(python)
        .arg(workspace().join("crates/lerobot/tests").join(script))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_bounded(child, Duration::from_secs(300), script);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{script} found problems:\n{stdout}\n{stderr}");
    serde_json::from_str(stdout.lines().last().unwrap_or("{}")).unwrap_or_else(|e| panic!("{stdout}: {e}"))
}

#[test]
fn an_expert_bag_exports_as_a_lerobot_v3_dataset_that_pyarrow_reads_as_lerobot_does() {
    let tmp = Scratch::new("lerobot-export");
    let (out, episodes, frames) = exported(&tmp);
    let (e, f) = (episodes.to_string(), frames.to_string());
    let summary = run_script(&python(), "check_with_pyarrow.py", &[out.to_str().unwrap(), "--episodes", &e, "--frames", &f]);
    let mut tasks: Vec<&str> = summary["tasks"].as_array().unwrap().iter().map(|t| t.as_str().unwrap()).collect();
    tasks.sort_unstable();
    assert_eq!(tasks, ["close_gripper", "lift", "move_object", "open_gripper", "reach"], "{summary}");

    // Bad input: an existing output directory is never touched; a missing or truncated bag is
    // refused with the reason and leaves no half-written dataset.
    let before = std::fs::read(out.join("meta/info.json")).unwrap();
    let again = wait_bounded(
        lfgp(0, &["bag", "export", "--format", "lerobot", tmp.join("reach").to_str().unwrap(), out.to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(30),
        "lfgp bag export",
    );
    assert!(!again.status.success() && text(&again).1.contains("exists"), "{:?}", text(&again));
    assert_eq!(std::fs::read(out.join("meta/info.json")).unwrap(), before);
    let missing = tmp.join("nothing");
    let none = wait_bounded(
        lfgp(0, &["bag", "export", "--format", "lerobot", missing.to_str().unwrap(), tmp.join("d2").to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(30),
        "lfgp bag export",
    );
    assert!(!none.status.success() && text(&none).1.contains("cannot open the bag"), "{:?}", text(&none));
    assert!(!tmp.join("d2").exists());
    let cut = tmp.join("cut.mcap");
    let file = BagReader::open(tmp.join("reach")).unwrap().metadata().unwrap().relative_file_paths[0].clone();
    let bytes = std::fs::read(tmp.join("reach").join(file)).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let truncated = wait_bounded(
        lfgp(0, &["bag", "export", "--format", "lerobot", cut.to_str().unwrap(), tmp.join("d3").to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(30),
        "lfgp bag export",
    );
    assert!(!truncated.status.success(), "{:?}", text(&truncated));
    assert!(!tmp.join("d3").exists(), "no half-written dataset");
    let bad_format = wait_bounded(
        lfgp(0, &["bag", "export", "--format", "hdf5", cut.to_str().unwrap(), tmp.join("d4").to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(30),
        "lfgp bag export",
    );
    assert!(!bad_format.status.success() && text(&bad_format).1.contains("lerobot"), "{:?}", text(&bad_format));
}

/// Opt-in (`cargo test -p lfgp --test it -- --ignored lerobot`): LeRobot 0.4 itself loads the
/// exported dataset with `LeRobotDataset(repo_id, root=OUT)` and a torch DataLoader iterates
/// every frame. Needs `LFGP_LEROBOT_PYTHON`: an interpreter with `pip install lerobot==0.4.4`
/// (which pulls torch, several GB).
#[test]
#[ignore = "needs LFGP_LEROBOT_PYTHON, an interpreter with lerobot (and torch) installed"]
fn lerobot_loads_and_iterates_an_exported_dataset() {
    let python = std::env::var_os("LFGP_LEROBOT_PYTHON")
        .map(std::path::PathBuf::from)
        .expect("set LFGP_LEROBOT_PYTHON to a python with `pip install lerobot==0.4.4`");
    let tmp = Scratch::new("lerobot-load");
    let (out, episodes, frames) = exported(&tmp);
    let summary = run_script(&python, "load_with_lerobot.py", &[out.to_str().unwrap()]);
    assert_eq!(
        (summary["episodes"].as_u64(), summary["frames"].as_u64(), summary["fps"].as_u64()),
        (Some(episodes), Some(frames), Some(20)),
        "{summary}"
    );
    assert_eq!(summary["tasks"].as_array().unwrap().len(), 5, "{summary}");
}
