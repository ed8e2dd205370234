//! The C allocator's thresholds, set once at start.
//!
//! glibc's malloc serves blocks above a moving threshold (128 KiB at first, raised to the size of
//! the largest block freed) straight from `mmap`, and hands free memory at the top of its heap
//! back to the system once more than twice that threshold is free. A learner update allocates
//! and frees tens of tensors of one to a few MB (the stacked heads' `(T, n, 256)` activations
//! and their gradients) every time, so with these defaults every update faulted in about 24 MB
//! of fresh zeroed pages: about 110 thousand page faults more over 18 paper-size updates than
//! without the stacked heads, and updates 5–7 % slower (measured 24 Dec 2026). Fixed thresholds keep
//! freed blocks for reuse; peak resident memory is unchanged (it is set by what is live at once)
//! and large buffers (the replay) still come from `mmap`.

/// Blocks above this come from `mmap` (the replay buffer, bag chunks), below it from the heap.
pub const MMAP_THRESHOLD_BYTES: i32 = 64 << 20;
/// Free memory at the top of the heap beyond this is handed back to the system.
pub const TRIM_THRESHOLD_BYTES: i32 = 256 << 20;

/// Sets the thresholds (glibc on Linux; elsewhere nothing) and says whether the allocator took
/// them. Called by [`crate::init_from_env_args`], the start of every executable of the suite.
pub fn keep_freed_blocks() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters (it returns 1 when it accepted one).
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1 && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    false
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_takes_the_thresholds() {
        assert!(super::keep_freed_blocks());
        // A 40 MB block (above glibc's largest moving threshold, 32 MiB, so by default always
        // mapped afresh) comes from the heap and is reused when freed: ten rounds of allocating
        // and filling it fault in its pages once, not ten times.
        let faults = || {
            // SAFETY: getrusage writes one rusage struct.
            unsafe {
                let mut usage: libc::rusage = std::mem::zeroed();
                libc::getrusage(libc::RUSAGE_THREAD, &mut usage);
                usage.ru_minflt
            }
        };
        let before = faults();
        for round in 1..=10u8 {
            let block = vec![round; 40 << 20];
            std::hint::black_box(&block);
        }
        let pages = (40 << 20) / 4096;
        assert!(faults() - before < 3 * pages, "{} page faults for 10 × {pages} pages", faults() - before);
    }
}
