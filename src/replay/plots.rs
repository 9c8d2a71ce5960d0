//! The report's figures: one typical test flight's power, simulated against measured, and the
//! recovered triangles of route 5 on one map.

use super::reconstruct::ReconstructedRoute;
use crate::train::plots::{PowerTrace, plot_power_traces};
use plotters::prelude::*;
use std::path::Path;

/// Measured power of a flight (its rows' own times) against one simulated run.
pub fn plot_flight(
    path: &Path,
    title: &str,
    measured: (&[f64], &[f64]),
    simulated: (&[f64], &[f64]),
) -> anyhow::Result<()> {
    let t0 = measured.0.first().copied().unwrap_or(0.0);
    let t: Vec<f64> = measured.0.iter().map(|t| t - t0).collect();
    plot_power_traces(
        path,
        title,
        "time since the first processed row (s)",
        &[
            PowerTrace {
                label: "measured",
                colour: BLACK,
                time_s: &t,
                power_w: measured.1,
            },
            PowerTrace {
                label: "simulated (dji_waypoint)",
                colour: RED,
                time_s: simulated.0,
                power_w: simulated.1,
            },
        ],
    )
}

/// Every recovered route on one ENU map around the take-off point.
pub fn plot_routes(path: &Path, title: &str, routes: &[&ReconstructedRoute]) -> anyhow::Result<()> {
    let pts = || routes.iter().flat_map(|r| r.waypoints_m.iter());
    let (mut lo, mut hi) = ([-10.0f64, -10.0f64], [10.0f64, 10.0f64]);
    for p in pts() {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let pad = 15.0;
    let (w, h) = (hi[0] - lo[0] + 2.0 * pad, hi[1] - lo[1] + 2.0 * pad);
    let px = 800u32;
    let py = (px as f64 * h / w).round() as u32 + 40;
    crate::plotting::write_png(path, (px, py), |root| {
        root.fill(&WHITE)?;
        let mut chart = crate::plotting::enu_chart(
            root,
            title,
            lo[0] - pad..hi[0] + pad,
            lo[1] - pad..hi[1] + pad,
        )?;
        let line = BLUE.mix(0.25);
        for r in routes {
            chart.draw_series(LineSeries::new(
                r.waypoints_m.iter().map(|p| (p[0], p[1])),
                line.stroke_width(1),
            ))?;
        }
        chart.draw_series(std::iter::once(Circle::new((0.0, 0.0), 5, BLACK.filled())))?;
        chart.draw_series(std::iter::once(Text::new(
            "take-off",
            (4.0, -8.0),
            ("sans-serif", 14),
        )))?;
        Ok(())
    })?;
    Ok(())
}
