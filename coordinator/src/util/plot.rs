//! Plot fonts: plotters' pure-Rust text renderer needs a TrueType font registered once.

use plotters::prelude::*;
use std::path::PathBuf;

/// Font files tried in order (the DejaVu fonts Debian ships); `VFAUG_FONT` overrides.
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers a TrueType font as plotters' "sans-serif" (its pure-Rust text renderer needs one).
pub fn register_font() -> crate::Result<()> {
    let candidates: Vec<PathBuf> = std::env::var_os("VFAUG_FONT")
        .map(PathBuf::from)
        .into_iter()
        .chain(FONT_PATHS.iter().map(PathBuf::from))
        .collect();
    for p in &candidates {
        if let Ok(bytes) = std::fs::read(p) {
            // plotters keeps fonts for the life of the process.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return Ok(());
            }
        }
    }
    crate::bail!(
        "no usable TrueType font for plot labels (tried {}); install fonts-dejavu-core or set \
         VFAUG_FONT to a .ttf file",
        candidates
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )
}
