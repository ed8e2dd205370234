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
use lfgp_msgs::builtin_interfaces::msg::{Duration as RosDuration, Time};
use lfgp_msgs::geometry_msgs::msg::{Point, Pose, Quaternion, Transform, TransformStamped, Vector3 as RosVector3, Wrench, WrenchStamped};
use lfgp_msgs::msg::{Command, Observation, StepId, TaskStatus as TaskStatusMsg};
use lfgp_msgs::sensor_msgs::msg::JointState;
use lfgp_msgs::srv::{ResetEnv, ResetEnvResponse};
use lfgp_msgs::std_msgs::msg::{ColorRGBA, Header, String as StringMsg};
use lfgp_msgs::tf2_msgs::msg::TFMessage;
use lfgp_msgs::visualization_msgs::msg::{Marker, MarkerArray};
use lfgp_runtime::{DdsConfig, NodeSpec, ParamSpec, RosArgs, RosNode, qos};
use lfgp_sim::robot::{ARM_JOINT_NAMES, FINGER_JOINT_NAMES, PANDA_URDF};
use lfgp_sim::scene::*;
use lfgp_sim::{EnvConfig, PlayEnv, ResetVariant, StepResult};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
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
        ParamSpec::double("rate_hz", 20.0, "control rate in realtime mode (Hz)").range(0.1, 1000.0),
        ParamSpec::int("lockstep_repeat_ms", 100, "re-publish the pending observation this often while waiting (ms)").range(1.0, 60000.0),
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

fn quat(q: &UnitQuaternion<f64>) -> Quaternion {
    let q = q.quaternion();
    Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
}

