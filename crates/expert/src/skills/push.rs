//! The clearing push: shove a block a measured distance with the closed fingertips.

use super::*;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PushPhase {
    Approach,
    Descend,
    Push,
    Withdraw,
}

/// Pushes a block along a horizontal direction with the closed fingertips, by a distance
/// measured on the block, then backs off and rises.
#[derive(Clone, Debug, PartialEq)]
pub struct Push {
    block: Block,
    direction: Vec2,
    distance: f64,
    speed: f64,
    start_block_xy: Option<Vec2>,
    phase: PushPhase,
    steps: u32,
    stall: StallDetector,
}

/// Tool height while pushing: fingertips just above the floor (m).
pub(crate) const PUSH_TOOL_Z: f64 = TOOL_Z_MIN + 0.001;
/// Gap between the fingertips and the block before the push starts (m).
pub(crate) const PUSH_START_GAP: f64 = 0.006;
/// Speed of a push (action units).
pub(crate) const PUSH_SPEED: f64 = 0.8;
/// Half the size of the closed fingertips along the base x and y axes (m).
pub(crate) const CLOSED_TIP_HALF: Vec2 = [PAD_HALF_WIDTH, PAD_THICKNESS];

impl Push {
    /// Pushes `block` along the unit vector `direction` (on the tray) by `distance` (m).
    pub fn new(block: Block, direction: Vec2, distance: f64) -> Push {
        Push {
            block,
            direction,
            distance,
            speed: PUSH_SPEED,
            start_block_xy: None,
            phase: PushPhase::Approach,
            steps: 0,
            stall: StallDetector::default(),
        }
    }

    /// The block being pushed.
    pub fn block(&self) -> Block {
        self.block
    }

    /// The push direction (unit vector on the tray).
    pub fn direction(&self) -> Vec2 {
        self.direction
    }

    /// How far the block is to move (m).
    pub fn distance(&self) -> f64 {
        self.distance
    }

    fn set_phase(&mut self, phase: PushPhase) {
        self.phase = phase;
        self.steps = 0;
        self.stall = StallDetector::default();
    }

    fn tip_reach(&self) -> f64 {
        CLOSED_TIP_HALF[0] * self.direction[0].abs() + CLOSED_TIP_HALF[1] * self.direction[1].abs()
    }

    /// One control step.
    pub fn step(&mut self, view: &SceneView) -> SkillStatus {
        self.steps += 1;
        if self.steps > PHASE_TIMEOUT_STEPS {
            return SkillStatus::Failed;
        }
        let block: &BlockView = view.block(self.block);
        let u = self.direction;
        let behind = block.reach_along([-u[0], -u[1]]) + self.tip_reach() + PUSH_START_GAP;
        let start = [block.position[0] - u[0] * behind, block.position[1] - u[1] * behind];
        match self.phase {
            PushPhase::Approach => {
                let above = [start[0], start[1], clearance_height(view)];
                if distance2(view.tool_xy(), start) < WAYPOINT_TOLERANCE {
                    self.set_phase(PushPhase::Descend);
                    return self.step(view);
                }
                SkillStatus::Running(action(transit(view.commanded_tool, above, clearance_height(view), FULL_SPEED), GRIP_CLOSE))
            }
            PushPhase::Descend => {
                if (view.tool[2] - PUSH_TOOL_Z).abs() < GRASP_HEIGHT_TOLERANCE {
                    self.start_block_xy = Some(block.xy());
                    self.set_phase(PushPhase::Push);
                    return self.step(view);
                }
                if self.stall.update(view.tool[2]) >= STALL_STEPS {
                    return SkillStatus::Failed;
                }
                SkillStatus::Running(action(
                    servo(view.commanded_tool, [start[0], start[1], PUSH_TOOL_Z], FULL_SPEED, DEAD_BAND / 2.0),
                    GRIP_CLOSE,
                ))
            }
            PushPhase::Push => {
                let origin = self.start_block_xy.unwrap_or(block.xy());
                let moved = (block.position[0] - origin[0]) * u[0] + (block.position[1] - origin[1]) * u[1];
                if moved >= self.distance || self.steps > (self.distance / (self.speed * STEP_PER_UNIT)) as u32 + 8 {
                    self.set_phase(PushPhase::Withdraw);
                    return self.step(view);
                }
                let ahead = [view.tool[0] + u[0], view.tool[1] + u[1], PUSH_TOOL_Z];
                SkillStatus::Running(action(servo(view.commanded_tool, ahead, self.speed, 0.0), GRIP_CLOSE))
            }
            PushPhase::Withdraw => {
                let z = clearance_height(view);
                if view.tool[2] > z - WAYPOINT_TOLERANCE {
                    return SkillStatus::Done;
                }
                // Back off a little while rising, so the tip does not drag the block.
                let back = [view.tool[0] - u[0] * 0.01, view.tool[1] - u[1] * 0.01, z];
                SkillStatus::Running(action(servo(view.commanded_tool, back, FULL_SPEED, DEAD_BAND), GRIP_CLOSE))
            }
        }
    }
}
