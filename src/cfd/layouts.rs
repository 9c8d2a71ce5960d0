//! The shipped sites' synthetic building layouts, generated from a seed.

use super::{MeshSettings, SiteSpec};
use crate::geometry::Prism;
use crate::math::GeoOrigin;
use crate::site::format::GridSpec;
use rand::{Rng, RngExt, SeedableRng};

/// Non-overlapping axis-aligned rectangles `w x d` with a clearance, placed by rejection.
fn place_rectangles<R: Rng>(
    rng: &mut R,
    area: [f64; 4],
    count: usize,
    size_m: (f64, f64),
    height_m: (f64, f64),
    clearance_m: f64,
) -> Vec<Prism> {
    let [x0, y0, x1, y1] = area;
    let mut placed: Vec<[f64; 4]> = Vec::new();
    let mut out = Vec::new();
    for _ in 0..count * 200 {
        if out.len() == count {
            break;
        }
        let w = rng.random_range(size_m.0..size_m.1);
        let d = rng.random_range(size_m.0..size_m.1);
        let cx = rng.random_range(x0 + w / 2.0..x1 - w / 2.0);
        let cy = rng.random_range(y0 + d / 2.0..y1 - d / 2.0);
        let r = [cx - w / 2.0, cy - d / 2.0, cx + w / 2.0, cy + d / 2.0];
        let clear = placed.iter().all(|q| {
            r[0] > q[2] + clearance_m
                || q[0] > r[2] + clearance_m
                || r[1] > q[3] + clearance_m
                || q[1] > r[3] + clearance_m
        });
        if clear {
            placed.push(r);
            out.push(Prism {
                footprint_m: vec![[r[0], r[1]], [r[2], r[1]], [r[2], r[3]], [r[0], r[3]]],
                height_m: (rng.random_range(height_m.0..height_m.1) * 2.0).round() / 2.0,
            });
        }
    }
    out
}

/// The `campus` layout: ten buildings of 5 to 35 m on 300 x 250 m (like the paper's first case
/// study), seed 7.
pub fn campus_layout() -> Vec<Prism> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    place_rectangles(
        &mut rng,
        [-130.0, -105.0, 130.0, 105.0],
        10,
        (20.0, 55.0),
        (5.0, 35.0),
        15.0,
    )
}

/// The `city` layout: a 1.6 x 1.6 km district of 8 x 8 blocks (160 m, streets 40 m), one to
/// three buildings of 10 to 60 m per block, seed 11.
pub fn city_layout() -> Vec<Prism> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut out = Vec::new();
    for bi in 0..8 {
        for bj in 0..8 {
            let x0 = -800.0 + 200.0 * bi as f64 + 20.0;
            let y0 = -800.0 + 200.0 * bj as f64 + 20.0;
            let n = rng.random_range(1..=3);
            out.extend(place_rectangles(
                &mut rng,
                [x0, y0, x0 + 160.0, y0 + 160.0],
                n,
                (40.0, 90.0),
                (10.0, 60.0),
                12.0,
            ));
        }
    }
    out
}

/// The sites whose wind fields this repository builds (`windfields/<name>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ShippedSite {
    /// Synthetic campus, 10 buildings on 300 x 250 m.
    Campus,
    /// Synthetic 1.6 x 1.6 km district of 8 x 8 blocks.
    City,
}

impl ShippedSite {
    pub fn name(self) -> &'static str {
        match self {
            ShippedSite::Campus => "campus",
            ShippedSite::City => "city",
        }
    }
}

/// A shipped site's specification; `tiny` shrinks it to a seconds-long smoke case.
pub fn shipped_site(site: ShippedSite, tiny: bool) -> SiteSpec {
    let mut spec = match site {
        ShippedSite::Campus => SiteSpec {
            name: "campus".into(),
            description: "synthetic campus (10 buildings, 5-35 m) on 300 x 250 m; OpenFOAM \
                          v1912 simpleFoam k-epsilon, 12 inlet directions"
                .into(),
            geo_origin: GeoOrigin {
                lat_deg: 40.4433,
                lon_deg: -79.9436,
                height_m: 280.0,
            },
            buildings: campus_layout(),
            grid: GridSpec {
                origin_m: [-150.0, -125.0, 2.5],
                spacing_m: [5.0, 5.0, 5.0],
                size: [61, 51, 12],
            },
            directions_from_deg: (0..12).map(|i| 30.0 * i as f64).collect(),
            reference_speed_mps: 10.0,
            reference_height_m: 10.0,
            roughness_length_m: 0.1,
            mesh: MeshSettings {
                cell_m: 10.0,
                surface_level: 1,
                box_level: 1,
                margin_m: 120.0,
                domain_height_m: 150.0,
                iterations: 400,
            },
            layout: SYNTHETIC_LAYOUT.into(),
            import: None,
            quality_gate: true,
        },
        ShippedSite::City => SiteSpec {
            name: "city".into(),
            description: "synthetic 1.6 x 1.6 km district (8 x 8 blocks, buildings 10-60 m); \
                          OpenFOAM v1912 simpleFoam k-epsilon, 8 inlet directions"
                .into(),
            geo_origin: GeoOrigin {
                lat_deg: 40.4406,
                lon_deg: -79.9959,
                height_m: 230.0,
            },
            buildings: city_layout(),
            grid: GridSpec {
                origin_m: [-800.0, -800.0, 10.0],
                spacing_m: [20.0, 20.0, 20.0],
                size: [81, 81, 6],
            },
            directions_from_deg: (0..8).map(|i| 45.0 * i as f64).collect(),
            reference_speed_mps: 10.0,
            reference_height_m: 10.0,
            roughness_length_m: 0.5,
            mesh: MeshSettings {
                cell_m: 25.0,
                surface_level: 1,
                box_level: 0,
                margin_m: 300.0,
                domain_height_m: 300.0,
                iterations: 250,
            },
            layout: SYNTHETIC_LAYOUT.into(),
            import: None,
            quality_gate: true,
        },
    };
    if tiny {
        spec.name = format!("{}-tiny", site.name());
        spec.buildings.truncate(2);
        spec.directions_from_deg = vec![0.0, 180.0];
        spec.grid.size = [5, 4, 2];
        spec.grid.spacing_m = [
            spec.grid.spacing_m[0] * 12.0,
            spec.grid.spacing_m[1] * 12.0,
            spec.grid.spacing_m[2],
        ];
        spec.mesh.cell_m *= 3.0;
        spec.mesh.surface_level = 0;
        spec.mesh.box_level = 0;
        spec.mesh.iterations = 10;
        spec.quality_gate = false;
    }
    spec
}

const SYNTHETIC_LAYOUT: &str =
    "synthetic, generated by flightrisk::cfd (seeded), committed as buildings.geojson";
