//! PNG plots of predicted against measured power over a flight (plotters, bitmap backend; text
//! text in the font [`crate::plotting::use_font`] registered).

use super::data::Flight;
use plotters::prelude::*;
use std::path::Path;

/// Measured and predicted power of one flight against time since its first row.
pub fn plot_power(path: &Path, f: &Flight, predicted_w: &[f64], title: &str) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let t0 = f.time_s[0];
    let t_end = f.time_s[f.time_s.len() - 1] - t0;
    let hi = f
        .power_w
        .iter()
        .chain(predicted_w)
        .copied()
        .fold(0.0, f64::max)
        * 1.05;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, 0.0..hi)?;
    chart
        .configure_mesh()
        .x_desc("time since first row (s)")
        .y_desc("electrical power (W)")
        .label_style(("sans-serif", 15))
        .draw()?;
    let series = |p: &[f64]| {
        f.time_s
            .iter()
            .zip(p)
            .map(|(t, p)| (t - t0, *p))
            .collect::<Vec<_>>()
    };
    chart
        .draw_series(LineSeries::new(series(&f.power_w), &BLACK))?
        .label("measured")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .draw_series(LineSeries::new(series(predicted_w), &RED))?
        .label("predicted")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()?;
    root.present()?;
    Ok(())
}
