//! Sites: where a route is flown. A site has a steady wind model (CFD fields per inlet direction),
//! a horizontal extent, optionally a WGS84 reference and buildings. The catalogue loads the
//! sites the service knows once, and shares them behind `Arc`.

mod catalog;
pub mod footprints;
pub mod format;
pub mod import;

pub use catalog::{CatalogError, HAWKINS_DESCRIPTION, SiteCatalog};

use crate::geometry::Prism;
use crate::math::{GeoOrigin, Vec3};
use crate::wind::DirectionalField;
use std::sync::Arc;

/// One site.
#[derive(Debug, Clone)]
pub struct Site {
    /// Short identifier used in requests (`"hawkins"`).
    pub name: String,
    /// Human-readable provenance: what produced the field.
    pub description: String,
    /// CFD wind fields per inlet direction, ENU.
    pub field: Arc<DirectionalField>,
    /// WGS84 position of the ENU origin, when known; WGS84 routes need it.
    pub geo_origin: Option<GeoOrigin>,
    /// Buildings as extruded footprints; routes must not cross them.
    pub buildings: Vec<Prism>,
}

impl Site {
    /// Horizontal extent of the wind field: (min corner, max corner), ENU m.
    pub fn bounds_m(&self) -> (Vec3, Vec3) {
        self.field.bounds_m()
    }

    /// Whether a point lies inside the field horizontally (altitude is not bounded: a slice or
    /// the top layer extends upwards).
    pub fn contains_horizontally(&self, p: &Vec3) -> bool {
        let (lo, hi) = self.bounds_m();
        const TOL_M: f64 = 1e-6;
        p.x >= lo.x - TOL_M && p.x <= hi.x + TOL_M && p.y >= lo.y - TOL_M && p.y <= hi.y + TOL_M
    }

    /// First building the straight segment `a -> b` passes through, if any.
    pub fn first_building_hit(&self, a: &Vec3, b: &Vec3) -> Option<usize> {
        self.buildings
            .iter()
            .position(|bld| bld.intersects_segment(a, b))
    }
}
