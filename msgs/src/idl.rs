//! A parser for ROS 2 `.msg` and `.srv` interface definitions.
//!
//! This file is compiled twice: by `build.rs`, which generates the Rust types from the parsed
//! definitions, and into the library, which derives schemas and type hashes from the very same
//! parse. It therefore uses nothing but `std`.

use std::fmt;

/// A primitive ROS 2 field type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Primitive {
    /// `bool`
    Bool,
    /// `byte` (IDL `octet`)
    Byte,
    /// `char` (IDL `uint8`)
    Char,
    /// `int8`
    Int8,
    /// `uint8`
    Uint8,
    /// `int16`
    Int16,
    /// `uint16`
    Uint16,
    /// `int32`
    Int32,
    /// `uint32`
    Uint32,
    /// `int64`
    Int64,
    /// `uint64`
    Uint64,
    /// `float32`
    Float32,
    /// `float64`
    Float64,
}

impl Primitive {
    /// Parses a `.msg` primitive type name.
    pub fn from_msg_name(name: &str) -> Option<Primitive> {
        Some(match name {
            "bool" => Primitive::Bool,
            "byte" => Primitive::Byte,
            "char" => Primitive::Char,
            "int8" => Primitive::Int8,
            "uint8" => Primitive::Uint8,
            "int16" => Primitive::Int16,
            "uint16" => Primitive::Uint16,
            "int32" => Primitive::Int32,
            "uint32" => Primitive::Uint32,
            "int64" => Primitive::Int64,
            "uint64" => Primitive::Uint64,
            "float32" => Primitive::Float32,
            "float64" => Primitive::Float64,
            _ => return None,
        })
    }

    /// The name used in `.msg` files.
    pub fn msg_name(self) -> &'static str {
        match self {
            Primitive::Bool => "bool",
            Primitive::Byte => "byte",
            Primitive::Char => "char",
            Primitive::Int8 => "int8",
            Primitive::Uint8 => "uint8",
            Primitive::Int16 => "int16",
            Primitive::Uint16 => "uint16",
            Primitive::Int32 => "int32",
            Primitive::Uint32 => "uint32",
            Primitive::Int64 => "int64",
            Primitive::Uint64 => "uint64",
            Primitive::Float32 => "float32",
            Primitive::Float64 => "float64",
        }
    }

    /// The Rust type the generator maps it to.
    pub fn rust_name(self) -> &'static str {
        match self {
            Primitive::Bool => "bool",
            Primitive::Byte | Primitive::Char | Primitive::Uint8 => "u8",
            Primitive::Int8 => "i8",
            Primitive::Int16 => "i16",
            Primitive::Uint16 => "u16",
            Primitive::Int32 => "i32",
            Primitive::Uint32 => "u32",
            Primitive::Int64 => "i64",
            Primitive::Uint64 => "u64",
            Primitive::Float32 => "f32",
            Primitive::Float64 => "f64",
        }
    }

    /// The `type_description_interfaces/FieldType` id of the scalar type (REP 2011).
    /// `char` maps to IDL `uint8` and `byte` to IDL `octet`, as `rosidl_adapter` does.
    pub fn type_id(self) -> u8 {
        match self {
            Primitive::Int8 => 2,
            Primitive::Uint8 | Primitive::Char => 3,
            Primitive::Int16 => 4,
            Primitive::Uint16 => 5,
            Primitive::Int32 => 6,
            Primitive::Uint32 => 7,
            Primitive::Int64 => 8,
            Primitive::Uint64 => 9,
            Primitive::Float32 => 10,
            Primitive::Float64 => 11,
            Primitive::Bool => 15,
            Primitive::Byte => 16,
        }
    }
}

/// The element type of a field, before any array suffix.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum BaseType {
    /// A primitive number or bool.
    Primitive(Primitive),
    /// `string` or `string<=N`.
    String {
        /// The bound of a bounded string.
        bound: Option<u32>,
    },
    /// `wstring` or `wstring<=N` (parsed so hashes of foreign types work; no Rust type is generated).
    WString {
        /// The bound of a bounded wide string.
        bound: Option<u32>,
    },
    /// Another message, resolved to its package (`pkg/Name`).
    Nested {
        /// The package that defines it.
        package: String,
        /// Its name.
        name: String,
    },
}

/// How a field repeats its base type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ArrayKind {
    /// A single value.
    Single,
    /// `T[N]`: exactly N values, no length on the wire.
    Fixed(u32),
    /// `T[<=N]`: at most N values, length on the wire.
    Bounded(u32),
    /// `T[]`: any number of values, length on the wire.
    Unbounded,
}

