//! The environment behaves like the paper's: a grasped block lifts and holds without slipping, a
//! block aligned over its slot goes in (and 2 mm off it does not), a stacked block stays, and each
//! task's success fires on the motion that should trigger it and not on the obvious near miss.

use lfgp_sim::motion::{Waypoint, WaypointFollower, pick_and_place};
use lfgp_sim::scene::{BLOCK_REST_Z, BLOCK_SIZE, SLOT_CENTRES, ZONE_CENTRES};
use lfgp_sim::{EnvConfig, OBS_DIM, PlayEnv, ResetVariant, StepResult, Task, layout};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn env_for(main: Task) -> PlayEnv {
    let cfg = EnvConfig { tasks: lfgp_sim::tasks::task_list(main), ..EnvConfig::default() };
    PlayEnv::new(cfg, 0).unwrap()
}

fn v3(obs: &[f32; OBS_DIM], r: std::ops::Range<usize>) -> Vector3<f64> {
    Vector3::new(obs[r.start] as f64, obs[r.start + 1] as f64, obs[r.start + 2] as f64)
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

/// Puts the blocks where a test wants them: blue at `blue`, green out of the way.
fn place(env: &mut PlayEnv, blue: [f64; 3], green: [f64; 3]) {
    env.set_block_pose(0, &at(blue[0], blue[1], blue[2]));
    env.set_block_pose(1, &at(green[0], green[1], green[2]));
}

fn success(env: &PlayEnv, r: &StepResult, task: Task) -> bool {
    let i = env.config().tasks.iter().position(|t| *t == task).expect("task in list");
    r.status.success[i]
}

/// Runs a follower until done (or `limit` steps), returning every step result.
fn follow(env: &mut PlayEnv, follower: &mut WaypointFollower, limit: usize) -> Vec<StepResult> {
    let mut out = Vec::new();
    for _ in 0..limit {
        let a = follower.action(env.observation());
        out.push(env.step(a).unwrap());
        if follower.done() {
            break;
        }
    }
    out
}

fn idle(env: &mut PlayEnv, steps: usize, grip: f32) -> Vec<StepResult> {
    (0..steps).map(|_| env.step([0.0, 0.0, 0.0, grip]).unwrap()).collect()
}

#[test]
fn grasped_block_lifts_ten_centimetres_and_holds_five_seconds_without_slipping() {
    let mut env = env_for(Task::Stack);
    env.reset(11, ResetVariant::Default);
    let blue = [0.0, 0.5, BLOCK_REST_Z];
    place(&mut env, blue, [-0.1, 0.6, BLOCK_REST_Z]);
    idle(&mut env, 5, -1.0);
    let mut pick = WaypointFollower::new(pick_and_place(blue, 0.10, 0, None));
    let steps = follow(&mut env, &mut pick, 200);
    assert!(pick.done(), "the pick did not finish in 200 steps");
    // Hold 5 s (100 steps); measure slip from 1 s in, after the contacts have settled.
    let hold = idle(&mut env, 100, 1.0);
    assert!(steps.iter().chain(&hold).any(|r| success(&env, r, Task::Lift)), "lift success must fire");
    let rel = |r: &StepResult| v3(&r.observation, layout::BLUE_REL_EE);
    let reference = rel(&hold[20]);
    let slip = hold[20..].iter().map(|r| (rel(r) - reference).norm()).fold(0.0, f64::max);
    assert!(slip < 0.001, "block slipped {:.2} mm relative to the gripper", slip * 1000.0);
    let last = &hold[99].observation;
    let lifted = last[layout::BLUE_POS.start + 2] as f64 - BLOCK_REST_Z;
    assert!((0.095..0.105).contains(&lifted), "lifted {lifted} m");
    // The wrist reads the block's weight (0.1 kg × 10 m/s²), pulling down along the tool axis.
    let force = v3(last, layout::FORCE).map(|f| f.atanh() * layout::FORCE_SCALE);
    assert!((force.norm() - 1.0).abs() < 0.15, "wrist force {force:?} N, expected |F| = 1 N");
    assert!(force.z > 0.9, "the load pulls along the flange's +z (tool pointing down): {force:?}");
    // Fingers close on the 4 cm block at about half travel.
    let grip = last[layout::GRIP.start];
    assert!((0.4..0.6).contains(&grip), "finger reading {grip}");
}

#[test]
fn aligned_block_drops_into_its_slot_and_misaligned_one_does_not() {
    for (offset, should_insert) in [(0.0, true), (0.002, false)] {
        let mut env = env_for(Task::Insert);
        env.reset(5, ResetVariant::Default);
        let [sx, sy] = SLOT_CENTRES[0];
        // Released with its bottom 2 mm above the floor, over the slot (or 2 mm off it).
        place(&mut env, [sx + offset, sy, BLOCK_REST_Z + 0.002], [-0.1, 0.6, BLOCK_REST_Z]);
        let steps = idle(&mut env, 40, -1.0);
        let inserted = steps.iter().any(|r| success(&env, r, Task::Insert));
        let z = steps.last().unwrap().observation[layout::BLUE_POS.start + 2];
        assert_eq!(inserted, should_insert, "offset {offset}: blue centre ends at z {z}");
        if should_insert {
            assert!((z as f64 - (BLOCK_REST_Z - 0.010)).abs() < 0.001, "inserted block sits on the slot floor: z {z}");
        } else {
            assert!((z as f64) > BLOCK_REST_Z - 0.008, "misaligned block must not drop in: z {z}");
        }
    }
}

#[test]
fn block_placed_on_the_other_stays_and_stack_succeeds() {
    let mut env = env_for(Task::Stack);
    env.reset(2, ResetVariant::Default);
    place(&mut env, [0.0, 0.45, BLOCK_REST_Z + BLOCK_SIZE + 0.001], [0.0, 0.45, BLOCK_REST_Z]);
    let steps = idle(&mut env, 100, -1.0);
    let first = v3(&steps[5].observation, layout::BLUE_POS);
    let last = v3(&steps[99].observation, layout::BLUE_POS);
    assert!((last - first).norm() < 0.001, "stacked block moved {:.2} mm", (last - first).norm() * 1000.0);
    let fired = steps.iter().position(|r| success(&env, r, Task::Stack)).expect("stack success");
    assert!(fired >= 11, "success needs 12 held steps, fired at step {fired}");
    // Near miss: side by side (touching, but blue rests on the tray).
    let mut env = env_for(Task::Stack);
    env.reset(2, ResetVariant::Default);
    place(&mut env, [0.0, 0.45, BLOCK_REST_Z], [BLOCK_SIZE + 0.0005, 0.45, BLOCK_REST_Z]);
    assert!(!idle(&mut env, 30, -1.0).iter().any(|r| success(&env, r, Task::Stack)));
}

#[test]
fn reach_lift_bring_open_and_close_fire_on_their_motions_only() {
    // Reach: the tool at the block centre fires; 2.5 cm short does not.
    for (stop_short, expect) in [(0.0, true), (0.025, false)] {
        let mut env = env_for(Task::Stack);
        env.reset(3, ResetVariant::Default);
        let blue = [0.03, 0.5, BLOCK_REST_Z];
        place(&mut env, blue, [-0.1, 0.6, BLOCK_REST_Z]);
        let target = [blue[0], blue[1], blue[2] + stop_short];
        let mut go =
            WaypointFollower::new(vec![Waypoint::new([blue[0], blue[1], blue[2] + 0.06], false, 1), Waypoint::new(target, false, 20)]);
        let steps = follow(&mut env, &mut go, 200);
        assert_eq!(steps.iter().any(|r| success(&env, r, Task::Reach)), expect, "reach, {stop_short} m short");
    }
    // Lift: 10 cm fires; 4 cm does not.
    for (lift, expect) in [(0.10, true), (0.04, false)] {
        let mut env = env_for(Task::Stack);
        env.reset(4, ResetVariant::Default);
        let blue = [0.0, 0.5, BLOCK_REST_Z];
        place(&mut env, blue, [-0.1, 0.6, BLOCK_REST_Z]);
        let mut pick = WaypointFollower::new(pick_and_place(blue, lift, 20, None));
        let steps = follow(&mut env, &mut pick, 250);
        assert_eq!(steps.iter().any(|r| success(&env, r, Task::Lift)), expect, "lift by {lift} m");
    }
    // Bring: carried to its zone and released fires; released 5 cm short does not.
    for (short, expect) in [(0.0, true), (0.05, false)] {
        let mut env = env_for(Task::Bring);
        env.reset(6, ResetVariant::Default);
        let blue = [-0.02, 0.45, BLOCK_REST_Z];
        place(&mut env, blue, [-0.1, 0.62, BLOCK_REST_Z]);
        let [zx, zy, _] = ZONE_CENTRES[0];
        let mut carry = WaypointFollower::new(pick_and_place(blue, 0.05, 0, Some([zx - short, zy, BLOCK_REST_Z + 0.001])));
        let mut steps = follow(&mut env, &mut carry, 300);
        steps.extend(idle(&mut env, 20, -1.0));
        assert_eq!(steps.iter().any(|r| success(&env, r, Task::Bring)), expect, "bring, {short} m short");
    }
    // Open and close: near a block, still, with the matching gripper command; far away, neither.
    for (near, expect) in [(true, true), (false, false)] {
        let mut env = env_for(Task::Stack);
        env.reset(7, ResetVariant::Default);
        let tool = [0.0, 0.5, 0.2];
        let mut go = WaypointFollower::new(vec![Waypoint::new(tool, false, 5)]);
        follow(&mut env, &mut go, 100);
        // 5 cm below the tool, or 12 cm to the side of it.
        let blue = if near { [0.0, 0.5, BLOCK_REST_Z] } else { [0.12, 0.5, 0.2] };
        place(&mut env, [blue[0], blue[1], BLOCK_REST_Z], [-0.12, 0.6, BLOCK_REST_Z]);
        let opened = idle(&mut env, 15, -1.0).iter().any(|r| success(&env, r, Task::OpenGripper));
        let closed = idle(&mut env, 15, 1.0).iter().any(|r| success(&env, r, Task::CloseGripper));
        assert_eq!((opened, closed), (expect, expect), "open/close with the block near: {near}");
    }
}

#[test]
fn observation_invariants_hold_over_a_random_episode() {
    let mut env = env_for(Task::Stack);
    let mut obs = env.reset(9, ResetVariant::Default);
    assert!(layout::check_invariants(&obs).is_empty());
    assert_eq!(&obs[layout::PREV_GRIP], &[obs[6], obs[7], obs[6], obs[7]], "history starts equal to the reading");
    let mut seed = 12345u64;
    let mut rand = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((seed >> 33) as f64 / (1u64 << 31) as f64 * 2.0 - 1.0) as f32
    };
    let mut action = [0.0f32; 4];
    let mut max_velocity_gap: f64 = 0.0;
    for k in 0..360 {
        if k % 15 == 0 {
            action = [rand(), rand(), rand(), rand()];
        }
        let before = obs;
        let r = env.step(action).unwrap();
        obs = r.observation;
        let problems = layout::check_invariants(&obs);
        assert!(problems.is_empty(), "step {k}: {problems:?}");
        assert_eq!(&obs[8..10], &before[10..12], "t−2 reading is the previous t−1");
        assert_eq!(&obs[10..12], &before[6..8], "t−1 reading is the previous reading");
        // Mid-segment, away from the EE box walls (where the tool stops within a step), the
        // reported tool velocity matches the finite difference of positions.
        let inside = |o: &[f32; OBS_DIM]| {
            lfgp_sim::scene::EE_LIMITS.iter().enumerate().all(|(i, [lo, hi])| (o[i] as f64) > lo + 0.012 && (o[i] as f64) < hi - 0.012)
        };
        if k % 15 >= 5 && k % 15 <= 13 && inside(&obs) && inside(&before) {
            let fd = (v3(&obs, layout::EE_POS) - v3(&before, layout::EE_POS)) / 0.05;
            max_velocity_gap = max_velocity_gap.max((fd - v3(&obs, layout::EE_VEL)).norm());
        }
        assert_eq!(r.truncated, k == 359, "truncation only on the last observation");
    }
    assert!(max_velocity_gap < 0.03, "tool velocity differs from finite differences by {max_velocity_gap} m/s");
}

