//! CDR bytes and ros2msg schemas must be what ROS 2 Jazzy RMWs and rosbag2 produce.
//! Expected bytes are written out by hand here from the CDR rules (XCDR1, little endian,
//! alignment from the byte after the 4-byte encapsulation header, no trailing padding).

use lfgp_msgs::builtin_interfaces::msg::Time;
use lfgp_msgs::msg::{Command, Observation, StepId};
use lfgp_msgs::std_msgs::msg::{Header, String as StringMsg};
use lfgp_msgs::{RosMessage, cdr, schema};

fn cdr_string(out: &mut Vec<u8>, s: &str) {
    while !(out.len() - 4).is_multiple_of(4) {
        out.push(0);
    }
    out.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
    out.push(0);
}

fn align(out: &mut Vec<u8>, n: usize) {
    while !(out.len() - 4).is_multiple_of(n) {
        out.push(0);
    }
}

fn sample_observation() -> Observation {
    let mut state = [0f32; 59];
    for (i, v) in state.iter_mut().enumerate() {
        *v = i as f32 * 0.25 - 3.0;
    }
    Observation {
        header: Header { stamp: Time { sec: 1_797_217_087, nanosec: 641_923_006 }, frame_id: "base_link".into() },
        id: StepId { env: "/lfgp".into(), episode: 7, step: 359 },
        state,
        truncated: true,
    }
}

#[test]
fn observation_cdr_bytes_follow_the_msg_layout() {
    let obs = sample_observation();
    let mut expected = vec![0, 1, 0, 0];
    expected.extend_from_slice(&obs.header.stamp.sec.to_le_bytes());
    expected.extend_from_slice(&obs.header.stamp.nanosec.to_le_bytes());
    cdr_string(&mut expected, "base_link");
    cdr_string(&mut expected, "/lfgp");
    align(&mut expected, 8);
    expected.extend_from_slice(&7u64.to_le_bytes());
    expected.extend_from_slice(&359u32.to_le_bytes());
    for v in obs.state {
        expected.extend_from_slice(&v.to_le_bytes());
    }
    expected.push(1);
    let bytes = cdr::to_bytes(&obs).unwrap();
    assert_eq!(bytes, expected);
    assert_eq!(cdr::from_bytes::<Observation>(&bytes).unwrap(), obs);
}

#[test]
fn command_and_string_cdr_bytes() {
    let cmd = Command {
        header: Header::default(),
        id: StepId { env: "a".into(), episode: 1, step: 2 },
        action: [1.0, -0.5, 0.25, -1.0],
        task: "lift".into(),
        source: "expert:scripted".into(),
    };
    let mut expected = vec![0, 1, 0, 0];
    expected.extend_from_slice(&[0; 8]);
    cdr_string(&mut expected, "");
    cdr_string(&mut expected, "a");
    align(&mut expected, 8);
    expected.extend_from_slice(&1u64.to_le_bytes());
    expected.extend_from_slice(&2u32.to_le_bytes());
    for v in cmd.action {
        expected.extend_from_slice(&v.to_le_bytes());
    }
    cdr_string(&mut expected, "lift");
    cdr_string(&mut expected, "expert:scripted");
    assert_eq!(cdr::to_bytes(&cmd).unwrap(), expected);

    // A real rosbag2 std_msgs/String: 15 characters, 24 bytes, no trailing padding.
    let real = b"\x00\x01\x00\x00\x10\x00\x00\x00Hello, world! 0\x00";
    let msg = StringMsg { data: "Hello, world! 0".into() };
    assert_eq!(cdr::to_bytes(&msg).unwrap(), real.to_vec());
    assert_eq!(cdr::from_bytes::<StringMsg>(real).unwrap(), msg);
}

#[test]
fn bad_payloads_are_clear_errors() {
    let bytes = cdr::to_bytes(&sample_observation()).unwrap();
    let short = cdr::from_bytes::<Observation>(&bytes[..100]).unwrap_err().to_string();
    assert!(short.contains("lfgp_msgs/msg/Observation"), "{short}");
    assert!(cdr::from_bytes::<Observation>(&bytes[..2]).unwrap_err().to_string().contains("encapsulation"));
    let mut xcdr2 = bytes.clone();
    xcdr2[1] = 0x09;
    assert!(cdr::from_bytes::<Observation>(&xcdr2).unwrap_err().to_string().contains("unsupported CDR encapsulation"));
    // A Command decoded as something much shorter leaves bytes over: a layout mismatch.
    let cmd = cdr::to_bytes(&Command::default()).unwrap();
    assert!(cdr::from_bytes::<Time>(&cmd).unwrap_err().to_string().contains("left over"));
}

#[test]
fn big_endian_payloads_decode() {
    let mut be = vec![0, 0, 0, 0];
    be.extend_from_slice(&5i32.to_be_bytes());
    be.extend_from_slice(&6u32.to_be_bytes());
    assert_eq!(cdr::from_bytes::<Time>(&be).unwrap(), Time { sec: 5, nanosec: 6 });
}

#[test]
fn schema_appends_dependencies_depth_first_in_sorted_order() {
    let text = schema::ros2msg("geometry_msgs/msg/WrenchStamped").unwrap();
    let order: Vec<&str> = text.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
    assert_eq!(order, ["geometry_msgs/Wrench", "geometry_msgs/Vector3", "std_msgs/Header", "builtin_interfaces/Time"]);
    assert!(text.starts_with(include_str!("../../std/geometry_msgs/msg/WrenchStamped.msg")));
    let sep = format!("\n\n{}\nMSG: geometry_msgs/Wrench\n", "=".repeat(80));
    assert!(text.contains(&sep), "a blank line, 80 '=', then the MSG line:\n{text}");

    // Each dependency appears once, even when several fields use it.
    let obs = Observation::ros2msg_schema();
    let order: Vec<&str> = obs.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
    assert_eq!(order, ["lfgp_msgs/StepId", "std_msgs/Header", "builtin_interfaces/Time"]);
    let marker = schema::ros2msg("visualization_msgs/msg/MarkerArray").unwrap();
    let names: Vec<&str> = marker.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
    let mut unique = names.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(names.len(), unique.len(), "{names:?}");
    assert!(names.contains(&"sensor_msgs/CompressedImage") && names.contains(&"visualization_msgs/UVCoordinate"));
}

#[test]
fn dds_names_follow_ros_conventions() {
    assert_eq!(Observation::dds_type_name(), "lfgp_msgs::msg::dds_::Observation_");
    assert_eq!(lfgp_msgs::srv::ResetEnvRequest::dds_type_name(), "lfgp_msgs::srv::dds_::ResetEnv_Request_");
    assert_eq!(lfgp_msgs::srv::ResetEnvResponse::TYPE_NAME, "lfgp_msgs/srv/ResetEnv_Response");
}

#[test]
fn defaults_come_from_the_msg_files() {
    use lfgp_msgs::geometry_msgs::msg::Quaternion;
    assert_eq!(Quaternion::default(), Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 });
    assert_eq!(lfgp_msgs::visualization_msgs::msg::Marker::DELETEALL, 3);
}
