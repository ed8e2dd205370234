//! The `policy_node`: answers every new `observation` with a `command` from the acting
//! intention's policy head, picks intentions with a scheduler every
//! [`SCHEDULER_PERIOD`](lfgp_core::SCHEDULER_PERIOD) steps (step 0 of
//! each episode included) and announces each choice on `intention`; takes new actor weights from
//! `policy_checkpoint`, swapping them in only at the start of an episode.
//!
//! This crate is the ROS 2 adapter only: the actor ([`PolicyActor`]), the schedulers and the
//! networks are `lfgp-policy`, which knows nothing of ROS.

use anyhow::{Context as _, Result, anyhow, bail};
use futures::StreamExt as _;
use lfgp_core::tasks::{Task, main_task_names};
use lfgp_core::{ACTION_DIM, OBS_DIM as STATE_DIM};
use lfgp_msgs::msg::{Command, Intention, Observation, PolicyCheckpoint, StepId};
use lfgp_msgs::std_msgs::msg::Header;
use lfgp_policy::schedulers::{AnyScheduler, Scheduler, SchedulerKind, is_decision_step};
use lfgp_policy::{MainTaskReward, Noise, PolicyActor, check_single_task_scheduler};
use lfgp_runtime::{DdsConfig, NodeSpec, ParamSpec, RosArgs, RosNode, qos};
use rand::{Rng as _, SeedableRng as _};
use std::time::Instant;

/// The policy node's parameters.
pub fn param_specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::string(
            "mode",
            "train",
            "train: stochastic actions (uniform random during exploration_steps); eval: tanh(mean); can be set while running, effective from the next observation",
        )
        .choices(&["train", "eval"])
        .dynamic(),
        ParamSpec::string("scheduler", "wrs_hc", "intention scheduler").choices(&SchedulerKind::NAMES),
        ParamSpec::string("main_task", "stack", "main task; its task list gives the intentions").choices(&main_task_names()),
        ParamSpec::int(
            "exploration_steps",
            0,
            "train mode: uniform random actions in [-1, 1]^4 for this many steps of this node; can be set while running, effective from the next observation",
        )
        .range(0.0, 9.0e15)
        .dynamic(),
        ParamSpec::int("hidden", 256, "hidden units of the trunk and of every head (random initial weights only)").range(1.0, 65536.0),
        ParamSpec::int("seed", 0, "seed of the initial weights, the action noise and the scheduler").range(0.0, 9.0e15),
        ParamSpec::string("checkpoint_file", "", "actor weights (safetensors) to start from instead of random ones"),
        ParamSpec::string("source", "policy", "Command.source: policy, or scheduler:<name> for scheduler-labelled data")
            .choices(&["policy", "scheduler"]),
    ]
}

/// Counts of what the node did (logged at shutdown, returned to callers).
#[derive(Debug, Default, Clone, Copy)]
pub struct PolicyStats {
    /// Commands sent for new observations.
    pub commands: u64,
    /// Commands re-sent for a re-published observation.
    pub resent: u64,
    /// Scheduler decisions announced.
    pub intentions: u64,
    /// Checkpoints swapped in.
    pub checkpoints_applied: u64,
    /// Checkpoints refused.
    pub checkpoints_rejected: u64,
    /// When the first command went out.
    pub first_command: Option<Instant>,
    /// When the latest command went out.
    pub last_command: Option<Instant>,
    /// Time spent choosing intentions and computing actions (the rest is waiting and DDS).
    pub compute: std::time::Duration,
}

/// The node's state between messages.
struct PolicyNode {
    actor: PolicyActor,
    pending: Option<(u64, PolicyActor)>,
    scheduler: AnyScheduler,
    main: Task,
    tasks: Vec<Task>,
    rng: rand_chacha::ChaCha8Rng,
    noise: Noise,
    eval: bool,
    exploration_steps: u64,
    /// `Params::changes` when `eval` and `exploration_steps` were last read.
    params_seen: u64,
    source: String,
    current: Option<(String, u64)>,
    active: usize,
    last: Option<Command>,
    stats: PolicyStats,
    /// The learned scheduler's rewards: the main task's discriminator, from the latest checkpoint
    /// that carried one.
    main_reward: Option<MainTaskReward>,
    pending_reward: Option<MainTaskReward>,
    /// (s, a) of the current episode, for the learned scheduler's returns.
    episode_rows: Vec<([f32; STATE_DIM], [f32; ACTION_DIM])>,
}

/// Runs the node until shutdown (SIGINT/SIGTERM).
pub fn run(ros_args: RosArgs) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async move {
        let context = DdsConfig::from_env()?.context()?;
        let mut node = RosNode::start(&context, NodeSpec::new("policy", param_specs()), ros_args)?;
        serve(&mut node, None).await.map(|_| ())
    })
}

