//! Text in plotters' bitmaps. DejaVu Sans ships inside the binary (the `dejavu` crate), so
//! every PNG (model reports, wind maps, sweep heatmaps) renders the same on any machine, with
//! or without system fonts; a TrueType file may replace it.

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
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
    #[error("writing {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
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

/// An RGB bitmap of `size` (width, height) as PNG bytes. Maps are large flat areas and
/// smooth gradients: a filter chosen per row and the default deflate level make them about a
/// quarter of the encoder's defaults' size (the city's wind map 518 -> 119 KB) for some 15 ms
/// more.
pub fn encode_png(rgb: &[u8], size: (u32, u32)) -> Result<Vec<u8>, PlotError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    // Named: the encoder's own default is its fastest deflate, a third larger on these maps.
    encoder.set_compression(png::Compression::Default);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    encoder.write_header()?.write_image_data(rgb)?;
    Ok(out)
}

/// A bitmap of `size` (width, height) drawn by `draw`, as PNG bytes (by [`encode_png`]).
pub fn render_png<E: From<PlotError>>(
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), E>,
) -> Result<Vec<u8>, E> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(&root)?;
        root.present().map_err(PlotError::from)?;
    }
    Ok(encode_png(&rgb, size)?)
}

/// [`render_png`] written to `path` (plotters' own file encoder would bring the `image` crate
/// into the build).
pub fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), PlotError>,
) -> Result<(), PlotError> {
    std::fs::write(path, render_png(size, draw)?).map_err(|source| PlotError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// A round length near a fifth of `span_m`: 1, 2 or 5 times a power of ten, m.
pub fn scale_bar_length_m(span_m: f64) -> f64 {
    let target = span_m / 5.0;
    let mut decade = 10f64.powf(target.log10().floor());
    // log10 of a power of ten may come out just under the integer.
    if decade * 10.0 <= target {
        decade *= 10.0;
    }
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|k| k * decade)
        .find(|&l| l <= target)
        .unwrap_or(decade)
}

/// A scale bar in the bottom-left corner and a north arrow in the top-right one, each on a
/// white box so that they read over any colour. North is up in every map chart.
pub fn draw_map_furniture<DB: DrawingBackend>(chart: &EnuChart<'_, DB>) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let area = chart.plotting_area();
    let (x, y) = (area.get_x_range(), area.get_y_range());
    let (px_w, px_h) = area.dim_in_pixel();
    // Metres per pixel along each axis, so that the furniture has a fixed size on screen.
    let (mx, my) = (
        (x.end - x.start) / f64::from(px_w.max(1)),
        (y.end - y.start) / f64::from(px_h.max(1)),
    );
    let box_style = WHITE.mix(0.85).filled();
    let label_style =
        TextStyle::from(("sans-serif", 13).into_font()).pos(Pos::new(HPos::Center, VPos::Top));

    let length_m = scale_bar_length_m(x.end - x.start);
    let (x0, y0) = (x.start + 18.0 * mx, y.start + 14.0 * my);
    area.draw(&Rectangle::new(
        [
            (x0 - 8.0 * mx, y0 - 8.0 * my),
            (x0 + length_m + 8.0 * mx, y0 + 26.0 * my),
        ],
        box_style,
    ))?;
    area.draw(&PathElement::new(
        vec![
            (x0, y0 + 6.0 * my),
            (x0, y0),
            (x0 + length_m, y0),
            (x0 + length_m, y0 + 6.0 * my),
        ],
        BLACK.stroke_width(2),
    ))?;
    let label = if length_m >= 1000.0 {
        format!("{} km", length_m / 1000.0)
    } else {
        format!("{length_m} m")
    };
    area.draw(&Text::new(
        label,
        (x0 + length_m / 2.0, y0 + 22.0 * my),
        label_style.clone(),
    ))?;

    let (xn, yn) = (x.end - 24.0 * mx, y.end - 12.0 * my);
    area.draw(&Rectangle::new(
        [(xn - 14.0 * mx, yn), (xn + 14.0 * mx, yn - 62.0 * my)],
        box_style,
    ))?;
    area.draw(&Polygon::new(
        vec![
            (xn, yn - 4.0 * my),
            (xn - 8.0 * mx, yn - 24.0 * my),
            (xn + 8.0 * mx, yn - 24.0 * my),
        ],
        BLACK.filled(),
    ))?;
    area.draw(&PathElement::new(
        vec![(xn, yn - 24.0 * my), (xn, yn - 42.0 * my)],
        BLACK.stroke_width(3),
    ))?;
    area.draw(&Text::new("N", (xn, yn - 44.0 * my), label_style))?;
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A chart drawn by `write_png` reads back as a PNG of its size, with the drawing in it.
    #[test]
    fn write_png_writes_what_was_drawn() {
        let path = std::env::temp_dir().join(format!("flightrisk-plot-{}.png", std::process::id()));
        write_png(&path, (120, 80), |root| {
            root.fill(&WHITE)?;
            root.draw(&Rectangle::new([(10, 10), (50, 40)], RED.filled()))?;
            Ok(())
        })
        .unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut rgb = vec![0; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut rgb).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!((frame.width, frame.height), (120, 80));
        let pixel = |x: usize, y: usize| &rgb[3 * (y * 120 + x)..3 * (y * 120 + x) + 3];
        assert_eq!(pixel(30, 25), [255, 0, 0], "inside the rectangle");
        assert_eq!(pixel(100, 70), [255, 255, 255], "outside it");
        let e = write_png(Path::new("/nonexistent-dir/x.png"), (4, 4), |_| Ok(())).unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x.png"), "{e}");
    }

    /// The bar is a round length, at most a fifth of the span and more than a twelfth of it.
    #[test]
    fn scale_bars_are_round_lengths_near_a_fifth_of_the_span() {
        for (span_m, bar_m) in [
            (200.0, 20.0),
            (300.0, 50.0),
            (1600.0, 200.0),
            (440.0, 50.0),
            (10.0, 2.0),
            (4999.0, 500.0),
            (5000.0, 1000.0),
        ] {
            assert_eq!(scale_bar_length_m(span_m), bar_m, "span {span_m} m");
        }
        for k in 1..2000 {
            let span_m = f64::from(k) * 3.7;
            let bar_m = scale_bar_length_m(span_m);
            assert!(
                bar_m <= span_m / 5.0 && bar_m > span_m / 12.5,
                "{span_m} m: {bar_m} m"
            );
        }
    }
}
