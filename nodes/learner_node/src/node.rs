//! The `learner_node` (also `lfgp learn`): learns from the topics of one or many actors.
//!
//! - Subscribes to `observation` and `command` of every actor namespace in `actors` (or its
//!   own namespace) and joins them into transitions per `StepId.env` with
//!   [`TransitionAssembler`]; gaps are counted and logged, never bridged.
//! - A training thread owns the [`OnlineTrainer`]: it stores every transition (an unbounded
//!   channel sits between DDS and it, so a slow update never makes the DDS readers drop
//!   samples), runs the owed updates at `updates_per_step` as fast as it can, publishes the
//!   actor on `policy_checkpoint` every `publish_every_updates` updates (into every actor
//!   namespace), evaluates every `eval_every_steps` env steps on its own seeded environments
//!   and publishes the result on `eval`, and checkpoints the run into `out_dir` every
//!   `checkpoint_every_updates` updates and at shutdown. A restarted learner resumes from that
//!   checkpoint; an actor that stops sending only stops its own transitions.
//! - BC methods learn from the expert bags alone; the node then publishes checkpoints and
//!   evaluations as it trains and exits at the end.
//!
//! The learner stops after `total_env_steps` env steps (with a final evaluation and
//! checkpoint), or at SIGINT/SIGTERM (with a checkpoint).

use crate::experiment::{EvalPoint, EvalSink};
use crate::settings::{RunSettings, param_specs};
use anyhow::{Context as _, Result, anyhow};
use futures::StreamExt as _;
use lfgp_learner::trainer::OnlineTrainer;
use lfgp_learner::transitions::{AssemblerConfig, Transition, TransitionAssembler};
use lfgp_msgs::msg::{Command, EvalReport, Observation, PolicyCheckpoint};
use lfgp_msgs::std_msgs::msg::Header;
use lfgp_runtime::progress::Progress;
use lfgp_runtime::{DdsConfig, NodeSpec, RosArgs, RosNode, qos};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// What the training thread sends to the DDS side.
#[derive(Debug)]
pub enum Outgoing {
    /// New actor weights.
    Checkpoint {
        /// Increasing version.
        version: u64,
        /// Env steps trained on.
        env_steps: u64,
        /// Safetensors bytes.
        data: Vec<u8>,
    },
    /// An evaluation.
    Eval(EvalPoint),
    /// The run is over (total env steps reached, or BC finished).
    Finished,
    /// The training thread failed.
    Failed(String),
}

/// Counts of a learner run, returned at the end (tests read them).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LearnerStats {
    /// Transitions per environment.
    pub transitions: Vec<(String, u64)>,
    /// Gaps summed over environments.
    pub gaps: u64,
    /// Checkpoints published.
    pub checkpoints_published: u64,
    /// Evaluations published.
    pub evaluations_published: u64,
}

/// Runs the node until the run ends or shutdown.
pub fn run(ros_args: RosArgs) -> Result<()> {
    // candle sizes its thread pools from the environment on first use: set them from the
    // `threads` parameter before any thread (DDS, tokio, candle) exists.
    let identity = lfgp_runtime::NodeIdentity::resolve("/lfgp", "learner", &ros_args)?;
    let early = lfgp_runtime::Params::resolve(param_specs(), &ros_args, &identity)?;
    set_update_threads(early.int("threads").max(1) as usize);
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async move {
        let context = DdsConfig::from_env()?.context()?;
        let mut node = RosNode::start(&context, NodeSpec::new("learner", param_specs()), ros_args)?;
        let settings = RunSettings::from_params(node.params())?;
        let sink = crate::report::Recorder::new(&settings)?;
        serve(&mut node, settings, Box::new(sink)).await.map(|_| ())
    })
}

/// Sets candle's CPU thread counts for updates on `threads` threads
/// ([`lfgp_learner::parallel::thread_environment`]) unless the environment already does. Call it
/// before any other thread exists.
pub fn set_update_threads(threads: usize) {
    for (var, value) in lfgp_learner::parallel::thread_environment(threads) {
        if std::env::var_os(var).is_none() {
            // SAFETY: called at start-up, before the process has other threads.
            unsafe { std::env::set_var(var, value) };
        }
    }
}

/// One message from any actor.
enum Incoming {
    Observation(Observation),
    Command(Command),
    Bad(String),
}

