//! The rapier3d world of one environment: tray, slots, blocks and the Panda as a dynamic
//! multibody (position-motored, gravity-compensated arm; coupled, force-limited fingers), plus
//! the sensing the observation needs: poses, velocities, contacts and the wrist wrench.
//!
//! Settings that make grasping and insertion behave (found by trying, see the simulation notes):
//! a small prediction distance (2 mm) so the 0.5 mm slot clearance is not blocked by speculative
//! contacts, stiff contacts (120 Hz) so a 20 N squeeze does not sink the pads into the block,
//! coupled fingers so a grasped block does not drift sideways, and finger pads of friction 0.25
//! ([`PAD_FRICTION`]) so that a squeeze squares a turned block, as parallel pads do.

use crate::robot::{ARM_DOF, PandaModel, Shape, link};
use crate::scene::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Physics settings.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicsConfig {
    /// Physics time step (s); 1/160 by default.
    pub dt: f64,
    /// Physics steps per 20 Hz control step; 8 by default (8 × 1/160 s = 0.05 s).
    pub steps_per_control: usize,
    /// Solver iterations (substeps of rapier's soft solver) per physics step; 3 by default.
    /// The cost of a control step is about proportional to steps × iterations; 8 × 3 is the
    /// cheapest setting found that passes every grasp, hold, insertion and stacking test
    /// (6 × 4 does not: a released block skids too far).
    pub solver_iterations: usize,
    /// Contact stiffness as a natural frequency (Hz); 120 by default (rapier's 30 lets pads sink ~6 mm).
    pub contact_frequency: f64,
    /// Speculative contact distance (m); 0.002 by default (rapier's 0.02 jams blocks on slot edges).
    pub prediction_distance: f64,
    /// Arm joint position-motor stiffness (acceleration-based); 1e6 by default (1e4 lags and
    /// overshoots by over a centimetre on 1 cm steps).
    pub arm_stiffness: f64,
    /// Arm joint position-motor damping; 1e4 by default (critical for 1e6).
    pub arm_damping: f64,
    /// Finger closing/opening speed (m/s per finger); 0.2 by default (the URDF limit).
    pub finger_speed: f64,
    /// Finger force cap (N per finger); 20 by default (the URDF effort).
    pub finger_force: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            dt: 1.0 / 160.0,
            steps_per_control: 8,
            solver_iterations: 3,
            contact_frequency: 120.0,
            prediction_distance: 0.002,
            arm_stiffness: 1.0e6,
            arm_damping: 1.0e4,
            finger_speed: 0.2,
            finger_force: 20.0,
        }
    }
}

impl PhysicsConfig {
    /// Duration of one control step (s).
    pub fn control_dt(&self) -> f64 {
        self.dt * self.steps_per_control as f64
    }
}

/// Collider tags (stored in `user_data`) that classify contacts.
mod tag {
    pub const TRAY: u128 = 1;
    pub const ARM: u128 = 2;
    pub const GRIPPER: u128 = 3;
    pub const BLUE: u128 = 4;
    pub const GREEN: u128 = 5;
}

const ROBOT_GROUP: Group = Group::GROUP_1;
const TRAY_GROUP: Group = Group::GROUP_2;
const BLOCK_GROUP: Group = Group::GROUP_3;

/// Points closer than this count as touching for the task rules (m). The speculative margin
/// (2 mm) is wider than that and must not count.
const TOUCH_DISTANCE: Real = 5.0e-4;

/// Converts a nalgebra f64 vector to rapier's f32 vector.
pub fn to_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// Converts a nalgebra f64 pose to rapier's f32 pose.
pub fn to_pose(p: &Isometry3<f64>) -> Pose {
    let q = p.rotation.quaternion();
    Pose::from_parts(to_vec(&p.translation.vector), Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32))
}

/// Converts rapier's f32 pose to a nalgebra f64 pose.
pub fn from_pose(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::new_normalize(nalgebra::Quaternion::new(r.w as f64, r.x as f64, r.y as f64, r.z as f64)),
    )
}

