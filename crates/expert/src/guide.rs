//! The guide of guided play: it draws tasks, announces each intention, lets an expert act, and
//! hands every kept, task-labelled transition to a sink (the bag recorder). Two protocols:
//!
//! - **reference** (what the paper's data were): a reset before every intention; one intention
//!   per episode, ending at its first success or after 90 steps (120 for Unstack-Stack); only
//!   successful episodes kept; Open starts with a 45-step pre-phase (70 for Insert) of a randomly
//!   drawn expert, kept only if that expert was Open's; Close starts with 15 steps of the expert
//!   at task index 3, stored as Close data; per task, 800 regular pairs then the final pairs of
//!   200 further successful episodes (`rl_sandbox/examples/lfgp/experts/create_expert_data.py`).
//! - **free play** (the paper's system figure): 360-step episodes without resets between tasks;
//!   the intention switches every 45 steps, drawn uniformly; everything is kept.
//!
//! The guide is pure: the environment and the expert come in through traits, so the same code
//! collects in-process, through ROS topics, or with a person at the keyboard.

use lfgp_sim::scene_messages::SceneState;
use lfgp_sim::{OBS_DIM, ResetVariant, Task};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What the guide needs from an environment.
pub trait Environment {
    /// Starts an episode; returns its first observation.
    fn reset(&mut self, seed: u64, variant: ResetVariant) -> anyhow::Result<[f32; OBS_DIM]>;
    /// One control step.
    fn step(&mut self, action: [f32; 4]) -> anyhow::Result<Outcome>;
    /// The tasks whose success `step` reports, in order.
    fn tasks(&self) -> Vec<Task>;
    /// One control step, with the task label and `source` the command carries. A live
    /// environment puts them on its `command` topic; by default they are only recorded.
    fn step_labelled(&mut self, action: [f32; 4], task: Task, source: &str) -> anyhow::Result<Outcome> {
        let _ = (task, source);
        self.step(action)
    }
    /// The guide announces an intention as it starts (after a reset, or at a switch in free
    /// play), before the first step of it; a live environment publishes it on `intention`.
    fn announce(&mut self, intention: &IntentionEvent) -> anyhow::Result<()> {
        let _ = intention;
        Ok(())
    }
    /// The scene of the current step (after a reset or the last step), for a bag a viewer can
    /// play: `None` where the environment cannot tell (by default).
    fn scene(&self) -> Option<SceneState> {
        None
    }
}

/// What one control step gives back.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// The next observation.
    pub observation: [f32; OBS_DIM],
    /// Latched success of every task of [`Environment::tasks`] (empty if it cannot judge).
    pub success: Vec<bool>,
    /// Hand-crafted reward of every task (empty if unknown).
    pub reward: Vec<f32>,
}

/// Whoever acts for an intention: a scripted expert or a person.
pub trait Demonstrator {
    /// A new intention starts (after a reset or a switch).
    fn begin(&mut self, task: Task, obs: &[f32; OBS_DIM]);
    /// The action for the current observation.
    fn act(&mut self, task: Task, obs: &[f32; OBS_DIM]) -> [f32; 4];
    /// The `Command.source` label, e.g. `expert:scripted` or `teleop:keyboard`.
    fn source(&self) -> String;
    /// Whether the demonstrator wants the collection to stop (a person pressed quit).
    fn stop_requested(&self) -> bool {
        false
    }
}

/// One recorded control step.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// Episode counter of the collection (increments at every reset).
    pub episode: u64,
    /// Step within the episode of `observation`.
    pub step: u32,
    /// The observation the action answers.
    pub observation: [f32; OBS_DIM],
    /// The action.
    pub action: [f32; 4],
    /// The observation after the action.
    pub next_observation: [f32; OBS_DIM],
    /// The task label (the buffer this pair belongs to).
    pub task: Task,
    /// Which policy produced the action (`expert:scripted:lift` in Close's pre-phase).
    pub source: String,
    /// Latched success of every environment task after the step.
    pub success: Vec<bool>,
    /// Hand-crafted reward of every environment task for the step.
    pub reward: Vec<f32>,
    /// The scene at `observation` and at `next_observation`, where the environment gives it
    /// ([`Environment::scene`]).
    pub scene: Option<Box<(SceneState, SceneState)>>,
}