fn transform(parent: &str, child: &str, pose: &Isometry3<f64>, stamp: &Time) -> TransformStamped {
    TransformStamped {
        header: Header { stamp: stamp.clone(), frame_id: parent.to_string() },
        child_frame_id: child.to_string(),
        transform: Transform { translation: vec3(&pose.translation.vector), rotation: quat(&pose.rotation) },
    }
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
        let world = self.env.world();
        let header = Header { stamp: stamp.clone(), frame_id: self.frame_id.clone() };
        let q = world.arm_positions();
        let fingers = world.finger_positions();
        let mut names: Vec<String> = ARM_JOINT_NAMES.iter().map(|s| s.to_string()).collect();
        names.extend(FINGER_JOINT_NAMES.iter().map(|s| s.to_string()));
        let mut position = q.to_vec();
        position.extend(fingers);
        let mut velocity = world.arm_velocities().to_vec();
        velocity.extend(world.finger_velocities());
        let _ = self
            .publishers
            .joint_states
            .async_publish(JointState { header: header.clone(), name: names, position, velocity, effort: Vec::new() })
            .await;

        let model = self.env.model();
        let links = model.link_poses(&q);
        let mut transforms: Vec<TransformStamped> =
            links.iter().enumerate().map(|(i, pose)| transform(&self.frame_id, &format!("panda_link{}", i + 1), pose, stamp)).collect();
        let hand = links[6] * model.link7_to_hand;
        transforms.push(transform(&self.frame_id, "panda_hand", &hand, stamp));
        for (k, name) in ["panda_leftfinger", "panda_rightfinger"].iter().enumerate() {
            let pose = hand * model.fingers[k].origin * nalgebra::Translation3::from(model.fingers[k].axis * fingers[k]);
            transforms.push(transform(&self.frame_id, name, &pose, stamp));
        }
        transforms.push(transform(&self.frame_id, "panda_grasptarget", &world.tcp_pose(), stamp));
        for (index, name) in ["blue_block", "green_block"].iter().enumerate() {
            let b = world.block(index);
            transforms.push(transform(&self.frame_id, name, &Isometry3::from_parts(b.position.into(), b.rotation), stamp));
        }
        let _ = self.publishers.tf.async_publish(TFMessage { transforms }).await;

        let (force, torque) = world.wrist_wrench();
        let wrench = WrenchStamped {
            header: Header { stamp: stamp.clone(), frame_id: "panda_link8".into() },
            wrench: Wrench { force: vec3(&force), torque: vec3(&torque) },
        };
        let _ = self.publishers.wrench.async_publish(wrench).await;
        let _ = self.publishers.markers.async_publish(MarkerArray { markers: self.markers(&header) }).await;
    }

    fn markers(&self, header: &Header) -> Vec<Marker> {
        let cube = |id: i32, ns: &str, centre: [f64; 3], size: [f64; 3], rotation: UnitQuaternion<f64>, rgba: [f32; 4]| Marker {
            header: header.clone(),
            ns: ns.to_string(),
            id,
            r#type: Marker::CUBE,
            action: Marker::ADD,
            pose: Pose { position: Point { x: centre[0], y: centre[1], z: centre[2] }, orientation: quat(&rotation) },
            scale: RosVector3 { x: size[0], y: size[1], z: size[2] },
            color: ColorRGBA { r: rgba[0], g: rgba[1], b: rgba[2], a: rgba[3] },
            lifetime: RosDuration::default(),
            ..Marker::default()
        };
        let [cx, cy] = TRAY_CENTRE;
        let flat = UnitQuaternion::identity();
        let mut markers = vec![cube(
            0,
            "tray",
            [cx, cy, (TRAY_BOTTOM_Z + TRAY_FLOOR_Z) / 2.0],
            [2.0 * TRAY_FLOOR_HALF, 2.0 * TRAY_FLOOR_HALF, TRAY_FLOOR_Z - TRAY_BOTTOM_Z],
            flat,
            [0.6, 0.6, 0.6, 1.0],
        )];
        for (i, [x, y]) in SLOT_CENTRES.iter().enumerate() {
            markers.push(cube(
                i as i32,
                "slots",
                [*x, *y, TRAY_FLOOR_Z - SLOT_DEPTH / 2.0 + 0.0005],
                [SLOT_SIDE, SLOT_SIDE, SLOT_DEPTH],
                flat,
                [0.15, 0.15, 0.15, 1.0],
            ));
        }
        for (i, (z, rgba)) in ZONE_CENTRES.iter().zip([[0.0, 0.0, 1.0, 0.25], [0.0, 1.0, 0.0, 0.25]]).enumerate() {
            markers.push(cube(i as i32, "zones", [z[0], z[1], z[2] + 0.0025], [ZONE_SIDE, ZONE_SIDE, 0.005], flat, rgba));
        }
        for (i, rgba) in [[0.0, 0.0, 1.0, 1.0], [0.0, 0.8, 0.0, 1.0]].into_iter().enumerate() {
            let b = self.env.world().block(i);
            markers.push(cube(i as i32, "blocks", b.position.into(), [BLOCK_SIZE; 3], b.rotation, rgba));
        }
        markers
    }

    async fn publish_static(&self, node: &RosNode) {
        let stamp = self.stamp(node);
        let _ = self.publishers.robot_description.async_publish(StringMsg { data: PANDA_URDF.to_string() }).await;
        let zones: Vec<TransformStamped> = ZONE_CENTRES
            .iter()
            .zip(["blue_zone", "green_zone"])
            .map(|(c, name)| transform(&self.frame_id, name, &Isometry3::translation(c[0], c[1], c[2]), &stamp))
            .collect();
        let _ = self.publishers.tf_static.async_publish(TFMessage { transforms: zones }).await;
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
            tokio::select! {
                _ = &mut shutdown => break,
                request = reset_stream.next() => {
                    let Some(request) = request else { break };
                    let (request_id, req) = match request {
                        Ok(r) => r,
                        Err(e) => { log::warn!("bad reset request: {e:?}"); continue; }
                    };
                    let response = match ResetVariant::parse(&req.variant) {
                        Ok(variant) => {
                            self.episode += 1;
                            self.begin_episode(req.seed, variant);
                            latest_command = None;
                            let stamp = self.stamp(node);
                            ResetEnvResponse { ok: true, message: format!("episode {} reset with seed {}", self.episode, req.seed), observation: self.observation_msg(&stamp) }
                        }
                        Err(e) => ResetEnvResponse { ok: false, message: e.to_string(), observation: self.observation_msg(&self.stamp(node)) },
                    };
                    let ok = response.ok;
                    if let Err(e) = reset.async_send_response(request_id, response).await {
                        log::warn!("reset response not sent: {e:?}");
                    }
                    if ok {
                        self.publish_all(node, true).await;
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
