//! Translational dynamics of a multirotor with a first-order attitude response.
//!
//! State (ENU world frame, see [`crate::math`]): position `p` (m), ground velocity `v` (m/s),
//! attitude (roll, pitch, yaw; `R = Rz(yaw) Ry(pitch) Rx(roll)`, body FLU). Equations:
//!
//! `m dv/dt = T R e3 - m g e3 + F_drag(v - w) + m d`,  `F_drag(u) = -(c_lin + 1/2 rho Cd A |u|) u`,
//! `d(roll, pitch)/dt = ((roll, pitch)_cmd - (roll, pitch)) / tau`, yaw rate-limited.
//!
//! `w` is the total wind (steady + turbulence) and `d ~ N(0, s^2 I)` the dynamics noise. Thrust
//! magnitude follows its command instantly (rotor dynamics are much faster than tau). The
//! attitude lag is integrated exactly (`1 - e^(-dt/tau)`), velocity and position by semi-implicit
//! Euler (velocity first), which is stable for the step sizes used here (dt <= tau / 2).

use super::VehicleParams;
use crate::math::{GRAVITY_MPS2, SinCosCache, Vec3, rot_z, wrap_pi};

/// Roll, pitch, yaw in radians; see the module doc for the convention.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Attitude {
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
}

impl Attitude {
    /// Thrust direction (body z) in the world frame.
    pub fn thrust_axis(&self) -> Vec3 {
        self.trig().thrust_axis()
    }

    /// The sines and cosines of the three angles.
    pub fn trig(&self) -> AttitudeTrig {
        self.trig_with_yaw(self.yaw_rad.sin_cos())
    }

    /// [`Self::trig`] with `(sin, cos)` of the yaw already known.
    pub fn trig_with_yaw(&self, yaw: (f64, f64)) -> AttitudeTrig {
        AttitudeTrig {
            roll: self.roll_rad.sin_cos(),
            pitch: self.pitch_rad.sin_cos(),
            yaw,
        }
    }

    /// Roll and pitch that point the thrust axis along `dir` (world) at heading `yaw_rad`.
    pub fn from_thrust_direction(dir: &Vec3, yaw_rad: f64) -> Self {
        Self::from_thrust_direction_sc(dir, yaw_rad, yaw_rad.sin_cos())
    }

    /// [`Self::from_thrust_direction`] with `(sin, cos)` of the yaw already known.
    pub fn from_thrust_direction_sc(dir: &Vec3, yaw_rad: f64, (sy, cy): (f64, f64)) -> Self {
        let d = dir.normalize();
        // Rz(-yaw) d
        let n = Vec3::new(cy * d.x + sy * d.y, -sy * d.x + cy * d.y, d.z);
        Self {
            roll_rad: (-n.y).clamp(-1.0, 1.0).asin(),
            pitch_rad: n.x.atan2(n.z),
            yaw_rad,
        }
    }

    /// Body-to-world rotation.
    pub fn rotation(&self) -> crate::math::Mat3 {
        let (sr, cr) = self.roll_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        let rx = crate::math::Mat3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
        let ry = crate::math::Mat3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
        rot_z(self.yaw_rad) * ry * rx
    }
}

/// `(sin, cos)` of each angle of an [`Attitude`]: the dynamics need them for the thrust axis
/// and the energy features for the body axes, so a step computes them once for both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeTrig {
    pub roll: (f64, f64),
    pub pitch: (f64, f64),
    pub yaw: (f64, f64),
}

impl AttitudeTrig {
    /// Thrust direction (body z) in the world frame.
    pub fn thrust_axis(&self) -> Vec3 {
        let ((sr, cr), (sp, cp), (sy, cy)) = (self.roll, self.pitch, self.yaw);
        let (x, y) = (sp * cr, -sr);
        Vec3::new(cy * x - sy * y, sy * x + cy * y, cp * cr)
    }
}

/// Full vehicle state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Position, ENU m.
    pub p_m: Vec3,
    /// Ground velocity, ENU m/s.
    pub v_mps: Vec3,
    pub attitude: Attitude,
    /// Current thrust, N.
    pub thrust_n: f64,
}

impl VehicleState {
    /// At rest at `p_m`, level, facing `yaw_rad`, thrust balancing `weight_n`.
    pub fn at_rest(p_m: Vec3, yaw_rad: f64, weight_n: f64) -> Self {
        Self {
            p_m,
            v_mps: Vec3::zeros(),
            attitude: Attitude {
                yaw_rad,
                ..Default::default()
            },
            thrust_n: weight_n,
        }
    }
}

