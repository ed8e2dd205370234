//! The hand-crafted dense SAC-X rewards of every task (the original code's
//! `rl_sandbox/auxiliary_rewards/manipulator_learning/panda/play_xyz_state.py`), read from one
//! control step's facts. The success rules they share helpers with are the parent module's.

use super::*;

// Reward shaping (the hand-crafted SAC-X expert rewards of `play_xyz_state.py`); h = height above
// resting, d = EE-to-cube distance.
pub(super) const CLOSE_REWARD: f32 = 1.5; // `close()` inside its threshold; also the top of the Lift term
pub(super) const TANH_DISTANCE_GAIN: f32 = 10.0; // 1/m, in 1 − tanh(gain · d)
pub(super) const NEAR_BONUS: f32 = 0.1; // for d ≤ R (Lift, Move, Unstack) or a lifted cube (Move)
pub(super) const LIMIT_MARGIN: f32 = 0.005; // m; "at a limit" is strictly within this of it
pub(super) const LIMIT_PENALTY_GAIN: f32 = 0.1; // per unit of action pushing outward at a limit
pub(super) const UNSTACK_PENALTY: f32 = 0.1; // when green is not resting on the tray
pub(super) const ACTION_MAGNITUDE_GAIN: f32 = 0.5; // Open/Close: weight of ‖a_xyz‖
pub(super) const GRASP_FINGER_RANGE: (f32, f32) = (0.4, 0.7); // both readings strictly inside: closed on cube
pub(super) const LIFT_FINGER_RANGE: (f32, f32) = (0.4, 0.75); // wider range of the Lift term
pub(super) const LIFTED_MIN_HEIGHT: f32 = 0.005; // m, h above which the lift bonuses count
pub(super) const GRASP_REACH_RADIUS: f32 = 0.01; // m, d below which the cube is in the hand (strict)
pub(super) const GRASP_UP_COMMAND: f32 = 0.1; // grasp bonus needs a_z above this or h > GRASP_LIFTED_HEIGHT
pub(super) const GRASP_LIFTED_HEIGHT: f32 = 0.03; // m, also the Stack open-bonus height
pub(super) const STACK_OFFSET_Z: f32 = 0.041; // m, stacking goal above green's centre (4 cm cube + 1 mm)
pub(super) const STACK_CLOSE_THRESHOLD: f32 = 0.005; // m, `close()` threshold and open-bonus radius
pub(super) const STACK_LIFTED_HEIGHT: f32 = 0.035; // m, h needed for the stacking terms
pub(super) const STACK_SETTLED_SPEED: f32 = 0.01; // m/s, blue below this counts as settled
pub(super) const ARM_AWAY_SCALE: f32 = 0.04; // m; "arm away" term = clip(d / this, 0, 1)
pub(super) const STACK_LIFT_BONUS_GAIN: f32 = 0.2;
pub(super) const STACK_LIFT_BONUS_CLIP: f32 = 0.035; // Quirk: clips h/0.035 to [0, 0.035], so ≤ 0.007
pub(super) const STACK_GRASP_BONUS: f32 = 0.1;
pub(super) const BRING_CLOSE_THRESHOLD: f32 = 0.02; // m, `close()` threshold to the Bring goal
pub(super) const INSERT_CLOSE_THRESHOLD: f32 = 0.001; // m, `close()` threshold to the Insert goal
pub(super) const BROUGHT_BONUS: f32 = 0.3; // Bring/Insert: opening and leaving with the cube at the goal
pub(super) const LIFT_FULL_HEIGHT: f32 = 0.08; // m, h earning the full Lift term
pub(super) const LIFT_GRASP_BONUS: f32 = 0.3;
pub(super) const MOVE_SPEED_GAIN: f32 = 5.0; // s/m, reward per m/s of blue speed
pub(super) const MOVE_NEAR_RADIUS: f32 = 0.04; // m, speed and acceleration terms need d below this
pub(super) const MOVE_ACCELERATION_PENALTY_GAIN: f32 = 0.1; // s²/m
pub(super) const MOVE_ACCELERATION_CLIP: f32 = 1.5; // m/s²

