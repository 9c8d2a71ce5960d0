//! An operator's buildings as a site's prisms: GeoJSON footprints or an OpenStreetMap extract,
//! in WGS84, into the site's ENU frame, repaired where a repair is sound and refused where it
//! is not. Every repair is counted in the [`ImportReport`].
//!
//! Heights: `height` (m; "12", "12 m", "12.5m"), else `building:levels` x [`STOREY_M`], else
//! [`DEFAULT_HEIGHT_M`]; a height that does not parse or lies outside (0, [`MAX_HEIGHT_M`]] is
//! treated as missing and listed. GeoJSON may also give `height_m`.
//!
//! Repairs: an unclosed ring is closed; holes (courtyards) are filled, since a mesh of metres
//! per cell does not resolve them and a route over one must clear the roof anyway; buildings
//! that overlap or touch are merged into one footprint at the tallest one's height (a prism has
//! one height; the taller roof is the safe one for routes); a footprint crossing the requested
//! area's edge is cut at it, one wholly outside is dropped; a footprint smaller than the mesh
//! resolves (its shorter side below `min_size_m`) is dropped. Refused: a self-intersecting
//! ring, coordinates that are not WGS84 degrees (projected coordinates, a GeoJSON `crs` other
//! than WGS84), a file with no buildings left, and a file beyond [`MAX_BUILDINGS`],
//! [`MAX_RING_CORNERS`] or [`MAX_TOTAL_CORNERS`], before any geometry is done. A file is read
//! only up to [`crate::json_budget::MAX_BUILDINGS_VALUES`] JSON values or [`MAX_OSM_XML_NODES`]
//! XML nodes, so its memory is bounded by these limits whatever the body limit.

use crate::geometry::Prism;
use crate::geometry::planar::{
    edge_aligned_rectangle_short_side_m, first_self_crossing, interior_point, intersection,
    point_in_polygon, union_outers,
};
use crate::math::GeoOrigin;
use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{AABB, RTree};
use std::collections::HashMap;

mod geojson;
mod osm;

pub use geojson::read_geojson;
pub use osm::read_osm;

/// Height of a storey when only `building:levels` is given, m.
pub const STOREY_M: f64 = 3.0;
/// Height of a building with neither `height` nor `building:levels`, m (three storeys).
pub const DEFAULT_HEIGHT_M: f64 = 9.0;
/// Tallest height believed, m; above it a height counts as a mistake.
pub const MAX_HEIGHT_M: f64 = 400.0;
/// Most corners of one footprint (its outer ring). Real outlines have tens, the largest a few
/// hundred; more is a traced or generated outline no mesh of metres resolves.
pub const MAX_RING_CORNERS: usize = 5_000;
/// Most buildings (polygons) in one file: a few square kilometres of dense city.
pub const MAX_BUILDINGS: usize = 20_000;
/// Most corners of all footprints of one file together.
pub const MAX_TOTAL_CORNERS: usize = 200_000;
/// XML nodes (elements, and the text between them) an OpenStreetMap file may hold; reading
/// stops there. A corner takes a `<node>` and an `<nd>` with the line breaks after them, four
/// nodes, so [`MAX_TOTAL_CORNERS`] take 800,000, and each of [`MAX_BUILDINGS`] ways 60 more for
/// its tags, leaving room for an extract's other features.
pub const MAX_OSM_XML_NODES: u32 = 2_500_000;

/// One building as read: an outer ring of `(lon, lat)` degrees and its height tags.
#[derive(Debug, Clone, PartialEq)]
pub struct RawBuilding {
    /// Where it came from (`feature 3`, `way 22464723`, `relation 167018`).
    pub id: String,
    /// Outer ring, `(lon, lat)`, not repeating the first point.
    pub outer: Vec<(f64, f64)>,
    /// Inner rings (courtyards) the file gave.
    pub holes: usize,
    /// The ring was not closed in the file.
    pub unclosed: bool,
    /// `height` as written.
    pub height: Option<String>,
    /// `building:levels` as written.
    pub levels: Option<String>,
}

