//! The sweep's CVaR map as a PNG: cells coloured by CVaR on a diverging, colour-blind-safe
//! scale centred on the risk limit (blue within it, red beyond, symmetric about it), cells without data (outside
//! the site's wind field) hatched grey, the contour at the risk limit, the sweep's radius,
//! buildings, goals and the take-off point, a scale bar and a north arrow, and a legend.

use super::dto::{CvarMap, GoalStatus, SweepResult};
use super::geojson::contour_polygons;
use crate::geometry::planar::clip_to_box;
use crate::plotting::{PlotError, draw_map_furniture};
use crate::site::Site;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::colors::colormaps::{ColorMap, DerivedColorMap};
use std::sync::LazyLock;

/// The hatching of cells without data.
const NO_DATA: RGBColor = RGBColor(150, 150, 150);
/// Buildings, filled.
const BUILDING: RGBColor = RGBColor(110, 110, 120);
/// Goals the planner or the site ruled out.
const NOT_ASSESSED: RGBColor = RGBColor(90, 0, 90);
/// The take-off marker.
const TAKEOFF: RGBColor = RGBColor(0, 0, 0);

/// Map area, px (square); the legend adds to the right.
const MAP_PX: u32 = 760;
const LEGEND_PX: u32 = 170;

/// ColorBrewer's RdBu (11 classes), blue first: diverging and colour-blind safe, its light
/// centre at the risk limit.
const DIVERGING: [RGBColor; 11] = [
    RGBColor(5, 48, 97),
    RGBColor(33, 102, 172),
    RGBColor(67, 147, 195),
    RGBColor(146, 197, 222),
    RGBColor(209, 229, 240),
    RGBColor(247, 247, 247),
    RGBColor(253, 219, 199),
    RGBColor(244, 165, 130),
    RGBColor(214, 96, 77),
    RGBColor(178, 24, 43),
    RGBColor(103, 0, 31),
];

/// [`DIVERGING`] at `t` in 0..1, interpolated (built once: the map and its bar ask per cell).
fn diverging(t: f64) -> RGBColor {
    static MAP: LazyLock<DerivedColorMap<RGBColor>> =
        LazyLock::new(|| DerivedColorMap::new(&DIVERGING));
    MAP.get_color(t as f32)
}

/// The colour scale: centred on the risk limit, as far to either side as the map's farthest
/// cell, so that equal CVaR steps are equal colour steps on both sides and the colour says
/// which side of the limit a cell is on.
#[derive(Debug, Clone, Copy)]
struct RiskScale {
    limit: f64,
    half_range: f64,
}

impl RiskScale {
    fn of(map: &CvarMap, limit: f64) -> Self {
        let farthest = map
            .cvar
            .iter()
            .flatten()
            .map(|c| (c - limit).abs())
            .fold(0.0, f64::max);
        Self {
            limit,
            half_range: farthest.max(1e-3 * limit.abs().max(1e-3)),
        }
    }

    /// Where a CVaR sits on the scale, 0..1 (the limit at 0.5).
    fn position(&self, cvar: f64) -> f64 {
        (0.5 + 0.5 * (cvar - self.limit) / self.half_range).clamp(0.0, 1.0)
    }

    fn colour(&self, cvar: f64) -> RGBColor {
        diverging(self.position(cvar))
    }
}

/// PNG bytes of the sweep's map over `site`.
pub fn sweep_png(result: &SweepResult, site: &Site) -> Result<Vec<u8>, PlotError> {
    crate::plotting::use_font(None)?;
    let (w, h) = (MAP_PX + LEGEND_PX, MAP_PX + 40);
    crate::plotting::render_png((w, h), |root| draw(root, result, site))
}

