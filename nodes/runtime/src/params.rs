//! Typed node parameters: declared up front with defaults, descriptions and allowed values,
//! filled from `--params-file` files and `-p` overrides in command-line order, and validated
//! before the node starts. A wrong value stops the node with a message that names the
//! parameter, the value, where it came from and what is allowed.

use crate::args::{ParamSource, RosArgs};
use crate::error::{Error, Result};
use crate::names::NodeIdentity;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

/// A parameter value, with the ROS 2 parameter types.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValue {
    /// `bool`
    Bool(bool),
    /// `integer` (i64)
    Int(i64),
    /// `double` (f64)
    Double(f64),
    /// `string`
    String(String),
    /// `bool[]`
    BoolArray(Vec<bool>),
    /// `integer[]`
    IntArray(Vec<i64>),
    /// `double[]`
    DoubleArray(Vec<f64>),
    /// `string[]`
    StringArray(Vec<String>),
}

impl ParamValue {
    /// The ROS type name of this value.
    pub fn type_name(&self) -> &'static str {
        match self {
            ParamValue::Bool(_) => "bool",
            ParamValue::Int(_) => "integer",
            ParamValue::Double(_) => "double",
            ParamValue::String(_) => "string",
            ParamValue::BoolArray(_) => "bool array",
            ParamValue::IntArray(_) => "integer array",
            ParamValue::DoubleArray(_) => "double array",
            ParamValue::StringArray(_) => "string array",
        }
    }

    fn same_type(&self, other: &ParamValue) -> bool {
        std::mem::discriminant(self) == std::mem::discriminant(other)
    }

    /// Converts to ros2-client's representation.
    pub fn to_ros(&self) -> ros2_client::ParameterValue {
        use ros2_client::ParameterValue as P;
        match self.clone() {
            ParamValue::Bool(v) => P::Boolean(v),
            ParamValue::Int(v) => P::Integer(v),
            ParamValue::Double(v) => P::Double(v),
            ParamValue::String(v) => P::String(v),
            ParamValue::BoolArray(v) => P::BooleanArray(v),
            ParamValue::IntArray(v) => P::IntegerArray(v),
            ParamValue::DoubleArray(v) => P::DoubleArray(v),
            ParamValue::StringArray(v) => P::StringArray(v),
        }
    }

    /// Converts from ros2-client's representation (`None` for `NotSet` and byte arrays).
    pub fn from_ros(value: &ros2_client::ParameterValue) -> Option<ParamValue> {
        use ros2_client::ParameterValue as P;
        Some(match value.clone() {
            P::Boolean(v) => ParamValue::Bool(v),
            P::Integer(v) => ParamValue::Int(v),
            P::Double(v) => ParamValue::Double(v),
            P::String(v) => ParamValue::String(v),
            P::BooleanArray(v) => ParamValue::BoolArray(v),
            P::IntegerArray(v) => ParamValue::IntArray(v),
            P::DoubleArray(v) => ParamValue::DoubleArray(v),
            P::StringArray(v) => ParamValue::StringArray(v),
            P::NotSet | P::ByteArray(_) => return None,
        })
    }

    /// Converts a YAML value to a parameter value, guided by the declared type: an integer is
    /// accepted for a double (as `3` for `3.0`), nothing else is converted.
    fn from_yaml(yaml: &serde_norway::Value, declared: &ParamValue) -> std::result::Result<ParamValue, String> {
        use serde_norway::Value as Y;
        let number = |v: &Y| -> Option<f64> { v.as_f64().or_else(|| v.as_i64().map(|i| i as f64)) };
        let wrong = || format!("expected {}, found {}", declared.type_name(), describe_yaml(yaml));
        Ok(match (declared, yaml) {
            (ParamValue::Bool(_), Y::Bool(b)) => ParamValue::Bool(*b),
            (ParamValue::Int(_), Y::Number(n)) if n.is_i64() => ParamValue::Int(n.as_i64().unwrap_or_default()),
            (ParamValue::Double(_), Y::Number(_)) => ParamValue::Double(number(yaml).ok_or_else(wrong)?),
            (ParamValue::String(_), Y::String(s)) => ParamValue::String(s.clone()),
            (_, Y::Sequence(items)) => match declared {
                ParamValue::BoolArray(_) => {
                    ParamValue::BoolArray(items.iter().map(|v| v.as_bool().ok_or_else(wrong)).collect::<std::result::Result<_, _>>()?)
                }
                ParamValue::IntArray(_) => {
                    ParamValue::IntArray(items.iter().map(|v| v.as_i64().ok_or_else(wrong)).collect::<std::result::Result<_, _>>()?)
                }
                ParamValue::DoubleArray(_) => {
                    ParamValue::DoubleArray(items.iter().map(|v| number(v).ok_or_else(wrong)).collect::<std::result::Result<_, _>>()?)
                }
                ParamValue::StringArray(_) => ParamValue::StringArray(
                    items.iter().map(|v| v.as_str().map(str::to_string).ok_or_else(wrong)).collect::<std::result::Result<_, _>>()?,
                ),
                _ => return Err(wrong()),
            },
            _ => return Err(wrong()),
        })
    }
}

