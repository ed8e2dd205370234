//! The run's evaluation actor: each actor it is given is evaluated on separate, seeded
//! environments (the reference protocol, [`lfgp_learner::evaluation`]: deterministic actions,
//! episodes end at the first success; the evaluation seed of the run's evaluation number k is
//! [`evaluation_seed`]`(seed + 1, k)`, so each evaluation starts from new states), and the result
//! is appended to `<out_dir>/eval.csv`, the learning curves `<out_dir>/learning_curves.png` are
//! redrawn from the whole CSV and `<out_dir>/eval_table.md` holds the latest per-task table.

use crate::experiment::{EvalPoint, EvalSink};
use crate::settings::RunSettings;
use anyhow::{Context as _, Result};
use lfgp_learner::evaluation::{EvalConfig, EvalLog, EvalProgress, EvalResult, evaluate, evaluation_seed};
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
/// What a run is ([`RunInfo`]), for `lfgp report`.
pub const RUN_JSON: &str = "run.json";

/// What a run directory holds a run of: written beside `eval.csv` when the run starts, read by
/// `lfgp report` to group runs by main task and method and to name their seeds.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RunInfo {
    /// The main task.
    pub main_task: String,
    /// The method as the parameter files name it: `lfgp` (LfGP with its default scheduler,
    /// `wrs_hc`), `lfgp_wrs`, `lfgp_learned`, `lfgp_no_sched`, `dac`, `multitask_bc`, `bc`, ….
    pub method: String,
    /// The run's seed.
    pub seed: u64,
    /// Whether the run learns online (its evaluations are placed at env steps; BC's at updates).
    pub online: bool,
}

impl RunInfo {
    /// The run of `s`.
    pub fn of(s: &RunSettings) -> RunInfo {
        use lfgp_policy::schedulers::SchedulerKind as K;
        let method = match (s.method, s.scheduler) {
            (lfgp_learner::trainer::Method::Lfgp, K::WeightedRandomHandcrafted) => "lfgp".to_string(),
            (lfgp_learner::trainer::Method::Lfgp, K::Fixed) => "lfgp_no_sched".to_string(),
            (lfgp_learner::trainer::Method::Lfgp, other) => format!("lfgp_{}", other.name()),
            (method, _) => method.name().to_string(),
        };
        RunInfo { main_task: s.main.name().into(), method, seed: s.seed, online: s.method.online() }
    }

    /// Reads `dir/run.json`.
    pub fn read(dir: &std::path::Path) -> Result<RunInfo> {
        let path = dir.join(RUN_JSON);
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is not a run description", path.display()))
    }
}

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
            full_episodes: false,
        };
        let info = serde_json::to_string_pretty(&RunInfo::of(s))? + "\n";
        std::fs::write(s.out_dir.join(RUN_JSON), info).with_context(|| format!("cannot write {}", s.out_dir.join(RUN_JSON).display()))?;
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

    /// The latest evaluation's whole result (its seed and every episode).
    pub fn last_result(&self) -> Option<&EvalResult> {
        self.last_result.as_ref()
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
        // This evaluation's number: the evaluations logged before this point (a resumed run
        // that evaluates a point again gets the same number, so the same start states).
        let earlier = |r: &&lfgp_learner::evaluation::EvalRow| (r.env_steps, r.updates) < (env_steps, updates);
        let mut points: Vec<(u64, u64)> = self.log.rows().iter().filter(earlier).map(|r| (r.env_steps, r.updates)).collect();
        points.sort_unstable();
        points.dedup();
        let config = EvalConfig { seed: evaluation_seed(self.config.seed, points.len() as u64), ..self.config.clone() };
        let result = evaluate(&actor, &config, &progress)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use lfgp_runtime::{NodeIdentity, Params, RosArgs};

    fn settings(out_dir: &std::path::Path) -> RunSettings {
        let file = out_dir.join("run.yaml");
        std::fs::create_dir_all(out_dir).unwrap();
        let text = format!(
            "/**/learner:\n  ros__parameters:\n    method: dac\n    main_task: reach\n    seed: 4\n    eval_episodes: 3\n    eval_episode_steps: 2\n    out_dir: {}\n",
            out_dir.display()
        );
        std::fs::write(&file, text).unwrap();
        let args = RosArgs::split(["--ros-args".to_string(), "--params-file".into(), file.display().to_string()]).unwrap().1;
        let identity = NodeIdentity::resolve("/", "learner", &args).unwrap();
        RunSettings::from_params(&Params::resolve(crate::param_specs(), &args, &identity).unwrap()).unwrap()
    }

    fn seeds(r: &Recorder) -> Vec<u64> {
        r.last_result().unwrap().tasks.iter().flat_map(|t| t.episodes.iter().map(|e| e.seed)).collect()
    }

    /// Each evaluation of a run starts from new states, numbered by the evaluations before it:
    /// a run that resumes and evaluates a logged point again draws that point's states again.
    #[test]
    fn each_evaluation_of_a_run_draws_new_start_states_reproducibly() {
        let scratch = lfgp_test_support::scratch("eval-seeds");
        let s = settings(&scratch.path().join("run"));
        let actor = PolicyActor::random(s.tasks.len(), 8, 1).unwrap().to_safetensors().unwrap();
        let mut recorder = Recorder::new(&s).unwrap();
        recorder.evaluate(&actor, 0, 0).unwrap();
        let first = seeds(&recorder);
        assert_eq!(recorder.last_result().unwrap().seed, evaluation_seed(s.seed + 1, 0));
        assert_eq!(recorder.last_result().unwrap().seed, s.seed + 1, "the first evaluation keeps the run's evaluation seed");
        recorder.evaluate(&actor, 100, 100).unwrap();
        let second = seeds(&recorder);
        assert_eq!(recorder.last_result().unwrap().seed, evaluation_seed(s.seed + 1, 1));
        assert_eq!(first.len(), 3);
        assert!(first.iter().all(|seed| !second.contains(seed)), "{first:?} vs {second:?}");
        // A restarted run continues the same eval.csv and re-evaluates point 100.
        let mut resumed = Recorder::new(&s).unwrap();
        resumed.evaluate(&actor, 100, 100).unwrap();
        assert_eq!(seeds(&resumed), second);
        resumed.evaluate(&actor, 200, 200).unwrap();
        assert_eq!(resumed.last_result().unwrap().seed, evaluation_seed(s.seed + 1, 2));
    }
}