/// An intention announcement.
#[derive(Clone, Debug, PartialEq)]
pub struct IntentionEvent {
    /// Episode.
    pub episode: u64,
    /// First step of the intention.
    pub step: u32,
    /// The task.
    pub task: Task,
    /// The distribution it was drawn from (task list order), empty if not drawn at random.
    pub probabilities: Vec<f32>,
}

/// Where kept data go.
pub trait Sink {
    /// A kept episode (or, in free play, a finished one), in order: its intentions and transitions.
    fn episode(
        &mut self,
        seed: u64,
        variant: ResetVariant,
        intentions: &[IntentionEvent],
        transitions: &[Transition],
    ) -> anyhow::Result<()>;
}

/// Which protocol, with its sizes.
#[derive(Clone, Debug, PartialEq)]
pub enum Protocol {
    /// Reset between intentions, successful episodes only.
    Reference {
        /// Regular pairs per task (800 in the paper's data).
        regular_pairs: usize,
        /// Extra final pairs per task (200).
        extra_final_pairs: usize,
        /// The main task's regular and extra final pairs, where they differ from the other
        /// tasks': [`Protocol::with_single_task_data`] collects the single-task baselines' share
        /// too, so every method of a comparison reads the same collection.
        main_task_pairs: Option<(usize, usize)>,
    },
    /// Tasks chained within long episodes (360 steps in the paper's figure).
    FreePlay {
        /// Pairs per task to collect, approximately (whole episodes are kept).
        pairs_per_task: usize,
        /// Steps per episode.
        episode_steps: u32,
    },
}

impl Protocol {
    /// The reference protocol with `regular_pairs` + `extra_final_pairs` per task and, for the
    /// main task, what the single-task baselines (DAC, BC) read: as many pairs as the multitask
    /// methods read over the whole task list, `regular × tasks` + `extra × tasks` (4,800 + 1,200
    /// for Stack's six tasks, 5,600 + 1,400 for Insert's seven; the paper's Table 1). The
    /// multitask methods read the first `regular` + `extra` of them.
    pub fn with_single_task_data(main: Task, regular_pairs: usize, extra_final_pairs: usize) -> Protocol {
        let tasks = lfgp_sim::tasks::task_list(main).len();
        Protocol::Reference { regular_pairs, extra_final_pairs, main_task_pairs: Some((regular_pairs * tasks, extra_final_pairs * tasks)) }
    }

    /// The reference protocol's (regular, extra final) pairs of `task` of main task `main`.
    pub fn reference_targets(&self, main: Task, task: Task) -> (usize, usize) {
        match *self {
            Protocol::Reference { main_task_pairs: Some(pairs), .. } if task == main => pairs,
            Protocol::Reference { regular_pairs, extra_final_pairs, .. } => (regular_pairs, extra_final_pairs),
            Protocol::FreePlay { pairs_per_task, .. } => (pairs_per_task, 0),
        }
    }

    /// The contract's name, for `custom_data`.
    pub fn name(&self) -> &'static str {
        match self {
            Protocol::Reference { .. } => "reference",
            Protocol::FreePlay { .. } => "free_play",
        }
    }
}

/// Steps per intention in the reference protocol (90; 120 for Unstack-Stack).
pub fn reference_episode_steps(main: Task) -> u32 {
    if main == Task::UnstackStack { 120 } else { 90 }
}

/// Length of Open's random pre-phase (45; 70 for Insert).
pub fn open_prephase_steps(main: Task) -> u32 {
    if main == Task::Insert { 70 } else { 45 }
}

/// Steps of Close's pre-phase.
pub const CLOSE_PREPHASE_STEPS: u32 = 15;

/// Episode length of free play in the paper's system figure: a training episode's length.
pub const FREE_PLAY_EPISODE: u32 = lfgp_core::EPISODE_STEPS;

/// The expert that runs Close's pre-phase: the reference's task index 3, which is Lift for Stack
/// but, because of how its expert models were built, Bring for Bring and Insert and Unstack for
/// Unstack-Stack.
pub fn close_prephase_task(main: Task) -> Task {
    match main {
        Task::Bring | Task::Insert => Task::Bring,
        Task::UnstackStack => Task::Unstack,
        _ => Task::Lift,
    }
}

/// Progress of a collection.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Progress {
    /// Episodes run.
    pub episodes: u64,
    /// Episodes kept.
    pub kept: u64,
    /// Per task (guide task order): regular pairs, extra final pairs.
    pub pairs: Vec<(usize, usize)>,
    /// Control steps taken.
    pub steps: u64,
}