/// The hand-crafted dense reward of a task for this step, as `play_xyz_state.py` has it. Stack,
/// Unstack-Stack, Bring, Insert and Unstack read `obs_before` (the reference's `obs_act_only`);
/// Open, Close, Lift, Reach and Move-Object read `obs` and add the position-limit penalty.
pub fn reward(task: Task, facts: &StepFacts) -> f32 {
    let before = Snapshot::of(&facts.obs_before);
    let after = Snapshot::of(&facts.obs);
    let action = &facts.action;
    let grip = action[ACTION_GRIP];
    match task {
        Task::OpenGripper => gripper_reward(&after, action, grip < 0.0),
        Task::CloseGripper => gripper_reward(&after, action, grip > 0.0),
        // Decision: Unstack-Stack is rewarded as Stack_0, as in the reference expert.
        Task::Stack | Task::UnstackStack => stack_reward(&before, action),
        Task::Bring => bring_reward(&before, grip, BLUE_BRING_GOAL, BRING_CLOSE_THRESHOLD),
        Task::Insert => bring_reward(&before, grip, BLUE_SLOT_CUBE_POS, INSERT_CLOSE_THRESHOLD),
        Task::Lift => lift_reward(&after, action),
        Task::Reach => {
            1.0 - (TANH_DISTANCE_GAIN * after.ee_to_blue()).tanh() + position_limit_penalty(&after, action) + unstack_penalty(&after)
        }
        Task::MoveObject => move_reward(&after, action, facts.blue_acc),
        Task::Unstack => indicator(before.green_on_tray()) + NEAR_BONUS * indicator(before.ee_to_green() <= NEAR_CUBE_RADIUS),
    }
}

/// −0.1 per unit of action pushing outward on each axis where the EE is at a limit.
pub(super) fn position_limit_penalty(now: &Snapshot, action: &[f32; 4]) -> f32 {
    let mut outward_push = 0.0;
    for (axis, &command) in action[..3].iter().enumerate() {
        if now.ee[axis] < EE_POS_MIN[axis] + LIMIT_MARGIN {
            outward_push += (-command).clamp(0.0, 1.0);
        }
        if now.ee[axis] > EE_POS_MAX[axis] - LIMIT_MARGIN {
            outward_push += command.clamp(0.0, 1.0);
        }
    }
    -LIMIT_PENALTY_GAIN * outward_push
}

/// −0.1 unless green (the "other" cube of the blue tasks) rests on the tray.
pub(super) fn unstack_penalty(now: &Snapshot) -> f32 {
    -UNSTACK_PENALTY * indicator(!now.green_on_tray())
}

/// Blue is in the closed hand and being raised (Stack's and Lift's grasp bonuses).
pub(super) fn grasping_blue(now: &Snapshot, action: &[f32; 4]) -> bool {
    now.ee_to_blue() < GRASP_REACH_RADIUS
        && now.fingers_within(GRASP_FINGER_RANGE)
        && (action[ACTION_Z] > GRASP_UP_COMMAND || now.blue_height() > GRASP_LIFTED_HEIGHT)
}

/// Open/Close: `([commanded] − 0.5‖a_xyz‖) · [d ≤ R to either cube]`, plus the limit penalty.
pub(super) fn gripper_reward(now: &Snapshot, action: &[f32; 4], commanded: bool) -> f32 {
    let near = now.ee_to_blue().min(now.ee_to_green()) <= NEAR_CUBE_RADIUS;
    (indicator(commanded) - ACTION_MAGNITUDE_GAIN * norm(&action[..3])) * indicator(near) + position_limit_penalty(now, action)
}

