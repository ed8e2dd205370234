//! Closed-loop manipulation skills the experts are sequenced from: grasp a block ([`Grasp`]),
//! carry a held block to a place ([`Carry`]), release it ([`Release`]), hover at a point
//! ([`Hover`]), sweep it at a steady speed ([`Sweep`]), push a block out of the way ([`Push`])
//! or turn it about the vertical ([`TurnPush`]).
//!
//! Each skill is a small state machine stepped once per control step with the decoded
//! observation; it answers with an action while it runs, or says it is done or has failed (the
//! block is out of reach, slipped out of the hand, ...). Experts choose the next skill from the
//! scene whenever one ends, so a failure simply leads to a new plan from the current state.

mod carry;
mod grasp;
mod push;
mod turn;

pub use carry::{Carry, Destination};
pub use grasp::Grasp;
pub use push::Push;
pub use turn::{Pusher, TurnPush};

use crate::motion::*;
use crate::scene_view::{BLOCK_HALF, Block, BlockView, SceneView, Vec2, Vec3, distance2, norm3};
use lfgp_sim::scene::BLOCK_REST_Z;

/// What a skill says after a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SkillStatus {
    /// Still working: apply this action.
    Running(Action),
    /// Finished as intended.
    Done,
    /// Cannot finish from here; the expert must choose again.
    Failed,
}

/// Clearance kept between the fingertips and anything they pass over (m).
pub const PASS_OVER_CLEARANCE: f64 = 0.012;
/// Hover height above the grasp height before the last, vertical part of a descent (m).
pub(crate) const HOVER_ABOVE_GRASP: f64 = 0.03;
/// Horizontal error below which a descent onto a block may begin (m).
pub(crate) const DESCENT_START_XY: f64 = 0.005;
/// Position tolerance for "arrived" at ordinary waypoints (m).
pub(crate) const WAYPOINT_TOLERANCE: f64 = 0.003;
/// Vertical tolerance for reaching the grasp height (m).
pub(crate) const GRASP_HEIGHT_TOLERANCE: f64 = 0.002;
/// Steps without descending progress after which a descent counts as blocked.
pub(crate) const STALL_STEPS: u32 = 3;
/// Per-step motion below which the tool counts as not moving (m).
pub(crate) const STALL_MOTION: f64 = 0.0005;
/// Servo dead band at waypoints (m).
pub(crate) const DEAD_BAND: f64 = 0.0008;
/// Finger readings below this mean the fingers closed on nothing.
pub(crate) const EMPTY_HAND_READING: f64 = 0.2;
/// Finger readings above this mean the fingers are (almost) fully open.
pub const OPEN_HAND_READING: f64 = 0.85;
/// Steps the fingers get to close on a block before the grasp is judged.
pub(crate) const CLOSE_MIN_STEPS: u32 = 2;
/// Longest wait for the fingers to settle on a block (steps).
pub(crate) const CLOSE_MAX_STEPS: u32 = 6;
/// Finger motion per step below which the fingers count as settled (reading units).
pub(crate) const FINGER_SETTLED_MOTION: f64 = 0.01;
/// A held block is never farther than this from the tool (m).
pub(crate) const IN_HAND_DISTANCE: f64 = 0.03;
/// Steps the release waits for the fingers to open before retreating.
pub(crate) const RELEASE_MIN_STEPS: u32 = 2;
/// Longest a skill stays in one phase before giving up (steps); a safety net against deadlock.
pub(crate) const PHASE_TIMEOUT_STEPS: u32 = 40;

/// Height at which the fingertips clear every block top by [`PASS_OVER_CLEARANCE`] (m).
pub fn clearance_height(view: &SceneView) -> f64 {
    let tallest = view.blue.top().max(view.green.top()).max(BLOCK_REST_Z + BLOCK_HALF);
    (tallest + PAD_DEPTH_BELOW_TOOL + PASS_OVER_CLEARANCE).min(TOOL_Z_MAX)
}

