//! The font of the report figures, embedded in the binary.
//!
//! `plotters`' default `ttf` feature finds fonts through font-kit and fontconfig, which a
//! fresh CI machine or a container may not have; the figures would then fail to draw, or
//! draw without text. With the `ab_glyph` feature `plotters` has no fonts at all until one
//! is registered, so this module registers Noto Sans Regular, shipped as bytes by the
//! `ttf-noto-sans` crate (crate code MIT OR Apache-2.0; the font itself Apache-2.0, see
//! that crate's `assets/LICENSE-2.0.txt`), under the family names `plotters` uses by
//! default (`sans-serif`) and the ones this module's callers may ask for.
//!
//! # Known limitations
//! - One face only: bold and italic requests fall back to the regular face.
//! - Letter spacing is uneven by up to about a pixel: `plotters` 0.3.7's `ab_glyph`
//!   renderer places each glyph's bounding box at the pen position, dropping the glyph's
//!   left side bearing and sub-pixel offset (`pressu re` at 18 px). Text stays legible;
//!   a fix belongs upstream.
//! - Registration is process-global (that is how `plotters` keeps fonts); it happens
//!   once, on first use, and is safe to call from several threads.

use std::sync::OnceLock;

use plotters::style::{FontStyle, register_font};

use super::ReportError;

/// The family name every report figure uses for its text.
pub const FAMILY: &str = "sans-serif";

/// Family names registered with the embedded face: the generic ones `plotters` falls back
/// to (`FontFamily::SansSerif`, `Serif`, `Monospace`), so that no text style in a figure
/// can ask for a family that is not there.
const FAMILIES: [&str; 3] = ["sans-serif", "serif", "monospace"];

/// The embedded TrueType bytes (Noto Sans Regular, Apache-2.0).
pub const NOTO_SANS_REGULAR: &[u8] = ttf_noto_sans::REGULAR;

/// Registers the embedded font with `plotters`, once per process.
///
/// Every function in [`super::plot`] calls this first; call it yourself only when drawing
/// with `plotters` outside this module.
pub fn ensure_registered() -> Result<(), ReportError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        FAMILIES.iter().all(|family| {
            [FontStyle::Normal, FontStyle::Bold]
                .into_iter()
                .all(|style| register_font(family, style, NOTO_SANS_REGULAR).is_ok())
        })
    });
    if ok {
        Ok(())
    } else {
        Err(ReportError::InvalidFont)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_font_registers_and_is_a_truetype_file() {
        // TrueType fonts start with the sfnt version 0x00010000.
        assert_eq!(&NOTO_SANS_REGULAR[..4], &[0, 1, 0, 0]);
        ensure_registered().expect("embedded font registers");
        // A second call is a no-op.
        ensure_registered().expect("second registration");
    }
}
