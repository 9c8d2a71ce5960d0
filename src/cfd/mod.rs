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

mod build;
mod case;
mod layouts;
mod own_area;
mod quality;
mod spec;

pub use build::{BuildControl, BuildFailure, DirectionReport, build_site};
pub use layouts::{ShippedSite, campus_layout, city_layout, shipped_site};
pub use own_area::{OwnSiteOptions, SURFACE_SHELL_CELLS, estimated_cells, own_site};
pub use quality::{QUALITY, QualityFigures, QualityGate, QualityMiss, relative_divergence};
pub use spec::{MeshSettings, SiteSpec};

#[cfg(test)]
use case::{case_for, downwind, site_circle, to_case};

#[cfg(test)]
mod tests;
