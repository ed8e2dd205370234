//! Collecting a dataset: the guide, an environment, a demonstrator and the bag recorder wired
//! together. The recorded bag holds what the topics of a live collection carry — `observation`,
//! `command` (its `task` is the label), `intention` and `task_status` — with a collection clock
//! of 50 ms per control step, so `lfgp bag play` replays it at the real rate. By default it also
//! holds the scene a viewer needs (`joint_states`, `/tf`, `markers` at every observation with its
//! stamp, and the latched `robot_description` and `/tf_static`), so RViz, Foxglove or Rerun show
//! the robot and the blocks moving; [`BagSink::without_scene`] leaves them out.

use crate::guide::{Environment, IntentionEvent, Outcome, Sink, Transition};
use lfgp_bags::{BagWriter, Qos, WriterOptions};
use lfgp_core::progress::{NoProgress, Progress};
use lfgp_msgs::builtin_interfaces::msg::Time;
use lfgp_msgs::msg::{Command, Intention, Observation, StepId, TaskStatus};
use lfgp_msgs::sensor_msgs::msg::JointState;
use lfgp_msgs::std_msgs::msg::Header;
use lfgp_msgs::std_msgs::msg::String as StringMsg;
use lfgp_msgs::tf2_msgs::msg::TFMessage;
use lfgp_msgs::visualization_msgs::msg::MarkerArray;
use lfgp_sim::robot::PandaModel;
use lfgp_sim::scene_messages::{SceneState, robot_description, scene_messages, static_transforms};
use lfgp_sim::{OBS_DIM, PlayEnv, ResetVariant, Task};
use std::path::Path;

/// The simulator, in process, as the guide's environment.
impl Environment for PlayEnv {
    fn reset(&mut self, seed: u64, variant: ResetVariant) -> anyhow::Result<[f32; OBS_DIM]> {
        Ok(PlayEnv::reset(self, seed, variant))
    }

    fn step(&mut self, action: [f32; 4]) -> anyhow::Result<Outcome> {
        let r = PlayEnv::step(self, action)?;
        Ok(Outcome { observation: r.observation, success: r.status.success, reward: r.status.reward })
    }

    fn tasks(&self) -> Vec<Task> {
        self.config().tasks.clone()
    }

    fn scene(&self) -> Option<SceneState> {
        Some(self.scene_state())
    }
}

/// Control period of the collection clock (ns).
const STEP_NS: u64 = 50_000_000;
/// Pause on the collection clock between two recorded episodes (ns).
const EPISODE_GAP_NS: u64 = 1_000_000_000;
/// Frame of observations.
const BASE_FRAME: &str = "panda_link0";
/// The scene's topics in a bag (those of a `sim_node` in `/lfgp`).
const SCENE_TOPICS: [&str; 5] = ["/lfgp/joint_states", "/tf", "/lfgp/markers", "/lfgp/robot_description", "/tf_static"];

/// Writes kept episodes into a rosbag2 bag.
pub struct BagSink {
    writer: BagWriter,
    env: String,
    env_tasks: Vec<String>,
    guide_tasks: Vec<Task>,
    clock_ns: u64,
    episodes: u64,
    /// The model the scene's link frames are computed with, while the scene is recorded.
    scene: Option<PandaModel>,
    /// Whether the scene's topics and latched messages are in the bag yet.
    scene_started: bool,
}

fn stamp(ns: u64) -> Time {
    Time { sec: (ns / 1_000_000_000) as i32, nanosec: (ns % 1_000_000_000) as u32 }
}

impl BagSink {
    /// Creates the bag directory `dir` (which must not exist) for a collection.
    pub fn create(
        dir: &Path,
        main: Task,
        guide_tasks: Vec<Task>,
        env_tasks: Vec<Task>,
        protocol: &str,
        seed: u64,
        env: &str,
    ) -> anyhow::Result<BagSink> {
        Self::create_with(dir, main, guide_tasks, env_tasks, protocol, seed, env, WriterOptions::default())
    }

    /// Like [`BagSink::create`], with the writer's compression and split settings from `base`
    /// (its `custom_data` gains the collection's entries).
    #[allow(clippy::too_many_arguments)]
    pub fn create_with(
        dir: &Path,
        main: Task,
        guide_tasks: Vec<Task>,
        env_tasks: Vec<Task>,
        protocol: &str,
        seed: u64,
        env: &str,
        base: WriterOptions,
    ) -> anyhow::Result<BagSink> {
        let options = base
            .custom("environment", "lfgp_panda_play_insert_tray")
            .custom("main_task", main.name())
            .custom("protocol", protocol)
            .custom("seed", seed.to_string())
            .custom("tasks", guide_tasks.iter().map(|t| t.name()).collect::<Vec<_>>().join(","));
        let mut writer = BagWriter::create(dir, options)?;
        writer.add_topic::<Observation>("/lfgp/observation", Qos::for_lfgp_topic("observation"))?;
        writer.add_topic::<Command>("/lfgp/command", Qos::for_lfgp_topic("command"))?;
        writer.add_topic::<Intention>("/lfgp/intention", Qos::for_lfgp_topic("intention"))?;
        writer.add_topic::<TaskStatus>("/lfgp/task_status", Qos::for_lfgp_topic("task_status"))?;
        let start = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        Ok(BagSink {
            writer,
            env: env.to_string(),
            env_tasks: env_tasks.iter().map(|t| t.name().to_string()).collect(),
            guide_tasks,
            clock_ns: start,
            episodes: 0,
            scene: Some(PandaModel::load()?),
            scene_started: false,
        })
    }