/// Serves `node` (started with [`param_specs`]) until shutdown, or until `max_commands` new
/// observations have been answered.
pub async fn serve(node: &mut RosNode, max_commands: Option<u64>) -> Result<PolicyStats> {
    let p = node.params().clone();
    let main = Task::from_name(&p.string("main_task")).ok_or_else(|| anyhow!("unknown main task {}", p.string("main_task")))?;
    let kind: SchedulerKind = p.string("scheduler").parse()?;
    let scheduler = AnyScheduler::new(kind, main)?;
    let tasks = scheduler.tasks().to_vec();
    let seed = p.int("seed") as u64;
    let actor = match p.string("checkpoint_file") {
        path if path.is_empty() => PolicyActor::random(tasks.len(), p.int("hidden") as usize, seed)?,
        path => {
            let bytes = std::fs::read(&path).with_context(|| format!("cannot read {path}"))?;
            PolicyActor::from_safetensors_for_list(&bytes, tasks.len()).with_context(|| format!("{path} holds no usable actor"))?
        }
    };
    if let Err(e) = check_single_task_scheduler(&actor, tasks.len(), kind) {
        bail!("{}: {e}", p.string("checkpoint_file"));
    }
    let source = if p.string("source") == "scheduler" { format!("scheduler:{}", kind.name()) } else { "policy".to_string() };
    let mut state = PolicyNode {
        actor,
        pending: None,
        scheduler,
        main,
        tasks,
        rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_5c4e_d01e),
        noise: Noise::from_seed(seed.wrapping_add(1)),
        eval: p.string("mode") == "eval",
        exploration_steps: p.int("exploration_steps") as u64,
        params_seen: p.changes(),
        source,
        current: None,
        active: 0,
        last: None,
        stats: PolicyStats::default(),
        main_reward: None,
        pending_reward: None,
        episode_rows: Vec::new(),
    };
    let observations = node.subscription::<Observation>("observation", qos::control_stream())?;
    let checkpoints = node.subscription::<PolicyCheckpoint>("policy_checkpoint", qos::policy_checkpoint())?;
    let commands = node.publisher::<Command>("command", qos::control_stream())?;
    let intentions = node.publisher::<Intention>("intention", qos::intention())?;
    log::info!(
        "{} acting for {} ({} mode, scheduler {}, tasks {}); observation on {}",
        node.identity().fully_qualified_name(),
        main.name(),
        if state.eval { "eval" } else { "train" },
        kind.name(),
        state.tasks.iter().map(|t| t.name()).collect::<Vec<_>>().join(", "),
        node.resolve("observation")?
    );
    let mut obs_stream = Box::pin(observations.async_stream());
    let mut ckpt_stream = Box::pin(checkpoints.async_stream());
    let shutdown = lfgp_runtime::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            item = ckpt_stream.next() => {
                let Some(item) = item else { break };
                match item {
                    Ok((msg, _)) => state.receive_checkpoint(&msg),
                    Err(e) => { state.stats.checkpoints_rejected += 1; log::warn!("rejected a policy checkpoint that does not decode: {e:?}; keeping the current weights"); }
                }
            }
            item = obs_stream.next() => {
                let Some(item) = item else { break };
                let obs = match item {
                    Ok((obs, _)) => obs,
                    Err(e) => { log::warn!("dropped an observation that does not decode: {e:?}"); continue; }
                };
                let started = Instant::now();
                let answer = state.answer(&obs, node)?;
                state.stats.compute += started.elapsed();
                let Some((intention, cmd)) = answer else { continue };
                if let Some(intention) = intention {
                    intentions.async_publish(intention).await.map_err(|e| anyhow!("cannot publish an intention: {e:?}"))?;
                }
                commands.async_publish(cmd).await.map_err(|e| anyhow!("cannot publish a command: {e:?}"))?;
                if max_commands.is_some_and(|n| state.stats.commands >= n) { break; }
            }
        }
    }
    log::info!("policy stopping: {:?}", state.stats);
    Ok(state.stats)
}

