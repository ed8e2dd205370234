//! Measures the bag path: `cargo run --release -p lfgp-bags --example bench_bag -- [N] [DIR]`.
//! Records N messages (observations and commands, zstd) into a new bag, reads it back into
//! expert buffers, prints the figures as `key=value` pairs, and removes the bag.

use std::path::PathBuf;

fn main() -> Result<(), lfgp_bags::Error> {
    let mut args = std::env::args().skip(1);
    let n: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(1_000_000);
    let dir = args.next().map(PathBuf::from).unwrap_or_else(|| std::env::temp_dir().join(format!("lfgp-bench-bag-{}", std::process::id())));
    let (record_per_s, bytes) = lfgp_bags::bench::record(n, &dir)?;
    // Best of three reads: the first one also pays for the page cache.
    let mut read_per_s: f64 = 0.0;
    for _ in 0..3 {
        read_per_s = read_per_s.max(lfgp_bags::bench::read(&dir)?);
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!("bag messages={n} record_messages_per_s={record_per_s:.0} bytes={bytes} read_observations_per_s={read_per_s:.0}");
    Ok(())
}
