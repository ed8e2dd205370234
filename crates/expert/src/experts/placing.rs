//! The experts that put a block somewhere: Stack (blue on green), Unstack-Stack (green off blue,
//! then blue on green), Unstack (green off blue onto the tray) and Bring (blue onto its zone).
//!
//! Each chooses its next skill from the scene: take away a block that is in the way, grasp the
//! block to move, carry it, let go, and once the goal holds, wait above it with the hand open.

use super::{Finished, SkillPolicy, pick_up};
use crate::motion::GRIP_OPEN;
use crate::motion::PAD_DEPTH_BELOW_TOOL;
use crate::planning::{PadCheck, direction, free_spot, keeps_other_graspable, placement_clear};
use crate::scene_view::{Block, SceneView, Vec2, distance2, distance3};
use crate::skills::{Carry, Destination, Hover, PASS_OVER_CLEARANCE, Release, Skill, holds};
use lfgp_sim::Task;
use lfgp_sim::scene::{BLOCK_REST_Z, BLOCK_SIZE, ZONE_CENTRES};

/// Height the tool waits at once the task is done (m).
const RETREAT_Z: f64 = 0.21;
/// A placed block is let go this far above its resting height (m).
const DROP_GAP: f64 = 0.002;
/// Horizontal tolerance on a block stacked on the other (m).
const STACKED_XY: f64 = 0.02;
/// Vertical tolerance on a block stacked on the other (m).
const STACKED_Z: f64 = 0.006;
/// The Bring target: the blue zone at the tray floor, where a resting block's centre is 2 cm up.
const BLUE_ZONE: [f64; 3] = ZONE_CENTRES[0];
/// Bring succeeds within 3 cm of the zone point; the expert aims within this of its centre (m).
const BRING_AIM_RADIUS: f64 = 0.018;
/// A block counts as brought when it is this close to the zone point (m).
const BROUGHT_DISTANCE: f64 = 0.027;
/// A block being moved out of the way ends at least this far from the blue zone centre (m).
const AWAY_FROM_ZONE: f64 = 0.07;

/// Whether `top` rests on `base`.
fn rests_on(view: &SceneView, top: Block, base: Block) -> bool {
    let (t, b) = (view.block(top), view.block(base));
    distance2(t.xy(), b.xy()) < STACKED_XY && (t.position[2] - b.position[2] - BLOCK_SIZE).abs() < STACKED_Z
}

/// Whether `finished` is a carry that ended as intended.
fn carried(finished: &Option<Finished>) -> bool {
    matches!(finished, Some(Finished { skill: Skill::Carry(_), succeeded: true }))
}

/// Waits above where the tool is, out of the way, hand open.
fn wait_above(view: &SceneView) -> Skill {
    Skill::Hover(Hover {
        target: [view.commanded_tool[0], view.commanded_tool[1], RETREAT_Z.max(view.commanded_tool[2])],
        grip: GRIP_OPEN,
        speed: 1.0,
    })
}

/// Releases, or carries `block` (held) to wherever `destination` says. After letting go the
/// tool backs off to `retreat_z`.
fn deliver(block: Block, destination: Destination, finished: &Option<Finished>, retreat_z: f64) -> Skill {
    if carried(finished) { Skill::Release(Release::new(retreat_z)) } else { Skill::Carry(Carry::new(block, destination)) }
}

/// Just high enough for the fingertips to clear a block put down on the floor (m): the tool
/// backs off this far when more work follows.
fn clear_of_floor_block() -> f64 {
    BLOCK_REST_Z + crate::scene_view::BLOCK_HALF + PAD_DEPTH_BELOW_TOOL + PASS_OVER_CLEARANCE / 2.0
}

/// A floor spot for `block` near where it is (kept clear of the other block's grasp), at the
/// height it is let go from.
fn floor_spot_near(view: &SceneView, block: Block, near: Vec2, acceptable: impl Fn(Vec2) -> bool) -> Destination {
    let spot = free_spot(view, block, near, |xy| keeps_other_graspable(view, block, xy) && acceptable(xy))
        .or_else(|| free_spot(view, block, near, &acceptable))
        .unwrap_or(near);
    Destination::Point([spot[0], spot[1], BLOCK_REST_Z + DROP_GAP])
}

/// Stack and Unstack-Stack: blue on green, green taken off blue first if it is on it.
#[derive(Clone, Debug, PartialEq)]
pub struct StackPolicy {
    task: Task,
}

impl StackPolicy {
    /// The policy for `Task::Stack` or `Task::UnstackStack` (the same behaviour: both start by
    /// clearing green off blue when it is there).
    pub fn new(task: Task) -> StackPolicy {
        StackPolicy { task }
    }
}

impl SkillPolicy for StackPolicy {
    fn task(&self) -> Task {
        self.task
    }