/// Why a buildings file was refused, naming the building.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{detail}", if at.is_empty() { String::new() } else { format!("{at}: ") })]
pub struct FootprintError {
    pub at: String,
    pub detail: String,
}

fn refuse(at: impl Into<String>, detail: impl Into<String>) -> FootprintError {
    FootprintError {
        at: at.into(),
        detail: detail.into(),
    }
}

/// What the import did, for the site's manifest and the build's log.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImportReport {
    /// Buildings read from the file.
    pub read: usize,
    /// Buildings in the site.
    pub kept: usize,
    pub closed_rings: usize,
    pub holes_filled: usize,
    /// Buildings merged into a neighbour they overlap or touch (read - kept - dropped).
    pub merged: usize,
    pub clipped_at_area_edge: usize,
    pub dropped_outside_area: usize,
    /// Dropped for being smaller than the mesh resolves.
    pub dropped_too_small: usize,
    pub heights_from_levels: usize,
    pub heights_defaulted: usize,
    /// Heights that did not parse or were out of range (treated as missing), by building.
    pub heights_refused: Vec<String>,
}

/// How buildings become a site's prisms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImportRules {
    /// ENU origin; default the centre of the buildings' extent, at height 0.
    pub origin: Option<GeoOrigin>,
    /// Only this area, `[south, west, north, east]` degrees.
    pub area: Option<[f64; 4]>,
    /// Shortest footprint side the mesh resolves, m.
    pub min_size_m: f64,
}

/// The site's buildings from `raw`, with the ENU origin used and what was repaired.
pub fn site_buildings(
    raw: &[RawBuilding],
    rules: &ImportRules,
) -> Result<(Vec<Prism>, GeoOrigin, ImportReport), FootprintError> {
    if raw.is_empty() {
        return Err(refuse("", "no buildings in the file"));
    }
    check_limits(raw)?;
    let mut report = ImportReport {
        read: raw.len(),
        ..ImportReport::default()
    };
    let origin = rules.origin.unwrap_or_else(|| centre_of(raw));
    let mut pieces: Vec<Prism> = Vec::new();
    for b in raw {
        report.closed_rings += usize::from(b.unclosed);
        report.holes_filled += b.holes;
        let footprint: Vec<[f64; 2]> = b
            .outer
            .iter()
            .map(|&(lon, lat)| {
                let p = origin.to_enu(lat, lon, origin.height_m);
                [p.x, p.y]
            })
            .collect();
        check_ring(&b.id, &footprint)?;
        let height_m = height_of(b, &mut report);
        let parts = match rules.area {
            Some(area) => clip_to_area(&footprint, area, &origin, &mut report),
            None => vec![footprint],
        };
        pieces.extend(parts.into_iter().map(|footprint_m| Prism {
            footprint_m,
            height_m,
        }));
    }
    let merged = merge(&pieces);
    let kept: Vec<Prism> = merged
        .into_iter()
        .filter(|p| {
            let big_enough =
                edge_aligned_rectangle_short_side_m(&p.footprint_m) >= rules.min_size_m;
            report.dropped_too_small += usize::from(!big_enough);
            big_enough
        })
        .collect();
    if kept.is_empty() {
        return Err(refuse(
            "",
            format!(
                "no buildings left: {} outside the area, {} smaller than the mesh resolves ({} m)",
                report.dropped_outside_area, report.dropped_too_small, rules.min_size_m
            ),
        ));
    }
    report.kept = kept.len();
    // Every building read is kept, dropped (outside or too small) or merged; clipping can
    // split one in several pieces, so merges are what is left over (at least 0).
    report.merged = report
        .read
        .saturating_sub(report.kept + report.dropped_outside_area + report.dropped_too_small);
    Ok((kept, origin, report))
}

