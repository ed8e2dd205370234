//! The Panda robot: its model, read from the project's own URDF (`urdf/panda.urdf`, written from
//! Franka's published kinematic facts), and its kinematics in f64: forward kinematics, the
//! geometric Jacobian of the tool centre point, and damped-least-squares inverse kinematics.
//!
//! The IK is our own (not PyBullet's, not rapier's f32 one): `dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e` on the 6-D
//! pose error, joints clamped to their limits, one null-space pull towards a home posture per
//! solve, warm-started from the previous solution. About 2 iterations per 1 cm control step.

use crate::error::{Result, SimError};
use nalgebra::{Isometry3, Matrix6, Point3, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6};

/// The URDF published on `robot_description` and used to build the simulated robot.
pub const PANDA_URDF: &str = include_str!("../urdf/panda.urdf");

/// Number of arm joints.
pub const ARM_DOF: usize = 7;

/// The joint configuration the reference resets to before driving to the sampled EE pose (rad).
pub const RESET_JOINTS: [f64; ARM_DOF] = [1.253, -0.272, 0.417, -2.473, 0.137, 2.219, 2.359];

/// Names of the arm joints, in chain order.
pub const ARM_JOINT_NAMES: [&str; ARM_DOF] =
    ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4", "panda_joint5", "panda_joint6", "panda_joint7"];

/// Names of the finger joints (left, right).
pub const FINGER_JOINT_NAMES: [&str; 2] = ["panda_finger_joint1", "panda_finger_joint2"];

/// A collision primitive, in its link's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A box with these half extents (m).
    Cuboid([f64; 3]),
    /// A cylinder along its local z (URDF convention).
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Half of the length (m).
        half_length: f64,
    },
    /// A sphere.
    Sphere(f64),
}

/// One link's physical description.
#[derive(Clone, Debug)]
pub struct LinkModel {
    /// URDF link name.
    pub name: String,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the link frame (m).
    pub com: Vector3<f64>,
    /// Principal moments of inertia (kg m², axes of the link frame).
    pub inertia: Vector3<f64>,
    /// Collision shapes with their poses in the link frame.
    pub collisions: Vec<(Isometry3<f64>, Shape)>,
}

/// One actuated joint.
#[derive(Clone, Debug)]
pub struct JointModel {
    /// URDF joint name.
    pub name: String,
    /// Pose of the joint frame in the parent link frame at zero position.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Position limits (rad or m).
    pub limits: [f64; 2],
    /// Velocity limit (rad/s or m/s).
    pub velocity: f64,
    /// Effort limit (Nm or N).
    pub effort: f64,
}

/// The whole robot model.
#[derive(Clone, Debug)]
pub struct PandaModel {
    /// Links: `panda_link0..7`, `panda_hand`, `panda_leftfinger`, `panda_rightfinger`.
    pub links: Vec<LinkModel>,
    /// The seven arm joints.
    pub arm: Vec<JointModel>,
    /// The two finger joints (left: +y of the hand, right: −y).
    pub fingers: [JointModel; 2],
    /// `panda_link7` → hand (through the flange `panda_link8`).
    pub link7_to_hand: Isometry3<f64>,
    /// `panda_link7` → flange `panda_link8`, the wrist sensor frame.
    pub link7_to_flange: Isometry3<f64>,
    /// Hand → tool centre point (`panda_grasptarget`).
    pub hand_to_tcp: Isometry3<f64>,
}

/// Index of a link in [`PandaModel::links`].
pub mod link {
    /// `panda_hand`
    pub const HAND: usize = 8;
    /// `panda_leftfinger`
    pub const LEFT_FINGER: usize = 9;
    /// `panda_rightfinger`
    pub const RIGHT_FINGER: usize = 10;
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, yaw] = p.rpy.0;
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(r, pi, yaw))
}

impl PandaModel {
    /// Parses the project's Panda URDF.
    pub fn load() -> Result<PandaModel> {
        Self::from_urdf(PANDA_URDF)
    }

