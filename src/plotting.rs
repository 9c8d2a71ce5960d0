//! Text in plotters' bitmaps. DejaVu Sans ships inside the binary (the `dejavu` crate), so
//! every PNG (model reports, wind maps, sweep heatmaps) renders the same on any machine, with
//! or without system fonts; a TrueType file may replace it.

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use std::ops::Range;
use std::path::Path;
use std::sync::Once;

/// Why a plot was not made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("font {path}: {reason}")]
    Font { path: String, reason: String },
    #[error("drawing: {0}")]
    Draw(String),
    #[error("PNG encoding: {0}")]
    Encode(#[from] png::EncodingError),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for PlotError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        PlotError::Draw(e.to_string())
    }
}

/// A chart over a site's horizontal ENU plane, metres.
pub type EnuChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The map charts share their frame: a caption, east and north axes in metres, no grid.
pub fn enu_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    east_m: Range<f64>,
    north_m: Range<f64>,
) -> Result<EnuChart<'a, DB>, PlotError>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 17))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(east_m, north_m)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .label_style(("sans-serif", 13))
        .draw()?;
    Ok(chart)
}

/// Registers the font plotters draws "sans-serif" text with: the file at `path`, or the
/// embedded DejaVu Sans. Call before plotting; calling again with `None` is free.
pub fn use_font(path: Option<&Path>) -> Result<(), PlotError> {
    let Some(path) = path else {
        static EMBEDDED: Once = Once::new();
        EMBEDDED.call_once(|| {
            // The embedded font is known good; registration cannot fail on it.
            let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
        });
        return Ok(());
    };
    let font_error = |reason: String| PlotError::Font {
        path: path.display().to_string(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| font_error(e.to_string()))?;
    register_font(
        "sans-serif",
        FontStyle::Normal,
        Box::leak(bytes.into_boxed_slice()),
    )
    .map_err(|_| font_error("not a usable TrueType font".into()))
}