/// The guide.
pub struct Guide {
    main: Task,
    tasks: Vec<Task>,
    protocol: Protocol,
    rng: ChaCha8Rng,
    next_seed: u64,
    progress: Progress,
}

impl Guide {
    /// A guide for a main task's task list (reference order) and a protocol. `seed` seeds the
    /// task draws; episode k resets with `seed + k`.
    pub fn new(main: Task, tasks: Vec<Task>, protocol: Protocol, seed: u64) -> Guide {
        let progress = Progress { pairs: vec![(0, 0); tasks.len()], ..Progress::default() };
        Guide { main, tasks, protocol, rng: ChaCha8Rng::seed_from_u64(seed ^ 0x6c66_6770), next_seed: seed, progress }
    }

    /// The tasks demonstrated.
    pub fn tasks(&self) -> &[Task] {
        &self.tasks
    }

    /// How far the collection is.
    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    fn variant(&self) -> ResetVariant {
        ResetVariant::of_main_task(self.main)
    }

    /// Whether every task has its data.
    pub fn done(&self) -> bool {
        (0..self.tasks.len()).all(|i| {
            let ((r, e), (want_r, want_e)) = (self.progress.pairs[i], self.targets(i));
            r >= want_r && e >= want_e
        })
    }

    /// The (regular, extra final) pairs task `index` is collected to.
    fn targets(&self, index: usize) -> (usize, usize) {
        self.protocol.reference_targets(self.main, self.tasks[index])
    }

    /// Pairs collected and pairs wanted over all tasks (each task's count capped at its target),
    /// the measure of a progress bar.
    pub fn completion(&self) -> (u64, u64) {
        let (mut done, mut wanted) = (0, 0);
        for (i, (r, e)) in self.progress.pairs.iter().enumerate() {
            let (want_r, want_e) = self.targets(i);
            done += r.min(&want_r) + e.min(&want_e);
            wanted += want_r + want_e;
        }
        (done as u64, wanted as u64)
    }

    /// One line of per-task counts, e.g. "reach 120+30, lift 98+25".
    pub fn counts(&self) -> String {
        self.tasks.iter().zip(&self.progress.pairs).map(|(t, (r, e))| format!("{} {r}+{e}", t.name())).collect::<Vec<_>>().join(", ")
    }

    fn uniform(&self) -> Vec<f32> {
        vec![1.0 / self.tasks.len() as f32; self.tasks.len()]
    }

    /// Runs one episode and hands what is kept to the sink.
    pub fn run_episode(&mut self, env: &mut dyn Environment, expert: &mut dyn Demonstrator, sink: &mut dyn Sink) -> anyhow::Result<()> {
        match self.protocol {
            Protocol::Reference { .. } => self.reference_episode(env, expert, sink),
            Protocol::FreePlay { .. } => self.free_play_episode(env, expert, sink),
        }
    }

    fn success_of(env_tasks: &[Task], success: &[bool], task: Task) -> bool {
        env_tasks.iter().position(|t| *t == task).is_some_and(|i| success.get(i).copied().unwrap_or(false))
    }

