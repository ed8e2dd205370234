//! Insert: the blue block into its slot. The slot is 1 mm wider than the block: a block let go
//! over it goes in only within about 1° of the slot's yaw and 0.5 mm of its centre (measured:
//! 1° goes in, 1.5° stays on the rim).
//!
//! The gripper's yaw is fixed, and in this simulator neither squeezing (the pads' friction,
//! 0.7, holds a block at whatever yaw it is grasped) nor ordinary pushes (a block pushed at a
//! corner mostly slides) turn a block reliably. Two pushes do, measured:
//! 1. a *spin*: the closed fingertips push along x on the block's +y side with their near edge
//!    kept 4 mm inside the block's extreme point, so the contact stays at the turning corner
//!    with a long lever arm (45° → a few degrees within 10 cm at most places on the tray);
//! 2. a *fence*: the open hand's trailing pad pushes along y with the tool 7 mm off the
//!    block's centre and squares a block within ±12° to a few tenths of a degree.
//!
//! So the expert squares the block on the tray first (spin if needed, then fence), grasps it
//! 1 cm above its centre (the block must end 1 cm lower than the tool can go), carries it just
//! above the floor to the slot, centres it within 0.4 mm just above the rim, lowers it in and
//! lets go; a descent caught on the rim is retried, and a block left jammed in the slot is put
//! back on the floor and squared again. It gets there, but slowly: squaring costs 20–60 steps,
//! so it succeeds in 37 % of 90-step expert episodes (68 % within 150 steps, 91 % within 300;
//! 100 seeded episodes each).

use super::{Finished, SkillPolicy};
use crate::motion::{GRIP_OPEN, TOOL_Z_MIN};
use crate::planning::{free_spot, grasp_offset, keeps_other_graspable};
use crate::scene_view::{distance2, Block, Footprint, SceneView, Vec2};
use crate::skills::{holds, Carry, Destination, Grasp, Hover, Pusher, Release, Skill, TurnPush};
use lfgp_sim::scene::{BLOCK_REST_Z, SLOT_CENTRES, SLOT_DEPTH, SLOT_SIDE, TRAY_CENTRE, TRAY_FLOOR_HALF};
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
const SQUARE_ENOUGH: f64 = 0.8 * std::f64::consts::PI / 180.0;
/// The block is lowered into the slot only while its yaw is within this (rad).
const INSERTION_YAW_LIMIT: f64 = 1.0 * std::f64::consts::PI / 180.0;
/// Insertion attempts (lowering into the slot) before the block is put down to be squared again.
const INSERTION_ATTEMPTS: u32 = 2;
/// A fence push stops once the yaw is within this (rad).
const FENCE_STOP: f64 = 0.4 * std::f64::consts::PI / 180.0;
/// Largest yaw a fence push squares reliably (rad); beyond it the block is spun first.
const FENCE_MAX_YAW: f64 = 12.0 * std::f64::consts::PI / 180.0;
/// A spin push stops once the yaw is within this (rad).
const SPIN_STOP: f64 = 0.5 * std::f64::consts::PI / 180.0;
/// How far the fingertips reach inside the block's extreme point during a spin push (m).
const SPIN_OVERLAP: f64 = 0.004;
/// Speed of a spin push far from square (action units; it slows down near square).
const SPIN_SPEED: f64 = 0.8;
/// Longest tool travel of a spin push (m).
const SPIN_TRAVEL: f64 = 0.10;
/// Tool offset from the block's centre for a fence push (m), towards the side the block must
/// turn away from.
const FENCE_LATERAL: f64 = 0.007;
/// Speed of a fence push (action units).
const FENCE_SPEED: f64 = 0.4;
/// Longest tool travel of a fence push (m).
const FENCE_TRAVEL: f64 = 0.12;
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
/// Room a pushed block keeps from the floor's edge (m).
const PUSH_ROOM: f64 = 0.04;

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
}

/// A block higher than inserted by more than this, near the slot and not flat on the floor,
/// is jammed in the slot (m).
const JAMMED_ABOVE_INSERTED: f64 = 0.002;
/// ... within this of the slot centre (m).
const JAMMED_NEAR_SLOT: f64 = 0.03;

impl InsertPolicy {
    fn inserted(view: &SceneView) -> bool {
        distance2(view.blue.xy(), SLOT) < INSERTED_XY && (view.blue.position[2] - INSERTED_Z).abs() < INSERTED_DZ
    }

    /// The fence push that squares blue: along y towards the side with more room, the tool off
    /// the centre line on the side that makes the block turn towards zero.
    fn fence(view: &SceneView) -> Skill {
        let y = view.blue.position[1];
        let room = |dir: f64| {
            let to_wall = if dir > 0.0 { TRAY_CENTRE[1] + TRAY_FLOOR_HALF - PUSH_ROOM - y } else { y - (TRAY_CENTRE[1] - TRAY_FLOOR_HALF + PUSH_ROOM) };
            to_wall.min(clear_run(view, [0.0, dir])).max(0.0)
        };
        let dir = if room(1.0) >= room(-1.0) { 1.0 } else { -1.0 };
        let yaw = view.blue.yaw();
        let lateral = -FENCE_LATERAL * yaw.signum() * dir;
        let travel = FENCE_TRAVEL.min(room(dir));
        Skill::TurnPush(TurnPush::new(Block::Blue, Pusher::OpenPad, [0.0, dir], lateral, FENCE_SPEED, travel, FENCE_STOP))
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
            // Held crooked, or out of a jam: put it down flat beside the slot to square it.
            self.jammed = false;
            let spot = free_spot(view, Block::Blue, view.blue.xy(), |xy| keeps_other_graspable(view, Block::Blue, xy)).unwrap_or(view.blue.xy());
            return Skill::Carry(Carry::new(Block::Blue, Destination::Point([spot[0], spot[1], BLOCK_REST_Z + 0.002])));
        }
        if Self::inserted(view) {
            let c = view.commanded_tool;
            return Skill::Hover(Hover { target: [c[0], c[1], RETREAT_Z.max(c[2])], grip: GRIP_OPEN, speed: 1.0 });
        }
        if !view.blue.is_on_floor() && distance2(view.blue.xy(), SLOT) < JAMMED_NEAR_SLOT && view.blue.position[2] > INSERTED_Z + JAMMED_ABOVE_INSERTED {
            self.jammed = true;
        }
        if !view.blue.is_on_floor() {
            // Tipped, on green or half in a slot: pick it up to put it down flat.
            return Skill::Grasp(Grasp::new(Block::Blue, 0.0, grasp_offset(view, Block::Blue, 0.0).unwrap_or([0.0, 0.0])));
        }
        let yaw = view.blue.yaw().abs();
        if yaw <= SQUARE_ENOUGH {
            let offset = grasp_offset(view, Block::Blue, GRASP_HEIGHT).filter(|o| o[1] == 0.0).unwrap_or([0.0, 0.0]);
            let height = GRASP_HEIGHT.max(TOOL_Z_MIN - view.blue.position[2]);
            return Skill::Grasp(Grasp::new(Block::Blue, height, offset));
        }
        if yaw <= FENCE_MAX_YAW { Self::fence(view) } else { Self::spin(view) }
    }
}
