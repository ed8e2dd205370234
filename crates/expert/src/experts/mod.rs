//! Scripted experts: one per task, each acting from the observation alone, with optional
//! Gaussian action noise from its own seeded generator for diverse demonstrations.
//!
//! An expert is a [`SkillPolicy`] (which skill next, chosen from the scene whenever the running
//! one ends) driven by [`SkillExpert`]; [`NoisyExpert`] adds the noise; [`expert_for`] builds
//! the right one for a task.
//!
//! ```
//! use lfgp_expert::{expert_for, Expert};
//! use lfgp_sim::{tasks::task_list, EnvConfig, PlayEnv, ResetVariant, Task};
//! let mut env = PlayEnv::new(EnvConfig { tasks: task_list(Task::Lift), ..EnvConfig::default() }, 0).unwrap();
//! let mut expert = expert_for(Task::Lift, 0.0, 7);
//! let mut obs = env.reset(7, ResetVariant::Default);
//! expert.reset(&obs);
//! let mut lifted = false;
//! for _ in 0..90 {
//!     let step = env.step(expert.act(&obs)).unwrap();
//!     obs = step.observation;
//!     lifted |= step.status.success[2]; // index 2 is the main task
//! }
//! assert!(lifted);
//! ```

mod gripper;
mod insert;
mod placing;
mod single_block;

pub use gripper::GripperPolicy;
pub use insert::InsertPolicy;
pub use placing::{BringPolicy, StackPolicy, UnstackPolicy};
pub use single_block::{LiftPolicy, MoveObjectPolicy, ReachPolicy};

use crate::motion::{Action, GRIP_OPEN, STEP_PER_UNIT, clip_to_workspace, hold};
use crate::scene_view::{Observation, SceneView, Vec3};
use crate::skills::{Skill, SkillStatus};
use lfgp_sim::Task;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A controller that solves one task from observations, like a policy.
pub trait Expert: Send {
    /// The task this expert solves.
    fn task(&self) -> Task;
    /// Starts a new episode from its first observation.
    fn reset(&mut self, observation: &Observation);
    /// The action for this observation, in [−1, 1]⁴ and finite.
    fn act(&mut self, observation: &Observation) -> Action;
    /// Tells the expert which action was really applied after its last [`Expert::act`] (e.g.
    /// with noise added), so its estimate of where the arm is being driven stays exact.
    fn applied(&mut self, _action: &Action) {}
    /// What the expert is doing right now, for logs (e.g. the running skill and its phase).
    fn activity(&self) -> String {
        String::new()
    }
}

/// What just ended, as the policy is asked for the next skill.
#[derive(Clone, Debug, PartialEq)]
pub struct Finished {
    /// The skill that ended.
    pub skill: Skill,
    /// Whether it finished as intended (rather than failing).
    pub succeeded: bool,
}

/// The decision part of a scripted expert: the next skill, from the scene.
pub trait SkillPolicy: Send {
    /// The task solved.
    fn task(&self) -> Task;
    /// Forgets everything about the previous episode.
    fn reset(&mut self, _view: &SceneView) {}
    /// The skill to run now, knowing what just ended (`None` at the start of an episode).
    fn next_skill(&mut self, view: &SceneView, finished: Option<Finished>) -> Skill;
}

/// How many skills may end within one control step before the expert gives up on that step
/// and holds still (a guard against two skills handing over to each other forever).
const MAX_SKILL_CHANGES_PER_STEP: usize = 4;

/// Runs a [`SkillPolicy`]: steps the current skill and asks the policy for the next one
/// whenever it ends.
#[derive(Clone, Debug)]
pub struct SkillExpert<P> {
    policy: P,
    current: Option<Skill>,
    /// The environment's desired tool position before the last action, as reconstructed.
    commanded_before: Option<Vec3>,
    /// The same after the last action.
    commanded: Option<Vec3>,
}

impl<P: SkillPolicy> SkillExpert<P> {
    /// An expert driven by `policy`.
    pub fn new(policy: P) -> SkillExpert<P> {
        SkillExpert { policy, current: None, commanded_before: None, commanded: None }
    }

    /// The skill running now, if any (for inspection and tests).
    pub fn current_skill(&self) -> Option<&Skill> {
        self.current.as_ref()
    }
}

