//! Guided play against a live environment over DDS: the simulator node (`sim_node`, lockstep)
//! or a robot driver that speaks the contract (docs/driver-contract.md).
//!
//! [`LiveEnvironment`] is the guide's [`Environment`] on topics: `reset` is the `reset` service
//! (seed and variant), a step publishes a `command` that answers the pending observation's `id`
//! and carries the task label and source, then waits for the next `observation` and its
//! `task_status`; every intention the guide starts goes out on `intention`. Observations a
//! lockstep environment re-publishes while it waits are recognised by their `id` and dropped.
//!
//! The bag holds what crossed the wire: [`WireSink`] writes, for every episode the guide keeps,
//! the messages of that episode exactly as they were received or sent (receive time as log
//! time, the sender's source timestamp as publish time). Episodes the guide drops (the
//! reference protocol keeps successful ones only) are dropped from the bag too, and an
//! intention is recorded where it was announced: at the reset (the reference protocol) or at
//! the switch (free play). With [`LiveOptions::scene`] (the default) the bag also holds the
//! scene the environment published for a viewer: `joint_states`, `/tf` and `markers` of every
//! kept step they were published for (matched to its observation by their stamp; `sim_node`
//! publishes them at most `visual_rate_hz` times per second), and the latched
//! `robot_description` and `/tf_static`.

use anyhow::{Context as _, anyhow, bail};
use lfgp_bags::{BagWriter, Qos, WriterOptions};
use lfgp_core::Progress as _;
use lfgp_expert::collect::{Collection, CollectionSummary, report_progress, start_progress};
use lfgp_expert::guide::{Demonstrator, Environment, Guide, IntentionEvent, Outcome, Sink, Transition};
use lfgp_msgs::builtin_interfaces::msg::Time;
use lfgp_msgs::msg::{Command, Intention, Observation, StepId, TaskStatus};
use lfgp_msgs::sensor_msgs::msg::JointState;
use lfgp_msgs::srv::{ResetEnv, ResetEnvRequest, ResetEnvResponse};
use lfgp_msgs::std_msgs::msg::{Header, String as StringMsg};
use lfgp_msgs::tf2_msgs::msg::TFMessage;
use lfgp_msgs::visualization_msgs::msg::MarkerArray;
use lfgp_runtime::progress::Reporter;
use lfgp_runtime::{DdsConfig, NodeSpec, RosArgs, RosNode, qos};
use lfgp_sim::{OBS_DIM, ResetVariant, Task};
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How patient the live environment is.
#[derive(Clone, Copy, Debug)]
pub struct LiveOptions {
    /// How long to wait for the environment: its first `task_status` at connection, a reset
    /// answer, or the observation after a command.
    pub timeout: Duration,
    /// Re-send a command this often while its answer has not come (a command sent before the
    /// environment matched our publisher is lost; a lockstep environment ignores repeats of a
    /// command it has already applied, because their `id` is no longer pending).
    pub resend: Duration,
    /// Record the scene the environment publishes (joint states, tf, markers, URDF) too.
    pub scene: bool,
}

impl Default for LiveOptions {
    fn default() -> Self {
        LiveOptions { timeout: Duration::from_secs(20), resend: Duration::from_millis(500), scene: true }
    }
}

/// One message that crossed the wire, in the order it did.
#[derive(Clone, Debug)]
pub enum WireMessage {
    /// Received on `observation`.
    Observation(Observation),
    /// Sent on `command`.
    Command(Command),
    /// Sent on `intention`.
    Intention(Intention),
    /// Received on `task_status`.
    TaskStatus(TaskStatus),
    /// Received on `joint_states`.
    JointStates(JointState),
    /// Received on `/tf`.
    Tf(TFMessage),
    /// Received on `markers`.
    Markers(MarkerArray),
}

/// A message with its times (ns since the Unix epoch).
#[derive(Clone, Debug)]
pub struct Logged {
    /// Step of the message's `id`.
    pub step: u32,
    /// When it was received or sent here.
    pub log_time: u64,
    /// The sender's source timestamp (our send time for what we sent).
    pub publish_time: u64,
    /// The message.
    pub message: WireMessage,
}

