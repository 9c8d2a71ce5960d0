//! The Matrice 100 as measured: rotor and body drag, how its DJI waypoint missions fly, and its
//! anemometer, fitted on the training and validation flights of `models/split.json` by
//! `flightrisk validate --calibrate`, which writes `models/flight-profile.json`. The file is
//! compiled in, so the engine's defaults are always the committed fit.

use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// The committed fit (see the module doc).
pub const CALIBRATION_FILE: &str = "models/flight-profile.json";

const CALIBRATION_JSON: &str = include_str!("../../models/flight-profile.json");

/// Everything fitted on the real flights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct M100Calibration {
    /// The command that wrote the file.
    pub generated_by: String,
    /// Flights the constants were fitted on (training and validation sets only).
    pub fitted_on_flights: Vec<u32>,
    pub drag: DragFit,
    pub waypoint: WaypointFit,
    pub anemometer: AnemometerModel,
}

impl M100Calibration {
    /// The airframe with this fit's drag (the rest the Matrice 100's defaults).
    pub fn airframe(&self) -> super::VehicleParams {
        let d = self.drag;
        super::VehicleParams {
            drag_linear_kgps: d.linear_kgps,
            drag_coefficient: d.drag_coefficient,
            drag_area_m2: d.drag_area_m2,
            ..super::VehicleParams::default()
        }
    }
}

/// Drag on the air-relative velocity `u`: `F = -(linear_kgps + 1/2 rho Cd A |u|) u`. The
/// linear part is the rotors' (blade flapping and induced drag, proportional to the airspeed);
/// the quadratic part is the airframe's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragFit {
    /// N per m/s.
    pub linear_kgps: f64,
    pub drag_coefficient: f64,
    /// Reference area of `drag_coefficient`, m^2 (fixed, not fitted).
    pub drag_area_m2: f64,
}

/// How a DJI waypoint mission flies the Matrice 100.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointFit {
    /// Along-track acceleration from a stop, m/s^2.
    pub accel_mps2: f64,
    /// Braking into a stop, m/s^2.
    pub brake_mps2: f64,
    /// Yaw rate of the turn in place at a corner, deg/s.
    pub corner_yaw_rate_dps: f64,
    /// Climb rate, m/s.
    pub climb_mps: f64,
    /// Deceleration of the climb into the cruise height, m/s^2.
    pub climb_stop_decel_mps2: f64,
    /// Descent rate above `descent_fast_above_m`, m/s.
    pub descent_fast_mps: f64,
    /// m above the take-off point.
    pub descent_fast_above_m: f64,
    /// Descent rate below `descent_slow_below_m` (linear in height in between), m/s.
    pub descent_slow_mps: f64,
    /// m above the take-off point.
    pub descent_slow_below_m: f64,
}

/// The Matrice 100's 2-D ultrasonic anemometer as the energy models saw it in training: it reads
/// the rotor wash in hover and a scaled, rotated air-relative velocity in cruise. A reading is
/// `A u` (u the true horizontal air-relative velocity in body axes, A a rotation by
/// `angle_bias_deg` times `gain`), its magnitude raised to `sqrt(|A u|^2 + floor^2)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnemometerModel {
    pub gain: f64,
    /// Rotation of the reading from the true flow, degrees counter-clockwise (seen from above).
    pub angle_bias_deg: f64,
    /// Reading in hover in still air (rotor wash), m/s.
    pub wash_floor_mps: f64,
}

impl AnemometerModel {
    /// An ideal sensor: reads the true flow.
    pub const IDEAL: Self = Self {
        gain: 1.0,
        angle_bias_deg: 0.0,
        wash_floor_mps: 0.0,
    };

    /// The sensor ready to read: its rotation and gain as one matrix, computed once per flight
    /// instead of at every sample.
    pub fn reader(&self) -> AnemometerReader {
        let (s, c) = self.angle_bias_deg.to_radians().sin_cos();
        AnemometerReader {
            a: self.gain * c,
            c: self.gain * s,
            floor_sq: self.wash_floor_mps * self.wash_floor_mps,
        }
    }

