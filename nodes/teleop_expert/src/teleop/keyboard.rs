//! The person at the keyboard as the guide's demonstrator: keys to actions at the teleop pace,
//! the board redrawn every step.

use super::*;

/// The person at the keyboard, as a [`Demonstrator`]: one step every `period` of wall-clock
/// time (the teleop pace), keys read during each period.
pub struct KeyboardDemonstrator {
    board: Rc<RefCell<Board>>,
    screen: Screen,
    keys: KeyQueue,
    quit: bool,
    stop: std::sync::Arc<AtomicBool>,
    ready_pause: Duration,
    period: Duration,
    last_tick: Instant,
    episode_seen: u64,
}

impl KeyboardDemonstrator {
    pub(super) fn new(
        board: Rc<RefCell<Board>>,
        screen: Screen,
        stop: std::sync::Arc<AtomicBool>,
        ready_pause: Duration,
        period: Duration,
    ) -> KeyboardDemonstrator {
        KeyboardDemonstrator {
            board,
            screen,
            keys: KeyQueue::new(),
            quit: false,
            stop,
            ready_pause,
            period,
            last_tick: Instant::now(),
            episode_seen: 0,
        }
    }

    pub(super) fn draw(&self) {
        let lines = self.board.borrow().render();
        // A failed draw (e.g. the terminal went away) must not lose the recording.
        let _ = self.screen.draw(&lines);
    }

    /// Reads keys until `deadline`; motion keys are applied only when `apply` holds.
    pub(super) fn read_keys_until(&mut self, deadline: Instant, apply: bool) {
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
        // The keys pressed during this period decide the step at its end; a late period (a
        // loaded machine) does not make the next one shorter.
        let deadline = self.last_tick + self.period;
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
