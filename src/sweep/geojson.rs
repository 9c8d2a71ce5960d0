//! The sweep as RFC 7946 GeoJSON in WGS84: goal points, planned paths, and the contour
//! polygons of the CVaR map at the risk limit (marching squares, the `contour` crate).

use super::dto::{CvarMap, SweepResult};
use crate::geometry::planar::{oriented, signed_area_m2};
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
    let ring_area = |r: &Vec<[f64; 2]>| signed_area_m2(r).abs();
    polygons
        .iter()
        .map(|p| ring_area(&p[0]) - p[1..].iter().map(ring_area).sum::<f64>())
        .sum()
}

/// Decimals of a written longitude or latitude: 1e-7 degrees is about a centimetre, finer
/// than anything the sweep knows (RFC 7946 section 11.2 advises against more).
const DEGREE_DECIMALS: i32 = 7;

/// A FeatureCollection, each feature with an `id`: a Point per goal (`goal-INDEX`: status,
/// CVaR, mean energy, covered), a LineString of each planned round trip (`path-INDEX`, with
/// its goal's CVaR), a Point for the take-off, and one MultiPolygon of the area within the
/// risk limit (`coverage_contour`), exteriors counterclockwise and holes clockwise as RFC
/// 7946 section 3.1.6 asks.
pub fn sweep_geojson(result: &SweepResult, origin: &GeoOrigin) -> Value {
    let lonlat = |p: [f64; 2]| {
        let (lat, lon, _) = origin.to_geodetic(&Vec3::new(p[0], p[1], 0.0));
        let scale = 10f64.powi(DEGREE_DECIMALS);
        [(lon * scale).round() / scale, (lat * scale).round() / scale]
    };
    let goals = result.goals.iter().map(|g| {
        json!({
            "type": "Feature",
            "id": format!("goal-{}", g.index),
            "geometry": {"type": "Point", "coordinates": lonlat([g.east_m, g.north_m])},
            "properties": {
                "kind": "goal", "index": g.index, "status": g.status, "cvar": g.cvar,
                "mean_energy_kj": g.energy_kj.as_ref().map(|e| e.mean),
                "failed_runs": g.failed_runs, "runs": g.runs, "covered": g.within(result.risk_limit),
            },
        })
    });
    let paths = result.goals.iter().filter(|g| g.path.len() >= 2).map(|g| {
        let line: Vec<[f64; 2]> = g.path.iter().map(|w| lonlat([w[0], w[1]])).collect();
        json!({
            "type": "Feature",
            "id": format!("path-{}", g.index),
            "geometry": {"type": "LineString", "coordinates": line},
            "properties": {
                "kind": "planned_path", "index": g.index, "cvar": g.cvar,
                "covered": g.within(result.risk_limit), "route_length_m": g.route_length_m,
            },
        })
    });
    let takeoff = json!({
        "type": "Feature",
        "id": "takeoff",
        "geometry": {"type": "Point", "coordinates": lonlat(result.takeoff_m)},
        "properties": {"kind": "takeoff"},
    });
    let polygons = contour_polygons(&result.map, result.risk_limit);
    let coordinates: Vec<Vec<Vec<[f64; 2]>>> = polygons
        .iter()
        .map(|p| {
            p.iter()
                .enumerate()
                .map(|(k, ring)| oriented(ring.iter().map(|&q| lonlat(q)).collect(), k == 0))
                .collect()
        })
        .collect();
    let contour = json!({
        "type": "Feature",
        "id": "coverage_contour",
        "geometry": {"type": "MultiPolygon", "coordinates": coordinates},
        "properties": {
            "kind": "coverage_contour", "risk_limit": result.risk_limit,
            "contour_area_km2": polygons_area_m2(&polygons) / 1e6,
            "coverage_km2": result.coverage_km2,
        },
    });
    let features: Vec<Value> = goals.chain(paths).chain([takeoff, contour]).collect();
    json!({"type": "FeatureCollection", "features": features})
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::dto::{GoalResult, GoalStatus, SweepTiming};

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

    /// A sweep over `block_map` with a hole punched in the block (a cell above the limit)
    /// and two goals, one with a planned round trip.
    fn ring_sweep() -> SweepResult {
        let mut map = block_map();
        map.cvar[5 + 20 * 6] = Some(0.9);
        let goal = |index: usize, path: Vec<[f64; 4]>| GoalResult {
            cvar: Some(0.1),
            route_length_m: Some(120.0),
            path,
            ..GoalResult::unassessed(index, [150.0, 20.0], GoalStatus::Assessed)
        };
        SweepResult {
            kind: Default::default(),
            site: "test".into(),
            warnings: Vec::new(),
            takeoff_m: [110.0, -40.0],
            takeoff_wgs84: None,
            radius_m: 300.0,
            risk_limit: 0.5,
            max_risk: 1.0,
            goals: vec![
                goal(
                    0,
                    vec![
                        [110.0, -40.0, 30.0, 0.0],
                        [150.0, 20.0, 30.0, 5.0],
                        [110.0, -40.0, 30.0, 0.0],
                    ],
                ),
                GoalResult::unassessed(1, [900.0, 900.0], GoalStatus::OutsideSite),
            ],
            map,
            coverage_km2: 0.0024,
            covered_goal_fraction: 0.5,
            timing: SweepTiming {
                wall_s: 0.0,
                planning_cpu_s: 0.0,
                simulation_cpu_s: 0.0,
                inference_cpu_s: 0.0,
            },
        }
    }

    fn positions(v: &Value) -> Vec<[f64; 2]> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
            .collect()
    }

    /// RFC 7946 section 3.1.6: exteriors counterclockwise, holes clockwise, in `[lon, lat]`
    /// as a GIS reads them; positions with at most 7 decimals; every feature an id of its own;
    /// the planned path a LineString carrying its goal's CVaR.
    #[test]
    fn the_geojson_follows_the_right_hand_rule_with_ids_and_paths() {
        let origin = GeoOrigin {
            lat_deg: 40.44,
            lon_deg: -79.94,
            height_m: 300.0,
        };
        let gj = sweep_geojson(&ring_sweep(), &origin);
        let features = gj["features"].as_array().unwrap();
        let contour = features
            .iter()
            .find(|f| f["id"] == "coverage_contour")
            .unwrap();
        let polygons = contour["geometry"]["coordinates"].as_array().unwrap();
        assert_eq!(polygons.len(), 1);
        let rings = polygons[0].as_array().unwrap();
        assert_eq!(rings.len(), 2, "an exterior and the hole");
        assert!(
            signed_area_m2(&positions(&rings[0])) > 0.0,
            "exterior counterclockwise"
        );
        assert!(
            signed_area_m2(&positions(&rings[1])) < 0.0,
            "hole clockwise"
        );
        for ring in rings {
            let ring = positions(ring);
            assert_eq!(ring.first(), ring.last(), "closed");
        }
        let mut ids: Vec<&str> = features.iter().map(|f| f["id"].as_str().unwrap()).collect();
        assert_eq!(
            ids,
            ["goal-0", "goal-1", "path-0", "takeoff", "coverage_contour"]
        );
        ids.dedup();
        assert_eq!(ids.len(), features.len());
        let path = features.iter().find(|f| f["id"] == "path-0").unwrap();
        assert_eq!(path["geometry"]["type"], "LineString");
        assert_eq!(path["properties"]["cvar"], 0.1);
        assert_eq!(path["properties"]["covered"], true);
        assert_eq!(positions(&path["geometry"]["coordinates"]).len(), 3);
        let text = serde_json::to_string(&gj).unwrap();
        for f in features {
            let json = serde_json::to_string(&f["geometry"]["coordinates"]).unwrap();
            for number in json.split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-')) {
                let decimals = number.split_once('.').map_or(0, |(_, d)| d.len());
                assert!(decimals <= 7, "{number} in {text}");
            }
        }
    }
}