/// Aerodynamic drag on the air-relative velocity `v_air_mps` (ENU), N.
#[inline]
pub fn drag_force_n(params: &VehicleParams, rho_kgpm3: f64, v_air_mps: &Vec3) -> Vec3 {
    -(params.drag_linear_kgps
        + 0.5 * rho_kgpm3 * params.drag_coefficient * params.drag_area_m2 * v_air_mps.norm())
        * v_air_mps
}

/// Command to the attitude and thrust loops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorCommand {
    pub attitude: Attitude,
    pub thrust_n: f64,
}

/// The dynamics of one flight at a fixed step: everything that does not change between steps
/// (the attitude lag factor, the yaw-rate step, mass and density) computed once, and the yaw's
/// sine and cosine kept while the heading holds (most steps), since each step needs the thrust
/// axis.
#[derive(Debug, Clone)]
pub struct Dynamics<'a> {
    params: &'a VehicleParams,
    total_mass_kg: f64,
    rho_kgpm3: f64,
    dt_s: f64,
    /// `1 - e^(-dt / tau)`.
    lag: f64,
    max_dyaw_rad: f64,
    yaw_sin_cos: SinCosCache,
    /// The trigonometry of the attitude of the state [`Self::step`] returned last.
    trig: AttitudeTrig,
}

impl<'a> Dynamics<'a> {
    pub fn new(params: &'a VehicleParams, total_mass_kg: f64, rho_kgpm3: f64, dt_s: f64) -> Self {
        Self {
            params,
            total_mass_kg,
            rho_kgpm3,
            dt_s,
            lag: 1.0 - (-dt_s / params.attitude_time_constant_s).exp(),
            max_dyaw_rad: params.max_yaw_rate_dps.to_radians() * dt_s,
            yaw_sin_cos: SinCosCache::default(),
            trig: Attitude::default().trig(),
        }
    }

    /// `(sin, cos)` of the angles of the attitude [`Self::step`] returned last.
    pub fn trig(&self) -> AttitudeTrig {
        self.trig
    }

    /// The mass from the next step on (a parcel dropped), kg.
    pub fn set_total_mass_kg(&mut self, total_mass_kg: f64) {
        self.total_mass_kg = total_mass_kg;
    }

