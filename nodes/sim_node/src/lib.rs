//! `sim_node`: the ROS 2 adapter of the simulator library (`lfgp-sim`), which knows nothing of ROS.
//!
//! Topics (relative to the node namespace, QoS from the contract): `observation`, `task_status`,
//! `joint_states`, `wrench`, `markers`, `robot_description` (latched URDF), `/tf`, `/tf_static`,
//! and `/clock` when `publish_clock` is set; it listens on `command` and serves `reset`.
//!
//! Lockstep (the default): publish observation *t*, wait for the command with the same `id`,
//! step, publish *t + 1*; the pending observation is re-published every `lockstep_repeat_ms` so a
//! late or lossy peer never deadlocks the loop. Real time: step at `rate_hz`; a missing command
//! is a zero-motion step with the gripper unchanged, counted and reported.

use futures::StreamExt as _;
use lfgp_core::tasks::{Task, main_task_names, task_list};
use lfgp_msgs::builtin_interfaces::msg::Time;
use lfgp_msgs::geometry_msgs::msg::{Vector3 as RosVector3, Wrench, WrenchStamped};
use lfgp_msgs::msg::{Command, Observation, StepId, TaskStatus as TaskStatusMsg};
use lfgp_msgs::sensor_msgs::msg::JointState;
use lfgp_msgs::srv::{ResetEnv, ResetEnvResponse};
use lfgp_msgs::std_msgs::msg::{Header, String as StringMsg};
use lfgp_msgs::tf2_msgs::msg::TFMessage;
use lfgp_msgs::visualization_msgs::msg::MarkerArray;
use lfgp_runtime::{DdsConfig, NodeSpec, ParamSpec, RosArgs, RosNode, qos};
use lfgp_sim::scene_messages::{robot_description, scene_messages, static_transforms};
use lfgp_sim::{EnvConfig, PlayEnv, ResetVariant, StepResult};
use nalgebra::Vector3;
use std::time::{Duration, Instant};

/// The simulator node's parameters.
pub fn param_specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::int("seed", 0, "seed of the first episode; episode k is reset with seed + k").range(0.0, 9.0e15),
        ParamSpec::string(
            "variant",
            "auto",
            "reset variant of automatic resets; auto: the main task's (unstack_stack for Unstack-Stack, else the default)",
        )
        .choices(&["auto", "", "unstack_stack"]),
        ParamSpec::string("main_task", "stack", "main task whose task list is judged on task_status").choices(&main_task_names()),
        ParamSpec::string("mode", "lockstep", "lockstep: step when the matching command arrives; realtime: step at rate_hz")
            .choices(&["lockstep", "realtime"]),
        ParamSpec::double("rate_hz", 20.0, "control rate in realtime mode (Hz); can be set while running, effective from the next step")
            .range(0.1, 1000.0)
            .dynamic(),
        ParamSpec::int(
            "lockstep_repeat_ms",
            100,
            "re-publish the pending observation this often while waiting (ms); can be set while running, effective from the next wait",
        )
        .range(1.0, 60000.0)
        .dynamic(),
        ParamSpec::bool("auto_reset", true, "reset by itself after the last step of an episode"),
        ParamSpec::int("max_episodes", 0, "stop after this many episodes (0: run until shut down)").range(0.0, 1.0e12),
        ParamSpec::string("env_name", "", "StepId.env of this instance (default: the node's namespace)"),
        ParamSpec::string("frame_id", "panda_link0", "robot base frame of observations and visualisation"),
        ParamSpec::double("visual_rate_hz", 20.0, "upper bound on the rate of tf, joint_states, wrench and markers (Hz)")
            .range(0.1, 1000.0),
        ParamSpec::bool("publish_clock", false, "publish /clock with the simulation time and stamp everything with it"),
    ]
}