/// The messages of the current episode, shared by the environment (which fills it) and the
/// sink (which writes the kept part of it).
#[derive(Debug, Default)]
pub struct WireLog {
    /// Since the last reset, in wire order.
    pub entries: Vec<Logged>,
}

/// The resolved topic names of one environment.
#[derive(Clone, Debug)]
pub struct LiveTopics {
    /// `observation`.
    pub observation: String,
    /// `command`.
    pub command: String,
    /// `intention`.
    pub intention: String,
    /// `task_status`.
    pub task_status: String,
    /// The `reset` service.
    pub reset: String,
    /// `joint_states`.
    pub joint_states: String,
    /// `/tf`.
    pub tf: String,
    /// `markers`.
    pub markers: String,
    /// `robot_description`.
    pub robot_description: String,
    /// `/tf_static`.
    pub tf_static: String,
}

/// The subscriptions to the scene an environment publishes for viewers.
struct SceneSubscriptions {
    joint_states: ros2_client::Subscription<JointState>,
    tf: ros2_client::Subscription<TFMessage>,
    markers: ros2_client::Subscription<MarkerArray>,
    robot_description: ros2_client::Subscription<StringMsg>,
    tf_static: ros2_client::Subscription<TFMessage>,
}

/// The latched scene messages received at connection (written once at the start of the bag).
#[derive(Clone, Debug, Default)]
pub struct LatchedScene {
    /// `robot_description`, if the environment publishes one.
    pub robot_description: Option<StringMsg>,
    /// `/tf_static`, if the environment publishes it.
    pub tf_static: Option<TFMessage>,
}

fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

fn source_ns(info: &ros2_client::MessageInfo) -> u64 {
    info.source_timestamp().map(|t| t.to_nanos()).filter(|t| *t > 0).map_or_else(now_ns, |t| t as u64)
}

/// The guide's environment on DDS topics (see the module documentation).
pub struct LiveEnvironment {
    // Field order matters for drop: the DDS entities go before the runtime that spins them.
    observations: ros2_client::Subscription<Observation>,
    statuses: ros2_client::Subscription<TaskStatus>,
    commands: ros2_client::Publisher<Command>,
    intentions: ros2_client::Publisher<Intention>,
    reset: ros2_client::Client<ResetEnvRequest, ResetEnvResponse>,
    scene: Option<SceneSubscriptions>,
    latched: LatchedScene,
    /// The participant that publishes the environment's task_status (found at connection).
    env_participant: Option<[u8; 12]>,
    /// The success of every environment task after the last step (empty after a reset).
    last_success: Vec<bool>,
    node: RosNode,
    runtime: tokio::runtime::Runtime,
    topics: LiveTopics,
    env_tasks: Vec<Task>,
    guide_tasks: Vec<Task>,
    env_name: String,
    frame_id: String,
    pending: Option<Observation>,
    log: Rc<RefCell<WireLog>>,
    options: LiveOptions,
    announced: Option<Task>,
    resent: u64,
}

