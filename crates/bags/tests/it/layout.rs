//! Bag directory layout: never overwriting, rosbag2 file naming, splitting by size and by
//! duration, and `check` catching what Jazzy would refuse.

use crate::common::*;
use lfgp_bags::{BagReader, BagWriter, Error, WriterOptions, check};
use lfgp_msgs::msg::Observation;
use std::collections::BTreeMap;

#[test]
fn never_overwrites_an_existing_directory() {
    let tmp = TempDir::new("exists");
    let dir = tmp.join("bag");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("keep.txt"), b"precious").unwrap();
    let err = BagWriter::create(&dir, WriterOptions::default()).err().expect("must refuse");
    assert!(matches!(err, Error::AlreadyExists { .. }), "{err}");
    assert!(err.to_string().contains("already exists"), "{err}");
    assert_eq!(std::fs::read(dir.join("keep.txt")).unwrap(), b"precious");
    // A finished bag is not overwritten either.
    let dir2 = tmp.join("done");
    Demo::build().write(&dir2, demo_options());
    let before = std::fs::read(dir2.join("done_0.mcap")).unwrap();
    assert!(matches!(BagWriter::create(&dir2, WriterOptions::default()), Err(Error::AlreadyExists { .. })));
    assert_eq!(std::fs::read(dir2.join("done_0.mcap")).unwrap(), before);
    // Nor a plain file of that name.
    let file = tmp.join("file");
    std::fs::write(&file, b"x").unwrap();
    assert!(matches!(BagWriter::create(&file, WriterOptions::default()), Err(Error::AlreadyExists { .. })));
}

#[test]
fn split_by_size_gives_several_files_that_read_back_in_order() {
    let tmp = TempDir::new("split-size");
    let demo = Demo::build();
    let dir = tmp.join("rec");
    let (limit, chunk) = (12_000, 2048);
    let meta = demo.write(&dir, demo_options().compression(lfgp_bags::Compression::None).chunk_size(chunk).split_bytes(limit));
    let n = meta.relative_file_paths.len();
    assert!((3..=10).contains(&n), "expected several files, got {:?}", meta.relative_file_paths);
    for (i, f) in meta.relative_file_paths.iter().enumerate() {
        assert_eq!(f, &format!("rec_{i}.mcap"));
        let size = std::fs::metadata(dir.join(f)).unwrap().len();
        // Closed once it reaches the limit: the overshoot is at most one chunk, plus the
        // closing rosbag2 record and the summary (repeated schemas and channels).
        assert!(size < limit + chunk + 16_000, "{f} has {size} bytes");
    }
    assert_eq!(meta.files.iter().map(|f| f.message_count).sum::<u64>() as usize, demo.messages.len());
    // Files are contiguous in time, as rosbag2 plays them one after another.
    for w in meta.files.windows(2) {
        let end = w[0].starting_time.nanoseconds_since_epoch + w[0].duration.nanoseconds;
        assert!(end <= w[1].starting_time.nanoseconds_since_epoch, "{:?}", meta.files);
    }
    let reader = BagReader::open(&dir).unwrap();
    assert_eq!(reader.files().len(), n);
    let times: Vec<u64> = reader.messages().unwrap().map(|m| m.unwrap().log_time).collect();
    let want: Vec<u64> = demo.messages.iter().map(|m| m.log_time).collect();
    assert_eq!(times, want);
    let report = check(&dir).unwrap();
    assert_eq!(report.files.len(), n);
    assert_eq!(report.messages as usize, demo.messages.len());
    // Every file stands alone: schemas, channels and a rosbag2 record with custom_data.
    for f in &meta.relative_file_paths {
        let lone = BagReader::open(dir.join(f)).unwrap();
        assert!(lone.messages().unwrap().count() > 0);
        assert_eq!(lone.custom_data().get("seed").map(String::as_str), Some("1"));
        check(dir.join(f)).unwrap();
    }
}

#[test]
fn split_by_duration() {
    let tmp = TempDir::new("split-time");
    let demo = Demo::build();
    let dir = tmp.join("rec");
    // The demo spans about one second at 50 Hz: 200 ms per file gives 5 or 6 files.
    let meta = demo.write(&dir, demo_options().split_duration_ns(200_000_000));
    assert!((5..=7).contains(&meta.relative_file_paths.len()), "{:?}", meta.files);
    for f in &meta.files {
        assert!(f.duration.nanoseconds < 200_000_000, "{f:?}");
    }
    let reader = BagReader::open(&dir).unwrap();
    assert_eq!(reader.messages().unwrap().count(), demo.messages.len());
    check(&dir).unwrap();
}

