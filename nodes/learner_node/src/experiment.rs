//! A whole run in one process: the environment, the scheduler, the acting policy, the learner
//! and the evaluation stepped together in one loop, as the reference code did (one update per
//! env step after the warm-up, exactly). `lfgp launch` uses it in its in-process mode; the
//! distributed mode runs the same learner core behind [`crate::node`].
//!
//! Online methods (LfGP, DAC) act with the latest actor, swapped in at every episode start like
//! a policy node does; BC methods train from the expert data alone. Evaluation runs on its own
//! seeded environments (see [`lfgp_learner::evaluation`]) every `eval_every_steps` and at the
//! end; results go to the caller's [`EvalSink`] (CSV, curves, reports).

use crate::settings::RunSettings;
use anyhow::{Context as _, Result, anyhow};
use candle_core::{DType, Device};
use lfgp_learner::bc::{BcLearner, EarlyStopping};
use lfgp_learner::replay::ExpertBuffers;
use lfgp_learner::trainer::{Method, OnlineTrainer, actor_safetensors_from};
use lfgp_learner::transitions::Transition;
use lfgp_policy::PolicyActor;
use lfgp_policy::schedulers::{AnyScheduler, Scheduler, SchedulerKind, is_decision_step};
use lfgp_policy::{ActorCritic, ActorCriticConfig, DacNets, DacNetsConfig, MultitaskActorCritic, Noise};
use lfgp_runtime::progress::Progress;
use lfgp_sim::tasks::task_list;
use lfgp_sim::{EnvConfig, OBS_DIM, PlayEnv, ResetVariant, Task};
use rand::{Rng as _, SeedableRng as _};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// One evaluation's results, in the run's task order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EvalPoint {
    /// Env steps of the run when the actor was taken.
    pub env_steps: u64,
    /// Updates of the run when the actor was taken.
    pub updates: u64,
    /// Task names.
    pub tasks: Vec<String>,
    /// Success rate per task.
    pub success_rate: Vec<f32>,
    /// Mean hand-crafted return per task.
    pub mean_return: Vec<f32>,
    /// Episodes per task.
    pub episodes_per_task: u32,
}

impl EvalPoint {
    /// Success rate of task `name` (None when it was not evaluated).
    pub fn success_of(&self, name: &str) -> Option<f32> {
        self.tasks.iter().position(|t| t == name).map(|i| self.success_rate[i])
    }

    /// "last eval at 5000: reach 0.40" for progress lines.
    pub fn summary(&self, main: &str) -> String {
        match self.success_of(main) {
            Some(rate) => format!("last eval at {}: {main} {rate:.2}", self.env_steps),
            None => format!("last eval at {}", self.env_steps),
        }
    }
}

/// Receives each evaluation point: the actor's weights (safetensors) and where the run is.
pub trait EvalSink {
    /// Evaluates (and records) `actor` after `env_steps` env steps and `updates` updates.
    fn evaluate(&mut self, actor: &[u8], env_steps: u64, updates: u64) -> Result<EvalPoint>;
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    /// Env steps taken (BC: 0).
    pub env_steps: u64,
    /// Updates run.
    pub updates: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Evaluations made.
    pub evaluations: u64,
    /// Wall time (s).
    pub seconds: f64,
    /// Env steps taken while updates ran (after the warm-up), and their wall time (s) without
    /// evaluations and checkpoints: the training loop's own rate (online methods only).
    pub steps_with_updates: u64,
    /// See `steps_with_updates`.
    pub seconds_with_updates: f64,
    /// Whether the run stopped early on request.
    pub stopped: bool,
}

impl RunSummary {
    /// Env steps per second while updates ran, if any did.
    pub fn steps_per_s_with_updates(&self) -> Option<f64> {
        (self.steps_with_updates > 0 && self.seconds_with_updates > 0.0).then(|| self.steps_with_updates as f64 / self.seconds_with_updates)
    }
}

/// The device named by the settings.
pub fn device(s: &RunSettings) -> Result<Device> {
    let ordinal = match s.device.as_str() {
        "cpu" => None,
        "cuda" => Some(0),
        other => Some(
            other
                .strip_prefix("cuda:")
                .and_then(|n| n.parse().ok())
                .ok_or_else(|| anyhow!("device must be cpu, cuda or cuda:N, not {other:?}"))?,
        ),
    };
    lfgp_policy::select_device(ordinal).map_err(|e| anyhow!("device {:?}: {e}", s.device))
}