#[test]
fn same_seed_and_actions_give_identical_trajectories() {
    let run = |seed: u64| {
        let mut env = env_for(Task::Stack);
        let mut trace = vec![env.reset(seed, ResetVariant::UnstackStack)];
        for k in 0..60 {
            let t = k as f32 * 0.2;
            trace.push(env.step([t.sin(), t.cos(), -0.5, if k % 20 < 10 { 1.0 } else { -1.0 }]).unwrap().observation);
        }
        trace
    };
    let (a, b) = (run(21), run(21));
    assert!(a.iter().zip(&b).all(|(x, y)| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())), "bit-identical");
    let c = run(22);
    assert_ne!(a[0][12..26], c[0][12..26], "different seeds give different block placements");
}

#[test]
fn unstack_stack_reset_drops_green_on_blue() {
    let mut env = env_for(Task::UnstackStack);
    let mut stacked = 0;
    for seed in 0..10 {
        let obs = env.reset(seed, ResetVariant::UnstackStack);
        let rel = v3(&obs, layout::GREEN_REL_BLUE);
        if (rel.z - BLOCK_SIZE).abs() < 0.003 && rel.xy().norm() < 0.01 {
            stacked += 1;
        }
    }
    assert!(stacked >= 8, "green ends on blue in {stacked} of 10 resets (reference: 90%)");
}