    /// Parses a Panda URDF with the link and joint names of the Franka description.
    pub fn from_urdf(text: &str) -> Result<PandaModel> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| SimError::Urdf(e.to_string()))?;
        let joint =
            |name: &str| robot.joints.iter().find(|j| j.name == name).ok_or_else(|| SimError::Urdf(format!("joint '{name}' missing")));
        let link_model = |name: &str| -> Result<LinkModel> {
            let l = robot.links.iter().find(|l| l.name == name).ok_or_else(|| SimError::Urdf(format!("link '{name}' missing")))?;
            let [ixx, iyy, izz] = [l.inertial.inertia.ixx, l.inertial.inertia.iyy, l.inertial.inertia.izz];
            let collisions = l
                .collision
                .iter()
                .map(|c| {
                    let shape = match &c.geometry {
                        urdf_rs::Geometry::Box { size } => Shape::Cuboid([size.0[0] / 2.0, size.0[1] / 2.0, size.0[2] / 2.0]),
                        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder { radius: *radius, half_length: length / 2.0 },
                        urdf_rs::Geometry::Sphere { radius } => Shape::Sphere(*radius),
                        other => return Err(SimError::Urdf(format!("link '{name}': unsupported collision geometry {other:?}"))),
                    };
                    Ok((pose(&c.origin), shape))
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(LinkModel {
                name: name.to_string(),
                mass: l.inertial.mass.value,
                com: Vector3::from(l.inertial.origin.xyz.0),
                inertia: Vector3::new(ixx, iyy, izz),
                collisions,
            })
        };
        let joint_model = |name: &str| -> Result<JointModel> {
            let j = joint(name)?;
            let axis = Vector3::from(j.axis.xyz.0);
            let norm = axis.norm();
            if norm < 1e-9 {
                return Err(SimError::Urdf(format!("joint '{name}' has a zero axis")));
            }
            Ok(JointModel {
                name: name.to_string(),
                origin: pose(&j.origin),
                axis: axis / norm,
                limits: [j.limit.lower, j.limit.upper],
                velocity: j.limit.velocity,
                effort: j.limit.effort,
            })
        };
        let mut links = Vec::new();
        for i in 0..=7 {
            links.push(link_model(&format!("panda_link{i}"))?);
        }
        for name in ["panda_hand", "panda_leftfinger", "panda_rightfinger"] {
            links.push(link_model(name)?);
        }
        let arm = ARM_JOINT_NAMES.iter().map(|n| joint_model(n)).collect::<Result<Vec<_>>>()?;
        let fingers = [joint_model(FINGER_JOINT_NAMES[0])?, joint_model(FINGER_JOINT_NAMES[1])?];
        let link7_to_flange = pose(&joint("panda_joint8")?.origin);
        let link7_to_hand = link7_to_flange * pose(&joint("panda_hand_joint")?.origin);
        let hand_to_tcp = pose(&joint("panda_grasptarget_hand")?.origin);
        Ok(PandaModel { links, arm, fingers, link7_to_hand, link7_to_flange, hand_to_tcp })
    }

    /// Poses of `panda_link1..7` in the base frame for the arm configuration `q`.
    pub fn link_poses(&self, q: &[f64; ARM_DOF]) -> [Isometry3<f64>; ARM_DOF] {
        let mut poses = [Isometry3::identity(); ARM_DOF];
        let mut current = Isometry3::identity();
        for (i, joint) in self.arm.iter().enumerate() {
            let rotation = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(joint.axis), q[i]);
            current = current * joint.origin * rotation;
            poses[i] = current;
        }
        poses
    }

    /// The tool centre point pose in the base frame.
    pub fn tcp_pose(&self, q: &[f64; ARM_DOF]) -> Isometry3<f64> {
        self.link_poses(q)[ARM_DOF - 1] * self.link7_to_hand * self.hand_to_tcp
    }

    /// The TCP pose and its geometric Jacobian (rows: linear velocity, angular velocity; base frame).
    pub fn tcp_jacobian(&self, q: &[f64; ARM_DOF]) -> (Isometry3<f64>, SMatrix<f64, 6, ARM_DOF>) {
        let links = self.link_poses(q);
        let tcp = links[ARM_DOF - 1] * self.link7_to_hand * self.hand_to_tcp;
        let p = tcp.translation.vector;
        let mut jac = SMatrix::<f64, 6, ARM_DOF>::zeros();
        for (i, joint) in self.arm.iter().enumerate() {
            let z = links[i].rotation * joint.axis;
            let o = links[i].translation.vector;
            let v = z.cross(&(p - o));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        (tcp, jac)
    }

    /// Clamps a configuration to the joint limits.
    pub fn clamp(&self, q: &mut [f64; ARM_DOF]) {
        for (qi, joint) in q.iter_mut().zip(&self.arm) {
            *qi = qi.clamp(joint.limits[0], joint.limits[1]);
        }
    }
}