/// What the in-process acting loop shows an observer at every step, right after the action was
/// chosen: the trainer, the actor that chose it, and its input.
pub struct ActingStep<'a> {
    /// The trainer as it stands when the action is chosen.
    pub trainer: &'a OnlineTrainer,
    /// The actor that chose the action.
    pub actor: &'a PolicyActor,
    /// The observation it acted on.
    pub obs: &'a [f32; OBS_DIM],
    /// The head that acted.
    pub head: usize,
    /// Whether the action was a uniform exploration draw instead of the actor's.
    pub explored: bool,
}

/// Runs an online method (LfGP or DAC) in process. Resumes from `<out_dir>/checkpoint` when
/// one is there. `stop` ends the run at the next episode boundary (with a checkpoint).
///
/// The actor acts with the learner's current weights: it is rebuilt from them after every
/// update. Each step's simulation overlaps the updates the earlier transitions owe, so a step's
/// own update runs while the next step is simulated: the action of step t comes from the
/// weights after the updates owed by steps before t − 1 (one update behind a strictly
/// sequential loop, the same for every run of a seed).
pub fn run_online(s: &RunSettings, experts: ExpertBuffers, sink: &mut dyn EvalSink, stop: &Arc<AtomicBool>) -> Result<RunSummary> {
    run_online_observed(s, experts, sink, stop, &mut |_| Ok(()))
}

