//! What the suite's tests share.
//!
//! - [`domain`]: a DDS domain id that no other test of this process or of any other process on
//!   the machine holds, so tests that run at the same time (threads of one test binary, test
//!   binaries run side by side, two checkouts tested at once) never see each other's traffic.
//! - [`scratch`]: a fresh temporary directory, removed when dropped.
#![warn(missing_docs)]

use std::fs::File;
use std::os::fd::AsRawFd as _;
use std::path::PathBuf;
use std::sync::Mutex;

/// The domain ids tests draw from: above the ones people use by hand (0 to 99), up to the highest
/// id whose RTPS ports fit below 65535 with the standard port mapping.
pub const TEST_DOMAINS: std::ops::RangeInclusive<u16> = 100..=232;

/// The locks of the domains this process holds, kept until it exits.
static HELD: Mutex<Vec<File>> = Mutex::new(Vec::new());

/// Claims a DDS domain id for the rest of this process. A domain is claimed by an exclusive
/// `flock` on a file named after it in the system temporary directory; the kernel releases it
/// when the process ends, however it ends, so a crashed test run leaves nothing claimed.
///
/// Panics when every id of [`TEST_DOMAINS`] is held.
pub fn domain() -> u16 {
    let dir = lock_dir();
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    for id in TEST_DOMAINS {
        let path = dir.join(format!("{id}.lock"));
        let file = File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .unwrap_or_else(|e| panic!("cannot open {}: {e}", path.display()));
        // SAFETY: flock on a file descriptor this function owns; no memory is passed.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
            HELD.lock().unwrap_or_else(|e| e.into_inner()).push(file);
            return id;
        }
    }
    panic!("every test DDS domain ({TEST_DOMAINS:?}) is held by running tests");
}

fn lock_dir() -> PathBuf {
    std::env::temp_dir().join("lfgp-test-domains")
}

/// A fresh directory under the system temporary directory whose name starts with
/// `lfgp-<what>-`; it is removed with everything in it when the returned value is dropped.
pub fn scratch(what: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("lfgp-{what}-"))
        .tempdir()
        .unwrap_or_else(|e| panic!("cannot create a scratch directory for {what}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domains_are_never_handed_out_twice() {
        let ids: Vec<u16> = (0..5).map(|_| domain()).collect();
        let mut unique = ids.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), ids.len(), "{ids:?}");
        assert!(ids.iter().all(|id| TEST_DOMAINS.contains(id)));
    }

    #[test]
    fn scratch_directories_are_removed_when_dropped() {
        let dir = scratch("support");
        let path = dir.path().to_path_buf();
        std::fs::write(path.join("f"), b"x").unwrap();
        assert!(path.file_name().unwrap().to_string_lossy().starts_with("lfgp-support-"));
        drop(dir);
        assert!(!path.exists());
    }
}
