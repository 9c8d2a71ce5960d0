//! Energy-model features from a simulated flight, defined exactly as the Matrice 100 data set
//! defines them (Rodrigues et al. 2021, processed by the CVaR paper's release).
//!
//! What the data's columns are, established on the raw flight `raw-sample/6.csv` against its GPS
//! track and on all 187 processed flights (quaternion body frame there is x right, y nose, z up):
//! * `airspeed`: magnitude of the *horizontal* velocity of the vehicle relative to the air,
//!   `|(v - w)_EN|` (a 2-D ultrasonic anemometer; in near-vertical climbs it reads below
//!   |vertspd| on about 40 % of rows, which a 3-D reading never would).
//! * `airspeed_x`, `airspeed_y`: components of that horizontal relative velocity along the
//!   vehicle's horizontal nose (forward) and left directions. Evidence: the data's `wind_angle`
//!   is a compass bearing of where the relative airflow comes from (world-referenced: on fast
//!   legs `psi - theta` clusters with circular R = 0.91 while `psi` alone spreads, R = 0.33), and
//!   `theta` is the nose heading counter-clockwise from North, so `cos(psi - theta)` projects on
//!   the nose: `airspeed_x > 0` on 99.4 % of fast legs.
//! * `vertspd`: ground velocity along the **body up axis**, `v . U` (not dh/dt: in level cruise
//!   at 12 m/s it averages +2.5 m/s; raw `velocity_z` is body-frame, corr 0.97 with the GPS
//!   velocity rotated into body z).
//! * `aoa`: nose pitch `atan2(F_z, U_z)` with F the nose axis and U the up axis in the world,
//!   **positive nose up** (negative in forward flight: -0.075 to -0.228 rad from 4 to 12 m/s).
//!   The paper calls it angle of attack.
//! * `density` (kg/m^3) and `payload` (kg) are static per flight.
//!
//! The anemometer's errors (rotor wash read in hover, a gain and an angle bias in cruise) are
//! those of the sensor the models were trained on; [`AnemometerModel`] reproduces them, fitted on
//! the training flights, so that simulated features look like recorded ones.

use crate::math::Vec3;
use crate::vehicle::calibration::AnemometerReader;
use crate::vehicle::{AnemometerModel, Attitude, AttitudeTrig};

/// One recorded instant of a simulated flight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightSample {
    /// Time since take-off, s.
    pub t_s: f64,
    /// Position, ENU m.
    pub p_m: Vec3,
    /// Ground velocity, ENU m/s.
    pub v_mps: Vec3,
    /// Velocity relative to the air (ground velocity minus total wind), ENU m/s.
    pub v_air_mps: Vec3,
    pub attitude: Attitude,
}

/// Time-varying features of one step, in the data set's definitions and units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FeatureRow {
    /// m/s.
    pub airspeed_mps: f32,
    /// m/s, along the horizontal nose direction.
    pub airspeed_x_mps: f32,
    /// m/s, along the horizontal left direction.
    pub airspeed_y_mps: f32,
    /// m/s, ground velocity along body up.
    pub vertspd_mps: f32,
    /// rad, nose pitch, positive up.
    pub aoa_rad: f32,
}

/// A flight's features at the model's sample period.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FeatureSequence {
    pub rows: Vec<FeatureRow>,
    /// Air density, kg/m^3.
    pub density_kgpm3: f32,
    /// Payload, kg.
    pub payload_kg: f32,
}

impl FeatureRow {
    /// The row in the models' input order: airspeed, airspeed_x, airspeed_y, vertspd, aoa
    /// ([`crate::energy::tcn::TIME_VARYING_FEATURES`]).
    pub fn to_array(&self) -> [f32; 5] {
        [
            self.airspeed_mps,
            self.airspeed_x_mps,
            self.airspeed_y_mps,
            self.vertspd_mps,
            self.aoa_rad,
        ]
    }

    /// Features of one simulated instant, the air-relative velocity read through `anemometer`.
    pub fn from_sample(s: &FlightSample, anemometer: &AnemometerReader) -> Self {
        Self::from_trig(s, anemometer, &s.attitude.trig())
    }

