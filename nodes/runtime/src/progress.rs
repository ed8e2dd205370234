//! Progress of long work: an indicatif bar on a terminal, throttled log lines elsewhere.
//!
//! A training run, an expert collection or an evaluation takes minutes to hours. On a terminal
//! the person watching gets a bar (position, rate, ETA and a message such as the last
//! evaluation); the suite's log lines are printed above it (the logger suspends the bar while it
//! writes), so nothing is lost. When stderr is not a terminal (a log file, CI, a launch child),
//! a bar would only be noise, so the same facts come as one log line every `period` instead.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal as _;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// Every bar of the process, drawn together on stderr: runs side by side (the methods of an
/// `lfgp launch` methods file) each have their own line. Created with the first bar.
static BARS: OnceLock<MultiProgress> = OnceLock::new();

fn bars() -> &'static MultiProgress {
    BARS.get_or_init(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr_with_hz(4)))
}

/// Runs `write` with the bars (if any) cleared, so a log line does not tear them.
pub(crate) fn around_bar(write: impl FnOnce()) {
    match BARS.get() {
        Some(bars) => bars.suspend(write),
        None => write(),
    }
}

/// One piece of long work with a known size (env steps, updates, episodes).
pub struct Progress {
    bar: Option<ProgressBar>,
    what: String,
    total: u64,
    position: u64,
    message: String,
    started: Instant,
    start_position: u64,
    last_line: Instant,
    period: Duration,
}

impl Progress {
    /// Progress over `total` units named `unit` (e.g. "env steps"); `what` names the work in
    /// log lines. A bar is drawn only when stderr is a terminal.
    pub fn new(what: &str, unit: &str, total: u64) -> Progress {
        Progress::with_target(what, unit, total, std::io::stderr().is_terminal())
    }

    fn with_target(what: &str, unit: &str, total: u64, draw: bool) -> Progress {
        let bar = draw.then(|| {
            let bar = bars().add(ProgressBar::new(total));
            let template = format!("{{spinner}} {what} [{{elapsed_precise}}] {{wide_bar}} {{human_pos}}/{{human_len}} {unit} ({{per_sec}}, ETA {{eta}}) {{msg}}");
            bar.set_style(ProgressStyle::with_template(&template).unwrap_or_else(|_| ProgressStyle::default_bar()).progress_chars("=> "));
            bar.enable_steady_tick(Duration::from_millis(250));
            bar
        });
        let now = Instant::now();
        Progress {
            bar,
            what: what.to_string(),
            total,
            position: 0,
            message: String::new(),
            started: now,
            start_position: 0,
            last_line: now,
            period: Duration::from_secs(10),
        }
    }

    /// Sets the time between log lines when no bar is drawn (default 10 s).
    pub fn log_every(mut self, period: Duration) -> Progress {
        self.period = period;
        self
    }

    /// Starts counting at `position` (a resumed run), so rates cover this process's work only.
    pub fn resume_at(&mut self, position: u64) {
        self.position = position;
        self.start_position = position;
        if let Some(bar) = &self.bar {
            bar.set_position(position);
            bar.reset_eta();
        }
    }

    /// Changes the size of the work (e.g. an early-stopping horizon that moves with each
    /// improvement).
    pub fn set_total(&mut self, total: u64) {
        self.total = total;
        if let Some(bar) = &self.bar {
            bar.set_length(total);
        }
    }

    /// Whether a bar is drawn (else log lines are written).
    pub fn draws_bar(&self) -> bool {
        self.bar.is_some()
    }

    /// Moves to `position` and sets the message (e.g. "updates 1200, last eval 0.40"). Without a
    /// bar, writes a log line when the period has passed.
    pub fn set(&mut self, position: u64, message: impl FnOnce() -> String) {
        self.position = position;
        match &self.bar {
            Some(bar) => {
                bar.set_position(position);
                // Formatting the message at every step would cost more than the step: redraws
                // happen at 4 Hz, so the message is refreshed at most that often.
                if self.last_line.elapsed() >= Duration::from_millis(250) {
                    self.last_line = Instant::now();
                    self.message = message();
                    bar.set_message(self.message.clone());
                }
            }
            None => {
                if self.last_line.elapsed() >= self.period {
                    self.last_line = Instant::now();
                    self.message = message();
                    log::info!("{}", self.line());
                }
            }
        }
    }

