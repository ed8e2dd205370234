//! Keyboard teleoperation: a person at a terminal is the guide's demonstrator.
//!
//! The guide draws the tasks (uniformly, exactly as for the scripted experts) and runs the same
//! protocol; the terminal shows the prompted task, the episode clock, the drawn task's live
//! (latched) success, the scene from above, and after every episode whether it succeeded and what
//! was kept. Steps run at the teleop pace ([`DEFAULT_TELEOP_HZ`], `--teleop-hz`): each is still
//! one 20 Hz control step of the environment, only the wall-clock time between them is longer,
//! so the episode limits and the recorded simulation times are those of every other
//! demonstrator. Every key press of a motion key moves the tool one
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

mod board;
mod keyboard;
mod keys;
mod screen;

pub use board::*;
pub use keyboard::*;
pub use keys::*;
pub use screen::*;

/// The `Command.source` of teleop actions (`teleop:keyboard:<task>` in a pre-phase kept under
/// another task's label, as the guide writes it).
pub const TELEOP_SOURCE: &str = "teleop:keyboard";

/// Steps per wall-clock second at the keyboard by default: at the control rate (20 Hz) a 90-step
/// reach lasts 4.5 s, too short for a person to read the prompt and steer; at 5 Hz it lasts 18 s.
pub const DEFAULT_TELEOP_HZ: f64 = 5.0;

/// The wall-clock time between two teleop steps at `hz` steps per second: more than 0 and at most
/// the control rate (faster than real time no person can follow).
pub fn teleop_period(hz: f64) -> anyhow::Result<Duration> {
    let control_hz = lfgp_core::episode::CONTROL_HZ as f64;
    if !(hz.is_finite() && hz > 0.0 && hz <= control_hz) {
        bail!("--teleop-hz must be above 0 and at most the control rate {control_hz} Hz, not {hz}");
    }
    Ok(Duration::from_secs_f64(1.0 / hz))
}

/// Pause after every reset, before the first step, so the person can read the new prompt.
pub const READY_PAUSE: Duration = Duration::from_millis(1500);

/// Pause at the end of every episode, showing its final state and what was kept.
pub const RESULT_PAUSE: Duration = Duration::from_millis(1000);

/// Motion steps a key can queue per axis: bounds the overshoot after releasing a held key to
/// 0.15 s, while auto-repeat (typically 25–35 presses/s) keeps the queue from running dry.
pub const MAX_QUEUED_STEPS: i32 = 3;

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

