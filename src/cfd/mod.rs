//! Prism a site's wind fields with OpenFOAM: a building layout, one steady RANS case per
//! inlet direction (the buildings rotated so the wind blows along +x), sampling onto the site's
//! regular ENU grid, and the site folder of [`crate::site::format`].
//!
//! The shipped sites (`windfields/campus`, `windfields/city`) are synthetic layouts generated
//! here from a seed ([`campus_layout`], [`city_layout`]) and computed by
//! `flightrisk windfield build <site>`; `--tiny` runs a seconds-long case that CI uses to keep
//! the pipeline working.

pub mod openfoam;
pub mod plot;
pub mod process;

use crate::geometry::Prism;
use crate::geometry::planar::{oriented, signed_area_m2};
use crate::math::{GeoOrigin, bearing_to_enu_unit};
use crate::site::format::{GridSpec, SiteManifest, obstacle_mask, write_site_dir};
use crate::wind::{DirectionalField, VectorGrid};
use openfoam::CaseSpec;
use rand::{Rng, RngExt, SeedableRng};
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Mesh and solver settings of a build.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshSettings {
    /// Background cell, m.
    pub cell_m: f64,
    /// Halvings of the cell at building surfaces and around the site.
    pub surface_level: u32,
    pub box_level: u32,
    /// Free space around the site's bounding circle, m, and domain height, m.
    pub margin_m: f64,
    pub domain_height_m: f64,
    pub iterations: usize,
}

/// Everything needed to build a site.
#[derive(Debug, Clone)]
pub struct SiteSpec {
    pub name: String,
    pub description: String,
    pub geo_origin: GeoOrigin,
    pub buildings: Vec<Prism>,
    pub grid: GridSpec,
    pub directions_from_deg: Vec<f64>,
    pub reference_speed_mps: f64,
    pub reference_height_m: f64,
    pub roughness_length_m: f64,
    pub mesh: MeshSettings,
    /// Where the buildings came from, for the manifest's provenance.
    pub layout: String,
    /// What importing the operator's buildings repaired (own-area sites).
    pub import: Option<crate::site::footprints::ImportReport>,
    /// Whether a build whose figures miss [`QUALITY`] fails (off for `--tiny` smoke cases,
    /// which stop after a few iterations by design).
    pub quality_gate: bool,
}

/// What a built site's fields must reach, or the build fails.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct QualityGate {
    /// Largest initial residual of any field at the last iteration.
    pub max_residual: f64,
    /// Largest relative divergence of a sampled field ([`relative_divergence`]).
    pub max_relative_divergence: f64,
    /// Largest share of fluid grid nodes the mesh did not reach.
    pub max_unresolved_share: f64,
}

/// The gate of every full build: residuals down three orders from the start (the shipped
/// sites end near 1e-3 at most), divergence a few per cent of the speed, near-wall nodes
/// the mesh missed under 5 %.
pub const QUALITY: QualityGate = QualityGate {
    max_residual: 5e-3,
    max_relative_divergence: 0.05,
    max_unresolved_share: 0.05,
};

/// A site's quality figures over its directions (the worst of each).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QualityFigures {
    pub max_residual: f64,
    pub max_relative_divergence: f64,
    pub max_unresolved_share: f64,
}

impl QualityFigures {
    /// The figures of a site folder this pipeline built, from its manifest `m`: as its build
    /// recorded them, or, for folders built before the gate existed (campus, city), computed
    /// the same way from the per-direction reports and the folder's obstacle mask. `None` for
    /// folders from elsewhere.
    pub fn of_site(dir: &Path, m: &SiteManifest) -> Option<Self> {
        if let Ok(recorded) = serde_json::from_value(m.provenance["quality"].clone()) {
            return Some(recorded);
        }
        let reports: Vec<DirectionReport> =
            serde_json::from_value(m.provenance["directions"].clone()).ok()?;
        let mask = crate::site::format::read_obstacle_mask(dir, m).ok()?;
        let fluid = mask.iter().filter(|&&v| v == 0).count();
        Some(Self::of(&reports, fluid))
    }

