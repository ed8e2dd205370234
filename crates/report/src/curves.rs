//! Learning curves and evaluation bar charts from evaluation rows (`eval.csv`), like the paper's
//! figures.

use crate::font::{FONT, register_font};
use lfgp_core::Task;
use lfgp_learner::evaluation::{EvalResult, EvalRow};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Drawing a PNG failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {}: {message}", path.display())]
pub struct PlotError {
    /// The picture's path.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

/// Line colours of the task curves (the main task is always drawn in the first).
const COLOURS: [RGBColor; 8] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];
/// Size of the learning-curve picture (pixels).
const CURVES_PX: (u32, u32) = (1100, 650);

/// `1.2M`, `300k`, `950` for an axis label.
pub(crate) fn steps_label(steps: f64) -> String {
    if steps >= 1e6 {
        format!("{}M", (steps / 1e5).round() / 10.0)
    } else if steps >= 1e3 {
        format!("{}k", (steps / 1e2).round() / 10.0)
    } else {
        format!("{steps}")
    }
}

/// One curve: a method's success rate on a task over environment steps.
struct Curve {
    label: String,
    main: bool,
    /// (env steps, mean, standard deviation) over the rows at those steps (several seeds).
    points: Vec<(f64, f64, f64)>,
}

fn curves(rows: &[EvalRow], main_task: Option<Task>) -> Vec<Curve> {
    let mut order: Vec<(String, Task)> = Vec::new();
    let mut values: BTreeMap<(usize, u64), Vec<f64>> = BTreeMap::new();
    for row in rows {
        let key = (row.method.clone(), row.task);
        let index = order.iter().position(|k| *k == key).unwrap_or_else(|| {
            order.push(key);
            order.len() - 1
        });
        values.entry((index, row.env_steps)).or_default().push(row.success_rate);
    }
    let methods = {
        let mut m: Vec<&str> = order.iter().map(|(m, _)| m.as_str()).collect();
        m.dedup();
        m.len()
    };
    let mut curves: Vec<Curve> = order
        .iter()
        .enumerate()
        .map(|(index, (method, task))| {
            let main = Some(*task) == main_task;
            let name = if main { format!("{task} (main)") } else { task.to_string() };
            let points = values
                .range((index, 0)..=(index, u64::MAX))
                .map(|(&(_, steps), v)| {
                    let mean = v.iter().sum::<f64>() / v.len() as f64;
                    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
                    (steps as f64, mean, var.sqrt())
                })
                .collect();
            Curve { label: if methods > 1 { format!("{method} {name}") } else { name }, main, points }
        })
        .collect();
    // Main-task curves first: the first colour and the top of the legend.
    curves.sort_by_key(|c| !c.main);
    curves
}

/// Writes learning curves as a PNG: success rate against environment steps, one line per
/// (method, task) of `rows`, the mean over rows at the same steps (several seeds) with a ±1 std
/// band, like the paper's figures. The curves of `main_task` are drawn thick, in red, on top of
/// the others and first in the legend.
pub fn plot_learning_curves(rows: &[EvalRow], main_task: Option<Task>, path: &Path) -> Result<(), PlotError> {
    let plot_error = |message: String| PlotError { path: path.to_path_buf(), message };
    if rows.is_empty() {
        return Err(plot_error("no evaluation rows to plot".into()));
    }
    register_font().map_err(plot_error)?;
    let curves = curves(rows, main_task);
    let max_steps = rows.iter().map(|r| r.env_steps).max().unwrap_or(0).max(1) as f64;
    let methods: Vec<&str> = {
        let mut m: Vec<&str> = rows.iter().map(|r| r.method.as_str()).collect();
        m.sort_unstable();
        m.dedup();
        m
    };
    // BC methods are evaluated at their updates (no environment steps), as the paper plots them.
    let x_label = if methods.iter().any(|m| m.ends_with("bc")) { "environment steps (BC: updates)" } else { "environment steps" };
    let title = match main_task {
        Some(task) => format!("{} · main task {task} · success rate per task", methods.join(", ")),
        None => format!("{} · success rate per task", methods.join(", ")),
    };
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, CURVES_PX).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 22))
            .margin(18)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..max_steps * 1.03, 0.0..1.02)?;
        draw_rate_mesh(&mut chart, x_label, 15)?;
        for (i, curve) in curves.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let width = if curve.main { 4 } else { 2 };
            if curve.points.iter().any(|p| p.2 > 0.0) {
                let upper = curve.points.iter().map(|&(x, m, s)| (x, (m + s).min(1.0)));
                let lower = curve.points.iter().rev().map(|&(x, m, s)| (x, (m - s).max(0.0)));
                chart.draw_series(std::iter::once(Polygon::new(upper.chain(lower).collect::<Vec<_>>(), colour.mix(0.15).filled())))?;
            }
            let style = colour.stroke_width(width);
            chart
                .draw_series(LineSeries::new(curve.points.iter().map(|&(x, m, _)| (x, m)), style))?
                .label(curve.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            chart.draw_series(curve.points.iter().map(|&(x, m, _)| Circle::new((x, m), width + 1, colour.filled())))?;
        }
        // The main task's curves again, on top of the others (the legend keeps them first).
        for (i, curve) in curves.iter().enumerate().filter(|(_, c)| c.main) {
            let colour = COLOURS[i % COLOURS.len()];
            chart.draw_series(LineSeries::new(curve.points.iter().map(|&(x, m, _)| (x, m)), colour.stroke_width(4)))?;
            chart.draw_series(curve.points.iter().map(|&(x, m, _)| Circle::new((x, m), 5, colour.filled())))?;
        }
        draw_rate_legend(&mut chart, 15)?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| plot_error(e.to_string()))
}