/// A field's full type.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct FieldType {
    /// The element type.
    pub base: BaseType,
    /// The repetition.
    pub array: ArrayKind,
}

/// One field of a message.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    /// Field name, as written.
    pub name: String,
    /// Field type.
    pub ty: FieldType,
    /// The default value's literal text, if the definition gives one.
    pub default: Option<String>,
}

/// One constant of a message.
#[derive(Clone, Debug, PartialEq)]
pub struct Constant {
    /// Constant name (upper case by convention).
    pub name: String,
    /// Constant type (primitive or string).
    pub ty: BaseType,
    /// The value's literal text.
    pub value: String,
}

/// A parsed message definition.
#[derive(Clone, Debug, PartialEq)]
pub struct MessageSpec {
    /// The package, e.g. `lfgp_msgs`.
    pub package: String,
    /// The interface kind folder: `msg`, or `srv` for service requests and responses.
    pub kind: String,
    /// The message name, e.g. `Observation` or `ResetEnv_Request`.
    pub name: String,
    /// Fields in wire order.
    pub fields: Vec<Field>,
    /// Constants in definition order.
    pub constants: Vec<Constant>,
    /// The exact definition text the spec was parsed from.
    pub text: String,
}

impl MessageSpec {
    /// `pkg/kind/Name`, the full ROS 2 type name.
    pub fn full_name(&self) -> String {
        format!("{}/{}/{}", self.package, self.kind, self.name)
    }
}

/// A parsed service definition.
#[derive(Clone, Debug, PartialEq)]
pub struct ServiceSpec {
    /// The package.
    pub package: String,
    /// The service name, e.g. `ResetEnv`.
    pub name: String,
    /// `<Name>_Request`.
    pub request: MessageSpec,
    /// `<Name>_Response`.
    pub response: MessageSpec,
}

/// An error in an interface definition, with the line it was found on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseError {
    /// `pkg/kind/Name` of the definition.
    pub type_name: String,
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} line {}: {}", self.type_name, self.line, self.message)
    }
}

impl std::error::Error for ParseError {}

fn is_valid_field_name(name: &str) -> bool {
    // rosidl: lower case letter first, then lower case, digits and single underscores, no trailing underscore.
    let mut chars = name.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_lowercase())
        && name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !name.ends_with('_')
        && !name.contains("__")
}

fn is_valid_constant_name(name: &str) -> bool {
    let mut chars = name.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_uppercase())
        && name.chars().all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
}

fn is_valid_type_name(name: &str) -> bool {
    let mut chars = name.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_uppercase()) && name.chars().all(|c| c.is_ascii_alphanumeric())
}

/// Removes a `#` comment, unless the `#` is inside a quoted string literal.
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == '"' || c == '\'' => quote = Some(c),
            None if c == '#' => return &line[..i],
            None => {}
        }
    }
    line
}

fn parse_u32(text: &str) -> Option<u32> {
    text.trim().parse::<u32>().ok()
}

fn parse_base_type(text: &str, package: &str) -> Result<BaseType, String> {
    if let Some(p) = Primitive::from_msg_name(text) {
        return Ok(BaseType::Primitive(p));
    }
    for (prefix, wide) in [("string", false), ("wstring", true)] {
        if let Some(rest) = text.strip_prefix(prefix) {
            let bound = if rest.is_empty() {
                None
            } else if let Some(n) = rest.strip_prefix("<=") {
                Some(parse_u32(n).ok_or_else(|| format!("bad string bound in '{text}'"))?)
            } else {
                continue;
            };
            return Ok(if wide { BaseType::WString { bound } } else { BaseType::String { bound } });
        }
    }
    let parts: Vec<&str> = text.split('/').collect();
    let (pkg, name) = match parts.as_slice() {
        [name] => (package, *name),
        [pkg, name] => (*pkg, *name),
        [pkg, "msg", name] => (*pkg, *name),
        _ => return Err(format!("unknown type '{text}'")),
    };
    if pkg.is_empty() || !is_valid_type_name(name) {
        return Err(format!("unknown type '{text}'"));
    }
    Ok(BaseType::Nested { package: pkg.to_string(), name: name.to_string() })
}

fn parse_field_type(text: &str, package: &str) -> Result<FieldType, String> {
    let (base_text, array) = match text.find('[') {
        None => (text, ArrayKind::Single),
        Some(open) => {
            let inner = text[open + 1..].strip_suffix(']').ok_or_else(|| format!("unterminated array in '{text}'"))?;
            let array = if inner.is_empty() {
                ArrayKind::Unbounded
            } else if let Some(n) = inner.strip_prefix("<=") {
                ArrayKind::Bounded(parse_u32(n).ok_or_else(|| format!("bad array bound in '{text}'"))?)
            } else {
                ArrayKind::Fixed(parse_u32(inner).ok_or_else(|| format!("bad array size in '{text}'"))?)
            };
            (&text[..open], array)
        }
    };
    Ok(FieldType { base: parse_base_type(base_text, package)?, array })
}

