//! The 4-D action of the LfGP Panda play environment (`Command.action` in `lfgp_msgs`):
//! `[dx, dy, dz, grip]`, each in [-1, 1]. On a translation axis 1.0 moves the tool's target by
//! [`TRANSLATION_STEP`] per control step (the original environment's 2 mm × 5 substeps,
//! `manipulator_learning/sim/robots/manipulator_wrapper.py::apply_action`); `grip` < 0 opens the
//! gripper and ≥ 0 closes it, as in the original environment.

/// Length of the action vector.
pub const ACTION_DIM: usize = 4;

/// Index of the vertical translation command.
pub const Z: usize = 2;

/// Index of the gripper command.
pub const GRIP: usize = 3;

/// Metres the tool's target moves per control step for a unit translation command.
pub const TRANSLATION_STEP: f64 = 0.01;

/// Whether a gripper command closes the gripper (the original code's sign rule).
pub fn closes(grip: f32) -> bool {
    grip >= 0.0
}
