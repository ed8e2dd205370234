//! Open-Gripper and Close-Gripper: bring the tool near a block, keep it nearly still and hold
//! the gripper command (success: within 10 cm of a block, slower than 8 cm/s, for 12 steps).

use super::{Finished, SkillPolicy};
use crate::motion::{GRIP_CLOSE, GRIP_OPEN};
use crate::scene_view::{Block, SceneView};
use crate::skills::{Hover, Skill};
use lfgp_sim::Task;

/// Height above the nearest block's centre where the tool waits (m): well inside the 10 cm
/// success radius and clear of the block.
const WAIT_HEIGHT_ABOVE_BLOCK: f64 = 0.06;
/// Tool already this close to a block (m) waits where it is.
const CLOSE_ENOUGH: f64 = 0.08;
/// Speed cap while approaching (action units; 0.2 = 4 cm/s, half the success limit), so the
/// success condition holds even while still moving.
const APPROACH_SPEED: f64 = 0.2;

/// The Open-Gripper or Close-Gripper expert.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GripperPolicy {
    closed: bool,
}

impl GripperPolicy {
    /// Opens the gripper near a block.
    pub fn open() -> GripperPolicy {
        GripperPolicy { closed: false }
    }

    /// Closes the gripper near a block.
    pub fn close() -> GripperPolicy {
        GripperPolicy { closed: true }
    }
}

impl SkillPolicy for GripperPolicy {
    fn task(&self) -> Task {
        if self.closed { Task::CloseGripper } else { Task::OpenGripper }
    }

    fn next_skill(&mut self, view: &SceneView, _finished: Option<Finished>) -> Skill {
        let grip = if self.closed { GRIP_CLOSE } else { GRIP_OPEN };
        let nearest = if view.tool_to(Block::Blue) <= view.tool_to(Block::Green) { Block::Blue } else { Block::Green };
        let target = if view.tool_to(nearest) < CLOSE_ENOUGH {
            view.commanded_tool
        } else {
            let p = view.block(nearest).position;
            [p[0], p[1], p[2] + WAIT_HEIGHT_ABOVE_BLOCK]
        };
        Skill::Hover(Hover { target, grip, speed: APPROACH_SPEED })
    }
}
