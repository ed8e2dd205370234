//! Generates the Rust types of every interface from its `.msg` / `.srv` file.
//!
//! The `.msg` files are the single source of truth: field names, types, array bounds, order,
//! constants and defaults all come from them. Own interfaces live in `msg/` and `srv/`; the
//! standard Jazzy types the suite uses live in `std/<package>/msg/`.

#[path = "src/idl.rs"]
#[allow(dead_code)]
mod idl;

use idl::{ArrayKind, BaseType, Field, MessageSpec, Primitive};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const OWN_PACKAGE: &str = "lfgp_msgs";

struct Source {
    spec: MessageSpec,
    path: PathBuf,
}

fn sorted_files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(entries) => entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == ext)).collect(),
        Err(_) => Vec::new(),
    };
    files.sort();
    files
}

fn stem(path: &Path) -> String {
    path.file_stem().expect("file name").to_string_lossy().into_owned()
}

fn read(path: &Path) -> String {
    println!("cargo:rerun-if-changed={}", path.display());
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

fn or_die<T>(r: Result<T, idl::ParseError>) -> T {
    r.unwrap_or_else(|e| panic!("invalid interface definition: {e}"))
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "else", "enum", "extern", "false", "fn", "for", "if", "impl", "in", "let", "loop", "match", "mod",
    "move", "mut", "pub", "ref", "return", "static", "struct", "trait", "true", "type", "unsafe", "use", "where", "while", "async",
    "await", "dyn", "abstract", "become", "box", "do", "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield",
    "try", "gen",
];

fn rust_field_name(name: &str) -> (String, Option<&str>) {
    if matches!(name, "self" | "super" | "crate") {
        (format!("{name}_"), Some(name))
    } else if RUST_KEYWORDS.contains(&name) {
        (format!("r#{name}"), None)
    } else {
        (name.to_string(), None)
    }
}

/// The Rust struct name for a ROS message name (`ResetEnv_Request` → `ResetEnvRequest`).
fn rust_type_name(name: &str) -> String {
    name.replace('_', "")
}

fn module_path(package: &str, kind: &str) -> String {
    if package == OWN_PACKAGE { format!("crate::{kind}") } else { format!("crate::{package}::{kind}") }
}

fn rust_base_type(base: &BaseType, known: &BTreeMap<String, &Source>) -> String {
    match base {
        BaseType::Primitive(p) => p.rust_name().to_string(),
        BaseType::String { .. } => "::std::string::String".to_string(),
        BaseType::WString { .. } => panic!("wstring fields are not supported by the generator"),
        BaseType::Nested { package, name } => {
            let key = format!("{package}/msg/{name}");
            assert!(known.contains_key(&key), "unknown nested type {key}: add its .msg file under std/");
            format!("{}::{}", module_path(package, "msg"), rust_type_name(name))
        }
    }
}

fn is_byte_like(base: &BaseType) -> bool {
    matches!(base, BaseType::Primitive(Primitive::Uint8 | Primitive::Byte | Primitive::Char))
}

fn rust_literal(base: &BaseType, text: &str, what: &str) -> String {
    match base {
        BaseType::Primitive(Primitive::Bool) => match text {
            "true" | "True" | "1" => "true".into(),
            "false" | "False" | "0" => "false".into(),
            _ => panic!("{what}: bad bool literal '{text}'"),
        },
        BaseType::Primitive(p @ (Primitive::Float32 | Primitive::Float64)) => {
            let v: f64 = text.parse().unwrap_or_else(|_| panic!("{what}: bad float literal '{text}'"));
            format!("{v:?}_{}", p.rust_name())
        }
        BaseType::Primitive(p) => {
            let v: i128 = text.parse().unwrap_or_else(|_| panic!("{what}: bad integer literal '{text}'"));
            format!("{v}_{}", p.rust_name())
        }
        BaseType::String { .. } => {
            let unquoted = text
                .strip_prefix('"')
                .and_then(|t| t.strip_suffix('"'))
                .or_else(|| text.strip_prefix('\'').and_then(|t| t.strip_suffix('\'')))
                .unwrap_or(text);
            format!("{unquoted:?}")
        }
        _ => panic!("{what}: unsupported literal type"),
    }
}

fn field_decl(field: &Field, known: &BTreeMap<String, &Source>, out: &mut String) {
    let base = rust_base_type(&field.ty.base, known);
    let (name, rename) = rust_field_name(&field.name);
    if let Some(original) = rename {
        writeln!(out, "    #[serde(rename = \"{original}\")]").unwrap();
    }
    let ty = match field.ty.array {
        ArrayKind::Single => base,
        ArrayKind::Fixed(n) => {
            if n > 32 {
                writeln!(out, "    #[serde(with = \"::serde_big_array::BigArray\")]").unwrap();
            }
            format!("[{base}; {n}]")
        }
        ArrayKind::Bounded(_) | ArrayKind::Unbounded => {
            if is_byte_like(&field.ty.base) {
                writeln!(out, "    #[serde(with = \"::serde_bytes\")]").unwrap();
            }
            format!("::std::vec::Vec<{base}>")
        }
    };
    writeln!(out, "    pub {name}: {ty},").unwrap();
}

fn field_default(field: &Field, what: &str) -> String {
    match (&field.default, field.ty.array) {
        (None, ArrayKind::Single) => "::std::default::Default::default()".into(),
        (None, ArrayKind::Fixed(_)) => "::std::array::from_fn(|_| ::std::default::Default::default())".into(),
        (None, _) => "::std::vec::Vec::new()".into(),
        (Some(text), ArrayKind::Single) => {
            let lit = rust_literal(&field.ty.base, text, what);
            if matches!(field.ty.base, BaseType::String { .. }) { format!("::std::string::String::from({lit})") } else { lit }
        }
        (Some(text), array) => {
            let inner = text
                .trim()
                .strip_prefix('[')
                .and_then(|t| t.strip_suffix(']'))
                .unwrap_or_else(|| panic!("{what}: array default must be [..]"));
            let items: Vec<String> = inner
                .split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(|item| {
                    let lit = rust_literal(&field.ty.base, item, what);
                    if matches!(field.ty.base, BaseType::String { .. }) { format!("::std::string::String::from({lit})") } else { lit }
                })
                .collect();
            match array {
                ArrayKind::Fixed(_) => format!("[{}]", items.join(", ")),
                _ => format!("::std::vec![{}]", items.join(", ")),
            }
        }
    }
}

fn constant_decl(c: &idl::Constant, what: &str) -> String {
    let ty = match &c.ty {
        BaseType::String { .. } => "&'static str".to_string(),
        BaseType::Primitive(p) => p.rust_name().to_string(),
        _ => unreachable!("constants are primitive or string"),
    };
    format!("    pub const {}: {ty} = {};\n", c.name, rust_literal(&c.ty, &c.value, what))
}

fn doc_lines(text: &str, out: &mut String, indent: &str) {
    writeln!(out, "{indent}/// ```text").unwrap();
    for line in text.lines() {
        writeln!(out, "{indent}/// {line}").unwrap();
    }
    writeln!(out, "{indent}/// ```").unwrap();
}

fn generate_struct(source: &Source, known: &BTreeMap<String, &Source>, out: &mut String) {
    let spec = &source.spec;
    let full = spec.full_name();
    let rust_name = rust_type_name(&spec.name);
    writeln!(out, "/// `{full}`, generated from its definition:").unwrap();
    writeln!(out, "///").unwrap();
    doc_lines(&spec.text, out, "");
    writeln!(out, "#[derive(Clone, Debug, PartialEq, ::serde::Serialize, ::serde::Deserialize)]").unwrap();
    if spec.fields.is_empty() {
        // rosidl gives an empty message one uint8 member so that every type has a non-zero size.
        writeln!(out, "pub struct {rust_name} {{\n    pub structure_needs_at_least_one_member: u8,\n}}").unwrap();
    } else {
        writeln!(out, "pub struct {rust_name} {{").unwrap();
        for field in &spec.fields {
            field_decl(field, known, out);
        }
        writeln!(out, "}}").unwrap();
    }
    writeln!(out, "impl ::std::default::Default for {rust_name} {{\n    fn default() -> Self {{\n        Self {{").unwrap();
    if spec.fields.is_empty() {
        writeln!(out, "            structure_needs_at_least_one_member: 0,").unwrap();
    }
    for field in &spec.fields {
        let (name, _) = rust_field_name(&field.name);
        writeln!(out, "            {name}: {},", field_default(field, &format!("{full}.{}", field.name))).unwrap();
    }
    writeln!(out, "        }}\n    }}\n}}").unwrap();
    if !spec.constants.is_empty() {
        writeln!(out, "impl {rust_name} {{").unwrap();
        for c in &spec.constants {
            out.push_str(&constant_decl(c, &format!("{full}.{}", c.name)));
        }
        writeln!(out, "}}").unwrap();
    }
    writeln!(out, "impl crate::RosMessage for {rust_name} {{\n    const TYPE_NAME: &'static str = \"{full}\";\n}}").unwrap();
    writeln!(out, "#[cfg(feature = \"ros2\")]\nimpl ::ros2_client::Message for {rust_name} {{}}\n").unwrap();
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    println!("cargo:rerun-if-changed=src/idl.rs");
    for dir in ["msg", "srv", "std"] {
        println!("cargo:rerun-if-changed={}", root.join(dir).display());
    }

    // Every message, keyed by `pkg/kind/Name`, and the services.
    let mut sources: Vec<Source> = Vec::new();
    let mut services: Vec<idl::ServiceSpec> = Vec::new();
    for path in sorted_files(&root.join("msg"), "msg") {
        let spec = or_die(idl::parse_message(OWN_PACKAGE, "msg", &stem(&path), &read(&path)));
        sources.push(Source { spec, path });
    }
    for path in sorted_files(&root.join("srv"), "srv") {
        let srv = or_die(idl::parse_service(OWN_PACKAGE, &stem(&path), &read(&path)));
        sources.push(Source { spec: srv.request.clone(), path: path.clone() });
        sources.push(Source { spec: srv.response.clone(), path });
        services.push(srv);
    }
    let mut std_packages: Vec<PathBuf> = std::fs::read_dir(root.join("std"))
        .expect("msgs/std exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    std_packages.sort();
    for package_dir in &std_packages {
        let package = package_dir.file_name().unwrap().to_string_lossy().into_owned();
        for path in sorted_files(&package_dir.join("msg"), "msg") {
            let spec = or_die(idl::parse_message(&package, "msg", &stem(&path), &read(&path)));
            sources.push(Source { spec, path });
        }
    }
    let known: BTreeMap<String, &Source> = sources.iter().map(|s| (s.spec.full_name(), s)).collect();

    // Group by module.
    let mut modules: BTreeMap<(String, String), Vec<&Source>> = BTreeMap::new();
    for source in &sources {
        modules.entry((source.spec.package.clone(), source.spec.kind.clone())).or_default().push(source);
    }

    let mut out = String::new();
    writeln!(out, "// @generated by msgs/build.rs from the .msg/.srv files. Do not edit.\n").unwrap();
    let mut packages: BTreeMap<String, Vec<(String, &Vec<&Source>)>> = BTreeMap::new();
    for ((package, kind), list) in &modules {
        packages.entry(package.clone()).or_default().push((kind.clone(), list));
    }
    for (package, kinds) in &packages {
        let own = package == OWN_PACKAGE;
        if !own {
            writeln!(out, "/// The `{package}` interfaces (ROS 2 Jazzy definitions).\npub mod {package} {{").unwrap();
        }
        for (kind, list) in kinds {
            let what = if kind == "msg" { "Messages" } else { "Service requests, responses and service types" };
            writeln!(out, "/// {what} of `{package}`.\npub mod {kind} {{").unwrap();
            for source in list.iter() {
                generate_struct(source, &known, &mut out);
            }
            if kind == "srv" {
                for srv in services.iter().filter(|s| &s.package == package) {
                    let n = &srv.name;
                    writeln!(
                        out,
                        "/// The `{package}/srv/{n}` service type.\n#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]\npub struct {n};"
                    )
                    .unwrap();
                    writeln!(out, "impl crate::RosService for {n} {{\n    type Request = {n}Request;\n    type Response = {n}Response;\n    const TYPE_NAME: &'static str = \"{package}/srv/{n}\";\n}}\n").unwrap();
                }
            }
            writeln!(out, "}}").unwrap();
        }
        if !own {
            writeln!(out, "}}").unwrap();
        }
    }

    // The definition registry: every type's source text, for schemas and type hashes.
    writeln!(out, "/// Every interface definition compiled into this crate, in `pkg/kind/Name` order.").unwrap();
    writeln!(out, "pub static DEFINITIONS: &[crate::Definition] = &[").unwrap();
    for (full, source) in &known {
        let spec = &source.spec;
        let rel = source.path.strip_prefix(&root).unwrap().display().to_string();
        writeln!(
            out,
            "    crate::Definition {{ package: {:?}, kind: {:?}, name: {:?}, source_file: {rel:?}, text: {:?} }}, // {full}",
            spec.package, spec.kind, spec.name, spec.text
        )
        .unwrap();
    }
    writeln!(out, "];").unwrap();
    writeln!(out, "/// Every service compiled into this crate: (`pkg/srv/Name`, request, response).").unwrap();
    writeln!(out, "pub static SERVICES: &[(&str, &str, &str)] = &[").unwrap();
    for srv in &services {
        writeln!(
            out,
            "    ({:?}, {:?}, {:?}),",
            format!("{}/srv/{}", srv.package, srv.name),
            srv.request.full_name(),
            srv.response.full_name()
        )
        .unwrap();
    }
    writeln!(out, "];").unwrap();

    let dest = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("generated.rs");
    std::fs::write(&dest, out).expect("write generated.rs");
}