    /// The log line for the current state: "<what> 1200/30000 <unit>s (150/s), <message>".
    pub fn line(&self) -> String {
        let seconds = self.started.elapsed().as_secs_f64().max(1e-9);
        let rate = (self.position.saturating_sub(self.start_position)) as f64 / seconds;
        let message = if self.message.is_empty() { String::new() } else { format!(", {}", self.message) };
        format!("{} {}/{} ({rate:.0}/s){message}", self.what, self.position, self.total)
    }

    /// Ends the bar: it leaves the bars being drawn, and its last state stays on screen as a
    /// line above them.
    pub fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish();
            let bars = bars();
            bars.remove(&bar);
            let _ = bars.println(self.line());
        }
    }
}

/// Shows the progress a core library reports ([`lfgp_core::Progress`]): each piece of work it
/// starts gets a [`Progress`] (a bar on a terminal, a log line every `log_every` elsewhere).
pub struct Reporter {
    current: Option<Progress>,
    log_every: Duration,
}

impl Reporter {
    /// A reporter writing a log line every `log_every` when no bar is drawn.
    pub fn new(log_every: Duration) -> Reporter {
        Reporter { current: None, log_every }
    }
}

impl lfgp_core::Progress for Reporter {
    fn start(&mut self, what: &str, unit: &str, total: u64) {
        self.current = Some(Progress::new(what, unit, total).log_every(self.log_every));
    }

    fn update(&mut self, position: u64, message: &mut dyn FnMut() -> String) {
        if let Some(progress) = &mut self.current {
            progress.set(position, message);
        }
    }

    fn set_total(&mut self, total: u64) {
        if let Some(progress) = &mut self.current {
            progress.set_total(total);
        }
    }

    fn finish(&mut self) {
        self.current = None;
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_terminal_the_line_reports_position_rate_and_message() {
        let mut p = Progress::with_target("env steps", "steps", 100, false).log_every(Duration::from_secs(3600));
        assert!(!p.draws_bar());
        p.resume_at(10);
        p.set(40, || "updates 30".into());
        // The period has not passed: the message is not formatted yet.
        assert_eq!(p.line().split(" (").next(), Some("env steps 40/100"));
        assert!(!p.line().contains("updates"));
        p.period = Duration::ZERO;
        p.set(50, || "updates 40".into());
        assert!(p.line().starts_with("env steps 50/100 ("));
        assert!(p.line().ends_with("/s), updates 40"), "{}", p.line());
        p.set_total(200);
        assert!(p.line().starts_with("env steps 50/200 ("), "{}", p.line());
    }

    #[test]
    fn a_reporter_shows_each_piece_of_work_a_core_starts() {
        use lfgp_core::Progress as _;
        let mut r = Reporter::new(Duration::from_secs(3600));
        r.update(3, &mut || unreachable!("no work started"));
        r.start("expert collection", "pairs", 10);
        r.update(4, &mut || "ok".into());
        r.set_total(20);
        assert!(r.current.as_ref().unwrap().line().starts_with("expert collection 4/20 ("));
        r.finish();
        assert!(r.current.is_none());
    }

    #[test]
    fn bars_of_runs_side_by_side_are_drawn_together_and_leave_when_finished() {
        let mut a = Progress::with_target("lfgp env steps", "steps", 10, true);
        let mut b = Progress::with_target("dac env steps", "steps", 10, true);
        assert!(a.draws_bar() && b.draws_bar());
        a.set(5, || "half".into());
        b.set(2, || "a fifth".into());
        let mut wrote = 0;
        around_bar(|| wrote += 1);
        a.finish();
        assert!(!a.draws_bar() && b.draws_bar(), "finishing one bar leaves the other");
        around_bar(|| wrote += 1);
        b.finish();
        assert!(!b.draws_bar());
        around_bar(|| wrote += 1);
        assert_eq!(wrote, 3, "the logger writes with bars on screen and without");
    }
}
