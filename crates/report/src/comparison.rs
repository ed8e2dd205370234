//! Methods compared over seeds, like the paper's Figure 4: one panel per main task, the main
//! task's success rate of every method, the mean over seeds with a ±1 standard deviation band.
//! The online methods (LfGP, DAC) are placed at the environment steps of each evaluation, the
//! BC methods at their updates, as the paper plots them. A method whose runs have one evaluation
//! each (BC with early stopping) is drawn as those points and their mean ± std, not as a line.

use crate::curves::{PlotError, draw_rate_legend, draw_rate_mesh};
use crate::font::{FONT, register_font};
use lfgp_core::Task;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// One run's main-task success rate at each of its evaluations.
#[derive(Clone, Debug, PartialEq)]
pub struct RunCurve {
    /// The run's main task (its panel).
    pub main_task: Task,
    /// The method as the parameter files name it (`lfgp`, `dac`, `multitask_bc`, `bc`, ...).
    pub method: String,
    /// The run's seed.
    pub seed: u64,
    /// (x, success rate): x is env steps for online methods, updates for BC.
    pub points: Vec<(u64, f64)>,
}

/// Mean and population standard deviation (numpy's default, as the paper's plots use).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (mean, (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt())
}

/// One method's curve on a panel: (x, mean, std, runs) at every x some seed was evaluated at.
pub fn method_curve(runs: &[&RunCurve]) -> Vec<(u64, f64, f64, usize)> {
    let mut at: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for run in runs {
        for &(x, rate) in &run.points {
            at.entry(x).or_default().push(rate);
        }
    }
    at.into_iter()
        .map(|(x, rates)| {
            let (mean, std) = mean_std(&rates);
            (x, mean, std, rates.len())
        })
        .collect()
}

/// The runs' points of a method evaluated once a run, and their (mean x, mean, std).
pub type SingleEvaluations = (Vec<(u64, f64)>, (f64, f64, f64));

/// For a method whose every run has a single evaluation (BC with early stopping reports the kept
/// weights once, each run at its own update count): the runs' points and their (mean x, mean,
/// std). `None` when some run has a curve: then [`method_curve`] is drawn.
pub fn single_evaluations(runs: &[&RunCurve]) -> Option<SingleEvaluations> {
    if runs.is_empty() || runs.iter().any(|r| r.points.len() != 1) {
        return None;
    }
    let points: Vec<(u64, f64)> = runs.iter().map(|r| r.points[0]).collect();
    let (x, _) = mean_std(&points.iter().map(|p| p.0 as f64).collect::<Vec<_>>());
    let (mean, std) = mean_std(&points.iter().map(|p| p.1).collect::<Vec<_>>());
    Some((points, (x, mean, std)))
}

/// The colour of a method: the same in every panel and picture.
fn colour(method: &str) -> RGBColor {
    match method {
        "lfgp" => RGBColor(214, 39, 40),
        "dac" => RGBColor(31, 119, 180),
        "multitask_bc" => RGBColor(44, 160, 44),
        "bc" => RGBColor(255, 127, 14),
        "bc_early_stop" => RGBColor(148, 103, 189),
        "lfgp_wrs" => RGBColor(140, 86, 75),
        "lfgp_learned" => RGBColor(227, 119, 194),
        "lfgp_no_sched" => RGBColor(127, 127, 127),
        _ => RGBColor(23, 190, 207),
    }
}