/// Whether the fingers are closed on `block`: a reading between empty and open, with the block
/// next to the tool.
pub fn holds(view: &SceneView, block: Block) -> bool {
    let opening = view.finger_opening();
    opening > EMPTY_HAND_READING && opening < OPEN_HAND_READING && view.tool_to(block) < IN_HAND_DISTANCE
}

/// The gripper command while travelling towards a grasp or an open-hand push: open, unless the
/// fingers are still closed and the tool is low among the blocks, where opening pads could
/// strike a block; then they stay closed until the tool is above everything.
pub(crate) fn open_when_clear(view: &SceneView) -> f32 {
    let high = view.tool[2] >= clearance_height(view) - WAYPOINT_TOLERANCE;
    if high || view.finger_opening() > EMPTY_HAND_READING { GRIP_OPEN } else { GRIP_CLOSE }
}

/// Whether the open hand is already low around `block` with both pads clear of it, so the tool
/// may slide sideways to centre on it without lifting first (e.g. right after a fence push).
pub(crate) fn straddles(view: &SceneView, block: &BlockView) -> bool {
    let pads_low = view.tool[2] - PAD_DEPTH_BELOW_TOOL < block.top() - 0.005;
    let open = view.finger_opening() > OPEN_HAND_READING;
    let inner_face = FINGER_TRAVEL * view.finger_opening();
    let across = (view.tool[1] - block.position[1]).abs() + block.reach_along([0.0, 1.0]).max(block.reach_along([0.0, -1.0]));
    let along = (view.tool[0] - block.position[0]).abs();
    pads_low && open && across < inner_face - 0.002 && along < BLOCK_HALF
}

/// Moves to `target` on a path that first rises to `safe_z` when the tool is low and far from
/// the target, so fingertips never sweep through the blocks. Returns the translation command.
pub(crate) fn transit(tool: Vec3, target: Vec3, safe_z: f64, speed: f64) -> [f64; 3] {
    let far = distance2([tool[0], tool[1]], [target[0], target[1]]) > 0.01;
    if far && tool[2] < safe_z - WAYPOINT_TOLERANCE {
        // Rise while moving only a little sideways: straight up with a third of the speed across.
        let up = servo(tool, [tool[0], tool[1], safe_z], speed, DEAD_BAND);
        let across = servo(tool, [target[0], target[1], tool[2]], speed / 3.0, DEAD_BAND);
        return [across[0], across[1], up[2]];
    }
    servo(tool, target, speed, DEAD_BAND)
}

/// Counts steps without progress towards a lower height.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct StallDetector {
    last_z: Option<f64>,
    still_steps: u32,
}

impl StallDetector {
    pub(crate) fn update(&mut self, z: f64) -> u32 {
        if let Some(last) = self.last_z {
            if last - z < STALL_MOTION {
                self.still_steps += 1;
            } else {
                self.still_steps = 0;
            }
        }
        self.last_z = Some(z);
        self.still_steps
    }
}

/// Opens the hand and backs off vertically to `retreat_z` (clipped to the EE box).
#[derive(Clone, Debug, PartialEq)]
pub struct Release {
    retreat_z: f64,
    steps: u32,
}

impl Release {
    /// A release that ends with the tool at `retreat_z` (m).
    pub fn new(retreat_z: f64) -> Release {
        Release { retreat_z: retreat_z.min(TOOL_Z_MAX), steps: 0 }
    }

    /// One control step.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        self.steps += 1;
        if self.steps > PHASE_TIMEOUT_STEPS {
            return SkillStatus::Failed;
        }
        if self.steps <= RELEASE_MIN_STEPS || view.finger_opening() < OPEN_HAND_READING {
            return SkillStatus::Running(hold(GRIP_OPEN));
        }
        let up = [view.commanded_tool[0], view.commanded_tool[1], self.retreat_z];
        if (view.tool[2] - self.retreat_z).abs() < WAYPOINT_TOLERANCE {
            return SkillStatus::Done;
        }
        SkillStatus::Running(action(servo(view.commanded_tool, up, FULL_SPEED, DEAD_BAND), GRIP_OPEN))
    }
}

