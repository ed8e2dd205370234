//! Scripted motions: waypoint sequences turned into actions, from the observation alone. They
//! drive the simulator's own tests and `lfgp sim render`; the task experts of the guided-play
//! collection build on the same idea.

use crate::layout::{self, OBS_DIM};

/// One leg of a motion: go to `target` (tool position, m) with the gripper `closed` or open, and
/// stay there for `dwell` control steps once within `tolerance`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    /// Tool position to reach.
    pub target: [f64; 3],
    /// Gripper command on this leg.
    pub closed: bool,
    /// Steps to stay after arriving.
    pub dwell: u32,
    /// Arrival tolerance (m).
    pub tolerance: f64,
}

impl Waypoint {
    /// A waypoint with a 2 mm tolerance.
    pub fn new(target: [f64; 3], closed: bool, dwell: u32) -> Waypoint {
        Waypoint { target, closed, dwell, tolerance: 0.002 }
    }
}

/// Follows waypoints with a saturated proportional controller: a full-scale action moves 1 cm.
#[derive(Clone, Debug)]
pub struct WaypointFollower {
    waypoints: Vec<Waypoint>,
    current: usize,
    dwelt: u32,
    /// Proportional gain: action per metre of error (100 = the whole error in one step).
    pub gain: f64,
    /// Upper bound of |action| on the translation axes.
    pub max_action: f64,
}

impl WaypointFollower {
    /// A follower over these waypoints.
    pub fn new(waypoints: Vec<Waypoint>) -> WaypointFollower {
        WaypointFollower { waypoints, current: 0, dwelt: 0, gain: 60.0, max_action: 1.0 }
    }

    /// Whether every waypoint was reached and dwelt at.
    pub fn done(&self) -> bool {
        self.current >= self.waypoints.len()
    }

    /// Index of the waypoint being followed.
    pub fn leg(&self) -> usize {
        self.current
    }

    /// The action for this observation.
    pub fn action(&mut self, obs: &[f32; OBS_DIM]) -> [f32; 4] {
        let ee = [obs[layout::EE_POS.start] as f64, obs[layout::EE_POS.start + 1] as f64, obs[layout::EE_POS.start + 2] as f64];
        let Some(wp) = self.waypoints.get(self.current).copied().or_else(|| self.waypoints.last().copied()) else {
            return [0.0, 0.0, 0.0, -1.0];
        };
        let error: [f64; 3] = std::array::from_fn(|i| wp.target[i] - ee[i]);
        let distance = error.iter().map(|e| e * e).sum::<f64>().sqrt();
        let grip = if wp.closed { 1.0 } else { -1.0 };
        if !self.done() && (self.dwelt > 0 || distance < wp.tolerance) {
            // Arrived: hold the commanded position still (no chasing of the measured one) while dwelling.
            self.dwelt += 1;
            if self.dwelt > wp.dwell {
                self.current += 1;
                self.dwelt = 0;
            }
            return [0.0, 0.0, 0.0, grip];
        }
        let a = error.map(|e| (e * self.gain).clamp(-self.max_action, self.max_action) as f32);
        [a[0], a[1], a[2], grip]
    }
}

/// Waypoints that pick a block at `block` (its centre), lift it by `lift` and hold it for
/// `hold_steps`, then set it down at `place` (if given) and retreat.
pub fn pick_and_place(block: [f64; 3], lift: f64, hold_steps: u32, place: Option<[f64; 3]>) -> Vec<Waypoint> {
    let above = |p: [f64; 3], h: f64| [p[0], p[1], p[2] + h];
    let mut w = vec![
        Waypoint::new(above(block, 0.06), false, 2),
        Waypoint { tolerance: 0.001, ..Waypoint::new(block, false, 3) },
        Waypoint::new(block, true, 6),
        Waypoint::new(above(block, lift), true, hold_steps),
    ];
    if let Some(p) = place {
        w.push(Waypoint::new(above(p, lift), true, 2));
        w.push(Waypoint { tolerance: 0.001, ..Waypoint::new(p, true, 4) });
        w.push(Waypoint::new(p, false, 8));
        w.push(Waypoint::new(above(p, 0.06), false, 2));
    }
    w
}

/// Runs one episode from `seed` in which a scripted motion picks the blue block and stacks it on
/// the green one (then lets go and backs off), recording what happened for a picture.
pub fn record_stack_demonstration(env: &mut crate::PlayEnv, seed: u64) -> crate::trace::EpisodeTrace {
    use crate::trace::EpisodeTrace;
    let obs = env.reset(seed, crate::ResetVariant::Default);
    let p = |r: std::ops::Range<usize>, o: &[f32; OBS_DIM]| [o[r.start] as f64, o[r.start + 1] as f64, o[r.start + 2] as f64];
    let (blue, green) = (p(layout::BLUE_POS, &obs), p(layout::GREEN_POS, &obs));
    let on_green = [green[0], green[1], green[2] + crate::scene::BLOCK_SIZE + 0.002];
    let mut follower = WaypointFollower::new(pick_and_place(blue, 0.08, 2, Some(on_green)));
    let tasks = env.config().tasks.clone();
    let mut trace = EpisodeTrace { title: format!("seed {seed} · scripted stack · tasks fired in order"), ..EpisodeTrace::default() };
    let mut fired = vec![false; tasks.len()];
    let record = |trace: &mut EpisodeTrace, o: &[f32; OBS_DIM], closed: bool| {
        let f = |r: std::ops::Range<usize>| [o[r.start], o[r.start + 1], o[r.start + 2]];
        trace.ee.push(f(layout::EE_POS));
        trace.blue.push(f(layout::BLUE_POS));
        trace.green.push(f(layout::GREEN_POS));
        trace.gripper_closed.push(closed);
    };
    record(&mut trace, &obs, false);
    for step in 0..env.config().episode_steps {
        let action = if follower.done() { [0.0, 0.0, 0.0, -1.0] } else { follower.action(env.observation()) };
        let Ok(result) = env.step(action) else { break };
        record(&mut trace, &result.observation, lfgp_core::action::closes(action[lfgp_core::action::GRIP]));
        for (i, (now, before)) in result.status.success.iter().zip(fired.iter_mut()).enumerate() {
            if *now && !*before {
                *before = true;
                trace.events.push((step as usize + 1, format!("{} success", tasks[i].name())));
            }
        }
        if result.truncated {
            break;
        }
    }
    trace
}
