//! `msgs/` must stay a valid ROS 2 interface package that `colcon build` accepts: package.xml
//! declares the rosidl group and dependencies, CMakeLists.txt lists exactly the interface files
//! that exist, and every file parses.

use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn interface_files() -> Vec<String> {
    let mut files = Vec::new();
    for (dir, ext) in [("msg", "msg"), ("srv", "srv")] {
        for entry in std::fs::read_dir(root().join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == ext) {
                files.push(format!("{dir}/{}", path.file_name().unwrap().to_string_lossy()));
            }
        }
    }
    files.sort();
    files
}

#[test]
fn cmakelists_lists_exactly_the_interface_files() {
    let cmake = std::fs::read_to_string(root().join("CMakeLists.txt")).unwrap();
    let start = cmake.find("rosidl_generate_interfaces(${PROJECT_NAME}").expect("rosidl_generate_interfaces call");
    let call = &cmake[start..start + cmake[start..].find(')').unwrap()];
    let mut listed: Vec<String> = call.split('"').skip(1).step_by(2).map(str::to_string).collect();
    listed.sort();
    assert_eq!(listed, interface_files());
    assert!(call.contains("DEPENDENCIES std_msgs"));
    for needed in [
        "find_package(ament_cmake REQUIRED)",
        "find_package(rosidl_default_generators REQUIRED)",
        "find_package(std_msgs REQUIRED)",
        "ament_package()",
    ] {
        assert!(cmake.contains(needed), "CMakeLists.txt lacks {needed}");
    }
}

#[test]
fn package_xml_declares_an_interface_package() {
    let xml = std::fs::read_to_string(root().join("package.xml")).unwrap();
    for needed in [
        "<package format=\"3\">",
        "<name>lfgp_msgs</name>",
        "<buildtool_depend>rosidl_default_generators</buildtool_depend>",
        "<depend>std_msgs</depend>",
        "<exec_depend>rosidl_default_runtime</exec_depend>",
        "<member_of_group>rosidl_interface_packages</member_of_group>",
        "<build_type>ament_cmake</build_type>",
    ] {
        assert!(xml.contains(needed), "package.xml lacks {needed}");
    }
    // Every non-builtin package used by a field must be a declared dependency.
    for file in interface_files() {
        let text = std::fs::read_to_string(root().join(&file)).unwrap();
        for line in text.lines() {
            let ty = line.split('#').next().unwrap().split_whitespace().next().unwrap_or("");
            if let Some((pkg, _)) = ty.split_once('/') {
                assert!(pkg == "lfgp_msgs" || xml.contains(&format!("<depend>{pkg}</depend>")), "{file} uses {pkg}, not in package.xml");
            }
        }
    }
}

#[test]
fn every_interface_file_is_compiled_in() {
    let compiled: Vec<String> = lfgp_msgs::DEFINITIONS.iter().map(|d| d.source_file.to_string()).collect();
    for file in interface_files() {
        assert!(compiled.contains(&file), "{file} is not in the registry");
    }
    assert_eq!(lfgp_msgs::SERVICES, &[("lfgp_msgs/srv/ResetEnv", "lfgp_msgs/srv/ResetEnv_Request", "lfgp_msgs/srv/ResetEnv_Response")]);
}

#[test]
fn parser_rejects_what_rosidl_rejects() {
    use lfgp_msgs::idl::{parse_message, parse_service};
    for bad in ["float32 Bad", "float32", "foo/bar/baz/Qux x", "float32[x] a", "int32 lower=1", "int32 a\nint32 a", "float32 trailing_"] {
        assert!(parse_message("p", "msg", "M", bad).is_err(), "accepted: {bad}");
    }
    let err = parse_message("p", "msg", "M", "int32 ok\n\nbad line here x").unwrap_err();
    assert_eq!(err.line, 3);
    assert!(parse_service("p", "S", "int32 a\n").is_err());
    assert!(parse_service("p", "S", "int32 a\n---\n---\n").is_err());
}
