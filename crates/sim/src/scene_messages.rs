//! The scene as the ROS messages a viewer needs (RViz, Foxglove, Rerun): joint states, the
//! transforms of every link, the grasp target and both blocks, marker boxes of the tray, slots,
//! zones and blocks, the URDF and the zones' static transforms. They are built from a
//! [`SceneState`] alone, so `sim_node`, in-process expert bags and the recorder of a live
//! collection publish or record the same messages for the same step. The message types are
//! `lfgp_msgs`' generated structs; nothing here speaks DDS.

use crate::PlayEnv;
use crate::robot::{ARM_DOF, ARM_JOINT_NAMES, FINGER_JOINT_NAMES, PANDA_URDF, PandaModel};
use crate::scene::*;
use lfgp_msgs::builtin_interfaces::msg::{Duration as RosDuration, Time};
use lfgp_msgs::geometry_msgs::msg::{Point, Pose, Quaternion, Transform, TransformStamped, Vector3 as RosVector3};
use lfgp_msgs::sensor_msgs::msg::JointState;
use lfgp_msgs::std_msgs::msg::{ColorRGBA, Header, String as StringMsg};
use lfgp_msgs::tf2_msgs::msg::TFMessage;
use lfgp_msgs::visualization_msgs::msg::{Marker, MarkerArray};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// What the scene's messages need of one step: the robot's joints and the blocks' poses.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneState {
    /// Arm joint angles (rad), `panda_joint1` to `panda_joint7`.
    pub arm_positions: [f64; ARM_DOF],
    /// Arm joint velocities (rad/s).
    pub arm_velocities: [f64; ARM_DOF],
    /// Finger joint positions (m), left and right.
    pub finger_positions: [f64; 2],
    /// Finger joint velocities (m/s).
    pub finger_velocities: [f64; 2],
    /// Blue and green block: centre position (m) and orientation, in the robot base frame.
    pub blocks: [(Vector3<f64>, UnitQuaternion<f64>); 2],
}

impl PlayEnv {
    /// The scene of the current step.
    pub fn scene_state(&self) -> SceneState {
        let world = self.world();
        SceneState {
            arm_positions: world.arm_positions(),
            arm_velocities: world.arm_velocities(),
            finger_positions: world.finger_positions(),
            finger_velocities: world.finger_velocities(),
            blocks: std::array::from_fn(|i| {
                let b = world.block(i);
                (b.position, b.rotation)
            }),
        }
    }
}

/// The frames of the two blocks on `/tf`.
pub const BLOCK_FRAMES: [&str; 2] = ["blue_block", "green_block"];
/// The frames of the two zones on `/tf_static`.
pub const ZONE_FRAMES: [&str; 2] = ["blue_zone", "green_zone"];

/// The messages of one step.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneMessages {
    /// `joint_states`: the seven arm joints and the two fingers.
    pub joint_states: JointState,
    /// `/tf`: `panda_link1`–`7`, `panda_hand`, both fingers, `panda_grasptarget` and both blocks.
    pub tf: TFMessage,
    /// `markers`: tray, slots, zones and blocks as boxes.
    pub markers: MarkerArray,
}

fn vec3(v: &Vector3<f64>) -> RosVector3 {
    RosVector3 { x: v.x, y: v.y, z: v.z }
}

fn quat(q: &UnitQuaternion<f64>) -> Quaternion {
    let q = q.quaternion();
    Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
}

/// A transform message from `parent` to `child`.
pub fn transform(parent: &str, child: &str, pose: &Isometry3<f64>, stamp: &Time) -> TransformStamped {
    TransformStamped {
        header: Header { stamp: stamp.clone(), frame_id: parent.to_string() },
        child_frame_id: child.to_string(),
        transform: Transform { translation: vec3(&pose.translation.vector), rotation: quat(&pose.rotation) },
    }
}

/// The messages of the step `state`, stamped `stamp`, in the robot base frame `frame_id`. Link
/// frames come from the model's forward kinematics of the joint angles, as a
/// `robot_state_publisher` would compute them from `joint_states`.
pub fn scene_messages(model: &PandaModel, state: &SceneState, frame_id: &str, stamp: &Time) -> SceneMessages {
    let header = Header { stamp: stamp.clone(), frame_id: frame_id.to_string() };
    let mut name: Vec<String> = ARM_JOINT_NAMES.iter().map(|s| s.to_string()).collect();
    name.extend(FINGER_JOINT_NAMES.iter().map(|s| s.to_string()));
    let mut position = state.arm_positions.to_vec();
    position.extend(state.finger_positions);
    let mut velocity = state.arm_velocities.to_vec();
    velocity.extend(state.finger_velocities);
    let joint_states = JointState { header: header.clone(), name, position, velocity, effort: Vec::new() };

    let links = model.link_poses(&state.arm_positions);
    let mut transforms: Vec<TransformStamped> =
        links.iter().enumerate().map(|(i, pose)| transform(frame_id, &format!("panda_link{}", i + 1), pose, stamp)).collect();
    let hand = links[ARM_DOF - 1] * model.link7_to_hand;
    transforms.push(transform(frame_id, "panda_hand", &hand, stamp));
    for (k, finger) in ["panda_leftfinger", "panda_rightfinger"].iter().enumerate() {
        let pose = hand * model.fingers[k].origin * Translation3::from(model.fingers[k].axis * state.finger_positions[k]);
        transforms.push(transform(frame_id, finger, &pose, stamp));
    }
    transforms.push(transform(frame_id, "panda_grasptarget", &(hand * model.hand_to_tcp), stamp));
    for (frame, (position, rotation)) in BLOCK_FRAMES.iter().zip(&state.blocks) {
        transforms.push(transform(frame_id, frame, &Isometry3::from_parts((*position).into(), *rotation), stamp));
    }
    SceneMessages { joint_states, tf: TFMessage { transforms }, markers: MarkerArray { markers: markers(&header, &state.blocks) } }
}

