//! Turning "put the tool there" into actions, and the gripper geometry the experts plan with.
//!
//! An action moves the simulator's *desired* tool position open-loop by 1 cm per unit per step
//! (clipped to the EE box); the arm tracks it closely. The servo here closes a fraction of the
//! measured error each step and commands exactly zero motion inside a dead band, because chasing
//! the measured position with a high gain at a standstill excites the arm.

use crate::scene_view::{Footprint, Vec2, Vec3};
use lfgp_sim::scene::EE_LIMITS;

/// An action: tool motion on x, y, z (1 unit = 1 cm per step) and the gripper command.
pub type Action = [f32; 4];

/// Gripper command that opens the fingers (any negative value opens).
pub const GRIP_OPEN: f32 = -1.0;
/// Gripper command that closes the fingers (zero or positive closes).
pub const GRIP_CLOSE: f32 = 1.0;

/// Tool displacement per control step for a unit action (m).
pub const STEP_PER_UNIT: f64 = lfgp_sim::ACTION_STEP;

/// Servo gain: action units per metre of error (50 closes half of a 1 cm error per step).
pub const SERVO_GAIN: f64 = 50.0;

/// Fastest translation an expert commands, as the Euclidean norm of the action's xyz part.
pub const FULL_SPEED: f64 = 1.5;

/// Finger travel: a reading of 1 means each pad's inner face is this far from the tool axis (m).
pub const FINGER_TRAVEL: f64 = 0.04;
/// Thickness of a finger pad across the closing direction (m).
pub const PAD_THICKNESS: f64 = 0.012;
/// Half the width of a finger pad along the base x axis (m).
pub const PAD_HALF_WIDTH: f64 = 0.010;
/// How far the fingertips reach below the tool centre point (m).
pub const PAD_DEPTH_BELOW_TOOL: f64 = 0.016;

/// The lowest tool height the EE box allows (m); equal to a resting block's centre.
pub const TOOL_Z_MIN: f64 = EE_LIMITS[2][0];
/// The highest tool height the EE box allows (m).
pub const TOOL_Z_MAX: f64 = EE_LIMITS[2][1];

/// Clips a tool target into the EE box.
pub fn clip_to_workspace(target: Vec3) -> Vec3 {
    std::array::from_fn(|axis| target[axis].clamp(EE_LIMITS[axis][0], EE_LIMITS[axis][1]))
}

/// The xyz part of an action that moves the tool from `tool` towards `target` along a straight
/// line, at most `max_speed` (Euclidean, action units) and never more than 1 on any axis; zero
/// inside `dead_band` (m). A target outside the EE box is not clipped: the environment stops
/// the tool at the box, so aiming beyond it reaches the wall at full speed.
pub fn servo(tool: Vec3, target: Vec3, max_speed: f64, dead_band: f64) -> [f64; 3] {
    let error: [f64; 3] = std::array::from_fn(|i| target[i] - tool[i]);
    let distance = crate::scene_view::norm3(error);
    if distance < dead_band {
        return [0.0; 3];
    }
    let mut command = error.map(|e| e * SERVO_GAIN);
    let norm = crate::scene_view::norm3(command);
    if norm > max_speed {
        command = command.map(|c| c * max_speed / norm);
    }
    let largest = command.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if largest > 1.0 {
        command = command.map(|c| c / largest);
    }
    command
}

/// Assembles an action from a translation command and a gripper command.
pub fn action(translation: [f64; 3], grip: f32) -> Action {
    [translation[0] as f32, translation[1] as f32, translation[2] as f32, grip]
}

/// An action that holds the tool still with the given gripper command.
pub fn hold(grip: f32) -> Action {
    [0.0, 0.0, 0.0, grip]
}

/// The regions the two finger pads sweep on the tray plane when the tool is at `tool_xy` and the
/// fingers move between the inner-face offsets `inner` and `outer` (m from the tool axis).
pub fn pad_sweep(tool_xy: Vec2, inner: f64, outer: f64) -> [Footprint; 2] {
    let half_y = (outer + PAD_THICKNESS - inner) / 2.0;
    let centre = inner + half_y;
    [1.0, -1.0].map(|side| Footprint::rectangle([tool_xy[0], tool_xy[1] + side * centre], [PAD_HALF_WIDTH, half_y]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn servo_moves_straight_saturates_and_rests_in_the_dead_band() {
        let tool = [0.0, 0.5, 0.2];
        let far = servo(tool, [0.1, 0.5, 0.2], FULL_SPEED, 0.001);
        assert_eq!(far, [1.0, 0.0, 0.0]);
        let diagonal = servo(tool, [0.1, 0.6, 0.2], 1.0, 0.001);
        assert!((diagonal[0] - diagonal[1]).abs() < 1e-12 && (crate::scene_view::norm3(diagonal) - 1.0).abs() < 1e-12);
        let near = servo(tool, [0.004, 0.5, 0.2], FULL_SPEED, 0.001);
        assert!((near[0] - 0.2).abs() < 1e-12, "proportional near the target: {near:?}");
        assert_eq!(servo(tool, [0.0005, 0.5, 0.2], FULL_SPEED, 0.001), [0.0; 3]);
        let below_box = servo(tool, [0.0, 0.5, 0.0], FULL_SPEED, 0.001);
        assert!((below_box[2] + 1.0).abs() < 1e-12, "full speed towards a target beyond the box");
        let clipped = clip_to_workspace([0.0, 0.5, 0.0]);
        assert_eq!(clipped[2], TOOL_Z_MIN);
    }

    #[test]
    fn pad_sweep_spans_from_the_inner_face_to_the_pad_back() {
        let [left, right] = pad_sweep([0.0, 0.5], 0.02, FINGER_TRAVEL);
        let ys = |f: &Footprint| f.points.iter().map(|p| p[1]).fold((f64::MAX, f64::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
        let (lo, hi) = ys(&left);
        assert!((lo - 0.52).abs() < 1e-12 && (hi - (0.5 + FINGER_TRAVEL + PAD_THICKNESS)).abs() < 1e-12);
        let (lo, hi) = ys(&right);
        assert!((hi - 0.48).abs() < 1e-12 && (lo - (0.5 - FINGER_TRAVEL - PAD_THICKNESS)).abs() < 1e-12);
    }
}
