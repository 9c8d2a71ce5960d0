use crate::math::GRAVITY_MPS2;

/// Vehicle parameters. Defaults describe a DJI Matrice 100 with its TB47D battery, the vehicle of
/// the Rodrigues et al. (2021) flight data set the energy models are trained on.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleParams {
    /// Mass with battery, without payload, kg. Default 3.71 (data set's reported take-off mass).
    pub mass_kg: f64,
    /// Maximum tilt of the thrust vector from vertical, degrees. Default 35 (DJI attitude mode
    /// limit). Bounds the horizontal acceleration and the wind the vehicle can hold against.
    pub max_tilt_deg: f64,
    /// Linear drag on the air-relative velocity (rotor drag), N per m/s. Default: the fit in
    /// `models/flight-profile.json` (cruise pitch of the training flights, 4-12 m/s).
    pub drag_linear_kgps: f64,
    /// Quadratic (airframe) drag coefficient on the air-relative velocity. Default: the same fit.
    pub drag_coefficient: f64,
    /// Reference area for `drag_coefficient`, m^2. Default 0.25.
    pub drag_area_m2: f64,
    /// First-order time constant of roll and pitch following their commands, s. Default 0.2.
    pub attitude_time_constant_s: f64,
    /// Maximum yaw rate, deg/s. Default 90.
    pub max_yaw_rate_dps: f64,
    /// Maximum total thrust, N. Default 72.8, a thrust-to-weight ratio of 2 at 3.71 kg (an
    /// estimate: the M100 flies 4.2 kg take-off masses in the data set with margin).
    pub max_thrust_n: f64,
    /// Standard deviation of the dynamics noise d ~ N(0, diag(s^2)) on each acceleration axis,
    /// m/s^2. Default 0.1 (unmodelled forces; the paper's simulator uses the same).
    pub accel_noise_std_mps2: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        let drag = super::calibration::m100().drag;
        Self {
            mass_kg: 3.71,
            max_tilt_deg: 35.0,
            drag_linear_kgps: drag.linear_kgps,
            drag_coefficient: drag.drag_coefficient,
            drag_area_m2: drag.drag_area_m2,
            attitude_time_constant_s: 0.2,
            max_yaw_rate_dps: 90.0,
            max_thrust_n: 2.0 * 3.71 * GRAVITY_MPS2,
            accel_noise_std_mps2: 0.1,
        }
    }
}

/// A vehicle parameter out of its physical range; carries the field name and value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("vehicle.{field} = {value} is out of range: {expected}")]
pub struct ParamsError {
    pub field: &'static str,
    pub value: f64,
    pub expected: &'static str,
}

impl VehicleParams {
    /// Heaviest payload [`Self::validate`] accepts, kg: thrust of 1.2 x the weight (0 when the
    /// vehicle cannot lift itself that well).
    pub fn max_payload_kg(&self) -> f64 {
        (self.max_thrust_n / (1.2 * GRAVITY_MPS2) - self.mass_kg).max(0.0)
    }

    /// Checks every field's range, and that the vehicle can lift itself with `payload_kg`.
    pub fn validate(&self, payload_kg: f64) -> Result<(), ParamsError> {
        let checks: [(&'static str, f64, bool, &'static str); 9] = [
            (
                "drag_linear_kgps",
                self.drag_linear_kgps,
                (0.0..=10.0).contains(&self.drag_linear_kgps),
                "0 <= c <= 10",
            ),
            (
                "mass_kg",
                self.mass_kg,
                self.mass_kg > 0.0 && self.mass_kg <= 100.0,
                "0 < m <= 100",
            ),
            (
                "max_tilt_deg",
                self.max_tilt_deg,
                self.max_tilt_deg > 5.0 && self.max_tilt_deg < 80.0,
                "5 < tilt < 80",
            ),
            (
                "drag_coefficient",
                self.drag_coefficient,
                (0.0..=5.0).contains(&self.drag_coefficient),
                "0 <= cd <= 5",
            ),
            (
                "drag_area_m2",
                self.drag_area_m2,
                (0.0..=10.0).contains(&self.drag_area_m2),
                "0 <= area <= 10",
            ),
            (
                "attitude_time_constant_s",
                self.attitude_time_constant_s,
                self.attitude_time_constant_s > 0.0 && self.attitude_time_constant_s <= 5.0,
                "0 < tau <= 5",
            ),
            (
                "max_yaw_rate_dps",
                self.max_yaw_rate_dps,
                self.max_yaw_rate_dps > 0.0 && self.max_yaw_rate_dps <= 1000.0,
                "0 < rate <= 1000",
            ),
            (
                "max_thrust_n",
                self.max_thrust_n,
                self.max_thrust_n.is_finite() && self.max_thrust_n > 0.0,
                "finite, > 0",
            ),
            (
                "accel_noise_std_mps2",
                self.accel_noise_std_mps2,
                (0.0..=10.0).contains(&self.accel_noise_std_mps2),
                "0 <= std <= 10",
            ),
        ];
        for (field, value, ok, expected) in checks {
            if !(value.is_finite() && ok) {
                return Err(ParamsError {
                    field,
                    value,
                    expected,
                });
            }
        }
        let weight_n = (self.mass_kg + payload_kg) * GRAVITY_MPS2;
        if self.max_thrust_n < 1.2 * weight_n {
            return Err(ParamsError {
                field: "max_thrust_n",
                value: self.max_thrust_n,
                expected: "at least 1.2 x weight with payload, or the vehicle cannot climb",
            });
        }
        Ok(())
    }
}
