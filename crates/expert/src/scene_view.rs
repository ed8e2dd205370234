//! What an expert knows about the scene: the 59-D observation decoded into the tool, the fingers
//! and the two blocks (position, velocity, orientation), plus the block geometry the experts
//! plan with (yaw of the faces, tilt, footprint on the tray).
//!
//! Everything is read from the observation alone (`lfgp_sim::layout`), in the robot base frame,
//! so an expert works the same against the simulator, a bag or a real driver.

use lfgp_sim::OBS_DIM;
use lfgp_sim::layout;
use lfgp_sim::scene::{BLOCK_REST_Z, BLOCK_SIZE};
use std::f64::consts::FRAC_PI_2;

/// One observation, as the environment returns it.
pub type Observation = [f32; OBS_DIM];

/// A position or direction in the robot base frame (m).
pub type Vec3 = [f64; 3];

/// A point or direction on the tray plane (m).
pub type Vec2 = [f64; 2];

/// Half the edge of a block (m).
pub const BLOCK_HALF: f64 = BLOCK_SIZE / 2.0;

/// A block counts as resting flat when its most vertical face normal is within this of vertical.
const FLAT_TILT_LIMIT: f64 = 0.05; // rad, ≈ 3°

/// A block counts as on the tray floor when its centre is within this of the resting height.
const ON_FLOOR_TOLERANCE: f64 = 0.004; // m

/// One of the two blocks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Block {
    /// The blue block (the one every single-block task is about).
    Blue,
    /// The green block.
    Green,
}

impl Block {
    /// The other block.
    pub fn other(self) -> Block {
        match self {
            Block::Blue => Block::Green,
            Block::Green => Block::Blue,
        }
    }
}

/// A block's pose and motion, decoded from the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockView {
    /// Centre position (m).
    pub position: Vec3,
    /// Linear velocity (m/s).
    pub velocity: Vec3,
    /// The block's own x, y and z axes in the base frame (unit vectors).
    pub axes: [Vec3; 3],
}

impl BlockView {
    fn decode(
        obs: &Observation,
        position: std::ops::Range<usize>,
        quaternion: std::ops::Range<usize>,
        velocity: std::ops::Range<usize>,
    ) -> BlockView {
        let read3 = |r: std::ops::Range<usize>| [obs[r.start] as f64, obs[r.start + 1] as f64, obs[r.start + 2] as f64];
        let q = &obs[quaternion];
        BlockView {
            position: read3(position),
            velocity: read3(velocity),
            axes: rotation_axes([q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64]),
        }
    }

    /// The block's centre on the tray plane.
    pub fn xy(&self) -> Vec2 {
        [self.position[0], self.position[1]]
    }

    /// Index of the block axis closest to vertical.
    fn vertical_axis(&self) -> usize {
        (0..3).max_by(|&a, &b| self.axes[a][2].abs().total_cmp(&self.axes[b][2].abs())).unwrap_or(2)
    }

    /// Angle between the block's most vertical axis and the world vertical (rad, ≥ 0).
    pub fn tilt(&self) -> f64 {
        self.axes[self.vertical_axis()][2].abs().min(1.0).acos()
    }

    /// Whether a face lies flat (the block is not tipped onto an edge).
    pub fn is_flat(&self) -> bool {
        self.tilt() < FLAT_TILT_LIMIT
    }

    /// Yaw of the block's side faces about the vertical, folded by the cube's 90° symmetry into
    /// (−45°, 45°] (rad). Zero means the faces are aligned with the base x and y axes, as the
    /// slots and the (yaw-fixed) gripper are.
    pub fn yaw(&self) -> f64 {
        let vertical = self.vertical_axis();
        let side = self.axes[(vertical + 1) % 3];
        fold_quarter_turn(side[1].atan2(side[0]))
    }

    /// Height of the block's centre above a block resting on the tray floor (m).
    pub fn height_above_floor_rest(&self) -> f64 {
        self.position[2] - BLOCK_REST_Z
    }

    /// Whether the block rests flat on the tray floor.
    pub fn is_on_floor(&self) -> bool {
        self.height_above_floor_rest().abs() < ON_FLOOR_TOLERANCE && self.is_flat()
    }

    /// Speed (m/s).
    pub fn speed(&self) -> f64 {
        norm3(self.velocity)
    }

    /// The 8 corners of the block (m).
    pub fn corners(&self) -> [Vec3; 8] {
        let mut out = [[0.0; 3]; 8];
        for (i, corner) in out.iter_mut().enumerate() {
            let signs = [(i & 1) as f64 * 2.0 - 1.0, ((i >> 1) & 1) as f64 * 2.0 - 1.0, ((i >> 2) & 1) as f64 * 2.0 - 1.0];
            *corner = std::array::from_fn(|k| {
                self.position[k] + BLOCK_HALF * (signs[0] * self.axes[0][k] + signs[1] * self.axes[1][k] + signs[2] * self.axes[2][k])
            });
        }
        out
    }