    /// The reading `(magnitude, nose component, left component)` of the true horizontal
    /// air-relative velocity `(x, y)` in body nose/left axes, m/s.
    pub fn read(&self, x: f64, y: f64) -> (f64, f64, f64) {
        self.reader().read(x, y)
    }

    /// The inverse of [`Self::read`]: the true horizontal air-relative velocity
    /// `(speed, nose, left)` behind a reading, m/s; readings at or below the wash floor are
    /// still air.
    pub fn true_flow(&self, magnitude: f64, x: f64, y: f64) -> (f64, f64, f64) {
        let rotated_sq =
            (magnitude * magnitude - self.wash_floor_mps * self.wash_floor_mps).max(0.0);
        let h = x.hypot(y);
        if rotated_sq < 1e-18 || h < 1e-12 {
            return (0.0, 0.0, 0.0);
        }
        let speed = rotated_sq.sqrt() / self.gain;
        let (s, c) = (-self.angle_bias_deg).to_radians().sin_cos();
        let (ux, uy) = (x / h, y / h);
        (speed, speed * (c * ux - s * uy), speed * (s * ux + c * uy))
    }
}

/// [`AnemometerModel`] as `A = [[a, -c], [c, a]]` and the squared wash floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnemometerReader {
    a: f64,
    c: f64,
    floor_sq: f64,
}

impl AnemometerReader {
    /// See [`AnemometerModel::read`].
    #[inline]
    pub fn read(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let (mx, my) = (self.a * x - self.c * y, self.c * x + self.a * y);
        let m2 = mx * mx + my * my;
        let mag = (m2 + self.floor_sq).sqrt();
        if m2 < 1e-18 {
            return (mag, 0.0, 0.0);
        }
        let k = mag / m2.sqrt();
        (mag, mx * k, my * k)
    }
}

/// The committed calibration (parsed once).
pub fn m100() -> &'static M100Calibration {
    static CAL: OnceLock<M100Calibration> = OnceLock::new();
    CAL.get_or_init(|| {
        serde_json::from_str(CALIBRATION_JSON).expect("models/flight-profile.json is valid")
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn the_committed_calibration_parses_and_is_physical() {
        let c = m100();
        assert!(c.drag.linear_kgps >= 0.0 && c.drag.drag_coefficient >= 0.0);
        assert!(c.waypoint.descent_slow_below_m <= c.waypoint.descent_fast_above_m);
        assert!(c.anemometer.gain > 0.5 && c.anemometer.gain < 2.0);
    }

    #[test]
    fn anemometer_reads_the_wash_in_hover_and_rotates_cruise_flow() {
        let a = AnemometerModel {
            gain: 2.0,
            angle_bias_deg: 90.0,
            wash_floor_mps: 3.0,
        };
        assert_eq!(a.read(0.0, 0.0), (3.0, 0.0, 0.0));
        // 2 m/s on the nose reads 4 m/s turned to the left, magnitude 5 with the floor.
        let (m, x, y) = a.read(2.0, 0.0);
        assert_abs_diff_eq!(m, 5.0, epsilon = 1e-12);
        assert_abs_diff_eq!(x, 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(y, 5.0, epsilon = 1e-12);
        assert_eq!(AnemometerModel::IDEAL.read(3.0, -4.0), (5.0, 3.0, -4.0));
    }

    #[test]
    fn true_flow_inverts_a_reading() {
        let a = m100().anemometer;
        for (x, y) in [(8.0, 0.5), (-2.0, 3.0), (0.3, -6.0)] {
            let (m, rx, ry) = a.read(x, y);
            let (speed, tx, ty) = a.true_flow(m, rx, ry);
            assert_abs_diff_eq!(tx, x, epsilon = 1e-9);
            assert_abs_diff_eq!(ty, y, epsilon = 1e-9);
            assert_abs_diff_eq!(speed, f64::hypot(x, y), epsilon = 1e-9);
        }
        let (m, rx, ry) = a.read(0.0, 0.0);
        assert_eq!(a.true_flow(m, rx, ry), (0.0, 0.0, 0.0));
    }
}
