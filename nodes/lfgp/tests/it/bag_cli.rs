//! `lfgp bag info` and `lfgp bag check [--recover]` on real bags: a finished one, a damaged one
//! and a recording whose end never came.

use crate::common::*;
use lfgp_bags::{BagWriter, Qos, WriterOptions};
use lfgp_msgs::msg::{Command, Observation, StepId};
use std::time::Duration;

fn write_bag(dir: &std::path::Path, episodes: u64, finish: bool) {
    let mut w = BagWriter::create(dir, WriterOptions::default().custom("main_task", "reach").chunk_size(4096)).unwrap();
    w.add_topic::<Observation>("/lfgp/observation", Qos::for_lfgp_topic("observation")).unwrap();
    w.add_topic::<Command>("/lfgp/command", Qos::for_lfgp_topic("command")).unwrap();
    let mut t = 1_000_000_000u64;
    for episode in 0..episodes {
        for step in 0..30u32 {
            let id = StepId { env: "/lfgp".into(), episode, step };
            w.write("/lfgp/observation", &Observation { id: id.clone(), ..Observation::default() }, t, t).unwrap();
            let task = if step < 15 { "reach" } else { "lift" };
            w.write("/lfgp/command", &Command { id, task: task.into(), ..Command::default() }, t + 1, t + 1).unwrap();
            t += 50_000_000;
        }
    }
    if finish {
        w.finish().unwrap();
    } else {
        w.flush().unwrap();
        // Leave it as a killed recorder would: no summary, no metadata.yaml.
        std::mem::forget(w);
    }
}

#[test]
fn info_and_check_report_a_demonstration_bag() {
    let root_scratch = lfgp_test_support::scratch("bagcli");
    let root = root_scratch.path().to_path_buf();
    let bag = root.join("demo");
    write_bag(&bag, 2, true);
    let out = wait_bounded(lfgp(0, &["bag", "info", bag.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag info");
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("/lfgp/observation") && stdout.contains("reach") && stdout.contains("lift"), "{stdout}");
    let out = wait_bounded(lfgp(0, &["bag", "check", bag.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag check");
    assert!(out.status.success() && text(&out).0.contains("bag ok: 1 file(s), 120 messages, 120 decoded"), "{:?}", text(&out));

    // A killed recording fails the check, and --recover salvages its complete chunks.
    let killed = root.join("killed");
    write_bag(&killed, 3, false);
    let out = wait_bounded(lfgp(0, &["bag", "check", killed.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag check");
    assert!(!out.status.success(), "an unfinished bag must not pass: {:?}", text(&out));
    let out = wait_bounded(
        lfgp(0, &["bag", "check", "--recover", killed.to_str().unwrap()]).spawn().unwrap(),
        Duration::from_secs(30),
        "bag check --recover",
    );
    let (stdout, stderr) = text(&out);
    assert!(out.status.success() && stdout.contains("bag ok"), "{stdout}\n{stderr}");
    assert!(stderr.contains("recovered"), "{stderr}");

    // A file that is not a bag is a clear error.
    let junk = root.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    let out = wait_bounded(lfgp(0, &["bag", "check", junk.to_str().unwrap()]).spawn().unwrap(), Duration::from_secs(30), "bag check");
    assert!(!out.status.success() && text(&out).1.contains("junk.mcap"), "{:?}", text(&out));
}
