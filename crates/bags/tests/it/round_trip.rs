//! Write the demonstration bag, read it back with our reader: same messages, same values, and
//! the rosbag2 layout (metadata.yaml v9, QoS strings, custom_data, info, check).

use crate::common::*;
use lfgp_bags::{BagMetadata, BagReader, Compression, Qos, check};
use lfgp_msgs::RosMessage;
use lfgp_msgs::msg::{Command, Intention, Observation, TaskStatus};

fn assert_same_messages(reader: &BagReader, demo: &Demo) {
    let read: Vec<_> = reader.messages().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(read.len(), demo.messages.len());
    for (got, want) in read.iter().zip(&demo.messages) {
        assert_eq!(got.topic(), want.topic);
        assert_eq!(got.type_name(), want.type_name);
        assert_eq!(got.log_time, want.log_time);
        assert_eq!(got.publish_time, want.publish_time);
        assert_eq!(got.data, want.cdr, "CDR bytes of {} at {}", want.topic, want.log_time);
        match want.topic {
            OBS => assert_eq!(got.decode::<Observation>().unwrap(), lfgp_msgs::cdr::from_bytes(&want.cdr).unwrap()),
            CMD => assert_eq!(got.decode::<Command>().unwrap(), lfgp_msgs::cdr::from_bytes(&want.cdr).unwrap()),
            INTENTION => assert_eq!(got.decode::<Intention>().unwrap(), lfgp_msgs::cdr::from_bytes(&want.cdr).unwrap()),
            STATUS => assert_eq!(got.decode::<TaskStatus>().unwrap(), lfgp_msgs::cdr::from_bytes(&want.cdr).unwrap()),
            other => panic!("unexpected topic {other}"),
        }
    }
}

#[test]
fn demo_bag_round_trips_through_our_reader() {
    let tmp = TempDir::new("round-trip");
    let demo = Demo::build();
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let dir = tmp.join(&format!("demo_{compression:?}"));
        let meta = demo.write(&dir, demo_options().compression(compression));
        assert_eq!(meta.message_count as usize, demo.messages.len());
        let reader = BagReader::open(&dir).unwrap();
        assert_same_messages(&reader, &demo);
        // A lone file reads the same (rosbag2's single-file mode).
        let lone = BagReader::open(dir.join(format!("demo_{compression:?}_0.mcap"))).unwrap();
        assert_same_messages(&lone, &demo);
        assert_eq!(lone.custom_data(), reader.custom_data(), "custom_data from the rosbag2 record");
        check(&dir).unwrap();
    }
}

#[test]
fn typed_decode_refuses_the_wrong_type() {
    let tmp = TempDir::new("wrong-type");
    let dir = tmp.join("demo");
    Demo::build().write(&dir, demo_options());
    let reader = BagReader::open(&dir).unwrap();
    let first_obs = reader.messages_on(&[OBS]).unwrap().next().unwrap().unwrap();
    let err = first_obs.decode::<Command>().unwrap_err().to_string();
    assert!(err.contains("lfgp_msgs/msg/Observation") && err.contains("lfgp_msgs/msg/Command"), "{err}");
}