/// The variant of automatic resets the parameters ask for: `variant`, where `auto` (the
/// default) is the main task's own, so a node started from any `params/unstack_stack_*.yaml`
/// resets green on blue as the experiment's training and evaluation do.
pub fn reset_variant(p: &lfgp_runtime::Params) -> anyhow::Result<ResetVariant> {
    let main = Task::from_name(&p.string("main_task")).ok_or_else(|| anyhow::anyhow!("unknown main task"))?;
    Ok(match p.string("variant").as_str() {
        "auto" => ResetVariant::of_main_task(main),
        name => ResetVariant::parse(name)?,
    })
}

/// Runs the node until shutdown (SIGINT/SIGTERM) or `max_episodes`.
pub fn run(ros_args: RosArgs) -> anyhow::Result<()> {
    run_with(DdsConfig::from_env()?, ros_args)
}

/// Like [`run`], with the DDS settings given instead of read from the environment.
pub fn run_with(dds: DdsConfig, ros_args: RosArgs) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async move {
        let context = dds.context()?;
        let mut node = RosNode::start(&context, NodeSpec::new("sim", param_specs()), ros_args)?;
        SimNode::new(&mut node)?.run(&node).await
    })
}

struct Publishers {
    observation: ros2_client::Publisher<Observation>,
    task_status: ros2_client::Publisher<TaskStatusMsg>,
    joint_states: ros2_client::Publisher<JointState>,
    tf: ros2_client::Publisher<TFMessage>,
    tf_static: ros2_client::Publisher<TFMessage>,
    robot_description: ros2_client::Publisher<StringMsg>,
    wrench: ros2_client::Publisher<WrenchStamped>,
    markers: ros2_client::Publisher<MarkerArray>,
    clock: Option<ros2_client::Publisher<lfgp_msgs::rosgraph_msgs::msg::Clock>>,
}

/// Counters reported at shutdown (and in the logs).
#[derive(Debug, Default)]
struct Counters {
    steps: u64,
    wrong_id: u64,
    non_finite: u64,
    clipped: u64,
    missing: u64,
    republished: u64,
}

struct SimNode {
    env: PlayEnv,
    env_name: String,
    frame_id: String,
    episode: u64,
    seed: u64,
    variant: ResetVariant,
    realtime: Option<Duration>,
    repeat: Duration,
    /// `Params::changes` when `realtime` and `repeat` were last read.
    params_seen: u64,
    auto_reset: bool,
    max_episodes: u64,
    visual_period: Duration,
    last_visual: Option<Instant>,
    sim_clock: bool,
    sim_time_ns: i64,
    last_status: Option<StepResult>,
    publishers: Publishers,
    commands: Option<ros2_client::Subscription<Command>>,
    reset: Option<ros2_client::Server<<ResetEnv as lfgp_msgs::RosService>::Request, ResetEnvResponse>>,
    counters: Counters,
    warned_at: Option<Instant>,
}

fn vec3(v: &Vector3<f64>) -> RosVector3 {
    RosVector3 { x: v.x, y: v.y, z: v.z }
}

impl SimNode {
    fn new(node: &mut RosNode) -> anyhow::Result<SimNode> {
        let p = node.params().clone();
        let main = Task::from_name(&p.string("main_task")).ok_or_else(|| anyhow::anyhow!("unknown main task"))?;
        let cfg = EnvConfig { tasks: task_list(main), ..EnvConfig::default() };
        let seed = p.int("seed") as u64;
        let variant = reset_variant(&p)?;
        let mut env = PlayEnv::new(cfg, seed)?;
        env.reset(seed, variant);
        let env_name = match p.string("env_name") {
            name if name.is_empty() => node.identity().namespace.clone(),
            name => name,
        };
        let sim_clock = p.bool("publish_clock");
        let publishers = Publishers {
            observation: node.publisher("observation", qos::control_stream())?,
            task_status: node.publisher("task_status", qos::control_stream())?,
            joint_states: node.publisher("joint_states", qos::joint_states())?,
            tf: node.publisher("/tf", qos::tf())?,
            tf_static: node.publisher("/tf_static", qos::latched())?,
            robot_description: node.publisher("robot_description", qos::latched())?,
            wrench: node.publisher("wrench", qos::visualisation())?,
            markers: node.publisher("markers", qos::visualisation())?,
            clock: if sim_clock { Some(node.publisher("/clock", qos::clock())?) } else { None },
        };
        let commands = Some(node.subscription::<Command>("command", qos::control_stream())?);
        let reset = Some(node.server::<ResetEnv>("reset")?);
        let realtime = (p.string("mode") == "realtime").then(|| Duration::from_secs_f64(1.0 / p.double("rate_hz")));
        Ok(SimNode {
            env,
            env_name,
            frame_id: p.string("frame_id"),
            episode: 0,
            seed,
            variant,
            realtime,
            repeat: Duration::from_millis(p.int("lockstep_repeat_ms") as u64),
            params_seen: p.changes(),
            auto_reset: p.bool("auto_reset"),
            max_episodes: p.int("max_episodes") as u64,
            visual_period: Duration::from_secs_f64(1.0 / p.double("visual_rate_hz")),
            last_visual: None,
            sim_clock,
            sim_time_ns: 0,
            last_status: None,
            publishers,
            commands,
            reset,
            counters: Counters::default(),
            warned_at: None,
        })
    }

