//! Insert: the blue block into its slot. The slot is 1 mm wider than the block: a block let go
//! over it goes in only within about 1° of the slot's yaw and 0.5 mm of its centre (measured:
//! 1° goes in, 1.5° stays on the rim).
//!
//! The gripper's yaw is fixed, so the block is squared by the grasp itself: the pads' squeeze
//! turns a block up to about 35° off square flush with them (to within about 1°; see the
//! simulator's `PAD_FRICTION`). Beyond that a centred squeeze meets the block's two extreme
//! corners, on a line through its centre, and friction holds it, as with any parallel gripper.
//! Such a block gets an *offset squeeze* instead: the tool is shifted along x so that the pads'
//! inner edge falls between the x positions of those two corners; one pad presses on its
//! corner, the other on the face next to its own corner, off the centre line, and the pair
//! turns the block square within a few steps (shoving it about 2 cm along x). Only if a pad of
//! either offset squeeze would come down on green is the block first turned by a *spin*: the
//! closed fingertips push along x on the block's +y side with their near edge kept 4 mm inside
//! the block's extreme point.
//!
//! So the expert squares the block by a squeeze (offset if needed), grasps it 1 cm above its
//! centre (the block must end 1 cm lower than the tool can go), lets go and squeezes again
//! while it is more than 1° off, carries it just above the floor to the slot (shoving green
//! aside if it is in the way), centres it within 0.4 mm just above the rim, lowers it in (once
//! inside the walls it keeps going down, so noisy motion does not lift it out again) and lets
//! go; a descent caught on the rim is retried. A block the pads leave cocked part-way into the
//! slot (it pivots about the pads' axis) is pressed down once with the closed fingertips on its
//! raised side, which seats it; a block still jammed in the slot is put back on the floor and
//! grasped again. Over 100 seeded 90-step episodes (seeds 0..99) it succeeds in 91 % without
//! action noise and 53 % with noise 0.1; the failures at noise 0 mostly have green next to the
//! slot or beside blue, where blocks collide or a spin is needed.

use super::{Finished, SkillPolicy};
use crate::motion::{GRIP_OPEN, PAD_DEPTH_BELOW_TOOL, PAD_HALF_WIDTH, TOOL_Z_MIN};
use crate::planning::{free_spot, grasp_offset, grasp_sweep, keeps_other_graspable};
use crate::scene_view::{Block, Footprint, SceneView, Vec2, distance2};
use crate::skills::{Carry, Destination, Grasp, Hover, Press, Release, Skill, TurnPush, holds};
use lfgp_sim::Task;
use lfgp_sim::scene::{BLOCK_REST_Z, BLOCK_SIZE, SLOT_CENTRES, SLOT_DEPTH, SLOT_SIDE};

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

