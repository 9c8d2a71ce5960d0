//! Sizing an own-area site (the grid and CFD domain around uploaded buildings) before any
//! OpenFOAM runs.

use super::case::{case_boxes, site_circle};
use super::{MeshSettings, SiteSpec};
use crate::geometry::Prism;
use crate::geometry::planar::signed_area_m2;
use crate::math::GeoOrigin;
use crate::site::format::GridSpec;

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
