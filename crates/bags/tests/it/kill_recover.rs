//! A recorder killed with SIGKILL mid-episode: after `recover`, the bag is valid, holds every
//! message the child had reported flushed, passes `check`, and the Python readers read it.
//!
//! The child is this test binary itself, re-run on the ignored test `record_forever_child`.

use crate::common::*;
use lfgp_bags::bench::DemoStream;
use lfgp_bags::{BagReader, BagWriter, Error, Qos, RecoveryAction, WriterOptions, check, read_expert_buffers, recover};
use lfgp_msgs::msg::{Command, Observation, TaskStatus};
use std::io::{BufRead, BufReader, Write};
use std::process::{Command as Process, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const CHILD_DIR: &str = "LFGP_BAGS_CHILD_DIR";

fn child_options() -> WriterOptions {
    WriterOptions::default().chunk_size(16 << 10).split_bytes(256 << 10).custom("protocol", "kill-test").custom("seed", "7")
}

/// Records forever into `$LFGP_BAGS_CHILD_DIR`, printing `flushed N` whenever more messages
/// have reached the OS. Only run as the child of the test below.
#[test]
#[ignore = "helper: run as a child process by a_recorder_killed_with_sigkill_is_recovered"]
fn record_forever_child() {
    let dir = std::env::var_os(CHILD_DIR).expect("run by the kill test, which sets LFGP_BAGS_CHILD_DIR");
    let mut bag = BagWriter::create(&dir, child_options()).unwrap();
    bag.add_topic::<Observation>(OBS, Qos::for_lfgp_topic(OBS)).unwrap();
    bag.add_topic::<Command>(CMD, Qos::for_lfgp_topic(CMD)).unwrap();
    bag.add_topic::<TaskStatus>(STATUS, Qos::for_lfgp_topic(STATUS)).unwrap();
    let mut demo = DemoStream::new(ENV);
    let mut reported = 0;
    let stdout = std::io::stdout();
    loop {
        let (obs, cmd, t) = demo.next_pair();
        let status = TaskStatus {
            header: obs.header.clone(),
            id: obs.id.clone(),
            tasks: vec![cmd.task.clone()],
            success: vec![obs.id.step > 90],
            reward: vec![0.5],
        };
        bag.write(OBS, obs, t + 100, t).unwrap();
        bag.write(STATUS, &status, t + 150, t).unwrap();
        bag.write(CMD, cmd, t + 200, t).unwrap();
        if bag.flushed_messages() != reported {
            reported = bag.flushed_messages();
            let mut out = stdout.lock();
            writeln!(out, "flushed {reported}").unwrap();
            out.flush().unwrap();
        }
    }
}

#[test]
fn a_recorder_killed_with_sigkill_is_recovered() {
    let tmp = TempDir::new("kill");
    let dir = tmp.join("rec");
    let mut child = Process::new(std::env::current_exe().unwrap())
        .args(["kill_recover::record_forever_child", "--exact", "--ignored", "--nocapture", "--test-threads=1"])
        .env(CHILD_DIR, &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    let lines = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(n) = line.strip_prefix("flushed ").and_then(|n| n.parse::<u64>().ok()) {
                let _ = tx.send(n);
            }
        }
    });
    // Several files and many chunks in, then kill it between two flushes: mid-chunk and, with
    // 100-step episodes of 300 messages, mid-episode.
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut flushed = 0;
    while flushed < 40_000 {
        match rx.recv_timeout(Duration::from_secs(1)) {
            Ok(n) => flushed = n,
            Err(_) => assert!(Instant::now() < deadline, "the child reported only {flushed} flushed messages"),
        }
    }
    std::thread::sleep(Duration::from_millis(3));
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(!status.success());
    lines.join().unwrap();
    while let Ok(n) = rx.try_recv() {
        flushed = flushed.max(n);
    }

    // Before recovery: no metadata.yaml, and the last file says it needs recovering.
    assert!(!dir.join("metadata.yaml").exists());
    let err = BagReader::open(&dir).err().expect("an unfinished bag must not open silently");
    assert!(matches!(err, Error::Unfinished { .. }), "{err}");
    assert!(err.to_string().contains("recover"), "{err}");
    assert!(check(&dir).is_err());

    let report = recover(&dir).unwrap();
    assert!(report.files.len() >= 2, "{report:?}");
    let (last, earlier) = report.files.split_last().unwrap();
    assert!(earlier.iter().all(|f| f.action == RecoveryAction::Intact), "{report:?}");
    assert_eq!(last.action, RecoveryAction::Rebuilt, "{report:?}");
    assert!(last.original.as_ref().is_some_and(|p| p.exists()), "the damaged original is kept");
    assert!(
        report.messages_kept() >= flushed,
        "recovered {} messages, the child had flushed {flushed}: {report:?}",
        report.messages_kept()
    );
    assert_eq!(report.metadata.message_count, report.messages_kept());
    assert_eq!(report.metadata.custom_data.as_ref().and_then(|c| c.get("protocol")).map(String::as_str), Some("kill-test"));
    eprintln!(
        "flushed {flushed}, kept {} in {} files, dropped {} bytes (at least {} messages)",
        report.messages_kept(),
        report.files.len(),
        report.bytes_dropped(),
        report.messages_dropped()
    );

    let checked = check(&dir).unwrap();
    assert_eq!(checked.messages, report.messages_kept());
    assert_eq!(checked.decoded, report.messages_kept());
    let reader = BagReader::open(&dir).unwrap();
    let times: Vec<u64> = reader.messages().unwrap().map(|m| m.unwrap().log_time).collect();
    assert_eq!(times.len() as u64, report.messages_kept());
    assert!(times.windows(2).all(|w| w[0] < w[1]), "recovered messages keep their order");
    let expert = read_expert_buffers(&[&dir]).unwrap();
    assert!(expert.stats.commands >= flushed / 3, "{:?}", expert.stats);
    // Every command is a transition but the last of each 100-step episode (its s' is the next
    // episode's first observation) and possibly the very last one.
    assert_eq!(expert.transitions() as u64, expert.stats.commands - expert.stats.unpaired_commands);
    assert!(expert.stats.unpaired_commands <= expert.stats.commands / 100 + 1, "{:?}", expert.stats);
    let out = run_python_checker(&dir, &["--count", &report.messages_kept().to_string()]);
    assert!(out.contains(&format!("\"rosbags\": {}", report.messages_kept())), "{out}");

    // Recovering again changes nothing.
    let again = recover(&dir).unwrap();
    assert!(again.files.iter().all(|f| f.action == RecoveryAction::Intact), "{again:?}");
    assert_eq!(again.metadata, report.metadata);
}