impl LiveEnvironment {
    /// Starts the `teleop_expert` node (namespace and remaps from `ros_args`) and waits for the
    /// environment's first `task_status`, which names the tasks it judges; every task of
    /// `guide_tasks` must be among them.
    pub fn connect(ros_args: RosArgs, guide_tasks: Vec<Task>, options: LiveOptions) -> anyhow::Result<LiveEnvironment> {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        let (node, observations, statuses, commands, intentions, reset, scene) = runtime.block_on(async {
            let context = DdsConfig::from_env()?.context()?;
            let mut node = RosNode::start(&context, NodeSpec::new("teleop_expert", Vec::new()), ros_args)?;
            let observations = node.subscription::<Observation>("observation", qos::control_stream())?;
            let statuses = node.subscription::<TaskStatus>("task_status", qos::control_stream())?;
            let commands = node.publisher::<Command>("command", qos::control_stream())?;
            let intentions = node.publisher::<Intention>("intention", qos::intention())?;
            let reset = node.client::<ResetEnv>("reset")?;
            let scene = match options.scene {
                true => Some(SceneSubscriptions {
                    joint_states: node.subscription("joint_states", qos::joint_states())?,
                    tf: node.subscription("/tf", qos::tf())?,
                    markers: node.subscription("markers", qos::visualisation())?,
                    robot_description: node.subscription("robot_description", qos::latched())?,
                    tf_static: node.subscription("/tf_static", qos::latched())?,
                }),
                false => None,
            };
            anyhow::Ok((node, observations, statuses, commands, intentions, reset, scene))
        })?;
        let topics = LiveTopics {
            observation: node.resolve("observation")?,
            command: node.resolve("command")?,
            intention: node.resolve("intention")?,
            task_status: node.resolve("task_status")?,
            reset: node.resolve("reset")?,
            joint_states: node.resolve("joint_states")?,
            tf: node.resolve("/tf")?,
            markers: node.resolve("markers")?,
            robot_description: node.resolve("robot_description")?,
            tf_static: node.resolve("/tf_static")?,
        };
        let mut env = LiveEnvironment {
            observations,
            statuses,
            commands,
            intentions,
            reset,
            scene,
            latched: LatchedScene::default(),
            env_participant: None,
            last_success: Vec::new(),
            node,
            runtime,
            topics,
            env_tasks: Vec::new(),
            guide_tasks,
            env_name: String::new(),
            frame_id: "panda_link0".into(),
            pending: None,
            log: Rc::new(RefCell::new(WireLog::default())),
            options,
            announced: None,
            resent: 0,
        };
        env.discover()?;
        Ok(env)
    }

    /// The wire log the environment fills (give it to a [`WireSink`]).
    pub fn log(&self) -> Rc<RefCell<WireLog>> {
        self.log.clone()
    }

    /// The resolved topic names.
    pub fn topics(&self) -> &LiveTopics {
        &self.topics
    }

    /// `StepId.env` of the environment (from its messages).
    pub fn env_name(&self) -> &str {
        &self.env_name
    }

    /// Commands sent again because their answer was late.
    pub fn resent_commands(&self) -> u64 {
        self.resent
    }

    fn discover(&mut self) -> anyhow::Result<()> {
        let limit = self.options.timeout;
        let statuses = &self.statuses;
        let status = self.runtime.block_on(async { tokio::time::timeout(limit, statuses.async_take()).await });
        let status = match status {
            Ok(Ok((status, info))) => {
                self.env_participant = Some(participant(&info));
                status
            }
            Ok(Err(e)) => bail!("a task_status did not decode: {e:?}"),
            Err(_) => bail!(
                "no environment answered: no task_status on {} within {:.0} s (start sim_node in the same namespace and ROS_DOMAIN_ID; guided play needs task_status to judge success)",
                self.topics.task_status,
                limit.as_secs_f64()
            ),
        };
        let mut tasks = Vec::new();
        for name in &status.tasks {
            tasks.push(Task::from_name(name).ok_or_else(|| anyhow!("the environment judges an unknown task '{name}'"))?);
        }
        if let Some(missing) = self.guide_tasks.iter().find(|t| !tasks.contains(t)) {
            bail!(
                "the environment on {} judges [{}], not {}: start it with the same main task (sim_node -p main_task:=...)",
                self.topics.task_status,
                status.tasks.join(", "),
                missing.name()
            );
        }
        self.env_tasks = tasks;
        self.env_name = status.id.env.clone();
        if !status.header.frame_id.is_empty() {
            self.frame_id = status.header.frame_id.clone();
        }
        // The reset service must be there too; a lockstep environment waits for a client anyway.
        let (reset, node) = (&self.reset, &self.node.node);
        let found = self.runtime.block_on(lfgp_runtime::wait_for_service(reset, node, limit));
        if !found {
            bail!(
                "the environment publishes task_status but serves no reset service on {} within {:.0} s",
                self.topics.reset,
                limit.as_secs_f64()
            );
        }
        if let Some(scene) = &self.scene {
            // Latched: a publisher that has them sends them as soon as we match, within a moment.
            // /tf_static is shared by every environment of the graph: only the one we judge counts.
            let ours = self.env_participant;
            let (description, tf_static) = self.runtime.block_on(async {
                let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
                let mut description = None;
                while let Ok(Ok((m, info))) = tokio::time::timeout_at(deadline, scene.robot_description.async_take()).await {
                    if Some(participant(&info)) == ours {
                        description = Some(m);
                        break;
                    }
                }
                let mut tf_static = None;
                while let Ok(Ok((m, info))) = tokio::time::timeout_at(deadline, scene.tf_static.async_take()).await {
                    if Some(participant(&info)) == ours {
                        tf_static = Some(m);
                        break;
                    }
                }
                (description, tf_static)
            });
            self.latched.robot_description = description;
            self.latched.tf_static = tf_static;
            if self.latched.robot_description.is_none() {
                log::warn!("no robot_description on {}: the bag holds no robot model", self.topics.robot_description);
            }
        }
        log::info!("connected to environment '{}' ({} tasks judged) on {}", self.env_name, self.env_tasks.len(), self.topics.observation);
        Ok(())
    }

