//! The 59-D observation (`Observation.state` in `lfgp_msgs`), in the original environment's order
//! (`PandaPlayInsertTrayXYZState`, `manipulator_learning/sim/envs/panda_play.py`), robot base frame:
//!
//! | range | content |
//! |---|---|
//! | 0..3 | tool centre point position (m) |
//! | 3..6 | tool linear velocity (m/s) |
//! | 6..8 | finger positions, normalised: 1 open, 0 closed |
//! | 8..12 | the two previous finger readings, [t−2 (2), t−1 (2)] |
//! | 12..19 | blue block position (3), quaternion x y z w with w ≥ 0 (4) |
//! | 19..26 | green block position (3), quaternion (4) |
//! | 26..32 | blue block linear (3) and angular (3) velocity |
//! | 32..38 | green block linear and angular velocity |
//! | 38..41 | blue − tool |
//! | 41..44 | green − tool |
//! | 44..47 | green − blue |
//! | 47..50 | blue zone − blue |
//! | 50..53 | green zone − green |
//! | 53..59 | wrist force tanh(F/100 N) (3) and torque tanh(M/10 N m) (3) |
//!

use std::ops::Range;

/// Length of the observation vector.
pub const OBS_DIM: usize = 59;

/// Tool position.
pub const EE_POS: Range<usize> = 0..3;
/// Tool velocity.
pub const EE_VEL: Range<usize> = 3..6;
/// Current finger readings.
pub const GRIP: Range<usize> = 6..8;
/// Previous finger readings [t−2, t−1].
pub const PREV_GRIP: Range<usize> = 8..12;
/// Blue block position.
pub const BLUE_POS: Range<usize> = 12..15;
/// Blue block quaternion (x, y, z, w).
pub const BLUE_QUAT: Range<usize> = 15..19;
/// Green block position.
pub const GREEN_POS: Range<usize> = 19..22;
/// Green block quaternion.
pub const GREEN_QUAT: Range<usize> = 22..26;
/// Blue linear velocity.
pub const BLUE_VEL: Range<usize> = 26..29;
/// Blue angular velocity.
pub const BLUE_ANGVEL: Range<usize> = 29..32;
/// Green linear velocity.
pub const GREEN_VEL: Range<usize> = 32..35;
/// Green angular velocity.
pub const GREEN_ANGVEL: Range<usize> = 35..38;
/// Blue − tool.
pub const BLUE_REL_EE: Range<usize> = 38..41;
/// Green − tool.
pub const GREEN_REL_EE: Range<usize> = 41..44;
/// Green − blue.
pub const GREEN_REL_BLUE: Range<usize> = 44..47;
/// Blue zone − blue.
pub const BLUE_ZONE_REL: Range<usize> = 47..50;
/// Green zone − green.
pub const GREEN_ZONE_REL: Range<usize> = 50..53;
/// Wrist force, tanh-scaled.
pub const FORCE: Range<usize> = 53..56;
/// Wrist torque, tanh-scaled.
pub const TORQUE: Range<usize> = 56..59;

/// Force scale of the tanh encoding (N).
pub const FORCE_SCALE: f64 = 100.0;
/// Torque scale of the tanh encoding (N m).
pub const TORQUE_SCALE: f64 = 10.0;

/// Index of the absorbing-state flag the learner appends to every stored observation (0 for a
/// real state; an absorbing state is all zeros with this flag 1, as in DAC's absorbing-state
/// wrapper of the original code, `rl_sandbox/envs/wrappers/absorbing_state.py`).
pub const ABSORBING_FLAG: usize = OBS_DIM;

/// Length of a stored observation row: the observation and the absorbing flag.
pub const ROW_DIM: usize = OBS_DIM + 1;

/// The finger readings at t−2 (first pair) and t−1 (second pair).
pub const PREV_GRIP_PAIRS: [Range<usize>; 2] = [8..10, 10..12];

/// Every named entry of the layout, in order, with the names a dataset gives its columns.
pub const NAMED_RANGES: [(&str, Range<usize>); 19] = [
    ("ee_pos", EE_POS),
    ("ee_vel", EE_VEL),
    ("grip", GRIP),
    ("prev_grip", PREV_GRIP),
    ("blue_pos", BLUE_POS),
    ("blue_quat", BLUE_QUAT),
    ("green_pos", GREEN_POS),
    ("green_quat", GREEN_QUAT),
    ("blue_vel", BLUE_VEL),
    ("blue_angvel", BLUE_ANGVEL),
    ("green_vel", GREEN_VEL),
    ("green_angvel", GREEN_ANGVEL),
    ("blue_rel_ee", BLUE_REL_EE),
    ("green_rel_ee", GREEN_REL_EE),
    ("green_rel_blue", GREEN_REL_BLUE),
    ("blue_zone_rel", BLUE_ZONE_REL),
    ("green_zone_rel", GREEN_ZONE_REL),
    ("force", FORCE),
    ("torque", TORQUE),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_ranges_tile_the_observation_in_order() {
        let mut next = 0;
        for (name, range) in NAMED_RANGES {
            assert_eq!(range.start, next, "{name} starts where the previous entry ends");
            assert!(range.end > range.start, "{name} is not empty");
            next = range.end;
        }
        assert_eq!(next, OBS_DIM);
        assert_eq!(PREV_GRIP_PAIRS[0].start, PREV_GRIP.start);
        assert_eq!(PREV_GRIP_PAIRS[1].end, PREV_GRIP.end);
        assert_eq!((ABSORBING_FLAG, ROW_DIM), (59, 60));
    }

    /// The `.msg` files of `lfgp_msgs` state the widths too (`float32[59] state`,
    /// `float32[4] action`): they must agree with the layout.
    #[test]
    fn message_definitions_state_the_same_widths() {
        let msg_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../msgs/msg");
        let field = |file: &str, name: &str| -> usize {
            let text = std::fs::read_to_string(msg_dir.join(file)).unwrap();
            let line =
                text.lines().find(|l| l.split_whitespace().nth(1) == Some(name)).unwrap_or_else(|| panic!("{file} has no field {name}"));
            let ty = line.split_whitespace().next().unwrap();
            ty.trim_start_matches("float32[")
                .trim_end_matches(']')
                .parse()
                .unwrap_or_else(|_| panic!("{file}: {ty} is not a fixed float32 array"))
        };
        assert_eq!(field("Observation.msg", "state"), OBS_DIM);
        assert_eq!(field("Command.msg", "action"), crate::ACTION_DIM);
    }
}