    /// Height of the block's highest point (m).
    pub fn top(&self) -> f64 {
        self.corners().iter().map(|c| c[2]).fold(f64::MIN, f64::max)
    }

    /// The block's shadow on the tray plane (the projected corners; their hull is the footprint).
    pub fn footprint(&self) -> Footprint {
        let corners = self.corners();
        Footprint { points: corners.map(|c| [c[0], c[1]]).to_vec() }
    }

    /// How far the footprint reaches from the centre along a unit direction on the tray (m).
    pub fn reach_along(&self, direction: Vec2) -> f64 {
        let centre = self.xy();
        self.footprint()
            .points
            .iter()
            .map(|p| (p[0] - centre[0]) * direction[0] + (p[1] - centre[1]) * direction[1])
            .fold(f64::MIN, f64::max)
    }
}

/// Folds an angle into (−π/4, π/4] by the cube's quarter-turn symmetry.
pub fn fold_quarter_turn(angle: f64) -> f64 {
    let folded = angle.rem_euclid(FRAC_PI_2);
    if folded > FRAC_PI_2 / 2.0 { folded - FRAC_PI_2 } else { folded }
}

/// The columns of the rotation matrix of a unit quaternion given as x, y, z, w.
fn rotation_axes([x, y, z, w]: [f64; 4]) -> [Vec3; 3] {
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)],
        [2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)],
        [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// A convex region of the tray plane given by points whose hull it is (block shadows, finger
/// pads), tested for overlap with the separating-axis theorem.
#[derive(Clone, Debug, PartialEq)]
pub struct Footprint {
    /// Points whose convex hull is the region (m).
    pub points: Vec<Vec2>,
}

impl Footprint {
    /// An axis-aligned rectangle.
    pub fn rectangle(centre: Vec2, half_size: Vec2) -> Footprint {
        let [cx, cy] = centre;
        let [hx, hy] = half_size;
        Footprint { points: vec![[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]] }
    }

    fn project(&self, axis: Vec2) -> (f64, f64) {
        self.points.iter().map(|p| p[0] * axis[0] + p[1] * axis[1]).fold((f64::MAX, f64::MIN), |(lo, hi), d| (lo.min(d), hi.max(d)))
    }

    fn edge_normals(&self) -> Vec<Vec2> {
        let n = self.points.len();
        (0..n)
            .filter_map(|i| {
                let (a, b) = (self.points[i], self.points[(i + 1) % n]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let len = (dx * dx + dy * dy).sqrt();
                (len > 1e-9).then(|| [-dy / len, dx / len])
            })
            .collect()
    }

    /// Whether the two regions come closer than `margin` (m). The axes tested are the edge
    /// normals of both point lists taken in order plus the base axes, so the answer is exact for
    /// rectangles and squares listed in order and conservative-enough for block shadows.
    pub fn overlaps(&self, other: &Footprint, margin: f64) -> bool {
        let mut axes = vec![[1.0, 0.0], [0.0, 1.0]];
        axes.extend(self.edge_normals());
        axes.extend(other.edge_normals());
        axes.iter().all(|&axis| {
            let (a_lo, a_hi) = self.project(axis);
            let (b_lo, b_hi) = other.project(axis);
            a_lo < b_hi + margin && b_lo < a_hi + margin
        })
    }
}

impl BlockView {
    /// The footprint as an ordered square (the hull of the shadow of a flat block), which the
    /// overlap test handles exactly; for a tipped block the shadow's points are used instead.
    pub fn outline(&self) -> Footprint {
        if !self.is_flat() {
            return self.footprint();
        }
        let yaw = self.yaw();
        let (c, s) = (yaw.cos(), yaw.sin());
        let [x, y] = self.xy();
        let corner = |u: f64, v: f64| [x + BLOCK_HALF * (u * c - v * s), y + BLOCK_HALF * (u * s + v * c)];
        Footprint { points: vec![corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)] }
    }
}

/// The whole observation, decoded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneView {
    /// Tool centre point (m).
    pub tool: Vec3,
    /// Tool velocity (m/s).
    pub tool_velocity: Vec3,
    /// Where the arm is being driven to: the environment's open-loop desired tool position as
    /// the expert reconstructs it from its own actions; the measured tool position when unknown.
    /// The arm rings after every move (about 50 % overshoot over ~0.3 s), so servoing on this
    /// instead of the measured position keeps the controller from feeding the ringing.
    pub commanded_tool: Vec3,
    /// Finger readings, 1 open to 0 closed (about 0.5 closed on a block).
    pub fingers: [f64; 2],
    /// The previous finger readings (one control step earlier).
    pub previous_fingers: [f64; 2],
    /// The blue block.
    pub blue: BlockView,
    /// The green block.
    pub green: BlockView,
}