/// [`run_online`] with `observe` called at every step (tests check the acting weights with it).
pub fn run_online_observed(
    s: &RunSettings,
    experts: ExpertBuffers,
    sink: &mut dyn EvalSink,
    stop: &Arc<AtomicBool>,
    observe: &mut dyn FnMut(&ActingStep) -> Result<()>,
) -> Result<RunSummary> {
    let started = Instant::now();
    let device = device(s)?;
    let mut trainer = OnlineTrainer::new(s.method, s.online, experts, &device)?;
    trainer.set_update_threads(s.threads);
    let mut scheduler = match s.method {
        Method::Lfgp => AnyScheduler::new(s.scheduler, s.main)?,
        _ => AnyScheduler::new(SchedulerKind::Fixed, s.main)?,
    };
    let mut last_eval = 0u64;
    if OnlineTrainer::find_checkpoint(&s.out_dir).is_some() {
        let state = trainer.restore(&s.out_dir)?.clone();
        last_eval = state.extra.get("last_eval").and_then(|v| v.as_u64()).unwrap_or(0);
        if let Some(json) = state.extra.get("scheduler").and_then(|v| v.as_str()) {
            scheduler = AnyScheduler::from_json(json).context("the checkpoint's scheduler state does not parse")?;
        }
        log::info!(
            "resumed from {} at {} env steps, {} updates",
            s.out_dir.join("checkpoint").display(),
            state.env_steps,
            trainer.updates()
        );
    }
    // The acting head index of each scheduler task within the learned tasks.
    let learned = &s.tasks;
    let head_of = |t: Task| -> usize { learned.iter().position(|&x| x == t).unwrap_or(0) };
    let env_tasks = task_list(s.main);
    let mut env = PlayEnv::new(EnvConfig { tasks: env_tasks, episode_steps: s.episode_steps, ..EnvConfig::default() }, s.seed)?;
    let mut episode = trainer.state().episodes;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s.seed ^ 0x5eed_5c4e_d01e ^ episode);
    let mut noise = Noise::from_seed(s.seed.wrapping_add(1).wrapping_add(episode.wrapping_mul(0x9E37_79B9)));
    let mut progress = Progress::new(&format!("{} on {}", s.method.name(), s.main.name()), "env steps", s.total_env_steps);
    progress.resume_at(trainer.state().env_steps);
    let mut last_eval_line = String::new();
    let mut updates_at_checkpoint = trainer.updates();
    let mut stopped = false;
    let mut episode_obs = Vec::new();
    let mut episode_actions = Vec::new();
    let mut evaluations = 0;
    let (mut steps_with_updates, mut seconds_with_updates) = (0u64, 0.0f64);
    log::info!(
        "{} on {} ({} tasks: {}), {} env steps, warm-up {}, exploration {}, UTD {}",
        s.method.name(),
        s.main.name(),
        learned.len(),
        s.task_names().join(", "),
        s.total_env_steps,
        s.online.buffer_warmup,
        s.exploration_steps,
        s.online.updates_per_step
    );
    let mut actor = trainer.actor()?;
    let mut actor_updates = trainer.updates();
    while trainer.state().env_steps < s.total_env_steps {
        if stop.load(Ordering::Relaxed) {
            stopped = true;
            break;
        }
        let mut obs = env.reset(s.seed.wrapping_mul(1_000_003).wrapping_add(episode), ResetVariant::of_main_task(s.main));
        scheduler.begin_episode();
        episode_obs.clear();
        episode_actions.clear();
        let mut head = head_of(s.main);
        for step in 0..s.episode_steps {
            if is_decision_step(step as usize) {
                let decision = scheduler.choose(&mut rng)?;
                head = head_of(scheduler.tasks()[decision.index]);
            }
            let step_started = Instant::now();
            if trainer.updates() != actor_updates {
                actor = trainer.actor()?;
                actor_updates = trainer.updates();
            }
            let explore = trainer.state().env_steps < s.exploration_steps;
            let action: [f32; 4] = if explore {
                std::array::from_fn(|_| rng.random_range(-1.0f32..=1.0))
            } else {
                actor.sample_action(&obs, head, &mut noise)?
            };
            observe(&ActingStep { trainer: &trainer, actor: &actor, obs: &obs, head, explored: explore })?;
            // The simulator steps on its own thread while the owed updates run on this one.
            let result = if trainer.owed_updates() > 0 {
                let (stepped, updated) = std::thread::scope(|scope| {
                    let stepping = scope.spawn(|| env.step(action));
                    let updated = trainer.update_owed();
                    (stepping.join(), updated)
                });
                updated?;
                stepped.map_err(|_| anyhow!("the simulator thread panicked"))??
            } else {
                env.step(action)?
            };
            let last = step + 1 == s.episode_steps || result.truncated;
            let t = Transition {
                env: "in_process".into(),
                episode,
                step,
                obs,
                action: action.map(|a| a.clamp(-1.0, 1.0)),
                next_obs: result.observation,
                task: learned[head].name().into(),
                last,
            };
            episode_obs.extend_from_slice(&obs);
            episode_actions.extend_from_slice(&t.action);
            trainer.add(&t)?;
            if actor_updates > 0 {
                steps_with_updates += 1;
                seconds_with_updates += step_started.elapsed().as_secs_f64();
            }
            obs = result.observation;
            let steps = trainer.state().env_steps;
            if s.eval_due(steps, last_eval) {
                let point = sink.evaluate(&trainer.actor_safetensors()?, steps, trainer.updates())?;
                last_eval_line = format!(", {}", point.summary(s.main.name()));
                last_eval = steps;
                evaluations += 1;
            }
            progress.set(steps, || {
                let m = trainer.last_metrics();
                format!(
                    "updates {}, episode {episode}{}{last_eval_line}",
                    trainer.updates(),
                    m.map(|m| {
                        format!(
                            ", critic loss {:.3}, disc bce {:.3}, reward {:.2}, grad norm critic {:.1} policy {:.1}",
                            m.sac.critic_loss, m.disc_bce, m.reward_mean, m.sac.critic_grad_norm, m.sac.policy_grad_norm
                        )
                    })
                    .unwrap_or_default()
                )
            });
            if last || steps >= s.total_env_steps {
                break;
            }
        }
        let rewards = if scheduler.kind() == SchedulerKind::Learned {
            trainer.main_task_rewards(&episode_obs, &episode_actions)?
        } else {
            Vec::new()
        };
        scheduler.end_episode(&rewards)?;
        episode += 1;
        let due = s.checkpoint_every_updates > 0 && trainer.updates() >= updates_at_checkpoint + s.checkpoint_every_updates;
        if due {
            save(&mut trainer, s, &scheduler, last_eval)?;
            updates_at_checkpoint = trainer.updates();
        }
    }
    if !stopped {
        // The last step's own updates (a stopped run keeps them owed in its checkpoint).
        trainer.update_owed()?;
    }
    save(&mut trainer, s, &scheduler, last_eval)?;
    std::fs::write(s.out_dir.join("actor.safetensors"), trainer.actor_safetensors()?)
        .with_context(|| format!("cannot write the actor into {}", s.out_dir.display()))?;
    Ok(RunSummary {
        env_steps: trainer.state().env_steps,
        updates: trainer.updates(),
        episodes: trainer.state().episodes,
        evaluations,
        seconds: started.elapsed().as_secs_f64(),
        steps_with_updates,
        seconds_with_updates,
        stopped,
    })
}

