//! A scenario in a uniform steady wind, no turbulence, on straight legs between `points` (ENU m).
// Only some test modules fly scenarios.
#![allow(dead_code)]

use flightrisk::math::Vec3;
use flightrisk::sim::{PredictionError, Route, Scenario, SimParams, TurbulenceSpec, WindSpec};
use flightrisk::vehicle::{FlightProfile, VehicleParams};
use flightrisk::wind::InletDistribution;

pub fn scenario(
    points: &[[f64; 3]],
    speed_mps: f64,
    profile: FlightProfile,
    vehicle: VehicleParams,
    (wind_from_deg, wind_mps): (f64, f64),
    sim: SimParams,
) -> Scenario {
    Scenario {
        route: Route::new(
            points.iter().map(|p| Vec3::new(p[0], p[1], p[2])).collect(),
            vec![0.0; points.len()],
            speed_mps,
        )
        .unwrap(),
        vehicle,
        controller: profile.controller(),
        anemometer: profile.anemometer(),
        payload_kg: 0.0,
        mass_scaling: flightrisk::energy::MassScaling::m100(),
        density_kgpm3: 1.2,
        wind: WindSpec {
            site: None,
            inlet: InletDistribution::fixed(wind_from_deg, wind_mps).unwrap(),
            turbulence: TurbulenceSpec::Off,
        },
        prediction_error: PredictionError::NONE,
        sim,
    }
}
