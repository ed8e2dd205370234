//! Composing and checking the 59-D observation, robot base frame. The layout itself (indices,
//! scales, the absorbing flag) is [`lfgp_core::observation`], re-exported here.
//!
//! This module is pure: it composes observations and checks their invariants, so the same checks
//! serve the simulator's tests and `lfgp driver-check` against any driver.

use crate::scene::{EE_LIMITS, ZONE_CENTRES};
use nalgebra::{UnitQuaternion, Vector3};
use std::ops::Range;

pub use lfgp_core::observation::*;

/// One block's entries of an observation, before encoding: position, orientation, linear and
/// angular velocity (the physics' own block record is `world::BlockState`).
pub type BlockEntries = (Vector3<f64>, UnitQuaternion<f64>, Vector3<f64>, Vector3<f64>);

/// Everything an observation is made of, before encoding.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservationParts {
    /// Tool position.
    pub ee_position: Vector3<f64>,
    /// Tool velocity.
    pub ee_velocity: Vector3<f64>,
    /// Finger readings now.
    pub fingers: [f32; 2],
    /// Finger readings at t−2 and t−1.
    pub finger_history: [[f32; 2]; 2],
    /// Per block (blue, green): position, orientation, linear and angular velocity.
    pub blocks: [BlockEntries; 2],
    /// Zone positions (blue, green).
    pub zones: [Vector3<f64>; 2],
    /// Wrist force on the gripper (N), sensor frame.
    pub force: Vector3<f64>,
    /// Wrist torque (N m), sensor frame.
    pub torque: Vector3<f64>,
}

fn put(obs: &mut [f32; OBS_DIM], range: Range<usize>, v: &Vector3<f64>) {
    for (slot, x) in obs[range].iter_mut().zip(v.iter()) {
        *slot = *x as f32;
    }
}

/// Quaternion as x, y, z, w with the sign chosen so that w ≥ 0.
pub fn quaternion_xyzw(q: &UnitQuaternion<f64>) -> [f32; 4] {
    let q = q.quaternion();
    let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
    [(q.i * sign) as f32, (q.j * sign) as f32, (q.k * sign) as f32, (q.w * sign) as f32]
}