impl SceneView {
    /// Decodes an observation.
    pub fn new(obs: &Observation) -> SceneView {
        let read3 = |r: std::ops::Range<usize>| [obs[r.start] as f64, obs[r.start + 1] as f64, obs[r.start + 2] as f64];
        let previous = layout::PREV_GRIP.start + 2; // [t−2 (2), t−1 (2)]: t−1 starts here
        let tool = read3(layout::EE_POS);
        SceneView {
            tool,
            tool_velocity: read3(layout::EE_VEL),
            commanded_tool: tool,
            fingers: [obs[layout::GRIP.start] as f64, obs[layout::GRIP.start + 1] as f64],
            previous_fingers: [obs[previous] as f64, obs[previous + 1] as f64],
            blue: BlockView::decode(obs, layout::BLUE_POS, layout::BLUE_QUAT, layout::BLUE_VEL),
            green: BlockView::decode(obs, layout::GREEN_POS, layout::GREEN_QUAT, layout::GREEN_VEL),
        }
    }

    /// One of the blocks.
    pub fn block(&self, which: Block) -> &BlockView {
        match which {
            Block::Blue => &self.blue,
            Block::Green => &self.green,
        }
    }

    /// Mean finger reading (1 open, 0 closed).
    pub fn finger_opening(&self) -> f64 {
        (self.fingers[0] + self.fingers[1]) / 2.0
    }

    /// How much the fingers moved over the last control step (reading units).
    pub fn finger_motion(&self) -> f64 {
        (self.fingers[0] - self.previous_fingers[0]).abs().max((self.fingers[1] - self.previous_fingers[1]).abs())
    }

    /// The tool on the tray plane.
    pub fn tool_xy(&self) -> Vec2 {
        [self.tool[0], self.tool[1]]
    }

    /// Distance from the tool to a block's centre (m).
    pub fn tool_to(&self, which: Block) -> f64 {
        distance3(self.tool, self.block(which).position)
    }
}

/// Euclidean norm of a 3-vector.
pub fn norm3(v: Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Distance between two points.
pub fn distance3(a: Vec3, b: Vec3) -> f64 {
    norm3([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// Distance between two points on the tray plane.
pub fn distance2(a: Vec2, b: Vec2) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block_at(position: Vec3, yaw: f64) -> BlockView {
        // The simulator's blocks are upside down: euler (π, 0, yaw).
        let (c, s) = (yaw.cos(), yaw.sin());
        BlockView { position, velocity: [0.0; 3], axes: [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]] }
    }

    #[test]
    fn yaw_is_folded_by_the_cube_symmetry() {
        for (yaw, expected) in [(0.3, 0.3), (0.3 + FRAC_PI_2, 0.3), (-0.7, -0.7), (0.9, 0.9 - FRAC_PI_2), (3.0, fold_quarter_turn(3.0))] {
            let b = block_at([0.0, 0.5, BLOCK_REST_Z], yaw);
            assert!((b.yaw() - expected).abs() < 1e-9, "yaw {yaw}: got {}", b.yaw());
            assert!(b.tilt() < 1e-9 && b.is_on_floor());
        }
        assert!((-FRAC_PI_2 / 2.0..=FRAC_PI_2 / 2.0).contains(&fold_quarter_turn(-10.0)));
    }

    #[test]
    fn footprint_reach_and_overlap() {
        let square = block_at([0.0, 0.5, BLOCK_REST_Z], 0.0);
        assert!((square.reach_along([1.0, 0.0]) - BLOCK_HALF).abs() < 1e-9);
        let diamond = block_at([0.0, 0.5, BLOCK_REST_Z], FRAC_PI_2 / 2.0);
        assert!((diamond.reach_along([0.0, 1.0]) - BLOCK_HALF * 2f64.sqrt()).abs() < 1e-9);
        let pad = Footprint::rectangle([0.0, 0.5 + BLOCK_HALF + 0.005 + 0.006], [0.01, 0.006]);
        assert!(!square.outline().overlaps(&pad, 0.0), "a pad 5 mm off the face is clear");
        assert!(diamond.outline().overlaps(&pad, 0.0), "the diamond's corner reaches into it");
        assert!(square.outline().overlaps(&pad, 0.006), "within the margin");
        assert!((square.top() - (BLOCK_REST_Z + BLOCK_HALF)).abs() < 1e-9);
    }
}