/// Parses the text of one `.msg` file (or one half of a `.srv` file).
pub fn parse_message(package: &str, kind: &str, name: &str, text: &str) -> Result<MessageSpec, ParseError> {
    let type_name = format!("{package}/{kind}/{name}");
    let mut spec = MessageSpec {
        package: package.to_string(),
        kind: kind.to_string(),
        name: name.to_string(),
        fields: Vec::new(),
        constants: Vec::new(),
        text: text.to_string(),
    };
    for (index, raw) in text.lines().enumerate() {
        let err = |message: String| ParseError { type_name: type_name.clone(), line: index + 1, message };
        let line = strip_comment(raw).trim();
        if line.is_empty() {
            continue;
        }
        let (type_text, rest) =
            line.split_once(char::is_whitespace).ok_or_else(|| err(format!("expected '<type> <name>', found '{line}'")))?;
        let rest = rest.trim_start();
        let ty = parse_field_type(type_text, package).map_err(err)?;
        // A constant is `TYPE NAME=VALUE`; the name may be followed by spaces before '='.
        let name_end = rest.find(|c: char| c.is_whitespace() || c == '=').unwrap_or(rest.len());
        let member = &rest[..name_end];
        let after = rest[name_end..].trim_start();
        if let Some(value) = after.strip_prefix('=') {
            if ty.array != ArrayKind::Single || matches!(ty.base, BaseType::Nested { .. }) {
                return Err(err(format!("constant '{member}' must have a primitive or string type")));
            }
            if !is_valid_constant_name(member) {
                return Err(err(format!("invalid constant name '{member}'")));
            }
            spec.constants.push(Constant { name: member.to_string(), ty: ty.base, value: value.trim().to_string() });
        } else {
            if !is_valid_field_name(member) {
                return Err(err(format!("invalid field name '{member}'")));
            }
            if spec.fields.iter().any(|f| f.name == member) {
                return Err(err(format!("duplicate field '{member}'")));
            }
            let default = if after.is_empty() { None } else { Some(after.to_string()) };
            spec.fields.push(Field { name: member.to_string(), ty, default });
        }
    }
    Ok(spec)
}

/// Parses the text of one `.srv` file: request fields, a `---` line, response fields.
pub fn parse_service(package: &str, name: &str, text: &str) -> Result<ServiceSpec, ParseError> {
    let lines: Vec<&str> = text.lines().collect();
    let separators: Vec<usize> = lines.iter().enumerate().filter(|(_, l)| l.trim() == "---").map(|(i, _)| i).collect();
    let split = match separators.as_slice() {
        [one] => *one,
        _ => {
            return Err(ParseError {
                type_name: format!("{package}/srv/{name}"),
                line: separators.get(1).map_or(lines.len(), |i| i + 1),
                message: format!("a service needs exactly one '---' line, found {}", separators.len()),
            });
        }
    };
    let request_text = lines[..split].iter().map(|l| format!("{l}\n")).collect::<String>();
    let response_text = lines[split + 1..].iter().map(|l| format!("{l}\n")).collect::<String>();
    let request = parse_message(package, "srv", &format!("{name}_Request"), &request_text)?;
    let response = parse_message(package, "srv", &format!("{name}_Response"), &response_text).map_err(|mut e| {
        e.line += split + 1;
        e
    })?;
    Ok(ServiceSpec { package: package.to_string(), name: name.to_string(), request, response })
}

impl fmt::Display for FieldType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.base {
            BaseType::Primitive(p) => f.write_str(p.msg_name())?,
            BaseType::String { bound: None } => f.write_str("string")?,
            BaseType::String { bound: Some(n) } => write!(f, "string<={n}")?,
            BaseType::WString { bound: None } => f.write_str("wstring")?,
            BaseType::WString { bound: Some(n) } => write!(f, "wstring<={n}")?,
            BaseType::Nested { package, name } => write!(f, "{package}/{name}")?,
        }
        match self.array {
            ArrayKind::Single => Ok(()),
            ArrayKind::Fixed(n) => write!(f, "[{n}]"),
            ArrayKind::Bounded(n) => write!(f, "[<={n}]"),
            ArrayKind::Unbounded => f.write_str("[]"),
        }
    }
}