    fn next_skill(&mut self, view: &SceneView, finished: Option<Finished>) -> Skill {
        if holds(view, Block::Green) {
            return deliver(
                Block::Green,
                floor_spot_near(view, Block::Green, view.green.xy(), |_| true),
                &finished,
                clear_of_floor_block(),
            );
        }
        if rests_on(view, Block::Green, Block::Blue) {
            return pick_up(view, Block::Green, 0.0);
        }
        if holds(view, Block::Blue) {
            return deliver(Block::Blue, Destination::OnTopOf { base: Block::Green, gap: DROP_GAP }, &finished, RETREAT_Z);
        }
        if rests_on(view, Block::Blue, Block::Green) {
            return wait_above(view);
        }
        pick_up(view, Block::Blue, 0.0)
    }
}

/// Unstack: green off blue, put down flat on the tray.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UnstackPolicy;

impl SkillPolicy for UnstackPolicy {
    fn task(&self) -> Task {
        Task::Unstack
    }

    fn next_skill(&mut self, view: &SceneView, finished: Option<Finished>) -> Skill {
        if holds(view, Block::Green) {
            return deliver(Block::Green, floor_spot_near(view, Block::Green, view.green.xy(), |_| true), &finished, RETREAT_Z);
        }
        if view.green.is_on_floor() {
            return wait_above(view);
        }
        pick_up(view, Block::Green, 0.0)
    }
}

/// Bring: blue put down on its zone. When green leaves no room there, blue is brought in low
/// from the side away from green and shoves it aside on the way.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BringPolicy {
    /// Blue has been carried to the staging point of a low approach.
    staged: bool,
}

/// How far from the zone a low approach starts (m).
const STAGING_DISTANCE: f64 = 0.065;
/// Height of blue's centre on a low approach: its bottom just above the floor (m).
const LOW_APPROACH_Z: f64 = BLOCK_REST_Z + DROP_GAP;

impl BringPolicy {
    /// The point closest to the zone centre where blue fits next to green.
    fn aim(view: &SceneView) -> Option<Vec2> {
        const RINGS: usize = 6;
        const PER_RING: usize = 16;
        let centre = [BLUE_ZONE[0], BLUE_ZONE[1]];
        std::iter::once(centre)
            .chain((1..=RINGS).flat_map(|ring| {
                let r = BRING_AIM_RADIUS * ring as f64 / RINGS as f64;
                (0..PER_RING).map(move |k| {
                    let a = k as f64 * std::f64::consts::TAU / PER_RING as f64;
                    [centre[0] + r * a.cos(), centre[1] + r * a.sin()]
                })
            }))
            .find(|&xy| placement_clear(view, Block::Blue, xy, DROP_GAP, PadCheck::Closed))
    }

    /// Where a low approach starts: beyond the zone, on the side away from green.
    fn staging_point(view: &SceneView) -> Vec2 {
        let zone = [BLUE_ZONE[0], BLUE_ZONE[1]];
        let away = direction(view.green.xy(), zone);
        let limit = lfgp_sim::scene::TRAY_FLOOR_HALF - 0.035;
        let clamp = |v: f64, c: f64| v.clamp(c - limit, c + limit);
        [
            clamp(zone[0] + away[0] * STAGING_DISTANCE, lfgp_sim::scene::TRAY_CENTRE[0]),
            clamp(zone[1] + away[1] * STAGING_DISTANCE, lfgp_sim::scene::TRAY_CENTRE[1]),
        ]
    }
}

impl SkillPolicy for BringPolicy {
    fn task(&self) -> Task {
        Task::Bring
    }

    fn reset(&mut self, _view: &SceneView) {
        self.staged = false;
    }

    fn next_skill(&mut self, view: &SceneView, finished: Option<Finished>) -> Skill {
        let zone = [BLUE_ZONE[0], BLUE_ZONE[1]];
        if holds(view, Block::Green) {
            let away = floor_spot_near(view, Block::Green, view.green.xy(), |xy| distance2(xy, zone) > AWAY_FROM_ZONE);
            return deliver(Block::Green, away, &finished, clear_of_floor_block());
        }
        if holds(view, Block::Blue) {
            if let Some(aim) = Self::aim(view) {
                return deliver(Block::Blue, Destination::Point([aim[0], aim[1], BLOCK_REST_Z + DROP_GAP]), &finished, RETREAT_Z);
            }
            // No room: stage beyond the zone, then slide in low, pushing green along.
            if self.staged && carried(&finished) {
                self.staged = false;
                return Skill::Release(Release::new(RETREAT_Z));
            }
            if self.staged {
                let mut slide = Carry::new(Block::Blue, Destination::Point([zone[0], zone[1], LOW_APPROACH_Z]));
                slide.fixed_carry_height = Some(LOW_APPROACH_Z);
                return Skill::Carry(slide);
            }
            if carried(&finished) {
                self.staged = true;
                return self.next_skill(view, None);
            }
            let staging = Self::staging_point(view);
            return Skill::Carry(Carry::new(Block::Blue, Destination::Point([staging[0], staging[1], LOW_APPROACH_Z])));
        }
        self.staged = false;
        if distance3(view.blue.position, BLUE_ZONE) < BROUGHT_DISTANCE {
            return wait_above(view);
        }
        pick_up(view, Block::Blue, 0.0)
    }
}
