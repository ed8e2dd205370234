//! `lfgp_msgs`: the suite's ROS 2 interfaces, as Rust types generated from their `.msg` files.
//!
//! This crate owns every message the suite puts on the wire or in a bag:
//!
//! - the `lfgp_msgs` interface package itself ([`msg`], [`srv`]), whose `msg/*.msg` and
//!   `srv/*.srv` files also build with `colcon` in a ROS 2 Jazzy workspace;
//! - the standard Jazzy types the suite publishes or embeds ([`std_msgs`], [`geometry_msgs`],
//!   [`sensor_msgs`], [`tf2_msgs`], [`rosgraph_msgs`], [`visualization_msgs`],
//!   [`builtin_interfaces`]), from their definitions in `std/`.
//!
//! The definition files are the single source of truth. `build.rs` parses them with [`idl`]
//! and generates the structs; at run time the same parser derives, for any type:
//!
//! - its CDR bytes with the 4-byte encapsulation header ([`cdr::to_bytes`], [`cdr::from_bytes`]);
//! - its `ros2msg` schema text with dependencies appended as rosbag2 writes it ([`schema::ros2msg`]);
//! - its RIHS01 type-description hash, REP 2011 ([`type_hash::rihs01`]).
//!
//! ```
//! use lfgp_msgs::{msg::Observation, RosMessage};
//! let obs = Observation::default();
//! assert_eq!(Observation::TYPE_NAME, "lfgp_msgs/msg/Observation");
//! assert_eq!(Observation::dds_type_name(), "lfgp_msgs::msg::dds_::Observation_");
//! let bytes = lfgp_msgs::cdr::to_bytes(&obs).unwrap();
//! assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
//! assert_eq!(lfgp_msgs::cdr::from_bytes::<Observation>(&bytes).unwrap(), obs);
//! ```
#![warn(missing_docs)]

pub mod cdr;
pub mod contract;
mod error;
pub mod idl;
pub mod registry;
pub mod schema;
pub mod type_hash;

pub use error::{Error, Result};
pub use registry::Definition;

#[allow(missing_docs, non_camel_case_types, clippy::all)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/generated.rs"));
}
pub use generated::*;

/// A message type generated from a `.msg` file (or one half of a `.srv` file).
pub trait RosMessage: serde::Serialize + serde::de::DeserializeOwned + Clone + Default + 'static {
    /// Full ROS 2 name, `pkg/msg/Name` (or `pkg/srv/Name_Request`).
    const TYPE_NAME: &'static str;

    /// The package part of [`Self::TYPE_NAME`].
    fn package() -> &'static str {
        Self::TYPE_NAME.split('/').next().unwrap_or_default()
    }

    /// The name part of [`Self::TYPE_NAME`] (`Observation`, `ResetEnv_Request`).
    fn name() -> &'static str {
        Self::TYPE_NAME.rsplit('/').next().unwrap_or_default()
    }

    /// The DDS type name ROS 2 RMWs use: `pkg::msg::dds_::Name_`.
    fn dds_type_name() -> String {
        registry::dds_type_name(Self::TYPE_NAME)
    }

    /// The `ros2msg` schema text rosbag2 writes for this type.
    fn ros2msg_schema() -> String {
        schema::ros2msg(Self::TYPE_NAME).expect("generated types are in the registry")
    }

    /// The RIHS01 type hash (`RIHS01_<64 hex>`).
    fn type_hash() -> String {
        type_hash::rihs01(Self::TYPE_NAME).expect("generated types are in the registry")
    }
}

/// A service type generated from a `.srv` file.
pub trait RosService {
    /// The request message.
    type Request: RosMessage;
    /// The response message.
    type Response: RosMessage;
    /// Full ROS 2 name, `pkg/srv/Name`.
    const TYPE_NAME: &'static str;
}