fn from_vec(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// Which pairs of things touch at the end of a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Touching {
    /// Blue and green blocks.
    pub blue_green: bool,
    /// Blue block and tray.
    pub blue_tray: bool,
    /// Blue block and any robot link.
    pub blue_robot: bool,
    /// Green block and tray.
    pub green_tray: bool,
    /// Green block and any robot link.
    pub green_robot: bool,
}

/// Pose and velocity of a block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockState {
    /// Centre position (m).
    pub position: Vector3<f64>,
    /// Orientation.
    pub rotation: UnitQuaternion<f64>,
    /// Linear velocity (m/s).
    pub linvel: Vector3<f64>,
    /// Angular velocity (rad/s).
    pub angvel: Vector3<f64>,
}

/// The simulated world of one environment.
pub struct SimWorld {
    world: PhysicsWorld,
    cfg: PhysicsConfig,
    /// Multibody link ids of the 7 arm joints' child links, then the two fingers.
    arm_links: [usize; ARM_DOF],
    finger_links: [usize; 2],
    multibody: MultibodyIndex,
    link7: RigidBodyHandle,
    blocks: [RigidBodyHandle; 2],
    block_colliders: [ColliderHandle; 2],
    link7_to_tcp: Isometry3<f64>,
    link7_to_flange: Isometry3<f64>,
    finger_travel: f64,
}

fn block_collider(tag: u128) -> ColliderBuilder {
    let h = (BLOCK_SIZE / 2.0) as Real;
    ColliderBuilder::cuboid(h, h, h)
        .density(0.0)
        .friction(BLOCK_FRICTION as Real)
        .friction_combine_rule(CoefficientCombineRule::Multiply)
        .collision_groups(InteractionGroups::new(BLOCK_GROUP, Group::ALL, InteractionTestMode::And))
        .user_data(tag)
}

fn shape_collider(shape: &Shape) -> ColliderBuilder {
    match *shape {
        Shape::Cuboid([x, y, z]) => ColliderBuilder::cuboid(x as Real, y as Real, z as Real),
        // Capsules collide faster than cylinders; the rounded ends sit inside the next link.
        Shape::Cylinder { radius, half_length } => ColliderBuilder::capsule_z((half_length - radius).max(0.0) as Real, radius as Real),
        Shape::Sphere(r) => ColliderBuilder::ball(r as Real),
    }
}

fn mass_properties(model: &PandaModel, index: usize) -> MassProperties {
    let l = &model.links[index];
    MassProperties::new(to_vec(&l.com), l.mass as Real, to_vec(&l.inertia))
}

impl SimWorld {
    /// Builds the scene with the arm at `q` (fingers open) and the blocks at the given poses.
    pub fn new(cfg: &PhysicsConfig, model: &PandaModel, q: &[f64; ARM_DOF], blocks: [Isometry3<f64>; 2]) -> SimWorld {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, GRAVITY as Real);
        let ip = &mut world.integration_parameters;
        ip.dt = cfg.dt as Real;
        ip.num_solver_iterations = cfg.solver_iterations;
        ip.contact_softness.natural_frequency = cfg.contact_frequency as Real;
        ip.static_contact_softness.natural_frequency = 2.0 * cfg.contact_frequency as Real;
        ip.normalized_prediction_distance = cfg.prediction_distance as Real;
        // Recycled contact manifolds keep stale point distances; the task rules read them.
        ip.contact_recycling = false;

        Self::build_tray(&mut world);
        let mut block_handles = Vec::new();
        let mut block_colliders = Vec::new();
        for (pose, t) in blocks.iter().zip([tag::BLUE, tag::GREEN]) {
            let h = BLOCK_SIZE / 2.0;
            let inertia = (BLOCK_MASS * (2.0 * h) * (2.0 * h) / 6.0 * BLOCK_INERTIA_SCALE) as Real;
            let body = RigidBodyBuilder::dynamic()
                .pose(to_pose(pose))
                .additional_mass_properties(MassProperties::new(Vector::ZERO, BLOCK_MASS as Real, Vector::splat(inertia)))
                .ccd_enabled(false);
            let (b, c) = world.insert(body, block_collider(t));
            block_handles.push(b);
            block_colliders.push(c);
        }

