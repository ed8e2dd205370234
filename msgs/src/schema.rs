//! `ros2msg` schema text, exactly as rosbag2 (Jazzy, `LocalMessageDefinitionSource`) writes it
//! into MCAP Schema records: the root definition verbatim, then every dependency not yet
//! written, depth first, each dependency list in sorted order, each one introduced by a line of
//! 80 `=` and a `MSG: pkg/Name` line.

use crate::idl::{BaseType, MessageSpec};
use crate::{Result, registry};
use std::collections::BTreeSet;

const SEPARATOR: &str = "================================================================================";

/// The nested types a definition refers to, as `pkg/Name`, in the sorted order rosbag2 uses.
pub fn dependencies(spec: &MessageSpec) -> BTreeSet<String> {
    spec.fields
        .iter()
        .filter_map(|f| match &f.ty.base {
            BaseType::Nested { package, name } => Some(format!("{package}/{name}")),
            _ => None,
        })
        .collect()
}

/// The full `ros2msg` text of a type, dependencies appended.
pub fn ros2msg(type_name: &str) -> Result<String> {
    let root = registry::spec(type_name)?;
    let mut seen = BTreeSet::new();
    let mut out = String::new();
    append(root, &mut seen, &mut out)?;
    Ok(out)
}

fn append(spec: &MessageSpec, seen: &mut BTreeSet<String>, out: &mut String) -> Result<()> {
    out.push_str(&spec.text);
    for dep in dependencies(spec) {
        if !seen.insert(dep.clone()) {
            continue;
        }
        out.push('\n');
        out.push_str(SEPARATOR);
        out.push_str("\nMSG: ");
        out.push_str(&dep);
        out.push('\n');
        append(registry::spec(&dep)?, seen, out)?;
    }
    Ok(())
}
