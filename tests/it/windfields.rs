//! The shipped CFD sites (`windfields/`): they load, and their fields obey the physics they
//! should: no flow inside buildings, nearly solenoidal, a wake behind the tallest building, the
//! mean flow along the inlet direction, and the log law above the grid.

use flightrisk::math::{Vec3, bearing_to_enu_unit};
use flightrisk::site::format::{GridSpec, SiteManifest, load_site_dir};
use flightrisk::wind::{InletCondition, WindField};
use std::path::{Path, PathBuf};

fn site_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("windfields")
        .join(name)
}

fn manifest(name: &str) -> SiteManifest {
    serde_json::from_str(&std::fs::read_to_string(site_dir(name).join("site.json")).unwrap())
        .unwrap()
}

fn check_site(name: &str, min_directions: usize) {
    let m = manifest(name);
    let site = load_site_dir(&site_dir(name)).unwrap();
    assert!(
        m.fields.len() >= min_directions,
        "{name}: {} directions",
        m.fields.len()
    );
    assert!(!site.buildings.is_empty());
    let g: GridSpec = m.grid;
    let [nx, ny, nz] = g.size;
    let mask_inside = |i: usize, j: usize, k: usize| {
        let p = Vec3::from(g.node_m(i, j, k));
        site.buildings.iter().any(|b| b.contains(&p))
    };
    for (grid, f) in site.field.grids().iter().zip(&m.fields) {
        let mut data = Vec::with_capacity(g.len());
        let mut mask = Vec::with_capacity(g.len());
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let v = grid.node(i, j, k);
                    let inside = mask_inside(i, j, k);
                    if inside {
                        assert_eq!(
                            v,
                            Vec3::zeros(),
                            "{name} {}: flow inside a building",
                            f.file
                        );
                    }
                    data.push([v.x as f32, v.y as f32, v.z as f32]);
                    mask.push(u8::from(inside));
                }
            }
        }
        let div = flightrisk::cfd::relative_divergence(&data, &mask, &g);
        assert!(div < 0.15, "{name} {}: relative divergence {div}", f.file);
        // Mean flow at the top layer goes where the inlet wind goes.
        let top: Vec3 = (0..nx * ny)
            .map(|n| grid.node(n % nx, n / nx, nz - 1))
            .sum::<Vec3>()
            / (nx * ny) as f64;
        let downwind = bearing_to_enu_unit(f.direction_from_deg + 180.0);
        let cos = top.xy().normalize().dot(&downwind.xy());
        assert!(
            cos > 0.95,
            "{name} {}: mean flow off the inlet direction (cos {cos})",
            f.file
        );
    }
    // Above the grid the wind keeps growing with the log law; below it is held.
    let field = site.field.at_inlet(InletCondition {
        direction_from_deg: m.fields[0].direction_from_deg,
        speed_mps: m.reference_speed_mps,
    });
    let (lo, hi) = site.bounds_m();
    let centre = (lo + hi) / 2.0;
    let top_z = g.node_m(0, 0, nz - 1)[2];
    let at = |z: f64| {
        field
            .velocity_at(&Vec3::new(centre.x, centre.y, z))
            .xy()
            .norm()
    };
    assert!(
        at(top_z + 50.0) > at(top_z),
        "{name}: log law above the grid"
    );
}

#[test]
fn campus_is_physical() {
    check_site("campus", 12);
}

#[test]
fn city_is_physical() {
    check_site("city", 8);
}

/// The own-area site built from the Helsinki OpenStreetMap extract (examples/sites).
#[test]
fn helsinki_erottaja_is_physical() {
    check_site("helsinki-erottaja", 12);
}

/// Wind from the West: just East (downwind) of the tallest campus building the wind is much
/// weaker than just West of it, at half its height.
#[test]
fn campus_has_a_wake_behind_its_tallest_building() {
    let site = load_site_dir(&site_dir("campus")).unwrap();
    let b = site
        .buildings
        .iter()
        .max_by(|a, b| a.height_m.total_cmp(&b.height_m))
        .unwrap();
    let xs: Vec<f64> = b.footprint_m.iter().map(|p| p[0]).collect();
    let ys: Vec<f64> = b.footprint_m.iter().map(|p| p[1]).collect();
    let (x0, x1) = (
        xs.iter().cloned().fold(f64::MAX, f64::min),
        xs.iter().cloned().fold(f64::MIN, f64::max),
    );
    let yc = (ys.iter().cloned().fold(f64::MAX, f64::min)
        + ys.iter().cloned().fold(f64::MIN, f64::max))
        / 2.0;
    let z = b.height_m / 2.0;
    let field = site.field.at_inlet(InletCondition {
        direction_from_deg: 270.0,
        speed_mps: 10.0,
    });
    let speed = |x: f64| field.velocity_at(&Vec3::new(x, yc, z)).xy().norm();
    let (upwind, downwind) = (speed(x0 - 15.0), speed(x1 + 15.0));
    assert!(
        downwind < 0.6 * upwind,
        "wake: upwind {upwind:.2} m/s, downwind {downwind:.2} m/s"
    );
}