fn save(trainer: &mut OnlineTrainer, s: &RunSettings, scheduler: &AnyScheduler, last_eval: u64) -> Result<()> {
    trainer.set_extra(serde_json::json!({ "last_eval": last_eval, "scheduler": scheduler.to_json(), "main_task": s.main.name(), "tasks": s.task_names() }));
    trainer.save(&s.out_dir).with_context(|| format!("cannot checkpoint the run into {}", s.out_dir.display()))
}

/// The acting tensors of a BC network as actor safetensors.
fn bc_actor<N: ActorCritic>(net: &N) -> Result<Vec<u8>> {
    let tensors = net.named_tensors()?.into_iter().map(|(n, t)| (format!("net/{n}"), t)).collect();
    Ok(actor_safetensors_from(tensors)?)
}

/// Trains `bc` for its configured updates, handing the actor to `sink` at every evaluation
/// point (BC has no env steps: its curves are drawn against updates, the LfGP cadence), with a
/// progress bar of updates.
fn train_bc<N: ActorCritic>(
    bc: &mut BcLearner<N>,
    s: &RunSettings,
    experts: &ExpertBuffers,
    rng: &mut rand_chacha::ChaCha8Rng,
    sink: &mut dyn EvalSink,
    evaluations: &mut u64,
) -> Result<()> {
    let as_learner_error = |e: anyhow::Error| lfgp_learner::LearnerError::Config(format!("{e:#}"));
    let mut progress = Progress::new(&format!("{} on {}", s.method.name(), s.main.name()), "updates", s.bc.total_updates);
    let last_eval = std::cell::RefCell::new(String::new());
    let main = s.main.name();
    bc.train(
        experts,
        rng,
        |u, loss| progress.set(u, || format!("loss {loss:.4}{}", last_eval.borrow())),
        |u, net| {
            *evaluations += 1;
            let actor = bc_actor(net).map_err(as_learner_error)?;
            let point = sink.evaluate(&actor, u, u).map_err(as_learner_error)?;
            *last_eval.borrow_mut() = format!(", {}", point.summary(main));
            Ok(())
        },
    )?;
    progress.finish();
    Ok(())
}

