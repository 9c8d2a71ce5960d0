//! Wind: steady site fields (gridded CFD per inlet direction, or uniform), inlet sampling, and
//! Dryden turbulence.
//!
//! Direction convention at the edge of this module: an inlet direction is the compass bearing
//! the wind blows **from** (meteorological, degrees clockwise from North). Vectors are ENU m/s.

mod directional;
mod dryden;
mod grid;
pub mod hawkins;
mod inlet;
pub mod vtk;

pub use directional::{BlendedField, DirectionalField, DirectionalFieldError};
pub use dryden::{DrydenTurbulence, dryden_scales};
pub use grid::{GridError, VectorGrid};
pub use inlet::{
    InletCondition, InletDistribution, InletError, InletNormal, MAX_MIXTURE_COMPONENTS,
};

use crate::math::{Vec3, bearing_to_enu_unit};

/// A steady wind field: the mean wind velocity at a point.
pub trait WindField: Send + Sync {
    /// Steady wind velocity (ENU, m/s) at `p_enu_m` (ENU, m).
    fn velocity_at(&self, p_enu_m: &Vec3) -> Vec3;
}

/// The same wind everywhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniformWind {
    /// Wind velocity, ENU m/s.
    pub velocity_enu_mps: Vec3,
}

impl UniformWind {
    /// Horizontal wind of `speed_mps` blowing from compass bearing `from_deg`.
    pub fn from_bearing(from_deg: f64, speed_mps: f64) -> Self {
        Self {
            velocity_enu_mps: -bearing_to_enu_unit(from_deg) * speed_mps,
        }
    }
}

impl WindField for UniformWind {
    fn velocity_at(&self, _p: &Vec3) -> Vec3 {
        self.velocity_enu_mps
    }
}

/// The steady wind of one Monte Carlo run: a site field realised at a sampled inlet condition.
#[derive(Debug, Clone)]
pub enum SteadyWind<'a> {
    Uniform(UniformWind),
    Gridded(BlendedField<'a>),
    /// A blend computed once for the run (small grids, where that is cheaper than blending at
    /// every lookup).
    Premixed(VectorGrid),
}

impl WindField for SteadyWind<'_> {
    #[inline]
    fn velocity_at(&self, p: &Vec3) -> Vec3 {
        match self {
            SteadyWind::Uniform(u) => u.velocity_at(p),
            SteadyWind::Gridded(g) => g.velocity_at(p),
            SteadyWind::Premixed(g) => g.sample(p),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn wind_from_north_blows_south() {
        let w = UniformWind::from_bearing(0.0, 5.0);
        assert_abs_diff_eq!(
            w.velocity_enu_mps,
            Vec3::new(0.0, -5.0, 0.0),
            epsilon = 1e-12
        );
        let w = UniformWind::from_bearing(270.0, 2.0);
        assert_abs_diff_eq!(
            w.velocity_enu_mps,
            Vec3::new(2.0, 0.0, 0.0),
            epsilon = 1e-12
        );
    }
}
