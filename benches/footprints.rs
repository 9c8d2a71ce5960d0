//! What checking a `POST /v1/sites` buildings file costs: the probe sizes of issue 28 (a
//! 40,000-corner ring, a 69,000-node OSM way, 11,500 tiny buildings, 100,000 buildings) and
//! files at the limits, each read and imported as the server does (`read_geojson` or
//! `read_osm`, then `site_buildings`), on one thread. Fails when a probe takes longer than
//! [`BOUND_S`]: the check runs on the request path, and it must stay bounded whatever is sent.
//!
//! `cargo bench --bench footprints`

use flightrisk::site::footprints::{ImportRules, read_geojson, read_osm, site_buildings};
use serde_json::json;
use std::time::Instant;

/// Longest a probe may take on one core, s.
const BOUND_S: f64 = 3.0;

/// A GeoJSON FeatureCollection of the given `(lon, lat)` rings.
fn geojson(rings: &[Vec<[f64; 2]>]) -> String {
    let features: Vec<_> = rings
        .iter()
        .map(|r| {
            let mut closed = r.clone();
            closed.push(r[0]);
            json!({"type": "Feature", "properties": {"height": "12"},
                   "geometry": {"type": "Polygon", "coordinates": [closed]}})
        })
        .collect();
    json!({"type": "FeatureCollection", "features": features}).to_string()
}

/// A circle of `corners` corners and `radius_deg` around (lon, lat).
fn circle(lon: f64, lat: f64, corners: usize, radius_deg: f64) -> Vec<[f64; 2]> {
    (0..corners)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / corners as f64;
            [lon + radius_deg * a.cos(), lat + radius_deg * a.sin()]
        })
        .collect()
}

/// `count` squares of `side_deg` on a grid of pitch `pitch_deg` around Helsinki.
fn squares(count: usize, side_deg: f64, pitch_deg: f64) -> Vec<Vec<[f64; 2]>> {
    let per_row = (count as f64).sqrt().ceil() as usize;
    (0..count)
        .map(|k| {
            let (lon, lat) = (
                24.9 + pitch_deg * (k % per_row) as f64,
                60.1 + pitch_deg * (k / per_row) as f64,
            );
            vec![
                [lon, lat],
                [lon + side_deg, lat],
                [lon + side_deg, lat + side_deg],
                [lon, lat + side_deg],
            ]
        })
        .collect()
}

/// An OSM extract of one building way over `nodes` nodes on a circle.
fn osm_way(nodes: usize) -> String {
    let mut xml = String::from("<osm version=\"0.6\">\n");
    for (k, [lon, lat]) in circle(24.94, 60.16, nodes, 0.002).iter().enumerate() {
        xml += &format!("<node id=\"{}\" lat=\"{lat}\" lon=\"{lon}\"/>\n", k + 1);
    }
    xml += "<way id=\"1\">";
    for k in 0..=nodes {
        xml += &format!("<nd ref=\"{}\"/>", k % nodes + 1);
    }
    xml += "<tag k=\"building\" v=\"yes\"/></way>\n</osm>\n";
    xml
}

fn main() {
    let rules = ImportRules {
        origin: None,
        area: None,
        min_size_m: 5.0,
    };
    let probes: Vec<(&str, &str, String)> = vec![
        (
            "40,000-corner ring",
            "geojson",
            geojson(&[circle(24.94, 60.16, 40_000, 0.002)]),
        ),
        ("69,000-node OSM way", "osm", osm_way(69_000)),
        (
            "11,500 tiny buildings",
            "geojson",
            geojson(&squares(11_500, 0.000_02, 0.000_05)),
        ),
        (
            "100,000 buildings",
            "geojson",
            geojson(&squares(100_000, 0.000_1, 0.000_2)),
        ),
        (
            "5,000-corner ring (limit)",
            "geojson",
            geojson(&[circle(24.94, 60.16, 5_000, 0.002)]),
        ),
        (
            "20,000 buildings, rows touching (limit)",
            "geojson",
            geojson(&squares(20_000, 0.000_2, 0.000_2)),
        ),
        (
            "20,000 buildings apart (limit)",
            "geojson",
            geojson(&squares(20_000, 0.000_15, 0.000_3)),
        ),
        (
            "40 rings of 5,000 corners (limit)",
            "geojson",
            geojson(
                &(0..40)
                    .map(|k| circle(24.9 + 0.005 * k as f64, 60.16, 5_000, 0.002))
                    .collect::<Vec<_>>(),
            ),
        ),
    ];
    let mut worst: f64 = 0.0;
    for (name, format, text) in &probes {
        let t = Instant::now();
        let raw = if *format == "osm" {
            read_osm(text)
        } else {
            read_geojson(text)
        };
        let outcome = raw.and_then(|raw| site_buildings(&raw, &rules));
        let secs = t.elapsed().as_secs_f64();
        worst = worst.max(secs);
        let said = match outcome {
            Ok((kept, _, report)) => format!("{} buildings kept of {}", kept.len(), report.read),
            Err(e) => format!("refused: {e}"),
        };
        println!(
            "{name:40} | {:6.2} MB | {secs:7.3} s | {said}",
            text.len() as f64 / 1e6
        );
    }
    println!("slowest probe {worst:.3} s (bound {BOUND_S} s)");
    assert!(
        worst <= BOUND_S,
        "a buildings check took {worst:.3} s, over {BOUND_S} s"
    );
}