fn describe_yaml(yaml: &serde_norway::Value) -> String {
    use serde_norway::Value as Y;
    match yaml {
        Y::Null => "nothing".into(),
        Y::Bool(b) => format!("bool {b}"),
        Y::Number(n) if n.is_i64() || n.is_u64() => format!("integer {n}"),
        Y::Number(n) => format!("double {n}"),
        Y::String(s) => format!("string '{s}'"),
        Y::Sequence(_) => "an array".into(),
        Y::Mapping(_) => "a mapping".into(),
        Y::Tagged(_) => "a tagged value".into(),
    }
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Bool(v) => write!(f, "{v}"),
            ParamValue::Int(v) => write!(f, "{v}"),
            ParamValue::Double(v) => write!(f, "{v}"),
            ParamValue::String(v) => write!(f, "'{v}'"),
            ParamValue::BoolArray(v) => write!(f, "{v:?}"),
            ParamValue::IntArray(v) => write!(f, "{v:?}"),
            ParamValue::DoubleArray(v) => write!(f, "{v:?}"),
            ParamValue::StringArray(v) => write!(f, "{v:?}"),
        }
    }
}

/// The declaration of one parameter: name, default, meaning and allowed values.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSpec {
    /// Parameter name; dots group (`scheduler.period`).
    pub name: String,
    /// Default value; also fixes the type.
    pub default: ParamValue,
    /// What it means, with its unit.
    pub description: String,
    /// Inclusive numeric range (for integers, doubles and their arrays).
    pub range: Option<(f64, f64)>,
    /// Allowed values of a string parameter.
    pub choices: Vec<String>,
    /// Whether it can be changed after the node started (through `ros2 param set`).
    pub read_only: bool,
}

impl ParamSpec {
    fn new(name: &str, default: ParamValue, description: &str) -> ParamSpec {
        ParamSpec { name: name.into(), default, description: description.into(), range: None, choices: Vec::new(), read_only: true }
    }
    /// A `bool` parameter.
    pub fn bool(name: &str, default: bool, description: &str) -> ParamSpec {
        Self::new(name, ParamValue::Bool(default), description)
    }
    /// An `integer` parameter.
    pub fn int(name: &str, default: i64, description: &str) -> ParamSpec {
        Self::new(name, ParamValue::Int(default), description)
    }
    /// A `double` parameter.
    pub fn double(name: &str, default: f64, description: &str) -> ParamSpec {
        Self::new(name, ParamValue::Double(default), description)
    }
    /// A `string` parameter.
    pub fn string(name: &str, default: &str, description: &str) -> ParamSpec {
        Self::new(name, ParamValue::String(default.into()), description)
    }
    /// An `integer[]` parameter.
    pub fn int_array(name: &str, default: &[i64], description: &str) -> ParamSpec {
        Self::new(name, ParamValue::IntArray(default.to_vec()), description)
    }
    /// A `double[]` parameter.
    pub fn double_array(name: &str, default: &[f64], description: &str) -> ParamSpec {
        Self::new(name, ParamValue::DoubleArray(default.to_vec()), description)
    }
    /// A `string[]` parameter.
    pub fn string_array(name: &str, default: &[&str], description: &str) -> ParamSpec {
        Self::new(name, ParamValue::StringArray(default.iter().map(|s| s.to_string()).collect()), description)
    }
    /// Restricts numbers to `[low, high]`.
    #[must_use]
    pub fn range(mut self, low: f64, high: f64) -> ParamSpec {
        self.range = Some((low, high));
        self
    }
    /// Restricts a string to these values.
    #[must_use]
    pub fn choices(mut self, choices: &[&str]) -> ParamSpec {
        self.choices = choices.iter().map(|s| s.to_string()).collect();
        self
    }
    /// Allows changes while the node runs.
    #[must_use]
    pub fn dynamic(mut self) -> ParamSpec {
        self.read_only = false;
        self
    }

