//! `lfgp report DIR…`: every run under the given directories compared, as the paper reports
//! them: `figure4.png` (a panel per main task: each method's main-task success rate, mean and
//! ±1 std band over seeds, against env steps for LfGP and DAC and updates for BC),
//! `summary.csv` (one row per run: its final evaluation) and `summary.md` (mean ± std of the
//! final success rate per main task and method).
//!
//! A run is a directory holding `run.json` and `eval.csv` (what every `lfgp launch`,
//! `lfgp learn` and `learner_node` run writes into its out_dir); directories are searched
//! recursively.

use anyhow::{Context as _, Result, bail};
use lfgp_learner::evaluation::{EvalRow, read_csv};
use lfgp_learner_node::report::{EVAL_CSV, RUN_JSON, RunInfo};
use lfgp_report::comparison::mean_std;
use lfgp_report::{RunCurve, plot_comparison};
use lfgp_sim::Task;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Options of `lfgp report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Directories holding runs (searched recursively), e.g. the out_dir of `lfgp launch --seeds`.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where figure4.png, summary.csv and summary.md go (default: the first directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The header of `summary.csv`.
pub const SUMMARY_HEADER: &str = "main_task,method,seed,env_steps,updates,success_rate";

/// One run found on disk.
#[derive(Clone, Debug)]
pub struct Run {
    /// Its directory.
    pub dir: PathBuf,
    /// What it is.
    pub info: RunInfo,
    /// Its main task.
    pub main: Task,
    /// Its main task's evaluation rows, in order.
    pub rows: Vec<EvalRow>,
}

impl Run {
    /// The final evaluation of the main task.
    pub fn last(&self) -> Option<&EvalRow> {
        self.rows.last()
    }

    /// The curve the comparison draws: env steps for online methods, updates for BC.
    pub fn curve(&self) -> RunCurve {
        let x = |r: &EvalRow| if self.info.online { r.env_steps } else { r.updates };
        RunCurve {
            main_task: self.main,
            method: self.info.method.clone(),
            seed: self.info.seed,
            points: self.rows.iter().map(|r| (x(r), r.success_rate)).collect(),
        }
    }
}

/// Every run under `dirs` (recursively), sorted by main task, method and seed.
pub fn find_runs(dirs: &[PathBuf]) -> Result<Vec<Run>> {
    let mut found = Vec::new();
    let mut pending: Vec<PathBuf> = dirs.to_vec();
    for dir in dirs {
        if !dir.is_dir() {
            bail!("{} is not a directory", dir.display());
        }
    }
    while let Some(dir) = pending.pop() {
        if dir.join(RUN_JSON).is_file() && dir.join(EVAL_CSV).is_file() {
            let info = RunInfo::read(&dir)?;
            let main = Task::from_name(&info.main_task)
                .with_context(|| format!("{}: unknown main task {:?}", dir.join(RUN_JSON).display(), info.main_task))?;
            let rows = read_csv(&dir.join(EVAL_CSV))?.into_iter().filter(|r| r.task == main).collect();
            found.push(Run { dir: dir.clone(), info, main, rows });
        }
        let entries = std::fs::read_dir(&dir).with_context(|| format!("cannot list {}", dir.display()))?;
        let mut subdirs: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_dir()).collect();
        subdirs.sort();
        pending.extend(subdirs.into_iter().rev());
    }
    found.sort_by(|a, b| (a.main, &a.info.method, a.info.seed, &a.dir).cmp(&(b.main, &b.info.method, b.info.seed, &b.dir)));
    Ok(found)
}

/// `summary.csv`: one line per run with an evaluation, its final one.
pub fn summary_csv(runs: &[Run]) -> String {
    let mut text = format!("{SUMMARY_HEADER}\n");
    for run in runs {
        if let Some(last) = run.last() {
            text +=
                &format!("{},{},{},{},{},{}\n", run.main, run.info.method, run.info.seed, last.env_steps, last.updates, last.success_rate);
        }
    }
    text
}

/// Per (main task, method): the seeds and the mean ± std of their final success rates.
pub fn final_rates(runs: &[Run]) -> Vec<(Task, String, Vec<u64>, f64, f64)> {
    let mut groups: Vec<(Task, String, Vec<u64>, Vec<f64>)> = Vec::new();
    for run in runs {
        let Some(last) = run.last() else { continue };
        match groups.iter_mut().find(|g| g.0 == run.main && g.1 == run.info.method) {
            Some(g) => {
                g.2.push(run.info.seed);
                g.3.push(last.success_rate);
            }
            None => groups.push((run.main, run.info.method.clone(), vec![run.info.seed], vec![last.success_rate])),
        }
    }
    groups
        .into_iter()
        .map(|(task, method, seeds, rates)| {
            let (mean, std) = mean_std(&rates);
            (task, method, seeds, mean, std)
        })
        .collect()
}

/// `summary.md`: the final success rate per main task and method, mean ± std over seeds.
pub fn summary_markdown(runs: &[Run]) -> String {
    let mut text = String::from(
        "Final main-task success rate (each run's last evaluation), mean ± std over seeds (population std).\n\n| main task | method | seeds | success rate |\n|---|---|---|---|\n",
    );
    for (task, method, seeds, mean, std) in final_rates(runs) {
        let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
        text += &format!("| {task} | {method} | {} | {mean:.2} ± {std:.2} |\n", seeds.join(", "));
    }
    text
}

/// Writes the three files into `out`; returns the runs' (task, method, mean, std) line.
pub fn write_report(runs: &[Run], out: &Path) -> Result<String> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let csv = out.join("summary.csv");
    std::fs::write(&csv, summary_csv(runs)).with_context(|| format!("cannot write {}", csv.display()))?;
    let md = out.join("summary.md");
    std::fs::write(&md, summary_markdown(runs)).with_context(|| format!("cannot write {}", md.display()))?;
    let curves: Vec<RunCurve> = runs.iter().map(Run::curve).collect();
    if curves.iter().any(|c| !c.points.is_empty()) {
        plot_comparison(&curves, &out.join("figure4.png"))?;
    }
    Ok(final_rates(runs)
        .iter()
        .map(|(task, method, seeds, mean, std)| format!("{task}:{method}={mean:.3}±{std:.3}(n={})", seeds.len()))
        .collect::<Vec<_>>()
        .join(" "))
}

/// Entry point of the subcommand.
pub fn run(args: ReportArgs) -> Result<ExitCode> {
    let runs = find_runs(&args.dirs)?;
    if runs.is_empty() {
        bail!(
            "no runs under {} (a run directory holds {RUN_JSON} and {EVAL_CSV})",
            args.dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    let out = args.out.clone().unwrap_or_else(|| args.dirs[0].clone());
    let line = write_report(&runs, &out)?;
    print!("{}", summary_markdown(&runs));
    println!("{} runs; figure4.png, summary.csv and summary.md in {}", runs.len(), out.display());
    println!("report runs={} {line}", runs.len());
    Ok(ExitCode::SUCCESS)
}
