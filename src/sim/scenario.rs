use super::{PredictionError, Route};
use crate::site::Site;
use crate::vehicle::{AnemometerModel, ControllerParams, VehicleParams};
use crate::wind::InletDistribution;
use std::sync::Arc;

/// Turbulence added to the steady wind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TurbulenceSpec {
    /// Steady wind only.
    Off,
    /// MIL-F-8785C Dryden turbulence. `w20_mps = None` uses each run's sampled inlet speed as
    /// the 20-ft wind (inlet speeds are given at the site's reference height, usually 10 m, so
    /// this slightly overstates the intensity: the conservative side).
    Dryden { w20_mps: Option<f64> },
}

/// Where the wind comes from.
#[derive(Debug, Clone)]
pub struct WindSpec {
    /// The site's CFD fields; `None` means a uniform wind equal to the sampled inlet.
    pub site: Option<Arc<Site>>,
    /// Per-run inlet direction and speed.
    pub inlet: InletDistribution,
    pub turbulence: TurbulenceSpec,
}

/// Integration and termination settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimParams {
    /// Integration step, s. Default 0.1, half the attitude time constant: the attitude lag is
    /// integrated exactly, and Case 1's energy differs from a 0.025 s step by about 0.1 %
    /// (`tests/it/engine.rs`, step convergence), far inside the energy model's own error.
    pub dt_s: f64,
    /// Period of recorded samples, s; must be a whole multiple of `dt_s`. Set to the energy
    /// model's sample period.
    pub sample_period_s: f64,
    /// A run fails as timed out after `timeout_factor x nominal duration + timeout_margin_s`.
    pub timeout_factor: f64,
    /// See `timeout_factor`, s. Default 60.
    pub timeout_margin_s: f64,
    /// A run fails when it strays farther than this from its leg, m. Default 30.
    pub max_track_error_m: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            dt_s: 0.1,
            sample_period_s: 0.1,
            timeout_factor: 3.0,
            timeout_margin_s: 60.0,
            max_track_error_m: 30.0,
        }
    }
}

/// Everything one assessment simulates, validated.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub route: Route,
    pub vehicle: VehicleParams,
    pub controller: ControllerParams,
    /// The sensor the energy model's airspeed features are read through.
    pub anemometer: AnemometerModel,
    /// Payload mass, kg.
    pub payload_kg: f64,
    /// How the energy model, fitted on one airframe, answers for this one's total mass.
    pub mass_scaling: crate::energy::MassScaling,
    /// Air density, kg/m^3 (drag, and the energy model's static feature).
    pub density_kgpm3: f64,
    pub wind: WindSpec,
    /// Scales each completed run's energy; what the real flights scatter beyond the simulation.
    pub prediction_error: PredictionError,
    pub sim: SimParams,
}

impl Scenario {
    /// Total mass at take-off, kg.
    pub fn total_mass_kg(&self) -> f64 {
        self.vehicle.mass_kg + self.payload_kg
    }

    /// Heaviest total mass anywhere on the route, kg (what the vehicle must lift).
    pub fn heaviest_total_mass_kg(&self) -> f64 {
        self.vehicle.mass_kg + self.route.heaviest_payload_kg(self.payload_kg)
    }

    /// Duration of the route flown at its still-air commanded speeds
    /// ([`crate::vehicle::leg_speed_mps`]), hovers and waits on the ground included, s.
    pub fn nominal_duration_s(&self) -> f64 {
        self.nominal_airborne_s() + self.route.total_ground_wait_s()
    }

    /// [`Self::nominal_duration_s`] without the waits on the ground: what a run records
    /// samples for, s.
    pub fn nominal_airborne_s(&self) -> f64 {
        self.sortie_nominal_duration_s(0..=self.route.points_m().len() - 1)
    }

    /// Energy of the waits on the ground, motors off, kJ: the same in every run, and not
    /// scaled by the prediction error.
    pub fn ground_wait_energy_kj(&self) -> f64 {
        self.route
            .ground_stops()
            .iter()
            .map(|g| super::ground_wait_energy_kj(g.wait_s))
            .sum()
    }

    /// Nominal duration of the route's waypoints `waypoints` (a sortie), hovers included, s.
    pub fn sortie_nominal_duration_s(&self, waypoints: std::ops::RangeInclusive<usize>) -> f64 {
        let (a, b) = (*waypoints.start(), *waypoints.end());
        let legs: f64 = self.route.points_m()[a..=b]
            .windows(2)
            .zip(&self.route.leg_speeds_mps()[a..b])
            .map(|(w, &v)| self.controller.still_air_leg_time_s(&w[0], &w[1], v))
            .sum();
        legs + self.route.hover_s()[a..=b].iter().sum::<f64>()
    }
}