    fn reference_episode(&mut self, env: &mut dyn Environment, expert: &mut dyn Demonstrator, sink: &mut dyn Sink) -> anyhow::Result<()> {
        // Draw uniformly among the tasks that still need data (the reference draws among all and
        // then has nothing to store for a full task: same distribution over useful episodes).
        let needy: Vec<usize> = (0..self.tasks.len())
            .filter(|&i| {
                let ((r, e), (want_r, want_e)) = (self.progress.pairs[i], self.targets(i));
                r < want_r || e < want_e
            })
            .collect();
        if needy.is_empty() {
            return Ok(());
        }
        let index = needy[self.rng.random_range(0..needy.len())];
        let task = self.tasks[index];
        let seed = self.next_seed;
        self.next_seed += 1;
        let episode = self.progress.episodes;
        self.progress.episodes += 1;
        let variant = self.variant();
        let env_tasks = env.tasks();
        let mut obs = env.reset(seed, variant)?;
        let mut scene = env.scene();
        let limit = reference_episode_steps(self.main);

        // The pre-phase, if any: which expert, for how long, and whether its data are kept.
        let (pre_task, pre_steps, keep_pre) = match task {
            Task::OpenGripper => {
                // main with p = 0.5, every other task (Open included) sharing the rest.
                let others = self.tasks.len() - 1;
                let draw = if self.rng.random_bool(0.5) {
                    self.main
                } else {
                    self.tasks.iter().copied().filter(|t| *t != self.main).nth(self.rng.random_range(0..others)).unwrap_or(self.main)
                };
                (draw, open_prephase_steps(self.main), draw == Task::OpenGripper)
            }
            Task::CloseGripper => (close_prephase_task(self.main), CLOSE_PREPHASE_STEPS, true),
            _ => (task, 0, true),
        };
        let mut transitions = Vec::new();
        let mut succeeded = false;
        let mut active = if pre_steps > 0 { pre_task } else { task };
        env.announce(&IntentionEvent { episode, step: 0, task, probabilities: self.uniform() })?;
        expert.begin(active, &obs);
        for step in 0..limit {
            if step == pre_steps && pre_steps > 0 {
                active = task;
                expert.begin(active, &obs);
            }
            let action = expert.act(active, &obs);
            if expert.stop_requested() {
                return Ok(());
            }
            let source = if active == task { expert.source() } else { format!("{}:{}", expert.source(), active.name()) };
            let outcome = env.step_labelled(action, task, &source)?;
            self.progress.steps += 1;
            let next = outcome.observation;
            let next_scene = env.scene();
            let done = active == task && Self::success_of(&env_tasks, &outcome.success, task);
            let in_pre = step < pre_steps;
            if !in_pre || keep_pre {
                transitions.push(Transition {
                    episode,
                    step,
                    observation: obs,
                    action,
                    next_observation: next,
                    task,
                    source,
                    success: outcome.success,
                    reward: outcome.reward,
                    scene: scene.zip(next_scene.clone()).map(Box::new),
                });
            }
            obs = next;
            scene = next_scene;
            // Success counts only while the task's own expert acts.
            if done {
                succeeded = true;
                break;
            }
        }
        if !succeeded || transitions.is_empty() {
            return Ok(());
        }
        let (regular_pairs, extra_final_pairs) = self.targets(index);
        let (regular, extra) = &mut self.progress.pairs[index];
        let kept: Vec<Transition> = if *regular < regular_pairs {
            let take = (regular_pairs - *regular).min(transitions.len());
            *regular += take;
            transitions.truncate(take);
            transitions
        } else if *extra < extra_final_pairs {
            // After the regular pairs, only the success-triggering last pair of each episode.
            *extra += 1;
            vec![transitions.pop().expect("not empty")]
        } else {
            return Ok(());
        };
        self.progress.kept += 1;
        // The guide announces the drawn task once, where its kept data begin; a pre-phase is the
        // expert's business (its `source` says which expert acted).
        let intention = IntentionEvent { episode, step: kept[0].step, task, probabilities: self.uniform() };
        sink.episode(seed, variant, &[intention], &kept)
    }

