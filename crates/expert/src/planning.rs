//! Geometric planning on the tray: where the fingers can go down without landing on the other
//! block, how to push a block out of the way when they cannot, and where a block can be put down
//! (clear of the other block, of the slots and of the sloped walls).

use crate::motion::{FINGER_TRAVEL, PAD_DEPTH_BELOW_TOOL, PAD_HALF_WIDTH, pad_sweep};
use crate::scene_view::{Block, BlockView, Footprint, SceneView, Vec2, distance2};
use crate::skills::Push;
use lfgp_sim::scene::{EE_LIMITS, SLOT_CENTRES, SLOT_SIDE, TRAY_CENTRE, TRAY_FLOOR_HALF};

/// Tool offsets along x tried for a grasp (m). The pads are 2 cm wide, so up to 12 mm
/// off-centre they still bear on the block's face.
const GRASP_X_OFFSETS: [f64; 7] = [0.0, 0.004, -0.004, 0.008, -0.008, 0.012, -0.012];
/// Tool offsets along y tried for a grasp (m): the first pad to touch then slides the block
/// towards the tool axis, away from a neighbour on that side.
const GRASP_Y_OFFSETS: [f64; 7] = [0.0, 0.005, -0.005, 0.010, -0.010, 0.015, -0.015];
/// Weight of a y offset against an x offset when ranking grasps (a y offset moves the block).
const Y_OFFSET_COST: f64 = 0.7;
/// Room kept between the far pad and the block before an offset grasp closes (m).
const FAR_PAD_ROOM: f64 = 0.003;
/// Clearance kept between a finger pad and the other block (m).
const PAD_CLEARANCE: f64 = 0.003;
/// Clearance kept between a placed block and the other block (m).
const PLACE_CLEARANCE: f64 = 0.012;
/// Clearance kept between a placed block and a slot opening (m).
const SLOT_CLEARANCE: f64 = 0.005;
/// Distance kept between a placed block's centre and the floor's edge (where the walls start, m).
const WALL_CLEARANCE: f64 = 0.035;
/// Grid step of the search for a free spot (m).
const SPOT_GRID_STEP: f64 = 0.01;
/// Extra distance a clearing push moves a block beyond the strict minimum (m).
const PUSH_EXTRA: f64 = 0.006;

/// The regions the finger pads sweep in a grasp of `block` with the tool displaced by
/// `offset`: from the open fingers to the faces of the block, once centred between them.
pub fn grasp_sweep(block: &BlockView, offset: Vec2) -> [Footprint; 2] {
    let tool = [block.position[0] + offset[0], block.position[1] + offset[1]];
    pad_sweep(tool, (half_width_y(block) - 0.002).max(0.0), FINGER_TRAVEL)
}

/// Half the block's extent across the fingers (along y) (m).
fn half_width_y(block: &BlockView) -> f64 {
    block.reach_along([0.0, 1.0]).max(block.reach_along([0.0, -1.0]))
}

/// Yaw beyond which a pad meeting a block's face (rather than its corner) presses on a face
/// steeper than the pads' friction cone and squeezes the block out (rad). Tuned when the
/// pad–block friction was 0.7 (a 35° cone); with the present 0.175 (10°) every expert that
/// grasps still meets its rate with it.
const FACE_GRIP_LIMIT_YAW: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// Whether pads displaced by `dx` along x still grip the block: always for a block turned less
/// than [`FACE_GRIP_LIMIT_YAW`], otherwise only if both pads cover its outermost corners.
fn pads_bear_on(block: &BlockView, dx: f64) -> bool {
    const CONTACT_BAND: f64 = 0.001;
    const OVERLAP: f64 = 0.002;
    if block.yaw().abs() < FACE_GRIP_LIMIT_YAW {
        return true;
    }
    let outline = block.outline();
    let centre = block.xy();
    [1.0, -1.0].iter().all(|side| {
        let extreme = outline.points.iter().map(|p| (p[1] - centre[1]) * side).fold(f64::MIN, f64::max);
        let xs: Vec<f64> =
            outline.points.iter().filter(|p| (p[1] - centre[1]) * side > extreme - CONTACT_BAND).map(|p| p[0] - centre[0]).collect();
        let (lo, hi) = xs.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        dx - PAD_HALF_WIDTH + OVERLAP <= hi && dx + PAD_HALF_WIDTH - OVERLAP >= lo
    })
}

