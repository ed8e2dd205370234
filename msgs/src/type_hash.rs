//! RIHS01 type-description hashes (REP 2011), computed the way `rosidl_generator_type_description`
//! does: SHA-256 over the compact JSON of the type description and all referenced type
//! descriptions (sorted by name), with default values left out and comments ignored.

use crate::idl::{ArrayKind, BaseType, MessageSpec};
use crate::{Result, registry};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// `type_description_interfaces/FieldType` ids.
const FIELD_TYPE_NESTED: u8 = 1;
const FIELD_TYPE_STRING: u8 = 17;
const FIELD_TYPE_WSTRING: u8 = 18;
const FIELD_TYPE_BOUNDED_STRING: u8 = 21;
const FIELD_TYPE_BOUNDED_WSTRING: u8 = 22;
const FIXED_ARRAY_OFFSET: u8 = 48;
const BOUNDED_SEQUENCE_OFFSET: u8 = 96;
const UNBOUNDED_SEQUENCE_OFFSET: u8 = 144;

/// The `RIHS01_<sha256 hex>` hash of a compiled-in type.
pub fn rihs01(type_name: &str) -> Result<String> {
    rihs01_of(registry::spec(type_name)?)
}

/// The RIHS01 hash of a parsed definition whose nested types are compiled in.
pub fn rihs01_of(spec: &MessageSpec) -> Result<String> {
    let json = hashable_json_of(spec)?;
    let digest = Sha256::digest(json.as_bytes());
    let mut out = String::with_capacity(7 + 64);
    out.push_str("RIHS01_");
    for byte in digest {
        write!(out, "{byte:02x}").unwrap();
    }
    Ok(out)
}

/// The exact JSON text that is hashed (Python `json.dumps(..., separators=(', ', ': '))`).
pub fn hashable_json(type_name: &str) -> Result<String> {
    hashable_json_of(registry::spec(type_name)?)
}

/// The hashed JSON text of a parsed definition whose nested types are compiled in.
pub fn hashable_json_of(root: &MessageSpec) -> Result<String> {
    let mut referenced = BTreeMap::new();
    collect_referenced(root, &mut referenced)?;
    let mut out = String::new();
    out.push_str("{\"type_description\": ");
    write_description(root, &mut out);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, spec) in referenced.values().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        write_description(spec, &mut out);
    }
    out.push_str("]}");
    Ok(out)
}

fn collect_referenced(spec: &MessageSpec, into: &mut BTreeMap<String, &'static MessageSpec>) -> Result<()> {
    for field in &spec.fields {
        if let BaseType::Nested { package, name } = &field.ty.base {
            let full = format!("{package}/msg/{name}");
            if let std::collections::btree_map::Entry::Vacant(slot) = into.entry(full) {
                let nested = registry::spec(slot.key())?;
                slot.insert(nested);
                collect_referenced(nested, into)?;
            }
        }
    }
    Ok(())
}

fn write_description(spec: &MessageSpec, out: &mut String) {
    write!(out, "{{\"type_name\": \"{}\", \"fields\": [", spec.full_name()).unwrap();
    if spec.fields.is_empty() {
        // rosidl adds this member to empty messages, and it is part of the hash.
        out.push_str("{\"name\": \"structure_needs_at_least_one_member\", \"type\": {\"type_id\": 3, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}");
    }
    for (i, field) in spec.fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let (scalar_id, string_capacity, nested) = match &field.ty.base {
            BaseType::Primitive(p) => (p.type_id(), 0, String::new()),
            BaseType::String { bound: None } => (FIELD_TYPE_STRING, 0, String::new()),
            BaseType::String { bound: Some(n) } => (FIELD_TYPE_BOUNDED_STRING, *n, String::new()),
            BaseType::WString { bound: None } => (FIELD_TYPE_WSTRING, 0, String::new()),
            BaseType::WString { bound: Some(n) } => (FIELD_TYPE_BOUNDED_WSTRING, *n, String::new()),
            BaseType::Nested { package, name } => (FIELD_TYPE_NESTED, 0, format!("{package}/msg/{name}")),
        };
        let (type_id, capacity) = match field.ty.array {
            ArrayKind::Single => (scalar_id, 0),
            ArrayKind::Fixed(n) => (scalar_id + FIXED_ARRAY_OFFSET, n),
            ArrayKind::Bounded(n) => (scalar_id + BOUNDED_SEQUENCE_OFFSET, n),
            ArrayKind::Unbounded => (scalar_id + UNBOUNDED_SEQUENCE_OFFSET, 0),
        };
        write!(
            out,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {type_id}, \"capacity\": {capacity}, \"string_capacity\": {string_capacity}, \"nested_type_name\": \"{nested}\"}}}}",
            field.name
        )
        .unwrap();
    }
    out.push_str("]}");
}
