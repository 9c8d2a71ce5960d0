//! The sweep's CVaR map as a PNG: cells coloured by CVaR (green safe, red at the profile's
//! maximum), cells without data (outside the site's wind field) hatched grey, the contour at
//! the risk limit, buildings, goals and the take-off point.

use super::dto::{GoalStatus, SweepResult};
use super::geojson::contour_polygons;
use crate::plotting::PlotError;
use crate::site::Site;
use plotters::prelude::*;

/// The hatching of cells without data.
const NO_DATA: RGBColor = RGBColor(150, 150, 150);

/// Map area, px (square); the legend adds to the right.
const MAP_PX: u32 = 760;
const LEGEND_PX: u32 = 150;

/// Green (0) through yellow to red (1).
fn risk_colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64, u: f64| (a + (b - a) * u).round() as u8;
    if t < 0.5 {
        let u = t / 0.5;
        RGBColor(
            lerp(26.0, 250.0, u),
            lerp(150.0, 220.0, u),
            lerp(65.0, 60.0, u),
        )
    } else {
        let u = (t - 0.5) / 0.5;
        RGBColor(
            lerp(250.0, 200.0, u),
            lerp(220.0, 30.0, u),
            lerp(60.0, 40.0, u),
        )
    }
}

/// PNG bytes of the sweep's map over `site`.
pub fn sweep_png(result: &SweepResult, site: &Site) -> Result<Vec<u8>, PlotError> {
    crate::plotting::use_font(None)?;
    let (w, h) = (MAP_PX + LEGEND_PX, MAP_PX + 40);
    let mut rgb = vec![255u8; (w * h * 3) as usize];
    draw(&mut rgb, (w, h), result, site)?;
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header()?.write_image_data(&rgb)?;
    Ok(out)
}

fn draw(rgb: &mut [u8], size: (u32, u32), r: &SweepResult, site: &Site) -> Result<(), PlotError> {
    let root = BitMapBackend::with_buffer(rgb, size).into_drawing_area();
    root.fill(&WHITE)?;
    let (map_area, legend) = root.split_horizontally(MAP_PX);
    let m = &r.map;
    let (x0, y0) = (m.origin_m[0], m.origin_m[1]);
    let (x1, y1) = (x0 + m.nx as f64 * m.cell_m, y0 + m.ny as f64 * m.cell_m);
    let caption = format!(
        "{}: CVaR map, {} goals, {:.3} km² within CVaR {}",
        r.site,
        r.goals.len(),
        r.coverage_km2,
        r.risk_limit
    );
    let mut chart = crate::plotting::enu_chart(&map_area, &caption, x0..x1, y0..y1)?;
    let scale = r.max_risk.max(f64::MIN_POSITIVE);
    chart.draw_series((0..m.nx * m.ny).filter_map(|k| {
        let c = m.cvar[k]?;
        let (i, j) = (k % m.nx, k / m.nx);
        let (cx, cy) = (x0 + i as f64 * m.cell_m, y0 + j as f64 * m.cell_m);
        Some(Rectangle::new(
            [(cx, cy), (cx + m.cell_m, cy + m.cell_m)],
            risk_colour(c / scale).filled(),
        ))
    }))?;
    // No data inside the disc (outside the site's wind field): hatched, not coloured.
    let disc = |i: usize, j: usize| {
        let c = m.cell_centre(i, j);
        (c[0] - r.takeoff_m[0]).hypot(c[1] - r.takeoff_m[1]) <= r.radius_m
    };
    chart.draw_series((0..m.nx * m.ny).filter_map(|k| {
        let (i, j) = (k % m.nx, k / m.nx);
        if m.cvar[k].is_some() || !disc(i, j) {
            return None;
        }
        let (cx, cy) = (x0 + i as f64 * m.cell_m, y0 + j as f64 * m.cell_m);
        Some(PathElement::new(
            vec![(cx, cy), (cx + m.cell_m, cy + m.cell_m)],
            NO_DATA.stroke_width(1),
        ))
    }))?;
    for b in &site.buildings {
        let pts = clip_to_box(&b.footprint_m, [x0, y0], [x1, y1]);
        if pts.len() < 3 {
            continue;
        }
        chart.draw_series(std::iter::once(Polygon::new(
            pts.clone(),
            RGBColor(110, 110, 120).filled(),
        )))?;
        let mut ring = pts;
        ring.push(ring[0]);
        chart.draw_series(std::iter::once(PathElement::new(
            ring,
            BLACK.stroke_width(1),
        )))?;
    }
    for polygon in contour_polygons(m, r.risk_limit) {
        for ring in polygon {
            let pts: Vec<(f64, f64)> = ring.iter().map(|p| (p[0], p[1])).collect();
            chart.draw_series(std::iter::once(PathElement::new(pts, BLUE.stroke_width(2))))?;
        }
    }
    chart.draw_series(r.goals.iter().map(|g| {
        let style = match g.status {
            GoalStatus::Assessed => BLACK.filled(),
            _ => RGBColor(90, 0, 90).stroke_width(1),
        };
        Circle::new((g.east_m, g.north_m), 2, style)
    }))?;
    let t = (r.takeoff_m[0], r.takeoff_m[1]);
    chart.draw_series(std::iter::once(TriangleMarker::new(t, 9, BLUE.filled())))?;
    chart.draw_series(std::iter::once(Text::new(
        "take-off",
        (t.0 + m.cell_m, t.1),
        ("sans-serif", 14).into_font().color(&BLUE),
    )))?;
    draw_legend(&legend, r)?;
    root.present()?;
    Ok(())
}