/// Runs guided play with the person at the keyboard over any environment, one step every
/// `period` of wall-clock time ([`teleop_period`]), handing kept episodes to `sink`, until the
/// guide has its data, `max_episodes` episodes ran, the person quits, or `stop` is set. The
/// terminal is restored before returning.
#[allow(clippy::too_many_arguments)]
pub fn run_session(
    guide: &mut Guide,
    protocol: &Protocol,
    main: Task,
    env: &mut dyn Environment,
    sink: &mut dyn Sink,
    max_episodes: u64,
    stop: std::sync::Arc<AtomicBool>,
    period: Duration,
) -> anyhow::Result<()> {
    let prompted = guide.tasks().to_vec();
    let board = Rc::new(RefCell::new(Board::new(main, protocol, env.tasks(), &prompted, period)));
    let screen = Screen::enter()?;
    let mut person = KeyboardDemonstrator::new(board.clone(), screen, stop, READY_PAUSE, period);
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

/// One keyboard session of collection `c` prompting `prompted` over `env` at one step every
/// `period`, recording into `sink`; the bag is finished with `finish` even when the session
/// fails, so kept episodes survive.
fn keyboard_collection<S: Sink>(
    c: &Collection,
    prompted: Vec<Task>,
    env: &mut dyn Environment,
    mut sink: S,
    finish: impl FnOnce(S) -> anyhow::Result<lfgp_bags::BagMetadata>,
    period: Duration,
) -> anyhow::Result<CollectionSummary> {
    let mut guide = Guide::new(c.main, prompted.clone(), c.protocol.clone(), c.seed);
    let start = Instant::now();
    let session = run_session(&mut guide, &c.protocol, c.main, env, &mut sink, c.max_episodes, c.stop.clone(), period);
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
/// `requested` tasks (all of the main task's list when empty), one step every `period`. The bag
/// is finished even when the session fails, so kept episodes survive; its times are simulation
/// times (20 Hz), whatever the pace.
pub fn teleop(c: &Collection, options: WriterOptions, requested: &[Task], period: Duration) -> anyhow::Result<CollectionSummary> {
    require_terminal()?;
    let prompted = prompted_tasks(c.main, requested)?;
    let env_tasks =
        if c.main == Task::UnstackStack { lfgp_sim::tasks::unstack_stack_expert_tasks() } else { lfgp_sim::tasks::task_list(c.main) };
    let cfg = lfgp_sim::EnvConfig { tasks: env_tasks.clone(), ..lfgp_sim::EnvConfig::default() };
    let mut env = PlayEnv::new(cfg, c.seed)?;
    let sink = BagSink::create_with(&c.out, c.main, prompted.clone(), env_tasks, c.protocol.name(), c.seed, "/lfgp", options)?;
    let sink = if c.scene { sink } else { sink.without_scene() };
    keyboard_collection(c, prompted, &mut env, sink, BagSink::finish, period)
}

/// Keyboard teleop against a live environment over DDS (`sim_node` or a robot driver, in the
/// namespace of `ros_args`): like [`crate::ros_env::collect_live`], with the person as the
/// demonstrator and the guide prompting `requested` tasks (all when empty), one step every
/// `period`. The bag records what crossed the wire (log times when it arrived, header stamps
/// from the environment's clock) and is finished even when the session fails.
pub fn teleop_live(
    c: &Collection,
    options: WriterOptions,
    ros_args: lfgp_runtime::RosArgs,
    live: crate::ros_env::LiveOptions,
    requested: &[Task],
    period: Duration,
) -> anyhow::Result<CollectionSummary> {
    require_terminal()?;
    let prompted = prompted_tasks(c.main, requested)?;
    let (mut env, sink) = crate::ros_env::start_live_collection(c, options, ros_args, live, &prompted)?;
    keyboard_collection(c, prompted, &mut env, sink, crate::ros_env::WireSink::finish, period)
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
        let protocol = Protocol::Reference { regular_pairs: 80, extra_final_pairs: 20, main_task_pairs: None };
        let env_tasks = lfgp_sim::tasks::task_list(Task::Stack);
        let mut board =
            Board::new(Task::Stack, &protocol, env_tasks.clone(), &[Task::CloseGripper], teleop_period(DEFAULT_TELEOP_HZ).unwrap());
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
        // Wall-clock seconds at the default 5 steps per second.
        assert!(text.contains("clock: ep 2  step 27/90  5.4/18.0 s @5/s"), "{text}");
        assert!(text.contains("success: close_gripper YES"), "{text}");
        assert!(!text.contains("warm-up"), "the warm-up ended at step 15: {text}");
        board.step = 3;
        assert!(board.render().join("\n").contains("warm-up until step 15, then close_gripper"));
        // At the control rate the clock is real time; an uneven pace shows two decimals.
        board.period = teleop_period(20.0).unwrap();
        board.step = 4;
        assert!(board.render().join("\n").contains("step 4/90  0.2/4.5 s @20/s"));
        board.period = teleop_period(2.5).unwrap();
        assert!(board.render().join("\n").contains("@2.50/s"));
    }

    #[test]
    fn the_pace_is_above_zero_and_at_most_the_control_rate() {
        assert_eq!(teleop_period(DEFAULT_TELEOP_HZ).unwrap(), Duration::from_millis(200));
        assert_eq!(teleop_period(20.0).unwrap(), Duration::from_millis(50));
        for bad in [0.0, -1.0, 20.5, f64::NAN, f64::INFINITY] {
            let err = teleop_period(bad).unwrap_err().to_string();
            assert!(err.contains("--teleop-hz") && err.contains("20 Hz"), "{bad}: {err}");
        }
    }

    #[test]
    fn episode_results_say_what_was_kept() {
        let protocol = Protocol::Reference { regular_pairs: 80, extra_final_pairs: 20, main_task_pairs: None };
        let tasks = vec![Task::CloseGripper];
        let mut board =
            Board::new(Task::Stack, &protocol, lfgp_sim::tasks::task_list(Task::Stack), &tasks, teleop_period(DEFAULT_TELEOP_HZ).unwrap());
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
