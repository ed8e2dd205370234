//! Insert: the blue block into its slot. The slot is 1 mm wider than the block: a block let go
//! over it goes in only within about 1° of the slot's yaw and 0.5 mm of its centre (measured:
//! 1° goes in, 1.5° stays on the rim).
//!
//! The gripper's yaw is fixed, so the block is squared by the grasp itself: the pads' squeeze
//! turns a block up to about 35° off square flush with them (to within about 1°; see the
//! simulator's `PAD_FRICTION`). Beyond that the pads meet the block near its diagonal and
//! friction holds it, as with any parallel gripper, so a block further off is first turned by
//! a *spin*: the closed fingertips push along x on the block's +y side with their near edge
//! kept 4 mm inside the block's extreme point, so the contact stays at the turning corner with a
//! long lever arm.
//!
//! So the expert spins the block below 31° if needed, grasps it 1 cm above its centre (the block
//! must end 1 cm lower than the tool can go), lets go and squeezes again while it is more than
//! 1° off, carries it just above the floor to the slot, centres it within 0.4 mm just above the
//! rim, lowers it in (once inside the walls it keeps going down, so noisy motion does not lift
//! it out again) and lets go; a descent caught on the rim is retried. A block the pads leave
//! cocked part-way into the slot (it pivots about the pads' axis) is pressed down once with the
//! closed fingertips, which seats it; a block still jammed in the slot is put back on the floor
//! and grasped again. Over 100 seeded 90-step episodes it succeeds in 81 % without action noise
//! and 52 % with noise 0.1; most failures start within 10° of the diagonal and lose the episode
//! to spins, or have green beside the slot or on the way.

use super::{Finished, SkillPolicy};
use crate::motion::{GRIP_OPEN, PAD_DEPTH_BELOW_TOOL, TOOL_Z_MIN};
use crate::planning::{free_spot, grasp_offset, keeps_other_graspable};
use crate::scene_view::{distance2, Block, Footprint, SceneView, Vec2};
use crate::skills::{holds, Carry, Destination, Grasp, Hover, Press, Release, Skill, TurnPush};
use lfgp_sim::scene::{BLOCK_REST_Z, BLOCK_SIZE, SLOT_CENTRES, SLOT_DEPTH, SLOT_SIDE};
use lfgp_sim::Task;

/// The blue slot's centre on the tray plane (m).
const SLOT: [f64; 2] = SLOT_CENTRES[0];
/// Height of an inserted block's centre (m).
const INSERTED_Z: f64 = BLOCK_REST_Z - SLOT_DEPTH;
/// The block is let go this far above the slot floor (m).
const RELEASE_GAP: f64 = 0.0015;
/// Tool height above the block's centre when grasping for insertion (m): the tool cannot go
/// below a resting block's centre, and the block must go 1 cm lower than that.
const GRASP_HEIGHT: f64 = 0.010;
/// Yaw within which the block is carried to the slot (rad): a released block goes in within
/// about 1°, and a held one turns by up to half a degree while carried.
const SQUARE_ENOUGH: f64 = 1.0 * std::f64::consts::PI / 180.0;
/// The block is lowered into the slot only while its yaw is within this (rad).
const INSERTION_YAW_LIMIT: f64 = 1.2 * std::f64::consts::PI / 180.0;
/// Largest yaw a squeeze of the pads squares reliably (rad): beyond it the pads meet the block
/// near its diagonal and friction holds it at whatever yaw it has.
const SQUEEZE_MAX_YAW: f64 = 35.0 * std::f64::consts::PI / 180.0;
/// Tool rise while letting go of a block to grasp it again (m).
const REGRASP_RISE: f64 = 0.004;
/// Insertion attempts (lowering into the slot) before the block is put down to be squared again.
const INSERTION_ATTEMPTS: u32 = 2;
/// A spin push stops once the yaw is within this (rad): the squeeze of the grasp does the rest.
const SPIN_STOP: f64 = 31.0 * std::f64::consts::PI / 180.0;
/// How far the fingertips reach inside the block's extreme point during a spin push (m).
const SPIN_OVERLAP: f64 = 0.004;
/// Speed of a spin push far from square (action units; it slows down near square).
const SPIN_SPEED: f64 = 0.8;
/// Longest tool travel of a spin push (m).
const SPIN_TRAVEL: f64 = 0.10;
/// Height of the block's bottom above the floor while carried to the slot (m).
const CARRY_BOTTOM_CLEARANCE: f64 = 0.005;
/// Height of the block's bottom above the rim while it is centred over the slot (m).
const RIM_CLEARANCE: f64 = 0.0015;
/// Horizontal tolerance on the block's centre over the slot before it is lowered in (m).
const SLOT_XY_TOLERANCE: f64 = 0.0004;
/// Speed of the last part of the descent into the slot (action units).
const INSERT_LOWERING_SPEED: f64 = 0.5;
/// An inserted block is within this of the slot centre horizontally (m) ...
const INSERTED_XY: f64 = 0.002;
/// ... and this of the inserted height (m).
const INSERTED_DZ: f64 = 0.002;
/// Height the tool waits at once the block is in (m).
const RETREAT_Z: f64 = 0.2;