    fn stamp(&self, node: &RosNode) -> Time {
        if self.sim_clock { lfgp_runtime::clock::time_from_nanos(self.sim_time_ns) } else { node.clock().now() }
    }

    fn id(&self) -> StepId {
        StepId { env: self.env_name.clone(), episode: self.episode, step: self.env.step_index() }
    }

    fn observation_msg(&self, stamp: &Time) -> Observation {
        Observation {
            header: Header { stamp: stamp.clone(), frame_id: self.frame_id.clone() },
            id: self.id(),
            state: *self.env.observation(),
            truncated: self.env.step_index() >= self.env.config().episode_steps,
        }
    }

    /// Warnings about bad commands are throttled to one per second.
    fn warn_throttled(&mut self, text: impl FnOnce() -> String) {
        if self.warned_at.is_none_or(|t| t.elapsed() > Duration::from_secs(1)) {
            self.warned_at = Some(Instant::now());
            log::warn!("{}", text());
        }
    }

    async fn publish_all(&mut self, node: &RosNode, force_visuals: bool) {
        let stamp = self.stamp(node);
        self.publish_all_at(stamp, force_visuals).await;
    }

    /// Publishes the pending observation, its task status and (unless throttled) the scene,
    /// all stamped `stamp`.
    async fn publish_all_at(&mut self, stamp: Time, force_visuals: bool) {
        if let Some(clock) = &self.publishers.clock {
            let _ = clock.async_publish(lfgp_msgs::rosgraph_msgs::msg::Clock { clock: stamp.clone() }).await;
        }
        if let Err(e) = self.publishers.observation.async_publish(self.observation_msg(&stamp)).await {
            log::warn!("observation not sent: {e:?}");
        }
        let tasks = self.env.config().tasks.clone();
        let (success, reward) = match &self.last_status {
            Some(r) => (r.status.success.clone(), r.status.reward.clone()),
            None => (vec![false; tasks.len()], vec![0.0; tasks.len()]),
        };
        let status = TaskStatusMsg {
            header: Header { stamp: stamp.clone(), frame_id: self.frame_id.clone() },
            id: self.id(),
            tasks: tasks.iter().map(|t| t.name().to_string()).collect(),
            success,
            reward,
        };
        let _ = self.publishers.task_status.async_publish(status).await;
        if force_visuals || self.last_visual.is_none_or(|t| t.elapsed() >= self.visual_period) {
            self.last_visual = Some(Instant::now());
            self.publish_visuals(&stamp).await;
        }
    }

