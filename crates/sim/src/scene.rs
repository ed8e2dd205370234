//! The paper's scene, in the robot base frame (metres): the insert tray, its two slots, the two
//! zones over them, the blocks, and the EE box. Numbers come from the reference environment
//! (PyBullet `PandaPlayInsertTrayXYZState`), converted with base = world − (1.0, −0.7, 0.52); the
//! base frame has the world's rotation, so gravity is −z.

/// Robot base position in the reference's world frame.
pub const BASE_IN_WORLD: [f64; 3] = [1.0, -0.7, 0.52];

/// Gravity (m/s²), as in the reference (−10, not −9.81).
pub const GRAVITY: f64 = -10.0;

/// Tray outer square: centre (x, y) and half size.
pub const TRAY_CENTRE: [f64; 2] = [0.0, 0.5];
/// Half of the tray's outer size (0.48 m).
pub const TRAY_OUTER_HALF: f64 = 0.24;
/// Half of the flat floor's size (0.30 m).
pub const TRAY_FLOOR_HALF: f64 = 0.15;
/// Height of the tray's underside.
pub const TRAY_BOTTOM_Z: f64 = 0.11;
/// Height of the floor's top surface (a resting block's centre is 2 cm above).
pub const TRAY_FLOOR_Z: f64 = 0.125;
/// Height of the rim at the outer edge (floor + 0.045: the walls slope 1:2 over 0.09).
pub const TRAY_RIM_Z: f64 = 0.17;
/// Lateral friction of the tray (PyBullet coefficient; combined by product).
pub const TRAY_FRICTION: f64 = 0.6;

/// Side of the square insertion slots (41 mm for a 40 mm block).
pub const SLOT_SIDE: f64 = 0.041;
/// Depth of the slots.
pub const SLOT_DEPTH: f64 = 0.010;
/// Slot centres (x, y): index 0 blue's, 1 green's.
pub const SLOT_CENTRES: [[f64; 2]; 2] = [[0.075, 0.4995], [-0.075, 0.4995]];

/// Zones (the reference's "coasters": 8 × 8 × 0.5 cm, visual only), each over its slot.
pub const ZONE_CENTRES: [[f64; 3]; 2] = [[0.075, 0.5, 0.125], [-0.075, 0.5, 0.125]];
/// Side of a zone.
pub const ZONE_SIDE: f64 = 0.08;

/// Block edge length.
pub const BLOCK_SIZE: f64 = 0.04;
/// Block mass (kg).
pub const BLOCK_MASS: f64 = 0.1;
/// Block lateral friction.
pub const BLOCK_FRICTION: f64 = 0.7;
/// The reference scales block inertia by 3 for stability.
pub const BLOCK_INERTIA_SCALE: f64 = 3.0;
/// Centre height of a block resting on the floor.
pub const BLOCK_REST_Z: f64 = TRAY_FLOOR_Z + BLOCK_SIZE / 2.0;

/// Lateral friction of the hand (the reference's finger value).
pub const GRIPPER_FRICTION: f64 = 1.0;
/// Lateral friction of the finger pads (combined by product with the block's 0.7: 0.175).
///
/// The reference gives the fingers 1.0, but its pads are soft PyBullet contacts on mesh fingers,
/// and there, as with real parallel grippers, a squeeze turns a block that is some degrees off
/// square flush with the pads. Our pads are rigid 2 cm boxes that each touch a turned block at
/// one edge: the squeeze's torque about the block's centre has to overcome the pads' friction
/// acting at about twice its lever arm, so the largest yaw a squeeze squares falls as friction
/// rises. Measured (block yaw before → after a squeeze, 20° to 44° in 2–4° steps): pad 0.7
/// (combined 0.49) squares up to 24°, 0.5 up to 28°, 0.4 up to 32°, 0.3 up to 34°, 0.25 up to
/// 36° (38° stays at 36°), 0.2 up to 38°, each to within about 0.6°; rigid theory gives
/// 45° − atan(0.175) ≈ 35° for 0.25. Holding is unaffected: 2 × 20 N × 0.175 = 7 N ≫ the 1 N
/// weight, and every scripted expert keeps its success rate (README table).
pub const PAD_FRICTION: f64 = 0.25;
/// Lateral friction of the other robot links.
pub const ARM_FRICTION: f64 = 0.5;

/// EE (tool centre point) box: x, y, z limits (30 × 30 × 13.5 cm, the insert tray's).
pub const EE_LIMITS: [[f64; 2]; 3] = [[-0.15, 0.15], [0.35, 0.65], [0.145, 0.28]];

/// Reset: EE target centre and half ranges of the uniform noise.
pub const RESET_EE_CENTRE: [f64; 3] = [0.0, 0.5, 0.25];
/// Reset EE noise half widths (a 15 × 15 × 6 cm box).
pub const RESET_EE_HALF_RANGE: [f64; 3] = [0.075, 0.075, 0.03];
/// Reset: blocks are sampled uniformly in this square (x, y ranges), 15 × 15 cm.
pub const RESET_BLOCK_XY: [[f64; 2]; 2] = [[-0.075, 0.075], [0.425, 0.575]];
/// Reset: blocks are dropped from this centre height (world z 0.70).
pub const RESET_BLOCK_DROP_Z: f64 = 0.18;
/// Reset (`unstack_stack`): green is dropped this much above blue.
pub const RESET_STACK_OFFSET_Z: f64 = 0.06;
/// Reset: simulated settling time after the drop (the reference's 50 steps of 10 ms).
pub const RESET_SETTLE_S: f64 = 0.5;
