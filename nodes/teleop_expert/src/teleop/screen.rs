//! The terminal: raw mode and the alternate screen for the length of a session, restored however
//! it ends.

use super::*;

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
