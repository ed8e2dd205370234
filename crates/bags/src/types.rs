//! The message types compiled into `lfgp_msgs`, looked up by name, so `check` can decode every
//! message with the Rust type its channel names, and can tell whether a stored schema still
//! describes that type (a bag recorded with an older `.msg` would decode into garbage).

use lfgp_msgs::RosMessage;
use lfgp_msgs::idl::{self, MessageSpec};

type DecodeFn = fn(&[u8]) -> lfgp_msgs::Result<()>;

fn decode_as<T: RosMessage>(bytes: &[u8]) -> lfgp_msgs::Result<()> {
    lfgp_msgs::cdr::from_bytes::<T>(bytes).map(|_| ())
}

/// Calls the macro `$table` with every message type compiled into `lfgp_msgs`, as a
/// comma-separated list of type paths: the one list of those types, for every per-type table
/// (this crate's decoders, the `lfgp` CLI's type-erased publishers and subscriptions).
/// `tests/types.rs` checks it covers the registry.
#[macro_export]
macro_rules! with_message_types {
    ($table:ident) => {
        $table![
            ::lfgp_msgs::builtin_interfaces::msg::Duration,
            ::lfgp_msgs::builtin_interfaces::msg::Time,
            ::lfgp_msgs::geometry_msgs::msg::Point,
            ::lfgp_msgs::geometry_msgs::msg::Pose,
            ::lfgp_msgs::geometry_msgs::msg::Quaternion,
            ::lfgp_msgs::geometry_msgs::msg::Transform,
            ::lfgp_msgs::geometry_msgs::msg::TransformStamped,
            ::lfgp_msgs::geometry_msgs::msg::Vector3,
            ::lfgp_msgs::geometry_msgs::msg::Wrench,
            ::lfgp_msgs::geometry_msgs::msg::WrenchStamped,
            ::lfgp_msgs::msg::Command,
            ::lfgp_msgs::msg::EvalReport,
            ::lfgp_msgs::msg::Intention,
            ::lfgp_msgs::msg::Observation,
            ::lfgp_msgs::msg::PolicyCheckpoint,
            ::lfgp_msgs::msg::StepId,
            ::lfgp_msgs::msg::TaskStatus,
            ::lfgp_msgs::srv::ResetEnvRequest,
            ::lfgp_msgs::srv::ResetEnvResponse,
            ::lfgp_msgs::rosgraph_msgs::msg::Clock,
            ::lfgp_msgs::sensor_msgs::msg::CompressedImage,
            ::lfgp_msgs::service_msgs::msg::ServiceEventInfo,
            ::lfgp_msgs::sensor_msgs::msg::JointState,
            ::lfgp_msgs::std_msgs::msg::ColorRGBA,
            ::lfgp_msgs::std_msgs::msg::Header,
            ::lfgp_msgs::std_msgs::msg::String,
            ::lfgp_msgs::tf2_msgs::msg::TFMessage,
            ::lfgp_msgs::visualization_msgs::msg::Marker,
            ::lfgp_msgs::visualization_msgs::msg::MarkerArray,
            ::lfgp_msgs::visualization_msgs::msg::MeshFile,
            ::lfgp_msgs::visualization_msgs::msg::UVCoordinate,
        ]
    };
}

macro_rules! table {
    ($($t:ty),* $(,)?) => {
        &[$((<$t as RosMessage>::TYPE_NAME, decode_as::<$t> as DecodeFn)),*]
    };
}

/// Every generated message type with its decoder.
static TYPES: &[(&str, DecodeFn)] = with_message_types!(table);

/// The names of all types [`decode`] knows, `pkg/msg/Name`.
pub fn known_types() -> impl Iterator<Item = &'static str> {
    TYPES.iter().map(|(name, _)| *name)
}

/// Decodes a CDR payload as the named type; `None` if no such type is compiled in.
pub fn decode(type_name: &str, cdr: &[u8]) -> Option<lfgp_msgs::Result<()>> {
    let full = lfgp_msgs::registry::normalize(type_name);
    TYPES.iter().find(|(name, _)| *name == full).map(|(_, f)| f(cdr))
}

/// The sections of a `ros2msg` schema: the root text, then `(pkg/Name, text)` per `MSG:` block.
pub(crate) fn schema_sections(text: &str) -> (String, Vec<(String, String)>) {
    let mut root = String::new();
    let mut deps: Vec<(String, String)> = Vec::new();
    let mut lines = text.lines().peekable();
    let mut current: Option<(String, String)> = None;
    while let Some(line) = lines.next() {
        let is_separator = line.len() >= 3 && line.chars().all(|c| c == '=');
        if is_separator && let Some(name) = lines.peek().and_then(|l| l.strip_prefix("MSG: ")) {
            let name = name.trim().to_string();
            lines.next();
            if let Some(done) = current.take() {
                deps.push(done);
            }
            current = Some((name, String::new()));
            continue;
        }
        let target = match current.as_mut() {
            Some((_, t)) => t,
            None => &mut root,
        };
        target.push_str(line);
        target.push('\n');
    }
    deps.extend(current);
    (root, deps)
}

fn split_name(type_name: &str) -> Option<(String, String, String)> {
    let full = lfgp_msgs::registry::normalize(type_name);
    let mut parts = full.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(p), Some(k), Some(n), None) => Some((p.into(), k.into(), n.into())),
        _ => None,
    }
}

fn same_fields(stored: &MessageSpec, compiled: &MessageSpec) -> Result<(), String> {
    let describe = |s: &MessageSpec| s.fields.iter().map(|f| format!("{} {}", f.ty, f.name)).collect::<Vec<_>>().join("; ");
    if describe(stored) != describe(compiled) {
        return Err(format!(
            "stored {} has fields [{}], the compiled definition [{}]",
            compiled.full_name(),
            describe(stored),
            describe(compiled)
        ));
    }
    Ok(())
}

/// Whether a stored `ros2msg` schema describes the same fields (names and types, comments
/// ignored) as the compiled-in definition of `type_name` and its dependencies.
/// `Ok(None)` when the type is not compiled in (nothing to compare against).
pub fn schema_matches(type_name: &str, schema: &str) -> Result<Option<()>, String> {
    let Ok(compiled) = lfgp_msgs::registry::spec(type_name) else {
        return Ok(None);
    };
    let (pkg, kind, name) = split_name(type_name).ok_or_else(|| format!("'{type_name}' is not pkg/msg/Name"))?;
    let (root, deps) = schema_sections(schema);
    let stored = idl::parse_message(&pkg, &kind, &name, &root).map_err(|e| format!("stored schema does not parse: {e}"))?;
    same_fields(&stored, compiled)?;
    for (dep, text) in deps {
        let Some((pkg, kind, name)) = split_name(&dep) else {
            return Err(format!("stored schema section 'MSG: {dep}' is not pkg/Name"));
        };
        let Ok(compiled) = lfgp_msgs::registry::spec(&dep) else { continue };
        let stored =
            idl::parse_message(&pkg, &kind, &name, &text).map_err(|e| format!("stored schema section {dep} does not parse: {e}"))?;
        same_fields(&stored, compiled)?;
    }
    Ok(Some(()))
}