/// Encodes an observation. The relative entries are computed from the f32 absolute entries, so
/// they equal the differences a consumer computes from the vector itself.
pub fn compose(p: &ObservationParts) -> [f32; OBS_DIM] {
    let mut obs = [0.0f32; OBS_DIM];
    put(&mut obs, EE_POS, &p.ee_position);
    put(&mut obs, EE_VEL, &p.ee_velocity);
    obs[GRIP].copy_from_slice(&p.fingers);
    obs[PREV_GRIP_PAIRS[0].clone()].copy_from_slice(&p.finger_history[0]);
    obs[PREV_GRIP_PAIRS[1].clone()].copy_from_slice(&p.finger_history[1]);
    let pos_ranges = [BLUE_POS, GREEN_POS];
    let quat_ranges = [BLUE_QUAT, GREEN_QUAT];
    let vel_ranges = [BLUE_VEL, GREEN_VEL];
    let angvel_ranges = [BLUE_ANGVEL, GREEN_ANGVEL];
    for (i, (pos, rot, linvel, angvel)) in p.blocks.iter().enumerate() {
        put(&mut obs, pos_ranges[i].clone(), pos);
        obs[quat_ranges[i].clone()].copy_from_slice(&quaternion_xyzw(rot));
        put(&mut obs, vel_ranges[i].clone(), linvel);
        put(&mut obs, angvel_ranges[i].clone(), angvel);
    }
    let read = |obs: &[f32; OBS_DIM], r: Range<usize>| [obs[r.start], obs[r.start + 1], obs[r.start + 2]];
    let diff = |a: [f32; 3], b: [f32; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let zones = p.zones.map(|z| [z.x as f32, z.y as f32, z.z as f32]);
    let (ee, blue, green) = (read(&obs, EE_POS), read(&obs, BLUE_POS), read(&obs, GREEN_POS));
    obs[BLUE_REL_EE].copy_from_slice(&diff(blue, ee));
    obs[GREEN_REL_EE].copy_from_slice(&diff(green, ee));
    obs[GREEN_REL_BLUE].copy_from_slice(&diff(green, blue));
    obs[BLUE_ZONE_REL].copy_from_slice(&diff(zones[0], blue));
    obs[GREEN_ZONE_REL].copy_from_slice(&diff(zones[1], green));
    put(&mut obs, FORCE, &p.force.map(|f| (f / FORCE_SCALE).tanh()));
    put(&mut obs, TORQUE, &p.torque.map(|m| (m / TORQUE_SCALE).tanh()));
    obs
}

/// For the Unstack-Stack task the reference maps each block's orientation onto an equivalent one
/// (cube symmetries of 90°/180° about x or y) so that the same physical pose has one
/// representation however the block tipped. We pick the symmetry that brings the block's own z
/// axis closest to pointing down, the orientation blocks are spawned in.
pub fn canonical_cube_rotation(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    use std::f64::consts::{FRAC_PI_2, PI};
    let symmetries = [
        UnitQuaternion::identity(),
        UnitQuaternion::from_euler_angles(FRAC_PI_2, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(-FRAC_PI_2, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(PI, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, FRAC_PI_2, 0.0),
        UnitQuaternion::from_euler_angles(0.0, -FRAC_PI_2, 0.0),
    ];
    let down_alignment = |s: &UnitQuaternion<f64>| -((q * s) * Vector3::z()).z;
    let best =
        symmetries.iter().max_by(|a, b| down_alignment(a).total_cmp(&down_alignment(b))).copied().unwrap_or_else(UnitQuaternion::identity);
    q * best
}

/// How far the measured tool may sit outside the commanded EE box (m): tracking lag and contacts.
pub const EE_BOX_TOLERANCE: f32 = 0.01;

/// Checks the invariants every observation from any driver must satisfy; returns what is wrong.
pub fn check_invariants(obs: &[f32]) -> Vec<String> {
    let mut problems = Vec::new();
    if obs.len() != OBS_DIM {
        problems.push(format!("length {} instead of {OBS_DIM}", obs.len()));
        return problems;
    }
    if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
        problems.push(format!("entry {i} is not finite ({})", obs[i]));
        return problems;
    }
    let v3 = |r: Range<usize>| [obs[r.start], obs[r.start + 1], obs[r.start + 2]];
    let rel_checks = [
        ("blue − tool", BLUE_REL_EE, BLUE_POS, EE_POS),
        ("green − tool", GREEN_REL_EE, GREEN_POS, EE_POS),
        ("green − blue", GREEN_REL_BLUE, GREEN_POS, BLUE_POS),
    ];
    for (name, rel, a, b) in rel_checks {
        let (r, pa, pb) = (v3(rel.clone()), v3(a), v3(b));
        if (0..3).any(|k| (r[k] - (pa[k] - pb[k])).abs() > 1e-5) {
            problems.push(format!("{name} (entries {}..{}) is not the difference of the absolute positions", rel.start, rel.end));
        }
    }
    for (name, rel, zone, pos) in
        [("blue zone − blue", BLUE_ZONE_REL, ZONE_CENTRES[0], BLUE_POS), ("green zone − green", GREEN_ZONE_REL, ZONE_CENTRES[1], GREEN_POS)]
    {
        let (r, p) = (v3(rel.clone()), v3(pos));
        if (0..3).any(|k| (r[k] - (zone[k] as f32 - p[k])).abs() > 1e-5) {
            problems.push(format!("{name} (entries {}..{}) does not point from the block to the zone at {zone:?}", rel.start, rel.end));
        }
    }
    for (name, q) in [("blue", BLUE_QUAT), ("green", GREEN_QUAT)] {
        let quat = &obs[q.clone()];
        let norm = quat.iter().map(|x| x * x).sum::<f32>().sqrt();
        if (norm - 1.0).abs() > 1e-4 {
            problems.push(format!("{name} quaternion has norm {norm}"));
        }
        if quat[3] < 0.0 {
            problems.push(format!("{name} quaternion has w = {} < 0", quat[3]));
        }
    }
    if let Some(i) = (GRIP.start..PREV_GRIP.end).find(|i| !(0.0..=1.0).contains(&obs[*i])) {
        problems.push(format!("finger reading {i} = {} outside [0, 1]", obs[i]));
    }
    for (axis, [lo, hi]) in EE_LIMITS.iter().enumerate() {
        let x = obs[axis];
        if x < *lo as f32 - EE_BOX_TOLERANCE || x > *hi as f32 + EE_BOX_TOLERANCE {
            problems.push(format!("tool {} = {x} outside the EE box [{lo}, {hi}]", ["x", "y", "z"][axis]));
        }
    }
    if let Some(i) = (FORCE.start..TORQUE.end).find(|i| obs[*i].abs() >= 1.0) {
        problems.push(format!("wrench entry {i} = {} is not tanh-scaled (|x| < 1)", obs[i]));
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternions_get_non_negative_w() {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(-0.5, 0.5, -0.5, 0.5));
        let xyzw = quaternion_xyzw(&q);
        assert_eq!(xyzw, [-0.5, 0.5, -0.5, 0.5]);
    }

    #[test]
    fn canonical_rotation_is_the_same_for_equivalent_cube_poses() {
        let base = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.7);
        for s in [(std::f64::consts::FRAC_PI_2, 0.0), (0.0, -std::f64::consts::FRAC_PI_2), (std::f64::consts::PI, 0.0)] {
            let tipped = base * UnitQuaternion::from_euler_angles(s.0, s.1, 0.0);
            let c = canonical_cube_rotation(&tipped);
            assert!((c * Vector3::z()).z < -0.999, "canonical form points its z down");
            // Same yaw as the untipped block: the z axes agree and the x axes agree up to the
            // 90° symmetries about z, which this mapping does not remove.
            let x = c * Vector3::x();
            let bx = base * Vector3::x();
            assert!(x.dot(&bx).abs() > 0.999 || x.dot(&bx).abs() < 1e-3);
        }
    }

    #[test]
    fn invariant_checks_catch_broken_observations() {
        let parts = ObservationParts {
            ee_position: Vector3::new(0.0, 0.5, 0.2),
            ee_velocity: Vector3::zeros(),
            fingers: [1.0, 1.0],
            finger_history: [[1.0; 2]; 2],
            blocks: [
                (Vector3::new(0.05, 0.5, 0.145), UnitQuaternion::identity(), Vector3::zeros(), Vector3::zeros()),
                (Vector3::new(-0.05, 0.5, 0.145), UnitQuaternion::identity(), Vector3::zeros(), Vector3::zeros()),
            ],
            zones: [Vector3::from(ZONE_CENTRES[0]), Vector3::from(ZONE_CENTRES[1])],
            force: Vector3::new(0.0, 0.0, 0.98),
            torque: Vector3::zeros(),
        };
        let obs = compose(&parts);
        assert!(check_invariants(&obs).is_empty(), "{:?}", check_invariants(&obs));
        let mut bad = obs;
        bad[39] += 0.01;
        assert!(check_invariants(&bad)[0].contains("blue − tool"));
        let mut bad = obs;
        bad[18] = -1.0;
        assert!(check_invariants(&bad).iter().any(|p| p.contains("w = -1")));
        let mut bad = obs;
        bad[6] = 1.2;
        assert!(check_invariants(&bad).iter().any(|p| p.contains("finger")));
        let mut bad = obs;
        bad[2] = 0.5;
        assert!(check_invariants(&bad).iter().any(|p| p.contains("EE box")));
        assert!(check_invariants(&obs[..58]).iter().any(|p| p.contains("length")));
        let mut bad = obs;
        bad[3] = f32::NAN;
        assert!(check_invariants(&bad).iter().any(|p| p.contains("not finite")));
    }
}