impl PolicyNode {
    fn receive_checkpoint(&mut self, msg: &PolicyCheckpoint) {
        let expected: Vec<&str> = self.tasks.iter().map(|t| t.name()).collect();
        // A single-task learner (DAC) announces only the main task.
        let main_only = msg.tasks.len() == 1 && msg.tasks[0] == self.main.name();
        let checked = if msg.format != "safetensors" {
            Err(anyhow!("format {:?} is not \"safetensors\"", msg.format))
        } else if !msg.tasks.is_empty() && !main_only && msg.tasks.iter().map(String::as_str).ne(expected.iter().copied()) {
            Err(anyhow!("its tasks {:?} are not this node's {:?}", msg.tasks, expected))
        } else {
            PolicyActor::from_safetensors_for_list(&msg.data, self.tasks.len()).and_then(|actor| {
                check_single_task_scheduler(&actor, self.tasks.len(), self.scheduler.kind())?;
                if main_only && actor.tasks() != 1 {
                    bail!("it announces only the main task {} but holds {} policy heads", self.main, actor.tasks());
                }
                Ok(actor)
            })
        };
        match checked {
            Ok(actor) => {
                if self.scheduler.kind() == SchedulerKind::Learned {
                    let main = self.tasks.iter().position(|&t| t == self.main).unwrap_or(0);
                    match MainTaskReward::from_safetensors(&msg.data, main) {
                        Ok(Some(r)) => self.pending_reward = Some(r),
                        Ok(None) => {}
                        Err(e) => log::warn!(
                            "policy checkpoint version {}: its discriminator is unusable ({e:#}); the learned scheduler keeps the previous one",
                            msg.version
                        ),
                    }
                }
                let at =
                    self.current.as_ref().map(|(_, e)| format!("during episode {e}")).unwrap_or_else(|| "before the first episode".into());
                log::info!(
                    "received policy checkpoint version {} ({} env steps) {at}; it takes over at the next episode start",
                    msg.version,
                    msg.env_steps
                );
                self.pending = Some((msg.version, actor));
            }
            Err(e) => {
                self.stats.checkpoints_rejected += 1;
                log::warn!("rejected policy checkpoint version {}: {e:#}; keeping the current weights", msg.version);
            }
        }
    }

    /// Takes up `mode` and `exploration_steps` set through the parameter services.
    fn follow_param_changes(&mut self, node: &RosNode) {
        let p = node.params();
        if p.changes() == self.params_seen {
            return;
        }
        self.params_seen = p.changes();
        let (eval, exploration_steps) = (p.string("mode") == "eval", p.int("exploration_steps") as u64);
        if (eval, exploration_steps) != (self.eval, self.exploration_steps) {
            log::info!(
                "now in {} mode, exploring for the first {exploration_steps} commands ({} answered so far)",
                if eval { "eval" } else { "train" },
                self.stats.commands
            );
            (self.eval, self.exploration_steps) = (eval, exploration_steps);
        }
    }

    /// The intention to announce (at a decision) and the command for `obs`, or `None` for an
    /// observation that needs no answer.
    fn answer(&mut self, obs: &Observation, node: &RosNode) -> Result<Option<(Option<Intention>, Command)>> {
        self.follow_param_changes(node);
        if let Some(last) = &self.last
            && last.id == obs.id
        {
            // A re-publication: our command may not have reached the simulator yet.
            self.stats.resent += 1;
            return Ok(Some((None, last.clone())));
        }
        if obs.truncated {
            return Ok(None); // the episode's last observation: nothing steps from it
        }
        let key = (obs.id.env.clone(), obs.id.episode);
        let new_episode = self.current.as_ref() != Some(&key);
        if new_episode {
            if self.current.is_some() {
                // The learned scheduler's Q-table learns from the main task's rewards of the
                // episode, computed with the learner's latest discriminator; the others ignore them.
                let rewards: Vec<f32> = match (&self.main_reward, self.scheduler.kind()) {
                    (Some(r), SchedulerKind::Learned) => self.episode_rows.iter().map(|(s, a)| r.reward(s, a)).collect(),
                    _ => Vec::new(),
                };
                if self.scheduler.kind() == SchedulerKind::Learned && rewards.is_empty() {
                    log::debug!("no discriminator from the learner yet: the learned scheduler's Q-table waits");
                } else if let Err(e) = self.scheduler.end_episode(&rewards) {
                    log::warn!("scheduler episode end: {e}");
                }
            }
            self.episode_rows.clear();
            if let Some(r) = self.pending_reward.take() {
                self.main_reward = Some(r);
            }
            self.scheduler.begin_episode();
            self.current = Some(key);
            if let Some((version, actor)) = self.pending.take() {
                self.actor = actor;
                self.stats.checkpoints_applied += 1;
                log::info!("applied policy checkpoint version {version} at episode {} step {}", obs.id.episode, obs.id.step);
            }
        }
        let mut intention = None;
        if new_episode || is_decision_step(obs.id.step as usize) {
            match self.scheduler.choose(&mut self.rng) {
                Ok(decision) => {
                    self.active = decision.index;
                    self.stats.intentions += 1;
                    intention = Some(self.intention_msg(&obs.id, &decision.probabilities, node));
                }
                Err(e) => log::warn!("no scheduler decision at {:?} ({e}); {} keeps acting", obs.id, self.tasks[self.active].name()),
            }
        }
        let explore = !self.eval && self.stats.commands < self.exploration_steps;
        let action = if explore {
            std::array::from_fn(|_| self.noise.rng().random_range(-1.0f32..=1.0))
        } else if self.eval {
            self.actor.mean_action(&obs.state, self.actor.head_for(self.active))?
        } else {
            self.actor.sample_action(&obs.state, self.actor.head_for(self.active), &mut self.noise)?
        };
        let now = Instant::now();
        if self.scheduler.kind() == SchedulerKind::Learned {
            self.episode_rows.push((obs.state, action));
        }
        self.stats.commands += 1;
        self.stats.first_command.get_or_insert(now);
        self.stats.last_command = Some(now);
        let cmd = Command {
            header: Header { stamp: node.clock().now(), frame_id: obs.header.frame_id.clone() },
            id: obs.id.clone(),
            action,
            task: self.tasks[self.active].name().to_string(),
            source: self.source.clone(),
        };
        self.last = Some(cmd.clone());
        Ok(Some((intention, cmd)))
    }