/// The centre of the buildings' extent, at height 0. An extent whose longitudes span more than
/// half the globe is taken across the antimeridian instead (west longitudes unwrapped past 180),
/// so that an area around 180 degrees is centred there and not on the other side of the Earth;
/// where that spans more than half the globe too (an area around a pole), the centre is the
/// corners' mean in Earth-centred coordinates, brought to the ellipsoid.
fn centre_of(raw: &[RawBuilding]) -> GeoOrigin {
    let corners = || raw.iter().flat_map(|b| &b.outer);
    let extent = |lon_of: &dyn Fn(f64) -> f64| {
        let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
        for &(lon, lat) in corners() {
            let lon = lon_of(lon);
            lo = (lo.0.min(lon), lo.1.min(lat));
            hi = (hi.0.max(lon), hi.1.max(lat));
        }
        (lo, hi)
    };
    let (mut lo, mut hi) = extent(&|lon| lon);
    let mut lon_deg = 0.5 * (lo.0 + hi.0);
    if hi.0 - lo.0 > 180.0 {
        (lo, hi) = extent(&|lon| if lon < 0.0 { lon + 360.0 } else { lon });
        lon_deg = 0.5 * (lo.0 + hi.0);
        if lon_deg > 180.0 {
            lon_deg -= 360.0;
        }
    }
    if hi.0 - lo.0 > 180.0 {
        let sum: crate::math::Vec3 = corners()
            .map(|&(lon, lat)| crate::math::geodetic_to_ecef(lat, lon, 0.0))
            .sum();
        let n = corners().count() as f64;
        let (lat_deg, lon_deg, _) = crate::math::ecef_to_geodetic(&(sum / n));
        return GeoOrigin {
            lat_deg,
            lon_deg,
            height_m: 0.0,
        };
    }
    GeoOrigin {
        lat_deg: 0.5 * (lo.1 + hi.1),
        lon_deg,
        height_m: 0.0,
    }
}

/// Refuses a file beyond [`MAX_BUILDINGS`], [`MAX_RING_CORNERS`] or [`MAX_TOTAL_CORNERS`]
/// before any geometry is done: what follows costs O(n log n) in the corners, bounded by these.
fn check_limits(raw: &[RawBuilding]) -> Result<(), FootprintError> {
    if raw.len() > MAX_BUILDINGS {
        return Err(refuse(
            "",
            format!(
                "{} buildings; a site takes at most {MAX_BUILDINGS}: cut the file to the site's area",
                raw.len()
            ),
        ));
    }
    if let Some(b) = raw.iter().find(|b| b.outer.len() > MAX_RING_CORNERS) {
        return Err(refuse(
            &b.id,
            format!(
                "{} corners; a footprint has at most {MAX_RING_CORNERS}: simplify the outline",
                b.outer.len()
            ),
        ));
    }
    let total: usize = raw.iter().map(|b| b.outer.len()).sum();
    if total > MAX_TOTAL_CORNERS {
        return Err(refuse(
            "",
            format!(
                "{total} footprint corners in all; a site takes at most {MAX_TOTAL_CORNERS}: simplify the outlines or cut the file to the site's area"
            ),
        ));
    }
    Ok(())
}

/// Refuses a ring with fewer than three corners or whose edges cross.
fn check_ring(id: &str, ring: &[[f64; 2]]) -> Result<(), FootprintError> {
    if ring.len() < 3 {
        return Err(refuse(id, "a footprint needs at least three corners"));
    }
    match first_self_crossing(ring) {
        Some((i, j)) => Err(refuse(
            id,
            format!("the ring crosses itself (edge {i} and edge {j}); fix the footprint's outline"),
        )),
        None => Ok(()),
    }
}