#[test]
fn recover_refuses_a_directory_with_nothing_readable() {
    let tmp = TempDir::new("nothing");
    let dir = tmp.join("rec");
    std::fs::create_dir(&dir).unwrap();
    assert!(matches!(recover(&dir), Err(Error::NothingToRecover { .. })));
    // Killed before the first chunk was full: just the header and the opening record.
    let mut bag = BagWriter::create(dir.join("early"), WriterOptions::default()).unwrap();
    bag.write(OBS, &Observation::default(), 1, 1).unwrap();
    let file = bag.current_file().unwrap().to_path_buf();
    std::mem::forget(bag); // as if killed: no finish, no drop
    let bytes = std::fs::read(&file).unwrap();
    assert!(!bytes.is_empty());
    let err = recover(dir.join("early")).unwrap_err();
    assert!(matches!(err, Error::NothingToRecover { .. }), "{err}");
    // A file that is not MCAP at all.
    std::fs::write(dir.join("junk_0.mcap"), b"this is not an mcap file").unwrap();
    let err = recover(&dir).unwrap_err();
    assert!(matches!(err, Error::Corrupt { offset: 0, .. }), "{err}");
    assert!(err.to_string().contains("junk_0.mcap"), "{err}");
}

/// With chunks larger than the writer's buffer, a kill can leave half a chunk on disk (its
/// header still holds the placeholder length). Recovery drops it, and counts the complete
/// messages it could still see in it.
#[test]
fn a_chunk_cut_by_the_kill_is_dropped_and_counted() {
    let tmp = TempDir::new("half-chunk");
    for compression in [lfgp_bags::Compression::None, lfgp_bags::Compression::Lz4] {
        let dir = tmp.join(&format!("half_{compression:?}"));
        let mut bag = BagWriter::create(&dir, WriterOptions::default().compression(compression).chunk_size(1 << 20)).unwrap();
        let mut demo = DemoStream::new(ENV);
        while bag.flushed_messages() == 0 {
            let (obs, _, t) = demo.next_pair();
            bag.write(OBS, obs, t, t).unwrap();
        }
        let flushed = bag.flushed_messages();
        // 600 KB more: more than the 256 KiB write buffer, less than a chunk.
        for _ in 0..2000 {
            let (obs, _, t) = demo.next_pair();
            bag.write(OBS, obs, t, t).unwrap();
        }
        assert_eq!(bag.flushed_messages(), flushed);
        let file = bag.current_file().unwrap().to_path_buf();
        std::mem::forget(bag); // killed: nothing more reaches the file
        let err = check(&dir).unwrap_err();
        assert!(err.to_string().contains("metadata.yaml"), "{err}");
        let report = recover(&dir).unwrap();
        let f = &report.files[0];
        assert_eq!(f.action, RecoveryAction::Rebuilt, "{f:?}");
        assert_eq!(f.messages_kept, flushed, "{f:?}");
        // Compressed, the part on disk is smaller than the buffer that pushed it out.
        assert!(f.bytes_dropped > 100 << 10, "{f:?}");
        assert!(f.messages_dropped > 0 && f.messages_dropped <= 2000, "{f:?}");
        assert!(f.problems.iter().any(|p| p.contains("never finished")), "{f:?}");
        assert!(file.exists());
        assert_eq!(check(&dir).unwrap().messages, flushed);
    }
}
