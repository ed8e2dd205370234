//! `lfgp-bags` owns the bag format: rosbag2 directories (`metadata.yaml` v9 + MCAP files with
//! `ros2msg` schemas from `lfgp_msgs`, CDR messages, offered QoS and type hashes), the recorder
//! that survives being killed, `bag info/check/play/record`, and the reader that turns bags into
//! per-task expert buffers for learning.
//!
//! Status: the crate exists so the workspace has its promised layout; its contents arrive with
//! the expert-and-bags issue and are not implemented yet.
