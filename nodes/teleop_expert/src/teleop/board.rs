//! The text board the person watches: the prompted task, the clock, success, positions, what
//! was kept, and a top view of the tray.

use super::*;

/// A prompted task with its (regular, extra final) pairs kept and their (regular, extra final)
/// targets.
pub type TaskPairs = (Task, (usize, usize), (usize, usize));

/// Everything the screen shows; shared by the environment wrapper, the demonstrator and the
/// session loop.
#[derive(Clone, Debug)]
pub struct Board {
    /// Main task of the collection.
    pub main: Task,
    /// Protocol name (`reference` or `free_play`).
    pub protocol: &'static str,
    /// Steps per episode (the protocol's limit).
    pub limit: u32,
    /// Wall-clock time between steps (the teleop pace).
    pub period: Duration,
    /// Resets so far (the current episode is `episodes - 1`).
    pub episodes: u64,
    /// Steps taken in the current episode.
    pub step: u32,
    /// The task the guide announced last (the label of the data).
    pub drawn: Option<Task>,
    /// The task the person is asked to act now.
    pub prompt: Option<Task>,
    /// The pre-phase of the current episode, if any.
    pub warmup: Option<Warmup>,
    /// The environment's tasks, in the order of `success`.
    pub env_tasks: Vec<Task>,
    /// Latched success of every environment task.
    pub success: Vec<bool>,
    /// The latest observation.
    pub observation: [f32; OBS_DIM],
    /// The latest action.
    pub action: [f32; 4],
    /// What happened to the previous episode.
    pub last_result: String,
    /// A transient notice (countdown, switch).
    pub notice: String,
    /// Kept episodes.
    pub kept_episodes: u64,
    /// Per prompted task: regular and extra final pairs kept, and their targets.
    pub kept: Vec<TaskPairs>,
}

impl Board {
    pub(super) fn new(main: Task, protocol: &Protocol, env_tasks: Vec<Task>, prompted: &[Task], period: Duration) -> Board {
        let limit = match *protocol {
            Protocol::Reference { .. } => reference_episode_steps(main),
            Protocol::FreePlay { episode_steps, .. } => episode_steps,
        };
        Board {
            main,
            protocol: protocol.name(),
            limit,
            period,
            episodes: 0,
            step: 0,
            drawn: None,
            prompt: None,
            warmup: None,
            success: vec![false; env_tasks.len()],
            env_tasks,
            observation: [0.0; OBS_DIM],
            action: [0.0, 0.0, 0.0, -1.0],
            last_result: "-".into(),
            notice: String::new(),
            kept_episodes: 0,
            kept: prompted.iter().map(|t| (*t, (0, 0), protocol.reference_targets(main, *t))).collect(),
        }
    }

    pub(super) fn success_of(&self, task: Task) -> bool {
        self.env_tasks.iter().zip(&self.success).any(|(t, s)| *t == task && *s)
    }