/// How far past the corner it misses (towards the block's centre line) the pads' inner edge is
/// put for an offset squeeze (m; at most to the centre line, for a block so near its diagonal
/// that its corners are closer together than that).
const OFFSET_SQUEEZE_EDGE_MARGIN: f64 = 0.001;
/// Clearance kept between the pads of an offset squeeze and green (m).
const OFFSET_SQUEEZE_PAD_CLEARANCE: f64 = 0.003;
/// Room an offset squeeze wants along x on the side it shoves the block to (m).
const OFFSET_SQUEEZE_ROOM: f64 = 0.02;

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
    let obstacles: Vec<Footprint> = SLOT_CENTRES
        .iter()
        .map(|c| Footprint::rectangle(*c, [SLOT_SIDE / 2.0, SLOT_SIDE / 2.0]))
        .chain(std::iter::once(view.green.outline()))
        .collect();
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
/// How far from the centre of a caught block, towards its raised side, the fingertips press
/// (m): the closed tips, 20 mm along x, then cover the raised edge (measured: 12 to 15 mm
/// seat the same blocks, 8 mm fewer).
const PRESS_LEVER: f64 = 0.013;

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

    /// A squeeze that turns a block near its diagonal: the tool is shifted along x so that the
    /// pads' inner edge lies between the x positions of the block's two extreme corners (the
    /// ones the pads meet). One pad then presses on its corner, the other on the face next to
    /// its corner, off the line through the centre: the pair turns the block towards the nearer
    /// square (and shoves it along x, away from the shifted tool) instead of clamping it
    /// across its diagonal. The side is chosen to shove the block where there is room, towards
    /// the slot first; `None` when both sides would put a pad on green.
    fn offset_squeeze(view: &SceneView) -> Option<Skill> {
        let yaw = view.blue.yaw().abs();
        // The extreme corners' distance from the centre line along x.
        let corner_x = BLOCK_SIZE / 2.0 * (yaw.cos() - yaw.sin());
        let edge = -corner_x + OFFSET_SQUEEZE_EDGE_MARGIN.min(corner_x);
        let shift = PAD_HALF_WIDTH + edge;
        let height = GRASP_HEIGHT.max(TOOL_Z_MIN - view.blue.position[2]);
        let green = view.green.outline();
        let pads_clear = |dx: f64| grasp_sweep(&view.blue, [dx, 0.0]).iter().all(|pad| !pad.overlaps(&green, OFFSET_SQUEEZE_PAD_CLEARANCE));
        // The tool shifted to −x shoves the block to +x, and the other way round.
        let room = |dx: f64| clear_run(view, [-dx.signum(), 0.0]);
        let mut sides = [-shift, shift];
        if room(sides[0]) < OFFSET_SQUEEZE_ROOM && room(sides[1]) > room(sides[0]) {
            sides.swap(0, 1);
        }
        sides.into_iter().find(|&dx| pads_clear(dx)).map(|dx| Skill::Grasp(Grasp::new(Block::Blue, height, [dx, 0.0])))
    }

    /// The unit direction on the tray towards the raised side of a tilted block (its top face
    /// slopes down away from it); zero for a block lying flat.
    fn high_side(block: &crate::scene_view::BlockView) -> Vec2 {
        let up = block.axes.iter().copied().max_by(|a, b| a[2].abs().total_cmp(&b[2].abs())).unwrap_or([0.0, 0.0, 1.0]);
        let sign = if up[2] < 0.0 { -1.0 } else { 1.0 };
        let slope = [-sign * up[0], -sign * up[1]];
        let length = (slope[0] * slope[0] + slope[1] * slope[1]).sqrt();
        if length < 1e-6 { [0.0, 0.0] } else { [slope[0] / length, slope[1] / length] }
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
            let spot =
                free_spot(view, Block::Blue, view.blue.xy(), |xy| keeps_other_graspable(view, Block::Blue, xy)).unwrap_or(view.blue.xy());
            return Skill::Carry(Carry::new(Block::Blue, Destination::Point([spot[0], spot[1], BLOCK_REST_Z + 0.002])));
        }
        if Self::inserted(view) {
            let c = view.commanded_tool;
            return Skill::Hover(Hover { target: [c[0], c[1], RETREAT_Z.max(c[2])], grip: GRIP_OPEN, speed: 1.0 });
        }
        let z = view.blue.position[2];
        let caught = distance2(view.blue.xy(), SLOT) < CAUGHT_NEAR_SLOT
            && z < BLOCK_REST_Z - CAUGHT_BELOW_FLOOR_REST
            && z > INSERTED_Z + CAUGHT_ABOVE_INSERTED;
        if caught && !self.pressed && !view.blue.is_on_floor() {
            self.pressed = true;
            // Press the raised side: the block pivots about the pads' axis through its centre,
            // so a press there would only push on the pivot.
            let high = Self::high_side(&view.blue);
            let at = [view.blue.position[0] + PRESS_LEVER * high[0], view.blue.position[1] + PRESS_LEVER * high[1]];
            return Skill::Press(Press::new(at, PRESS_BOTTOM_Z, PRESS_SPEED));
        }
        if !view.blue.is_on_floor()
            && distance2(view.blue.xy(), SLOT) < JAMMED_NEAR_SLOT
            && view.blue.position[2] > INSERTED_Z + JAMMED_ABOVE_INSERTED
        {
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
        if let Some(squeeze) = Self::offset_squeeze(view) {
            return squeeze;
        }
        Self::spin(view)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene_view::BlockView;

    /// A block resting upside down (as the simulator drops them) at `xy` with yaw `yaw`.
    fn block_at(xy: Vec2, yaw: f64) -> BlockView {
        let (c, s) = (yaw.cos(), yaw.sin());
        BlockView { position: [xy[0], xy[1], BLOCK_REST_Z], velocity: [0.0; 3], axes: [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]] }
    }

    fn view_with(blue: BlockView, green: BlockView) -> SceneView {
        SceneView {
            tool: [0.0, 0.5, 0.25],
            tool_velocity: [0.0; 3],
            commanded_tool: [0.0, 0.5, 0.25],
            fingers: [1.0; 2],
            previous_fingers: [1.0; 2],
            blue,
            green,
        }
    }

    #[test]
    fn a_near_diagonal_block_gets_an_offset_squeeze_with_the_pad_edge_between_its_corners() {
        let yaw = 40f64.to_radians();
        let view = view_with(block_at([-0.04, 0.5], yaw), block_at([-0.04, 0.62], 0.0));
        let corner_x = BLOCK_SIZE / 2.0 * (yaw.cos() - yaw.sin());
        let shift = PAD_HALF_WIDTH - corner_x + OFFSET_SQUEEZE_EDGE_MARGIN;
        let height = GRASP_HEIGHT.max(TOOL_Z_MIN - BLOCK_REST_Z);
        // Room on both sides: the tool shifts to −x, shoving the block towards the slot.
        assert_eq!(InsertPolicy::offset_squeeze(&view), Some(Skill::Grasp(Grasp::new(Block::Blue, height, [-shift, 0.0]))));
        let edge = -shift + PAD_HALF_WIDTH;
        assert!(edge.abs() < corner_x, "the pads' inner edge ({edge}) lies between the corners (±{corner_x})");
        // Green just behind blue on −x, under the pads of that squeeze: the other side is used.
        let crowded = view_with(block_at([-0.04, 0.5], yaw), block_at([-0.075, 0.55], 0.0));
        assert_eq!(InsertPolicy::offset_squeeze(&crowded), Some(Skill::Grasp(Grasp::new(Block::Blue, height, [shift, 0.0]))));
        // The policy uses it for a block beyond the squeeze limit, a plain squeeze below it.
        let mut policy = InsertPolicy::default();
        assert!(matches!(policy.next_skill(&view, None), Skill::Grasp(_)));
        let square_enough = view_with(block_at([-0.04, 0.5], 20f64.to_radians()), block_at([-0.04, 0.62], 0.0));
        assert_eq!(policy.next_skill(&square_enough, None), Skill::Grasp(Grasp::new(Block::Blue, height, [0.0, 0.0])));
    }

    #[test]
    fn the_raised_side_of_a_tilted_block_is_found() {
        let tilt = 16f64.to_radians();
        let mut tilted = block_at([0.075, 0.5], 0.0);
        // The (downward) block z axis leans to −x: its top face slopes down towards +x.
        tilted.axes = [[tilt.cos(), 0.0, -tilt.sin()], [0.0, -1.0, 0.0], [-tilt.sin(), 0.0, -tilt.cos()]];
        let high = InsertPolicy::high_side(&tilted);
        assert!((high[0] + 1.0).abs() < 1e-9 && high[1].abs() < 1e-9, "{high:?}");
        assert_eq!(InsertPolicy::high_side(&block_at([0.0, 0.5], 0.3)), [0.0, 0.0]);
    }
}