fn draw(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    r: &SweepResult,
    site: &Site,
) -> Result<(), PlotError> {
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
    let scale = RiskScale::of(m, r.risk_limit);
    chart.draw_series((0..m.nx * m.ny).filter_map(|k| {
        let c = m.cvar[k]?;
        let (i, j) = (k % m.nx, k / m.nx);
        let (cx, cy) = (x0 + i as f64 * m.cell_m, y0 + j as f64 * m.cell_m);
        Some(Rectangle::new(
            [(cx, cy), (cx + m.cell_m, cy + m.cell_m)],
            scale.colour(c).filled(),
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
        // Plotters draws shapes past the plotting area, over the axes.
        let pts: Vec<(f64, f64)> = clip_to_box(&b.footprint_m, [x0, y0], [x1, y1])
            .into_iter()
            .map(|p| (p[0], p[1]))
            .collect();
        if pts.len() < 3 {
            continue;
        }
        chart.draw_series(std::iter::once(Polygon::new(
            pts.clone(),
            BUILDING.filled(),
        )))?;
        let mut ring = pts;
        ring.push(ring[0]);
        chart.draw_series(std::iter::once(PathElement::new(
            ring,
            BLACK.stroke_width(1),
        )))?;
    }
    let circle: Vec<(f64, f64)> = (0..=180)
        .map(|k| {
            let a = f64::from(k) * std::f64::consts::TAU / 180.0;
            (
                r.takeoff_m[0] + r.radius_m * a.cos(),
                r.takeoff_m[1] + r.radius_m * a.sin(),
            )
        })
        .collect();
    chart.draw_series(std::iter::once(DashedPathElement::new(
        circle,
        8,
        5,
        RGBColor(60, 60, 60).stroke_width(1),
    )))?;
    chart.draw_series(
        risk_boundary_segments(m, r.risk_limit)
            .map(|(a, b)| PathElement::new(vec![a, b], BLACK.stroke_width(2))),
    )?;
    // Assessed goals black on a white ring (they read on the darkest blue and red).
    let assessed = || r.goals.iter().filter(|g| g.status == GoalStatus::Assessed);
    chart.draw_series(assessed().map(|g| Circle::new((g.east_m, g.north_m), 3, WHITE.filled())))?;
    chart.draw_series(assessed().map(|g| Circle::new((g.east_m, g.north_m), 2, BLACK.filled())))?;
    chart.draw_series(
        r.goals
            .iter()
            .filter(|g| g.status != GoalStatus::Assessed)
            .map(|g| Circle::new((g.east_m, g.north_m), 2, NOT_ASSESSED.stroke_width(1))),
    )?;
    let t = (r.takeoff_m[0], r.takeoff_m[1]);
    // On a white halo, so that it reads over any cell or building.
    chart.draw_series(std::iter::once(TriangleMarker::new(t, 12, WHITE.filled())))?;
    chart.draw_series(std::iter::once(TriangleMarker::new(t, 9, TAKEOFF.filled())))?;
    draw_map_furniture(&chart)?;
    draw_legend(&legend, scale)?;
    Ok(())
}

/// The contour's segments where CVaR crosses the limit between two cells with data. Where
/// the contour closes along cells without data (the disc's edge, the wind field's, the map's)
/// it says nothing of risk, so those segments are left out; the disc's edge is drawn as such.
fn risk_boundary_segments(
    m: &CvarMap,
    limit: f64,
) -> impl Iterator<Item = ((f64, f64), (f64, f64))> + '_ {
    let has_data = |x: f64, y: f64| {
        // The four cells whose centres surround (x, y): marching squares runs between centres.
        let fi = ((x - m.origin_m[0]) / m.cell_m - 0.5).floor();
        let fj = ((y - m.origin_m[1]) / m.cell_m - 0.5).floor();
        // Past the map's edge is no data too: the contour closes along it.
        let cell = |i: f64, j: f64| {
            let inside = (0.0..m.nx as f64).contains(&i) && (0.0..m.ny as f64).contains(&j);
            inside && m.cvar[i as usize + j as usize * m.nx].is_some()
        };
        cell(fi, fj) && cell(fi + 1.0, fj) && cell(fi, fj + 1.0) && cell(fi + 1.0, fj + 1.0)
    };
    contour_polygons(m, limit)
        .into_iter()
        .flatten()
        .flat_map(|ring| {
            ring.windows(2)
                .map(|w| ((w[0][0], w[0][1]), (w[1][0], w[1][1])))
                .collect::<Vec<_>>()
        })
        .filter(move |&(a, b)| has_data((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0))
}

/// The colour bar (the scale's span around the limit), then what each mark on the map is.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    scale: RiskScale,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let (top, bottom, left, width) = (60i32, 400i32, 20i32, 26i32);
    let font = ("sans-serif", 13);
    area.draw(&Text::new("CVaR", (left, top - 30), ("sans-serif", 15)))?;
    let span = f64::from(bottom - top);
    for y in top..bottom {
        let t = f64::from(bottom - y) / span;
        area.draw(&Rectangle::new(
            [(left, y), (left + width, y + 1)],
            diverging(t).filled(),
        ))?;
    }
    let y_of = |v: f64| bottom - (scale.position(v) * span).round() as i32;
    // CVaR is never negative: a scale reaching below 0 is labelled from 0.
    let labels = (-2..=2)
        .map(|k| scale.limit + f64::from(k) * scale.half_range / 2.0)
        .filter(|&v| v >= 0.0)
        .chain((scale.limit - scale.half_range < 0.0).then_some(0.0));
    for v in labels {
        area.draw(&Text::new(
            format!("{v:.2}"),
            (left + width + 6, y_of(v) - 7),
            font,
        ))?;
    }
    let y = y_of(scale.limit);
    area.draw(&PathElement::new(
        vec![(left - 4, y), (left + width + 4, y)],
        BLACK.stroke_width(2),
    ))?;
    area.draw(&Text::new("limit", (left + width + 50, y - 7), font))?;

    // What the marks are: a symbol at (left, y), its words beside it.
    let mut y = bottom + 30;
    let mut entry = |lines: &[&str]| -> Result<i32, PlotError> {
        for (k, line) in lines.iter().enumerate() {
            area.draw(&Text::new(
                *line,
                (left + 24, y - 7 + 14 * k as i32),
                ("sans-serif", 12),
            ))?;
        }
        let at = y;
        y += 14 * lines.len() as i32 + 10;
        Ok(at)
    };
    let at = entry(&["goal, assessed"])?;
    area.draw(&Circle::new((left + 8, at), 3, BLACK.filled()))?;
    let at = entry(&["goal, not assessed"])?;
    area.draw(&Circle::new(
        (left + 8, at),
        3,
        NOT_ASSESSED.stroke_width(1),
    ))?;
    let at = entry(&["take-off"])?;
    area.draw(&TriangleMarker::new((left + 8, at), 8, TAKEOFF.filled()))?;
    let at = entry(&["CVaR at the limit"])?;
    area.draw(&PathElement::new(
        vec![(left, at), (left + 16, at)],
        BLACK.stroke_width(2),
    ))?;
    let at = entry(&["sweep radius"])?;
    area.draw(&DashedPathElement::new(
        vec![(left, at), (left + 16, at)],
        5,
        3,
        RGBColor(60, 60, 60).stroke_width(1),
    ))?;
    let at = entry(&["building"])?;
    area.draw(&Rectangle::new(
        [(left + 1, at - 6), (left + 15, at + 6)],
        BUILDING.filled(),
    ))?;
    let at = entry(&["no data (outside", "the wind field)"])?;
    let (sy, side) = (at - 6, 14i32);
    for d in (0..side).step_by(4) {
        area.draw(&PathElement::new(
            vec![(left + 1 + d, sy + side), (left + 1 + side, sy + d)],
            NO_DATA.stroke_width(1),
        ))?;
        area.draw(&PathElement::new(
            vec![(left + 1, sy + side - d), (left + 1 + side - d, sy)],
            NO_DATA.stroke_width(1),
        ))?;
    }
    area.draw(&Rectangle::new(
        [(left + 1, sy), (left + 1 + side, sy + side)],
        NO_DATA.stroke_width(1),
    ))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scale diverges at the limit: blue within it, the light centre at it, red beyond,
    /// symmetric about it, reaching the map's farthest cell; past its ends the ends' colours.
    #[test]
    fn colours_diverge_at_the_risk_limit() {
        for (limit, cells) in [(0.2, [0.1, 0.9]), (0.9, [0.3, 0.95]), (3.0, [2.5, 50.0])] {
            let m = CvarMap {
                origin_m: [0.0, 0.0],
                cell_m: 1.0,
                nx: 3,
                ny: 1,
                cvar: vec![Some(cells[0]), None, Some(cells[1])],
            };
            let s = RiskScale::of(&m, limit);
            let far = (limit - cells[0]).max(cells[1] - limit);
            assert_eq!(s.half_range, far);
            assert_eq!(s.colour(limit), DIVERGING[5]);
            assert_eq!(s.colour(limit - far), DIVERGING[0]);
            assert_eq!(s.colour(limit + far), DIVERGING[10]);
            let d = 0.3 * far;
            assert!((s.position(limit - d) + s.position(limit + d) - 1.0).abs() < 1e-12);
            let (below, above) = (s.colour(limit - d), s.colour(limit + d));
            assert!(below.2 > below.0, "blue within the limit: {below:?}");
            assert!(above.0 > above.2, "red beyond it: {above:?}");
            assert_eq!(s.colour(limit - 10.0 * far), DIVERGING[0]);
            assert_eq!(s.colour(limit + 10.0 * far), DIVERGING[10]);
        }
    }

    /// The contour at the limit is drawn only where risk crosses it, not where it closes
    /// along cells without data.
    #[test]
    fn the_drawn_contour_leaves_out_the_edges_of_the_data() {
        // 20 x 20 cells of 10 m: within the limit in the west half, beyond it in the east;
        // the northern rows have no data.
        let mut cvar = vec![None; 400];
        for j in 0..14 {
            for i in 0..20 {
                cvar[i + 20 * j] = Some(if i < 10 { 0.1 } else { 0.9 });
            }
        }
        let m = CvarMap {
            origin_m: [0.0, 0.0],
            cell_m: 10.0,
            nx: 20,
            ny: 20,
            cvar,
        };
        let segments: Vec<_> = risk_boundary_segments(&m, 0.5).collect();
        assert!(!segments.is_empty());
        for (a, b) in &segments {
            // The crossing runs north-south between the centres of columns 9 and 10.
            assert!(
                (a.0 - 100.0).abs() <= 5.0 && (b.0 - 100.0).abs() <= 5.0,
                "{a:?} {b:?}"
            );
        }
        let drawn: f64 = segments
            .iter()
            .map(|(a, b)| (b.0 - a.0).hypot(b.1 - a.1))
            .sum();
        assert!(
            drawn > 100.0 && drawn < 140.0,
            "{drawn} m along the 140 m of rows with data"
        );
    }
}