/// Whether the pads of a grasp at this tool height stay above the other block.
fn pads_pass_over(other: &BlockView, tool_z: f64) -> bool {
    other.top() < tool_z - PAD_DEPTH_BELOW_TOOL - 0.002
}

/// A tool offset on the tray plane for grasping `block` with the tool `height_above_centre` above
/// its centre, such that neither pad comes down on, or sweeps into, the other block; `None` if
/// there is none. The smallest offset wins.
pub fn grasp_offset(view: &SceneView, block: Block, height_above_centre: f64) -> Option<Vec2> {
    let target = view.block(block);
    let other = view.block(block.other());
    let tool_z = (target.position[2] + height_above_centre).max(crate::motion::TOOL_Z_MIN);
    if pads_pass_over(other, tool_z) {
        return Some([0.0, 0.0]);
    }
    let outline = other.outline();
    let max_y = FINGER_TRAVEL - half_width_y(target) - FAR_PAD_ROOM;
    let bears = |dx: f64| pads_bear_on(target, dx);
    let mut candidates: Vec<Vec2> = GRASP_X_OFFSETS
        .iter()
        .flat_map(|&dx| GRASP_Y_OFFSETS.iter().map(move |&dy| [dx, dy]))
        .filter(|o| o[1].abs() <= max_y && bears(o[0]))
        .collect();
    candidates.sort_by(|a, b| (a[0].abs() + Y_OFFSET_COST * a[1].abs()).total_cmp(&(b[0].abs() + Y_OFFSET_COST * b[1].abs())));
    candidates.into_iter().find(|&offset| grasp_sweep(target, offset).iter().all(|pad| !pad.overlaps(&outline, PAD_CLEARANCE)))
}

fn inside_floor(p: Vec2, margin: f64) -> bool {
    (p[0] - TRAY_CENTRE[0]).abs() <= TRAY_FLOOR_HALF - margin && (p[1] - TRAY_CENTRE[1]).abs() <= TRAY_FLOOR_HALF - margin
}

fn inside_tool_box(p: Vec2) -> bool {
    (EE_LIMITS[0][0]..=EE_LIMITS[0][1]).contains(&p[0]) && (EE_LIMITS[1][0]..=EE_LIMITS[1][1]).contains(&p[1])
}

/// Longest clearing push considered (m).
const CLEARING_PUSH_MAX: f64 = 0.08;
/// Resolution of the search for the shortest clearing push (m).
const CLEARING_PUSH_STEP: f64 = 0.004;

/// The scene with one block moved by `delta` on the tray plane (pose otherwise unchanged).
pub fn with_block_moved(view: &SceneView, block: Block, delta: Vec2) -> SceneView {
    let mut moved = *view;
    let b = match block {
        Block::Blue => &mut moved.blue,
        Block::Green => &mut moved.green,
    };
    b.position[0] += delta[0];
    b.position[1] += delta[1];
    moved
}

/// The shortest push of either block along a base axis after which `block` can be grasped with
/// the tool `height_above_centre` above its centre; the pushed block must not run into the other
/// one on the way.
pub fn clearing_push(view: &SceneView, block: Block, height_above_centre: f64) -> Option<Push> {
    let mut best: Option<(f64, Push)> = None;
    for pushed in [block, block.other()] {
        for u in [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]] {
            let mut distance = CLEARING_PUSH_STEP;
            while distance <= CLEARING_PUSH_MAX {
                let moved = with_block_moved(view, pushed, [u[0] * distance, u[1] * distance]);
                // Pushing away from the other block is fine even when they start in contact.
                let (p, o) = (view.block(pushed).xy(), view.block(pushed.other()).xy());
                let separating = (p[0] - o[0]) * u[0] + (p[1] - o[1]) * u[1] > 0.0;
                let collides = moved.block(pushed).outline().overlaps(&moved.block(pushed.other()).outline(), 0.0);
                if collides && !separating {
                    break;
                }
                if grasp_offset(&moved, block, height_above_centre).is_some() {
                    let push = Push::new(pushed, u, distance + PUSH_EXTRA);
                    if push_feasible(view, &push, distance + PUSH_EXTRA) && best.as_ref().is_none_or(|(d, _)| distance < *d) {
                        best = Some((distance, push));
                    }
                    break;
                }
                distance += CLEARING_PUSH_STEP;
            }
        }
    }
    best.map(|(_, push)| push)
}

