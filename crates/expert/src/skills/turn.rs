//! Turning pushes: spin and fence pushes that change a block's yaw, with feedback.

use super::push::{CLOSED_TIP_HALF, PUSH_TOOL_Z};
use super::*;

/// Which part of the hand pushes in a [`TurnPush`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pusher {
    /// The closed fingertips (20 mm along x, 24 mm along y).
    ClosedTip,
    /// The inner face of the trailing pad of the open hand (a 20 mm wide fence); the block
    /// sits between the open pads while it is pushed.
    OpenPad,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TurnPhase {
    Approach,
    Descend,
    Push,
    BackOff,
}

/// After a fingertip push the tool backs off this far along the push while rising above the
/// blocks, so that opening the fingers or moving on does not knock the block (m).
const TURN_BACK_OFF: f64 = 0.015;

/// A push that turns a block about the vertical, with feedback on its yaw: the block is pushed
/// along `direction` (a base axis) with the tool placed `lateral` (m, along the other base axis,
/// positive sense) off the block's centre line, at constant speed, until its yaw is within `stop_yaw` or the
/// tool has travelled `max_travel`. It ends with the hand still at the block.
///
/// Two uses, both measured in this simulator (blocks barely turn under ordinary pushes: the
/// pads' friction holds them, and a push through a corner mostly translates them):
/// - *spin* ([`TurnPush::spin`]): the closed fingertips push along x on the block's +y side
///   (+x turns it clockwise, −x anticlockwise) and follow its turning corner; on the −y side
///   the same push turns it much less (the closed fingers are not symmetric under load);
/// - *fence*: the open hand's trailing pad pushes along y, the tool a few millimetres off the
///   block's centre, and squares a block within about ±12° to a few tenths of a degree.
#[derive(Clone, Debug, PartialEq)]
pub struct TurnPush {
    block: Block,
    pusher: Pusher,
    direction: Vec2,
    lateral: f64,
    speed: f64,
    max_travel: f64,
    stop_yaw: f64,
    phase: TurnPhase,
    steps: u32,
    travelled: f64,
    settled_steps: u32,
    back_off_from: Option<Vec2>,
    follow_edge: Option<f64>,
    start_yaw_sign: Option<f64>,
    stall: StallDetector,
}

/// A spin push slows down in proportion to the yaw below this (rad) ...
const SPIN_SLOWDOWN_YAW: f64 = 10.0 * std::f64::consts::PI / 180.0;
/// ... to no less than this fraction of its speed.
const SPIN_MIN_SPEED_FRACTION: f64 = 0.3;
/// A yaw of the opposite sign within this band (rad) means the push turned the block through
/// zero; beyond it the sign change is the cube's 90° wrap-around.
const CROSSING_BAND: f64 = 0.35;

/// Gap between the pusher and the block before a turning push starts (m).
const TURN_START_GAP: f64 = 0.003;
/// Consecutive steps the yaw must stay within the stop band before a turning push ends.
const TURN_SETTLED_STEPS: u32 = 1;

impl TurnPush {
    /// A turning push of `block` by `pusher` along the unit axis `direction`.
    pub fn new(block: Block, pusher: Pusher, direction: Vec2, lateral: f64, speed: f64, max_travel: f64, stop_yaw: f64) -> TurnPush {
        TurnPush {
            block,
            pusher,
            direction,
            lateral,
            speed,
            max_travel,
            stop_yaw,
            phase: TurnPhase::Approach,
            steps: 0,
            travelled: 0.0,
            settled_steps: 0,
            back_off_from: None,
            follow_edge: None,
            start_yaw_sign: None,
            stall: StallDetector::default(),
        }
    }

    /// A spin push along x whose fingertips follow the turning block so that their near edge
    /// stays `overlap` (m) inside the block's extreme point on its +y side: the contact stays
    /// near the corner, with a long lever arm, until the yaw reaches `stop_yaw`.
    pub fn spin(block: Block, direction_x: f64, overlap: f64, speed: f64, max_travel: f64, stop_yaw: f64) -> TurnPush {
        TurnPush {
            follow_edge: Some(overlap),
            ..TurnPush::new(block, Pusher::ClosedTip, [direction_x.signum(), 0.0], 0.0, speed, max_travel, stop_yaw)
        }
    }

    /// The tool's offset from the block's centre line now (m).
    fn current_lateral(&self, view: &SceneView) -> f64 {
        match self.follow_edge {
            Some(overlap) => view.block(self.block).reach_along([0.0, 1.0]) - overlap + CLOSED_TIP_HALF[1],
            None => self.lateral,
        }
    }

    /// The block being turned.
    pub fn block(&self) -> Block {
        self.block
    }

    fn set_phase(&mut self, phase: TurnPhase) {
        self.phase = phase;
        self.steps = 0;
        self.stall = StallDetector::default();
    }

    fn grip(&self) -> f32 {
        match self.pusher {
            Pusher::ClosedTip => GRIP_CLOSE,
            Pusher::OpenPad => GRIP_OPEN,
        }
    }

    /// How far ahead of the tool axis the pushing face is, along the push (m).
    fn face_ahead(&self) -> f64 {
        match self.pusher {
            Pusher::ClosedTip => CLOSED_TIP_HALF[0] * self.direction[0].abs() + CLOSED_TIP_HALF[1] * self.direction[1].abs(),
            Pusher::OpenPad => -FINGER_TRAVEL,
        }
    }