    /// What values are allowed, in words.
    pub fn allowed(&self) -> String {
        let mut text = self.default.type_name().to_string();
        if let Some((lo, hi)) = self.range {
            text.push_str(&format!(" in [{lo}, {hi}]"));
        }
        if !self.choices.is_empty() {
            let quoted: Vec<String> = self.choices.iter().map(|c| format!("'{c}'")).collect();
            text.push_str(&format!(", one of {}", quoted.join(", ")));
        }
        text
    }

    /// Checks a value of the right type against the range and choices.
    pub fn check(&self, value: &ParamValue) -> std::result::Result<(), String> {
        if !value.same_type(&self.default) {
            return Err(format!("expected {}, found {}", self.default.type_name(), value.type_name()));
        }
        if let Some((lo, hi)) = self.range {
            let numbers: Vec<f64> = match value {
                ParamValue::Int(v) => vec![*v as f64],
                ParamValue::Double(v) => vec![*v],
                ParamValue::IntArray(v) => v.iter().map(|x| *x as f64).collect(),
                ParamValue::DoubleArray(v) => v.clone(),
                _ => Vec::new(),
            };
            if numbers.iter().any(|x| !x.is_finite() || *x < lo || *x > hi) {
                return Err(format!("out of range [{lo}, {hi}]"));
            }
        }
        if let ParamValue::String(s) = value
            && !self.choices.is_empty()
            && !self.choices.contains(s)
        {
            return Err(format!("not one of {}", self.choices.join(", ")));
        }
        Ok(())
    }
}

/// A `--help` section listing parameters: name, type and allowed values, default, meaning.
pub fn help_text(specs: &[ParamSpec]) -> String {
    let mut out = String::from("ROS parameters (set with --ros-args -p NAME:=VALUE or --params-file FILE):\n");
    for spec in specs {
        out.push_str(&format!("  {:<20} {} (default {})\n      {}\n", spec.name, spec.allowed(), spec.default, spec.description));
    }
    out
}

/// The resolved parameters of a node: live values behind a lock, so changes accepted through
/// the parameter services are visible to the node.
#[derive(Clone, Debug)]
pub struct Params {
    specs: Arc<Vec<ParamSpec>>,
    values: Arc<RwLock<BTreeMap<String, ParamValue>>>,
    /// Accepted run-time changes so far, so a loop can notice one without reading every value.
    changes: Arc<AtomicU64>,
    /// Woken at every accepted change (one permit is kept when nobody waits).
    changed: Arc<tokio::sync::Notify>,
}

fn param_error(spec: &ParamSpec, value: &str, source: &str, reason: &str) -> Error {
    Error::Param {
        name: spec.name.clone(),
        value: value.to_string(),
        origin: source.to_string(),
        reason: reason.to_string(),
        allowed: spec.allowed(),
    }
}

/// Which top-level keys of a parameter file address this node: `/**`, the node name, its fully
/// qualified name, `/**/name`, and the fully qualified name without its leading slash.
fn file_key_matches(key: &str, node: &NodeIdentity) -> Option<bool> {
    let fqn = node.fully_qualified_name();
    if key == "/**" || key == "**" {
        Some(false)
    } else if key == node.name || key == fqn || key == format!("/**/{}", node.name) || format!("/{key}") == fqn {
        Some(true)
    } else {
        None
    }
}

fn flatten(prefix: &str, map: &serde_norway::Mapping, out: &mut Vec<(String, serde_norway::Value)>) -> std::result::Result<(), String> {
    for (k, v) in map {
        let key = match k {
            serde_norway::Value::String(s) => s.clone(),
            other => return Err(format!("parameter names must be strings, found {}", describe_yaml(other))),
        };
        let name = if prefix.is_empty() { key } else { format!("{prefix}.{key}") };
        match v {
            serde_norway::Value::Mapping(inner) => flatten(&name, inner, out)?,
            other => out.push((name, other.clone())),
        }
    }
    Ok(())
}