fn markers(header: &Header, blocks: &[(Vector3<f64>, UnitQuaternion<f64>); 2]) -> Vec<Marker> {
    let cube = |id: i32, ns: &str, centre: [f64; 3], size: [f64; 3], rotation: UnitQuaternion<f64>, rgba: [f32; 4]| Marker {
        header: header.clone(),
        ns: ns.to_string(),
        id,
        r#type: Marker::CUBE,
        action: Marker::ADD,
        pose: Pose { position: Point { x: centre[0], y: centre[1], z: centre[2] }, orientation: quat(&rotation) },
        scale: RosVector3 { x: size[0], y: size[1], z: size[2] },
        color: ColorRGBA { r: rgba[0], g: rgba[1], b: rgba[2], a: rgba[3] },
        lifetime: RosDuration::default(),
        ..Marker::default()
    };
    let [cx, cy] = TRAY_CENTRE;
    let flat = UnitQuaternion::identity();
    let mut markers = vec![cube(
        0,
        "tray",
        [cx, cy, (TRAY_BOTTOM_Z + TRAY_FLOOR_Z) / 2.0],
        [2.0 * TRAY_FLOOR_HALF, 2.0 * TRAY_FLOOR_HALF, TRAY_FLOOR_Z - TRAY_BOTTOM_Z],
        flat,
        [0.6, 0.6, 0.6, 1.0],
    )];
    for (i, [x, y]) in SLOT_CENTRES.iter().enumerate() {
        markers.push(cube(
            i as i32,
            "slots",
            [*x, *y, TRAY_FLOOR_Z - SLOT_DEPTH / 2.0 + 0.0005],
            [SLOT_SIDE, SLOT_SIDE, SLOT_DEPTH],
            flat,
            [0.15, 0.15, 0.15, 1.0],
        ));
    }
    for (i, (z, rgba)) in ZONE_CENTRES.iter().zip([[0.0, 0.0, 1.0, 0.25], [0.0, 1.0, 0.0, 0.25]]).enumerate() {
        markers.push(cube(i as i32, "zones", [z[0], z[1], z[2] + 0.0025], [ZONE_SIDE, ZONE_SIDE, 0.005], flat, rgba));
    }
    for (i, ((position, rotation), rgba)) in blocks.iter().zip([[0.0, 0.0, 1.0, 1.0], [0.0, 0.8, 0.0, 1.0]]).enumerate() {
        markers.push(cube(i as i32, "blocks", (*position).into(), [BLOCK_SIZE; 3], *rotation, rgba));
    }
    markers
}

/// `robot_description`: the Panda's URDF (latched).
pub fn robot_description() -> StringMsg {
    StringMsg { data: PANDA_URDF.to_string() }
}

/// `/tf_static`: the two zones' frames.
pub fn static_transforms(frame_id: &str, stamp: &Time) -> TFMessage {
    let transforms = ZONE_CENTRES
        .iter()
        .zip(ZONE_FRAMES)
        .map(|(c, name)| transform(frame_id, name, &Isometry3::translation(c[0], c[1], c[2]), stamp))
        .collect();
    TFMessage { transforms }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EnvConfig;

    #[test]
    fn messages_follow_the_scene_of_the_step() {
        let mut env = PlayEnv::new(EnvConfig::default(), 3).unwrap();
        env.reset(3, crate::ResetVariant::Default);
        for _ in 0..10 {
            env.step([1.0, 0.0, -0.5, 1.0]).unwrap();
        }
        let state = env.scene_state();
        let stamp = Time { sec: 4, nanosec: 500 };
        let m = scene_messages(env.model(), &state, "panda_link0", &stamp);
        assert_eq!(m.joint_states.name.len(), 9);
        assert_eq!(m.joint_states.position[..7], state.arm_positions);
        let frames: Vec<&str> = m.tf.transforms.iter().map(|t| t.child_frame_id.as_str()).collect();
        assert_eq!(frames.len(), 13, "{frames:?}");
        assert!(m.tf.transforms.iter().all(|t| t.header.stamp == stamp && t.header.frame_id == "panda_link0"));
        let tcp = m.tf.transforms.iter().find(|t| t.child_frame_id == "panda_grasptarget").unwrap().transform.translation.clone();
        let physics = env.world().tcp_pose().translation.vector;
        let gap = ((tcp.x - physics.x).powi(2) + (tcp.y - physics.y).powi(2) + (tcp.z - physics.z).powi(2)).sqrt();
        assert!(gap < 0.01, "forward kinematics puts the grasp target {gap} m from the physics body's");
        let blue = m.tf.transforms.iter().find(|t| t.child_frame_id == "blue_block").unwrap();
        assert_eq!(blue.transform.translation.z, state.blocks[0].0.z);
        let block_markers: Vec<&Marker> = m.markers.markers.iter().filter(|k| k.ns == "blocks").collect();
        assert_eq!(block_markers.len(), 2);
        assert_eq!(block_markers[1].pose.position.x, state.blocks[1].0.x);
        assert!(robot_description().data.contains("<robot"));
        assert_eq!(static_transforms("panda_link0", &stamp).transforms.len(), 2);
    }
}
