//! The one error type of the crate. Every variant that concerns bytes on disk names the file and,
//! where one is known, the byte offset, so a user can find the damage with `xxd -s`.

use std::path::PathBuf;
use thiserror::Error;

/// Everything that can go wrong writing, reading, checking or recovering a bag.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Error {
    /// An operating-system call failed on a path.
    #[error("{what} {path}: {source}")]
    Io {
        /// What we were doing (`create`, `read`, `rename`, ...).
        what: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },

    /// The writer refuses to touch a directory (or file) that is already there.
    #[error("{path} already exists: a bag is never written over an existing directory; choose a new name or remove it")]
    AlreadyExists {
        /// The bag directory.
        path: PathBuf,
    },

    /// The bytes of an MCAP file are damaged: truncated, out of bounds, bad CRC, bad magic.
    #[error("{file}: at byte {offset}: {what}")]
    Corrupt {
        /// The MCAP file.
        file: PathBuf,
        /// Where the damage starts (the record, or chunk, that cannot be read).
        offset: u64,
        /// What is wrong.
        what: String,
    },

    /// The file is readable but breaks a rule that ROS 2 Jazzy (rosbag2 + libmcap 1.3.0) enforces,
    /// or is inconsistent with its `metadata.yaml`. `offset` is the record at fault, if any.
    #[error("{file}{}: {rule}", offset.map(|o| format!(": at byte {o}")).unwrap_or_default())]
    Rule {
        /// The MCAP file or `metadata.yaml`.
        file: PathBuf,
        /// The record at fault, if the rule concerns one.
        offset: Option<u64>,
        /// The rule that is broken, and how.
        rule: String,
    },

    /// A file without summary or footer: the writer was killed. [`crate::recover`] salvages it.
    #[error("{file}: no summary section (the recorder did not finish it, {reason}); run recover on the bag directory")]
    Unfinished {
        /// The MCAP file.
        file: PathBuf,
        /// What is missing.
        reason: String,
    },

    /// `metadata.yaml` does not parse, lacks a field, or names files that are not there.
    #[error("{file}: {what}")]
    Metadata {
        /// The `metadata.yaml` (or the file whose `rosbag2` record is at fault).
        file: PathBuf,
        /// What is wrong.
        what: String,
    },

    /// The path is neither a bag directory nor an `.mcap` file.
    #[error("{path} is not a bag: {reason}")]
    NotABag {
        /// The path given.
        path: PathBuf,
        /// Why it was rejected.
        reason: String,
    },

    /// A message does not decode as the type its channel declares.
    #[error("{file}: {}message on {topic} (log time {log_time} ns) does not decode as {type_name}: {source}",
        chunk_offset.map(|o| format!("in the chunk at byte {o}: ")).unwrap_or_default())]
    Decode {
        /// The MCAP file.
        file: PathBuf,
        /// The chunk holding the message, when known.
        chunk_offset: Option<u64>,
        /// The topic.
        topic: String,
        /// The declared type.
        type_name: String,
        /// The message's log time.
        log_time: u64,
        /// The decoder's error.
        source: Box<lfgp_msgs::Error>,
    },

    /// A message could not be encoded.
    #[error("cannot encode a {type_name} for {topic}: {source}")]
    Encode {
        /// The topic.
        topic: String,
        /// The type.
        type_name: String,
        /// The encoder's error.
        source: Box<lfgp_msgs::Error>,
    },

    /// `write_cdr` on a topic that was never added.
    #[error("topic {topic} was never added to the writer: call add_topic first (raw CDR carries no type)")]
    UnknownTopic {
        /// The topic.
        topic: String,
    },

    /// A topic was used with two different types.
    #[error("topic {topic} has type {existing}, not {requested}")]
    TopicType {
        /// The topic.
        topic: String,
        /// The type it was added with.
        existing: String,
        /// The type now asked for.
        requested: String,
    },

    /// A type name that no compiled-in definition has, where one is needed.
    #[error("no compiled-in definition for {type_name}: {source}")]
    UnknownType {
        /// The type name.
        type_name: String,
        /// The registry's error.
        source: Box<lfgp_msgs::Error>,
    },

    /// The writer was used after `finish`, or after an earlier write failed.
    #[error("the writer for {dir} is {state}; no more messages can be written")]
    WriterClosed {
        /// The bag directory.
        dir: PathBuf,
        /// `finished` or `failed`.
        state: &'static str,
    },

    /// The MCAP library refused an operation (while writing).
    #[error("{file}: {source}")]
    Mcap {
        /// The MCAP file.
        file: PathBuf,
        /// The library's error.
        source: Box<mcap::McapError>,
    },

    /// Recovery found nothing worth keeping.
    #[error("{dir}: nothing to recover: {reason}")]
    NothingToRecover {
        /// The bag directory.
        dir: PathBuf,
        /// Why.
        reason: String,
    },

    /// An expert bag has no `command` topic, so no actions and no labels.
    #[error("{bag}: no command topic (lfgp_msgs/msg/Command): an expert bag needs the commands, whose task field labels each action")]
    NoCommands {
        /// The bag.
        bag: PathBuf,
    },

    /// An expert bag has commands, but none carries a task label.
    #[error("{bag}: {commands} commands but none has a task label (Command.task is empty everywhere)")]
    NoLabels {
        /// The bag.
        bag: PathBuf,
        /// How many commands were read.
        commands: u64,
    },

    /// The observation (or command) topic does not have the layout the learner needs.
    #[error("{bag}: topic {topic}: {reason}")]
    Layout {
        /// The bag.
        bag: PathBuf,
        /// The topic.
        topic: String,
        /// What differs.
        reason: String,
    },
}

/// `Result` with this crate's [`enum@Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Attaches a path to an `io::Error`.
pub(crate) fn io(what: &'static str, path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Error {
    let path = path.into();
    move |source| Error::Io { what, path, source }
}
