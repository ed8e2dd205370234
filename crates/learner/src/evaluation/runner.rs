//! Running an evaluation: the planned episodes spread over worker threads, each in its own
//! simulator, with the same result for any number of threads.

use super::{EpisodeOutcome, EvalConfig, EvalError, EvalResult, PlannedTask, TaskEval, episode_seed};
use lfgp_policy::PolicyActor;
use lfgp_sim::robot::PandaModel;
use lfgp_sim::{PlayEnv, ResetVariant, Task};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// How far an evaluation has got, passed to the progress callback after every episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalProgress {
    /// Episodes finished so far (in any task).
    pub done: u64,
    /// Episodes in the whole evaluation.
    pub total: u64,
    /// The task of the episode just finished.
    pub task: Task,
    /// Whether it succeeded.
    pub success: bool,
}

/// Runs the evaluation of `actor` under `cfg` (see the module docs), calling `progress` after
/// every episode (from worker threads when `cfg.threads > 1`). The result is the same for any
/// number of threads.
pub fn evaluate(actor: &PolicyActor, cfg: &EvalConfig, progress: &(dyn Fn(EvalProgress) + Sync)) -> Result<EvalResult, EvalError> {
    let plan = cfg.plan(actor.tasks())?;
    let episodes = cfg.episodes_per_task as usize;
    let total = plan.len() * episodes;
    let model = Arc::new(PandaModel::load()?);
    let env_config = cfg.env_config();
    let variant = cfg.reset_variant();
    let next = AtomicUsize::new(0);
    let done = AtomicU64::new(0);
    let failed = AtomicBool::new(false);
    let outcomes: Mutex<Vec<Option<EpisodeOutcome>>> = Mutex::new(vec![None; total]);
    let first_error: Mutex<Option<(usize, EvalError)>> = Mutex::new(None);
    let worker = || {
        let mut env = PlayEnv::with_model(env_config.clone(), Arc::clone(&model), cfg.seed);
        while !failed.load(Ordering::Relaxed) {
            let item = next.fetch_add(1, Ordering::Relaxed);
            if item >= total {
                break;
            }
            let planned = plan[item / episodes];
            let episode = (item % episodes) as u32;
            let seed = episode_seed(cfg.seed, planned.env_index, episode);
            match run_episode(&mut env, actor, planned, variant, cfg.episode_steps, cfg.full_episodes, seed) {
                Ok(outcome) => {
                    let success = outcome.success;
                    outcomes.lock().expect("no worker panics holding the lock")[item] = Some(outcome);
                    let done = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress(EvalProgress { done, total: total as u64, task: planned.task, success });
                }
                Err(message) => {
                    failed.store(true, Ordering::Relaxed);
                    let error = EvalError::Episode { task: planned.task, episode, seed, message };
                    let mut slot = first_error.lock().expect("no worker panics holding the lock");
                    // Keep the earliest failing episode, so the error does not depend on timing.
                    if slot.as_ref().is_none_or(|(at, _)| item < *at) {
                        *slot = Some((item, error));
                    }
                }
            }
        }
    };
    let threads = cfg.threads.min(total).max(1);
    if threads == 1 {
        worker();
    } else {
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(worker);
            }
        });
    }
    if let Some((_, error)) = first_error.into_inner().expect("workers finished") {
        return Err(error);
    }
    let mut outcomes = outcomes.into_inner().expect("workers finished").into_iter();
    let tasks = plan
        .iter()
        .map(|p| {
            let episodes: Vec<EpisodeOutcome> = outcomes.by_ref().take(episodes).map(|o| o.expect("every episode ran")).collect();
            TaskEval::from_episodes(p.task, p.head, episodes)
        })
        .collect();
    Ok(EvalResult {
        main_task: cfg.main_task,
        episodes_per_task: cfg.episodes_per_task,
        episode_steps: cfg.episode_steps,
        seed: cfg.seed,
        tasks,
    })
}

