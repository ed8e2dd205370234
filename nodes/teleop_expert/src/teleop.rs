//! Keyboard teleoperation: a person at a terminal is the guide's demonstrator.
//!
//! The guide draws the tasks (uniformly, exactly as for the scripted experts) and runs the same
//! protocol; the terminal shows the prompted task, the episode clock, the drawn task's live
//! (latched) success, the scene from above, and after every episode whether it succeeded and what
//! was kept. Steps run in real time at 20 Hz. Every key press of a motion key moves the tool one
//! step (1 cm) along its axis; presses queue up to [`MAX_QUEUED_STEPS`] steps per axis, so a held
//! key (the terminal's auto-repeat) moves the tool continuously and stops at most that many steps
//! after release. The gripper toggles with space or is set with `o` / `c`. `q`, Esc and Ctrl-C
//! stop the collection at once (the unfinished episode is dropped) and the bag is finished.
//!
//! What the person does is recorded exactly like the scripted expert's actions (the same
//! [`Guide`], [`Sink`] and bag layout), with `source = teleop:keyboard`.
//!
//! [`teleop`] runs the simulator in process, [`teleop_live`] drives a running environment over
//! DDS; both go through [`run_session`], which works over any [`Environment`] and [`Sink`].
//!
//! Only what a plain terminal (or tmux) provides is used: raw mode, the alternate screen, cursor
//! moves and key presses. Terminals report no key releases there, hence the press queue.

use anyhow::{Context as _, bail};
use crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use crossterm::{cursor, execute, queue, style, terminal};
use lfgp_bags::WriterOptions;
use lfgp_expert::collect::{BagSink, Collection, CollectionSummary};
use lfgp_expert::guide::{
    CLOSE_PREPHASE_STEPS, Demonstrator, Environment, Guide, IntentionEvent, Outcome, Progress, Protocol, Sink, open_prephase_steps,
    reference_episode_steps,
};
use lfgp_sim::{OBS_DIM, PlayEnv, ResetVariant, Task, layout};
use std::cell::RefCell;
use std::io::{IsTerminal as _, Write as _};
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The `Command.source` of teleop actions (`teleop:keyboard:<task>` in a pre-phase kept under
/// another task's label, as the guide writes it).
pub const TELEOP_SOURCE: &str = "teleop:keyboard";

/// Control period: 20 Hz, the simulator's control rate.
pub const TELEOP_PERIOD: Duration = Duration::from_millis(50);

/// Pause after every reset, before the first step, so the person can read the new prompt.
pub const READY_PAUSE: Duration = Duration::from_millis(1500);

/// Pause at the end of every episode, showing its final state and what was kept.
pub const RESULT_PAUSE: Duration = Duration::from_millis(1000);

/// Motion steps a key can queue per axis: bounds the overshoot after releasing a held key to
/// 0.15 s, while auto-repeat (typically 25–35 presses/s) keeps the queue from running dry.
pub const MAX_QUEUED_STEPS: i32 = 3;

/// What a key does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KeyAction {
    /// Move one step along an axis (0 x, 1 y, 2 z) in a direction (+1 or -1).
    Move(usize, i32),
    /// Toggle the gripper.
    ToggleGripper,
    /// Open the gripper.
    OpenGripper,
    /// Close the gripper.
    CloseGripper,
    /// Stop the collection.
    Quit,
}