        // The robot: a fixed root and a chain of multibody joints.
        let robot_groups = InteractionGroups::new(ROBOT_GROUP, TRAY_GROUP | BLOCK_GROUP, InteractionTestMode::And);
        let add_colliders =
            |world: &mut PhysicsWorld, body: RigidBodyHandle, index: usize, offset: &Isometry3<f64>, t: u128, friction: f64| {
                for (pose, shape) in &model.links[index].collisions {
                    let c = shape_collider(shape)
                        .position(to_pose(&(offset * pose)))
                        .density(0.0)
                        .friction(friction as Real)
                        .friction_combine_rule(CoefficientCombineRule::Multiply)
                        .collision_groups(robot_groups)
                        .user_data(t);
                    world.insert_collider(c, Some(body));
                }
            };
        let root = world.insert_body(RigidBodyBuilder::fixed());
        add_colliders(&mut world, root, 0, &Isometry3::identity(), tag::ARM, ARM_FRICTION);
        let mut parent = root;
        let mut arm_bodies = Vec::new();
        for (i, joint) in model.arm.iter().enumerate() {
            let child_index = i + 1;
            let mut mprops = mass_properties(model, child_index);
            if child_index == 7 {
                // The hand is rigidly attached to link 7: one body carries both.
                let hand = &model.links[link::HAND];
                let hand_com = model.link7_to_hand * nalgebra::Point3::from(hand.com);
                mprops += MassProperties::new(to_vec(&hand_com.coords), hand.mass as Real, to_vec(&hand.inertia));
            }
            let body =
                world.insert_body(RigidBodyBuilder::dynamic().gravity_scale(0.0).can_sleep(false).additional_mass_properties(mprops));
            add_colliders(&mut world, body, child_index, &Isometry3::identity(), tag::ARM, ARM_FRICTION);
            let basis = GenericJoint::complete_ang_frame(to_vec(&joint.axis));
            // (A kinematic arm would track exactly, but rapier 0.36 panics when kinematic and
            // motorised dynamic joints share a multibody.)
            let j = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(to_pose(&joint.origin) * Pose::from_rotation(basis))
                .local_frame2(Pose::from_rotation(basis))
                .limits(JointAxis::AngX, [joint.limits[0] as Real, joint.limits[1] as Real])
                .set_motor(JointAxis::AngX, q[i] as Real, 0.0, cfg.arm_stiffness as Real, cfg.arm_damping as Real)
                .motor_max_force(JointAxis::AngX, joint.effort as Real);
            world.insert_multibody_joint(parent, body, j).expect("a chain has no cycles");
            arm_bodies.push(body);
            parent = body;
        }
        let link7 = parent;
        add_colliders(&mut world, link7, link::HAND, &model.link7_to_hand, tag::GRIPPER, GRIPPER_FRICTION);
        let mut fingers = Vec::new();
        for (k, joint) in model.fingers.iter().enumerate() {
            let index = link::LEFT_FINGER + k;
            let body = world.insert_body(
                RigidBodyBuilder::dynamic().gravity_scale(0.0).can_sleep(false).additional_mass_properties(mass_properties(model, index)),
            );
            add_colliders(&mut world, body, index, &Isometry3::identity(), tag::GRIPPER, PAD_FRICTION);
            let basis = GenericJoint::complete_ang_frame(to_vec(&joint.axis));
            let j = GenericJointBuilder::new(JointAxesMask::LOCKED_PRISMATIC_AXES)
                .local_frame1(to_pose(&(model.link7_to_hand * joint.origin)) * Pose::from_rotation(basis))
                .local_frame2(Pose::from_rotation(basis))
                .limits(JointAxis::LinX, [joint.limits[0] as Real, joint.limits[1] as Real])
                .set_motor(JointAxis::LinX, 0.0, cfg.finger_speed as Real, 0.0, 1.0e4)
                .motor_max_force(JointAxis::LinX, cfg.finger_force as Real);
            world.insert_multibody_joint(link7, body, j).expect("a chain has no cycles");
            fingers.push(body);
        }

