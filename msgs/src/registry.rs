//! The compiled-in interface definitions, looked up by full type name and parsed once.

use crate::idl::{self, MessageSpec};
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// One interface definition compiled into the crate, exactly as its source file gives it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Definition {
    /// Package, e.g. `std_msgs`.
    pub package: &'static str,
    /// `msg` or `srv`.
    pub kind: &'static str,
    /// Type name, e.g. `Header` or `ResetEnv_Request`.
    pub name: &'static str,
    /// The file it came from, relative to the `msgs/` package root.
    pub source_file: &'static str,
    /// The definition text (for a service half: its lines of the `.srv` file).
    pub text: &'static str,
}

impl Definition {
    /// `pkg/kind/Name`.
    pub fn full_name(&self) -> String {
        format!("{}/{}/{}", self.package, self.kind, self.name)
    }
}

fn parsed() -> &'static BTreeMap<String, MessageSpec> {
    static PARSED: OnceLock<BTreeMap<String, MessageSpec>> = OnceLock::new();
    PARSED.get_or_init(|| {
        crate::DEFINITIONS
            .iter()
            .map(|d| {
                // build.rs already parsed every definition successfully, so this cannot fail.
                let spec = idl::parse_message(d.package, d.kind, d.name, d.text).expect("definitions parsed at build time");
                (d.full_name(), spec)
            })
            .collect()
    })
}

/// Normalises `pkg/Name`, `pkg/msg/Name` or `pkg/srv/Name_Request` to the full form.
pub fn normalize(type_name: &str) -> String {
    let parts: Vec<&str> = type_name.split('/').collect();
    match parts.as_slice() {
        [pkg, name] => format!("{pkg}/msg/{name}"),
        _ => type_name.to_string(),
    }
}

/// The parsed definition of a type (`pkg/msg/Name`, `pkg/Name` or `pkg/srv/Name_Request`).
pub fn spec(type_name: &str) -> Result<&'static MessageSpec> {
    parsed().get(&normalize(type_name)).ok_or_else(|| Error::UnknownType(type_name.to_string()))
}

/// Every compiled-in message type's full name, sorted.
pub fn type_names() -> impl Iterator<Item = &'static str> {
    parsed().keys().map(String::as_str)
}

/// The DDS type name for a full ROS type name: `pkg/msg/Name` → `pkg::msg::dds_::Name_`.
pub fn dds_type_name(type_name: &str) -> String {
    let full = normalize(type_name);
    let mut parts = full.splitn(3, '/');
    let (pkg, kind, name) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    format!("{pkg}::{kind}::dds_::{name}_")
}