/// A success-rate line chart: steps (or updates) along x, the rate along y.
pub(crate) type RateChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The axes of a success-rate chart: `x_desc` under x, tick labels of `size` points.
pub(crate) fn draw_rate_mesh(chart: &mut RateChart<'_, '_>, x_desc: &str, size: u32) -> Result<(), Box<dyn std::error::Error>> {
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("success rate")
        .x_label_formatter(&|x| steps_label(*x))
        .y_label_formatter(&|y| format!("{y:.1}"))
        .label_style((FONT, size))
        .axis_desc_style((FONT, size + 2))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    Ok(())
}

/// The legend of a success-rate chart, upper left, in `size` points.
pub(crate) fn draw_rate_legend<'a, 'b: 'a>(chart: &mut RateChart<'a, 'b>, size: u32) -> Result<(), Box<dyn std::error::Error>> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font((FONT, size))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()?;
    Ok(())
}

/// Writes one evaluation as a PNG bar chart: the success rate of every task, the main task
/// highlighted, the rate written over each bar.
pub fn plot_evaluation_bars(result: &EvalResult, title: &str, path: &Path) -> Result<(), PlotError> {
    let plot_error = |message: String| PlotError { path: path.to_path_buf(), message };
    if result.tasks.is_empty() {
        return Err(plot_error("the evaluation has no tasks".into()));
    }
    register_font().map_err(plot_error)?;
    let n = result.tasks.len();
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (150 * n as u32 + 220, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        // Bar i spans [i + 0.1, i + 0.9]; task names are drawn below the zero line, inside the
        // plot, so any number of bars (one included) gets exactly one label each.
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 20))
            .margin(18)
            .x_label_area_size(10)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..n as f64, -0.09..1.1)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_x_axis()
            .y_desc("success rate")
            .y_label_formatter(&|y| if *y < -1e-9 { String::new() } else { format!("{y:.1}") })
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        chart.draw_series(std::iter::once(PathElement::new(vec![(0.0, 0.0), (n as f64, 0.0)], BLACK.stroke_width(1))))?;
        let centred = |size: u32| TextStyle::from((FONT, size)).pos(Pos::new(HPos::Center, VPos::Center));
        for (i, t) in result.tasks.iter().enumerate() {
            let x = i as f64;
            let colour = if t.task == result.main_task { COLOURS[0] } else { COLOURS[1] };
            chart.draw_series(std::iter::once(Rectangle::new([(x + 0.1, 0.0), (x + 0.9, t.success_rate)], colour.mix(0.8).filled())))?;
            chart.draw_series(std::iter::once(Text::new(
                format!("{:.2}", t.success_rate),
                (x + 0.5, t.success_rate + 0.04),
                centred(15),
            )))?;
            chart.draw_series(std::iter::once(Text::new(t.task.to_string(), (x + 0.5, -0.045), centred(15))))?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| plot_error(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfgp_learner::evaluation::TaskEval;

    fn sample_rows() -> Vec<EvalRow> {
        let row = |env_steps, success_rate, task| EvalRow {
            env_steps,
            updates: env_steps - 10_000,
            method: "lfgp".into(),
            task,
            success_rate,
            mean_return: 1.0,
            mean_success_step: None,
            episodes: 50,
        };
        vec![
            row(100_000, 0.34, Task::Stack),
            row(100_000, 0.0, Task::Reach),
            row(200_000, 0.5, Task::Stack),
            row(200_000, 0.5, Task::Reach),
        ]
    }

    fn assert_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.len() > 1000, "{} bytes", bytes.len());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }

    #[test]
    fn learning_curves_and_bars_are_drawn() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut rows = sample_rows();
        // A second seed at 200k: the curve gets a band.
        rows.push(EvalRow { success_rate: 0.7, ..rows[2].clone() });
        let path = dir.join("curves.png");
        plot_learning_curves(&rows, Some(Task::Stack), &path).unwrap();
        assert_png(&path);
        let one_point = dir.join("one.png");
        plot_learning_curves(&rows[..1], None, &one_point).unwrap();
        assert_png(&one_point);
        assert!(plot_learning_curves(&[], None, &dir.join("none.png")).unwrap_err().to_string().contains("no evaluation rows"));
        let c = curves(&rows, Some(Task::Stack));
        assert_eq!(c[0].label, "stack (main)");
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].points.len(), 2);
        assert_eq!(c[0].points[0], (100_000.0, 0.34, 0.0));
        let (x, mean, std) = c[0].points[1];
        assert!(x == 200_000.0 && (mean - 0.6).abs() < 1e-12 && (std - 0.1).abs() < 1e-12, "{:?}", c[0].points);
        let result = EvalResult {
            main_task: Task::Stack,
            episodes_per_task: 1,
            episode_steps: 1,
            seed: 0,
            tasks: vec![TaskEval {
                task: Task::Stack,
                head: 2,
                success_rate: 0.4,
                mean_return: 1.0,
                mean_success_step: None,
                latched_rates: vec![],
                episodes: vec![],
            }],
        };
        let bars = dir.join("bars.png");
        plot_evaluation_bars(&result, "lfgp at 100k steps", &bars).unwrap();
        assert_png(&bars);
        assert_eq!(steps_label(1_200_000.0), "1.2M");
        assert_eq!(steps_label(300_000.0), "300k");
    }
}
