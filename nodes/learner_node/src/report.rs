//! The run's evaluation actor: each actor it is given is evaluated on separate, seeded
//! environments (the reference protocol, [`lfgp_learner::evaluation`]: deterministic actions,
//! episodes end at the first success, the evaluation seed is the run's seed + 1), and the result
//! is appended to `<out_dir>/eval.csv`, the learning curves `<out_dir>/learning_curves.png` are
//! redrawn from the whole CSV and `<out_dir>/eval_table.md` holds the latest per-task table.

use crate::experiment::{EvalPoint, EvalSink};
use crate::settings::RunSettings;
use anyhow::{Context as _, Result};
use lfgp_learner::evaluation::{EvalConfig, EvalLog, EvalProgress, EvalResult, evaluate};
use lfgp_policy::PolicyActor;
use lfgp_report::plot_learning_curves;
use lfgp_sim::Task;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The CSV of every evaluation of a run.
pub const EVAL_CSV: &str = "eval.csv";
/// The learning-curve picture.
pub const CURVES_PNG: &str = "learning_curves.png";
/// The latest evaluation's table.
pub const TABLE_MD: &str = "eval_table.md";

/// Evaluates actors and records the results.
pub struct Recorder {
    config: EvalConfig,
    method: String,
    main: Task,
    heads: usize,
    tasks: Vec<String>,
    out_dir: PathBuf,
    log: EvalLog,
    last: Option<EvalPoint>,
    last_result: Option<EvalResult>,
}

impl Recorder {
    /// A recorder for the run `s`; an existing `eval.csv` in its out_dir is continued.
    pub fn new(s: &RunSettings) -> Result<Recorder> {
        std::fs::create_dir_all(&s.out_dir).with_context(|| format!("cannot create {}", s.out_dir.display()))?;
        let config = EvalConfig {
            main_task: s.main,
            episodes_per_task: s.eval_episodes,
            episode_steps: s.eval_episode_steps,
            seed: s.seed.wrapping_add(1),
            tasks: None,
            threads: s.eval_threads.max(1),
        };
        let log = EvalLog::open(&s.out_dir.join(EVAL_CSV))?;
        Ok(Recorder {
            config,
            method: s.method.name().into(),
            main: s.main,
            heads: s.tasks.len(),
            tasks: s.task_names(),
            out_dir: s.out_dir.clone(),
            log,
            last: None,
            last_result: None,
        })
    }

    /// The latest evaluation.
    pub fn last(&self) -> Option<&EvalPoint> {
        self.last.as_ref()
    }

    /// The latest evaluation's per-task table.
    pub fn table(&self) -> Option<String> {
        self.last_result.as_ref().map(EvalResult::table)
    }
}

impl EvalSink for Recorder {
    fn evaluate(&mut self, actor: &[u8], env_steps: u64, updates: u64) -> Result<EvalPoint> {
        if self.config.episodes_per_task == 0 {
            let point = EvalPoint { env_steps, updates, tasks: self.tasks.clone(), ..EvalPoint::default() };
            self.last = Some(point.clone());
            return Ok(point);
        }
        let actor = PolicyActor::from_safetensors(actor, self.heads).context("the actor to evaluate")?;
        let started = Instant::now();
        let throttle = Mutex::new(Instant::now());
        let progress = |p: EvalProgress| {
            let mut last = throttle.lock().unwrap_or_else(|e| e.into_inner());
            if last.elapsed() >= Duration::from_secs(10) {
                *last = Instant::now();
                log::info!("evaluating: {}/{} episodes", p.done, p.total);
            }
        };
        let result = evaluate(&actor, &self.config, &progress)?;
        self.log.append(&result.rows(env_steps, updates, &self.method))?;
        plot_learning_curves(self.log.rows(), Some(self.main), &self.out_dir.join(CURVES_PNG))?;
        let table = result.table();
        std::fs::write(
            self.out_dir.join(TABLE_MD),
            format!("Evaluation after {env_steps} env steps, {updates} updates ({}):\n\n{table}", self.method),
        )
        .with_context(|| format!("cannot write {}", self.out_dir.join(TABLE_MD).display()))?;
        let point = EvalPoint {
            env_steps,
            updates,
            tasks: result.tasks.iter().map(|t| t.task.name().to_string()).collect(),
            success_rate: result.tasks.iter().map(|t| t.success_rate as f32).collect(),
            mean_return: result.tasks.iter().map(|t| t.mean_return as f32).collect(),
            episodes_per_task: result.episodes_per_task,
        };
        let main = result.main().map(|t| t.success_rate).unwrap_or(f64::NAN);
        log::info!(
            "evaluation at {env_steps} env steps, {updates} updates ({:.1} s): {} success {:.3}; {}",
            started.elapsed().as_secs_f64(),
            self.main.name(),
            main,
            point.tasks.iter().zip(&point.success_rate).map(|(t, r)| format!("{t} {r:.2}")).collect::<Vec<_>>().join(", ")
        );
        self.last = Some(point.clone());
        self.last_result = Some(result);
        Ok(point)
    }
}
