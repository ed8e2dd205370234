//! The experts that handle the blue block on its own: Reach (tool at the block), Lift (block
//! 6 cm up, held) and Move-Object (block carried at a steady speed for a second).

use super::{Finished, SkillPolicy, pick_up};
use crate::motion::{FINGER_TRAVEL, GRIP_CLOSE, PAD_DEPTH_BELOW_TOOL, PAD_THICKNESS, TOOL_Z_MIN};
use crate::planning::clearing_push;
use crate::scene_view::{Block, Footprint, SceneView, Vec2};
use crate::skills::{Carry, Destination, Grasp, Hover, PASS_OVER_CLEARANCE, Skill, Sweep, holds};
use lfgp_sim::Task;
use lfgp_sim::scene::{BLOCK_REST_Z, EE_LIMITS};

/// Tool placements around the blue block tried for Reach, as (x offset, height above the
/// centre) in metres, best first; all within 1.1 cm of the centre (success needs < 1.5 cm).
const REACH_PLACEMENTS: [(f64, f64); 7] =
    [(0.0, 0.004), (0.006, 0.004), (-0.006, 0.004), (0.0, 0.010), (0.009, 0.0), (-0.009, 0.0), (0.0, 0.0)];
/// Clearance kept between the open pads and the green block while reaching (m).
const REACH_PAD_CLEARANCE: f64 = 0.003;

/// Reach: fingers open around the blue block, tool at its centre.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReachPolicy;

impl ReachPolicy {
    fn placement(view: &SceneView) -> Option<(f64, f64)> {
        let (blue, green) = (&view.blue, &view.green);
        let outline = green.outline();
        REACH_PLACEMENTS.iter().copied().find(|&(dx, dz)| {
            let tool_z = (blue.position[2] + dz).max(TOOL_Z_MIN);
            if green.top() < tool_z - PAD_DEPTH_BELOW_TOOL - 0.002 {
                return true;
            }
            let tool: Vec2 = [blue.position[0] + dx, blue.position[1]];
            [1.0, -1.0].iter().all(|side| {
                let pad = Footprint::rectangle(
                    [tool[0], tool[1] + side * (FINGER_TRAVEL + PAD_THICKNESS / 2.0)],
                    [crate::motion::PAD_HALF_WIDTH, PAD_THICKNESS / 2.0],
                );
                !pad.overlaps(&outline, REACH_PAD_CLEARANCE)
            })
        })
    }
}

impl SkillPolicy for ReachPolicy {
    fn task(&self) -> Task {
        Task::Reach
    }

    fn next_skill(&mut self, view: &SceneView, _finished: Option<Finished>) -> Skill {
        match Self::placement(view) {
            Some((dx, dz)) => Skill::Grasp(Grasp::surround(Block::Blue, dz, [dx, 0.0])),
            None => clearing_push(view, Block::Blue, 0.0).map(Skill::Push).unwrap_or(Skill::Grasp(Grasp::surround(
                Block::Blue,
                0.0,
                [0.0, 0.0],
            ))),
        }
    }
}

/// Height of the blue block's centre when lifted (m): 8.5 cm above resting, 2.5 cm more than
/// the success threshold.
const LIFT_CENTRE_Z: f64 = BLOCK_REST_Z + 0.085;

/// Lift: grasp the blue block and hold it up.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LiftPolicy;

impl SkillPolicy for LiftPolicy {
    fn task(&self) -> Task {
        Task::Lift
    }

    fn next_skill(&mut self, view: &SceneView, finished: Option<Finished>) -> Skill {
        if holds(view, Block::Blue) {
            let lifted = matches!(finished, Some(Finished { skill: Skill::Carry(_), succeeded: true }));
            if lifted {
                return Skill::Hover(Hover { target: view.commanded_tool, grip: GRIP_CLOSE, speed: 0.5 });
            }
            let [x, y, _] = view.blue.position;
            return Skill::Carry(Carry::new(Block::Blue, Destination::Point([x, y, LIFT_CENTRE_Z])));
        }
        pick_up(view, Block::Blue, 0.0)
    }
}

/// Speed of the Move-Object sweep (action units): 0.45 = 9 cm/s, well above the 5 cm/s needed.
const MOVE_SPEED: f64 = 0.45;
/// Room kept to the EE box edge at the end of a sweep (m).
const MOVE_EDGE_MARGIN: f64 = 0.01;
/// Headings tried for the sweep: the 8 compass directions.
const MOVE_HEADINGS: usize = 8;

/// Move-Object: grasp the blue block, lift it clear and carry it in a straight line at a
/// steady speed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MoveObjectPolicy;

impl MoveObjectPolicy {
    /// The straight sweep from the tool's position with the most room before the EE box edge.
    fn longest_sweep(view: &SceneView) -> Sweep {
        let tool = view.tool_xy();
        let room = |u: Vec2| -> f64 {
            (0..2)
                .map(|axis| {
                    let [lo, hi] = EE_LIMITS[axis];
                    if u[axis] > 1e-9 {
                        (hi - MOVE_EDGE_MARGIN - tool[axis]) / u[axis]
                    } else if u[axis] < -1e-9 {
                        (lo + MOVE_EDGE_MARGIN - tool[axis]) / u[axis]
                    } else {
                        f64::INFINITY
                    }
                })
                .fold(f64::INFINITY, f64::min)
        };
        let (u, length) = (0..MOVE_HEADINGS)
            .map(|k| {
                let angle = k as f64 * std::f64::consts::TAU / MOVE_HEADINGS as f64;
                let u = [angle.cos(), angle.sin()];
                (u, room(u))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or(([1.0, 0.0], 0.0));
        Sweep { direction: u, speed: MOVE_SPEED, end: [tool[0] + u[0] * length, tool[1] + u[1] * length], grip: GRIP_CLOSE }
    }
}

impl SkillPolicy for MoveObjectPolicy {
    fn task(&self) -> Task {
        Task::MoveObject
    }

    fn next_skill(&mut self, view: &SceneView, finished: Option<Finished>) -> Skill {
        if holds(view, Block::Blue) {
            let carry_z = view.green.top() + PASS_OVER_CLEARANCE + crate::scene_view::BLOCK_HALF;
            let lifted =
                view.blue.position[2] > carry_z - 0.005 || matches!(finished, Some(Finished { skill: Skill::Carry(_), succeeded: true }));
            if !lifted {
                let [x, y, _] = view.blue.position;
                return Skill::Carry(Carry::new(Block::Blue, Destination::Point([x, y, carry_z])));
            }
            return Skill::Sweep(Self::longest_sweep(view));
        }
        pick_up(view, Block::Blue, 0.0)
    }
}
