//! RIHS01 hashes of the standard Jazzy types must equal the published values, which were
//! computed independently (rosbags 0.11.9's Jazzy type store) and are kept in
//! `tests/data/rihs01-jazzy.json`.

use lfgp_msgs::{RosMessage, type_hash};

fn vectors() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/rihs01-jazzy.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    json["hashes"].as_object().unwrap().iter().map(|(k, v)| (k.clone(), v.as_str().unwrap().to_string())).collect()
}

#[test]
fn standard_type_hashes_match_published_jazzy_values() {
    let vectors = vectors();
    assert!(vectors.len() >= 18, "the vector file lists every standard type the suite uses");
    let mut wrong = Vec::new();
    for (type_name, expected) in &vectors {
        let got = type_hash::rihs01(type_name).unwrap_or_else(|e| panic!("{type_name}: {e}"));
        if &got != expected {
            wrong.push(format!("{type_name}: got {got}, expected {expected}"));
        }
    }
    assert!(wrong.is_empty(), "wrong hashes:\n{}", wrong.join("\n"));
}

#[test]
fn generated_types_report_their_own_hash() {
    use lfgp_msgs::std_msgs::msg::Header;
    assert_eq!(Header::type_hash(), "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01");
}

#[test]
fn hash_ignores_comments_and_defaults_but_not_names_or_types() {
    use lfgp_msgs::idl::parse_message;
    let hash = |text: &str| type_hash::rihs01_of(&parse_message("std_msgs", "msg", "Header", text).unwrap()).unwrap();
    let published = "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01";
    assert_eq!(hash("builtin_interfaces/Time stamp\nstring frame_id\n"), published, "comments do not count");
    assert_eq!(hash("# a comment\nbuiltin_interfaces/Time stamp # why\nstring frame_id 'x'\n"), published, "defaults do not count");
    assert_ne!(hash("builtin_interfaces/Time stamp\nstring frame\n"), published, "field names count");
    assert_ne!(hash("builtin_interfaces/Time stamp\nstring<=8 frame_id\n"), published, "bounds count");
    assert_ne!(hash("string frame_id\nbuiltin_interfaces/Time stamp\n"), published, "order counts");
}

#[test]
fn every_compiled_type_has_a_hash() {
    for name in lfgp_msgs::registry::type_names() {
        let hash = type_hash::rihs01(name).unwrap();
        assert!(hash.starts_with("RIHS01_") && hash.len() == 71, "{name}: {hash}");
    }
}

#[test]
fn service_and_event_hashes_equal_what_jazzy_rosidl_wrote() {
    // Written by Jazzy's rosidl_generator_type_description 4.6.6 into
    // share/lfgp_msgs/srv/ResetEnv.json (colcon build of msgs/, 24 Dec 2026); the test command
    // rebuilds that file and compares every hash in it (nodes/lfgp/tests/it/interop_jazzy.rs).
    let hashes = type_hash::service_rihs01("lfgp_msgs/srv/ResetEnv").unwrap();
    assert_eq!(hashes.service, "RIHS01_0a6282f4a5f37b19b9e0c37b929aeac1454402be9b2cd7f4bbae1258a38d64fe");
    assert_eq!(hashes.event, "RIHS01_196ec5abf39eaa0e2705767d6d4a259c1a908744e9d0122b1146a6670f08da57");
    assert_eq!(
        type_hash::rihs01("service_msgs/msg/ServiceEventInfo").unwrap(),
        "RIHS01_41bcbbe07a75c9b52bc96bfd5c24d7f0fc0a08c0cb7921b3373c5732345a6f45"
    );
    assert_eq!(
        type_hash::rihs01("lfgp_msgs/srv/ResetEnv_Request").unwrap(),
        "RIHS01_fdb5dd0e5f40a4b72932bf6a6fa6fcc3a98723cb9b28029bdbf843adaf0b9d03"
    );
    assert!(type_hash::service_rihs01("lfgp_msgs/srv/Nothing").is_err());
}