/// The key map: `a`/`d` or Left/Right for ∓x, `w`/`s` or Up/Down for ±y, `r`/`f` or
/// PageUp/PageDown for ±z, space toggles the gripper, `o` opens and `c` closes it, `q`, Esc or
/// Ctrl-C quit. Letters work in either case. x points right and y away from the robot in the
/// screen's top view.
pub fn key_action(key: &KeyEvent) -> Option<KeyAction> {
    if key.modifiers.contains(KeyModifiers::CONTROL) {
        return matches!(key.code, KeyCode::Char('c' | 'C')).then_some(KeyAction::Quit);
    }
    let code = match key.code {
        KeyCode::Char(c) => KeyCode::Char(c.to_ascii_lowercase()),
        other => other,
    };
    Some(match code {
        KeyCode::Char('a') | KeyCode::Left => KeyAction::Move(0, -1),
        KeyCode::Char('d') | KeyCode::Right => KeyAction::Move(0, 1),
        KeyCode::Char('w') | KeyCode::Up => KeyAction::Move(1, 1),
        KeyCode::Char('s') | KeyCode::Down => KeyAction::Move(1, -1),
        KeyCode::Char('r') | KeyCode::PageUp => KeyAction::Move(2, 1),
        KeyCode::Char('f') | KeyCode::PageDown => KeyAction::Move(2, -1),
        KeyCode::Char(' ') => KeyAction::ToggleGripper,
        KeyCode::Char('o') => KeyAction::OpenGripper,
        KeyCode::Char('c') => KeyAction::CloseGripper,
        KeyCode::Char('q') | KeyCode::Esc => KeyAction::Quit,
        _ => return None,
    })
}

/// Turns key presses into one action per control step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KeyQueue {
    /// Queued motion steps per axis (sign = direction), within ±[`MAX_QUEUED_STEPS`].
    pending: [i32; 3],
    /// Whether the gripper is commanded closed.
    gripper_closed: bool,
}

impl KeyQueue {
    /// An empty queue with the gripper open (the state after a reset).
    pub fn new() -> KeyQueue {
        KeyQueue::default()
    }

    /// Applies a key; returns whether it was [`KeyAction::Quit`].
    pub fn press(&mut self, action: KeyAction) -> bool {
        match action {
            KeyAction::Move(axis, direction) => {
                let pending = &mut self.pending[axis.min(2)];
                // Reversing cancels what was queued the other way: the tool turns at once.
                *pending =
                    if *pending * direction < 0 { direction } else { (*pending + direction).clamp(-MAX_QUEUED_STEPS, MAX_QUEUED_STEPS) };
            }
            KeyAction::ToggleGripper => self.gripper_closed = !self.gripper_closed,
            KeyAction::OpenGripper => self.gripper_closed = false,
            KeyAction::CloseGripper => self.gripper_closed = true,
            KeyAction::Quit => return true,
        }
        false
    }

    /// The action of the next control step, consuming one queued step per axis: full speed
    /// (1 cm) along each axis with queued presses, gripper +1 closed / -1 open.
    pub fn next_action(&mut self) -> [f32; 4] {
        let mut action = [0.0; 4];
        for (axis, pending) in self.pending.iter_mut().enumerate() {
            let direction = pending.signum();
            action[axis] = direction as f32;
            *pending -= direction;
        }
        action[3] = if self.gripper_closed { 1.0 } else { -1.0 };
        action
    }

    /// Whether the gripper is commanded closed.
    pub fn gripper_closed(&self) -> bool {
        self.gripper_closed
    }
}

/// A pre-phase of a reference episode as the person sees it: which prompt comes first, until
/// which step, and whether its steps are kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Warmup {
    /// The task acted first.
    pub task: Task,
    /// The step at which the drawn task's prompt starts.
    pub until: u32,
    /// Whether the warm-up steps are kept as the drawn task's data.
    pub kept: bool,
}