/// The part of a polygon inside an axis-aligned box (Sutherland-Hodgman; the box is convex, so
/// one pass per edge is exact). Plotters draws shapes past the plotting area, over the axes.
fn clip_to_box(polygon: &[[f64; 2]], lo: [f64; 2], hi: [f64; 2]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = polygon.iter().map(|p| (p[0], p[1])).collect();
    // (axis, bound, keep the side above the bound)
    for (axis, bound, above) in [
        (0, lo[0], true),
        (0, hi[0], false),
        (1, lo[1], true),
        (1, hi[1], false),
    ] {
        let coord = |p: (f64, f64)| if axis == 0 { p.0 } else { p.1 };
        let keep = |p: (f64, f64)| (coord(p) >= bound) == above || coord(p) == bound;
        let mut out = Vec::with_capacity(pts.len() + 2);
        for (i, &p) in pts.iter().enumerate() {
            let q = pts[(i + 1) % pts.len()];
            if keep(p) {
                out.push(p);
            }
            if keep(p) != keep(q) {
                let t = (bound - coord(p)) / (coord(q) - coord(p));
                out.push((p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1)));
            }
        }
        pts = out;
        if pts.is_empty() {
            break;
        }
    }
    pts
}

/// Colour bar from 0 to the maximum risk, with the risk limit marked.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    r: &SweepResult,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let (top, bottom, left, width) = (60i32, MAP_PX as i32 - 60, 20i32, 26i32);
    area.draw(&Text::new("CVaR", (left, top - 30), ("sans-serif", 15)))?;
    let span = (bottom - top) as f64;
    for y in top..bottom {
        let t = (bottom - y) as f64 / span;
        area.draw(&Rectangle::new(
            [(left, y), (left + width, y + 1)],
            risk_colour(t).filled(),
        ))?;
    }
    let label_at =
        |v: f64| bottom - ((v / r.max_risk.max(f64::MIN_POSITIVE)) * span).round() as i32;
    for k in 0..=4 {
        let v = r.max_risk * k as f64 / 4.0;
        let y = label_at(v);
        area.draw(&Text::new(
            format!("{v:.2}"),
            (left + width + 6, y - 7),
            ("sans-serif", 13),
        ))?;
    }
    let y = label_at(r.risk_limit.min(r.max_risk));
    area.draw(&PathElement::new(
        vec![(left - 4, y), (left + width + 4, y)],
        BLUE.stroke_width(2),
    ))?;
    area.draw(&Text::new(
        "limit",
        (left + width + 50, y - 7),
        ("sans-serif", 13).into_font().color(&BLUE),
    ))?;
    // The no-data swatch under the scale.
    let (sy, side) = (bottom + 24, 14i32);
    for d in (0..side).step_by(4) {
        for line in [
            vec![(left + d, sy + side), (left + side, sy + d)],
            vec![(left, sy + side - d), (left + side - d, sy)],
        ] {
            area.draw(&PathElement::new(line, NO_DATA.stroke_width(1)))?;
        }
    }
    area.draw(&Rectangle::new(
        [(left, sy), (left + side, sy + side)],
        NO_DATA.stroke_width(1),
    ))?;
    area.draw(&Text::new(
        "no data (outside",
        (left + side + 6, sy - 2),
        ("sans-serif", 12),
    ))?;
    area.draw(&Text::new(
        "the wind field)",
        (left + side + 6, sy + 11),
        ("sans-serif", 12),
    ))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprints_are_clipped_to_the_map() {
        let square = [[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]];
        let inside = clip_to_box(&square, [-10.0, -10.0], [10.0, 10.0]);
        assert_eq!(inside.len(), 4);
        let half = clip_to_box(&square, [0.0, -10.0], [10.0, 10.0]);
        assert!(half.iter().all(|p| p.0 >= 0.0), "{half:?}");
        let area: f64 = (0..half.len())
            .map(|i| {
                let (p, q) = (half[i], half[(i + 1) % half.len()]);
                p.0 * q.1 - q.0 * p.1
            })
            .sum::<f64>()
            / 2.0;
        assert!((area.abs() - 50.0).abs() < 1e-9, "{area}");
        assert!(clip_to_box(&square, [20.0, 20.0], [30.0, 30.0]).is_empty());
    }

    #[test]
    fn colours_run_from_green_to_red() {
        let (g, r) = (risk_colour(0.0), risk_colour(1.0));
        assert!(g.1 > g.0 && r.0 > r.1, "{g:?} {r:?}");
        assert_eq!(risk_colour(-1.0), g);
        assert_eq!(risk_colour(2.0), r);
    }
}