    fn intention_msg(&self, id: &StepId, probabilities: &[f64], node: &RosNode) -> Intention {
        Intention {
            header: Header { stamp: node.clock().now(), frame_id: String::new() },
            id: id.clone(),
            task: self.tasks[self.active].name().to_string(),
            tasks: self.tasks.iter().map(|t| t.name().to_string()).collect(),
            index: self.active as u8,
            scheduler: self.scheduler.kind().name().to_string(),
            probabilities: probabilities.iter().map(|&p| p as f32).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Tensor};
    use lfgp_policy::ActorCritic as _;
    use std::collections::HashMap;

    /// A single-task DAC policy network's tensors (as the learner saves them).
    fn dac_policy_tensors(hidden: usize, seed: u64) -> HashMap<String, Tensor> {
        let config = lfgp_policy::DacNetsConfig { hidden, ..lfgp_policy::DacNetsConfig::default() };
        let nets = lfgp_policy::DacNets::new(config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed), DType::F32, &Device::Cpu).unwrap();
        nets.policy_vars().into_iter().map(|(n, v)| (n, v.as_tensor().clone())).collect()
    }

    fn node_with(kind: SchedulerKind) -> PolicyNode {
        let scheduler = AnyScheduler::new(kind, Task::Stack).unwrap();
        let tasks = scheduler.tasks().to_vec();
        PolicyNode {
            actor: PolicyActor::random(tasks.len(), 8, 0).unwrap(),
            pending: None,
            scheduler,
            main: Task::Stack,
            tasks,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(0),
            noise: Noise::from_seed(0),
            eval: true,
            exploration_steps: 0,
            params_seen: 0,
            source: "policy".into(),
            current: None,
            active: 2,
            last: None,
            stats: PolicyStats::default(),
            main_reward: None,
            pending_reward: None,
            episode_rows: Vec::new(),
        }
    }

    #[test]
    fn single_task_checkpoints_are_served_only_by_the_fixed_scheduler() {
        let tensors = dac_policy_tensors(16, 4);
        let dac = PolicyActor::from_tensors(&tensors, 1).unwrap().to_safetensors().unwrap();
        let msg = |tasks: &[&str], data: &[u8]| PolicyCheckpoint {
            version: 1,
            tasks: tasks.iter().map(|t| t.to_string()).collect(),
            format: "safetensors".into(),
            data: data.to_vec(),
            ..Default::default()
        };
        let mut fixed = node_with(SchedulerKind::Fixed);
        fixed.receive_checkpoint(&msg(&["stack"], &dac));
        let (_, actor) = fixed.pending.take().expect("a DAC checkpoint for the main task is taken");
        assert_eq!((actor.tasks(), actor.head_for(2)), (1, 0));
        fixed.receive_checkpoint(&msg(&[], &dac));
        assert!(fixed.pending.take().is_some());
        fixed.receive_checkpoint(&msg(&["lift"], &dac));
        assert!(fixed.pending.is_none() && fixed.stats.checkpoints_rejected == 1);
        let multitask = PolicyActor::random(6, 8, 1).unwrap().to_safetensors().unwrap();
        fixed.receive_checkpoint(&msg(&["stack"], &multitask));
        assert!(fixed.pending.is_none() && fixed.stats.checkpoints_rejected == 2);
        let mut wrs = node_with(SchedulerKind::WeightedRandomHandcrafted);
        wrs.receive_checkpoint(&msg(&["stack"], &dac));
        assert!(wrs.pending.is_none() && wrs.stats.checkpoints_rejected == 1);
        assert!(check_single_task_scheduler(&actor, 6, SchedulerKind::Recycle).unwrap_err().to_string().contains("scheduler fixed"));
        let names: Vec<String> = wrs.tasks.iter().map(|t| t.name().to_string()).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        wrs.receive_checkpoint(&msg(&names, &multitask));
        assert_eq!(wrs.pending.take().map(|(_, a)| a.tasks()), Some(6));
    }
}