    fn of(reports: &[DirectionReport], fluid_nodes: usize) -> Self {
        let worst = |f: &dyn Fn(&DirectionReport) -> f64| {
            reports.iter().map(f).fold(0.0, |a: f64, b| a.max(b))
        };
        Self {
            max_residual: worst(&|r| r.case.final_residuals.values().copied().fold(0.0, f64::max)),
            max_relative_divergence: worst(&|r| {
                if r.relative_divergence.is_nan() {
                    0.0
                } else {
                    r.relative_divergence
                }
            }),
            max_unresolved_share: worst(&|r| r.unresolved_nodes as f64 / fluid_nodes.max(1) as f64),
        }
    }

    /// What misses the gate, in words; empty when it passes.
    pub fn misses(&self, gate: &QualityGate) -> Vec<String> {
        let mut out = Vec::new();
        if self.max_residual > gate.max_residual {
            out.push(format!(
                "a residual ended at {:.1e} (at most {:.0e}): not converged; raise the iterations",
                self.max_residual, gate.max_residual
            ));
        }
        if self.max_relative_divergence > gate.max_relative_divergence {
            out.push(format!(
                "relative divergence {:.3} (at most {})",
                self.max_relative_divergence, gate.max_relative_divergence
            ));
        }
        if self.max_unresolved_share > gate.max_unresolved_share {
            out.push(format!(
                "{:.1} % of the fluid nodes unresolved (at most {:.0} %): refine the mesh",
                100.0 * self.max_unresolved_share,
                100.0 * gate.max_unresolved_share
            ));
        }
        out
    }
}

/// The wind fields of a build missed [`QUALITY`]: what missed, in words.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", misses.join("; "))]
pub struct QualityMiss {
    pub misses: Vec<String>,
}

/// How an own-area site is built.
#[derive(Debug, Clone, PartialEq)]
pub struct OwnSiteOptions {
    pub name: String,
    /// Inlet directions, evenly spaced from North.
    pub directions: usize,
    /// Spacing of the site's wind grid, m (the mesh's finest cell near walls).
    pub resolution_m: f64,
    /// A seconds-long smoke case: 2 directions, a coarse mesh, 10 iterations.
    pub tiny: bool,
}

impl OwnSiteOptions {
    /// The mesh of the build.
    pub fn mesh(&self) -> MeshSettings {
        let r = self.resolution_m;
        let mut mesh = MeshSettings {
            cell_m: 2.0 * r,
            surface_level: 1,
            box_level: 1,
            margin_m: 0.0, // set from the site's size
            domain_height_m: 0.0,
            iterations: 400,
        };
        if self.tiny {
            mesh.cell_m *= 3.0;
            mesh.surface_level = 0;
            mesh.box_level = 0;
            mesh.iterations = 10;
        }
        mesh
    }

    /// Shortest footprint side the mesh resolves, m: its finest cell.
    pub fn min_building_m(&self) -> f64 {
        let m = self.mesh();
        m.cell_m / f64::from(1u32 << m.surface_level)
    }
}

