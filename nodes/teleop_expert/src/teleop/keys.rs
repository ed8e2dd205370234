//! Keys: which key does what, and the queue of motion steps the presses add up to (terminals
//! report presses only, no releases).

use super::*;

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