/// Settings of the damped-least-squares IK.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkConfig {
    /// Damping λ (m); 0.005 by default.
    pub damping: f64,
    /// Iteration cap; 10 by default.
    pub max_iterations: usize,
    /// Position tolerance (m); 1e-5 by default.
    pub position_tolerance: f64,
    /// Orientation tolerance (rad); 1e-4 by default.
    pub orientation_tolerance: f64,
    /// Gain of the single null-space pull towards the home posture per solve; 0.02 by default.
    pub null_space_gain: f64,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig { damping: 0.005, max_iterations: 10, position_tolerance: 1e-5, orientation_tolerance: 1e-4, null_space_gain: 0.02 }
    }
}

/// The outcome of one IK solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// The joint configuration (within limits).
    pub q: [f64; ARM_DOF],
    /// Remaining position error (m).
    pub position_error: f64,
    /// Remaining orientation error (rad).
    pub orientation_error: f64,
    /// Iterations used.
    pub iterations: usize,
}

fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// Solves for a TCP pose from `q_start`, pulling redundancy towards `q_home`.
pub fn solve_ik(
    model: &PandaModel,
    target: &Isometry3<f64>,
    q_start: &[f64; ARM_DOF],
    q_home: &[f64; ARM_DOF],
    cfg: &IkConfig,
) -> IkSolution {
    let mut q = *q_start;
    model.clamp(&mut q);
    let lambda2 = cfg.damping * cfg.damping;
    let mut iterations = 0;
    let mut null_space_done = false;
    loop {
        let (tcp, jac) = model.tcp_jacobian(&q);
        let e = pose_error(target, &tcp);
        let (pos_err, rot_err) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        if (pos_err < cfg.position_tolerance && rot_err < cfg.orientation_tolerance) || iterations >= cfg.max_iterations {
            return IkSolution { q, position_error: pos_err, orientation_error: rot_err, iterations };
        }
        let jjt: Matrix6<f64> = jac * jac.transpose() + Matrix6::identity() * lambda2;
        let Some(inv) = jjt.try_inverse() else {
            return IkSolution { q, position_error: pos_err, orientation_error: rot_err, iterations };
        };
        let pinv = jac.transpose() * inv;
        let mut dq = pinv * e;
        if !null_space_done {
            // One pull per solve: applying it every iteration fights convergence.
            let home = SMatrix::<f64, ARM_DOF, 1>::from_fn(|i, _| q_home[i] - q[i]);
            let projector = SMatrix::<f64, ARM_DOF, ARM_DOF>::identity() - pinv * jac;
            dq += projector * home * cfg.null_space_gain;
            null_space_done = true;
        }
        for i in 0..ARM_DOF {
            q[i] += dq[i];
        }
        model.clamp(&mut q);
        iterations += 1;
    }
}

/// The fixed tool orientation: pointing down (the reference's euler sxyz (π, 0, 0)).
pub fn tool_down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
}