/// Writes the comparison as a PNG: a panel per main task of `runs` (in the task vocabulary's
/// order), a line per method with its ±1 std band over the seeds, each method's number of seeds
/// in the legend.
pub fn plot_comparison(runs: &[RunCurve], path: &Path) -> Result<(), PlotError> {
    let plot_error = |message: String| PlotError { path: path.to_path_buf(), message };
    if runs.iter().all(|r| r.points.is_empty()) {
        return Err(plot_error("no evaluations to plot".into()));
    }
    register_font().map_err(plot_error)?;
    let tasks: Vec<Task> = Task::ALL.into_iter().filter(|t| runs.iter().any(|r| r.main_task == *t)).collect();
    let (cols, rows) = match tasks.len() {
        1 => (1, 1),
        2 => (2, 1),
        3 | 4 => (2, 2),
        n => (3, n.div_ceil(3)),
    };
    let size = (if cols == 1 { 1000 } else { 760 * cols as u32 }, 560 * rows as u32);
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE)?;
        let areas = root.split_evenly((rows, cols));
        for (task, area) in tasks.iter().zip(areas.iter()) {
            let mut methods: Vec<&str> = runs.iter().filter(|r| r.main_task == *task).map(|r| r.method.as_str()).collect();
            methods.sort_unstable();
            methods.dedup();
            let max_x = runs.iter().filter(|r| r.main_task == *task).flat_map(|r| r.points.iter().map(|p| p.0)).max().unwrap_or(1).max(1);
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{task}: main-task success rate"), (FONT, 22))
                .margin(16)
                .x_label_area_size(48)
                .y_label_area_size(56)
                .build_cartesian_2d(0.0..max_x as f64 * 1.03, 0.0..1.02)?;
            draw_rate_mesh(&mut chart, "env steps (LfGP, DAC) · updates (BC)", 14)?;
            for method in methods {
                let of_method: Vec<&RunCurve> = runs.iter().filter(|r| r.main_task == *task && r.method == method).collect();
                let c = colour(method);
                let seeds = of_method.len();
                let label = format!("{method} ({seeds} seed{})", if seeds == 1 { "" } else { "s" });
                if let Some((points, (x, mean, std))) = single_evaluations(&of_method) {
                    // Points at unrelated update counts are no curve: each run's point, and the
                    // mean with a ±1 std bar at the mean count.
                    chart
                        .draw_series(points.iter().map(|&(x, rate)| Circle::new((x as f64, rate), 4, c.filled())))?
                        .label(label)
                        .legend(move |(x, y)| Circle::new((x + 12, y), 4, c.filled()));
                    let bar = vec![(x, (mean - std).max(0.0)), (x, (mean + std).min(1.0))];
                    chart.draw_series(std::iter::once(PathElement::new(bar, c.stroke_width(3))))?;
                    chart.draw_series(std::iter::once(Cross::new((x, mean), 8, c.stroke_width(3))))?;
                    continue;
                }
                let curve = method_curve(&of_method);
                if curve.iter().any(|p| p.2 > 0.0) {
                    let upper = curve.iter().map(|&(x, m, s, _)| (x as f64, (m + s).min(1.0)));
                    let lower = curve.iter().rev().map(|&(x, m, s, _)| (x as f64, (m - s).max(0.0)));
                    chart.draw_series(std::iter::once(Polygon::new(upper.chain(lower).collect::<Vec<_>>(), c.mix(0.18).filled())))?;
                }
                let style = c.stroke_width(3);
                chart
                    .draw_series(LineSeries::new(curve.iter().map(|&(x, m, _, _)| (x as f64, m)), style))?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
                chart.draw_series(curve.iter().map(|&(x, m, _, _)| Circle::new((x as f64, m), 4, c.filled())))?;
            }
            draw_rate_legend(&mut chart, 14)?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| plot_error(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(method: &str, seed: u64, points: &[(u64, f64)]) -> RunCurve {
        RunCurve { main_task: Task::Stack, method: method.into(), seed, points: points.to_vec() }
    }

    #[test]
    fn curves_are_the_mean_and_population_std_over_seeds() {
        let a = run("lfgp", 1, &[(0, 0.0), (100, 0.5)]);
        let b = run("lfgp", 2, &[(0, 0.2), (100, 0.9), (200, 1.0)]);
        let curve = method_curve(&[&a, &b]);
        assert_eq!(curve.len(), 3);
        assert_eq!(curve[0].0, 0);
        assert!((curve[0].1 - 0.1).abs() < 1e-12 && (curve[0].2 - 0.1).abs() < 1e-12);
        assert!((curve[1].1 - 0.7).abs() < 1e-12 && (curve[1].2 - 0.2).abs() < 1e-12);
        assert_eq!((curve[2].1, curve[2].2, curve[2].3), (1.0, 0.0, 1), "a point only one seed reached");
        assert!(mean_std(&[]).0.is_nan());
    }

    #[test]
    fn runs_of_one_evaluation_each_are_points_with_their_mean() {
        let (a, b, c) =
            (run("bc_early_stop", 1, &[(300, 0.2)]), run("bc_early_stop", 2, &[(500, 0.6)]), run("bc", 1, &[(0, 0.1), (9, 0.5)]));
        let (points, (x, mean, std)) = single_evaluations(&[&a, &b]).unwrap();
        assert_eq!(points, [(300, 0.2), (500, 0.6)]);
        assert!((x - 400.0).abs() < 1e-12 && (mean - 0.4).abs() < 1e-12 && (std - 0.2).abs() < 1e-12);
        assert_eq!(single_evaluations(&[&a, &c]), None, "one run has a curve");
        assert_eq!(single_evaluations(&[]), None);
    }

    #[test]
    fn comparison_png_has_a_panel_per_main_task() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("figure4.png");
        let mut runs =
            vec![run("lfgp", 1, &[(0, 0.0), (1000, 0.6)]), run("lfgp", 2, &[(0, 0.1), (1000, 0.8)]), run("bc", 1, &[(500, 0.3)])];
        runs.extend([run("bc_early_stop", 1, &[(300, 0.2)]), run("bc_early_stop", 2, &[(450, 0.4)])]);
        runs.push(RunCurve { main_task: Task::Insert, ..run("dac", 1, &[(0, 0.0), (1000, 0.1)]) });
        plot_comparison(&runs, &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        // Two panels side by side: 1520 × 560 pixels (the PNG header's width and height).
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 1520);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 560);
        assert!(plot_comparison(&[run("lfgp", 1, &[])], &path).is_err());
    }
}
