//! Independent readers: Python `mcap` + `mcap-ros2-support` and `rosbags` decode every message
//! of our bags, and the values equal what was written (tests/read_with_python.py).
//! Needs the interop venv: `tests/run.sh` creates it; without it these tests fail, loudly.

use crate::common::*;
use lfgp_bags::Compression;

fn check_with_python(demo: &Demo, bag: &std::path::Path, tmp: &TempDir) -> serde_json::Value {
    let expected = tmp.join("expected.json");
    std::fs::write(&expected, serde_json::to_vec(&demo.expected_json()).unwrap()).unwrap();
    let out = run_python_checker(bag, &["--expected", expected.to_str().unwrap()]);
    serde_json::from_str(out.lines().last().unwrap_or("{}")).unwrap_or_else(|e| panic!("checker output {out:?}: {e}"))
}

#[test]
fn python_mcap_and_rosbags_read_every_message_of_the_demo_bag() {
    let tmp = TempDir::new("python");
    let demo = Demo::build();
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let dir = tmp.join(&format!("demo_{compression:?}"));
        demo.write(&dir, demo_options().compression(compression));
        let summary = check_with_python(&demo, &dir, &tmp);
        assert_eq!(summary["mcap"].as_u64(), Some(demo.messages.len() as u64), "{summary}");
        assert_eq!(summary["rosbags"].as_u64(), Some(demo.messages.len() as u64), "{summary}");
        // rosbags read the QoS from metadata.yaml: the intention topic latches.
        assert_eq!(summary["qos"]["/lfgp/intention"][0].as_str(), Some("RELIABLE TRANSIENT_LOCAL KEEP_LAST(10)"), "{summary}");
    }
}

#[test]
fn python_readers_read_a_split_bag_in_order() {
    let tmp = TempDir::new("python-split");
    let demo = Demo::build();
    let dir = tmp.join("split");
    let meta = demo.write(&dir, demo_options().chunk_size(1024).split_bytes(4096));
    assert!(meta.relative_file_paths.len() >= 3, "{:?}", meta.relative_file_paths);
    let summary = check_with_python(&demo, &dir, &tmp);
    assert_eq!(summary["mcap"].as_u64(), Some(demo.messages.len() as u64), "{summary}");
}

#[test]
fn python_readers_read_a_lone_mcap_file() {
    let tmp = TempDir::new("python-lone");
    let demo = Demo::build();
    let dir = tmp.join("lone");
    demo.write(&dir, demo_options());
    let summary = check_with_python(&demo, &dir.join("lone_0.mcap"), &tmp);
    assert_eq!(summary["rosbags"].as_u64(), Some(demo.messages.len() as u64), "{summary}");
}