    /// The screen, one string per row (at most 80 columns, 22 rows): the status on the left, a
    /// top view of the tray on the right, the keys at the bottom.
    pub fn render(&self) -> Vec<String> {
        let obs = &self.observation;
        let v3 = |start: usize| [obs[start], obs[start + 1], obs[start + 2]];
        let (tool, blue, green) = (v3(layout::EE_POS.start), v3(layout::BLUE_POS.start), v3(layout::GREEN_POS.start));
        let distance = |a: [f32; 3], b: [f32; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        let position = |p: [f32; 3]| format!("x {:+.3} y {:+.3} z {:+.3}", p[0], p[1], p[2]);
        let speed = v3(layout::EE_VEL.start).iter().map(|v| v * v).sum::<f32>().sqrt();
        let prompt = self.prompt.map_or("-".to_string(), |t| t.name().to_uppercase());
        let mut left = vec![format!("lfgp teleop  main {}  {}", self.main.name(), self.protocol), format!("PROMPT: {prompt}")];
        match (self.warmup, self.drawn) {
            (Some(w), Some(drawn)) if self.step < w.until => {
                left.push(format!(" warm-up until step {}, then {}", w.until, drawn.name()));
                left.push(format!(" ({})", if w.kept { format!("kept as {} data", drawn.name()) } else { "not kept".to_string() }));
            }
            _ => {
                left.push(String::new());
                left.push(String::new());
            }
        }
        // Wall-clock seconds at the teleop pace (steps per second after the @): what the person
        // has left.
        let secs = |steps: u32| steps as f32 * self.period.as_secs_f32();
        let pace = 1.0 / self.period.as_secs_f64();
        let pace = if (pace - pace.round()).abs() < 1e-6 { format!("{pace:.0}") } else { format!("{pace:.2}") };
        left.push(format!(
            "clock: ep {}  step {}/{}  {:.1}/{:.1} s @{pace}/s",
            self.episodes.saturating_sub(1),
            self.step,
            self.limit,
            secs(self.step),
            secs(self.limit)
        ));
        let success = self.drawn.map_or("-".to_string(), |t| format!("{} {}", t.name(), if self.success_of(t) { "YES" } else { "no" }));
        left.push(format!("success: {success}"));
        let done: Vec<&str> = self.env_tasks.iter().zip(&self.success).filter(|(_, s)| **s).map(|(t, _)| t.name()).collect();
        left.push(format!(" also done: {}", if done.is_empty() { "-".to_string() } else { done.join(" ") }));
        let a = self.action;
        left.push(format!(
            "gripper: {}  fingers {:.2} {:.2}",
            if a[3] > 0.0 { "CLOSED" } else { "open" },
            obs[layout::GRIP.start],
            obs[layout::GRIP.start + 1]
        ));
        left.push(format!("action: x {:+.0} y {:+.0} z {:+.0} grip {:+.0}", a[0], a[1], a[2], a[3]));
        left.push(format!("tool  {}", position(tool)));
        left.push(format!("blue  {} d {:.3}", position(blue), distance(tool, blue)));
        left.push(format!("green {} d {:.3}", position(green), distance(tool, green)));
        left.push(format!("tool speed {speed:.3} m/s"));
        left.push(format!("last: {}", self.last_result));
        let drawn = self.drawn.or(self.kept.first().map(|k| k.0));
        if let Some((task, (r, e), (rt, et))) = self.kept.iter().find(|k| Some(k.0) == drawn) {
            left.push(format!("kept: {} episodes; {} {r}/{rt}+{e}/{et}", self.kept_episodes, task.name()));
        } else {
            left.push(format!("kept: {} episodes", self.kept_episodes));
        }
        left.push(self.notice.clone());

        let map = top_view(tool, blue, green);
        let rows = left.len().max(map.len());
        let mut lines: Vec<String> = (0..rows)
            .map(|i| {
                let l = left.get(i).map_or("", |s| s.as_str());
                let r = map.get(i).map_or("", |s| s.as_str());
                format!("{:<47}{r}", truncate(l, 46)).trim_end().to_string()
            })
            .collect();
        lines.push("keys: a/d or Left/Right x-/x+   w/s or Up/Down y+/y-   r/f or PgUp/PgDn z+/z-".into());
        lines.push("      space toggles the gripper, o opens, c closes   q, Esc or Ctrl-C: quit".into());
        lines
    }
}

pub(super) fn truncate(s: &str, width: usize) -> String {
    s.chars().take(width).collect()
}

/// The tray from above, 1 cm per column (x right) and 2 cm per row (y away from the robot),
/// over the tool's reachable box: `T` tool, `B` blue, `G` green, `*` tool over a block.
pub(super) fn top_view(tool: [f32; 3], blue: [f32; 3], green: [f32; 3]) -> Vec<String> {
    let [[x0, x1], [y0, y1], _] = lfgp_sim::scene::EE_LIMITS;
    let cols = ((x1 - x0) / 0.01).round() as usize + 1;
    let rows = ((y1 - y0) / 0.02).round() as usize + 1;
    let cell = |p: [f32; 3]| {
        let c = ((p[0] as f64 - x0) / 0.01).round().clamp(0.0, (cols - 1) as f64) as usize;
        let r = ((y1 - p[1] as f64) / 0.02).round().clamp(0.0, (rows - 1) as f64) as usize;
        (r, c)
    };
    let mut grid = vec![vec!['.'; cols]; rows];
    for (p, mark) in [(green, 'G'), (blue, 'B')] {
        let (r, c) = cell(p);
        grid[r][c] = mark;
    }
    let (r, c) = cell(tool);
    grid[r][c] = if grid[r][c] == '.' { 'T' } else { '*' };
    let mut lines = vec![format!("{:^w$}", "top view: T tool B blue G green", w = cols + 2), format!("+{}+", "-".repeat(cols))];
    lines.extend(grid.into_iter().map(|row| format!("|{}|", row.into_iter().collect::<String>())));
    lines.push(format!("+{}+", "-".repeat(cols)));
    lines.push(format!("{:^w$}", "(robot this side)", w = cols + 2));
    lines
}
