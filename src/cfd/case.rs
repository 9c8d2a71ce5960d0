//! One inlet direction's OpenFOAM case: the site rotated so that the wind blows along +x.

use super::SiteSpec;
use super::openfoam::CaseSpec;
use crate::geometry::Prism;
use crate::geometry::planar::oriented;
use crate::math::bearing_to_enu_unit;
use crate::site::format::GridSpec;

/// Half the diagonal of the grid's horizontal extent, m, and its centre.
pub(super) fn site_circle(g: &GridSpec) -> (f64, [f64; 2]) {
    let w = (g.size[0] - 1) as f64 * g.spacing_m[0];
    let d = (g.size[1] - 1) as f64 * g.spacing_m[1];
    (
        0.5 * (w * w + d * d).sqrt(),
        [g.origin_m[0] + w / 2.0, g.origin_m[1] + d / 2.0],
    )
}

/// Rotation that maps the downwind direction of `from_deg` onto +x: (cos, sin) of its angle.
pub(super) fn downwind(from_deg: f64) -> (f64, f64) {
    let d = bearing_to_enu_unit(from_deg + 180.0);
    (d.x, d.y)
}

/// ENU (relative to `centre`) into the case frame.
pub(super) fn to_case([x, y]: [f64; 2], centre: [f64; 2], (c, s): (f64, f64)) -> [f64; 2] {
    let (dx, dy) = (x - centre[0], y - centre[1]);
    [c * dx + s * dy, -s * dx + c * dy]
}

/// A case's domain and refinement box, case frame, m: the same for every inlet direction.
pub(super) struct CaseBoxes {
    pub(super) domain_min: [f64; 3],
    pub(super) domain_max: [f64; 3],
    pub(super) refine_box_min: [f64; 3],
    pub(super) refine_box_max: [f64; 3],
}

/// The domain around the site's bounding circle (the margin upstream and to the sides, twice
/// it downstream) and the refinement box around the circle, up to 1.3 times the top.
pub(super) fn case_boxes(spec: &SiteSpec) -> CaseBoxes {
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
pub(super) fn case_for(spec: &SiteSpec, from_deg: f64) -> CaseSpec {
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
