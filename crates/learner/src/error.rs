//! The learner's error type.

/// Everything the learning core can fail with.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// A tensor operation failed (shape mismatch, device, dtype).
    #[error("tensor operation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A batch does not fit the networks.
    #[error("bad batch: {0}")]
    Batch(String),
    /// A configuration value is out of range.
    #[error("bad configuration: {0}")]
    Config(String),
    /// A checkpoint is missing, unreadable or does not match the networks.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
}

/// `Result` with [`LearnerError`].
pub type Result<T> = std::result::Result<T, LearnerError>;
