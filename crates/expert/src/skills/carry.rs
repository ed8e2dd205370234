//! The carry skill: move a held block to a destination and lower it there.

use super::*;
use lfgp_sim::scene::BLOCK_SIZE;

/// Where a carried block should go.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Destination {
    /// A fixed point for the block's centre (m).
    Point(Vec3),
    /// Centred on top of another block.
    OnTopOf {
        /// The block to stack on.
        base: Block,
        /// Height above contact at which the carried block is let go (m).
        gap: f64,
    },
}

impl Destination {
    fn resolve(&self, view: &SceneView) -> Vec3 {
        match *self {
            Destination::Point(p) => p,
            Destination::OnTopOf { base, gap } => {
                let b = view.block(base).position;
                [b[0], b[1], b[2] + BLOCK_SIZE + gap]
            }
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum CarryPhase {
    Lift,
    Move,
    Lower,
}

/// The held block leaves the floor by this much before it moves sideways (m).
const LIFT_OFF: f64 = 0.008;
/// Height of the held block's bottom above the floor on a carry that passes nothing (m).
const LOW_CARRY_BOTTOM: f64 = 0.012;
/// Horizontal error on the held block below which lowering may begin (m).
const LOWER_START_XY: f64 = 0.01;
/// Until the block is within its horizontal tolerance it stays this far above its goal (m), by
/// default.
const LOWER_HOLD_OFF: f64 = 0.008;
/// How far below its resting height an inserted block's centre must be to count as inside the
/// slot's walls (m).
const SLOT_ENTRY_DEPTH: f64 = 0.0015;
/// A carried assembly (block and closed pads) reaches at most this far from the block centre
/// on the tray plane (m): half a block diagonal plus a pad thickness.
const CARRIED_REACH: f64 = BLOCK_HALF * std::f64::consts::SQRT_2 + PAD_THICKNESS;

/// Distance from point `p` to the segment `a`–`b` on the tray plane.
fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let len_sq = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len_sq < 1e-12 { 0.0 } else { (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / len_sq).clamp(0.0, 1.0) };
    distance2(p, [a[0] + t * ab[0], a[1] + t * ab[1]])
}

/// Carries a held block: lift it off, move it over the destination (high over the other block
/// only if the path passes it), lower it there. It servoes on the *block's* observed position,
/// so an off-centre grasp does not matter.
#[derive(Clone, Debug, PartialEq)]
pub struct Carry {
    block: Block,
    destination: Destination,
    /// Horizontal tolerance on the block's centre before the last part of the descent, and at
    /// the end (m).
    pub xy_tolerance: f64,
    /// Vertical tolerance on the block's centre at the end (m).
    pub z_tolerance: f64,
    /// Speed of the final descent (action units).
    pub lowering_speed: f64,
    /// Height for the block's centre on the way, if set; otherwise chosen to pass over the
    /// other block when the path crosses it (m). A low fixed height makes the carried block
    /// shove whatever is in its way.
    pub fixed_carry_height: Option<f64>,
    /// Until the block is within its horizontal tolerance it stays this far above its goal (m).
    pub lower_hold_off: f64,
    /// If set, the last part of the descent also waits for the block's yaw to be within this
    /// (rad), and a descent that stalls counts as a failure rather than a touchdown (for
    /// insertion: a stalled block is caught on the rim, not put down).
    pub insertion_yaw_limit: Option<f64>,
    phase: CarryPhase,
    steps: u32,
    stall: StallDetector,
}

impl Carry {
    /// Carries `block` (already held) to `destination`.
    pub fn new(block: Block, destination: Destination) -> Carry {
        Carry {
            block,
            destination,
            xy_tolerance: 0.003,
            z_tolerance: 0.0015,
            lowering_speed: FULL_SPEED,
            fixed_carry_height: None,
            lower_hold_off: LOWER_HOLD_OFF,
            insertion_yaw_limit: None,
            phase: CarryPhase::Lift,
            steps: 0,
            stall: StallDetector::default(),
        }
    }

    fn set_phase(&mut self, phase: CarryPhase) {
        self.phase = phase;
        self.steps = 0;
        self.stall = StallDetector::default();
    }

    /// Height for the held block's centre while moving to `goal` (m).
    fn carry_height(view: &SceneView, held: &BlockView, goal: Vec3, in_hand_z: f64) -> f64 {
        let other = view.block(held_other(view, held));
        let pad_bottom_below_centre = PAD_DEPTH_BELOW_TOOL - in_hand_z;
        let clear_other = other.top() + PASS_OVER_CLEARANCE + BLOCK_HALF.max(pad_bottom_below_centre);
        let passes_other = distance_to_segment(other.xy(), held.xy(), [goal[0], goal[1]])
            < CARRIED_REACH + other.reach_along([1.0, 0.0]).max(other.reach_along([0.0, 1.0])) + PASS_OVER_CLEARANCE;
        let low = lfgp_sim::scene::TRAY_FLOOR_Z + LOW_CARRY_BOTTOM + BLOCK_HALF.max(pad_bottom_below_centre);
        (if passes_other { clear_other } else { low }).max(goal[2])
    }

    /// One control step.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        self.steps += 1;
        if self.steps > PHASE_TIMEOUT_STEPS || !holds(view, self.block) {
            return SkillStatus::Failed;
        }
        let held = view.block(self.block);
        let goal = self.destination.resolve(view);
        // Tool target = where the tool must be for the block to be at `p`.
        let in_hand: Vec3 = std::array::from_fn(|i| held.position[i] - view.tool[i]);
        let tool_for = |p: Vec3| -> Vec3 { std::array::from_fn(|i| p[i] - in_hand[i]) };
        let carry_z = self.fixed_carry_height.unwrap_or_else(|| Self::carry_height(view, held, goal, in_hand[2]));
        let xy_error = distance2(held.xy(), [goal[0], goal[1]]);
        match self.phase {
            CarryPhase::Lift => {
                let floor_clear = held.position[2] - BLOCK_REST_Z >= LIFT_OFF;
                if floor_clear || held.position[2] >= carry_z - WAYPOINT_TOLERANCE || xy_error < self.xy_tolerance {
                    self.set_phase(CarryPhase::Move);
                    return self.step(view);
                }
                let up = tool_for([held.position[0], held.position[1], carry_z.max(BLOCK_REST_Z + LIFT_OFF + 0.005)]);
                SkillStatus::Running(action(servo(view.commanded_tool, up, FULL_SPEED, DEAD_BAND), GRIP_CLOSE))
            }
            CarryPhase::Move => {
                if xy_error < LOWER_START_XY.max(self.xy_tolerance) {
                    self.set_phase(CarryPhase::Lower);
                    return self.step(view);
                }
                // Rise to the carry height before crossing anything that needs it.
                let high_enough = held.position[2] >= carry_z - WAYPOINT_TOLERANCE;
                let target = if high_enough || carry_z <= goal[2] + WAYPOINT_TOLERANCE {
                    [goal[0], goal[1], carry_z]
                } else {
                    [held.position[0], held.position[1], carry_z]
                };
                SkillStatus::Running(action(servo(view.commanded_tool, tool_for(target), FULL_SPEED, DEAD_BAND / 4.0), GRIP_CLOSE))
            }
            CarryPhase::Lower => {
                let z_error = held.position[2] - goal[2];
                // A block already partly inside a slot is guided by its walls: it keeps going
                // down even if (noisy) motion takes it off the tolerance for a step.
                let entered_slot = self.insertion_yaw_limit.is_some() && held.position[2] < BLOCK_REST_Z - SLOT_ENTRY_DEPTH;
                if z_error.abs() < self.z_tolerance && (xy_error < self.xy_tolerance || entered_slot) {
                    return SkillStatus::Done;
                }
                let square = self.insertion_yaw_limit.is_none_or(|limit| held.yaw().abs() <= limit);
                let aligned = (xy_error < self.xy_tolerance && square) || entered_slot;
                if aligned && z_error > 0.0 && self.stall.update(view.tool[2]) >= STALL_STEPS {
                    // Touched down early: on an uneven base that is good enough to let go; a
                    // block meant to go into a slot is caught on its rim, unless it is already
                    // inside the walls (then it is let go, to be pressed down).
                    return if self.insertion_yaw_limit.is_some() && !entered_slot { SkillStatus::Failed } else { SkillStatus::Done };
                }
                let z = if aligned { goal[2] } else { goal[2] + self.lower_hold_off };
                let target = tool_for([goal[0], goal[1], z]);
                SkillStatus::Running(action(servo(view.commanded_tool, target, self.lowering_speed, DEAD_BAND / 4.0), GRIP_CLOSE))
            }
        }
    }
}

/// The block that is not `held`.
fn held_other(view: &SceneView, held: &BlockView) -> Block {
    if std::ptr::eq(held, &view.blue) { Block::Green } else { Block::Blue }
}