/// The spec of an own-area site around `buildings` (ENU of `origin`): the grid covers them
/// with a margin of a fifth of their extent (at least 40 m), up to 1.5 times the tallest (at
/// least 50 m); the CFD domain adds 100 m or 40 % of the site's radius around it and reaches
/// four times the tallest (at least 150 m).
pub fn own_site(
    options: &OwnSiteOptions,
    buildings: Vec<Prism>,
    origin: GeoOrigin,
    layout: String,
    import: crate::site::footprints::ImportReport,
) -> SiteSpec {
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in buildings.iter().flat_map(|b| &b.footprint_m) {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    let tallest = buildings.iter().map(|b| b.height_m).fold(0.0, f64::max);
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let margin = (0.2 * extent).max(40.0);
    let r = options.resolution_m;
    let count = |span: f64| (span / r).ceil() as usize + 1;
    let top = (1.5 * tallest).max(50.0);
    let mut grid = GridSpec {
        origin_m: [lo[0] - margin, lo[1] - margin, r / 2.0],
        spacing_m: [r, r, r],
        size: [
            count(hi[0] - lo[0] + 2.0 * margin),
            count(hi[1] - lo[1] + 2.0 * margin),
            count(top - r / 2.0),
        ],
    };
    let mut mesh = options.mesh();
    let (radius, _) = site_circle(&grid);
    mesh.margin_m = (0.4 * radius).max(100.0);
    mesh.domain_height_m = (4.0 * tallest).max(150.0);
    let mut directions: Vec<f64> = (0..options.directions)
        .map(|i| 360.0 * i as f64 / options.directions as f64)
        .collect();
    if options.tiny {
        directions = vec![0.0, 180.0];
        let coarse = |n: usize| n.div_ceil(12).max(2);
        grid.spacing_m = [
            (grid.size[0] - 1) as f64 * r / (coarse(grid.size[0]) - 1) as f64,
            (grid.size[1] - 1) as f64 * r / (coarse(grid.size[1]) - 1) as f64,
            r,
        ];
        grid.size = [coarse(grid.size[0]), coarse(grid.size[1]), 2];
    }
    SiteSpec {
        name: options.name.clone(),
        description: format!(
            "{layout}: {} buildings; OpenFOAM v1912 simpleFoam k-epsilon, {} inlet directions",
            buildings.len(),
            directions.len()
        ),
        geo_origin: origin,
        buildings,
        grid,
        directions_from_deg: directions,
        reference_speed_mps: 10.0,
        reference_height_m: 10.0,
        roughness_length_m: 0.5,
        mesh,
        layout,
        import: Some(import),
        quality_gate: !options.tiny,
    }
}

/// Cells per direction that meshing `spec` will make, estimated before any OpenFOAM runs (a
/// server refuses builds above its limit without spending minutes on them): the background
/// mesh, split [`MeshSettings::box_level`] times inside the refinement box, minus the
/// buildings' volume, plus the surface refinement's shell around every wall and roof
/// ([`SURFACE_SHELL_CELLS`] cells deep). Within 4 % of the three committed sites' meshes.
/// Allocates nothing per grid node, so it is safe on any request.
pub fn estimated_cells(spec: &SiteSpec) -> usize {
    let case = case_boxes(spec);
    let m = &spec.mesh;
    let volume =
        |lo: [f64; 3], hi: [f64; 3]| (0..3).map(|i| (hi[i] - lo[i]).max(0.0)).product::<f64>();
    let clamp = |v: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|i| v[i].clamp(case.domain_min[i], case.domain_max[i]))
    };
    let boxed = volume(clamp(case.refine_box_min), clamp(case.refine_box_max));
    let c = m.cell_m;
    let split = |levels: u32| 8f64.powi(levels as i32);
    let solid: f64 = spec
        .buildings
        .iter()
        .map(|b| signed_area_m2(&b.footprint_m).abs() * b.height_m)
        .sum();
    let background = (volume(case.domain_min, case.domain_max) - boxed) / c.powi(3)
        + (boxed - solid) / c.powi(3) * split(m.box_level);
    let shell = if m.surface_level > m.box_level {
        let coarse = c / f64::from(1u32 << m.box_level);
        let surface: f64 = spec
            .buildings
            .iter()
            .map(|b| {
                let n = b.footprint_m.len();
                let perimeter: f64 = (0..n)
                    .map(|i| {
                        let (p, q) = (b.footprint_m[i], b.footprint_m[(i + 1) % n]);
                        (q[0] - p[0]).hypot(q[1] - p[1])
                    })
                    .sum();
                perimeter * b.height_m + signed_area_m2(&b.footprint_m).abs()
            })
            .sum();
        SURFACE_SHELL_CELLS * surface / coarse.powi(2)
            * (split(m.surface_level - m.box_level) - 1.0)
    } else {
        0.0
    };
    (background + shell).round().max(0.0) as usize
}