impl<P: SkillPolicy> Expert for SkillExpert<P> {
    fn task(&self) -> Task {
        self.policy.task()
    }

    fn activity(&self) -> String {
        self.current.as_ref().map(|skill| format!("{skill:?}")).unwrap_or_default()
    }

    fn reset(&mut self, observation: &Observation) {
        self.current = None;
        self.commanded_before = None;
        self.commanded = None;
        self.policy.reset(&SceneView::new(observation));
    }

    fn act(&mut self, observation: &Observation) -> Action {
        let mut view = SceneView::new(observation);
        view.commanded_tool = self.commanded.unwrap_or(view.tool);
        let action = self.decide(&view);
        self.commanded_before = Some(view.commanded_tool);
        self.commanded = Some(advance_commanded(view.commanded_tool, &action));
        action
    }

    fn applied(&mut self, action: &Action) {
        if let Some(before) = self.commanded_before {
            self.commanded = Some(advance_commanded(before, action));
        }
    }
}

impl<P: SkillPolicy> SkillExpert<P> {
    fn decide(&mut self, view: &SceneView) -> Action {
        let mut finished = None;
        for _ in 0..MAX_SKILL_CHANGES_PER_STEP {
            let policy = &mut self.policy;
            let skill = self.current.get_or_insert_with(|| policy.next_skill(view, finished.take()));
            match skill.step(view) {
                SkillStatus::Running(action) => return sanitize(action),
                status => {
                    let ended = self.current.take();
                    finished = ended.map(|skill| Finished { skill, succeeded: status == SkillStatus::Done });
                }
            }
        }
        hold(GRIP_OPEN)
    }
}

/// The environment's desired tool position after `action`: moved open-loop by the action and
/// clipped to the EE box, exactly as the simulator does.
fn advance_commanded(commanded: Vec3, action: &Action) -> Vec3 {
    let moved: Vec3 = std::array::from_fn(|i| commanded[i] + STEP_PER_UNIT * f64::from(action[i].clamp(-1.0, 1.0)));
    clip_to_workspace(moved)
}

/// The first skill towards holding `block`: a grasp with the tool `height_above_centre` above
/// its centre if the fingers can get down around it, otherwise a push that makes room.
pub(crate) fn pick_up(view: &SceneView, block: crate::scene_view::Block, height_above_centre: f64) -> Skill {
    if let Some(offset) = crate::planning::grasp_offset(view, block, height_above_centre) {
        return Skill::Grasp(crate::skills::Grasp::new(block, height_above_centre, offset));
    }
    match crate::planning::clearing_push(view, block, height_above_centre) {
        Some(push) => Skill::Push(push),
        // Nothing better to try: grasp anyway, a pad may just push the neighbour aside.
        None => Skill::Grasp(crate::skills::Grasp::new(block, height_above_centre, [0.0, 0.0])),
    }
}

/// Clips an action into [−1, 1]⁴ and replaces anything not finite by zero motion.
fn sanitize(action: Action) -> Action {
    action.map(|a| if a.is_finite() { a.clamp(-1.0, 1.0) } else { 0.0 })
}

/// Noise samples are clipped at this many standard deviations, so a rare large draw cannot
/// throw a carried block.
const NOISE_CLIP_SIGMAS: f64 = 2.5;

/// Zero-mean Gaussian noise on every action component, from its own seeded generator.
#[derive(Clone, Debug)]
pub struct ActionNoise {
    std: f64,
    rng: ChaCha8Rng,
}