    /// Records only the four contract topics, not the scene (`--no-scene`).
    pub fn without_scene(mut self) -> BagSink {
        self.scene = None;
        self
    }

    /// The scene of one observation, at its stamp, where the environment gave it; the first one
    /// declares the scene's topics and writes the latched URDF and zone frames before it.
    fn scene_at(&mut self, state: Option<&SceneState>, t: u64) -> anyhow::Result<()> {
        let (Some(_), Some(state)) = (&self.scene, state) else { return Ok(()) };
        if !self.scene_started {
            self.scene_started = true;
            let [joints, tf, markers, description, tf_static] = SCENE_TOPICS;
            self.writer.add_topic::<JointState>(joints, Qos::for_lfgp_topic(joints))?;
            self.writer.add_topic::<TFMessage>(tf, Qos::for_lfgp_topic(tf))?;
            self.writer.add_topic::<MarkerArray>(markers, Qos::for_lfgp_topic(markers))?;
            self.writer.add_topic::<StringMsg>(description, Qos::for_lfgp_topic(description))?;
            self.writer.add_topic::<TFMessage>(tf_static, Qos::for_lfgp_topic(tf_static))?;
            self.writer.write(description, &robot_description(), t, t)?;
            self.writer.write(tf_static, &static_transforms(BASE_FRAME, &stamp(t)), t, t)?;
        }
        let model = self.scene.as_ref().expect("checked above");
        let m = scene_messages(model, state, BASE_FRAME, &stamp(t));
        let [joints, tf, markers, ..] = SCENE_TOPICS;
        self.writer.write(joints, &m.joint_states, t, t)?;
        self.writer.write(tf, &m.tf, t, t)?;
        self.writer.write(markers, &m.markers, t, t)?;
        Ok(())
    }

    fn id(&self, episode: u64, step: u32) -> StepId {
        StepId { env: self.env.clone(), episode, step }
    }

    fn header(&self, t: u64) -> Header {
        Header { stamp: stamp(t), frame_id: BASE_FRAME.into() }
    }

    fn observation(&mut self, episode: u64, step: u32, state: &[f32; OBS_DIM], t: u64) -> anyhow::Result<()> {
        let msg = Observation { header: self.header(t), id: self.id(episode, step), state: *state, truncated: false };
        self.writer.write("/lfgp/observation", &msg, t, t)?;
        Ok(())
    }

    /// Closes the bag (metadata.yaml and summaries).
    pub fn finish(mut self) -> anyhow::Result<lfgp_bags::BagMetadata> {
        Ok(self.writer.finish()?)
    }
}

impl Sink for BagSink {
    fn episode(
        &mut self,
        _seed: u64,
        _variant: ResetVariant,
        intentions: &[IntentionEvent],
        transitions: &[Transition],
    ) -> anyhow::Result<()> {
        let Some(first) = transitions.first() else { return Ok(()) };
        // Recorded episodes are numbered densely so every (env, episode) in the bag is one episode.
        let episode = self.episodes;
        self.episodes += 1;
        let base = self.clock_ns + if episode > 0 { EPISODE_GAP_NS } else { 0 };
        let at = |step: u32| base + (step - first.step) as u64 * STEP_NS;
        let mut intentions = intentions.iter().peekable();
        for (i, tr) in transitions.iter().enumerate() {
            let t = at(tr.step);
            // The observation, unless the previous transition already wrote it as its next one.
            let continues = i > 0 && transitions[i - 1].step + 1 == tr.step;
            if !continues {
                self.observation(episode, tr.step, &tr.observation, t)?;
                self.scene_at(tr.scene.as_deref().map(|s| &s.0), t)?;
            }
            while let Some(intention) = intentions.next_if(|x| x.step <= tr.step) {
                let index = self.guide_tasks.iter().position(|x| *x == intention.task).unwrap_or(0);
                let msg = Intention {
                    header: self.header(t),
                    id: self.id(episode, tr.step),
                    task: intention.task.name().into(),
                    tasks: self.guide_tasks.iter().map(|x| x.name().to_string()).collect(),
                    index: index as u8,
                    scheduler: "guide".into(),
                    probabilities: intention.probabilities.clone(),
                };
                self.writer.write("/lfgp/intention", &msg, t, t)?;
            }
            let command = Command {
                header: self.header(t + 1_000),
                id: self.id(episode, tr.step),
                action: tr.action,
                task: tr.task.name().into(),
                source: tr.source.clone(),
            };
            self.writer.write("/lfgp/command", &command, t + 1_000, t + 1_000)?;
            let next_t = t + STEP_NS;
            let status = TaskStatus {
                header: self.header(next_t),
                id: self.id(episode, tr.step + 1),
                tasks: self.env_tasks.clone(),
                success: tr.success.clone(),
                reward: tr.reward.clone(),
            };
            self.writer.write("/lfgp/task_status", &status, next_t, next_t)?;
            // The observation after the step (the next transition's observation, when it continues).
            self.observation(episode, tr.step + 1, &tr.next_observation, next_t)?;
            self.scene_at(tr.scene.as_deref().map(|s| &s.1), next_t)?;
            self.clock_ns = next_t;
        }
        Ok(())
    }
}

