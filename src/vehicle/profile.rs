//! Named flight profiles: which controller settings and which anemometer a route is flown with.

use super::ControllerParams;
use super::calibration::{self, AnemometerModel, WaypointFit};

/// Named flight profiles: how the autopilot flies a route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightProfile {
    /// A DJI Matrice 100 in a DJI waypoint mission, calibrated on the real flights
    /// (`models/flight-profile.json`): ground speed held, acceleration and braking limits, a
    /// stop and a yaw in place at corners, a slow-down at the top of the climb, a descent that
    /// slows near the ground; the anemometer modelled as the energy models saw it.
    #[default]
    #[serde(alias = "dji-waypoint")]
    DjiWaypoint,
    /// Airspeed held, no turn in place, one descent rate, an ideal anemometer: the simulator
    /// of the CVaR paper, kept to compare with its case study.
    #[serde(alias = "airspeed-hold")]
    AirspeedHold,
}

impl FlightProfile {
    pub const ALL: [FlightProfile; 2] = [FlightProfile::DjiWaypoint, FlightProfile::AirspeedHold];

    /// The profile's name on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            FlightProfile::DjiWaypoint => "dji_waypoint",
            FlightProfile::AirspeedHold => "airspeed_hold",
        }
    }

    /// The controller settings of the profile, with the committed fit.
    pub fn controller(self) -> ControllerParams {
        self.controller_with(&calibration::m100().waypoint)
    }

    /// The controller settings of the profile with waypoint constants `w` (a vehicle fitted
    /// from its own flights flies its own; the airspeed_hold profile ignores them).
    pub fn controller_with(self, w: &WaypointFit) -> ControllerParams {
        match self {
            FlightProfile::AirspeedHold => ControllerParams::default(),
            FlightProfile::DjiWaypoint => {
                ControllerParams {
                    // The velocity loop needs headroom above the planned braking to follow it.
                    max_horizontal_accel_mps2: w.brake_mps2.max(w.accel_mps2) + 1.0,
                    max_climb_mps: w.climb_mps,
                    max_descent_mps: w.descent_fast_mps,
                    descent_slow_mps: w.descent_slow_mps,
                    descent_slow_below_m: w.descent_slow_below_m,
                    descent_fast_above_m: w.descent_fast_above_m,
                    ground_speed_hold: true,
                    speed_ramp_mps2: Some(w.accel_mps2),
                    corner_yaw_rate_dps: Some(w.corner_yaw_rate_dps),
                    stop_decel_mps2: w.brake_mps2,
                    vertical_stop_decel_mps2: w.climb_stop_decel_mps2,
                    ..ControllerParams::default()
                }
            }
        }
    }

    /// The anemometer the energy model's features are read through, with the committed fit.
    pub fn anemometer(self) -> AnemometerModel {
        self.anemometer_with(calibration::m100().anemometer)
    }

    /// The anemometer of the profile when the vehicle's fitted sensor is `fitted`.
    pub fn anemometer_with(self, fitted: AnemometerModel) -> AnemometerModel {
        match self {
            FlightProfile::AirspeedHold => AnemometerModel::IDEAL,
            FlightProfile::DjiWaypoint => fitted,
        }
    }
}