    /// Where the tool starts the push, on the tray plane.
    pub fn start(&self, view: &SceneView) -> Vec2 {
        let block = view.block(self.block);
        let u = self.direction;
        let behind = block.reach_along([-u[0], -u[1]]) + TURN_START_GAP + self.face_ahead();
        let side = [u[1].abs(), u[0].abs()]; // the perpendicular base axis, positive sense
        let lateral = self.current_lateral(view);
        [block.position[0] - u[0] * behind + side[0] * lateral, block.position[1] - u[1] * behind + side[1] * lateral]
    }

    /// One control step.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        self.steps += 1;
        if self.steps > PHASE_TIMEOUT_STEPS {
            return SkillStatus::Failed;
        }
        let grip = self.grip();
        let start = self.start(view);
        match self.phase {
            TurnPhase::Approach => {
                // Open pads need their fingers open before they come down around the block.
                let ready = self.pusher == Pusher::ClosedTip || view.finger_opening() > OPEN_HAND_READING;
                if ready && (distance2(view.tool_xy(), start) < WAYPOINT_TOLERANCE || self.low_path_clear(view, start)) {
                    self.set_phase(TurnPhase::Descend);
                    return self.step(view);
                }
                let above = [start[0], start[1], clearance_height(view)];
                let grip = if self.pusher == Pusher::OpenPad { open_when_clear(view) } else { grip };
                SkillStatus::Running(action(transit(view.commanded_tool, above, clearance_height(view), FULL_SPEED), grip))
            }
            TurnPhase::Descend => {
                if (view.tool[2] - PUSH_TOOL_Z).abs() < GRASP_HEIGHT_TOLERANCE && distance2(view.tool_xy(), start) < WAYPOINT_TOLERANCE {
                    self.set_phase(TurnPhase::Push);
                    return self.step(view);
                }
                if view.tool[2] - PUSH_TOOL_Z > 0.004 && self.stall.update(view.tool[2]) >= STALL_STEPS {
                    return SkillStatus::Failed;
                }
                SkillStatus::Running(action(
                    servo(view.commanded_tool, [start[0], start[1], TOOL_Z_MIN - 0.01], FULL_SPEED, DEAD_BAND / 2.0),
                    grip,
                ))
            }
            TurnPhase::Push => {
                let yaw = view.block(self.block).yaw();
                let start_sign = *self.start_yaw_sign.get_or_insert(yaw.signum());
                // Crossing zero between two steps counts as reaching it.
                if yaw.abs() < self.stop_yaw || (yaw.signum() != start_sign && yaw.abs() < CROSSING_BAND) {
                    self.settled_steps += 1;
                } else {
                    self.settled_steps = 0;
                }
                if self.settled_steps >= TURN_SETTLED_STEPS || self.travelled >= self.max_travel {
                    if self.pusher == Pusher::OpenPad {
                        return SkillStatus::Done;
                    }
                    self.back_off_from = Some(view.tool_xy());
                    self.set_phase(TurnPhase::BackOff);
                    return self.step(view);
                }
                // Slow down close to square so the block stops near zero rather than past it.
                let speed = if self.follow_edge.is_some() {
                    self.speed * (yaw.abs() / SPIN_SLOWDOWN_YAW).clamp(SPIN_MIN_SPEED_FRACTION, 1.0)
                } else {
                    self.speed
                };
                self.travelled += speed * STEP_PER_UNIT;
                let u = self.direction;
                let mut command = [u[0] * speed, u[1] * speed, 0.0];
                if self.follow_edge.is_some() {
                    // Track the block's turning corner across the push.
                    let side = [u[1].abs(), u[0].abs()];
                    let block = view.block(self.block);
                    let lateral = self.current_lateral(view);
                    let want = [block.position[0] + side[0] * lateral, block.position[1] + side[1] * lateral];
                    for axis in 0..2 {
                        if side[axis] > 0.5 {
                            command[axis] = ((want[axis] - view.commanded_tool[axis]) * SERVO_GAIN).clamp(-1.0, 1.0);
                        }
                    }
                }
                SkillStatus::Running(action(command, grip))
            }
            TurnPhase::BackOff => {
                // Back away from the block and rise above it, so that whatever comes next can
                // open the fingers without striking it.
                let from = self.back_off_from.unwrap_or(view.tool_xy());
                let u = self.direction;
                let back = [from[0] - u[0] * TURN_BACK_OFF, from[1] - u[1] * TURN_BACK_OFF, clearance_height(view)];
                if view.tool[2] > back[2] - WAYPOINT_TOLERANCE {
                    return SkillStatus::Done;
                }
                SkillStatus::Running(action(servo(view.commanded_tool, back, FULL_SPEED, DEAD_BAND), grip))
            }
        }
    }

    /// Whether the closed fingertips can go from where they are to `start` at pushing height
    /// without touching either block (so a repeated push need not lift over the block first).
    fn low_path_clear(&self, view: &SceneView, start: Vec2) -> bool {
        const SAMPLES: usize = 8;
        const MARGIN: f64 = 0.003;
        if self.pusher != Pusher::ClosedTip || view.tool[2] > PUSH_TOOL_Z + 0.01 || view.finger_opening() > EMPTY_HAND_READING {
            return false;
        }
        let from = view.tool_xy();
        let outlines = [view.blue.outline(), view.green.outline()];
        (0..=SAMPLES).all(|k| {
            let t = k as f64 / SAMPLES as f64;
            let p = [from[0] + (start[0] - from[0]) * t, from[1] + (start[1] - from[1]) * t];
            let tip = crate::scene_view::Footprint::rectangle(p, CLOSED_TIP_HALF);
            outlines.iter().all(|o| !tip.overlaps(o, MARGIN))
        })
    }
}