/// A whole collection's settings.
#[derive(Clone, Debug)]
pub struct Collection {
    /// The main task; its task list is demonstrated.
    pub main: Task,
    /// The protocol and its sizes.
    pub protocol: crate::guide::Protocol,
    /// Bag directory to create.
    pub out: std::path::PathBuf,
    /// Seed of task draws and resets.
    pub seed: u64,
    /// Give up after this many episodes (a safety net against an expert that never succeeds).
    pub max_episodes: u64,
    /// Set (e.g. by a SIGINT/SIGTERM handler) to stop after the current episode; the bag is
    /// finished normally.
    pub stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// Record the scene a viewer needs as well (joint states, tf, markers, URDF).
    pub scene: bool,
}

/// What a collection did.
#[derive(Clone, Debug)]
pub struct CollectionSummary {
    /// Guide progress at the end.
    pub progress: crate::guide::Progress,
    /// The tasks, in the order of `progress.pairs`.
    pub tasks: Vec<Task>,
    /// Messages in the bag.
    pub messages: u64,
    /// Wall time (s).
    pub seconds: f64,
}

/// Reports a collection's progress: pairs collected, with episodes, kept episodes, steps and
/// the per-task counts as the message. `how` ends the step count, e.g. " over DDS".
pub fn report_progress(progress: &mut dyn Progress, guide: &crate::guide::Guide, how: &str) {
    let (done, _) = guide.completion();
    progress.update(done, &mut || {
        let p = guide.progress();
        format!("{} episodes ({} kept), {} steps{how}: {}", p.episodes, p.kept, p.steps, guide.counts())
    });
}

/// Announces a collection's start to `progress` (its total is the guide's pairs).
pub fn start_progress(progress: &mut dyn Progress, guide: &crate::guide::Guide) {
    progress.start("expert collection", "pairs", guide.completion().1);
}

/// Runs a collection with the simulator in process and a demonstrator; writes the bag.
pub fn collect(c: &Collection, demonstrator: &mut dyn crate::guide::Demonstrator) -> anyhow::Result<CollectionSummary> {
    collect_with(c, WriterOptions::default(), demonstrator, &mut NoProgress)
}

/// Like [`collect`], with the bag writer's compression and split settings from `options`, and
/// the collection's progress reported to `progress`.
pub fn collect_with(
    c: &Collection,
    options: WriterOptions,
    demonstrator: &mut dyn crate::guide::Demonstrator,
    progress: &mut dyn Progress,
) -> anyhow::Result<CollectionSummary> {
    use crate::guide::Guide;
    let tasks =
        if c.main == Task::UnstackStack { lfgp_core::tasks::unstack_stack_expert_tasks() } else { lfgp_core::tasks::task_list(c.main) };
    let guide_tasks = lfgp_core::tasks::task_list(c.main);
    let cfg = lfgp_sim::EnvConfig { tasks: tasks.clone(), ..lfgp_sim::EnvConfig::default() };
    let mut env = PlayEnv::new(cfg, c.seed)?;
    let sink = BagSink::create_with(&c.out, c.main, guide_tasks.clone(), tasks, c.protocol.name(), c.seed, "/lfgp", options)?;
    let mut sink = if c.scene { sink } else { sink.without_scene() };
    let mut guide = Guide::new(c.main, guide_tasks.clone(), c.protocol.clone(), c.seed);
    let start = std::time::Instant::now();
    {
        let stopped = || c.stop.load(std::sync::atomic::Ordering::Relaxed);
        start_progress(progress, &guide);
        while !guide.done() && guide.progress().episodes < c.max_episodes && !demonstrator.stop_requested() && !stopped() {
            guide.run_episode(&mut env, demonstrator, &mut sink)?;
            report_progress(progress, &guide, "");
        }
        progress.finish();
    }
    if c.stop.load(std::sync::atomic::Ordering::Relaxed) {
        log::info!("stopping early on request; finishing the bag");
    }
    let progress = guide.progress().clone();
    let metadata = sink.finish()?;
    Ok(CollectionSummary { progress, tasks: guide_tasks, messages: metadata.message_count, seconds: start.elapsed().as_secs_f64() })
}