#[test]
fn a_directory_without_metadata_reads_its_files_in_rosbag2_order() {
    let tmp = TempDir::new("no-meta");
    let demo = Demo::build();
    let dir = tmp.join("rec");
    demo.write(&dir, demo_options().chunk_size(1024).split_bytes(3000));
    std::fs::remove_file(dir.join("metadata.yaml")).unwrap();
    let reader = BagReader::open(&dir).unwrap();
    assert!(reader.files().len() >= 10, "rec_10.mcap must sort after rec_9.mcap: {}", reader.files().len());
    let times: Vec<u64> = reader.messages().unwrap().map(|m| m.unwrap().log_time).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
    assert_eq!(times.len(), demo.messages.len());
    let err = check(&dir).unwrap_err();
    assert!(err.to_string().contains("no metadata.yaml"), "{err}");
}

/// A file written with the mcap crate directly, to break one rule at a time.
fn raw_file(path: &std::path::Path, profile: &str, schema_encoding: &str, message_encoding: &str, early_metadata: bool) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new().profile(profile).create(f).unwrap();
    let schema = lfgp_msgs::schema::ros2msg("lfgp_msgs/msg/Observation").unwrap();
    let sid = w.add_schema("lfgp_msgs/msg/Observation", schema_encoding, schema.as_bytes()).unwrap();
    let qos = lfgp_bags::Qos::reliable(100).offered_qos_profiles();
    let meta = BTreeMap::from([("offered_qos_profiles".to_string(), qos), ("topic_type_hash".to_string(), String::new())]);
    let cid = w.add_channel(sid, OBS, message_encoding, &meta).unwrap();
    if early_metadata {
        // The trap: this closes a chunk holding only the schema and the channel.
        w.write_metadata(&mcap::records::Metadata { name: "lfgp.note".into(), metadata: BTreeMap::new() }).unwrap();
    }
    let data = lfgp_msgs::cdr::to_bytes(&Observation::default()).unwrap();
    w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: cid, sequence: 0, log_time: 1, publish_time: 1 }, &data).unwrap();
    w.finish().unwrap();
}

#[test]
fn check_refuses_what_jazzy_refuses() {
    let tmp = TempDir::new("rules");
    let good = tmp.join("good.mcap");
    raw_file(&good, "ros2", "ros2msg", "cdr", false);
    check(&good).unwrap();
    let cases = [
        ("profile.mcap", "", "ros2msg", "cdr", false, "profile"),
        ("schema.mcap", "ros2", "ros2idl", "cdr", false, "ros2msg"),
        ("encoding.mcap", "ros2", "ros2msg", "json", false, "not cdr"),
        ("trap.mcap", "ros2", "ros2msg", "cdr", true, "first chunk has no message index"),
    ];
    for (name, profile, schema, encoding, early, expect) in cases {
        let p = tmp.join(name);
        raw_file(&p, profile, schema, encoding, early);
        let err = check(&p).unwrap_err();
        assert!(matches!(err, Error::Rule { .. }), "{name}: {err}");
        assert!(err.to_string().contains(expect), "{name}: {err}");
        assert!(err.to_string().contains(name), "the error names the file: {err}");
    }
    // Our own writer never falls into the trap, even when flushing before the first message.
    let dir = tmp.join("flushy");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    bag.add_topic::<Observation>(OBS, lfgp_bags::Qos::reliable(100)).unwrap();
    bag.flush().unwrap();
    bag.write(OBS, &Observation::default(), 1, 1).unwrap();
    bag.flush().unwrap();
    bag.write(OBS, &Observation::default(), 2, 2).unwrap();
    bag.finish().unwrap();
    check(&dir).unwrap();
}

#[test]
fn check_compares_metadata_yaml_with_the_files() {
    let tmp = TempDir::new("meta-check");
    let dir = tmp.join("rec");
    Demo::build().write(&dir, demo_options());
    let path = dir.join("metadata.yaml");
    let good = std::fs::read_to_string(&path).unwrap();
    let edits: [(&str, &str, &str); 4] = [
        ("message_count: 157", "message_count: 150", "message_count"),
        ("version: 9", "version: 8", "version"),
        ("  ros_distro: jazzy\n", "", "ros_distro"),
        ("serialization_format: cdr", "serialization_format: json", "serialization_format"),
    ];
    for (from, to, expect) in edits {
        assert!(good.contains(from), "{from} not in metadata.yaml");
        std::fs::write(&path, good.replacen(from, to, 1)).unwrap();
        let err = check(&dir).unwrap_err();
        assert!(err.to_string().contains(expect), "{from} -> {to}: {err}");
        assert!(err.to_string().contains("metadata.yaml"), "{err}");
    }
    std::fs::write(&path, &good).unwrap();
    check(&dir).unwrap();
    // An extra file nobody would play.
    std::fs::copy(dir.join("rec_0.mcap"), dir.join("rec_1.mcap")).unwrap();
    let err = check(&dir).unwrap_err();
    assert!(err.to_string().contains("rec_1.mcap"), "{err}");
}

