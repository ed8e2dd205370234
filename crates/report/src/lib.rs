//! `lfgp-report` draws what a person would rather see than read, as PNG files, with an embedded
//! font so nothing needs installing:
//!
//! - [`curves`]: learning curves (success against environment steps, mean and ±1 std band over
//!   seeds) and one evaluation's bar chart, from evaluation rows (`eval.csv`);
//! - [`comparison`]: methods compared over seeds, a panel per main task (the paper's Figure 4);
//! - [`episode`]: a top and a side view of one episode (tray, slots, zones, the gripper's and the
//!   blocks' paths, events).
#![warn(missing_docs)]

pub mod comparison;
pub mod curves;
pub mod episode;
mod font;

pub use comparison::{RunCurve, plot_comparison};
pub use curves::{PlotError, plot_evaluation_bars, plot_learning_curves};
pub use episode::{RenderError, render_png};