        let link_id =
            |world: &PhysicsWorld, b: RigidBodyHandle| *world.multibody_joints.rigid_body_link(b).expect("inserted as a multibody link");
        let arm_links: [usize; ARM_DOF] = std::array::from_fn(|i| link_id(&world, arm_bodies[i]).id);
        let finger_links = [link_id(&world, fingers[0]).id, link_id(&world, fingers[1]).id];
        let multibody = link_id(&world, link7).multibody;

        // The fingers mimic each other (the Panda's gear): right = left. Without the coupling
        // each saturates on its own and a held block drifts sideways.
        if let Some(mb) = world.multibody_joints.get_multibody_mut(multibody) {
            mb.add_dof_coupling(MultibodyDofCoupling {
                link1: finger_links[0],
                dof1: 0,
                axis1: 0,
                link2: finger_links[1],
                dof2: 0,
                axis2: 0,
                coeff: 1.0,
                offset: 0.0,
            });
        }
        let finger_travel = model.fingers[0].limits[1];
        let mut sim = SimWorld {
            world,
            cfg: cfg.clone(),
            arm_links,
            finger_links,
            multibody,
            link7,
            blocks: [block_handles[0], block_handles[1]],
            block_colliders: [block_colliders[0], block_colliders[1]],
            link7_to_tcp: model.link7_to_hand * model.hand_to_tcp,
            link7_to_flange: model.link7_to_flange,
            finger_travel,
        };
        sim.place_robot(q, finger_travel);
        sim
    }

    fn build_tray(world: &mut PhysicsWorld) {
        let groups = InteractionGroups::new(TRAY_GROUP, ROBOT_GROUP | BLOCK_GROUP, InteractionTestMode::And);
        let fixed = |c: ColliderBuilder| {
            c.friction(TRAY_FRICTION as Real)
                .friction_combine_rule(CoefficientCombineRule::Multiply)
                .collision_groups(groups)
                .user_data(tag::TRAY)
        };
        let cuboid = |world: &mut PhysicsWorld, x: [f64; 2], y: [f64; 2], z: [f64; 2]| {
            let half = |r: [f64; 2]| ((r[1] - r[0]) / 2.0) as Real;
            let centre = Vector::new(((x[0] + x[1]) / 2.0) as Real, ((y[0] + y[1]) / 2.0) as Real, ((z[0] + z[1]) / 2.0) as Real);
            world.insert_collider(fixed(ColliderBuilder::cuboid(half(x), half(y), half(z)).translation(centre)), None);
        };
        let [cx, cy] = TRAY_CENTRE;
        let f = TRAY_FLOOR_HALF;
        let slot_bottom = TRAY_FLOOR_Z - SLOT_DEPTH;
        // Under the slots: a full slab whose top is the slot floor.
        cuboid(world, [cx - f, cx + f], [cy - f, cy + f], [TRAY_BOTTOM_Z, slot_bottom]);
        // The floor's top layer, with two square holes: strips in front of and behind the holes,
        // and three pieces between and beside them.
        let half_slot = SLOT_SIDE / 2.0;
        let (hole_y0, hole_y1) = (SLOT_CENTRES[0][1] - half_slot, SLOT_CENTRES[0][1] + half_slot);
        let top = [slot_bottom, TRAY_FLOOR_Z];
        cuboid(world, [cx - f, cx + f], [cy - f, hole_y0], top);
        cuboid(world, [cx - f, cx + f], [hole_y1, cy + f], top);
        let mut xs = vec![cx - f];
        let mut holes: Vec<f64> = SLOT_CENTRES.iter().map(|c| c[0]).collect();
        holes.sort_by(f64::total_cmp);
        for h in holes {
            xs.push(h - half_slot);
            xs.push(h + half_slot);
        }
        xs.push(cx + f);
        for pair in xs.chunks(2) {
            cuboid(world, [pair[0], pair[1]], [hole_y0, hole_y1], top);
        }
        // Four sloped walls (1:2), each a convex wedge from the floor edge to the outer rim.
        let o = TRAY_OUTER_HALF;
        for side in 0..4 {
            // Local profile (u = outward distance from the centre, z), extruded along v ∈ [-o, o].
            let profile = [(f, TRAY_BOTTOM_Z), (f, TRAY_FLOOR_Z), (o, TRAY_RIM_Z), (o, TRAY_BOTTOM_Z)];
            let mut points = Vec::new();
            for v in [-o, o] {
                for (u, z) in profile {
                    let (x, y) = match side {
                        0 => (cx + u, cy + v),
                        1 => (cx - u, cy + v),
                        2 => (cx + v, cy + u),
                        _ => (cx + v, cy - u),
                    };
                    points.push(Vector::new(x as Real, y as Real, z as Real));
                }
            }
            let wall = ColliderBuilder::convex_hull(&points).expect("a wedge is a valid convex hull");
            world.insert_collider(fixed(wall), None);
        }
    }

    fn multibody(&self) -> &Multibody {
        self.world.multibody_joints.get_multibody(self.multibody).expect("the robot exists")
    }

    fn multibody_mut(&mut self) -> &mut Multibody {
        self.world.multibody_joints.get_multibody_mut(self.multibody).expect("the robot exists")
    }

    /// Teleports the robot to a configuration, at rest, with the motors holding it there.
    fn place_robot(&mut self, q: &[f64; ARM_DOF], finger: f64) {
        let arm_links = self.arm_links;
        let finger_links = self.finger_links;
        let mb = self.multibody_mut();
        let ndofs = mb.ndofs();
        let mut disp = vec![0.0_f32; ndofs];
        for (i, id) in arm_links.iter().enumerate() {
            let link = mb.link(*id).expect("arm link");
            disp[link.assembly_id()] = q[i] as Real - link.joint().coords()[3];
        }
        for id in finger_links {
            let link = mb.link(id).expect("finger link");
            disp[link.assembly_id()] = finger as Real - link.joint().coords()[0];
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        let PhysicsWorld { bodies, multibody_joints, .. } = &mut self.world;
        let mb = multibody_joints.get_multibody_mut(self.multibody).expect("the robot exists");
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, false);
        self.set_arm_targets(q, &[0.0; ARM_DOF]);
    }

    /// Sets the arm's position-motor targets (rad) and feed-forward velocities (rad/s).
    pub fn set_arm_targets(&mut self, q: &[f64; ARM_DOF], qd: &[f64; ARM_DOF]) {
        let (stiffness, damping) = (self.cfg.arm_stiffness as Real, self.cfg.arm_damping as Real);
        let arm_links = self.arm_links;
        let mb = self.multibody_mut();
        for (i, id) in arm_links.iter().enumerate() {
            if let Some(link) = mb.link_mut(*id) {
                link.joint.data.set_motor(JointAxis::AngX, q[i] as Real, qd[i] as Real, stiffness, damping);
            }
        }
    }

    /// Drives the fingers closed (`true`) or open, force-limited.
    pub fn set_gripper(&mut self, close: bool) {
        let speed = if close { -self.cfg.finger_speed } else { self.cfg.finger_speed } as Real;
        let finger_links = self.finger_links;
        let mb = self.multibody_mut();
        for id in finger_links {
            if let Some(link) = mb.link_mut(id) {
                link.joint.data.set_motor_velocity(JointAxis::LinX, speed, 1.0e4);
            }
        }
    }

    /// Advances one physics step.
    pub fn step(&mut self) {
        self.world.step();
    }

    /// The physics settings.
    pub fn config(&self) -> &PhysicsConfig {
        &self.cfg
    }

    /// Arm joint positions (rad).
    pub fn arm_positions(&self) -> [f64; ARM_DOF] {
        let mb = self.multibody();
        std::array::from_fn(|i| mb.link(self.arm_links[i]).map_or(0.0, |l| l.joint().coords()[3] as f64))
    }

    /// Arm joint velocities (rad/s).
    pub fn arm_velocities(&self) -> [f64; ARM_DOF] {
        let mb = self.multibody();
        std::array::from_fn(|i| mb.link(self.arm_links[i]).map_or(0.0, |l| mb.joint_velocity(l)[0] as f64))
    }

    /// Finger joint positions (m, 0 closed to 0.04 open), left then right.
    pub fn finger_positions(&self) -> [f64; 2] {
        let mb = self.multibody();
        std::array::from_fn(|i| mb.link(self.finger_links[i]).map_or(0.0, |l| l.joint().coords()[0] as f64))
    }

    /// Finger joint velocities (m/s).
    pub fn finger_velocities(&self) -> [f64; 2] {
        let mb = self.multibody();
        std::array::from_fn(|i| mb.link(self.finger_links[i]).map_or(0.0, |l| mb.joint_velocity(l)[0] as f64))
    }

    /// Full finger travel (m).
    pub fn finger_travel(&self) -> f64 {
        self.finger_travel
    }

    fn body(&self, h: RigidBodyHandle) -> &RigidBody {
        &self.world.bodies[h]
    }

    /// The measured tool centre point pose.
    pub fn tcp_pose(&self) -> Isometry3<f64> {
        from_pose(self.body(self.link7).position()) * self.link7_to_tcp
    }

    /// The measured tool centre point velocity (m/s).
    pub fn tcp_velocity(&self) -> Vector3<f64> {
        let p = to_vec(&self.tcp_pose().translation.vector);
        from_vec(self.body(self.link7).velocity_at_point(p))
    }

    /// The wrist (flange) frame pose.
    pub fn flange_pose(&self) -> Isometry3<f64> {
        from_pose(self.body(self.link7).position()) * self.link7_to_flange
    }

    /// Block 0 (blue) or 1 (green).
    pub fn block(&self, index: usize) -> BlockState {
        let b = self.body(self.blocks[index]);
        let pose = from_pose(b.position());
        BlockState {
            position: pose.translation.vector,
            rotation: pose.rotation,
            linvel: from_vec(b.linvel()),
            angvel: from_vec(b.angvel()),
        }
    }

    /// Teleports a block (0 blue, 1 green) to a pose, at rest.
    pub fn set_block_pose(&mut self, index: usize, pose: &Isometry3<f64>) {
        if let Some(b) = self.world.bodies.get_mut(self.blocks[index]) {
            b.set_position(to_pose(pose), true);
            b.set_linvel(Vector::ZERO, true);
            b.set_angvel(Vector::ZERO, true);
        }
    }

    /// Which pairs touch now (points within 0.5 mm, not the speculative margin).
    pub fn touching(&self) -> Touching {
        let mut t = Touching::default();
        for (index, collider) in self.block_colliders.iter().enumerate() {
            for pair in self.world.narrow_phase.contact_pairs_with(*collider) {
                let touching = pair.manifolds().iter().any(|m| m.points.iter().any(|p| p.dist <= TOUCH_DISTANCE));
                if !touching {
                    continue;
                }
                let other = if pair.collider1 == *collider { pair.collider2 } else { pair.collider1 };
                let other_tag = self.world.colliders.get(other).map_or(0, |c| c.user_data);
                match (index, other_tag) {
                    (0, tag::GREEN) => t.blue_green = true,
                    (1, tag::BLUE) => t.blue_green = true,
                    (0, tag::TRAY) => t.blue_tray = true,
                    (1, tag::TRAY) => t.green_tray = true,
                    (0, tag::ARM | tag::GRIPPER) => t.blue_robot = true,
                    (1, tag::ARM | tag::GRIPPER) => t.green_robot = true,
                    _ => {}
                }
            }
        }
        t
    }

    /// The force and torque the environment applies to the gripper through contacts during the
    /// last physics step, in the flange frame, torque about the flange origin (N, N m).
    pub fn wrist_wrench(&self) -> (Vector3<f64>, Vector3<f64>) {
        let dt = self.cfg.dt;
        let iterations = self.cfg.solver_iterations as f64;
        let flange = self.flange_pose();
        let origin = flange.translation.vector;
        let (mut force, mut torque) = (Vector3::zeros(), Vector3::zeros());
        for pair in self.world.narrow_phase.contact_pairs() {
            let tag_of = |h: ColliderHandle| self.world.colliders.get(h).map_or(0, |c| c.user_data);
            let (t1, t2) = (tag_of(pair.collider1), tag_of(pair.collider2));
            // Only contacts between the gripper and the rest of the world (not the robot itself).
            let sign = match (t1, t2) {
                (tag::GRIPPER, t) if t != tag::GRIPPER && t != tag::ARM => 1.0,
                (t, tag::GRIPPER) if t != tag::GRIPPER && t != tag::ARM => -1.0,
                _ => continue,
            };
            let Some(c1) = self.world.colliders.get(pair.collider1) else { continue };
            for m in pair.solver_manifolds() {
                let normal = from_vec(m.data.normal);
                for p in &m.points {
                    // The normal impulse is the step's total; the world-space friction impulse is the
                    // last solver substep's, so it is scaled by the number of substeps.
                    let impulse = -normal * p.data.impulse as f64 + from_vec(p.data.warmstart_tangent_world) * iterations;
                    let f = impulse * sign / dt;
                    let point = from_vec(c1.position().transform_point(p.local_p1));
                    force += f;
                    torque += (point - origin).cross(&f);
                }
            }
        }
        let inv = flange.rotation.inverse();
        (inv * force, inv * torque)
    }
}