    fn free_play_episode(&mut self, env: &mut dyn Environment, expert: &mut dyn Demonstrator, sink: &mut dyn Sink) -> anyhow::Result<()> {
        let Protocol::FreePlay { episode_steps, .. } = self.protocol else { unreachable!("called for free play") };
        let seed = self.next_seed;
        self.next_seed += 1;
        let episode = self.progress.episodes;
        self.progress.episodes += 1;
        let variant = self.variant();
        let mut obs = env.reset(seed, variant)?;
        let mut scene = env.scene();
        let mut intentions = Vec::new();
        let mut transitions = Vec::new();
        let mut index = 0;
        for step in 0..episode_steps {
            if lfgp_core::episode::is_decision_step(step) {
                index = self.rng.random_range(0..self.tasks.len());
                let intention = IntentionEvent { episode, step, task: self.tasks[index], probabilities: self.uniform() };
                env.announce(&intention)?;
                expert.begin(self.tasks[index], &obs);
                intentions.push(intention);
            }
            let task = self.tasks[index];
            let action = expert.act(task, &obs);
            if expert.stop_requested() {
                break;
            }
            let outcome = env.step_labelled(action, task, &expert.source())?;
            self.progress.steps += 1;
            let next = outcome.observation;
            let next_scene = env.scene();
            transitions.push(Transition {
                episode,
                step,
                observation: obs,
                action,
                next_observation: next,
                task,
                source: expert.source(),
                success: outcome.success,
                reward: outcome.reward,
                scene: scene.zip(next_scene.clone()).map(Box::new),
            });
            self.progress.pairs[index].0 += 1;
            obs = next;
            scene = next_scene;
        }
        if transitions.is_empty() {
            return Ok(());
        }
        self.progress.kept += 1;
        sink.episode(seed, variant, &intentions, &transitions)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn completion_counts_each_task_up_to_its_target() {
        let tasks = vec![Task::Reach, Task::Lift];
        let mut guide = Guide::new(
            Task::Reach,
            tasks.clone(),
            Protocol::Reference { regular_pairs: 10, extra_final_pairs: 2, main_task_pairs: None },
            0,
        );
        assert_eq!(guide.completion(), (0, 24));
        // Reach over its regular target (extra pairs keep coming as whole episodes), lift short.
        guide.progress.pairs = vec![(13, 1), (4, 0)];
        assert_eq!(guide.completion(), (10 + 1 + 4, 24));
        assert_eq!(guide.counts(), "reach 13+1, lift 4+0");
        guide.progress.pairs = vec![(10, 2), (10, 2)];
        assert!(guide.done());
        assert_eq!(guide.completion(), (24, 24));

        let mut free = Guide::new(Task::Reach, tasks, Protocol::FreePlay { pairs_per_task: 5, episode_steps: 360 }, 0);
        free.progress.pairs = vec![(7, 0), (3, 0)];
        assert_eq!(free.completion(), (5 + 3, 10));
    }

    /// The main task is collected to the single-task baselines' share, the rest to their own.
    #[test]
    fn single_task_data_give_the_main_task_the_task_lists_total() {
        let stack = Protocol::with_single_task_data(Task::Stack, 800, 200);
        assert_eq!(stack.reference_targets(Task::Stack, Task::Stack), (4800, 1200));
        assert_eq!(stack.reference_targets(Task::Stack, Task::Lift), (800, 200));
        let insert = Protocol::with_single_task_data(Task::Insert, 800, 200);
        assert_eq!(insert.reference_targets(Task::Insert, Task::Insert), (5600, 1400));
        let tasks = vec![Task::Reach, Task::Lift];
        let mut guide = Guide::new(
            Task::Lift,
            tasks,
            Protocol::Reference { regular_pairs: 10, extra_final_pairs: 2, main_task_pairs: Some((30, 6)) },
            0,
        );
        assert_eq!(guide.completion(), (0, 12 + 36));
        guide.progress.pairs = vec![(10, 2), (10, 2)];
        assert!(!guide.done(), "lift, the main task, still needs its share");
        guide.progress.pairs = vec![(10, 2), (30, 6)];
        assert!(guide.done());
    }

    /// A collection with the single-task share: the main task's buffer holds its regular
    /// pairs, then one final pair per further episode, like every other task's.
    #[test]
    fn single_task_share_is_collected_in_the_reference_order() {
        use crate::scripted::ScriptedDemonstrator;
        struct Keep(Vec<(Task, usize)>);
        impl Sink for Keep {
            fn episode(&mut self, _: u64, _: ResetVariant, _: &[IntentionEvent], t: &[Transition]) -> anyhow::Result<()> {
                self.0.push((t[0].task, t.len()));
                Ok(())
            }
        }
        let tasks = lfgp_sim::tasks::task_list(Task::Reach);
        let protocol = Protocol::Reference { regular_pairs: 12, extra_final_pairs: 2, main_task_pairs: Some((40, 5)) };
        let mut guide = Guide::new(Task::Reach, tasks.clone(), protocol, 3);
        let mut env = lfgp_sim::PlayEnv::new(lfgp_sim::EnvConfig { tasks: tasks.clone(), ..Default::default() }, 3).unwrap();
        let mut expert = ScriptedDemonstrator::new(0.0, 3);
        let mut sink = Keep(Vec::new());
        for _ in 0..5000 {
            if guide.done() {
                break;
            }
            guide.run_episode(&mut env, &mut expert, &mut sink).unwrap();
        }
        assert!(guide.done(), "{}", guide.counts());
        let reach: Vec<usize> = sink.0.iter().filter(|(t, _)| *t == Task::Reach).map(|(_, n)| *n).collect();
        let regular: usize = reach.iter().take(reach.len() - 5).sum();
        assert_eq!(regular, 40);
        assert!(reach[reach.len() - 5..].iter().all(|&n| n == 1), "{reach:?}");
        let lift_pairs: usize = sink.0.iter().filter(|(t, _)| *t == Task::Lift).map(|(_, n)| *n).sum();
        assert_eq!(lift_pairs, 12 + 2);
    }
}
