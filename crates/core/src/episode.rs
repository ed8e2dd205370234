//! Episode timing: the control rate, the episode length and the period at which a scheduler picks
//! the acting intention (the paper's section 5: 20 Hz, 360-step episodes, a new intention every
//! 45 steps, so 8 per episode).

/// Control steps per second.
pub const CONTROL_HZ: u32 = 20;

/// Control steps of one episode (18 s).
pub const EPISODE_STEPS: u32 = 360;

/// Steps between scheduler decisions (steps 0, 45, …, 315 of each episode); free play in the
/// expert guide switches intentions at the same period.
pub const SCHEDULER_PERIOD: u32 = 45;

/// Scheduler decisions in one episode.
pub const DECISIONS_PER_EPISODE: u32 = EPISODE_STEPS.div_ceil(SCHEDULER_PERIOD);

/// Whether `step` of an episode starts a new intention.
pub fn is_decision_step(step: u32) -> bool {
    step.is_multiple_of(SCHEDULER_PERIOD)
}