    /// The latched scene messages received at connection.
    pub fn latched_scene(&self) -> &LatchedScene {
        &self.latched
    }

    /// Whether the scene is recorded.
    pub fn records_scene(&self) -> bool {
        self.scene.is_some()
    }

    /// Records a scene message of our environment (the participant that publishes its
    /// task_status: `/tf` is shared by every environment of the graph) with the step of this
    /// episode's observation stamped `stamp`; one that matches no observation (a step without
    /// one, or the previous episode) is dropped. Returns whether it was a recorded `/tf`.
    fn record_scene(&self, stamp: &Time, info: &ros2_client::MessageInfo, message: WireMessage) -> bool {
        if Some(participant(info)) != self.env_participant {
            return false;
        }
        let step = self.log.borrow().entries.iter().rev().find_map(|e| match &e.message {
            WireMessage::Observation(o) if o.header.stamp == *stamp => Some(o.id.step),
            _ => None,
        });
        let Some(step) = step else { return false };
        let tf = matches!(message, WireMessage::Tf(_));
        self.record(step, now_ns(), source_ns(info), message);
        tf
    }

    /// After an episode's last step (its intention succeeded, or the environment truncated
    /// it), waits up to `limit` for the scene of that step, which the environment publishes
    /// after the observation the step waited for: the guide writes the episode before the next
    /// step would have taken it up.
    fn await_scene(&mut self, stamp: &Time, limit: Duration) {
        let Some(scene) = &self.scene else { return };
        let deadline = tokio::time::Instant::now() + limit;
        loop {
            let next = self.runtime.block_on(async { tokio::time::timeout_at(deadline, next_scene(scene)).await });
            match next {
                Err(_) => return,
                Ok(None) => {}
                Ok(Some((at, info, message))) => {
                    if self.record_scene(&at, &info, message) && at == *stamp {
                        return;
                    }
                }
            }
        }
    }

    fn header(&self) -> Header {
        Header { stamp: self.node.clock().now(), frame_id: self.frame_id.clone() }
    }

    fn record(&self, step: u32, log_time: u64, publish_time: u64, message: WireMessage) {
        self.log.borrow_mut().entries.push(Logged { step, log_time, publish_time, message });
    }