impl ActionNoise {
    /// Noise of standard deviation `std` (action units; 0 disables it) seeded with `seed`.
    pub fn new(std: f32, seed: u64) -> ActionNoise {
        let std = if std.is_finite() { f64::from(std).max(0.0) } else { 0.0 };
        ActionNoise { std, rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// The standard deviation (action units).
    pub fn std(&self) -> f64 {
        self.std
    }

    fn standard_normal(&mut self) -> f64 {
        // Box–Muller; 1 − u keeps the logarithm's argument in (0, 1].
        let u: f64 = 1.0 - self.rng.random::<f64>();
        let v: f64 = self.rng.random::<f64>();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// Adds noise to an action and clips the result into [−1, 1]⁴.
    pub fn perturb(&mut self, action: Action) -> Action {
        if self.std == 0.0 {
            return action;
        }
        action.map(|a| {
            let noise = (self.standard_normal() * self.std).clamp(-NOISE_CLIP_SIGMAS * self.std, NOISE_CLIP_SIGMAS * self.std);
            (f64::from(a) + noise).clamp(-1.0, 1.0) as f32
        })
    }
}

/// An expert whose actions get Gaussian noise (for diverse demonstrations).
pub struct NoisyExpert {
    inner: Box<dyn Expert>,
    noise: ActionNoise,
}

impl NoisyExpert {
    /// Wraps `inner` with `noise`.
    pub fn new(inner: Box<dyn Expert>, noise: ActionNoise) -> NoisyExpert {
        NoisyExpert { inner, noise }
    }
}

impl Expert for NoisyExpert {
    fn task(&self) -> Task {
        self.inner.task()
    }

    fn reset(&mut self, observation: &Observation) {
        self.inner.reset(observation);
    }

    fn activity(&self) -> String {
        self.inner.activity()
    }

    fn act(&mut self, observation: &Observation) -> Action {
        let action = self.noise.perturb(self.inner.act(observation));
        self.inner.applied(&action);
        action
    }

    fn applied(&mut self, action: &Action) {
        self.inner.applied(action);
    }
}

/// The collections' default action noise (standard deviation of the Gaussian on every action
/// component). The original experts were stochastic policies, sampled while collecting; this
/// level was chosen with `lfgp bench experts` before any comparison ran (see
/// `docs/experiments/expert-noise.md`): the largest tried (0, 0.02, 0.05, 0.1) at which every
/// expert still succeeds in at least 80 % of its episodes (Insert: 0.81 at 0.05, 0.44 at 0.1).
pub const DEFAULT_NOISE: f32 = 0.05;

/// The scripted expert for `task`, with Gaussian action noise of standard deviation `noise`
/// (action units; 0 for none) drawn from a generator seeded with `seed`.
pub fn expert_for(task: Task, noise: f32, seed: u64) -> Box<dyn Expert> {
    let inner: Box<dyn Expert> = match task {
        Task::OpenGripper => Box::new(SkillExpert::new(GripperPolicy::open())),
        Task::CloseGripper => Box::new(SkillExpert::new(GripperPolicy::close())),
        Task::Stack => Box::new(SkillExpert::new(StackPolicy::new(Task::Stack))),
        Task::UnstackStack => Box::new(SkillExpert::new(StackPolicy::new(Task::UnstackStack))),
        Task::Unstack => Box::new(SkillExpert::new(UnstackPolicy)),
        Task::Bring => Box::new(SkillExpert::new(BringPolicy::default())),
        Task::Insert => Box::new(SkillExpert::new(InsertPolicy::default())),
        Task::Lift => Box::new(SkillExpert::new(LiftPolicy)),
        Task::Reach => Box::new(SkillExpert::new(ReachPolicy)),
        Task::MoveObject => Box::new(SkillExpert::new(MoveObjectPolicy)),
    };
    if noise > 0.0 { Box::new(NoisyExpert::new(inner, ActionNoise::new(noise, seed))) } else { inner }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_seeded_clipped_and_off_at_zero() {
        let a = [0.5, -0.2, 0.9, 1.0];
        let mut quiet = ActionNoise::new(0.0, 1);
        assert_eq!(quiet.perturb(a), a);
        let (mut n1, mut n2) = (ActionNoise::new(0.1, 42), ActionNoise::new(0.1, 42));
        let mut sum_sq = 0.0;
        for _ in 0..2000 {
            let (p, q) = (n1.perturb([0.0; 4]), n2.perturb([0.0; 4]));
            assert_eq!(p, q, "same seed, same noise");
            assert!(p.iter().all(|x| x.abs() <= 0.25 + 1e-6), "clipped at 2.5 σ: {p:?}");
            sum_sq += p.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>();
        }
        let std = (sum_sq / 8000.0).sqrt();
        assert!((0.09..0.105).contains(&std), "empirical std {std}");
        let saturated = ActionNoise::new(0.5, 3).perturb([1.0; 4]);
        assert!(saturated.iter().all(|x| (-1.0..=1.0).contains(x)));
        assert_eq!(sanitize([f32::NAN, 2.0, -3.0, 0.5]), [0.0, 1.0, -1.0, 0.5]);
    }
}
