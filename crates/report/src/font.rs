//! The embedded DejaVu Sans every picture uses, so drawing needs no fonts installed.

use plotters::style::FontStyle;
use std::sync::OnceLock;

/// The family name pictures ask plotters for.
pub const FONT: &str = "sans-serif";

const FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the embedded font with plotters (once per process).
pub fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok { Ok(()) } else { Err("the embedded font assets/DejaVuSans.ttf could not be loaded".into()) }
}