    /// Waits for the observation and the task_status with `id`, dropping re-published and stale
    /// ones; while waiting, `resend` (if any) goes out again every `options.resend`.
    fn await_step(&mut self, id: &StepId, resend: Option<&Command>) -> anyhow::Result<(Observation, Option<TaskStatus>)> {
        let deadline = Instant::now() + self.options.timeout;
        let mut observation: Option<Observation> = None;
        let mut status: Option<TaskStatus> = None;
        let mut next_resend = Instant::now() + self.options.resend;
        while observation.is_none() || status.is_none() {
            let now = Instant::now();
            if now >= deadline {
                match observation {
                    // A driver without task_status still steps: success is then unknown.
                    Some(obs) => {
                        log::warn!("no task_status for step {} on {}; success unknown", id.step, self.topics.task_status);
                        return Ok((obs, None));
                    }
                    None => bail!(
                        "no observation {}/{}/{} on {} within {:.0} s: the environment stopped answering",
                        id.env,
                        id.episode,
                        id.step,
                        self.topics.observation,
                        self.options.timeout.as_secs_f64()
                    ),
                }
            }
            if let Some(cmd) = resend
                && observation.is_none()
                && now >= next_resend
            {
                next_resend = now + self.options.resend;
                self.resent += 1;
                let commands = &self.commands;
                self.runtime.block_on(commands.async_publish(cmd.clone())).map_err(|e| anyhow!("cannot publish a command: {e:?}"))?;
            }
            let wait = deadline.min(next_resend).saturating_duration_since(now).max(Duration::from_millis(1));
            let (observations, statuses, scene) = (&self.observations, &self.statuses, &self.scene);
            let received = self.runtime.block_on(async {
                tokio::select! {
                    o = observations.async_take() => Received::Observation(o),
                    s = statuses.async_take() => Received::Status(s),
                    Some((stamp, info, m)) = async { match scene { Some(s) => next_scene(s).await, None => std::future::pending().await } } => {
                        Received::Scene(stamp, info, m)
                    }
                    _ = tokio::time::sleep(wait) => Received::Nothing,
                }
            });
            match received {
                Received::Nothing => {}
                Received::Scene(stamp, info, message) => {
                    self.record_scene(&stamp, &info, message);
                }
                Received::Observation(Err(e)) => bail!("an observation on {} did not decode: {e:?}", self.topics.observation),
                Received::Status(Err(e)) => bail!("a task_status on {} did not decode: {e:?}", self.topics.task_status),
                Received::Observation(Ok((obs, info))) => {
                    if obs.id == *id && observation.is_none() {
                        self.record(obs.id.step, now_ns(), source_ns(&info), WireMessage::Observation(obs.clone()));
                        observation = Some(obs);
                    }
                }
                Received::Status(Ok((s, info))) => {
                    if s.id == *id && status.is_none() {
                        self.record(s.id.step, now_ns(), source_ns(&info), WireMessage::TaskStatus(s.clone()));
                        status = Some(s);
                    }
                }
            }
        }
        Ok((observation.expect("loop exits with it"), status))
    }
}

/// The DDS participant (GUID prefix) of a message's publisher.
fn participant(info: &ros2_client::MessageInfo) -> [u8; 12] {
    let gid = info.publisher_gid();
    std::array::from_fn(|i| gid.as_bytes()[i])
}

/// The next scene message with the stamp of the step it shows; `None` for one that does not
/// decode or holds nothing to show (an empty `/tf` or marker array has no stamp of its own).
async fn next_scene(scene: &SceneSubscriptions) -> Option<(Time, ros2_client::MessageInfo, WireMessage)> {
    tokio::select! {
        r = scene.joint_states.async_take() => r.ok().map(|(m, info)| (m.header.stamp.clone(), info, WireMessage::JointStates(m))),
        r = scene.tf.async_take() => r.ok().and_then(|(m, info)| {
            let stamp = m.transforms.first()?.header.stamp.clone();
            Some((stamp, info, WireMessage::Tf(m)))
        }),
        r = scene.markers.async_take() => r.ok().and_then(|(m, info)| {
            let stamp = m.markers.first()?.header.stamp.clone();
            Some((stamp, info, WireMessage::Markers(m)))
        }),
    }
}

/// What one wait on the two subscriptions gave.
enum Received {
    Observation(ros2_client::ReadResult<(Observation, ros2_client::MessageInfo)>),
    Status(ros2_client::ReadResult<(TaskStatus, ros2_client::MessageInfo)>),
    /// A scene message with the stamp of the step it shows.
    Scene(Time, ros2_client::MessageInfo, WireMessage),
    Nothing,
}

