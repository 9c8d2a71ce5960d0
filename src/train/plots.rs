//! PNG plots of predicted against measured power over a flight (plotters, bitmap backend; text
//! text in the font [`crate::plotting::use_font`] registered).

use super::data::Flight;
use plotters::prelude::*;
use std::path::Path;

/// One line of a power chart: time since its own start, s, and power, W.
pub struct PowerTrace<'a> {
    pub label: &'a str,
    pub colour: RGBColor,
    pub time_s: &'a [f64],
    pub power_w: &'a [f64],
}

/// Measured and predicted power of one flight against time since its first row.
pub fn plot_power(path: &Path, f: &Flight, predicted_w: &[f64], title: &str) -> anyhow::Result<()> {
    let t: Vec<f64> = f.time_s.iter().map(|t| t - f.time_s[0]).collect();
    plot_power_traces(
        path,
        title,
        "time since first row (s)",
        &[
            PowerTrace {
                label: "measured",
                colour: BLACK,
                time_s: &t,
                power_w: &f.power_w,
            },
            PowerTrace {
                label: "predicted",
                colour: RED,
                time_s: &t,
                power_w: predicted_w,
            },
        ],
    )
}

/// Power traces on one time axis, each from its own start (a simulated flight need not last
/// as long as the measured one).
pub fn plot_power_traces(
    path: &Path,
    title: &str,
    x_desc: &str,
    traces: &[PowerTrace],
) -> anyhow::Result<()> {
    crate::plotting::write_png(path, (1200, 500), |root| {
        root.fill(&WHITE)?;
        let t_end = traces
            .iter()
            .filter_map(|t| t.time_s.last())
            .copied()
            .fold(1.0, f64::max);
        let hi = traces
            .iter()
            .flat_map(|t| t.power_w)
            .copied()
            .fold(0.0, f64::max)
            * 1.05;
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, 0.0..hi.max(1.0))?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("electrical power (W)")
            .label_style(("sans-serif", 15))
            .draw()?;
        for t in traces {
            let colour = t.colour;
            chart
                .draw_series(LineSeries::new(
                    t.time_s.iter().copied().zip(t.power_w.iter().copied()),
                    &colour,
                ))?
                .label(t.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()?;
        Ok(())
    })?;
    Ok(())
}
