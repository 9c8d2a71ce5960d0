//! PNG map of a site's horizontal wind at one height for one inlet direction: speed on
//! viridis (perceptually uniform, colour-blind safe), arrows every few nodes, buildings filled
//! grey (their interiors are no wind, not calm air), a scale bar and a north arrow (plotters;
//! text needs a registered font, see [`crate::plotting::use_font`]).

use crate::geometry::planar::point_in_polygon;
use crate::math::Vec3;
use crate::site::Site;
use crate::wind::{InletCondition, WindField};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
use std::path::Path;

/// Buildings at least as tall as the map's height, filled.
const BUILDING: RGBColor = RGBColor(150, 150, 155);

/// Writes [`wind_png`] to `path`.
pub fn plot_wind(path: &Path, site: &Site, from_deg: f64, height_m: f64) -> anyhow::Result<()> {
    std::fs::write(path, wind_png(site, from_deg, height_m)?)?;
    Ok(())
}

/// PNG of the wind of `site` for an inlet from `from_deg` at its reference speed, at
/// `height_m`.
pub fn wind_png(site: &Site, from_deg: f64, height_m: f64) -> anyhow::Result<Vec<u8>> {
    let (lo, hi) = site.bounds_m();
    let (w, h) = (hi.x - lo.x, hi.y - lo.y);
    let px = 900u32;
    let py = ((px as f64) * h / w).round() as u32 + 60;
    let size = (px + 140, py);
    crate::plotting::render_png(size, |root| draw(root, px, site, from_deg, height_m))
}

fn draw(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    px: u32,
    site: &Site,
    from_deg: f64,
    height_m: f64,
) -> anyhow::Result<()> {
    let (lo, hi) = site.bounds_m();
    let w = hi.x - lo.x;
    let h = hi.y - lo.y;
    root.fill(&WHITE)?;
    let (map, legend) = root.split_horizontally(px);
    let field = site.field.at_inlet(InletCondition {
        direction_from_deg: from_deg,
        speed_mps: site.field.reference_speed_mps(),
    });
    let n = 120usize;
    let cell = w / n as f64;
    let rows = (h / cell).ceil() as usize;
    // Inside a building at least as tall as the map's height there is no air: those samples
    // get no arrow, and the building is drawn over them.
    let in_building = |p: &Vec3| {
        site.buildings
            .iter()
            .any(|b| b.height_m >= p.z && point_in_polygon([p.x, p.y], &b.footprint_m))
    };
    let mut speeds = Vec::new();
    for j in 0..rows {
        for i in 0..n {
            let p = Vec3::new(
                lo.x + (i as f64 + 0.5) * cell,
                lo.y + (j as f64 + 0.5) * cell,
                height_m,
            );
            speeds.push(((i, j), p, field.velocity_at(&p)));
        }
    }
    let vmax = speeds
        .iter()
        .map(|(_, _, v)| v.xy().norm())
        .fold(0.0, f64::max)
        .max(1e-6);
    let caption = format!(
        "{}: wind from {from_deg:.0} deg at {} m/s inlet, {height_m} m above ground",
        site.name,
        site.field.reference_speed_mps()
    );
    let mut chart = crate::plotting::enu_chart(&map, &caption, lo.x..hi.x, lo.y..hi.y)?;
    let colour = |s: f64| ViridisRGB.get_color((s / vmax).clamp(0.0, 1.0) as f32);
    chart.draw_series(speeds.iter().map(|(_, p, v)| {
        Rectangle::new(
            [
                (p.x - cell / 2.0, p.y - cell / 2.0),
                (p.x + cell / 2.0, p.y + cell / 2.0),
            ],
            colour(v.xy().norm()).filled(),
        )
    }))?;
    let step = 6;
    for &((i, j), p, v) in &speeds {
        if i % step != step / 2 || j % step != step / 2 || v.xy().norm() < 1e-6 || in_building(&p) {
            continue;
        }
        let tip = (
            p.x + v.x / vmax * cell * step as f64 * 0.8,
            p.y + v.y / vmax * cell * step as f64 * 0.8,
        );
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(p.x, p.y), tip],
            BLACK,
        )))?;
        chart.draw_series(std::iter::once(Circle::new(tip, 2, BLACK.filled())))?;
    }
    for b in &site.buildings {
        let mut ring: Vec<(f64, f64)> = b.footprint_m.iter().map(|p| (p[0], p[1])).collect();
        // A building lower than the map's height is outlined only: there is wind over it.
        if b.height_m >= height_m {
            chart.draw_series(std::iter::once(Polygon::new(
                ring.clone(),
                BUILDING.filled(),
            )))?;
        }
        ring.push(ring[0]);
        chart.draw_series(std::iter::once(PathElement::new(
            ring,
            BLACK.stroke_width(1),
        )))?;
    }
    crate::plotting::draw_map_furniture(&chart)?;
    // Colour bar.
    let bar = ChartBuilder::on(&legend)
        .margin(20)
        .y_label_area_size(45)
        .caption("m/s", ("sans-serif", 14))
        .build_cartesian_2d(0.0..1.0, 0.0..vmax)?;
    let mut bar = bar;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .label_style(("sans-serif", 12))
        .draw()?;
    bar.draw_series((0..100).map(|k| {
        let s = vmax * k as f64 / 100.0;
        Rectangle::new([(0.0, s), (1.0, s + vmax / 100.0)], colour(s).filled())
    }))?;
    Ok(())
}
