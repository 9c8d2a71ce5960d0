//! What a site build is asked for: the site, its buildings and the mesh.

use crate::geometry::Prism;
use crate::math::GeoOrigin;
use crate::site::format::GridSpec;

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
    /// Whether a build whose figures miss [`QUALITY`](super::QUALITY) fails (off for `--tiny` smoke cases,
    /// which stop after a few iterations by design).
    pub quality_gate: bool,
}
