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
    Ok(hash_text(&hashable_json_of(spec)?))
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

/// One field of a type description, as `rosidl_generator_type_description` writes it.
struct DescribedField {
    name: String,
    type_id: u8,
    capacity: u32,
    string_capacity: u32,
    nested: String,
}

impl DescribedField {
    fn nested(name: &str, type_name: &str, array: ArrayKind) -> DescribedField {
        let (type_id, capacity) = field_type_id(FIELD_TYPE_NESTED, array);
        DescribedField { name: name.into(), type_id, capacity, string_capacity: 0, nested: type_name.into() }
    }
}

fn field_type_id(scalar_id: u8, array: ArrayKind) -> (u8, u32) {
    match array {
        ArrayKind::Single => (scalar_id, 0),
        ArrayKind::Fixed(n) => (scalar_id + FIXED_ARRAY_OFFSET, n),
        ArrayKind::Bounded(n) => (scalar_id + BOUNDED_SEQUENCE_OFFSET, n),
        ArrayKind::Unbounded => (scalar_id + UNBOUNDED_SEQUENCE_OFFSET, 0),
    }
}

fn described_fields(spec: &MessageSpec) -> Vec<DescribedField> {
    spec.fields
        .iter()
        .map(|field| {
            let (scalar_id, string_capacity, nested) = match &field.ty.base {
                BaseType::Primitive(p) => (p.type_id(), 0, String::new()),
                BaseType::String { bound: None } => (FIELD_TYPE_STRING, 0, String::new()),
                BaseType::String { bound: Some(n) } => (FIELD_TYPE_BOUNDED_STRING, *n, String::new()),
                BaseType::WString { bound: None } => (FIELD_TYPE_WSTRING, 0, String::new()),
                BaseType::WString { bound: Some(n) } => (FIELD_TYPE_BOUNDED_WSTRING, *n, String::new()),
                BaseType::Nested { package, name } => (FIELD_TYPE_NESTED, 0, format!("{package}/msg/{name}")),
            };
            let (type_id, capacity) = field_type_id(scalar_id, field.ty.array);
            DescribedField { name: field.name.clone(), type_id, capacity, string_capacity, nested }
        })
        .collect()
}

fn write_description(spec: &MessageSpec, out: &mut String) {
    write_described(&spec.full_name(), &described_fields(spec), out);
}

fn write_described(type_name: &str, fields: &[DescribedField], out: &mut String) {
    write!(out, "{{\"type_name\": \"{type_name}\", \"fields\": [").unwrap();
    if fields.is_empty() {
        // rosidl adds this member to empty messages, and it is part of the hash.
        out.push_str("{\"name\": \"structure_needs_at_least_one_member\", \"type\": {\"type_id\": 3, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}");
    }
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        write!(
            out,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": \"{}\"}}}}",
            f.name, f.type_id, f.capacity, f.string_capacity, f.nested
        )
        .unwrap();
    }
    out.push_str("]}");
}

/// The RIHS01 hashes rosidl gives a service besides its request and response messages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceHashes {
    /// Of the service `pkg/srv/Name` (its request, response and event messages as fields).
    pub service: String,
    /// Of its introspection event message `pkg/srv/Name_Event` (`service_msgs/ServiceEventInfo`
    /// and at most one request and one response).
    pub event: String,
}

/// The RIHS01 hashes of a compiled-in service `pkg/srv/Name` and of its `Name_Event` message,
/// the types REP 2011 derives from every `.srv` (rosidl writes them into `srv/Name.json`).
pub fn service_rihs01(service: &str) -> Result<ServiceHashes> {
    let request_name = format!("{service}_Request");
    let response_name = format!("{service}_Response");
    let event_name = format!("{service}_Event");
    let request = registry::spec(&request_name)?;
    let response = registry::spec(&response_name)?;
    let info = registry::spec(EVENT_INFO)?;
    let mut referenced = BTreeMap::new();
    for spec in [request, response, info] {
        collect_referenced(spec, &mut referenced)?;
        referenced.insert(spec.full_name(), spec);
    }
    let mut descriptions: BTreeMap<String, String> = referenced
        .values()
        .map(|spec| {
            let mut text = String::new();
            write_description(spec, &mut text);
            (spec.full_name(), text)
        })
        .collect();
    let event_fields = [
        DescribedField::nested("info", EVENT_INFO, ArrayKind::Single),
        DescribedField::nested("request", &request_name, ArrayKind::Bounded(1)),
        DescribedField::nested("response", &response_name, ArrayKind::Bounded(1)),
    ];
    let hash_with = |type_name: &str, fields: &[DescribedField], referenced: &BTreeMap<String, String>| {
        let mut json = String::from("{\"type_description\": ");
        write_described(type_name, fields, &mut json);
        json.push_str(", \"referenced_type_descriptions\": [");
        json.push_str(&referenced.values().cloned().collect::<Vec<_>>().join(", "));
        json.push_str("]}");
        hash_text(&json)
    };
    let event = hash_with(&event_name, &event_fields, &descriptions);
    let mut event_text = String::new();
    write_described(&event_name, &event_fields, &mut event_text);
    descriptions.insert(event_name.clone(), event_text);
    let service_fields = [
        DescribedField::nested("request_message", &request_name, ArrayKind::Single),
        DescribedField::nested("response_message", &response_name, ArrayKind::Single),
        DescribedField::nested("event_message", &event_name, ArrayKind::Single),
    ];
    Ok(ServiceHashes { service: hash_with(service, &service_fields, &descriptions), event })
}

/// The message every service event carries.
const EVENT_INFO: &str = "service_msgs/msg/ServiceEventInfo";

fn hash_text(json: &str) -> String {
    let digest = Sha256::digest(json.as_bytes());
    let mut out = String::with_capacity(7 + 64);
    out.push_str("RIHS01_");
    for byte in digest {
        write!(out, "{byte:02x}").unwrap();
    }
    out
}