/// Depth of the shell of cells the surface refinement splits around a wall, in coarse cells:
/// snappyHexMesh's `nCellsBetweenLevels` of the included `snappyHexMeshDict.cfg`.
pub const SURFACE_SHELL_CELLS: f64 = 3.0;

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

/// Half the diagonal of the grid's horizontal extent, m, and its centre.
fn site_circle(g: &GridSpec) -> (f64, [f64; 2]) {
    let w = (g.size[0] - 1) as f64 * g.spacing_m[0];
    let d = (g.size[1] - 1) as f64 * g.spacing_m[1];
    (
        0.5 * (w * w + d * d).sqrt(),
        [g.origin_m[0] + w / 2.0, g.origin_m[1] + d / 2.0],
    )
}

/// Rotation that maps the downwind direction of `from_deg` onto +x: (cos, sin) of its angle.
fn downwind(from_deg: f64) -> (f64, f64) {
    let d = bearing_to_enu_unit(from_deg + 180.0);
    (d.x, d.y)
}

/// ENU (relative to `centre`) into the case frame.
fn to_case([x, y]: [f64; 2], centre: [f64; 2], (c, s): (f64, f64)) -> [f64; 2] {
    let (dx, dy) = (x - centre[0], y - centre[1]);
    [c * dx + s * dy, -s * dx + c * dy]
}

/// A case's domain and refinement box, case frame, m: the same for every inlet direction.
struct CaseBoxes {
    domain_min: [f64; 3],
    domain_max: [f64; 3],
    refine_box_min: [f64; 3],
    refine_box_max: [f64; 3],
}

/// The domain around the site's bounding circle (the margin upstream and to the sides, twice
/// it downstream) and the refinement box around the circle, up to 1.3 times the top.
fn case_boxes(spec: &SiteSpec) -> CaseBoxes {
    let (r, _) = site_circle(&spec.grid);
    let m = &spec.mesh;
    let top = spec
        .buildings
        .iter()
        .map(|b| b.height_m)
        .fold(0.0, f64::max)
        .max(spec.grid.node_m(0, 0, spec.grid.size[2] - 1)[2]);
    let half = r + m.margin_m;
    CaseBoxes {
        domain_min: [-half, -half, 0.0],
        domain_max: [half + m.margin_m, half, m.domain_height_m],
        refine_box_min: [-r - 10.0, -r - 10.0, 0.0],
        refine_box_max: [r + 10.0, r + 10.0, 1.3 * top],
    }
}

/// The case of one inlet direction.
fn case_for(spec: &SiteSpec, from_deg: f64) -> CaseSpec {
    let (_, centre) = site_circle(&spec.grid);
    let rot = downwind(from_deg);
    let m = &spec.mesh;
    let boxes = case_boxes(spec);
    let mut sample_points = Vec::with_capacity(spec.grid.len());
    let [nx, ny, nz] = spec.grid.size;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let p = spec.grid.node_m(i, j, k);
                let q = to_case([p[0], p[1]], centre, rot);
                sample_points.push([q[0], q[1], p[2]]);
            }
        }
    }
    CaseSpec {
        domain_min: boxes.domain_min,
        domain_max: boxes.domain_max,
        cell_m: m.cell_m,
        surface_level: m.surface_level,
        box_level: m.box_level,
        refine_box_min: boxes.refine_box_min,
        refine_box_max: boxes.refine_box_max,
        buildings: spec
            .buildings
            .iter()
            .map(|b| {
                let footprint = b.footprint_m.iter().map(|&p| to_case(p, centre, rot));
                Prism {
                    footprint_m: oriented(footprint.collect(), true),
                    height_m: b.height_m,
                }
            })
            .collect(),
        inlet_speed_mps: spec.reference_speed_mps,
        reference_height_m: spec.reference_height_m,
        roughness_length_m: spec.roughness_length_m,
        iterations: m.iterations,
        sample_points,
    }
}