/// Serves `node` with `settings`; evaluations go through `sink` (which records them) and out
/// on `eval`.
pub async fn serve(node: &mut RosNode, settings: RunSettings, sink: Box<dyn EvalSink + Send>) -> Result<LearnerStats> {
    let stop = Arc::new(AtomicBool::new(false));
    let bags = crate::experts::expert_bags(&settings, &stop)?;
    let experts = crate::experts::load_expert_buffers(&settings, &bags)?;
    let namespaces: Vec<String> =
        if settings.actors.is_empty() { vec![node.identity().namespace.clone()] } else { settings.actors.clone() };
    let topic = |ns: &str, name: &str| if ns == "/" { format!("/{name}") } else { format!("{}/{name}", ns.trim_end_matches('/')) };
    let mut checkpoint_pubs = Vec::new();
    let mut obs_subs = Vec::new();
    let mut cmd_subs = Vec::new();
    if settings.method.online() {
        for ns in &namespaces {
            obs_subs.push(node.subscription::<Observation>(&topic(ns, "observation"), qos::control_stream())?);
            cmd_subs.push(node.subscription::<Command>(&topic(ns, "command"), qos::control_stream())?);
        }
    }
    let mut streams = Vec::new();
    for sub in &obs_subs {
        streams.push(
            sub.async_stream()
                .map(|r| match r {
                    Ok((m, _)) => Incoming::Observation(m),
                    Err(e) => Incoming::Bad(format!("an observation that does not decode: {e:?}")),
                })
                .boxed(),
        );
    }
    for sub in &cmd_subs {
        streams.push(
            sub.async_stream()
                .map(|r| match r {
                    Ok((m, _)) => Incoming::Command(m),
                    Err(e) => Incoming::Bad(format!("a command that does not decode: {e:?}")),
                })
                .boxed(),
        );
    }
    for ns in &namespaces {
        checkpoint_pubs.push(node.publisher::<PolicyCheckpoint>(&topic(ns, "policy_checkpoint"), qos::policy_checkpoint())?);
    }
    let eval_pub = node.publisher::<EvalReport>("eval", qos::eval_report())?;
    log::info!(
        "{} learning {} on {} from {} ({} expert transitions); results in {}",
        node.identity().fully_qualified_name(),
        settings.method.name(),
        settings.main.name(),
        if settings.method.online() { namespaces.join(", ") } else { "the expert bags".into() },
        experts.transitions(),
        settings.out_dir.display()
    );
    let (to_trainer, from_dds) = std::sync::mpsc::channel::<Transition>();
    let (to_dds, mut from_trainer) = tokio::sync::mpsc::unbounded_channel::<Outgoing>();
    let worker = {
        let settings = settings.clone();
        let stop = stop.clone();
        std::thread::Builder::new().name("trainer".into()).spawn(move || {
            let out = to_dds.clone();
            let result = train(&settings, experts, sink, from_dds, &to_dds, &stop);
            let _ = out.send(match result {
                Ok(()) => Outgoing::Finished,
                Err(e) => Outgoing::Failed(format!("{e:#}")),
            });
        })?
    };
    let mut assembler = TransitionAssembler::new(AssemblerConfig::default());
    let mut incoming = futures::stream::select_all(streams);
    let mut stats = LearnerStats::default();
    let tasks = settings.task_names();
    let shutdown = lfgp_runtime::shutdown_signal();
    tokio::pin!(shutdown);
    let mut report = tokio::time::interval(Duration::from_secs(10));
    let mut last_gaps = 0;
    let mut failure = None;
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = report.tick() => {
                let gaps = assembler.total_gaps();
                if gaps.total() > last_gaps {
                    log::warn!("transitions lost so far: {gaps:?}");
                    last_gaps = gaps.total();
                }
                for (env, c) in assembler.all_counts() {
                    log::debug!("{env}: {c:?}");
                }
            }
            item = incoming.next(), if settings.method.online() => {
                let transitions = match item {
                    Some(Incoming::Observation(o)) => assembler.observe(&o.id.env, o.id.episode, o.id.step, &o.state, o.truncated),
                    Some(Incoming::Command(c)) => assembler.command(&c.id.env, c.id.episode, c.id.step, &c.action, &c.task),
                    Some(Incoming::Bad(why)) => { log::warn!("dropped {why}"); Vec::new() }
                    None => Vec::new(),
                };
                for t in transitions {
                    if to_trainer.send(t).is_err() {
                        break;
                    }
                }
            }
            out = from_trainer.recv() => {
                let Some(out) = out else { break };
                match out {
                    Outgoing::Checkpoint { version, env_steps, data } => {
                        let msg = PolicyCheckpoint { header: Header { stamp: node.clock().now(), frame_id: String::new() }, version, env_steps, tasks: tasks.clone(), format: "safetensors".into(), data };
                        for publisher in &checkpoint_pubs {
                            publisher.async_publish(msg.clone()).await.map_err(|e| anyhow!("cannot publish a policy checkpoint: {e:?}"))?;
                        }
                        stats.checkpoints_published += 1;
                    }
                    Outgoing::Eval(point) => {
                        let msg = EvalReport {
                            header: Header { stamp: node.clock().now(), frame_id: String::new() },
                            env_steps: point.env_steps,
                            updates: point.updates,
                            tasks: point.tasks.clone(),
                            success_rate: point.success_rate.clone(),
                            mean_return: point.mean_return.clone(),
                            episodes_per_task: point.episodes_per_task,
                        };
                        eval_pub.async_publish(msg).await.map_err(|e| anyhow!("cannot publish an evaluation: {e:?}"))?;
                        stats.evaluations_published += 1;
                    }
                    Outgoing::Finished => { log::info!("the run is complete"); break; }
                    Outgoing::Failed(e) => { failure = Some(e); break; }
                }
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    drop(to_trainer);
    // Let the trainer checkpoint; publish what it still sends (a final evaluation).
    while let Some(out) = from_trainer.recv().await {
        if let Outgoing::Failed(e) = out {
            failure = Some(e);
        }
    }
    worker.join().map_err(|_| anyhow!("the training thread panicked"))?;
    stats.transitions = assembler.all_counts().into_iter().map(|(env, c)| (env, c.transitions)).collect();
    stats.gaps = assembler.total_gaps().total();
    log::info!("learner stopping: {stats:?}, gaps {:?}", assembler.total_gaps());
    if let Some(e) = failure {
        return Err(anyhow!("training failed: {e}"));
    }
    // Give reliable readers a moment to take the last messages before the writers go.
    tokio::time::sleep(Duration::from_millis(300)).await;
    Ok(stats)
}

/// The training thread.
fn train(
    s: &RunSettings,
    experts: lfgp_learner::replay::ExpertBuffers,
    mut sink: Box<dyn EvalSink + Send>,
    transitions: std::sync::mpsc::Receiver<Transition>,
    out: &tokio::sync::mpsc::UnboundedSender<Outgoing>,
    stop: &Arc<AtomicBool>,
) -> Result<()> {
    if !s.method.online() {
        struct Publishing<'a> {
            inner: Box<dyn EvalSink + Send>,
            out: &'a tokio::sync::mpsc::UnboundedSender<Outgoing>,
            version: u64,
        }
        impl EvalSink for Publishing<'_> {
            fn evaluate(&mut self, actor: &[u8], env_steps: u64, updates: u64) -> Result<EvalPoint> {
                self.version += 1;
                let _ = self.out.send(Outgoing::Checkpoint { version: self.version, env_steps, data: actor.to_vec() });
                let point = self.inner.evaluate(actor, env_steps, updates)?;
                let _ = self.out.send(Outgoing::Eval(point.clone()));
                Ok(point)
            }
        }
        let mut publishing = Publishing { inner: sink, out, version: 0 };
        crate::experiment::run_bc(s, experts, &mut publishing)?;
        return Ok(());
    }
    let device = crate::experiment::device(s)?;
    let mut trainer = OnlineTrainer::new(s.method, s.online, experts, &device)?;
    trainer.set_update_threads(s.threads);
    let mut last_eval = 0;
    if OnlineTrainer::find_checkpoint(&s.out_dir).is_some() {
        let state = trainer.restore(&s.out_dir)?.clone();
        last_eval = state.extra.get("last_eval").and_then(|v| v.as_u64()).unwrap_or(0);
        log::info!("resumed the run in {} at {} env steps and {} updates", s.out_dir.display(), state.env_steps, trainer.updates());
    }
    let mut version = trainer.updates();
    // A learned scheduler in the policy nodes needs the discriminator for its rewards.
    let with_discriminator =
        s.method == lfgp_learner::trainer::Method::Lfgp && s.scheduler == lfgp_policy::schedulers::SchedulerKind::Learned;
    let publish = |trainer: &OnlineTrainer, version: &mut u64| -> Result<()> {
        *version += 1;
        let data = if with_discriminator { trainer.actor_and_discriminator_safetensors()? } else { trainer.actor_safetensors()? };
        let _ = out.send(Outgoing::Checkpoint { version: *version, env_steps: trainer.state().env_steps, data });
        Ok(())
    };
    // The starting actor, so policy nodes act with the learner's weights from the first episode.
    publish(&trainer, &mut version)?;
    let mut published_at = trainer.updates();
    let mut saved_at = trainer.updates();
    let mut progress = Progress::new(&format!("{} on {}", s.method.name(), s.main.name()), "env steps", s.total_env_steps);
    progress.resume_at(trainer.state().env_steps);
    let mut last_eval_line = String::new();
    let save = |trainer: &mut OnlineTrainer, last_eval: u64| -> Result<()> {
        trainer.set_extra(serde_json::json!({ "last_eval": last_eval, "main_task": s.main.name(), "tasks": s.task_names() }));
        trainer.save(&s.out_dir).with_context(|| format!("cannot checkpoint into {}", s.out_dir.display()))
    };
    let mut finished = false;
    // Evaluation points are exact (the actor evaluated at N env steps has seen N transitions
    // and made every update they owe): intake pauses at each evaluation step until the owed
    // updates are done; meanwhile transitions wait in the channel.
    let mut ignored = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let at_eval_point = |steps: u64, last: u64| s.eval_due(steps, last) || (s.eval_every == 0 && steps >= s.total_env_steps);
        // Take in everything that arrived; wait briefly when there is nothing to do.
        let mut got = 0;
        while !at_eval_point(trainer.state().env_steps, last_eval) {
            let next = match () {
                () if got == 0 && trainer.owed_updates() == 0 => transitions.recv_timeout(Duration::from_millis(100)),
                () => transitions.try_recv().map_err(|e| match e {
                    std::sync::mpsc::TryRecvError::Empty => std::sync::mpsc::RecvTimeoutError::Timeout,
                    std::sync::mpsc::TryRecvError::Disconnected => std::sync::mpsc::RecvTimeoutError::Disconnected,
                }),
            };
            match next {
                Ok(t) => {
                    if trainer.state().env_steps < s.total_env_steps {
                        trainer.add(&t)?;
                    } else {
                        ignored += 1;
                    }
                    got += 1;
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => break,
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    stop.store(true, Ordering::Relaxed);
                    break;
                }
            }
        }
        if trainer.update_once()?.is_some() {
            if trainer.updates() >= published_at + s.publish_every_updates {
                publish(&trainer, &mut version)?;
                published_at = trainer.updates();
            }
            if s.checkpoint_every_updates > 0 && trainer.updates() >= saved_at + s.checkpoint_every_updates {
                save(&mut trainer, last_eval)?;
                saved_at = trainer.updates();
            }
        }
        let steps = trainer.state().env_steps;
        let done = steps >= s.total_env_steps && trainer.owed_updates() == 0;
        if at_eval_point(steps, last_eval) && trainer.owed_updates() == 0 && s.eval_due(steps, last_eval) {
            let point = sink.evaluate(&trainer.actor_safetensors()?, steps, trainer.updates())?;
            last_eval_line = format!(", {}", point.summary(s.main.name()));
            let _ = out.send(Outgoing::Eval(point));
            last_eval = steps;
        }
        progress.set(steps, || {
            format!(
                "updates {} ({} owed), episodes {}{last_eval_line}",
                trainer.updates(),
                trainer.owed_updates(),
                trainer.state().episodes
            )
        });
        if done {
            finished = true;
            break;
        }
    }
    save(&mut trainer, last_eval)?;
    publish(&trainer, &mut version)?;
    std::fs::write(s.out_dir.join("actor.safetensors"), trainer.actor_safetensors()?)
        .with_context(|| format!("cannot write the actor into {}", s.out_dir.display()))?;
    log::info!(
        "{} at {} env steps, {} updates; checkpoint in {}{}",
        if finished { "finished" } else { "stopped" },
        trainer.state().env_steps,
        trainer.updates(),
        s.out_dir.display(),
        if ignored > 0 { format!(" ({ignored} transitions after the last env step were not stored)") } else { String::new() }
    );
    Ok(())
}