/// The reference protocol's pre-phase, seen from the demonstrator: the guide announced `drawn`
/// but asks first for `first`. Open's pre-phase is kept only when its expert was Open's own,
/// Close's always (guide.rs).
pub fn warmup(main: Task, drawn: Task, first: Task) -> Option<Warmup> {
    if drawn == first {
        return None;
    }
    match drawn {
        Task::OpenGripper => Some(Warmup { task: first, until: open_prephase_steps(main), kept: false }),
        Task::CloseGripper => Some(Warmup { task: first, until: CLOSE_PREPHASE_STEPS, kept: true }),
        _ => None,
    }
}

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
    fn new(main: Task, protocol: &Protocol, env_tasks: Vec<Task>, prompted: &[Task]) -> Board {
        let (limit, targets) = match *protocol {
            Protocol::Reference { regular_pairs, extra_final_pairs } => (reference_episode_steps(main), (regular_pairs, extra_final_pairs)),
            Protocol::FreePlay { pairs_per_task, episode_steps } => (episode_steps, (pairs_per_task, 0)),
        };
        Board {
            main,
            protocol: protocol.name(),
            limit,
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
            kept: prompted.iter().map(|t| (*t, (0, 0), targets)).collect(),
        }
    }

    fn success_of(&self, task: Task) -> bool {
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
        let secs = |steps: u32| steps as f32 * TELEOP_PERIOD.as_secs_f32();
        left.push(format!(
            "clock: ep {}  step {}/{}  {:.2}/{:.2} s",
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

fn truncate(s: &str, width: usize) -> String {
    s.chars().take(width).collect()
}

/// The tray from above, 1 cm per column (x right) and 2 cm per row (y away from the robot),
/// over the tool's reachable box: `T` tool, `B` blue, `G` green, `*` tool over a block.
fn top_view(tool: [f32; 3], blue: [f32; 3], green: [f32; 3]) -> Vec<String> {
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

/// An environment that keeps the [`Board`] up to date for the screen. Every call goes to the
/// wrapped environment unchanged.
pub struct ScoredEnvironment<'a> {
    inner: &'a mut dyn Environment,
    board: Rc<RefCell<Board>>,
}

impl ScoredEnvironment<'_> {
    fn record(&mut self, outcome: &Outcome) {
        let mut board = self.board.borrow_mut();
        board.step += 1;
        board.observation = outcome.observation;
        board.success = outcome.success.clone();
        let tasks = board.env_tasks.len();
        board.success.resize(tasks, false);
    }
}

impl Environment for ScoredEnvironment<'_> {
    fn reset(&mut self, seed: u64, variant: ResetVariant) -> anyhow::Result<[f32; OBS_DIM]> {
        let obs = self.inner.reset(seed, variant)?;
        let mut board = self.board.borrow_mut();
        board.episodes += 1;
        board.step = 0;
        board.observation = obs;
        board.success.iter_mut().for_each(|s| *s = false);
        board.drawn = None;
        board.warmup = None;
        Ok(obs)
    }

    fn step(&mut self, action: [f32; 4]) -> anyhow::Result<Outcome> {
        let outcome = self.inner.step(action)?;
        self.record(&outcome);
        Ok(outcome)
    }

    fn step_labelled(&mut self, action: [f32; 4], task: Task, source: &str) -> anyhow::Result<Outcome> {
        let outcome = self.inner.step_labelled(action, task, source)?;
        self.record(&outcome);
        Ok(outcome)
    }

    fn announce(&mut self, intention: &IntentionEvent) -> anyhow::Result<()> {
        self.inner.announce(intention)?;
        self.board.borrow_mut().drawn = Some(intention.task);
        Ok(())
    }

    fn tasks(&self) -> Vec<Task> {
        self.inner.tasks()
    }
}

/// The terminal in raw mode on the alternate screen, restored when dropped (also on errors and
/// panics that unwind).
pub struct Screen {
    _private: (),
}

impl Screen {
    /// Takes over the terminal; fails with a clear error when stdin or stdout is not one.
    pub fn enter() -> anyhow::Result<Screen> {
        require_terminal()?;
        terminal::enable_raw_mode().context("cannot put the terminal into raw mode")?;
        let screen = Screen { _private: () };
        execute!(std::io::stdout(), terminal::EnterAlternateScreen, cursor::Hide, terminal::Clear(terminal::ClearType::All))
            .context("cannot switch to the alternate screen")?;
        Ok(screen)
    }

    /// Draws the lines from the top-left corner, clearing what was there.
    pub fn draw(&self, lines: &[String]) -> std::io::Result<()> {
        let mut out = std::io::stdout().lock();
        for (row, line) in lines.iter().enumerate() {
            queue!(out, cursor::MoveTo(0, row as u16), style::Print(line), terminal::Clear(terminal::ClearType::UntilNewLine))?;
        }
        queue!(out, cursor::MoveTo(0, lines.len() as u16), terminal::Clear(terminal::ClearType::FromCursorDown))?;
        out.flush()
    }
}

impl Drop for Screen {
    fn drop(&mut self) {
        let _ = execute!(std::io::stdout(), cursor::Show, terminal::LeaveAlternateScreen);
        let _ = terminal::disable_raw_mode();
    }
}

/// Fails unless both stdin (the keys) and stdout (the screen) are terminals.
pub fn require_terminal() -> anyhow::Result<()> {
    if !std::io::stdin().is_terminal() {
        bail!(
            "keyboard teleop needs an interactive terminal, but stdin is not a terminal (run it in a terminal or a tmux session, without redirecting stdin)"
        );
    }
    if !std::io::stdout().is_terminal() {
        bail!("keyboard teleop draws on the terminal, but stdout is not a terminal (do not redirect or pipe stdout)");
    }
    Ok(())
}

/// The person at the keyboard, as a [`Demonstrator`]: real-time 20 Hz steps, keys read during
/// each control period.
pub struct KeyboardDemonstrator {
    board: Rc<RefCell<Board>>,
    screen: Screen,
    keys: KeyQueue,
    quit: bool,
    stop: std::sync::Arc<AtomicBool>,
    ready_pause: Duration,
    last_tick: Instant,
    episode_seen: u64,
}

impl KeyboardDemonstrator {
    fn new(board: Rc<RefCell<Board>>, screen: Screen, stop: std::sync::Arc<AtomicBool>, ready_pause: Duration) -> KeyboardDemonstrator {
        KeyboardDemonstrator {
            board,
            screen,
            keys: KeyQueue::new(),
            quit: false,
            stop,
            ready_pause,
            last_tick: Instant::now(),
            episode_seen: 0,
        }
    }

    fn draw(&self) {
        let lines = self.board.borrow().render();
        // A failed draw (e.g. the terminal went away) must not lose the recording.
        let _ = self.screen.draw(&lines);
    }

    /// Reads keys until `deadline`; motion keys are applied only when `apply` holds.
    fn read_keys_until(&mut self, deadline: Instant, apply: bool) {
        loop {
            let wait = deadline.saturating_duration_since(Instant::now());
            match event::poll(wait) {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => {
                    // Without a keyboard there is no demonstrator: stop cleanly.
                    log::error!("reading the keyboard failed: {e}; stopping");
                    self.quit = true;
                    break;
                }
            }
            match event::read() {
                Ok(Event::Key(key)) if key.kind != KeyEventKind::Release => {
                    if let Some(action) = key_action(&key) {
                        if action == KeyAction::Quit {
                            self.quit = true;
                        } else if apply {
                            self.keys.press(action);
                        }
                    }
                }
                Ok(Event::Resize(..)) => {
                    let _ = execute!(std::io::stdout(), terminal::Clear(terminal::ClearType::All));
                    self.draw();
                }
                Ok(_) => {}
                Err(e) => {
                    log::error!("reading the keyboard failed: {e}; stopping");
                    self.quit = true;
                }
            }
            if self.quit || Instant::now() >= deadline {
                break;
            }
        }
    }
}

impl Demonstrator for KeyboardDemonstrator {
    fn begin(&mut self, task: Task, obs: &[f32; OBS_DIM]) {
        let episodes = self.board.borrow().episodes;
        let first_of_episode = episodes != self.episode_seen;
        {
            let mut board = self.board.borrow_mut();
            board.prompt = Some(task);
            board.observation = *obs;
            if first_of_episode {
                let reference = board.protocol == "reference";
                board.warmup = match board.drawn {
                    Some(drawn) if reference => warmup(board.main, drawn, task),
                    _ => None,
                };
            }
        }
        if first_of_episode {
            // A reset: the gripper is open again and nothing is queued; give the person a moment.
            self.episode_seen = episodes;
            self.keys = KeyQueue::new();
            self.board.borrow_mut().action = [0.0, 0.0, 0.0, -1.0];
            let start = Instant::now();
            while !self.quit && !self.stop.load(Ordering::Relaxed) {
                let left = self.ready_pause.saturating_sub(start.elapsed());
                if left.is_zero() {
                    break;
                }
                self.board.borrow_mut().notice = format!("GET READY: {} in {:.1} s", task.name(), left.as_secs_f32());
                self.draw();
                self.read_keys_until(Instant::now() + left.min(Duration::from_millis(100)), false);
            }
            self.board.borrow_mut().notice = "GO".into();
        } else {
            self.board.borrow_mut().notice = format!("NOW: {}", task.name());
        }
        self.draw();
        self.last_tick = Instant::now();
    }

    fn act(&mut self, _task: Task, _obs: &[f32; OBS_DIM]) -> [f32; 4] {
        // The keys pressed during this control period decide the step at its end; a late
        // period (a loaded machine) does not make the next one shorter.
        let deadline = self.last_tick + TELEOP_PERIOD;
        self.read_keys_until(deadline, true);
        self.last_tick = Instant::now().max(deadline);
        let action = self.keys.next_action();
        self.board.borrow_mut().action = action;
        self.draw();
        action
    }

    fn source(&self) -> String {
        TELEOP_SOURCE.to_string()
    }

    fn stop_requested(&self) -> bool {
        self.quit || self.stop.load(Ordering::Relaxed)
    }
}

/// The tasks the guide prompts: `requested` (validated against the main task's task list, in
/// that list's order), or the whole list when `requested` is empty.
pub fn prompted_tasks(main: Task, requested: &[Task]) -> anyhow::Result<Vec<Task>> {
    let list = lfgp_sim::tasks::task_list(main);
    if let Some(bad) = requested.iter().find(|t| !list.contains(t)) {
        let names: Vec<&str> = list.iter().map(|t| t.name()).collect();
        bail!("task '{}' is not in the task list of main task {} ({})", bad.name(), main.name(), names.join(", "));
    }
    let mut tasks: Vec<Task> = list.into_iter().filter(|t| requested.is_empty() || requested.contains(t)).collect();
    tasks.dedup();
    Ok(tasks)
}

/// What the previous episode did, in words, from the guide's progress before and after it.
fn episode_result(board: &Board, before: &Progress, after: &Progress, tasks: &[Task], stopped: bool) -> String {
    let episode = board.episodes.saturating_sub(1);
    let Some(task) = board.drawn else { return format!("ep {episode} not started") };
    let index = tasks.iter().position(|t| *t == task);
    let pairs = |p: &Progress| index.and_then(|i| p.pairs.get(i)).map_or(0, |(r, e)| r + e);
    let gained = pairs(after).saturating_sub(pairs(before));
    if after.kept > before.kept {
        let what = if board.protocol == "reference" { "SUCCESS" } else { "done" };
        format!("ep {episode} {what}, kept {gained} pairs")
    } else if stopped {
        format!("ep {episode} stopped, not kept")
    } else if board.success_of(task) {
        format!("ep {episode} success, not kept (has its data)")
    } else {
        format!("ep {episode} FAILED, not kept")
    }
}

/// Runs guided play with the person at the keyboard over any environment, handing kept episodes
/// to `sink`, until the guide has its data, `max_episodes` episodes ran, the person quits, or
/// `stop` is set. The terminal is restored before returning.
pub fn run_session(
    guide: &mut Guide,
    protocol: &Protocol,
    main: Task,
    env: &mut dyn Environment,
    sink: &mut dyn Sink,
    max_episodes: u64,
    stop: std::sync::Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let prompted = guide.tasks().to_vec();
    let board = Rc::new(RefCell::new(Board::new(main, protocol, env.tasks(), &prompted)));
    let screen = Screen::enter()?;
    let mut person = KeyboardDemonstrator::new(board.clone(), screen, stop, READY_PAUSE);
    let mut scored = ScoredEnvironment { inner: env, board: board.clone() };
    while !guide.done() && guide.progress().episodes < max_episodes && !person.stop_requested() {
        let before = guide.progress().clone();
        guide.run_episode(&mut scored, &mut person, sink)?;
        let after = guide.progress().clone();
        {
            let mut b = board.borrow_mut();
            b.last_result = episode_result(&b, &before, &after, &prompted, person.stop_requested());
            b.kept_episodes = after.kept;
            for ((_, kept, _), pairs) in b.kept.iter_mut().zip(&after.pairs) {
                *kept = *pairs;
            }
            b.notice = format!("EPISODE OVER: {}", b.last_result);
        }
        // The episode's last state (its success, what was kept) stays on screen a moment
        // before the next reset clears it.
        if !person.stop_requested() {
            person.draw();
            person.read_keys_until(Instant::now() + RESULT_PAUSE, false);
        }
    }
    if guide.done() {
        board.borrow_mut().notice = "COLLECTION COMPLETE".into();
        person.draw();
        std::thread::sleep(Duration::from_millis(500));
    }
    Ok(())
}

/// One keyboard session of collection `c` prompting `prompted` over `env`, recording into
/// `sink`; the bag is finished with `finish` even when the session fails, so kept episodes
/// survive.
fn keyboard_collection<S: Sink>(
    c: &Collection,
    prompted: Vec<Task>,
    env: &mut dyn Environment,
    mut sink: S,
    finish: impl FnOnce(S) -> anyhow::Result<lfgp_bags::BagMetadata>,
) -> anyhow::Result<CollectionSummary> {
    let mut guide = Guide::new(c.main, prompted.clone(), c.protocol.clone(), c.seed);
    let start = Instant::now();
    let session = run_session(&mut guide, &c.protocol, c.main, env, &mut sink, c.max_episodes, c.stop.clone());
    let metadata = finish(sink);
    session?;
    let metadata = metadata?;
    Ok(CollectionSummary {
        progress: guide.progress().clone(),
        tasks: prompted,
        messages: metadata.message_count,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Keyboard teleop with the simulator in process: like [`lfgp_expert::collect::collect_with`] (the
/// bag written with `options`), with the person as the demonstrator and the guide prompting
/// `requested` tasks (all of the main task's list when empty). The bag is finished even when
/// the session fails, so kept episodes survive.
pub fn teleop(c: &Collection, options: WriterOptions, requested: &[Task]) -> anyhow::Result<CollectionSummary> {
    require_terminal()?;
    let prompted = prompted_tasks(c.main, requested)?;
    let env_tasks =
        if c.main == Task::UnstackStack { lfgp_sim::tasks::unstack_stack_expert_tasks() } else { lfgp_sim::tasks::task_list(c.main) };
    let cfg = lfgp_sim::EnvConfig { tasks: env_tasks.clone(), ..lfgp_sim::EnvConfig::default() };
    let mut env = PlayEnv::new(cfg, c.seed)?;
    let sink = BagSink::create_with(&c.out, c.main, prompted.clone(), env_tasks, c.protocol.name(), c.seed, "/lfgp", options)?;
    keyboard_collection(c, prompted, &mut env, sink, BagSink::finish)
}

/// Keyboard teleop against a live environment over DDS (`sim_node` or a robot driver, in the
/// namespace of `ros_args`): like [`crate::ros_env::collect_live`], with the person as the
/// demonstrator and the guide prompting `requested` tasks (all when empty). The bag records what
/// crossed the wire and is finished even when the session fails.
pub fn teleop_live(
    c: &Collection,
    options: WriterOptions,
    ros_args: lfgp_runtime::RosArgs,
    live: crate::ros_env::LiveOptions,
    requested: &[Task],
) -> anyhow::Result<CollectionSummary> {
    require_terminal()?;
    let prompted = prompted_tasks(c.main, requested)?;
    let (mut env, sink) = crate::ros_env::start_live_collection(c, options, ros_args, live, &prompted)?;
    keyboard_collection(c, prompted, &mut env, sink, crate::ros_env::WireSink::finish)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(code: KeyCode) -> KeyEvent {
        KeyEvent::new(code, KeyModifiers::NONE)
    }

    #[test]
    fn keys_map_to_axes_gripper_and_quit() {
        assert_eq!(key_action(&key(KeyCode::Char('d'))), Some(KeyAction::Move(0, 1)));
        assert_eq!(key_action(&key(KeyCode::Left)), Some(KeyAction::Move(0, -1)));
        assert_eq!(key_action(&key(KeyCode::Char('W'))), Some(KeyAction::Move(1, 1)));
        assert_eq!(key_action(&key(KeyCode::Down)), Some(KeyAction::Move(1, -1)));
        assert_eq!(key_action(&key(KeyCode::PageDown)), Some(KeyAction::Move(2, -1)));
        assert_eq!(key_action(&key(KeyCode::Char('r'))), Some(KeyAction::Move(2, 1)));
        assert_eq!(key_action(&key(KeyCode::Char(' '))), Some(KeyAction::ToggleGripper));
        assert_eq!(key_action(&key(KeyCode::Char('o'))), Some(KeyAction::OpenGripper));
        assert_eq!(key_action(&key(KeyCode::Char('c'))), Some(KeyAction::CloseGripper));
        assert_eq!(key_action(&key(KeyCode::Char('q'))), Some(KeyAction::Quit));
        assert_eq!(key_action(&key(KeyCode::Esc)), Some(KeyAction::Quit));
        assert_eq!(key_action(&KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL)), Some(KeyAction::Quit));
        assert_eq!(key_action(&KeyEvent::new(KeyCode::Char('d'), KeyModifiers::CONTROL)), None);
        assert_eq!(key_action(&key(KeyCode::Char('x'))), None);
    }

    #[test]
    fn presses_queue_one_step_each_up_to_the_cap() {
        let mut keys = KeyQueue::new();
        assert_eq!(keys.next_action(), [0.0, 0.0, 0.0, -1.0]);
        for _ in 0..5 {
            keys.press(KeyAction::Move(0, 1));
        }
        keys.press(KeyAction::Move(2, -1));
        assert_eq!(keys.next_action(), [1.0, 0.0, -1.0, -1.0]);
        assert_eq!(keys.next_action(), [1.0, 0.0, 0.0, -1.0]);
        assert_eq!(keys.next_action(), [1.0, 0.0, 0.0, -1.0]);
        // Five presses, but only MAX_QUEUED_STEPS steps: no long overshoot after a held key.
        assert_eq!(keys.next_action(), [0.0, 0.0, 0.0, -1.0]);
    }

    #[test]
    fn reversing_cancels_the_queue_and_gripper_keys_latch() {
        let mut keys = KeyQueue::new();
        keys.press(KeyAction::Move(1, 1));
        keys.press(KeyAction::Move(1, 1));
        keys.press(KeyAction::Move(1, -1));
        assert_eq!(keys.next_action()[1], -1.0);
        assert_eq!(keys.next_action()[1], 0.0);
        keys.press(KeyAction::ToggleGripper);
        assert!(keys.gripper_closed());
        assert_eq!(keys.next_action()[3], 1.0);
        assert_eq!(keys.next_action()[3], 1.0, "the gripper stays closed without further keys");
        keys.press(KeyAction::OpenGripper);
        assert_eq!(keys.next_action()[3], -1.0);
        keys.press(KeyAction::CloseGripper);
        keys.press(KeyAction::CloseGripper);
        assert!(keys.gripper_closed());
        assert!(keys.press(KeyAction::Quit));
    }

    #[test]
    fn warmups_follow_the_reference_prephases() {
        assert_eq!(warmup(Task::Stack, Task::CloseGripper, Task::Lift), Some(Warmup { task: Task::Lift, until: 15, kept: true }));
        assert_eq!(warmup(Task::Stack, Task::OpenGripper, Task::Stack), Some(Warmup { task: Task::Stack, until: 45, kept: false }));
        assert_eq!(warmup(Task::Insert, Task::OpenGripper, Task::Reach), Some(Warmup { task: Task::Reach, until: 70, kept: false }));
        assert_eq!(warmup(Task::Stack, Task::OpenGripper, Task::OpenGripper), None);
        assert_eq!(warmup(Task::Stack, Task::Lift, Task::Lift), None);
    }

    #[test]
    fn prompted_tasks_are_validated_against_the_task_list() {
        assert_eq!(prompted_tasks(Task::Stack, &[]).unwrap(), lfgp_sim::tasks::task_list(Task::Stack));
        assert_eq!(prompted_tasks(Task::Stack, &[Task::Reach, Task::CloseGripper]).unwrap(), vec![Task::CloseGripper, Task::Reach]);
        let err = prompted_tasks(Task::Stack, &[Task::Insert]).unwrap_err().to_string();
        assert!(err.contains("'insert'") && err.contains("stack"), "{err}");
    }

    #[test]
    fn the_screen_shows_prompt_clock_success_and_fits_80_by_24() {
        let protocol = Protocol::Reference { regular_pairs: 80, extra_final_pairs: 20 };
        let env_tasks = lfgp_sim::tasks::task_list(Task::Stack);
        let mut board = Board::new(Task::Stack, &protocol, env_tasks.clone(), &[Task::CloseGripper]);
        board.episodes = 3;
        board.step = 27;
        board.drawn = Some(Task::CloseGripper);
        board.prompt = Some(Task::Lift);
        board.warmup = warmup(Task::Stack, Task::CloseGripper, Task::Lift);
        board.success[1] = true;
        let lines = board.render();
        assert!(lines.len() <= 24, "{} rows", lines.len());
        assert!(lines.iter().all(|l| l.chars().count() <= 80), "{lines:#?}");
        let text = lines.join("\n");
        assert!(text.contains("PROMPT: LIFT"), "{text}");
        assert!(text.contains("clock: ep 2  step 27/90  1.35/4.50 s"), "{text}");
        assert!(text.contains("success: close_gripper YES"), "{text}");
        assert!(!text.contains("warm-up"), "the warm-up ended at step 15: {text}");
        board.step = 3;
        assert!(board.render().join("\n").contains("warm-up until step 15, then close_gripper"));
    }

    #[test]
    fn episode_results_say_what_was_kept() {
        let protocol = Protocol::Reference { regular_pairs: 80, extra_final_pairs: 20 };
        let tasks = vec![Task::CloseGripper];
        let mut board = Board::new(Task::Stack, &protocol, lfgp_sim::tasks::task_list(Task::Stack), &tasks);
        board.episodes = 1;
        board.drawn = Some(Task::CloseGripper);
        let before = Progress { pairs: vec![(0, 0)], ..Progress::default() };
        let after = Progress { kept: 1, pairs: vec![(34, 0)], ..Progress::default() };
        assert_eq!(episode_result(&board, &before, &after, &tasks, false), "ep 0 SUCCESS, kept 34 pairs");
        assert_eq!(episode_result(&board, &before, &before, &tasks, false), "ep 0 FAILED, not kept");
        assert_eq!(episode_result(&board, &before, &before, &tasks, true), "ep 0 stopped, not kept");
        board.success[1] = true;
        assert_eq!(episode_result(&board, &before, &before, &tasks, false), "ep 0 success, not kept (has its data)");
    }
}