/// Whether `push` can be made: the pushed block ends on the floor away from the walls, the
/// fingertips start inside the EE box and not on the other block.
pub fn push_feasible(view: &SceneView, push: &Push, distance: f64) -> bool {
    let pushed = view.block(push.block());
    let u = push.direction();
    let end = [pushed.position[0] + u[0] * distance, pushed.position[1] + u[1] * distance];
    let behind = pushed.reach_along([-u[0], -u[1]]) + 0.025;
    let start = [pushed.position[0] - u[0] * behind, pushed.position[1] - u[1] * behind];
    // The fingertips must not start on top of the block that is not pushed.
    let standing = view.block(push.block().other());
    let tip = Footprint::rectangle(start, [0.012, 0.014]);
    inside_floor(end, WALL_CLEARANCE) && inside_tool_box(start) && !tip.overlaps(&standing.outline(), 0.002)
}

/// The outline `block` would have with its centre moved to `xy` (yaw kept).
fn outline_at(block: &BlockView, xy: Vec2) -> Footprint {
    let outline = block.outline();
    let centre = block.xy();
    Footprint { points: outline.points.iter().map(|p| [p[0] - centre[0] + xy[0], p[1] - centre[1] + xy[1]]).collect() }
}

fn slot_opening(index: usize) -> Footprint {
    Footprint::rectangle(SLOT_CENTRES[index], [SLOT_SIDE / 2.0, SLOT_SIDE / 2.0])
}

/// What of the fingers must keep clear of the other block when a block is put down.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PadCheck {
    /// The pads closed on the block (they come down with it) and their opening sweep.
    ClosedAndOpening,
    /// Only the pads closed on the block; opening may nudge the other block aside.
    Closed,
}

/// Whether `block` put down with its centre at `xy` keeps clear of the other block: the block
/// itself by `clearance`, the pads by 3 mm as `pads` says.
pub fn placement_clear(view: &SceneView, block: Block, xy: Vec2, clearance: f64, pads: PadCheck) -> bool {
    let placed = view.block(block);
    let other = view.block(block.other()).outline();
    if outline_at(placed, xy).overlaps(&other, clearance) {
        return false;
    }
    let width = half_width_y(placed);
    let outer = match pads {
        PadCheck::ClosedAndOpening => FINGER_TRAVEL,
        PadCheck::Closed => width,
    };
    pad_sweep(xy, width, outer).iter().all(|pad| !pad.overlaps(&other, PAD_CLEARANCE))
}

/// A spot on the tray floor where `block` can be put down flat, clear of the other block, of
/// both slot openings and of the walls, that also satisfies `acceptable`, as close as possible
/// to `near`.
pub fn free_spot(view: &SceneView, block: Block, near: Vec2, acceptable: impl Fn(Vec2) -> bool) -> Option<Vec2> {
    let placed = view.block(block);
    let steps = ((TRAY_FLOOR_HALF - WALL_CLEARANCE) / SPOT_GRID_STEP).floor() as i32;
    let mut best: Option<(f64, Vec2)> = None;
    for i in -steps..=steps {
        for j in -steps..=steps {
            let xy = [TRAY_CENTRE[0] + i as f64 * SPOT_GRID_STEP, TRAY_CENTRE[1] + j as f64 * SPOT_GRID_STEP];
            let outline = outline_at(placed, xy);
            let clear_of_slots = (0..SLOT_CENTRES.len()).all(|s| !outline.overlaps(&slot_opening(s), SLOT_CLEARANCE));
            if !clear_of_slots || !placement_clear(view, block, xy, PLACE_CLEARANCE, PadCheck::ClosedAndOpening) || !acceptable(xy) {
                continue;
            }
            let cost = distance2(xy, near);
            if best.is_none_or(|(c, _)| cost < c) {
                best = Some((cost, xy));
            }
        }
    }
    best.map(|(_, xy)| xy)
}

