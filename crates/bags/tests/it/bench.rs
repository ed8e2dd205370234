//! The benchmark functions record without loss and read everything back.

use crate::common::TempDir;

#[test]
fn bench_record_and_read_lose_nothing() {
    let tmp = TempDir::new("bench");
    let dir = tmp.join("bench");
    let (per_s, bytes) = lfgp_bags::bench::record(20_001, &dir).unwrap();
    assert!(per_s > 0.0 && bytes > 20_001 * 20, "{per_s} {bytes}");
    let report = lfgp_bags::check(&dir).unwrap();
    assert_eq!(report.messages, 20_001);
    let data = lfgp_bags::read_expert_buffers(&[&dir]).unwrap();
    assert_eq!(data.stats.observations, 10_001);
    assert_eq!(data.stats.commands, 10_000);
    // 100-step episodes: the last command of each has no s' in the same episode.
    assert_eq!(data.stats.unpaired_commands, 100);
    assert_eq!(data.transitions(), 9_900);
    assert!(lfgp_bags::bench::read(&dir).unwrap() > 0.0);
    // The directory exists now: a second recording there is refused.
    assert!(matches!(lfgp_bags::bench::record(10, &dir), Err(lfgp_bags::Error::AlreadyExists { .. })));
}