    /// One step. `wind_mps` is the total wind at the vehicle, `noise_mps2` one draw of d.
    pub fn step(
        &mut self,
        s: &VehicleState,
        cmd: &ActuatorCommand,
        wind_mps: &Vec3,
        noise_mps2: &Vec3,
    ) -> VehicleState {
        let (k, dt_s, m) = (self.lag, self.dt_s, self.total_mass_kg);
        let dyaw = wrap_pi(cmd.attitude.yaw_rad - s.attitude.yaw_rad)
            .clamp(-self.max_dyaw_rad, self.max_dyaw_rad);
        let attitude = Attitude {
            roll_rad: s.attitude.roll_rad + k * (cmd.attitude.roll_rad - s.attitude.roll_rad),
            pitch_rad: s.attitude.pitch_rad + k * (cmd.attitude.pitch_rad - s.attitude.pitch_rad),
            yaw_rad: wrap_pi(s.attitude.yaw_rad + dyaw),
        };
        let thrust_n = cmd.thrust_n.clamp(0.0, self.params.max_thrust_n);
        self.trig = attitude.trig_with_yaw(self.yaw_sin_cos.of(attitude.yaw_rad));
        let force = self.trig.thrust_axis() * thrust_n
            + drag_force_n(self.params, self.rho_kgpm3, &(s.v_mps - wind_mps));
        let accel = force / m - Vec3::new(0.0, 0.0, GRAVITY_MPS2) + noise_mps2;
        let mut v = s.v_mps + accel * dt_s;
        let mut p = s.p_m + v * dt_s;
        // Ground contact: the ground (z = 0) carries the vehicle; no sinking, no bounce.
        if p.z < 0.0 {
            p.z = 0.0;
            v.z = v.z.max(0.0);
            if thrust_n < m * GRAVITY_MPS2 {
                v.x *= 0.5;
                v.y *= 0.5;
            }
        }
        VehicleState {
            p_m: p,
            v_mps: v,
            attitude,
            thrust_n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn positive_pitch_tilts_thrust_forward_and_positive_roll_to_the_right() {
        let a = Attitude {
            roll_rad: 0.0,
            pitch_rad: 0.2,
            yaw_rad: 0.0,
        };
        assert!(a.thrust_axis().x > 0.19);
        let a = Attitude {
            roll_rad: 0.2,
            pitch_rad: 0.0,
            yaw_rad: 0.0,
        };
        assert!(a.thrust_axis().y < -0.19, "right is -y in FLU");
        // Facing North, forward tilt points North.
        let a = Attitude {
            roll_rad: 0.0,
            pitch_rad: 0.2,
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        assert!(a.thrust_axis().y > 0.19);
        assert_abs_diff_eq!(a.thrust_axis(), a.rotation() * Vec3::z(), epsilon = 1e-12);
    }

    #[test]
    fn attitude_from_thrust_direction_round_trips() {
        let a = Attitude {
            roll_rad: -0.1,
            pitch_rad: 0.3,
            yaw_rad: 1.2,
        };
        let b = Attitude::from_thrust_direction(&a.thrust_axis(), 1.2);
        assert_abs_diff_eq!(b.roll_rad, a.roll_rad, epsilon = 1e-12);
        assert_abs_diff_eq!(b.pitch_rad, a.pitch_rad, epsilon = 1e-12);
    }

    /// Hover: thrust = weight, no wind, no noise keeps the vehicle exactly in place.
    #[test]
    fn hover_is_an_equilibrium() {
        let p = VehicleParams::default();
        let w = p.mass_kg * GRAVITY_MPS2;
        let mut s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 20.0), 0.0, w);
        let cmd = ActuatorCommand {
            attitude: s.attitude,
            thrust_n: w,
        };
        let mut dynamics = Dynamics::new(&p, p.mass_kg, 1.2, 0.05);
        for _ in 0..1000 {
            s = dynamics.step(&s, &cmd, &Vec3::zeros(), &Vec3::zeros());
        }
        assert_abs_diff_eq!(s.p_m, Vec3::new(0.0, 0.0, 20.0), epsilon = 1e-9);
    }

    /// A level vehicle holding its weight for `steps` of `dt_s` in a 5 m/s wind from the west,
    /// starting at rest at 20 m (rho 1.2).
    fn drift_in_wind(p: &VehicleParams, dt_s: f64, steps: usize) -> VehicleState {
        let w = p.mass_kg * GRAVITY_MPS2;
        let mut s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 20.0), 0.0, w);
        let cmd = ActuatorCommand {
            attitude: s.attitude,
            thrust_n: w,
        };
        let wind = Vec3::new(5.0, 0.0, 0.0);
        let mut dynamics = Dynamics::new(p, p.mass_kg, 1.2, dt_s);
        for _ in 0..steps {
            s = dynamics.step(&s, &cmd, &wind, &Vec3::zeros());
        }
        s
    }

    /// A level vehicle in a steady wind is pulled downwind by quadratic drag:
    /// `du/dt = -k u^2` for the relative speed u, so `u(t) = 1 / (1/u0 + k t)`.
    #[test]
    fn drag_matches_analytic_quadratic_decay() {
        let p = VehicleParams {
            drag_linear_kgps: 0.0,
            drag_coefficient: 0.65,
            ..VehicleParams::default()
        };
        let (dt, steps) = (0.01, 5000);
        let s = drift_in_wind(&p, dt, steps);
        let k = 0.5 * 1.2 * p.drag_coefficient * p.drag_area_m2 / p.mass_kg;
        let u = 1.0 / (1.0 / 5.0 + k * dt * steps as f64);
        assert_abs_diff_eq!(s.v_mps.x, 5.0 - u, epsilon = 2e-3);
        assert_abs_diff_eq!(s.p_m.z, 20.0, epsilon = 1e-9);
    }

    /// Linear drag alone: `du/dt = -(c/m) u`, so `u(t) = u0 exp(-c t / m)`.
    #[test]
    fn drag_matches_analytic_linear_decay() {
        let p = VehicleParams {
            drag_linear_kgps: 0.8,
            drag_coefficient: 0.0,
            ..VehicleParams::default()
        };
        let (dt, steps) = (0.001, 10_000);
        let s = drift_in_wind(&p, dt, steps);
        let u = 5.0 * (-0.8 * dt * steps as f64 / p.mass_kg).exp();
        assert_abs_diff_eq!(s.v_mps.x, 5.0 - u, epsilon = 2e-3);
    }
}