#[test]
fn an_empty_recording_is_a_valid_empty_bag() {
    let tmp = TempDir::new("empty");
    let dir = tmp.join("nothing");
    let mut bag = BagWriter::create(&dir, demo_options()).unwrap();
    bag.add_topic::<Observation>(OBS, lfgp_bags::Qos::reliable(100)).unwrap();
    let meta = bag.finish().unwrap();
    assert_eq!(meta.message_count, 0);
    assert!(meta.relative_file_paths.is_empty(), "no file is opened before the first message");
    assert_eq!(meta.topics_with_message_count.len(), 1);
    let reader = BagReader::open(&dir).unwrap();
    assert_eq!(reader.messages().unwrap().count(), 0);
    assert_eq!(reader.info().unwrap().messages, 0);
    check(&dir).unwrap();
}

/// rosbag2's `fastwrite` preset writes no chunks: messages sit at the top level of the file.
#[test]
fn unchunked_files_read_check_and_give_expert_data() {
    let tmp = TempDir::new("unchunked");
    let path = tmp.join("fast.mcap");
    let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::WriteOptions::new().profile("ros2").use_chunks(false).create(f).unwrap();
    let mut channels = Vec::new();
    for (topic, ty) in [(OBS, "lfgp_msgs/msg/Observation"), (CMD, "lfgp_msgs/msg/Command")] {
        let schema = lfgp_msgs::schema::ros2msg(ty).unwrap();
        let sid = w.add_schema(ty, "ros2msg", schema.as_bytes()).unwrap();
        let qos = lfgp_bags::Qos::reliable(100).offered_qos_profiles();
        channels.push(w.add_channel(sid, topic, "cdr", &BTreeMap::from([("offered_qos_profiles".to_string(), qos)])).unwrap());
    }
    // Written out of log-time order on purpose: the reader sorts.
    for step in (0..10u32).rev() {
        let id = lfgp_msgs::msg::StepId { env: "e".into(), episode: 0, step };
        let o = Observation { id: id.clone(), state: state(0, step), ..Default::default() };
        let c = lfgp_msgs::msg::Command { id, task: "lift".into(), ..Default::default() };
        let t = 1000 + step as u64 * 10;
        for (ch, data, time) in
            [(channels[0], lfgp_msgs::cdr::to_bytes(&o).unwrap(), t), (channels[1], lfgp_msgs::cdr::to_bytes(&c).unwrap(), t + 1)]
        {
            w.write_to_known_channel(
                &mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: time, publish_time: time },
                &data,
            )
            .unwrap();
        }
    }
    w.finish().unwrap();
    drop(w);
    let reader = BagReader::open(&path).unwrap();
    let times: Vec<u64> = reader.messages().unwrap().map(|m| m.unwrap().log_time).collect();
    assert_eq!(times.len(), 20);
    assert!(times.windows(2).all(|p| p[0] < p[1]), "{times:?}");
    assert_eq!(check(&path).unwrap().decoded, 20);
    let data = lfgp_bags::read_expert_buffers(&[&path]).unwrap();
    let lift = data.task("lift").unwrap();
    assert_eq!(lift.len(), 9);
    assert_eq!(lift.observation(0), &state(0, 0)[..]);
    assert_eq!(lift.final_indices(), vec![8]);
}

/// Chunks whose time ranges overlap (a writer fed out of order) still read in log-time order.
#[test]
fn overlapping_chunks_merge_in_log_time_order() {
    let tmp = TempDir::new("overlap");
    let path = tmp.join("overlap.mcap");
    let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::WriteOptions::new().profile("ros2").chunk_size(Some(600)).create(f).unwrap();
    let schema = lfgp_msgs::schema::ros2msg("lfgp_msgs/msg/Observation").unwrap();
    let sid = w.add_schema("lfgp_msgs/msg/Observation", "ros2msg", schema.as_bytes()).unwrap();
    let qos = lfgp_bags::Qos::reliable(100).offered_qos_profiles();
    let ch = w.add_channel(sid, OBS, "cdr", &BTreeMap::from([("offered_qos_profiles".to_string(), qos)])).unwrap();
    let mut written = Vec::new();
    for i in 0..60u64 {
        // 0, 1000, 1, 1001, ...: every chunk spans most of the recording.
        let t = if i % 2 == 0 { i / 2 } else { 1000 + i / 2 };
        let o = Observation { state: std::array::from_fn(|k| (t * 100 + k as u64) as f32), ..Default::default() };
        w.write_to_known_channel(
            &mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: t, publish_time: t },
            &lfgp_msgs::cdr::to_bytes(&o).unwrap(),
        )
        .unwrap();
        written.push(t);
    }
    let summary = w.finish().unwrap();
    drop(w);
    assert!(summary.chunk_indexes.len() >= 10, "{}", summary.chunk_indexes.len());
    written.sort_unstable();
    let reader = BagReader::open(&path).unwrap();
    let read: Vec<(u64, f32)> = reader
        .messages()
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.log_time, m.decode::<Observation>().unwrap().state[0])
        })
        .collect();
    assert_eq!(read.iter().map(|r| r.0).collect::<Vec<_>>(), written);
    assert!(read.iter().all(|(t, s)| *s == (*t * 100) as f32), "payloads stay with their headers");
}