    async fn publish_visuals(&self, stamp: &Time) {
        let scene = scene_messages(self.env.model(), &self.env.scene_state(), &self.frame_id, stamp);
        let _ = self.publishers.joint_states.async_publish(scene.joint_states).await;
        let _ = self.publishers.tf.async_publish(scene.tf).await;
        let (force, torque) = self.env.world().wrist_wrench();
        let wrench = WrenchStamped {
            header: Header { stamp: stamp.clone(), frame_id: "panda_link8".into() },
            wrench: Wrench { force: vec3(&force), torque: vec3(&torque) },
        };
        let _ = self.publishers.wrench.async_publish(wrench).await;
        let _ = self.publishers.markers.async_publish(scene.markers).await;
    }

    async fn publish_static(&self, node: &RosNode) {
        let stamp = self.stamp(node);
        let _ = self.publishers.robot_description.async_publish(robot_description()).await;
        let _ = self.publishers.tf_static.async_publish(static_transforms(&self.frame_id, &stamp)).await;
    }

    fn begin_episode(&mut self, seed: u64, variant: ResetVariant) {
        self.env.reset(seed, variant);
        self.last_status = None;
    }

    /// Applies a command (already matched to the pending observation) and steps.
    fn apply(&mut self, action: [f32; 4]) {
        let action = if action.iter().any(|a| !a.is_finite()) {
            self.counters.non_finite += 1;
            let n = self.counters.non_finite;
            self.warn_throttled(|| format!("rejected a non-finite command {action:?} (zero motion instead; {n} so far)"));
            self.hold_action()
        } else {
            action
        };
        match self.env.step(action) {
            Ok(result) => {
                if result.clipped {
                    self.counters.clipped += 1;
                    let n = self.counters.clipped;
                    self.warn_throttled(|| format!("clipped a command outside [-1, 1]: {action:?} ({n} so far)"));
                }
                self.last_status = Some(result);
            }
            Err(e) => log::error!("step failed: {e}"),
        }
        self.counters.steps += 1;
        self.sim_time_ns += (self.env.config().physics.control_dt() * 1e9) as i64;
    }

    /// Zero motion, gripper unchanged.
    fn hold_action(&self) -> [f32; 4] {
        [0.0, 0.0, 0.0, if self.env.gripper_closed() { 1.0 } else { -1.0 }]
    }

    fn episode_over(&self) -> bool {
        self.env.step_index() >= self.env.config().episode_steps
    }

    fn command_matches(&mut self, cmd: &Command) -> bool {
        let id = self.id();
        if cmd.id == id {
            return true;
        }
        if cmd.id.env == id.env {
            self.counters.wrong_id += 1;
            let n = self.counters.wrong_id;
            self.warn_throttled(|| format!("ignored a command for {:?} while waiting for {:?} ({n} so far)", cmd.id, id));
        }
        false
    }