    /// [`Self::from_sample`] with the trigonometry of the sample's attitude already known
    /// (the dynamics computed it for the thrust axis).
    pub fn from_trig(s: &FlightSample, anemometer: &AnemometerReader, trig: &AttitudeTrig) -> Self {
        // Columns of R = Rz(yaw) Ry(pitch) Rx(roll) (body FLU to ENU): the nose's vertical
        // part, the left axis and the up axis.
        let ((sr, cr), (sp, cp), (sy, cy)) = (trig.roll, trig.pitch, trig.yaw);
        let nose_z = -sp;
        let (lx, ly) = (sp * sr, cr);
        let left = (cy * lx - sy * ly, sy * lx + cy * ly);
        let (ux, uy) = (sp * cr, -sr);
        let up = Vec3::new(cy * ux - sy * uy, sy * ux + cy * uy, cp * cr);
        let aoa = nose_z.atan2(up.z);
        let vertspd = s.v_mps.dot(&up);
        let (ve, vn) = (s.v_air_mps.x, s.v_air_mps.y);
        let lh = crate::math::horizontal_norm(left.0, left.1).max(1e-12);
        let (left_e, left_n) = (left.0 / lh, left.1 / lh);
        // Horizontal nose direction: the horizontal left direction turned 90 degrees clockwise.
        let (fwd_e, fwd_n) = (left_n, -left_e);
        let (airspeed, x, y) = anemometer.read(ve * fwd_e + vn * fwd_n, ve * left_e + vn * left_n);
        Self {
            airspeed_mps: airspeed as f32,
            airspeed_x_mps: x as f32,
            airspeed_y_mps: y as f32,
            vertspd_mps: vertspd as f32,
            aoa_rad: aoa as f32,
        }
    }
}

/// The feature sequence of a simulated flight.
pub fn features_from_samples(
    samples: &[FlightSample],
    density_kgpm3: f64,
    payload_kg: f64,
    anemometer: &AnemometerModel,
) -> FeatureSequence {
    let reader = anemometer.reader();
    let mut yaw = crate::math::SinCosCache::default();
    FeatureSequence {
        rows: samples
            .iter()
            .map(|s| {
                let trig = s.attitude.trig_with_yaw(yaw.of(s.attitude.yaw_rad));
                FeatureRow::from_trig(s, &reader, &trig)
            })
            .collect(),
        density_kgpm3: density_kgpm3 as f32,
        payload_kg: payload_kg as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn sample(v: Vec3, wind: Vec3, att: Attitude) -> FlightSample {
        FlightSample {
            t_s: 0.0,
            p_m: Vec3::zeros(),
            v_mps: v,
            v_air_mps: v - wind,
            attitude: att,
        }
    }

    /// Flying North at 10 m/s, nose North, pitched forward, in still air: positive airspeed_x,
    /// zero airspeed_y, negative aoa, positive vertspd (ground velocity has a body-up part).
    #[test]
    fn forward_flight_signs_match_the_data() {
        let att = Attitude {
            roll_rad: 0.0,
            pitch_rad: 0.2,
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        let f = FeatureRow::from_sample(
            &sample(Vec3::new(0.0, 10.0, 0.0), Vec3::zeros(), att),
            &AnemometerModel::IDEAL.reader(),
        );
        assert_abs_diff_eq!(f.airspeed_mps, 10.0, epsilon = 1e-5);
        assert_abs_diff_eq!(f.airspeed_x_mps, 10.0, epsilon = 1e-5);
        assert_abs_diff_eq!(f.airspeed_y_mps, 0.0, epsilon = 1e-5);
        assert_abs_diff_eq!(f.aoa_rad, -0.2, epsilon = 1e-6);
        assert_abs_diff_eq!(f.vertspd_mps as f64, 10.0 * 0.2f64.sin(), epsilon = 1e-5);
    }

    /// Hovering facing East with wind from the North (blowing South): the vehicle moves North
    /// relative to the air, which is its left, so airspeed_y > 0 and airspeed_x = 0.
    #[test]
    fn cross_wind_from_the_left_gives_positive_airspeed_y() {
        let att = Attitude::default();
        let f = FeatureRow::from_sample(
            &sample(Vec3::zeros(), Vec3::new(0.0, -4.0, 0.0), att),
            &AnemometerModel::IDEAL.reader(),
        );
        assert_abs_diff_eq!(f.airspeed_y_mps, 4.0, epsilon = 1e-5);
        assert_abs_diff_eq!(f.airspeed_x_mps, 0.0, epsilon = 1e-5);
        // Vertical relative motion does not enter the 2-D anemometer.
        let f = FeatureRow::from_sample(
            &sample(Vec3::new(0.0, 0.0, 3.0), Vec3::zeros(), att),
            &AnemometerModel::IDEAL.reader(),
        );
        assert_abs_diff_eq!(f.airspeed_mps, 0.0, epsilon = 1e-6);
        assert_abs_diff_eq!(f.vertspd_mps, 3.0, epsilon = 1e-6);
    }
}