/// Goes to a point and stays there with a gripper command; never finishes by itself.
#[derive(Clone, Debug, PartialEq)]
pub struct Hover {
    /// Tool target (m).
    pub target: Vec3,
    /// Gripper command held throughout.
    pub grip: f32,
    /// Speed cap (action units, Euclidean).
    pub speed: f64,
}

impl Hover {
    /// One control step.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        SkillStatus::Running(action(transit(view.commanded_tool, self.target, clearance_height(view), self.speed), self.grip))
    }

    /// Whether the tool is at the target.
    pub fn arrived(&self, view: &SceneView) -> bool {
        norm3(std::array::from_fn(|i| view.tool[i] - crate::motion::clip_to_workspace(self.target)[i])) < WAYPOINT_TOLERANCE
    }
}

/// Moves the tool at a constant velocity along a horizontal direction until it reaches `end`
/// (the Move-Object task wants a steady speed and almost no acceleration).
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    /// Unit direction on the tray.
    pub direction: Vec2,
    /// Speed (action units; 1 = 0.2 m/s).
    pub speed: f64,
    /// Where the sweep ends (tool position on the tray, m).
    pub end: Vec2,
    /// Gripper command held throughout.
    pub grip: f32,
}

impl Sweep {
    /// One control step.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        let tool = view.tool_xy();
        let remaining = (self.end[0] - tool[0]) * self.direction[0] + (self.end[1] - tool[1]) * self.direction[1];
        if remaining <= 0.0 {
            return SkillStatus::Done;
        }
        let v = [self.direction[0] * self.speed, self.direction[1] * self.speed, 0.0];
        SkillStatus::Running(action(v, self.grip))
    }
}

/// Presses straight down with the closed fingertips until the commanded tool is at `bottom_z`
/// (or for at most 20 steps): seats a block that the pads left caught
/// part-way into a slot.
#[derive(Clone, Debug, PartialEq)]
pub struct Press {
    /// Where to press (tool x, y; m).
    pub xy: Vec2,
    /// Lowest tool height (m).
    pub bottom_z: f64,
    /// Speed cap (action units).
    pub speed: f64,
    steps: u32,
}

/// A press gives up after this many steps.
const PRESS_TIMEOUT_STEPS: u32 = 20;

impl Press {
    /// Presses at `xy` down to `bottom_z`.
    pub fn new(xy: Vec2, bottom_z: f64, speed: f64) -> Press {
        Press { xy, bottom_z, speed, steps: 0 }
    }

    /// One control step.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        self.steps += 1;
        if self.steps > PRESS_TIMEOUT_STEPS || view.commanded_tool[2] <= self.bottom_z + DEAD_BAND {
            return SkillStatus::Done;
        }
        let target = [self.xy[0], self.xy[1], self.bottom_z];
        SkillStatus::Running(action(servo(view.commanded_tool, target, self.speed, DEAD_BAND / 4.0), GRIP_CLOSE))
    }
}

/// Any skill.
#[derive(Clone, Debug, PartialEq)]
pub enum Skill {
    /// See [`Press`].
    Press(Press),
    /// See [`Grasp`].
    Grasp(Grasp),
    /// See [`Carry`].
    Carry(Carry),
    /// See [`Release`].
    Release(Release),
    /// See [`Hover`].
    Hover(Hover),
    /// See [`Push`].
    Push(Push),
    /// See [`Sweep`].
    Sweep(Sweep),
    /// See [`TurnPush`].
    TurnPush(TurnPush),
}

impl Skill {
    /// One control step of whichever skill this is.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        match self {
            Skill::Grasp(s) => s.step(view),
            Skill::Carry(s) => s.step(view),
            Skill::Release(s) => s.step(view),
            Skill::Hover(s) => s.step(view),
            Skill::Press(s) => s.step(view),
            Skill::Push(s) => s.step(view),
            Skill::Sweep(s) => s.step(view),
            Skill::TurnPush(s) => s.step(view),
        }
    }
}