/// Whether the other block could still be grasped if `block` were put down at `xy`.
pub fn keeps_other_graspable(view: &SceneView, block: Block, xy: Vec2) -> bool {
    let placed = view.block(block);
    let outline = outline_at(placed, xy);
    grasp_sweep(view.block(block.other()), [0.0, 0.0]).iter().all(|pad| !pad.overlaps(&outline, PAD_CLEARANCE))
}

/// Unit vector on the tray from `from` towards `to` (x axis when they coincide).
pub fn direction(from: Vec2, to: Vec2) -> Vec2 {
    let d = distance2(from, to);
    if d < 1e-9 { [1.0, 0.0] } else { [(to[0] - from[0]) / d, (to[1] - from[1]) / d] }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfgp_sim::scene::BLOCK_REST_Z;

    fn view_with(blue: [f64; 2], green: [f64; 2]) -> SceneView {
        let block = |xy: [f64; 2]| BlockView {
            position: [xy[0], xy[1], BLOCK_REST_Z],
            velocity: [0.0; 3],
            axes: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        };
        SceneView {
            tool: [0.0, 0.5, 0.25],
            tool_velocity: [0.0; 3],
            commanded_tool: [0.0, 0.5, 0.25],
            fingers: [1.0; 2],
            previous_fingers: [1.0; 2],
            blue: block(blue),
            green: block(green),
        }
    }

    #[test]
    fn grasp_offsets_dodge_a_neighbour_under_a_pad() {
        let apart = view_with([0.0, 0.5], [0.0, 0.62]);
        assert_eq!(grasp_offset(&apart, Block::Blue, 0.0), Some([0.0, 0.0]));
        // Green 4.5 cm away along y: the pad band lands on it whatever the offset.
        let adjacent = view_with([0.0, 0.5], [0.0, 0.545]);
        assert_eq!(grasp_offset(&adjacent, Block::Blue, 0.0), None);
        let push = clearing_push(&adjacent, Block::Blue, 0.0).expect("a clearing push exists");
        assert!(push.distance() > 0.0);
        // Green diagonal: shifting the tool along x clears the pad.
        let diagonal = view_with([0.0, 0.5], [0.025, 0.55]);
        let offset = grasp_offset(&diagonal, Block::Blue, 0.0).expect("an offset grasp");
        assert!(offset[0] < 0.0 || offset[1] < 0.0, "the tool moves away from green: {offset:?}");
        // Green 6 cm away along y: a y offset away from it clears the near pad.
        let close = view_with([0.0, 0.5], [0.0, 0.56]);
        let offset = grasp_offset(&close, Block::Blue, 0.0).expect("a y-offset grasp");
        assert!(offset[1] < 0.0, "{offset:?}");
    }

    #[test]
    fn free_spots_avoid_the_other_block_and_the_slots() {
        let view = view_with([0.0, 0.5], [0.03, 0.5]);
        let spot =
            free_spot(&view, Block::Green, [0.03, 0.5], |xy| keeps_other_graspable(&view, Block::Green, xy)).expect("room on the tray");
        assert!(distance2(spot, [0.0, 0.5]) > 0.04 + PLACE_CLEARANCE - 1e-9, "{spot:?}");
        for slot in SLOT_CENTRES {
            assert!((spot[0] - slot[0]).abs() > 0.04 || (spot[1] - slot[1]).abs() > 0.04, "{spot:?} is over a slot");
        }
    }
}
