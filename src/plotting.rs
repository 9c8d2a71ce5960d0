//! Text in plotters' bitmaps. DejaVu Sans ships inside the binary (the `dejavu` crate), so
//! every PNG (model reports, wind maps, sweep heatmaps) renders the same on any machine, with
//! or without system fonts; a TrueType file may replace it.

use plotters::style::{FontStyle, register_font};
use std::path::Path;
use std::sync::Once;

/// Registers the font plotters draws "sans-serif" text with: the file at `path`, or the
/// embedded DejaVu Sans. Call before plotting; calling again with `None` is free.
pub fn use_font(path: Option<&Path>) -> anyhow::Result<()> {
    let Some(path) = path else {
        static EMBEDDED: Once = Once::new();
        EMBEDDED.call_once(|| {
            // The embedded font is known good; registration cannot fail on it.
            let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
        });
        return Ok(());
    };
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("font {}: {e}", path.display()))?;
    register_font(
        "sans-serif",
        FontStyle::Normal,
        Box::leak(bytes.into_boxed_slice()),
    )
    .map_err(|_| anyhow::anyhow!("font {} is not a usable TrueType font", path.display()))
}