/// Tool travel per unit of block travel in a spin push (the block lags, turning).
const SPIN_TOOL_PER_BLOCK: f64 = 3.0;
/// Distance kept between a pushed block and a slot opening or the other block (m).
const PUSH_CLEARANCE: f64 = 0.004;

/// How far blue can be pushed along the unit axis `u` before its footprint comes within
/// [`PUSH_CLEARANCE`] of a slot opening or of the green block (m).
fn clear_run(view: &SceneView, u: Vec2) -> f64 {
    const STEP: f64 = 0.002;
    const LONGEST: f64 = 0.2;
    let outline = view.blue.outline();
    let obstacles: Vec<Footprint> = SLOT_CENTRES.iter().map(|c| Footprint::rectangle(*c, [SLOT_SIDE / 2.0, SLOT_SIDE / 2.0])).chain(std::iter::once(view.green.outline())).collect();
    let mut run = 0.0;
    while run < LONGEST {
        let next = run + STEP;
        let moved = Footprint { points: outline.points.iter().map(|p| [p[0] + u[0] * next, p[1] + u[1] * next]).collect() };
        // Only obstacles ahead count: one already overlapping at the start is being left.
        if obstacles.iter().any(|o| moved.overlaps(o, PUSH_CLEARANCE) && !outline.overlaps(o, PUSH_CLEARANCE)) {
            break;
        }
        run = next;
    }
    run
}

/// Insert policy: see the module documentation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InsertPolicy {
    /// The last insertion jammed: the block goes back onto the floor to be squared again.
    jammed: bool,
    /// Failed attempts at lowering the held block into the slot since it was grasped.
    failed_attempts: u32,
    /// A block caught part-way into the slot has been pressed down (once per episode).
    pressed: bool,
}

/// A block is caught part-way into the slot when, let go, it is within this of the slot's
/// centre (m; the pads can leave it tilted 3 mm off) ...
const CAUGHT_NEAR_SLOT: f64 = 0.006;
/// ... and its centre is at least this below a block resting on the floor (m) ...
const CAUGHT_BELOW_FLOOR_REST: f64 = 0.0015;
/// ... but more than this above an inserted one (m).
const CAUGHT_ABOVE_INSERTED: f64 = 0.001;
/// Tool height at the bottom of a press (m): the closed fingertips, 16 mm below the tool, end
/// 1 mm below the top of a seated block.
const PRESS_BOTTOM_Z: f64 = INSERTED_Z + BLOCK_SIZE / 2.0 + PAD_DEPTH_BELOW_TOOL - 0.001;
/// Speed of a press (action units).
const PRESS_SPEED: f64 = 0.3;

/// A block higher than inserted by more than this, near the slot and not flat on the floor,
/// is jammed in the slot (m).
const JAMMED_ABOVE_INSERTED: f64 = 0.002;
/// ... within this of the slot centre (m).
const JAMMED_NEAR_SLOT: f64 = 0.03;

impl InsertPolicy {
    fn inserted(view: &SceneView) -> bool {
        distance2(view.blue.xy(), SLOT) < INSERTED_XY && (view.blue.position[2] - INSERTED_Z).abs() < INSERTED_DZ
    }

    /// The spin push that brings blue's yaw towards zero: along +x to turn it clockwise, −x to
    /// turn it anticlockwise, always from its +y side.
    fn spin(view: &SceneView) -> Skill {
        let dir = view.blue.yaw().signum();
        // The block moves about a third of the tool's travel; keep it short of any slot.
        let travel = SPIN_TRAVEL.min(SPIN_TOOL_PER_BLOCK * clear_run(view, [dir, 0.0]));
        Skill::TurnPush(TurnPush::spin(Block::Blue, dir, SPIN_OVERLAP, SPIN_SPEED, travel, SPIN_STOP))
    }