impl Environment for LiveEnvironment {
    fn reset(&mut self, seed: u64, variant: ResetVariant) -> anyhow::Result<[f32; OBS_DIM]> {
        self.log.borrow_mut().entries.clear();
        self.last_success.clear();
        let limit = self.options.timeout;
        let reset = &self.reset;
        let request = ResetEnvRequest { seed, variant: variant.name().to_string() };
        let answer = self.runtime.block_on(async { tokio::time::timeout(limit, reset.async_call_service(request)).await });
        let response = match answer {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => bail!("the reset call on {} failed: {e:?}", self.topics.reset),
            Err(_) => bail!("no answer from {} within {:.0} s", self.topics.reset, limit.as_secs_f64()),
        };
        if !response.ok {
            bail!("the environment refused the reset (seed {seed}, variant '{}'): {}", variant.name(), response.message);
        }
        let first = response.observation;
        // The first observation comes in the answer; its copy on the topic is recorded as it
        // arrives (the contract publishes it after a reset) but not waited for.
        self.record(first.id.step, now_ns(), now_ns(), WireMessage::Observation(first.clone()));
        self.env_name = first.id.env.clone();
        let state = first.state;
        self.pending = Some(first);
        Ok(state)
    }

    fn step(&mut self, action: [f32; 4]) -> anyhow::Result<Outcome> {
        // Unlabelled steps carry the intention last announced.
        let task = self.announced.unwrap_or(Task::Reach);
        self.step_labelled(action, task, "expert")
    }

    fn step_labelled(&mut self, action: [f32; 4], task: Task, source: &str) -> anyhow::Result<Outcome> {
        let pending = self.pending.take().ok_or_else(|| anyhow!("step before reset"))?;
        let command =
            Command { header: self.header(), id: pending.id.clone(), action, task: task.name().into(), source: source.to_string() };
        let sent = now_ns();
        let commands = &self.commands;
        self.runtime
            .block_on(commands.async_publish(command.clone()))
            .map_err(|e| anyhow!("cannot publish a command on {}: {e:?}", self.topics.command))?;
        self.record(pending.id.step, sent, sent, WireMessage::Command(command.clone()));
        let next_id = StepId { step: pending.id.step + 1, ..pending.id.clone() };
        let (obs, status) = self.await_step(&next_id, Some(&command))?;
        let (success, reward) = match status {
            Some(s) => {
                // Success is reported per environment task; reorder to env_tasks if the names differ in order.
                let pick = |t: &Task| s.tasks.iter().position(|n| n == t.name());
                let success = self.env_tasks.iter().map(|t| pick(t).and_then(|i| s.success.get(i).copied()).unwrap_or(false)).collect();
                let reward = self.env_tasks.iter().map(|t| pick(t).and_then(|i| s.reward.get(i).copied()).unwrap_or(0.0)).collect();
                (success, reward)
            }
            None => (Vec::new(), Vec::new()),
        };
        // The reference protocol ends an episode when its intention first succeeds.
        let succeeded = |success: &[bool]| self.env_tasks.iter().zip(success).any(|(t, s)| *s && Some(*t) == self.announced);
        let ends = obs.truncated || (succeeded(&success) && !succeeded(&self.last_success));
        self.last_success = success.clone();
        if ends {
            self.await_scene(&obs.header.stamp, Duration::from_millis(100));
        }
        let state = obs.state;
        self.pending = Some(obs);
        Ok(Outcome { observation: state, success, reward })
    }

    fn tasks(&self) -> Vec<Task> {
        self.env_tasks.clone()
    }