/// Per direction, what the run and the sampled field look like.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct DirectionReport {
    pub direction_from_deg: f64,
    pub case: openfoam::CaseReport,
    /// Grid nodes the mesh did not contain although outside every building (closer to a wall
    /// than the snapped mesh reaches); set to zero like the walls.
    pub unresolved_nodes: usize,
    /// Mean |div U| dx / mean |U| over fluid nodes away from obstacles (0 for a perfectly
    /// solenoidal field; of order 1 would be noise).
    pub relative_divergence: f64,
}

/// How a caller steers a build while it runs.
pub struct BuildControl<'a> {
    /// Once set, the running OpenFOAM steps are killed and the build fails with
    /// [`openfoam::CaseError::Cancelled`] in its chain.
    pub cancel: &'a AtomicBool,
    /// Called from the case threads after each direction: `(done, total)`.
    pub on_direction: &'a (dyn Fn(usize, usize) + Sync),
    /// Keep each direction's case folder (to inspect it), or delete it once sampled (a
    /// server's disk: the full cases of a site take gigabytes).
    pub keep_cases: bool,
}

static NEVER_CANCELLED: AtomicBool = AtomicBool::new(false);

fn no_progress(_done: usize, _total: usize) {}

impl BuildControl<'static> {
    /// A build nobody cancels, that keeps its cases: the command line's.
    pub fn unattended() -> Self {
        Self {
            cancel: &NEVER_CANCELLED,
            on_direction: &no_progress,
            keep_cases: true,
        }
    }
}