#[test]
fn metadata_yaml_is_rosbag2_v9_with_custom_data_and_qos() {
    let tmp = TempDir::new("metadata");
    let dir = tmp.join("demo");
    let demo = Demo::build();
    demo.write(&dir, demo_options());
    let text = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    let doc: serde_norway::Value = serde_norway::from_str(&text).unwrap();
    let info = &doc["rosbag2_bagfile_information"];
    for key in lfgp_bags::metadata::REQUIRED_FIELDS {
        assert!(info.get(*key).is_some(), "metadata.yaml lacks {key}:\n{text}");
    }
    assert_eq!(info["version"].as_u64(), Some(9));
    assert_eq!(info["storage_identifier"].as_str(), Some("mcap"));
    assert_eq!(info["ros_distro"].as_str(), Some("jazzy"));
    assert_eq!(info["relative_file_paths"][0].as_str(), Some("demo_0.mcap"));
    assert_eq!(info["custom_data"]["main_task"].as_str(), Some("stack"));
    assert_eq!(info["custom_data"]["seed"].as_str(), Some("1"));
    assert_eq!(info["custom_data"]["environment"].as_str(), Some("lfgp_play_sim"));
    assert_eq!(info["custom_data"]["protocol"].as_str(), Some("reset_based_single_intention"));
    let first = demo.messages.first().unwrap().log_time as i64;
    let last = demo.messages.iter().map(|m| m.log_time).max().unwrap() as i64;
    assert_eq!(info["starting_time"]["nanoseconds_since_epoch"].as_i64(), Some(first));
    assert_eq!(info["duration"]["nanoseconds"].as_i64(), Some(last - first));
    assert_eq!(info["message_count"].as_u64(), Some(demo.messages.len() as u64));

    let meta = BagMetadata::read(&dir).unwrap();
    let topic = |name: &str| meta.topics_with_message_count.iter().find(|t| t.topic_metadata.name == name).unwrap().clone();
    let intention = topic(INTENTION);
    assert_eq!(intention.message_count as usize, demo.count(INTENTION));
    assert_eq!(intention.topic_metadata.type_description_hash, Intention::type_hash());
    assert_eq!(intention.topic_metadata.qos().unwrap(), vec![Qos::reliable(10).transient_local()]);
    assert_eq!(topic(OBS).topic_metadata.qos().unwrap(), vec![Qos::reliable(100)]);
    // v9: the QoS in metadata.yaml is a YAML list of mappings with string policies.
    let qos = &intention.topic_metadata.offered_qos_profiles;
    assert_eq!(qos[0]["durability"].as_str(), Some("transient_local"));
    assert_eq!(qos[0]["history"].as_str(), Some("keep_last"));
    assert_eq!(qos[0]["depth"].as_u64(), Some(10));
    assert_eq!(qos[0]["deadline"]["sec"].as_i64(), Some(9223372036));
}

#[test]
fn channels_carry_the_exact_jazzy_qos_string_and_type_hash() {
    let tmp = TempDir::new("channels");
    let dir = tmp.join("demo");
    Demo::build().write(&dir, demo_options());
    let reader = BagReader::open(&dir).unwrap();
    let channels = reader.channels();
    let obs = channels.iter().find(|c| c.topic == OBS).unwrap();
    let expected = "- history: keep_last\n  depth: 100\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";
    assert_eq!(obs.offered_qos_profiles, expected);
    assert_eq!(obs.type_hash, Observation::type_hash());
    assert!(obs.type_hash.starts_with("RIHS01_"));
    assert_eq!(obs.schema, Observation::ros2msg_schema());
    assert_eq!(obs.schema_encoding, "ros2msg");
    assert_eq!(obs.message_encoding, "cdr");
    let status = channels.iter().find(|c| c.topic == STATUS).unwrap();
    assert_eq!(status.type_name, "lfgp_msgs/msg/TaskStatus");
    // The v8 integer form reads too.
    let v8 = "- history: 1\n  depth: 5\n  reliability: 2\n  durability: 1\n  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n  liveliness_lease_duration: {sec: 0, nsec: 0}\n  avoid_ros_namespace_conventions: false\n";
    assert_eq!(Qos::parse_offered(v8).unwrap(), vec![Qos::best_effort(5).transient_local()]);
    assert!(Qos::parse_offered("- history: keep_last\n  depth: 1\n").is_err(), "missing keys must be refused, as yaml-cpp does");
}

#[test]
fn info_reports_topics_tasks_episodes_and_success() {
    let tmp = TempDir::new("info");
    let dir = tmp.join("demo");
    let demo = Demo::build();
    demo.write(&dir, demo_options());
    let info = BagReader::open(&dir).unwrap().info().unwrap();
    assert_eq!(info.messages as usize, demo.messages.len());
    assert_eq!(info.files.len(), 1);
    assert_eq!(info.start_ns, demo.messages[0].log_time);
    assert_eq!(info.end_ns, demo.messages.iter().map(|m| m.log_time).max().unwrap());
    let obs = info.topics.iter().find(|t| t.name == OBS).unwrap();
    assert_eq!(obs.messages as usize, demo.count(OBS));
    assert_eq!(obs.type_name, "lfgp_msgs/msg/Observation");
    assert_eq!(obs.qos, vec![Qos::reliable(100)]);
    assert_eq!(info.custom_data.get("main_task").map(String::as_str), Some("stack"));
    // Episode 0: reach steps 0-14 (15 pairs), lift 15-29 (15 pairs), lift succeeded; episode 1:
    // stack, 20 pairs, failed.
    assert_eq!(info.tasks.len(), 3);
    let reach = &info.tasks["reach"];
    assert_eq!((reach.pairs, reach.episodes), (15, 1));
    assert_eq!((reach.success.episodes, reach.success.successes), (1, 1));
    let lift = &info.tasks["lift"];
    assert_eq!((lift.pairs, lift.episodes, lift.success.successes), (15, 1, 1));
    let stack = &info.tasks["stack"];
    assert_eq!((stack.pairs, stack.episodes, stack.success.episodes, stack.success.successes), (20, 1, 1, 0));
    assert_eq!(stack.success.rate(), Some(0.0));
    // From task_status over both episodes: lift and reach succeeded once, the others never.
    assert_eq!(info.task_status["lift"].episodes, 2);
    assert_eq!(info.task_status["lift"].successes, 1);
    assert_eq!(info.task_status["stack"].successes, 0);
    let text = info.to_string();
    assert!(text.contains("Topic: /lfgp/intention | Type: lfgp_msgs/msg/Intention"), "{text}");
    assert!(text.contains("reliable transient_local keep_last(10)"), "{text}");
    assert!(text.contains("stack: pairs 20 | episodes 1 | success 0.0% of 1"), "{text}");
}