    fn announce(&mut self, intention: &IntentionEvent) -> anyhow::Result<()> {
        let id = match &self.pending {
            Some(obs) => obs.id.clone(),
            None => StepId { env: self.env_name.clone(), episode: 0, step: intention.step },
        };
        self.announced = Some(intention.task);
        let index = self.guide_tasks.iter().position(|t| *t == intention.task).unwrap_or(0);
        let msg = Intention {
            header: self.header(),
            id,
            task: intention.task.name().into(),
            tasks: self.guide_tasks.iter().map(|t| t.name().to_string()).collect(),
            index: index as u8,
            scheduler: "guide".into(),
            probabilities: intention.probabilities.clone(),
        };
        let sent = now_ns();
        let intentions = &self.intentions;
        self.runtime
            .block_on(intentions.async_publish(msg.clone()))
            .map_err(|e| anyhow!("cannot publish an intention on {}: {e:?}", self.topics.intention))?;
        self.record(msg.id.step, sent, sent, WireMessage::Intention(msg));
        Ok(())
    }
}

/// Writes the kept episodes' wire messages into a bag, under the topic names they had.
pub struct WireSink {
    writer: BagWriter,
    log: Rc<RefCell<WireLog>>,
    topics: LiveTopics,
    last_time: u64,
}

impl WireSink {
    /// Creates the bag directory `dir` (which must not exist); `options` carries compression,
    /// splits and `custom_data`.
    pub fn create(dir: &std::path::Path, options: WriterOptions, env: &LiveEnvironment) -> anyhow::Result<WireSink> {
        let mut writer = BagWriter::create(dir, options)?;
        let t = env.topics().clone();
        writer.add_topic::<Observation>(&t.observation, Qos::for_lfgp_topic("observation"))?;
        writer.add_topic::<Command>(&t.command, Qos::for_lfgp_topic("command"))?;
        writer.add_topic::<Intention>(&t.intention, Qos::for_lfgp_topic("intention"))?;
        writer.add_topic::<TaskStatus>(&t.task_status, Qos::for_lfgp_topic("task_status"))?;
        if env.records_scene() {
            writer.add_topic::<JointState>(&t.joint_states, Qos::for_lfgp_topic("joint_states"))?;
            writer.add_topic::<TFMessage>(&t.tf, Qos::for_lfgp_topic("tf"))?;
            writer.add_topic::<MarkerArray>(&t.markers, Qos::for_lfgp_topic("markers"))?;
            let latched = env.latched_scene();
            let now = now_ns();
            if let Some(m) = &latched.robot_description {
                writer.add_topic::<StringMsg>(&t.robot_description, Qos::for_lfgp_topic("robot_description"))?;
                writer.write(&t.robot_description, m, now, now)?;
            }
            if let Some(m) = &latched.tf_static {
                writer.add_topic::<TFMessage>(&t.tf_static, Qos::for_lfgp_topic("tf_static"))?;
                writer.write(&t.tf_static, m, now, now)?;
            }
        }
        Ok(WireSink { writer, log: env.log(), topics: t, last_time: 0 })
    }

    /// Closes the bag.
    pub fn finish(mut self) -> anyhow::Result<lfgp_bags::BagMetadata> {
        Ok(self.writer.finish()?)
    }
}

impl Sink for WireSink {
    fn episode(
        &mut self,
        _seed: u64,
        _variant: ResetVariant,
        _intentions: &[IntentionEvent],
        transitions: &[Transition],
    ) -> anyhow::Result<()> {
        let (Some(first), Some(last)) = (transitions.first(), transitions.last()) else { return Ok(()) };
        let (from, to) = (first.step, last.step);
        let log = self.log.borrow();
        for entry in &log.entries {
            let keep = match &entry.message {
                WireMessage::Observation(_) | WireMessage::JointStates(_) | WireMessage::Tf(_) | WireMessage::Markers(_) => {
                    (from..=to + 1).contains(&entry.step)
                }
                WireMessage::Command(_) => (from..=to).contains(&entry.step),
                WireMessage::TaskStatus(_) => (from + 1..=to + 1).contains(&entry.step),
                WireMessage::Intention(_) => entry.step <= to,
            };
            if !keep {
                continue;
            }
            // Log times only move forward, as a recorder's receive times do.
            let t = entry.log_time.max(self.last_time);
            self.last_time = t;
            match &entry.message {
                WireMessage::Observation(m) => self.writer.write(&self.topics.observation, m, t, entry.publish_time)?,
                WireMessage::Command(m) => self.writer.write(&self.topics.command, m, t, entry.publish_time)?,
                WireMessage::Intention(m) => self.writer.write(&self.topics.intention, m, t, entry.publish_time)?,
                WireMessage::TaskStatus(m) => self.writer.write(&self.topics.task_status, m, t, entry.publish_time)?,
                WireMessage::JointStates(m) => self.writer.write(&self.topics.joint_states, m, t, entry.publish_time)?,
                WireMessage::Tf(m) => self.writer.write(&self.topics.tf, m, t, entry.publish_time)?,
                WireMessage::Markers(m) => self.writer.write(&self.topics.markers, m, t, entry.publish_time)?,
            }
        }
        Ok(())
    }
}