/// Runs every direction (`jobs` at a time) in `work_dir` and writes the site folder `out_dir`.
/// A failed direction stops the others.
pub fn build_site(
    spec: &SiteSpec,
    work_dir: &Path,
    out_dir: &Path,
    jobs: usize,
    command: &str,
    control: &BuildControl,
) -> anyhow::Result<SiteManifest> {
    let mask = obstacle_mask(&spec.grid, &spec.buildings);
    let started = std::time::Instant::now();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let total = spec.directions_from_deg.len();
    let results = Mutex::new(Vec::new());
    let failure = Mutex::new(None);
    // Set by a failed direction: the other threads' running cases stop too.
    let failed = AtomicBool::new(false);
    let stop = || failed.load(Ordering::Relaxed) || control.cancel.load(Ordering::Relaxed);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let idx = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&from) = spec.directions_from_deg.get(idx) else {
                        return;
                    };
                    if stop() {
                        return;
                    }
                    match run_direction(spec, from, &mask, work_dir, &stop, control.keep_cases) {
                        Ok((r, data)) => {
                            eprintln!(
                                "{}: {from:5.1} deg done: {} cells, {} iterations{}, {:.0} s",
                                spec.name,
                                r.case.cells,
                                r.case.iterations,
                                if r.case.converged { " (converged)" } else { "" },
                                r.case.mesh_s + r.case.solve_s
                            );
                            results.lock().expect("results").push((idx, r, data));
                            (control.on_direction)(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                        }
                        Err(e) => {
                            let mut first = failure.lock().expect("failure");
                            // The first failure is the cause; the others were stopped by it.
                            if first.is_none() {
                                *first = Some(e.context(format!("{from} deg")));
                            }
                            failed.store(true, Ordering::Relaxed);
                            return;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().expect("failure") {
        return Err(e);
    }
    if control.cancel.load(Ordering::Relaxed) {
        return Err(openfoam::CaseError::Cancelled.into());
    }
    let mut runs = results.into_inner().expect("results");
    runs.sort_by_key(|(i, _, _)| *i);
    let g = spec.grid;
    let mut grids = Vec::with_capacity(runs.len());
    let mut reports = Vec::with_capacity(runs.len());
    for (_, report, data) in runs {
        grids.push(VectorGrid::new(
            g.origin_m.into(),
            g.spacing_m.into(),
            g.size,
            data,
        )?);
        reports.push(report);
    }
    let field = DirectionalField::new(
        spec.directions_from_deg.clone(),
        grids,
        spec.reference_speed_mps,
    )?;
    let fluid_nodes = mask.iter().filter(|&&m| m == 0).count();
    let quality = QualityFigures::of(&reports, fluid_nodes);
    let misses = quality.misses(&QUALITY);
    if spec.quality_gate && !misses.is_empty() {
        let kept = if control.keep_cases {
            format!(" (cases kept in {})", work_dir.display())
        } else {
            String::new()
        };
        return Err(anyhow::Error::new(QualityMiss { misses }).context(format!(
            "{}: the wind fields miss the quality gate{kept}",
            spec.name
        )));
    }
    let provenance = serde_json::json!({
        "produced_by": "OpenFOAM v1912 (Debian openfoam): blockMesh, snappyHexMesh, simpleFoam (steady RANS, standard k-epsilon), atmBoundaryLayerInlet* conditions, sets/cloud sampling (cellPoint)",
        "command": command,
        "layout": spec.layout,
        "import": spec.import,
        "mesh": spec.mesh,
        "wall_time_s": started.elapsed().as_secs_f64().round(),
        "parallel_cases": jobs,
        "quality": quality,
        "quality_gate": if spec.quality_gate { Some(QUALITY) } else { None },
        "directions": reports,
    });
    Ok(write_site_dir(
        out_dir,
        &spec.name,
        &spec.description,
        Some(spec.geo_origin),
        &field,
        &spec.buildings,
        spec.reference_height_m,
        spec.roughness_length_m,
        provenance,
    )?)
}

/// One direction's case, run; its report and the field on the site grid (ENU, x fastest).
/// Stops soon after `stop()` turns true (the caller cancelled, or another direction failed).
fn run_direction(
    spec: &SiteSpec,
    from_deg: f64,
    mask: &[u8],
    work_dir: &Path,
    stop: &dyn Fn() -> bool,
    keep_cases: bool,
) -> anyhow::Result<(DirectionReport, Vec<[f32; 3]>)> {
    let case = case_for(spec, from_deg);
    let dir = work_dir.join(format!("{}-{:03}", spec.name, from_deg.round() as i64));
    if dir.exists() {
        std::fs::remove_dir_all(&dir)?;
    }
    case.write(&dir)?;
    let outcome = openfoam::run_case(&case, &dir, stop);
    if !keep_cases || matches!(outcome, Err(openfoam::CaseError::Cancelled)) {
        let _ = std::fs::remove_dir_all(&dir);
    }
    let (report, samples) = outcome?;
    let (c, s) = downwind(from_deg);
    let mut unresolved = 0;
    let data: Vec<[f32; 3]> = samples
        .iter()
        .zip(mask)
        .map(|(u, &inside)| match (u, inside) {
            (_, 1) => [0.0; 3],
            (Some(u), _) => {
                // Case frame back to ENU: rotate by +angle.
                [
                    (c * u[0] - s * u[1]) as f32,
                    (s * u[0] + c * u[1]) as f32,
                    u[2] as f32,
                ]
            }
            (None, _) => {
                unresolved += 1;
                [0.0; 3]
            }
        })
        .collect();
    let report = DirectionReport {
        direction_from_deg: from_deg,
        case: report,
        unresolved_nodes: unresolved,
        relative_divergence: relative_divergence(&data, mask, &spec.grid),
    };
    Ok((report, data))
}

/// Mean |div U| dx / mean |U| over interior fluid nodes whose neighbours are all fluid.
pub fn relative_divergence(data: &[[f32; 3]], mask: &[u8], g: &GridSpec) -> f64 {
    let [nx, ny, nz] = g.size;
    if nx < 3 || ny < 3 || nz < 3 {
        return f64::NAN;
    }
    let at = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
    let (mut div_sum, mut speed_sum, mut n) = (0.0, 0.0, 0usize);
    for k in 1..nz - 1 {
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let nb = [
                    at(i - 1, j, k),
                    at(i + 1, j, k),
                    at(i, j - 1, k),
                    at(i, j + 1, k),
                    at(i, j, k - 1),
                    at(i, j, k + 1),
                    at(i, j, k),
                ];
                if nb.iter().any(|&q| mask[q] != 0) {
                    continue;
                }
                let d = (data[nb[1]][0] - data[nb[0]][0]) as f64 / (2.0 * g.spacing_m[0])
                    + (data[nb[3]][1] - data[nb[2]][1]) as f64 / (2.0 * g.spacing_m[1])
                    + (data[nb[5]][2] - data[nb[4]][2]) as f64 / (2.0 * g.spacing_m[2]);
                let u = data[nb[6]];
                div_sum += d.abs();
                speed_sum += ((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) as f64).sqrt();
                n += 1;
            }
        }
    }
    if n == 0 || speed_sum == 0.0 {
        return f64::NAN;
    }
    let dx = g.spacing_m.iter().copied().fold(f64::INFINITY, f64::min);
    (div_sum / n as f64) * dx / (speed_sum / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_have_the_promised_shape() {
        let campus = campus_layout();
        assert_eq!(campus.len(), 10);
        assert!(campus.iter().all(|b| (5.0..=35.0).contains(&b.height_m)));
        let city = city_layout();
        assert!(city.len() >= 64, "{}", city.len());
        assert_eq!(campus, campus_layout(), "seeded");
    }

    #[test]
    fn case_frame_puts_the_wind_along_plus_x() {
        // Wind from the North blows South: South (0, -1) maps to +x.
        let rot = downwind(0.0);
        let q = to_case([0.0, -10.0], [0.0, 0.0], rot);
        assert!((q[0] - 10.0).abs() < 1e-9 && q[1].abs() < 1e-9, "{q:?}");
        // From the West: East maps to +x.
        let q = to_case([10.0, 0.0], [0.0, 0.0], downwind(270.0));
        assert!((q[0] - 10.0).abs() < 1e-9 && q[1].abs() < 1e-9, "{q:?}");
    }

    fn options(tiny: bool) -> OwnSiteOptions {
        OwnSiteOptions {
            name: "town".into(),
            directions: 12,
            resolution_m: 5.0,
            tiny,
        }
    }

    /// An own-area site's grid covers its buildings with the documented margin and height;
    /// the CFD domain holds the grid; the tiny case keeps the extent on a coarse grid.
    #[test]
    fn an_own_site_is_sized_around_its_buildings() {
        let b = campus_layout();
        let spec = own_site(
            &options(false),
            b.clone(),
            GeoOrigin::default(),
            "test".into(),
            Default::default(),
        );
        let g = spec.grid;
        let far = |i: usize| g.origin_m[i] + (g.size[i] - 1) as f64 * g.spacing_m[i];
        for p in b.iter().flat_map(|b| &b.footprint_m) {
            for i in 0..2 {
                assert!(
                    p[i] - g.origin_m[i] >= 40.0 - 1e-9 && far(i) - p[i] >= 40.0 - 1e-9,
                    "{p:?} {g:?}"
                );
            }
        }
        let tallest = b.iter().map(|b| b.height_m).fold(0.0, f64::max);
        assert!(far(2) >= 1.5 * tallest, "{g:?}");
        assert_eq!(spec.directions_from_deg.len(), 12);
        assert_eq!(spec.directions_from_deg[3], 90.0);
        assert!(spec.quality_gate);
        assert!(spec.mesh.domain_height_m >= 4.0 * tallest);
        let (r, _) = site_circle(&g);
        let case = case_for(&spec, 0.0);
        assert!(case.domain_min[0] < -r && case.domain_max[1] > r);
        let tiny = own_site(
            &options(true),
            b,
            GeoOrigin::default(),
            "test".into(),
            Default::default(),
        );
        assert_eq!(tiny.directions_from_deg, vec![0.0, 180.0]);
        assert!(
            !tiny.quality_gate && tiny.grid.len() < 100,
            "{:?}",
            tiny.grid
        );
        let far_tiny =
            tiny.grid.origin_m[0] + (tiny.grid.size[0] - 1) as f64 * tiny.grid.spacing_m[0];
        assert!((far_tiny - far(0)).abs() < 1e-6);
        assert_eq!(options(false).min_building_m(), 5.0);
    }

    /// The gate passes the shipped sites' figures (residuals near 1e-3, divergence 0.01,
    /// 0.3 % unresolved) and fails a case stopped early, a noisy field or a coarse mesh.
    #[test]
    fn the_quality_gate_passes_the_shipped_sites_and_fails_bad_builds() {
        let fig = |r: f64, d: f64, u: f64| QualityFigures {
            max_residual: r,
            max_relative_divergence: d,
            max_unresolved_share: u,
        };
        assert!(fig(1.3e-3, 0.014, 0.003).misses(&QUALITY).is_empty());
        let m = fig(0.05, 0.014, 0.003).misses(&QUALITY);
        assert!(m.len() == 1 && m[0].contains("not converged"), "{m:?}");
        assert_eq!(fig(1e-3, 0.2, 0.1).misses(&QUALITY).len(), 2);
    }

    #[test]
    fn the_committed_sites_have_their_quality_figures() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("windfields");
        let of_site_dir = |dir: &Path| {
            let text = std::fs::read_to_string(dir.join("site.json")).ok()?;
            QualityFigures::of_site(dir, &serde_json::from_str(&text).ok()?)
        };
        for name in ["campus", "city", "helsinki-erottaja"] {
            let q = of_site_dir(&root.join(name)).unwrap();
            assert!(q.misses(&QUALITY).is_empty(), "{name}: {q:?}");
            assert!(
                q.max_residual > 1e-5 && q.max_relative_divergence > 1e-4,
                "{name}: {q:?}"
            );
        }
        // City's unresolved nodes (79 to 118 of 39,366): the computed share.
        let city = of_site_dir(&root.join("city")).unwrap();
        assert!(
            (city.max_unresolved_share - 118.0 / 39_366.0).abs() < 2e-3,
            "{city:?}"
        );
        assert!(of_site_dir(&root.join("nowhere")).is_none());
    }

    #[test]
    fn the_cell_estimate_is_near_the_shipped_meshes() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let recorded = |name: &str| {
            let text =
                std::fs::read_to_string(root.join("windfields").join(name).join("site.json"))
                    .unwrap();
            let m: serde_json::Value = serde_json::from_str(&text).unwrap();
            m["provenance"]["directions"][0]["case"]["cells"]
                .as_f64()
                .unwrap()
        };
        let osm =
            std::fs::read_to_string(root.join("examples/sites/helsinki-erottaja.osm")).unwrap();
        let raw = crate::site::footprints::read_osm(&osm).unwrap();
        let options = OwnSiteOptions {
            name: "helsinki-erottaja".into(),
            directions: 12,
            resolution_m: 5.0,
            tiny: false,
        };
        let rules = crate::site::footprints::ImportRules {
            origin: None,
            area: None,
            min_size_m: options.min_building_m(),
        };
        let (b, origin, report) = crate::site::footprints::site_buildings(&raw, &rules).unwrap();
        let helsinki = own_site(&options, b, origin, String::new(), report);
        for (spec, name) in [
            (shipped_site(ShippedSite::Campus, false), "campus"),
            (shipped_site(ShippedSite::City, false), "city"),
            (helsinki, "helsinki-erottaja"),
        ] {
            let (estimate, real) = (estimated_cells(&spec) as f64, recorded(name));
            eprintln!("{name}: estimated {estimate}, meshed {real}");
            assert!(
                (estimate / real - 1.0).abs() < 0.1,
                "{name}: estimated {estimate}, meshed {real}"
            );
        }
    }

    #[test]
    fn a_uniform_field_has_no_divergence() {
        let g = GridSpec {
            origin_m: [0.0; 3],
            spacing_m: [5.0; 3],
            size: [4, 4, 4],
        };
        let data = vec![[3.0f32, 1.0, 0.0]; g.len()];
        assert_eq!(relative_divergence(&data, &vec![0; g.len()], &g), 0.0);
    }
}
