//! The grasp skill: hover over a block, descend around it, close.

use super::*;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum GraspPhase {
    Approach,
    Descend,
    Close,
}

/// Grasps a block: hover above it with the fingers open, descend to the grasp height and close.
/// Made with [`Grasp::surround`], it stops before closing and stays with the fingers around the
/// block (the Reach task).
#[derive(Clone, Debug, PartialEq)]
pub struct Grasp {
    block: Block,
    height_above_centre: f64,
    offset: Vec2,
    close: bool,
    phase: GraspPhase,
    steps: u32,
    stall: StallDetector,
}

impl Grasp {
    /// A grasp of `block` with the tool `height_above_centre` above its centre and displaced by
    /// `offset` on the tray plane (to keep the finger pads off the other block).
    pub fn new(block: Block, height_above_centre: f64, offset: Vec2) -> Grasp {
        Grasp { block, height_above_centre, offset, close: true, phase: GraspPhase::Approach, steps: 0, stall: StallDetector::default() }
    }

    /// Like [`Grasp::new`], but the fingers stay open around the block and the skill runs until
    /// the expert stops it.
    pub fn surround(block: Block, height_above_centre: f64, offset: Vec2) -> Grasp {
        Grasp { close: false, ..Grasp::new(block, height_above_centre, offset) }
    }

    /// The block being grasped.
    pub fn block(&self) -> Block {
        self.block
    }

    fn set_phase(&mut self, phase: GraspPhase) {
        self.phase = phase;
        self.steps = 0;
        self.stall = StallDetector::default();
    }

    /// One control step.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        self.steps += 1;
        if self.steps > PHASE_TIMEOUT_STEPS && self.close {
            return SkillStatus::Failed;
        }
        let target_block = view.block(self.block);
        let [x, y] = [target_block.position[0] + self.offset[0], target_block.position[1] + self.offset[1]];
        let grasp_z = (target_block.position[2] + self.height_above_centre).max(TOOL_Z_MIN);
        match self.phase {
            GraspPhase::Approach => {
                let hover = [x, y, (grasp_z + HOVER_ABOVE_GRASP).max(clearance_height(view))];
                let xy_error = distance2(view.tool_xy(), [x, y]);
                if (xy_error < DESCENT_START_XY && view.tool[2] < hover[2] + 0.02) || straddles(view, target_block) {
                    self.set_phase(GraspPhase::Descend);
                    return self.step(view);
                }
                SkillStatus::Running(action(transit(view.commanded_tool, hover, clearance_height(view), FULL_SPEED), open_when_clear(view)))
            }
            GraspPhase::Descend => {
                // At the bottom of the EE box, aim below it: the box stops the tool exactly there,
                // and the descent does not slow down on the way.
                let aim_z = if grasp_z <= TOOL_Z_MIN + GRASP_HEIGHT_TOLERANCE { TOOL_Z_MIN - 0.01 } else { grasp_z };
                let target = [x, y, aim_z];
                let z_error = view.tool[2] - grasp_z;
                if self.close && z_error.abs() < GRASP_HEIGHT_TOLERANCE && distance2(view.tool_xy(), [x, y]) < WAYPOINT_TOLERANCE {
                    self.set_phase(GraspPhase::Close);
                    return self.step(view);
                }
                if z_error > 0.004 && self.stall.update(view.tool[2]) >= STALL_STEPS {
                    // Something under the fingertips: let the expert re-plan.
                    return SkillStatus::Failed;
                }
                SkillStatus::Running(action(servo(view.commanded_tool, target, FULL_SPEED, DEAD_BAND / 2.0), GRIP_OPEN))
            }
            GraspPhase::Close => {
                let settled = self.steps > CLOSE_MIN_STEPS && view.finger_motion() < FINGER_SETTLED_MOTION;
                if settled || self.steps > CLOSE_MAX_STEPS {
                    return if view.finger_opening() > EMPTY_HAND_READING && view.finger_opening() < OPEN_HAND_READING {
                        SkillStatus::Done
                    } else {
                        SkillStatus::Failed
                    };
                }
                SkillStatus::Running(hold(GRIP_CLOSE))
            }
        }
    }
}
