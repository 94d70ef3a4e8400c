//! What the plots share: the embedded font, the method colours, and writing a PNG
//! atomically.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::style::{FontStyle, RGBColor};

/// DejaVu Sans, embedded so that text needs no system font libraries.
const FONT: &[u8] = include_bytes!("DejaVuSans.ttf");

/// Registers the embedded font as `sans-serif` (idempotent). Drawing text without
/// a registered font would panic inside plotters, so every plot calls this first.
pub fn register_font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok =
        *DONE.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded font could not be loaded"))
    }
}

/// The colour of method number `i` (matplotlib's tab10, repeating).
pub fn colour(i: usize) -> RGBColor {
    const TAB10: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = TAB10[i % TAB10.len()];
    RGBColor(r, g, b)
}

/// A plotters error as an anyhow error.
pub fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e}")
}

/// Draws into a temporary PNG beside `path` with `draw`, then renames it over
/// `path`, so a reader never sees a half-written image.
pub fn write_png(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    // The backend picks the format from the extension: the temporary file ends in `.png`.
    crate::fsutil::write_with(path, ".png", |tmp| {
        draw(tmp).with_context(|| format!("plotting {}", path.display()))
    })
}

/// `[lo, hi]` widened by 5 % on each side (and made non-empty).
pub fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let pad = ((hi - lo) * 0.05).max(1e-9 * hi.abs().max(1.0)).max(1e-6);
    (lo - pad, hi + pad)
}
