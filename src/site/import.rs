//! Site importers: wind fields others computed, written as a site folder ([`super::format`])
//! with their provenance. The readers are in [`crate::wind`]; this adds names, the ENU
//! reference and the manifest.

use super::HAWKINS_DESCRIPTION;
use super::format::{FormatError, SiteManifest, write_site_dir};
use crate::math::GeoOrigin;
use crate::wind::{DirectionalField, DirectionalFieldError, hawkins, vtk};
use std::path::{Path, PathBuf};

/// Why an import failed.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(transparent)]
    Hawkins(#[from] hawkins::HawkinsError),
    #[error(transparent)]
    Vtk(#[from] vtk::VtkError),
    #[error(transparent)]
    Field(#[from] DirectionalFieldError),
    #[error(transparent)]
    Format(#[from] FormatError),
}

/// The hawkins map of a data directory (`windfields/hawkins/` under it) as site `hawkins`.
pub fn import_hawkins(data_dir: &Path, out: &Path) -> Result<SiteManifest, ImportError> {
    let dir = hawkins::dir_in(data_dir);
    let map = hawkins::read_hawkins(&dir)?;
    Ok(write_site_dir(
        out,
        "hawkins",
        HAWKINS_DESCRIPTION,
        None,
        &map.field,
        &[],
        10.0,
        0.1,
        serde_json::json!({
            "produced_by": "external (CMU AirLab), converted by flightrisk",
            "command": "flightrisk windfield import hawkins",
            "source": dir.display().to_string(),
        }),
    )?)
}

/// One VTK structured grid per inlet direction, in the site's ENU metres.
#[derive(Debug, Clone)]
pub struct VtkImport {
    pub name: String,
    /// `(direction the wind comes from, deg; file)`, in any order.
    pub directions: Vec<(f64, PathBuf)>,
    /// Point array holding the velocity (default: the first 3-component one).
    pub array: Option<String>,
    /// Inlet speed the fields were computed for, m/s.
    pub reference_speed_mps: f64,
    pub reference_height_m: f64,
    pub roughness_length_m: f64,
    pub geo_origin: Option<GeoOrigin>,
}

/// Writes the VTK fields of `spec` as a site folder.
pub fn import_vtk(spec: &VtkImport, out: &Path) -> Result<SiteManifest, ImportError> {
    let mut pairs = spec.directions.clone();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let grids = pairs
        .iter()
        .map(|(_, f)| vtk::read_vtk(f, spec.array.as_deref()))
        .collect::<Result<Vec<_>, _>>()?;
    let field = DirectionalField::new(
        pairs.iter().map(|p| p.0).collect(),
        grids,
        spec.reference_speed_mps,
    )?;
    Ok(write_site_dir(
        out,
        &spec.name,
        "imported from VTK",
        spec.geo_origin,
        &field,
        &[],
        spec.reference_height_m,
        spec.roughness_length_m,
        serde_json::json!({
            "produced_by": "VTK files, converted by flightrisk",
            "command": format!("flightrisk windfield import vtk --name {} ...", spec.name),
            "files": pairs.iter().map(|(d, f)| format!("{d}={}", f.display())).collect::<Vec<_>>(),
        }),
    )?)
}
