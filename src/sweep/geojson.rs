//! The sweep as RFC 7946 GeoJSON in WGS84: goal points, and the contour polygons of the CVaR
//! map at the risk limit (marching squares, the `contour` crate).

use super::dto::{CvarMap, SweepResult};
use crate::math::{GeoOrigin, Vec3};
use serde_json::{Value, json};

/// Polygons (ENU m, exterior ring then holes, rings closed) of the map's region with CVaR at
/// most `level`. Cells outside the disc count as above every level.
pub fn contour_polygons(map: &CvarMap, level: f64) -> Vec<Vec<Vec<[f64; 2]>>> {
    if map.nx < 2 || map.ny < 2 {
        return Vec::new();
    }
    // contour-rs encloses values >= threshold; negate to enclose CVaR <= level.
    let outside = -(level.abs() + 1.0) * 2.0;
    let values: Vec<f64> = map.cvar.iter().map(|c| c.map_or(outside, |c| -c)).collect();
    let builder = contour::ContourBuilder::new(map.nx, map.ny, true)
        .x_origin(map.origin_m[0])
        .y_origin(map.origin_m[1])
        .x_step(map.cell_m)
        .y_step(map.cell_m);
    let Ok(contours) = builder.contours(&values, &[-level]) else {
        return Vec::new();
    };
    contours
        .iter()
        .flat_map(|c| c.geometry().0.iter())
        .map(|polygon| {
            let ring = |r: &geo_types::LineString<f64>| r.0.iter().map(|p| [p.x, p.y]).collect();
            std::iter::once(ring(polygon.exterior()))
                .chain(polygon.interiors().iter().map(ring))
                .collect()
        })
        .collect()
}

/// Area of polygons from [`contour_polygons`], m^2 (holes subtracted).
pub fn polygons_area_m2(polygons: &[Vec<Vec<[f64; 2]>>]) -> f64 {
    let ring_area = |r: &Vec<[f64; 2]>| {
        r.windows(2)
            .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
            .sum::<f64>()
            .abs()
            / 2.0
    };
    polygons
        .iter()
        .map(|p| ring_area(&p[0]) - p[1..].iter().map(ring_area).sum::<f64>())
        .sum()
}

/// A FeatureCollection: one Point per goal (status, CVaR, mean energy, covered), one Point for
/// the take-off, and one MultiPolygon of the area within the risk limit.
pub fn sweep_geojson(result: &SweepResult, origin: &GeoOrigin) -> Value {
    let lonlat = |p: [f64; 2]| {
        let (lat, lon, _) = origin.to_geodetic(&Vec3::new(p[0], p[1], 0.0));
        [lon, lat]
    };
    let mut features: Vec<Value> = result
        .goals
        .iter()
        .map(|g| {
            json!({
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": lonlat([g.east_m, g.north_m])},
                "properties": {
                    "kind": "goal", "index": g.index, "status": g.status, "cvar": g.cvar,
                    "mean_energy_kj": g.energy_kj.as_ref().map(|e| e.mean),
                    "failed_runs": g.failed_runs, "runs": g.runs,
                    "covered": g.cvar.is_some_and(|c| c <= result.risk_limit),
                },
            })
        })
        .collect();
    features.push(json!({
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": lonlat(result.takeoff_m)},
        "properties": {"kind": "takeoff"},
    }));
    let polygons = contour_polygons(&result.map, result.risk_limit);
    let coordinates: Vec<Vec<Vec<[f64; 2]>>> = polygons
        .iter()
        .map(|p| {
            p.iter()
                .map(|ring| ring.iter().map(|&q| lonlat(q)).collect())
                .collect()
        })
        .collect();
    features.push(json!({
        "type": "Feature",
        "geometry": {"type": "MultiPolygon", "coordinates": coordinates},
        "properties": {
            "kind": "coverage_contour", "risk_limit": result.risk_limit,
            "contour_area_km2": polygons_area_m2(&polygons) / 1e6,
            "coverage_km2": result.coverage_km2,
        },
    }));
    json!({"type": "FeatureCollection", "features": features})
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 x 20 map of 10 m cells: CVaR 0.1 in a 6 x 4 block, 0.9 elsewhere, a null corner.
    fn block_map() -> CvarMap {
        let mut cvar = vec![Some(0.9); 400];
        for j in 5..9 {
            for i in 3..9 {
                cvar[i + 20 * j] = Some(0.1);
            }
        }
        cvar[0] = None;
        CvarMap {
            origin_m: [100.0, -50.0],
            cell_m: 10.0,
            nx: 20,
            ny: 20,
            cvar,
        }
    }

    #[test]
    fn the_contour_encloses_exactly_the_cells_within_the_limit() {
        let polys = contour_polygons(&block_map(), 0.5);
        assert_eq!(polys.len(), 1, "{polys:?}");
        let ring = &polys[0][0];
        assert_eq!(ring.first(), ring.last(), "closed ring");
        // Cells 3..9 x 5..9 span east 130..190 m, north 0..40 m.
        for p in ring {
            assert!((130.0 - 1e-9..=190.0 + 1e-9).contains(&p[0]), "{p:?}");
            assert!((0.0 - 1e-9..=40.0 + 1e-9).contains(&p[1]), "{p:?}");
        }
        let area = polygons_area_m2(&polys);
        // Marching squares cuts the block's corners: a little under 60 m x 40 m.
        assert!(area > 0.9 * 2400.0 && area <= 2400.0, "{area}");
        assert!(contour_polygons(&block_map(), 0.05).is_empty());
    }
}