/// Stack_0: lift blue over green, settle it, open and move away.
pub(super) fn stack_reward(now: &Snapshot, action: &[f32; 4]) -> f32 {
    let height = now.blue_height();
    let ee_to_blue = now.ee_to_blue();
    let stack_goal = [now.green[0], now.green[1], now.green[2] + STACK_OFFSET_Z];
    let lifted = height > STACK_LIFTED_HEIGHT;
    let arm_away = (ee_to_blue / ARM_AWAY_SCALE).clamp(0.0, 1.0);

    let stack_close = closeness(STACK_CLOSE_THRESHOLD, now.blue, stack_goal) * indicator(lifted);
    let settled_bonus = indicator(lifted && norm(&now.blue_vel) < STACK_SETTLED_SPEED) * arm_away;
    let lift_bonus = if height > LIFTED_MIN_HEIGHT && now.fingers_within(GRASP_FINGER_RANGE) {
        STACK_LIFT_BONUS_GAIN * (height / STACK_LIFTED_HEIGHT).clamp(0.0, STACK_LIFT_BONUS_CLIP)
    } else {
        0.0
    };
    let grasp_bonus = STACK_GRASP_BONUS * indicator(grasping_blue(now, action));
    let open_bonus = if distance(now.blue, stack_goal) < STACK_CLOSE_THRESHOLD {
        (1.0 - action[ACTION_GRIP]) * indicator(height > GRASP_LIFTED_HEIGHT)
    } else {
        0.0
    };
    (stack_close + settled_bonus + lift_bonus + grasp_bonus + open_bonus) * indicator(ee_to_blue <= NEAR_CUBE_RADIUS) + unstack_penalty(now)
}

/// Bring_0 / Insert_0: blue towards `goal`, then open and move away.
pub(super) fn bring_reward(now: &Snapshot, grip: f32, goal: Vec3, threshold: f32) -> f32 {
    let ee_to_blue = now.ee_to_blue();
    let bring_term = closeness(threshold, now.blue, goal) * indicator(ee_to_blue <= NEAR_CUBE_RADIUS);
    // Quirk: the reference does not gate this bonus on the reward radius.
    let brought_bonus =
        BROUGHT_BONUS * indicator(distance(now.blue, goal) < threshold && grip < 0.0) * (ee_to_blue / ARM_AWAY_SCALE).clamp(0.0, 1.0);
    bring_term + brought_bonus
}

/// Lift_0: a piecewise height term with the fingers closed, plus reach and grasp bonuses.
pub(super) fn lift_reward(now: &Snapshot, action: &[f32; 4]) -> f32 {
    let height = now.blue_height();
    let lift_term = if !now.fingers_within(LIFT_FINGER_RANGE) || height < LIFTED_MIN_HEIGHT {
        0.0
    } else if height > LIFT_FULL_HEIGHT {
        CLOSE_REWARD
    } else {
        height / LIFT_FULL_HEIGHT
    };
    lift_term
        + NEAR_BONUS * indicator(now.ee_to_blue() <= NEAR_CUBE_RADIUS)
        + LIFT_GRASP_BONUS * indicator(grasping_blue(now, action))
        + position_limit_penalty(now, action)
        + unstack_penalty(now)
}

/// Move_obj_0: blue speed with the EE at it, minus a penalty on blue's acceleration only.
pub(super) fn move_reward(now: &Snapshot, action: &[f32; 4], blue_acc: Vec3) -> f32 {
    let ee_to_blue = now.ee_to_blue();
    let at_blue = indicator(ee_to_blue < MOVE_NEAR_RADIUS);
    let lifted = now.fingers_within(GRASP_FINGER_RANGE) && now.blue_height() > LIFTED_MIN_HEIGHT;
    MOVE_SPEED_GAIN * norm(&now.blue_vel) * at_blue
        + NEAR_BONUS * indicator(ee_to_blue <= NEAR_CUBE_RADIUS)
        + NEAR_BONUS * indicator(lifted)
        - MOVE_ACCELERATION_PENALTY_GAIN * norm(&blue_acc).min(MOVE_ACCELERATION_CLIP) * at_blue
        + position_limit_penalty(now, action)
        + unstack_penalty(now)
}

/// The reference `close(threshold, a, b)`: a flat bonus inside the threshold, else a tanh falloff.
pub(super) fn closeness(threshold: f32, a: Vec3, b: Vec3) -> f32 {
    let d = distance(a, b);
    if d < threshold { CLOSE_REWARD } else { 1.0 - (TANH_DISTANCE_GAIN * d).tanh() }
}