/// Runs a BC method (multitask BC, BC, BC with early stopping) from the expert data alone:
/// `total_env_steps` updates, evaluated every `eval_every_steps` updates (the LfGP cadence)
/// and at the end (early stopping: once, with the best weights).
pub fn run_bc(s: &RunSettings, experts: ExpertBuffers, sink: &mut dyn EvalSink) -> Result<RunSummary> {
    let started = Instant::now();
    let device = device(s)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s.seed);
    std::fs::create_dir_all(&s.out_dir).with_context(|| format!("cannot create {}", s.out_dir.display()))?;
    let mut evaluations = 0;
    let updates;
    let actor;
    match s.method {
        Method::MultitaskBc => {
            let sizes = &s.online.sizes;
            let cfg = ActorCriticConfig {
                hidden: sizes.hidden,
                tasks: s.tasks.len(),
                shared_trunk: sizes.shared_trunk,
                ..ActorCriticConfig::default()
            };
            let net = MultitaskActorCritic::new(cfg, &mut rng, DType::F32, &device)?;
            let mut bc = BcLearner::new(net, s.bc)?;
            train_bc(&mut bc, s, &experts, &mut rng, sink, &mut evaluations)?;
            updates = bc.updates();
            actor = bc_actor(bc.net())?;
        }
        Method::Bc | Method::BcEarlyStop => {
            let cfg = DacNetsConfig { hidden: s.online.sizes.hidden, ..DacNetsConfig::default() };
            let net = DacNets::new(cfg, &mut rng, DType::F32, &device)?;
            let mut bc = BcLearner::new(net, s.bc)?;
            if s.method == Method::BcEarlyStop {
                let params = EarlyStopping { patience: s.bc_patience, ..EarlyStopping::default() };
                // The bar's end is where patience runs out if nothing improves: it moves on with
                // every new best epoch.
                let horizon = |best_epoch: usize| (best_epoch + params.patience + 1).min(params.max_epochs) as u64;
                let mut progress = Progress::new(&format!("{} on {}", s.method.name(), s.main.name()), "epochs", horizon(0));
                let mut best = (f64::INFINITY, 0);
                let report = bc.train_early_stopping(&experts, params, &mut rng, |epoch, loss| {
                    if loss < best.0 {
                        best = (loss, epoch);
                        progress.set_total(horizon(epoch));
                    }
                    progress.set(epoch as u64 + 1, || format!("validation loss {loss:.5}, best {:.5} at epoch {}", best.0, best.1));
                })?;
                progress.finish();
                log::info!(
                    "BC stopped after {} epochs (best epoch {}, validation loss {:.5})",
                    report.validation_losses.len(),
                    report.best_epoch,
                    report.best_validation_loss
                );
                sink.evaluate(&bc_actor(bc.net())?, bc.updates(), bc.updates())?;
                evaluations += 1;
            } else {
                train_bc(&mut bc, s, &experts, &mut rng, sink, &mut evaluations)?;
            }
            updates = bc.updates();
            actor = bc_actor(bc.net())?;
        }
        other => return Err(anyhow!("{} is not a BC method", other.name())),
    }
    std::fs::write(s.out_dir.join("actor.safetensors"), actor)
        .with_context(|| format!("cannot write the actor into {}", s.out_dir.display()))?;
    Ok(RunSummary { updates, evaluations, seconds: started.elapsed().as_secs_f64(), ..RunSummary::default() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfgp_learner::replay::{ExpertBuffer, ReplayBuffer};
    use lfgp_runtime::{NodeIdentity, Params, RosArgs};

    /// The quick start's settings, shrunk to a run of a few hundred steps with tiny networks, with
    /// `more` learner parameters set.
    fn settings_with(method: &str, more: &[(&str, &str)], out: &std::path::Path) -> RunSettings {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params/quickstart.yaml");
        let mut argv = vec!["--ros-args".to_string(), "--params-file".into(), file.display().to_string()];
        for (name, value) in [
            ("method", method),
            ("hidden", "8"),
            ("disc_hidden", "8"),
            ("batch_size", "8"),
            ("buffer_warmup", "30"),
            ("exploration_steps", "30"),
            ("total_env_steps", "140"),
            ("eval_every_steps", "0"),
            ("checkpoint_every_updates", "0"),
            ("threads", "2"),
        ]
        .iter()
        .chain(more)
        {
            argv.extend(["-p".to_string(), format!("learner:{name}:={value}")]);
        }
        let args = RosArgs::split(argv).unwrap().1;
        let identity = NodeIdentity::resolve("/lfgp", "learner", &args).unwrap();
        let mut s = RunSettings::from_params(&Params::resolve(crate::param_specs(), &args, &identity).unwrap()).unwrap();
        s.out_dir = out.to_path_buf();
        s
    }

    fn experts(tasks: usize) -> ExpertBuffers {
        let state = |k: usize| std::array::from_fn::<f32, OBS_DIM, _>(|i| ((k * 7 + i) % 13) as f32 * 0.1 - 0.6);
        let buffers = (0..tasks)
            .map(|t| {
                let mut b = ReplayBuffer::new(100).unwrap();
                for k in 0..30 {
                    b.push(&state(k + t), &[0.1, -0.2, 0.3, 1.0], &state(k + t + 1)).unwrap();
                    if k % 10 == 9 {
                        b.end_episode(0);
                    }
                }
                ExpertBuffer::new(b)
            })
            .collect();
        ExpertBuffers::new(buffers).unwrap()
    }

    struct NoEval;
    impl EvalSink for NoEval {
        fn evaluate(&mut self, _: &[u8], env_steps: u64, updates: u64) -> Result<EvalPoint> {
            Ok(EvalPoint { env_steps, updates, ..EvalPoint::default() })
        }
    }

    /// At every step the actor acts with the learner's current weights: its action equals the
    /// action of the actor the learner publishes at that moment, bit for bit, while the weights
    /// keep changing from step to step.
    #[test]
    fn the_in_process_actor_acts_with_the_current_weights() {
        // The quick start has no shared trunk; the paper's files have one.
        for (method, trunk) in [("lfgp", "false"), ("lfgp", "true"), ("dac", "false")] {
            let scratch = lfgp_test_support::scratch("live-actor");
            let s = settings_with(method, &[("shared_trunk", trunk)], scratch.path());
            assert_eq!(s.online.sizes.shared_trunk, trunk == "true");
            let experts = experts(if method == "lfgp" { s.tasks.len() } else { 1 });
            let (mut checked, mut last_action, mut changed) = (0, None, 0);
            let mut observe = |step: &ActingStep| -> Result<()> {
                if step.explored || step.trainer.updates() == 0 {
                    return Ok(());
                }
                let published = PolicyActor::from_safetensors(&step.trainer.actor_safetensors()?, step.actor.tasks())?;
                let acting = step.actor.mean_action(step.obs, step.head)?;
                assert_eq!(
                    acting,
                    published.mean_action(step.obs, step.head)?,
                    "{method} (trunk {trunk}): stale weights at {} updates",
                    step.trainer.updates()
                );
                // The same fixed input shows whether the weights moved since the last step.
                let probe = published.mean_action(&[0.3; OBS_DIM], step.head)?;
                changed += usize::from(last_action.is_some_and(|a| a != probe));
                last_action = Some(probe);
                checked += 1;
                Ok(())
            };
            let summary = run_online_observed(&s, experts, &mut NoEval, &Arc::new(AtomicBool::new(false)), &mut observe).unwrap();
            assert!(checked > 100, "{method}: {checked} steps checked");
            assert!(changed > 100, "{method}: the weights changed at only {changed} steps");
            // Every transition after the warm-up got its update, the last one's included.
            assert_eq!((summary.env_steps, summary.updates), (140, 110), "{method}");
        }
    }

    /// `auxiliary_tasks: false`: LfGP's learner runs on the main task alone, one head acting at
    /// every step, and its evaluation judges that head on the main task only.
    #[test]
    fn lfgp_without_auxiliary_tasks_trains_and_evaluates_one_head() {
        let scratch = lfgp_test_support::scratch("lfgp-alone");
        let more = [("auxiliary_tasks", "false"), ("scheduler", "fixed"), ("eval_episodes", "2"), ("eval_episode_steps", "12")];
        let s = settings_with("lfgp", &more, scratch.path());
        assert_eq!(s.task_names(), [s.main.name()]);
        let mut acted = 0;
        let mut observe = |step: &ActingStep| -> Result<()> {
            assert_eq!((step.actor.tasks(), step.head), (1, 0));
            acted += 1;
            Ok(())
        };
        let mut recorder = crate::report::Recorder::new(&s).unwrap();
        let summary = run_online_observed(&s, experts(1), &mut recorder, &Arc::new(AtomicBool::new(false)), &mut observe).unwrap();
        assert_eq!((acted, summary.env_steps, summary.updates), (140, 140, 110));
        let last = recorder.last().expect("the run evaluates at its end");
        assert_eq!((last.tasks.clone(), last.episodes_per_task), (vec![s.main.name().to_string()], 2));
    }

    /// `shared_trunk: false`: LfGP acts and publishes with every task's own networks (an actor
    /// of heads alone, weights moving as it learns), and multitask BC trains and writes the same
    /// layout.
    #[test]
    fn without_a_shared_trunk_lfgp_and_multitask_bc_train_networks_of_their_own() {
        let scratch = lfgp_test_support::scratch("no-trunk");
        let s = settings_with("lfgp", &[("shared_trunk", "false")], &scratch.path().join("lfgp"));
        assert!(!s.online.sizes.shared_trunk);
        let (mut checked, mut first, mut moved) = (0, None, false);
        let mut observe = |step: &ActingStep| -> Result<()> {
            assert_eq!((step.actor.layout(), step.actor.tasks()), (lfgp_policy::ActorLayout::HeadsOnly, s.tasks.len()));
            if step.trainer.updates() > 0 {
                let published = PolicyActor::from_safetensors(&step.trainer.actor_safetensors()?, s.tasks.len())?;
                assert_eq!(published.layout(), lfgp_policy::ActorLayout::HeadsOnly);
                let probe = published.mean_action(&[0.3; OBS_DIM], s.main_index)?;
                moved |= first.get_or_insert(probe) != &probe;
                checked += 1;
            }
            Ok(())
        };
        let summary =
            run_online_observed(&s, experts(s.tasks.len()), &mut NoEval, &Arc::new(AtomicBool::new(false)), &mut observe).unwrap();
        assert_eq!((summary.env_steps, summary.updates), (140, 110));
        assert!(checked > 100 && moved, "{checked} steps checked, weights moved: {moved}");

        let bc = settings_with("multitask_bc", &[("shared_trunk", "false"), ("bc_updates", "20")], &scratch.path().join("bc"));
        let summary = run_bc(&bc, experts(bc.tasks.len()), &mut NoEval).unwrap();
        assert_eq!(summary.updates, 20);
        let actor = PolicyActor::load(&bc.out_dir.join("actor.safetensors"), bc.tasks.len()).unwrap();
        assert_eq!((actor.layout(), actor.tasks()), (lfgp_policy::ActorLayout::HeadsOnly, bc.tasks.len()));
    }
}