#[test]
fn reset_distribution_matches_the_reference() {
    let mut env = env_for(Task::Stack);
    for seed in 0..20 {
        let obs = env.reset(seed, ResetVariant::Default);
        let ee = v3(&obs, layout::EE_POS);
        assert!((-0.0755..=0.0755).contains(&ee.x) && (0.4245..=0.5755).contains(&ee.y) && (0.2195..=0.2805).contains(&ee.z), "EE {ee:?}");
        for r in [layout::BLUE_POS, layout::GREEN_POS] {
            let p = v3(&obs, r);
            assert!(p.x.abs() < 0.1 && (0.4..0.6).contains(&p.y), "block settled near the sampling square: {p:?}");
        }
    }
}

#[test]
fn bad_actions_are_rejected_or_clipped_never_applied_blindly() {
    let mut env = env_for(Task::Stack);
    env.reset(1, ResetVariant::Default);
    let before = *env.observation();
    for bad in [[f32::NAN, 0.0, 0.0, 0.0], [0.0, f32::INFINITY, 0.0, 0.0], [0.0, 0.0, f32::NEG_INFINITY, 1.0], [0.0, 0.0, 0.0, f32::NAN]] {
        assert!(env.step(bad).is_err(), "{bad:?} must be rejected");
    }
    assert_eq!(env.step_index(), 0, "rejected actions do not advance the episode");
    assert_eq!(*env.observation(), before, "rejected actions change nothing");
    let desired = env.desired_tcp();
    let r = env.step([1e30, -1e30, 5.0, 1e9]).unwrap();
    assert!(r.clipped);
    let moved = env.desired_tcp() - desired;
    assert!((moved.x - 0.01).abs() < 1e-9 || env.desired_tcp().x >= 0.15 - 1e-9, "clipped to one unit (1 cm): {moved:?}");
    assert!(moved.norm() <= 0.01 * 3f64.sqrt() + 1e-9);
    assert!(layout::check_invariants(&r.observation).is_empty());
}