#[test]
fn finish_is_idempotent_and_drop_finishes() {
    let tmp = TempDir::new("finish");
    let dir = tmp.join("dropped");
    {
        let mut bag = lfgp_bags::BagWriter::create(&dir, demo_options()).unwrap();
        bag.write(OBS, &Observation::default(), 5, 4).unwrap();
        // Dropped without finish.
    }
    let reader = BagReader::open(&dir).unwrap();
    assert_eq!(reader.messages().unwrap().count(), 1);
    check(&dir).unwrap();

    let dir = tmp.join("twice");
    let mut bag = lfgp_bags::BagWriter::create(&dir, demo_options()).unwrap();
    bag.write(OBS, &Observation::default(), 5, 4).unwrap();
    let a = bag.finish().unwrap();
    let b = bag.finish().unwrap();
    assert_eq!(a, b);
    let err = bag.write(OBS, &Observation::default(), 6, 6).unwrap_err();
    assert!(matches!(err, lfgp_bags::Error::WriterClosed { .. }), "{err}");
}

#[test]
fn topics_keep_their_type() {
    let tmp = TempDir::new("types");
    let mut bag = lfgp_bags::BagWriter::create(tmp.join("b"), demo_options()).unwrap();
    bag.write(OBS, &Observation::default(), 1, 1).unwrap();
    let err = bag.write(OBS, &Command::default(), 2, 2).unwrap_err();
    assert!(matches!(err, lfgp_bags::Error::TopicType { .. }), "{err}");
    let err = bag.write_cdr("/never/added", &[0, 1, 0, 0], 3, 3).unwrap_err();
    assert!(matches!(err, lfgp_bags::Error::UnknownTopic { .. }), "{err}");
    // A standard type through the generic API.
    let s = lfgp_msgs::std_msgs::msg::String { data: "lift the cube".into() };
    bag.write("/lfgp/task", &s, 4, 4).unwrap();
    bag.finish().unwrap();
    let reader = BagReader::open(tmp.join("b")).unwrap();
    let m = reader.messages_on(&["/lfgp/task"]).unwrap().next().unwrap().unwrap();
    assert_eq!(m.decode::<lfgp_msgs::std_msgs::msg::String>().unwrap(), s);
    assert_eq!(m.data.len(), 22, "the String CDR of bag-format.md");
    let report = check(tmp.join("b")).unwrap();
    assert_eq!(report.decoded, 2);
}

#[test]
fn writer_and_reader_can_move_between_threads() {
    fn send<T: Send>() {}
    fn sync<T: Sync>() {}
    send::<lfgp_bags::BagWriter>();
    send::<BagReader>();
    sync::<BagReader>();
    send::<lfgp_bags::ExpertData>();
    // And an empty custom_data is an empty map, which yaml-cpp decodes (null it would not).
    let tmp = TempDir::new("empty-custom");
    let dir = tmp.join("e");
    let mut bag = lfgp_bags::BagWriter::create(&dir, lfgp_bags::WriterOptions::default()).unwrap();
    bag.write(OBS, &Observation::default(), 1, 1).unwrap();
    bag.finish().unwrap();
    let text = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    assert!(text.contains("custom_data: {}"), "{text}");
    check(&dir).unwrap();
}