/// The building's height, m, counting how it was found.
fn height_of(b: &RawBuilding, report: &mut ImportReport) -> f64 {
    let believable = |h: f64| h.is_finite() && h > 0.0 && h <= MAX_HEIGHT_M;
    if let Some(text) = &b.height {
        match metres(text).filter(|h| believable(*h)) {
            Some(h) => return h,
            None => report
                .heights_refused
                .push(format!("{}: height '{text}'", b.id)),
        }
    }
    if let Some(text) = &b.levels {
        match metres(text)
            .map(|l| l * STOREY_M)
            .filter(|h| believable(*h))
        {
            Some(h) => {
                report.heights_from_levels += 1;
                return h;
            }
            None => report
                .heights_refused
                .push(format!("{}: building:levels '{text}'", b.id)),
        }
    }
    report.heights_defaulted += 1;
    DEFAULT_HEIGHT_M
}

/// A number of metres as OpenStreetMap writes them: "12", "12.5", "12 m", "12m", "12,5".
fn metres(text: &str) -> Option<f64> {
    let t = text.trim();
    let t = t.strip_suffix('m').unwrap_or(t).trim_end();
    t.replace(',', ".").parse::<f64>().ok()
}

/// The parts of `footprint` inside the area (none when wholly outside).
fn clip_to_area(
    footprint: &[[f64; 2]],
    [s, w, n, e]: [f64; 4],
    origin: &GeoOrigin,
    report: &mut ImportReport,
) -> Vec<Vec<[f64; 2]>> {
    let corner = |lat: f64, lon: f64| {
        let p = origin.to_enu(lat, lon, origin.height_m);
        [p.x, p.y]
    };
    let area = vec![corner(s, w), corner(s, e), corner(n, e), corner(n, w)];
    let inside = footprint.iter().all(|&p| point_in_polygon(p, &area));
    if inside {
        return vec![footprint.to_vec()];
    }
    let parts = intersection(footprint, &area);
    if parts.is_empty() {
        report.dropped_outside_area += 1;
    } else {
        report.clipped_at_area_edge += 1;
    }
    parts
}

/// The union of the footprints: overlapping or touching ones become one, at the tallest
/// height among them, holes of the union filled.
fn merge(pieces: &[Prism]) -> Vec<Prism> {
    let contours: Vec<Vec<[f64; 2]>> = pieces.iter().map(|p| p.footprint_m.clone()).collect();
    let mut heights: HashMap<usize, f64> = HashMap::new();
    let outers = union_outers(&contours);
    // The first outer holding each piece's interior point, found among those whose box
    // holds it (an R-tree), not by testing every outer.
    let boxes = outers
        .iter()
        .enumerate()
        .map(|(k, o)| GeomWithData::new(Rectangle::from_aabb(AABB::from_points(o)), k))
        .collect();
    let tree = RTree::bulk_load(boxes);
    for p in pieces {
        let probe = interior_point(&p.footprint_m);
        let holder = tree
            .locate_all_at_point(&probe)
            .map(|e| e.data)
            .filter(|&k| point_in_polygon(probe, &outers[k]))
            .min();
        if let Some(k) = holder {
            let h = heights.entry(k).or_insert(0.0);
            *h = h.max(p.height_m);
        }
    }
    outers
        .into_iter()
        .enumerate()
        .map(|(k, footprint_m)| Prism {
            footprint_m,
            height_m: heights.get(&k).copied().unwrap_or(DEFAULT_HEIGHT_M),
        })
        .collect()
}

/// A ring of `(lon, lat)`, closed or not: the points without the repeated first, and whether
/// it was unclosed. Refuses projected coordinates.
fn ring_of(id: &str, points: Vec<(f64, f64)>) -> Result<(Vec<(f64, f64)>, bool), FootprintError> {
    if let Some(&(lon, lat)) = points
        .iter()
        .find(|(lon, lat)| !crate::math::is_wgs84(*lat, *lon))
    {
        return Err(refuse(
            id,
            format!(
                "({lon}, {lat}) is not WGS84 longitude and latitude in degrees (projected coordinates? reproject to EPSG:4326)"
            ),
        ));
    }
    let mut points = points;
    let closed = points.len() > 1 && points.first() == points.last();
    if closed {
        points.pop();
    }
    Ok((points, !closed))
}