    fn into_slot() -> Skill {
        let goal_z = INSERTED_Z + RELEASE_GAP;
        let mut carry = Carry::new(Block::Blue, Destination::Point([SLOT[0], SLOT[1], goal_z]));
        carry.xy_tolerance = SLOT_XY_TOLERANCE;
        carry.lowering_speed = INSERT_LOWERING_SPEED;
        // Slide over just above the floor, wait just above the rim until centred.
        carry.fixed_carry_height = Some(BLOCK_REST_Z + CARRY_BOTTOM_CLEARANCE);
        carry.lower_hold_off = BLOCK_REST_Z + RIM_CLEARANCE - goal_z;
        carry.insertion_yaw_limit = Some(INSERTION_YAW_LIMIT);
        Skill::Carry(carry)
    }
}

impl SkillPolicy for InsertPolicy {
    fn task(&self) -> Task {
        Task::Insert
    }

    fn reset(&mut self, _view: &SceneView) {
        self.jammed = false;
        self.failed_attempts = 0;
        self.pressed = false;
    }

    fn next_skill(&mut self, view: &SceneView, finished: Option<Finished>) -> Skill {
        let just_carried = matches!(finished, Some(Finished { skill: Skill::Carry(_), succeeded: true }));
        if matches!(finished, Some(Finished { skill: Skill::Carry(_), succeeded: false })) {
            self.failed_attempts += 1;
        }
        if holds(view, Block::Blue) {
            if just_carried || Self::inserted(view) {
                return Skill::Release(Release::new(RETREAT_Z));
            }
            if view.blue.yaw().abs() <= SQUARE_ENOUGH && !self.jammed && self.failed_attempts < INSERTION_ATTEMPTS {
                return Self::into_slot();
            }
            self.failed_attempts = 0;
            if view.blue.is_on_floor() && !self.jammed {
                // Squeezed but not square enough: let go and squeeze again.
                return Skill::Release(Release::new(view.tool[2] + REGRASP_RISE));
            }
            // Out of a jam, or held crooked above the floor: put it down flat to grasp again.
            self.jammed = false;
            let spot = free_spot(view, Block::Blue, view.blue.xy(), |xy| keeps_other_graspable(view, Block::Blue, xy)).unwrap_or(view.blue.xy());
            return Skill::Carry(Carry::new(Block::Blue, Destination::Point([spot[0], spot[1], BLOCK_REST_Z + 0.002])));
        }
        if Self::inserted(view) {
            let c = view.commanded_tool;
            return Skill::Hover(Hover { target: [c[0], c[1], RETREAT_Z.max(c[2])], grip: GRIP_OPEN, speed: 1.0 });
        }
        let z = view.blue.position[2];
        let caught = distance2(view.blue.xy(), SLOT) < CAUGHT_NEAR_SLOT && z < BLOCK_REST_Z - CAUGHT_BELOW_FLOOR_REST && z > INSERTED_Z + CAUGHT_ABOVE_INSERTED;
        if caught && !self.pressed && !view.blue.is_on_floor() {
            self.pressed = true;
            return Skill::Press(Press::new(view.blue.xy(), PRESS_BOTTOM_Z, PRESS_SPEED));
        }
        if !view.blue.is_on_floor() && distance2(view.blue.xy(), SLOT) < JAMMED_NEAR_SLOT && view.blue.position[2] > INSERTED_Z + JAMMED_ABOVE_INSERTED {
            self.jammed = true;
        }
        if !view.blue.is_on_floor() {
            // Tipped, on green or half in a slot: pick it up to put it down flat.
            return Skill::Grasp(Grasp::new(Block::Blue, 0.0, grasp_offset(view, Block::Blue, 0.0).unwrap_or([0.0, 0.0])));
        }
        let yaw = view.blue.yaw().abs();
        if yaw <= SQUEEZE_MAX_YAW {
            // The squeeze of the pads squares the block.
            let offset = grasp_offset(view, Block::Blue, GRASP_HEIGHT).filter(|o| o[1] == 0.0).unwrap_or([0.0, 0.0]);
            let height = GRASP_HEIGHT.max(TOOL_Z_MIN - view.blue.position[2]);
            return Skill::Grasp(Grasp::new(Block::Blue, height, offset));
        }
        Self::spin(view)
    }
}