/// One episode: reset with `seed`, act with `planned.head` until the task's success (unless
/// `full`) or `steps`. The return stops counting at the success either way.
fn run_episode(
    env: &mut PlayEnv,
    actor: &PolicyActor,
    planned: PlannedTask,
    variant: ResetVariant,
    steps: u32,
    full: bool,
    seed: u64,
) -> Result<EpisodeOutcome, String> {
    let mut observation = env.reset(seed, variant);
    let mut dense_return = 0.0;
    let mut success_step = None;
    let mut latched = vec![false; env.config().tasks.len()];
    for _ in 0..steps {
        let action = actor.mean_action(&observation, planned.head).map_err(|e| format!("the actor cannot act: {e:#}"))?;
        let result = env.step(action).map_err(|e| e.to_string())?;
        if success_step.is_none() {
            dense_return += f64::from(result.status.reward[planned.env_index]);
        }
        observation = result.observation;
        latched = result.status.success;
        if success_step.is_none() && latched[planned.env_index] {
            success_step = Some(result.step);
            if !full {
                break;
            }
        }
    }
    Ok(EpisodeOutcome { seed, success: success_step.is_some(), steps: success_step.unwrap_or(steps), dense_return, latched })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor};
    use std::collections::HashMap;

    /// A tiny multitask actor (trunk 60→4→4, one head per task) whose every head outputs the
    /// constant mean `action` (all weights zero, the head's last bias carries the action).
    fn constant_actor(heads: usize, action: [f32; 4]) -> PolicyActor {
        let zeros = |shape: (usize, usize)| Tensor::zeros(shape, candle_core::DType::F32, &Device::Cpu).unwrap();
        let vec = |v: Vec<f32>| Tensor::from_vec(v.clone(), v.len(), &Device::Cpu).unwrap();
        let mut t: HashMap<String, Tensor> = HashMap::new();
        t.insert("trunk.0.weight".into(), zeros((4, 60)));
        t.insert("trunk.0.bias".into(), vec(vec![0.0; 4]));
        t.insert("trunk.1.weight".into(), zeros((4, 4)));
        t.insert("trunk.1.bias".into(), vec(vec![0.0; 4]));
        // atanh, so that tanh(mean) is the action.
        let mean: Vec<f32> = action.iter().map(|a| a.clamp(-0.999, 0.999).atanh()).chain([0.0; 4]).collect();
        for i in 0..heads {
            t.insert(format!("policy.{i}.0.weight"), zeros((4, 4)));
            t.insert(format!("policy.{i}.0.bias"), vec(vec![0.0; 4]));
            t.insert(format!("policy.{i}.1.weight"), zeros((8, 4)));
            t.insert(format!("policy.{i}.1.bias"), vec(mean.clone()));
        }
        PolicyActor::from_tensors(&t, heads).unwrap()
    }

    fn small(main_task: Task, tasks: Option<Vec<Task>>, episodes: u32, steps: u32) -> EvalConfig {
        EvalConfig { episodes_per_task: episodes, episode_steps: steps, tasks, seed: 11, ..EvalConfig::new(main_task) }
    }

    fn quiet(_: EvalProgress) {}

    #[test]
    fn same_seed_same_result_for_any_thread_count() {
        let actor = PolicyActor::random(6, 8, 5).unwrap();
        let cfg = small(Task::Stack, Some(vec![Task::Reach, Task::Lift]), 3, 25);
        let one = evaluate(&actor, &cfg, &quiet).unwrap();
        let two = evaluate(&actor, &EvalConfig { threads: 2, ..cfg.clone() }, &quiet).unwrap();
        assert_eq!(one, two);
        let again = evaluate(&actor, &cfg, &quiet).unwrap();
        assert_eq!(one, again);
        assert_eq!(one.total_episodes(), 6);
        assert_eq!(one.tasks.iter().map(|t| (t.task, t.head)).collect::<Vec<_>>(), [(Task::Reach, 4), (Task::Lift, 3)]);
        // Other seed, other initial states: the dense returns differ.
        let other = evaluate(&actor, &EvalConfig { seed: 12, ..cfg }, &quiet).unwrap();
        assert_ne!(one.tasks[0].mean_return, other.tasks[0].mean_return);
        assert!(one.tasks.iter().all(|t| t.mean_return.is_finite() && t.mean_return != 0.0), "{one:?}");
    }

    #[test]
    fn episodes_end_at_the_first_success() {
        // Down and open: the gripper comes to rest near a block, so open_gripper succeeds after
        // its 12 hold steps; a closing actor never does and runs every episode to the limit.
        let opening = constant_actor(6, [0.0, 0.0, -1.0, -1.0]);
        let cfg = small(Task::Stack, Some(vec![Task::OpenGripper]), 4, 80);
        let counted = AtomicU64::new(0);
        let result = evaluate(&opening, &cfg, &|p: EvalProgress| {
            counted.fetch_add(1, Ordering::Relaxed);
            assert!(p.done <= p.total && p.total == 4 && p.task == Task::OpenGripper);
        })
        .unwrap();
        assert_eq!(counted.load(Ordering::Relaxed), 4);
        let open = &result.tasks[0];
        assert!(open.success_rate >= 0.5, "{open:?}");
        for e in &open.episodes {
            assert!(if e.success { (12..80).contains(&e.steps) } else { e.steps == 80 }, "{e:?}");
        }
        let successes: Vec<f64> = open.episodes.iter().filter(|e| e.success).map(|e| f64::from(e.steps)).collect();
        assert_eq!(open.mean_success_step, Some(successes.iter().sum::<f64>() / successes.len() as f64));
        let closing = constant_actor(6, [0.0, 0.0, -1.0, 1.0]);
        let closed = evaluate(&closing, &cfg, &quiet).unwrap();
        assert_eq!(closed.tasks[0].success_rate, 0.0);
        assert_eq!(closed.tasks[0].mean_success_step, None);
        assert!(closed.tasks[0].episodes.iter().all(|e| !e.success && e.steps == 80));
        // The same reset seeds in both evaluations.
        let seeds = |r: &EvalResult| r.tasks[0].episodes.iter().map(|e| e.seed).collect::<Vec<_>>();
        assert_eq!(seeds(&result), seeds(&closed));
    }

    #[test]
    fn full_episodes_keep_the_protocol_figures_and_show_the_other_tasks() {
        // Down and open: some reach episodes succeed before the gripper's opening has been held
        // long enough for open_gripper, and end there; run on to the limit, more of them latch
        // open_gripper after their reach success.
        let opening = constant_actor(6, [0.0, 0.0, -1.0, -1.0]);
        let cfg = small(Task::Stack, Some(vec![Task::Reach, Task::CloseGripper]), 4, 80);
        let short = evaluate(&opening, &cfg, &quiet).unwrap();
        let full_cfg = EvalConfig { full_episodes: true, ..cfg };
        let full = evaluate(&opening, &full_cfg, &quiet).unwrap();
        assert_eq!(full, evaluate(&opening, &EvalConfig { threads: 2, ..full_cfg }, &quiet).unwrap());
        let (open, reach) = (0, 4);
        for (s, f) in short.tasks.iter().zip(&full.tasks) {
            assert_eq!((s.success_rate, s.mean_return, s.mean_success_step), (f.success_rate, f.mean_return, f.mean_success_step));
            for (se, fe) in s.episodes.iter().zip(&f.episodes) {
                assert_eq!((se.seed, se.success, se.steps, se.dense_return), (fe.seed, fe.success, fe.steps, fe.dense_return));
                // Latched successes stay latched: a longer episode only adds to them.
                assert!(se.latched.iter().zip(&fe.latched).all(|(s, f)| !s || *f), "{se:?} {fe:?}");
                assert_eq!(fe.latched[f.head], fe.success);
                assert_eq!(fe.latched.len(), 6);
            }
        }
        assert_eq!(short.tasks[0].success_rate, 0.25, "{short:?}");
        assert_eq!((short.tasks[0].latched_rates[open], full.tasks[0].latched_rates[open]), (0.5, 0.75));
        assert_eq!(full.tasks[0].latched_rates[reach], 0.25);
        assert_eq!(full.tasks[1].latched_rates, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let table = full.cross_table();
        assert_eq!(table.lines().next(), Some("| acting head | open_gripper | close_gripper | stack | lift | reach | move_object |"));
        assert_eq!(table.lines().nth(2), Some("| reach | 0.75 | 0.00 | 0.00 | 0.00 | **0.25** | 0.00 |"), "{table}");
        assert_eq!(table.lines().nth(3), Some("| close_gripper | 1.00 | **0.00** | 0.00 | 0.00 | 0.00 | 0.00 |"), "{table}");
    }

    #[test]
    fn single_task_actor_is_evaluated_on_the_main_task() {
        // The DAC policy network's layout: one MLP 60→4→4→8 under the learner's names.
        let mut actor_tensors = HashMap::new();
        for (layer, (o, i)) in [(4, 60), (4, 4), (8, 4)].into_iter().enumerate() {
            let (weight, bias) = (Tensor::full(0.01f32, (o, i), &Device::Cpu).unwrap(), Tensor::full(0.0f32, o, &Device::Cpu).unwrap());
            actor_tensors.insert(format!("net/policy.{layer}.weight"), weight);
            actor_tensors.insert(format!("net/policy.{layer}.bias"), bias);
        }
        let actor = PolicyActor::from_tensors(&actor_tensors, 1).unwrap();
        let cfg = small(Task::Bring, None, 2, 10);
        let result = evaluate(&actor, &cfg, &quiet).unwrap();
        assert_eq!(result.tasks.len(), 1);
        assert_eq!((result.tasks[0].task, result.tasks[0].head), (Task::Bring, 0));
        assert_eq!(result.main().map(|t| t.task), Some(Task::Bring));
        // The main task's episodes start where a multitask actor's do.
        let multi = evaluate(&PolicyActor::random(6, 8, 0).unwrap(), &small(Task::Bring, Some(vec![Task::Bring]), 2, 10), &quiet).unwrap();
        let seeds = |r: &EvalResult| r.tasks[0].episodes.iter().map(|e| e.seed).collect::<Vec<_>>();
        assert_eq!(seeds(&result), seeds(&multi));
    }

    #[test]
    fn bad_configurations_are_refused() {
        let actor = PolicyActor::random(6, 8, 0).unwrap();
        let msg = |cfg: EvalConfig, actor: &PolicyActor| evaluate(actor, &cfg, &quiet).unwrap_err().to_string();
        assert!(msg(EvalConfig { episodes_per_task: 0, ..EvalConfig::new(Task::Stack) }, &actor).contains("episodes_per_task"));
        assert!(msg(EvalConfig { episode_steps: 0, ..EvalConfig::new(Task::Stack) }, &actor).contains("episode_steps"));
        assert!(msg(EvalConfig { threads: 0, ..EvalConfig::new(Task::Stack) }, &actor).contains("threads"));
        assert!(msg(EvalConfig::new(Task::Insert), &actor).contains("7 tasks"));
        assert!(
            msg(EvalConfig { tasks: Some(vec![Task::Insert]), ..EvalConfig::new(Task::Stack) }, &actor)
                .contains("not in stack's task list")
        );
        assert!(msg(EvalConfig { tasks: Some(vec![Task::Lift, Task::Lift]), ..EvalConfig::new(Task::Stack) }, &actor).contains("twice"));
        assert!(msg(EvalConfig { tasks: Some(vec![]), ..EvalConfig::new(Task::Stack) }, &actor).contains("empty"));
        let single = PolicyActor::random(1, 8, 0).unwrap();
        assert!(
            msg(EvalConfig { tasks: Some(vec![Task::Lift]), ..EvalConfig::new(Task::Stack) }, &single).contains("only for the main task")
        );
        assert_eq!(EvalConfig::new(Task::UnstackStack).reset_variant(), ResetVariant::UnstackStack);
        assert_eq!(EvalConfig::new(Task::Stack).reset_variant(), ResetVariant::Default);
    }

    #[test]
    fn episode_seeds_are_distinct_and_stable() {
        let mut seeds: Vec<u64> = (0..7).flat_map(|task| (0..50).map(move |k| episode_seed(0, task, k))).collect();
        assert!(seeds.iter().all(|&s| s > 1 << 20), "never a small training-style seed");
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), 350);
        assert_ne!(episode_seed(0, 2, 0), episode_seed(1, 2, 0));
        assert_eq!(episode_seed(3, 2, 7), episode_seed(3, 2, 7));
    }

    #[test]
    fn table_lists_every_task_and_marks_the_main_one() {
        let actor = constant_actor(6, [0.0, 0.0, -1.0, -1.0]);
        let result = evaluate(&actor, &small(Task::Stack, Some(vec![Task::Stack, Task::OpenGripper]), 1, 30), &quiet).unwrap();
        let table = result.table();
        assert_eq!(table.lines().count(), 4, "{table}");
        assert!(table.contains("| **stack** (main) | 0.000 |"), "{table}");
        assert!(table.lines().nth(3).unwrap().starts_with("| open_gripper |"), "{table}");
    }
}