/// Connects to the live environment for a collection of `tasks` and creates its bag (which
/// must not exist yet), with the collection's `custom_data` entries added to `options`.
pub(crate) fn start_live_collection(
    c: &Collection,
    options: WriterOptions,
    ros_args: RosArgs,
    live: LiveOptions,
    tasks: &[Task],
) -> anyhow::Result<(LiveEnvironment, WireSink)> {
    if c.out.exists() {
        bail!("{} exists: a collection never overwrites a bag", c.out.display());
    }
    let env = LiveEnvironment::connect(ros_args, tasks.to_vec(), live)?;
    let options = options
        .custom("environment", "lfgp_panda_play_insert_tray")
        .custom("main_task", c.main.name())
        .custom("protocol", c.protocol.name())
        .custom("seed", c.seed.to_string())
        .custom("tasks", tasks.iter().map(|t| t.name()).collect::<Vec<_>>().join(","))
        .custom("collection", "live")
        .custom("env", env.env_name());
    let sink = WireSink::create(&c.out, options, &env).with_context(|| format!("cannot create the bag {}", c.out.display()))?;
    Ok((env, sink))
}

/// Runs a collection against a live environment and records what crossed the wire.
/// `options` are the bag writer's (compression, splits); the collection's `custom_data` entries
/// are added to them.
pub fn collect_live(
    c: &Collection,
    options: WriterOptions,
    ros_args: RosArgs,
    live: LiveOptions,
    demonstrator: &mut dyn Demonstrator,
) -> anyhow::Result<CollectionSummary> {
    let guide_tasks = lfgp_sim::tasks::task_list(c.main);
    let (mut env, mut sink) = start_live_collection(c, options, ros_args, live, &guide_tasks)?;
    let mut guide = Guide::new(c.main, guide_tasks.clone(), c.protocol.clone(), c.seed);
    let start = Instant::now();
    let stopped = || c.stop.load(Ordering::Relaxed);
    let mut failure = None;
    let mut progress = Reporter::new(Duration::from_secs(2));
    start_progress(&mut progress, &guide);
    while !guide.done() && guide.progress().episodes < c.max_episodes && !demonstrator.stop_requested() && !stopped() {
        if let Err(e) = guide.run_episode(&mut env, demonstrator, &mut sink) {
            // Finish the bag with what was kept, then report the error (unless a signal caused it).
            if !stopped() {
                failure = Some(e);
            }
            break;
        }
        report_progress(&mut progress, &guide, " over DDS");
    }
    progress.finish();
    if stopped() {
        log::info!("stopping early on request; finishing the bag");
    }
    if env.resent_commands() > 0 {
        log::info!("{} commands were sent again because their answer was late", env.resent_commands());
    }
    let progress = guide.progress().clone();
    let metadata = sink.finish()?;
    if let Some(e) = failure {
        return Err(e.context(format!(
            "collection stopped after {} episodes; the bag {} holds the {} kept",
            progress.episodes,
            c.out.display(),
            progress.kept
        )));
    }
    Ok(CollectionSummary { progress, tasks: guide_tasks, messages: metadata.message_count, seconds: start.elapsed().as_secs_f64() })
}