    async fn run(mut self, node: &RosNode) -> anyhow::Result<()> {
        log::info!(
            "{} simulating {} (tasks: {}) in {} mode; observation on {}",
            node.identity().fully_qualified_name(),
            self.env_name,
            self.env.config().tasks.iter().map(|t| t.name()).collect::<Vec<_>>().join(", "),
            if self.realtime.is_some() { "realtime" } else { "lockstep" },
            node.resolve("observation")?
        );
        self.publish_static(node).await;
        let commands = self.commands.take().expect("created in new");
        let reset = self.reset.take().expect("created in new");
        let mut command_stream = Box::pin(commands.async_stream());
        let mut reset_stream = Box::pin(reset.receive_request_stream());
        let shutdown = lfgp_runtime::shutdown_signal();
        tokio::pin!(shutdown);
        let mut latest_command: Option<Command> = None;
        self.publish_all(node, true).await;
        let mut republish = tokio::time::interval(self.realtime.unwrap_or(self.repeat));
        republish.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        republish.reset();
        loop {
            self.follow_param_changes(node, &mut republish);
            tokio::select! {
                _ = &mut shutdown => break,
                _ = node.params().changed() => {}
                request = reset_stream.next() => {
                    let Some(request) = request else { break };
                    let (request_id, req) = match request {
                        Ok(r) => r,
                        Err(e) => { log::warn!("bad reset request: {e:?}"); continue; }
                    };
                    // The first observation of the episode goes out twice (in the answer and on
                    // the topic) with one stamp, the stamp its scene carries.
                    let stamp = self.stamp(node);
                    let response = match ResetVariant::parse(&req.variant) {
                        Ok(variant) => {
                            self.episode += 1;
                            self.begin_episode(req.seed, variant);
                            latest_command = None;
                            ResetEnvResponse { ok: true, message: format!("episode {} reset with seed {}", self.episode, req.seed), observation: self.observation_msg(&stamp) }
                        }
                        Err(e) => ResetEnvResponse { ok: false, message: e.to_string(), observation: self.observation_msg(&self.stamp(node)) },
                    };
                    let ok = response.ok;
                    if let Err(e) = reset.async_send_response(request_id, response).await {
                        log::warn!("reset response not sent: {e:?}");
                    }
                    if ok {
                        self.publish_all_at(stamp, true).await;
                        republish.reset();
                    }
                }
                item = command_stream.next() => {
                    let Some(item) = item else { break };
                    let cmd = match item {
                        Ok((cmd, _)) => cmd,
                        Err(e) => { self.warn_throttled(|| format!("dropped a command that does not decode: {e:?}")); continue; }
                    };
                    if !self.command_matches(&cmd) {
                        continue;
                    }
                    if self.episode_over() {
                        self.warn_throttled(|| "the episode is over (auto_reset is off): call the reset service".to_string());
                        continue;
                    }
                    if self.realtime.is_some() {
                        latest_command = Some(cmd);
                        continue;
                    }
                    self.apply(cmd.action);
                    if !self.after_step(node).await { break; }
                    republish.reset();
                }
                _ = republish.tick() => {
                    if self.realtime.is_some() {
                        if self.episode_over() {
                            continue;
                        }
                        let action = match latest_command.take() {
                            Some(cmd) => cmd.action,
                            None => {
                                self.counters.missing += 1;
                                self.hold_action()
                            }
                        };
                        self.apply(action);
                        if !self.after_step(node).await { break; }
                    } else {
                        self.counters.republished += 1;
                        self.publish_all(node, false).await;
                    }
                }
            }
        }
        log::info!("sim stopping: {:?}", self.counters);
        Ok(())
    }

    /// Takes up a change of `rate_hz` or `lockstep_repeat_ms` made through the parameter
    /// services: the loop's timer runs at the new period from the next step (realtime) or the
    /// next wait for a command (lockstep).
    fn follow_param_changes(&mut self, node: &RosNode, timer: &mut tokio::time::Interval) {
        let p = node.params();
        if p.changes() == self.params_seen {
            return;
        }
        self.params_seen = p.changes();
        let repeat = Duration::from_millis(p.int("lockstep_repeat_ms") as u64);
        let realtime = self.realtime.map(|_| Duration::from_secs_f64(1.0 / p.double("rate_hz")));
        if repeat == self.repeat && realtime == self.realtime {
            return;
        }
        self.repeat = repeat;
        self.realtime = realtime;
        let period = self.realtime.unwrap_or(self.repeat);
        log::info!("now {}: period {period:?}", if self.realtime.is_some() { "stepping" } else { "re-publishing while waiting" });
        *timer = tokio::time::interval_at(tokio::time::Instant::now() + period, period);
        timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    }

    /// Publishes the new observation, resetting first when the episode ended and auto_reset is
    /// on. Returns false when the node should stop.
    async fn after_step(&mut self, node: &RosNode) -> bool {
        if self.episode_over() {
            // The last observation (truncated) goes out before the reset.
            self.publish_all(node, true).await;
            if self.max_episodes > 0 && self.episode + 1 >= self.max_episodes {
                log::info!("finished {} episode(s)", self.episode + 1);
                // Let reliable readers take the last observation before the writer goes away.
                tokio::time::sleep(std::time::Duration::from_millis(500)).await;
                return false;
            }
            if !self.auto_reset {
                return true;
            }
            self.episode += 1;
            self.begin_episode(self.seed.wrapping_add(self.episode), self.variant);
        }
        self.publish_all(node, false).await;
        true
    }
}
