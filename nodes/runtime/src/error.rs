use std::path::PathBuf;
use thiserror::Error;

/// Why a node could not start or a runtime call failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Error {
    /// A malformed command line.
    #[error("bad ROS arguments: {0}")]
    Args(String),
    /// An invalid node, namespace or topic name.
    #[error("{0}")]
    Name(String),
    /// A parameter value that is not allowed.
    #[error("parameter '{name}' = {value} (from {origin}) is not allowed: {reason}; allowed: {allowed}")]
    Param {
        /// The parameter.
        name: String,
        /// The rejected value, as given.
        value: String,
        /// Where it came from (`-p ...` or the parameter file).
        origin: String,
        /// What is wrong with it.
        reason: String,
        /// What would be accepted.
        allowed: String,
    },
    /// A parameter the node does not declare, addressed to it specifically.
    #[error("unknown parameter '{name}' for node {node} (from {origin}); declared parameters: {declared}")]
    UnknownParam {
        /// The unknown name.
        name: String,
        /// The node's fully qualified name.
        node: String,
        /// Where it came from.
        origin: String,
        /// What the node does declare.
        declared: String,
    },
    /// A parameter file that cannot be used.
    #[error("parameter file {path}: {reason}")]
    ParamsFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An environment variable with a value ROS does not allow.
    #[error("environment variable {name}={value} is not allowed: {allowed}")]
    Env {
        /// The variable.
        name: &'static str,
        /// Its value.
        value: String,
        /// What would be accepted.
        allowed: &'static str,
    },
    /// The middleware refused to create something.
    #[error("DDS: {0}")]
    Dds(String),
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