impl Params {
    /// Resolves the declared parameters from defaults, files and overrides, in command-line order.
    pub fn resolve(specs: Vec<ParamSpec>, args: &RosArgs, node: &NodeIdentity) -> Result<Params> {
        let mut values: BTreeMap<String, ParamValue> = specs.iter().map(|s| (s.name.clone(), s.default.clone())).collect();
        let find = |name: &str| specs.iter().find(|s| s.name == name);
        let unknown = |name: &str, source: &str| Error::UnknownParam {
            name: name.to_string(),
            node: node.fully_qualified_name(),
            origin: source.to_string(),
            declared: specs.iter().map(|s| s.name.clone()).collect::<Vec<_>>().join(", "),
        };
        for source in &args.params {
            match source {
                ParamSource::Override { node: target, name, value } => {
                    if target.as_deref().is_some_and(|t| t != node.name && t != node.fully_qualified_name()) {
                        continue;
                    }
                    let origin = format!("-p {name}:={value}");
                    let spec = find(name).ok_or_else(|| unknown(name, &origin))?;
                    // Values are YAML, as in ROS (`-p rate:=20.0`, `-p tasks:="[a, b]"`).
                    let mut yaml: serde_norway::Value = serde_norway::from_str(value).unwrap_or(serde_norway::Value::String(value.clone()));
                    if matches!(spec.default, ParamValue::String(_))
                        && !matches!(yaml, serde_norway::Value::Sequence(_) | serde_norway::Value::Mapping(_))
                    {
                        // `-p variant:=` and `-p name:=true` on a string parameter mean the text itself.
                        yaml = serde_norway::Value::String(value.clone());
                    }
                    let parsed = ParamValue::from_yaml(&yaml, &spec.default).map_err(|r| param_error(spec, value, &origin, &r))?;
                    spec.check(&parsed).map_err(|r| param_error(spec, value, &origin, &r))?;
                    values.insert(name.clone(), parsed);
                }
                ParamSource::File(path) => {
                    for (name, yaml, specific) in read_params_file(path, node)? {
                        let origin = format!("--params-file {}", path.display());
                        let Some(spec) = find(&name) else {
                            if specific {
                                return Err(unknown(&name, &origin));
                            }
                            // `/**` sections are shared by many nodes: another node's parameter is not an error.
                            log::debug!("{}: ignoring '{name}' from {origin} (not a parameter of this node)", node.fully_qualified_name());
                            continue;
                        };
                        let shown = serde_norway::to_string(&yaml).unwrap_or_default().trim().to_string();
                        let parsed = ParamValue::from_yaml(&yaml, &spec.default).map_err(|r| param_error(spec, &shown, &origin, &r))?;
                        spec.check(&parsed).map_err(|r| param_error(spec, &shown, &origin, &r))?;
                        values.insert(name, parsed);
                    }
                }
            }
        }
        Ok(Params {
            specs: Arc::new(specs),
            values: Arc::new(RwLock::new(values)),
            changes: Arc::new(AtomicU64::new(0)),
            changed: Arc::new(tokio::sync::Notify::new()),
        })
    }

    /// The declarations.
    pub fn specs(&self) -> &[ParamSpec] {
        &self.specs
    }

    /// The current value of a declared parameter.
    ///
    /// # Panics
    /// If `name` was not declared: that is a bug in the node, not a user error.
    pub fn get(&self, name: &str) -> ParamValue {
        let values = self.values.read().unwrap_or_else(|e| e.into_inner());
        values.get(name).cloned().unwrap_or_else(|| panic!("parameter '{name}' was never declared"))
    }

