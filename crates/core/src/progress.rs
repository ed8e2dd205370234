//! How long work in a core library (training, collection, evaluation) reports its progress
//! without knowing how it is shown: the binaries implement [`Progress`] with a terminal bar or
//! throttled log lines (`lfgp_runtime::progress`), tests and libraries pass [`NoProgress`].

/// Receives the progress of one piece of long work at a time.
pub trait Progress {
    /// Work named `what` (for example "expert collection") starts: `total` units of `unit`
    /// (for example "pairs").
    fn start(&mut self, what: &str, unit: &str, total: u64);

    /// `position` units are done. `message` describes the state (for example the counts per
    /// task); it is called only when the message is shown, so formatting costs nothing per step.
    fn update(&mut self, position: u64, message: &mut dyn FnMut() -> String);

    /// The size of the work changed (for example an early-stopping horizon that moved).
    fn set_total(&mut self, _total: u64) {}

    /// The work ended.
    fn finish(&mut self) {}
}

/// Progress nobody watches.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&mut self, _what: &str, _unit: &str, _total: u64) {}
    fn update(&mut self, _position: u64, _message: &mut dyn FnMut() -> String) {}
}