#[cfg(test)]
mod tests {
    use crate::motion::{Waypoint, WaypointFollower};
    use crate::scene::BLOCK_REST_Z;
    use crate::{EnvConfig, PlayEnv, ResetVariant, Task};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    /// Yaw of a block about the vertical, folded into [−45°, 45°) by the cube's symmetry (°).
    fn folded_yaw_deg(rotation: &UnitQuaternion<f64>) -> f64 {
        let x = rotation * Vector3::x();
        let yaw = x.y.atan2(x.x).to_degrees().rem_euclid(90.0);
        if yaw >= 45.0 { yaw - 90.0 } else { yaw }
    }

    /// Grasps a block lying at `yaw_deg` with the tool 1 cm above its centre and returns its
    /// yaw once the fingers have settled on it (°).
    fn yaw_after_squeeze(yaw_deg: f64) -> f64 {
        let cfg = EnvConfig { tasks: crate::tasks::task_list(Task::Insert), ..EnvConfig::default() };
        let mut env = PlayEnv::new(cfg, 3).expect("the robot model loads");
        env.reset(3, ResetVariant::Default);
        let block = Isometry3::from_parts(
            Translation3::new(0.0, 0.5, BLOCK_REST_Z),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, yaw_deg.to_radians()),
        );
        env.set_block_pose(0, &block);
        env.set_block_pose(1, &Isometry3::from_parts(Translation3::new(-0.1, 0.62, BLOCK_REST_Z), UnitQuaternion::identity()));
        let grasp = [0.0, 0.5, BLOCK_REST_Z + 0.01];
        let mut follower = WaypointFollower::new(vec![
            Waypoint::new([grasp[0], grasp[1], grasp[2] + 0.06], false, 1),
            Waypoint { tolerance: 0.001, ..Waypoint::new(grasp, false, 1) },
        ]);
        for _ in 0..80 {
            let action = follower.action(env.observation());
            env.step(action).expect("finite action");
            if follower.done() {
                break;
            }
        }
        assert!(follower.done(), "the tool did not reach the grasp pose");
        for _ in 0..10 {
            env.step([0.0, 0.0, 0.0, 1.0]).expect("finite action");
        }
        folded_yaw_deg(&env.world().block(0).rotation)
    }

    /// Parallel pads squeeze a block that lies up to about 35° off square flush with them; one
    /// near its diagonal (40°) stays where it is, held by the pads' friction.
    #[test]
    fn a_squeeze_squares_a_turned_block_up_to_about_35_degrees() {
        for yaw in [-34.0, -20.0, -10.0, 5.0, 15.0, 22.0, 30.0] {
            let after = yaw_after_squeeze(yaw);
            assert!(after.abs() < 1.2, "a block at {yaw}° ends at {after:.2}° after the squeeze");
        }
        let diagonal = yaw_after_squeeze(40.0);
        assert!(diagonal.abs() > 30.0, "a block at 40° ends at {diagonal:.2}°");
    }
}
