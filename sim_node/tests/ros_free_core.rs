//! The environment is a library that knows nothing of ROS: only the adapter (`src/node.rs`) and
//! the executable may use ros2-client or the node runtime, so a robot driver or a learner can
//! embed the core without them.

#[test]
fn only_the_adapter_talks_ros() {
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut offenders = Vec::new();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if path.extension().is_none_or(|e| e != "rs") || name == "node.rs" {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for needle in ["ros2_client", "lfgp_runtime", "lfgp_msgs"] {
            if text.contains(needle) {
                offenders.push(format!("{name} uses {needle}"));
            }
        }
    }
    assert!(offenders.is_empty(), "{offenders:?}");
}
