//! `lfgp-bags` owns the bag format of the suite: rosbag2 directories (`metadata.yaml` v9 +
//! `<name>_<N>.mcap` files with `ros2msg` schemas from `lfgp_msgs`, CDR messages, offered QoS and
//! type hashes) that ROS 2 Jazzy, Foxglove, Python `mcap`/`rosbags` and our own tools all read.
//!
//! - [`BagWriter`] records; it survives SIGKILL chunk by chunk, and [`recover`] rebuilds a
//!   valid bag from what a killed recorder left.
//! - [`BagReader`] reads bags in log-time order; [`BagReader::info`] is `ros2 bag info` plus the
//!   task-label statistics of demonstrations.
//! - [`check`] verifies what Jazzy enforces and decodes every message.
//! - [`read_expert_buffers`] turns demonstration bags into per-task (s, a, s', final) buffers.
//! - [`mod@bench`] measures recording and reading speed.
//!
//! The format is rosbag2's as ROS 2 Jazzy writes it: MCAP files with `ros2msg` schemas and CDR
//! messages, a `rosbag2` metadata record in each file, and `metadata.yaml` version 9.
#![warn(missing_docs)]

pub mod bench;
mod check;
pub mod chunk;
mod error;
mod expert;
mod info;
pub mod metadata;
pub mod qos;
mod reader;
mod recover;
pub mod scan;
pub mod types;
mod writer;

pub use check::{CheckReport, FileCheck, check};
pub use error::{Error, Result};
pub use expert::{ACTION_DIM, ExpertData, ExpertStats, OBS_DIM, ProtocolShare, TaskBuffer, read_expert_buffers, read_expert_buffers_with};
pub use info::{BagInfo, FileSummary, SuccessCount, TaskInfo, TopicSummary};
pub use metadata::BagMetadata;
pub use qos::{Durability, History, Qos, Reliability};
pub use reader::{BagMessage, BagReader, ChannelInfo, McapFile, Messages};
pub use recover::{FileRecovery, RecoveryAction, RecoveryReport, recover};
pub use writer::{BagWriter, Compression, Topic, WriterOptions};