    /// A snapshot of every value.
    pub fn snapshot(&self) -> BTreeMap<String, ParamValue> {
        self.values.read().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// A declared `bool`.
    pub fn bool(&self, name: &str) -> bool {
        match self.get(name) {
            ParamValue::Bool(v) => v,
            other => panic!("parameter '{name}' is {}, not bool", other.type_name()),
        }
    }
    /// A declared `integer`.
    pub fn int(&self, name: &str) -> i64 {
        match self.get(name) {
            ParamValue::Int(v) => v,
            other => panic!("parameter '{name}' is {}, not integer", other.type_name()),
        }
    }
    /// A declared `double`.
    pub fn double(&self, name: &str) -> f64 {
        match self.get(name) {
            ParamValue::Double(v) => v,
            other => panic!("parameter '{name}' is {}, not double", other.type_name()),
        }
    }
    /// A declared `string`.
    pub fn string(&self, name: &str) -> String {
        match self.get(name) {
            ParamValue::String(v) => v,
            other => panic!("parameter '{name}' is {}, not string", other.type_name()),
        }
    }
    /// A declared `string[]`.
    pub fn string_array(&self, name: &str) -> Vec<String> {
        match self.get(name) {
            ParamValue::StringArray(v) => v,
            other => panic!("parameter '{name}' is {}, not string array", other.type_name()),
        }
    }
    /// A declared `integer[]`.
    pub fn int_array(&self, name: &str) -> Vec<i64> {
        match self.get(name) {
            ParamValue::IntArray(v) => v,
            other => panic!("parameter '{name}' is {}, not integer array", other.type_name()),
        }
    }
    /// A declared `double[]`.
    pub fn double_array(&self, name: &str) -> Vec<f64> {
        match self.get(name) {
            ParamValue::DoubleArray(v) => v,
            other => panic!("parameter '{name}' is {}, not double array", other.type_name()),
        }
    }

    /// Validates a change requested at run time (`ros2 param set`); on success, applies it.
    pub fn try_set(&self, name: &str, value: ParamValue) -> std::result::Result<(), String> {
        let spec = self.specs.iter().find(|s| s.name == name).ok_or_else(|| format!("no parameter '{name}'"))?;
        if spec.read_only {
            return Err(format!("parameter '{name}' is read-only while the node runs; restart the node to change it"));
        }
        spec.check(&value)?;
        self.values.write().unwrap_or_else(|e| e.into_inner()).insert(name.to_string(), value);
        self.changes.fetch_add(1, Ordering::Release);
        self.changed.notify_one();
        Ok(())
    }

    /// Validates every change and, only if all pass, applies them under one lock (one change for
    /// [`Params::changes`]), so a reader never sees half of them.
    pub fn try_set_all(&self, changes: &[(String, ParamValue)]) -> std::result::Result<(), String> {
        for (name, value) in changes {
            let spec = self.specs.iter().find(|s| &s.name == name).ok_or_else(|| format!("no parameter '{name}'"))?;
            if spec.read_only {
                return Err(format!("parameter '{name}' is read-only while the node runs; restart the node to change it"));
            }
            spec.check(value)?;
        }
        let mut values = self.values.write().unwrap_or_else(|e| e.into_inner());
        for (name, value) in changes {
            values.insert(name.clone(), value.clone());
        }
        drop(values);
        self.changes.fetch_add(1, Ordering::Release);
        self.changed.notify_one();
        Ok(())
    }

    /// Resolves at the next accepted run-time change, so the node's loop, waiting on something
    /// else, takes a change up at once. One waiter is meant: a change made while it is not
    /// waiting (between its check of [`Params::changes`] and its next wait) is kept for that wait,
    /// which then resolves at once instead of missing it.
    pub async fn changed(&self) {
        self.changed.notified().await
    }

    /// How many run-time changes were accepted so far: a loop that caches values re-reads them
    /// when this moves.
    pub fn changes(&self) -> u64 {
        self.changes.load(Ordering::Acquire)
    }
}

/// Reads a ROS 2 parameter file and returns the parameters addressed to this node, each with
/// whether its section named the node specifically (rather than `/**`). Later sections win.
pub fn read_params_file(path: &Path, node: &NodeIdentity) -> Result<Vec<(String, serde_norway::Value, bool)>> {
    let file_error = |reason: String| Error::ParamsFile { path: path.to_path_buf(), reason };
    let text = std::fs::read_to_string(path).map_err(|e| file_error(format!("cannot read: {e}")))?;
    let doc: serde_norway::Value = serde_norway::from_str(&text).map_err(|e| file_error(format!("not valid YAML: {e}")))?;
    let top = match doc {
        serde_norway::Value::Mapping(m) => m,
        serde_norway::Value::Null => return Ok(Vec::new()),
        other => return Err(file_error(format!("expected a mapping of node names, found {}", describe_yaml(&other)))),
    };
    let mut out = Vec::new();
    for (key, section) in &top {
        let key = key.as_str().ok_or_else(|| file_error("node names must be strings".into()))?;
        let Some(specific) = file_key_matches(key, node) else { continue };
        let params = section
            .as_mapping()
            .and_then(|m| m.get("ros__parameters"))
            .ok_or_else(|| file_error(format!("section '{key}' has no 'ros__parameters' mapping")))?;
        let params = params.as_mapping().ok_or_else(|| file_error(format!("'{key}.ros__parameters' must be a mapping")))?;
        let mut flat = Vec::new();
        flatten("", params, &mut flat).map_err(file_error)?;
        out.extend(flat.into_iter().map(|(n, v)| (n, v, specific)));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> NodeIdentity {
        NodeIdentity { namespace: "/actor_1".into(), name: "sim".into() }
    }

    fn specs() -> Vec<ParamSpec> {
        vec![
            ParamSpec::double("rate_hz", 20.0, "control rate (Hz)").range(0.1, 1000.0),
            ParamSpec::int("seed", 0, "reset seed").range(0.0, 4294967295.0),
            ParamSpec::string("variant", "", "reset variant").choices(&["", "unstack_stack"]),
            ParamSpec::bool("auto_reset", true, "reset after the last step"),
            ParamSpec::string_array("tasks", &["reach"], "task list"),
        ]
    }

    fn resolve(args: &[&str]) -> Result<Params> {
        let (_, ros) = RosArgs::split(args.iter().copied()).unwrap();
        Params::resolve(specs(), &ros, &node())
    }

    #[test]
    fn overrides_apply_in_order_and_convert() {
        let p = resolve(&["--ros-args", "-p", "rate_hz:=3", "-p", "seed:=7", "-p", "tasks:=[a, b]", "-p", "rate_hz:=5.5"]).unwrap();
        assert_eq!(p.double("rate_hz"), 5.5);
        assert_eq!(p.int("seed"), 7);
        assert_eq!(p.string_array("tasks"), ["a", "b"]);
        assert!(p.bool("auto_reset"));
    }

    #[test]
    fn wrong_values_name_parameter_value_and_allowed() {
        let err = resolve(&["--ros-args", "-p", "rate_hz:=-3"]).unwrap_err().to_string();
        assert!(err.contains("rate_hz") && err.contains("-3") && err.contains("[0.1, 1000]"), "{err}");
        let err = resolve(&["--ros-args", "-p", "seed:=2.5"]).unwrap_err().to_string();
        assert!(err.contains("seed") && err.contains("expected integer"), "{err}");
        let err = resolve(&["--ros-args", "-p", "variant:=stack"]).unwrap_err().to_string();
        assert!(err.contains("not one of") && err.contains("unstack_stack"), "{err}");
        let err = resolve(&["--ros-args", "-p", "rate:=3"]).unwrap_err().to_string();
        assert!(err.contains("unknown parameter 'rate'") && err.contains("rate_hz"), "{err}");
        assert!(resolve(&["--ros-args", "-p", "policy:rate:=3"]).is_ok(), "a -p for another node is not ours");
    }

    #[test]
    fn params_files_use_the_ros2_layout() {
        let dir_scratch = lfgp_test_support::scratch("params");
        let dir = dir_scratch.path().to_path_buf();
        let file = dir.join("p.yaml");
        std::fs::write(
            &file,
            "/**:\n  ros__parameters:\n    rate_hz: 50.0\n    other_nodes_param: 1\n/actor_1/sim:\n  ros__parameters:\n    seed: 9\npolicy:\n  ros__parameters:\n    seed: 100\n",
        )
        .unwrap();
        let f = file.to_str().unwrap();
        let p = resolve(&["--ros-args", "--params-file", f]).unwrap();
        assert_eq!((p.double("rate_hz"), p.int("seed")), (50.0, 9));
        let p = resolve(&["--ros-args", "--params-file", f, "-p", "seed:=3"]).unwrap();
        assert_eq!(p.int("seed"), 3, "a later -p wins over an earlier file");

        std::fs::write(&file, "sim:\n  ros__parameters:\n    sead: 1\n").unwrap();
        let err = resolve(&["--ros-args", "--params-file", f]).unwrap_err().to_string();
        assert!(err.contains("unknown parameter 'sead'") && err.contains("p.yaml"), "{err}");
        std::fs::write(&file, "sim:\n  parameters:\n    seed: 1\n").unwrap();
        assert!(resolve(&["--ros-args", "--params-file", f]).unwrap_err().to_string().contains("ros__parameters"));
        std::fs::write(&file, "sim: [unclosed\n").unwrap();
        assert!(resolve(&["--ros-args", "--params-file", f]).unwrap_err().to_string().contains("not valid YAML"));
        let missing = dir.join("missing.yaml");
        let err = resolve(&["--ros-args", "--params-file", missing.to_str().unwrap()]).unwrap_err().to_string();
        assert!(err.contains("missing.yaml") && err.contains("cannot read"), "{err}");
    }

    #[test]
    fn runtime_changes_are_validated() {
        let specs = vec![ParamSpec::double("gain", 1.0, "gain").range(0.0, 2.0).dynamic(), ParamSpec::int("fixed", 1, "fixed")];
        let p = Params::resolve(specs, &RosArgs::default(), &node()).unwrap();
        assert!(p.try_set("gain", ParamValue::Double(1.5)).is_ok());
        assert_eq!(p.double("gain"), 1.5);
        assert!(p.try_set("gain", ParamValue::Double(3.0)).is_err());
        assert!(p.try_set("gain", ParamValue::Int(1)).is_err());
        assert!(p.try_set("fixed", ParamValue::Int(2)).unwrap_err().contains("read-only"));
        assert_eq!(p.changes(), 1, "refused changes do not count");

        // All or nothing: one refused value leaves every value as it was.
        let both = [("gain".to_string(), ParamValue::Double(0.5)), ("fixed".to_string(), ParamValue::Int(2))];
        assert!(p.try_set_all(&both).is_err());
        assert_eq!((p.double("gain"), p.int("fixed"), p.changes()), (1.5, 1, 1));
        assert!(p.try_set_all(&both[..1]).is_ok());
        assert_eq!((p.double("gain"), p.changes()), (0.5, 2));

        // A change made while the loop is not waiting wakes its next wait at once.
        let runtime = tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap();
        runtime.block_on(async {
            p.try_set("gain", ParamValue::Double(0.7)).unwrap();
            tokio::time::timeout(std::time::Duration::from_secs(1), p.changed()).await.expect("the change before the wait was missed");
        });
    }

    /// A YAML value in a form that depends on nothing but its meaning.
    fn canonical(v: &serde_norway::Value) -> String {
        use serde_norway::Value as Y;
        match v {
            Y::Null => "null".into(),
            Y::Bool(b) => b.to_string(),
            Y::Number(n) => format!("number {n}"),
            Y::String(s) => format!("{s:?}"),
            Y::Sequence(items) => format!("[{}]", items.iter().map(canonical).collect::<Vec<_>>().join(", ")),
            Y::Mapping(m) => {
                format!("{{{}}}", m.iter().map(|(k, v)| format!("{}: {}", canonical(k), canonical(v))).collect::<Vec<_>>().join(", "))
            }
            Y::Tagged(t) => format!("!{} {}", t.tag, canonical(&t.value)),
        }
    }

    /// Every shipped params file means what it has always meant: the parameters each node reads
    /// from it (the reference file was written by the YAML library the files were first read
    /// with), whatever YAML library reads them now.
    #[test]
    fn shipped_params_files_keep_their_meaning() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let mut files: Vec<_> = ["params", "params/laptop"]
            .iter()
            .flat_map(|dir| std::fs::read_dir(root.join(dir)).unwrap())
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
            .collect();
        files.sort();
        let mut text = String::new();
        for file in &files {
            for name in ["learner", "sim", "policy", "launch"] {
                let node = NodeIdentity { namespace: "/actor_1".into(), name: name.into() };
                for (param, value, specific) in read_params_file(file, &node).unwrap() {
                    let file = file.strip_prefix(root.join("params")).unwrap().display();
                    text += &format!("{file} {name} {param} = {}{}\n", canonical(&value), if specific { " (named)" } else { "" });
                }
            }
        }
        let reference = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/params_meaning.txt");
        if std::env::var_os("LFGP_WRITE_REFERENCE_FILES").is_some() {
            std::fs::write(&reference, &text).unwrap();
        }
        assert_eq!(text, std::fs::read_to_string(&reference).unwrap(), "the parameters read from params/ changed");
        assert!(text.lines().count() > 500, "{} parameters", text.lines().count());
    }
}