/// A TCP target pose at `position` with the tool pointing down.
pub fn tool_target(position: Point3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(position.coords), tool_down())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> PandaModel {
        PandaModel::load().unwrap()
    }

    fn flange(m: &PandaModel, q: [f64; 7]) -> Vector3<f64> {
        (m.link_poses(&q)[6] * m.link7_to_flange).translation.vector
    }

    /// Flange positions of Franka's DH model, checked against PyBullet's panda.urdf to 1e-5 m
    /// (see the simulation notes).
    #[test]
    fn forward_kinematics_matches_franka_dh_values() {
        let m = model();
        let pi = std::f64::consts::PI;
        let cases = [
            ([0.0; 7], [0.088, 0.0, 0.926]),
            ([0.0, -pi / 4.0, 0.0, -3.0 * pi / 4.0, 0.0, pi / 2.0, pi / 4.0], [0.30689, 0.0, 0.59028]),
            ([0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.5], [0.35139, 0.22778, 0.67765]),
            ([-1.0, 0.4, -0.6, -1.2, 0.9, 2.5, -1.5], [0.08369, -0.70035, 0.70087]),
        ];
        for (q, expected) in cases {
            let got = flange(&m, q);
            let err = (got - Vector3::from(expected)).norm();
            assert!(err < 2e-5, "q={q:?}: flange {got:?}, expected {expected:?}");
        }
        // At home the hand points straight down.
        let home = [0.0, -pi / 4.0, 0.0, -3.0 * pi / 4.0, 0.0, pi / 2.0, pi / 4.0];
        let hand = m.link_poses(&home)[6] * m.link7_to_hand;
        assert!(hand.rotation.angle_to(&tool_down()) < 1e-4, "{:?}", hand.rotation.euler_angles());
    }

    #[test]
    fn urdf_carries_franka_limits_and_finger_travel() {
        let m = model();
        assert_eq!(m.arm[3].limits, [-3.0718, -0.0698]);
        assert_eq!(m.arm[5].limits, [-0.0175, 3.7525]);
        assert_eq!((m.arm[0].effort, m.arm[6].effort), (87.0, 12.0));
        assert_eq!(m.fingers[0].limits, [0.0, 0.04]);
        assert_eq!(m.fingers[1].axis, Vector3::new(0.0, -1.0, 0.0));
        assert!((m.hand_to_tcp.translation.z - 0.105).abs() < 1e-12);
        assert_eq!(m.links.len(), 11);
        assert!(m.links.iter().all(|l| !l.collisions.is_empty()), "every link collides");
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let m = model();
        let q = [0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.5];
        let (tcp, jac) = m.tcp_jacobian(&q);
        let h = 1e-6;
        for i in 0..7 {
            let mut qp = q;
            qp[i] += h;
            let moved = m.tcp_pose(&qp);
            let dp = (moved.translation.vector - tcp.translation.vector) / h;
            let dr = (moved.rotation * tcp.rotation.inverse()).scaled_axis() / h;
            assert!((dp - jac.fixed_view::<3, 1>(0, i)).norm() < 1e-4, "joint {i} linear");
            assert!((dr - jac.fixed_view::<3, 1>(3, i)).norm() < 1e-4, "joint {i} angular");
        }
    }

    #[test]
    fn ik_reaches_the_workspace_and_tracks_small_steps() {
        let m = model();
        let cfg = IkConfig::default();
        // Cold solve from the reset posture to the reset EE pose (base frame (0, 0.5, 0.25)).
        let target = tool_target(Point3::new(0.0, 0.5, 0.25));
        let mut sol = solve_ik(&m, &target, &RESET_JOINTS, &RESET_JOINTS, &IkConfig { max_iterations: 100, ..cfg });
        assert!(sol.position_error < 1e-5 && sol.orientation_error < 1e-4, "{sol:?}");
        // 1 cm steps around the EE box, warm-started: few iterations, sub-0.1 mm error.
        let mut worst = 0.0f64;
        let mut total_iterations = 0;
        let mut p = Point3::new(0.0, 0.5, 0.25);
        for k in 0..400 {
            let t = k as f64 * 0.05;
            p = Point3::new(0.15 * t.sin(), 0.5 + 0.15 * (0.7 * t).cos(), 0.21 + 0.065 * (1.3 * t).sin());
            let next = solve_ik(&m, &tool_target(p), &sol.q, &RESET_JOINTS, &cfg);
            worst = worst.max(next.position_error);
            total_iterations += next.iterations;
            sol = next;
        }
        assert!(worst < 1e-4, "worst position error {worst} at {p:?}");
        assert!(total_iterations < 400 * 6, "mean iterations {}", total_iterations as f64 / 400.0);
    }
}
