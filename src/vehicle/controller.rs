//! Trajectory-following controller: carrot guidance along the route's straight legs, a speed
//! profile that holds the cruise speed (over the ground or through the air, by profile) and
//! stops at hover points and sharp corners, a velocity loop, and dynamic inversion to a
//! tilt-limited thrust vector. [`FlightProfile`] names the calibrated settings.

use super::VehicleParams;
use super::dynamics::{ActuatorCommand, Attitude, VehicleState, drag_force_n};
use crate::math::{GRAVITY_MPS2, Vec3, horizontal_norm};

/// Controller tuning; every field documents its unit and default.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerParams {
    /// Look-ahead time to the carrot point, s. Default 1.0. Longer smooths, shorter tracks tighter.
    pub look_ahead_s: f64,
    /// Minimum carrot distance, m. Default 2.0.
    pub min_look_ahead_m: f64,
    /// Velocity-loop gain, 1/s. Default 3.0.
    pub velocity_gain_per_s: f64,
    /// Position gain while holding a hover point, 1/s. Default 1.0.
    pub hold_gain_per_s: f64,
    /// Horizontal acceleration limit, m/s^2. Default 4.0.
    pub max_horizontal_accel_mps2: f64,
    /// Vertical acceleration limit, m/s^2. Default 2.0.
    pub max_vertical_accel_mps2: f64,
    /// Climb rate limit, m/s. Default 3.0 (the data set's take-offs climb at about 3 m/s).
    pub max_climb_mps: f64,
    /// Descent rate at or above `descent_fast_above_m`, m/s. Default 2.5.
    pub max_descent_mps: f64,
    /// Descent rate at or below `descent_slow_below_m`, m/s (linear in height in between).
    /// Default 2.5 (no slow-down).
    pub descent_slow_mps: f64,
    /// Height above the ground datum below which the descent is slow, m. Default 0.
    pub descent_slow_below_m: f64,
    /// Height above which the descent is fast, m. Default 0.
    pub descent_fast_above_m: f64,
    /// Whether the cruise speed is held over the ground (DJI waypoint missions, PX4 and
    /// ArduPilot AUTO) instead of through the air. Default false.
    pub ground_speed_hold: bool,
    /// Along-track acceleration limit of the speed set-point, m/s^2; `None` steps it (the
    /// velocity loop and `max_horizontal_accel_mps2` then shape the acceleration). Default None.
    pub speed_ramp_mps2: Option<f64>,
    /// A pass-through waypoint whose turn is sharper than this is a stop, degrees. Default 45.
    pub corner_stop_deg: f64,
    /// Yaw rate of a turn in place before a leg that starts from a stop, deg/s; `None` turns
    /// while accelerating. Default None.
    pub corner_yaw_rate_dps: Option<f64>,
    /// Deceleration planned when a vertical leg approaches its stop, m/s^2. Default 2.0.
    pub vertical_stop_decel_mps2: f64,
    /// Ground-speed limit, m/s. Default 17 (Matrice 100 maximum speed).
    pub max_ground_speed_mps: f64,
    /// Least ground speed commanded along a horizontal leg, m/s. Default 3. In a headwind close
    /// to the cruise airspeed the vehicle flies faster through the air (as a position-mode
    /// autopilot does, up to its tilt limit) instead of hovering in place until the run times
    /// out; the energy then shows the cost of the headwind.
    pub min_ground_speed_mps: f64,
    /// Deceleration planned when approaching a stop, m/s^2. Default 2.0.
    pub stop_decel_mps2: f64,
    /// A hover point is reached within this distance, m. Default 1.0.
    pub arrival_radius_m: f64,
    /// ... and below this speed, m/s. Default 0.5.
    pub arrival_speed_mps: f64,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            look_ahead_s: 1.0,
            min_look_ahead_m: 2.0,
            velocity_gain_per_s: 3.0,
            hold_gain_per_s: 1.0,
            max_horizontal_accel_mps2: 4.0,
            max_vertical_accel_mps2: 2.0,
            max_climb_mps: 3.0,
            max_descent_mps: 2.5,
            descent_slow_mps: 2.5,
            descent_slow_below_m: 0.0,
            descent_fast_above_m: 0.0,
            ground_speed_hold: false,
            speed_ramp_mps2: None,
            corner_stop_deg: MAX_PASS_TURN_DEG,
            corner_yaw_rate_dps: None,
            vertical_stop_decel_mps2: 2.0,
            max_ground_speed_mps: 17.0,
            min_ground_speed_mps: 3.0,
            stop_decel_mps2: 2.0,
            arrival_radius_m: 1.0,
            arrival_speed_mps: 0.5,
        }
    }
}

impl ControllerParams {
    /// Descent rate at `height_m` above the ground datum, m/s.
    pub fn descent_rate_mps(&self, height_m: f64) -> f64 {
        let (lo, hi) = (self.descent_slow_below_m, self.descent_fast_above_m);
        if height_m >= hi {
            self.max_descent_mps
        } else if height_m <= lo {
            self.descent_slow_mps
        } else {
            let w = (height_m - lo) / (hi - lo);
            self.descent_slow_mps + w * (self.max_descent_mps - self.descent_slow_mps)
        }
    }

    /// Still-air time of the leg from `a_m` to `b_m` at the profile's speeds (the cruise speed
    /// on legs with a horizontal part, the climb or height-dependent descent rate on vertical
    /// legs), s.
    pub fn still_air_leg_time_s(&self, a_m: &Vec3, b_m: &Vec3, cruise_speed_mps: f64) -> f64 {
        let d = b_m - a_m;
        let len = d.norm();
        if len < 1e-9 {
            return 0.0;
        }
        let dir = d / len;
        if horizontal_norm(dir.x, dir.y) > MIN_HORIZONTAL_SHARE {
            let mid_z = 0.5 * (a_m.z + b_m.z);
            return len / leg_speed_mps(&dir, &Vec3::zeros(), cruise_speed_mps, mid_z, self);
        }
        if b_m.z >= a_m.z {
            return (b_m.z - a_m.z) / self.max_climb_mps;
        }
        // Integrate dz / rate(z) in half-metre slices.
        let steps = ((a_m.z - b_m.z) / 0.5).ceil().max(1.0);
        let dz = (a_m.z - b_m.z) / steps;
        (0..steps as usize)
            .map(|k| {
                dz / self
                    .descent_rate_mps(b_m.z + (k as f64 + 0.5) * dz)
                    .max(0.05)
            })
            .sum()
    }
}

/// Heading error below which a turn in place is finished, rad (3 degrees).
const YAW_ALIGNED_RAD: f64 = 0.05;

/// Where the controller is along the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GuidanceState {
    /// Flying leg `i` (from waypoint `i` to `i + 1`).
    Leg(usize),
    /// Holding waypoint `i` until the given time, s.
    Hover { waypoint: usize, until_s: f64 },
    /// Route finished (final hover done).
    Done,
}

/// A leg whose horizontal share of its direction is below this is flown as a vertical leg
/// (climb/descent rate limited, heading held).
const MIN_HORIZONTAL_SHARE: f64 = 0.05;

/// Largest change of direction flown through at a pass-through waypoint, degrees; sharper
/// corners (and any corner into a vertical leg) stop at the waypoint.
const MAX_PASS_TURN_DEG: f64 = 45.0;

/// Speed cap while holding a hover point, m/s.
const MAX_HOLD_SPEED_MPS: f64 = 2.0;

/// Commanded ground speed along a leg of unit direction `dir` in the wind `wind` at `height_m`:
/// on legs with a horizontal part the cruise speed over the ground (`ground_speed_hold`) or the
/// speed that gives the cruise airspeed along the leg; capped by the climb or descent rate and
/// the ground-speed limit. With zero wind this is the still-air plan speed.
pub fn leg_speed_mps(
    dir: &Vec3,
    wind: &Vec3,
    cruise_speed_mps: f64,
    height_m: f64,
    params: &ControllerParams,
) -> f64 {
    let mut speed = if horizontal_norm(dir.x, dir.y) <= MIN_HORIZONTAL_SHARE {
        f64::INFINITY
    } else if params.ground_speed_hold {
        cruise_speed_mps
    } else {
        ground_speed_for_airspeed(dir, wind, cruise_speed_mps).max(params.min_ground_speed_mps)
    };
    if dir.z.abs() > 1e-9 {
        let limit = if dir.z > 0.0 {
            params.max_climb_mps
        } else {
            params.descent_rate_mps(height_m)
        };
        speed = speed.min(limit / dir.z.abs());
    }
    speed.min(params.max_ground_speed_mps)
}

/// Geometry of one leg, computed once per run instead of at every control step.
#[derive(Debug, Clone, Copy)]
struct Leg {
    start_m: Vec3,
    end_m: Vec3,
    /// Unit direction (zero for a degenerate leg).
    dir: Vec3,
    len_m: f64,
    /// Commanded cruise speed of the leg, m/s (ground or air speed, as the profile flies).
    cruise_mps: f64,
    /// Heading to fly, rad; `None` on vertical legs (the previous heading is held).
    heading_rad: Option<f64>,
    /// Whether the vehicle stops at the end (hover point or final waypoint).
    stops: bool,
    /// Whether the leg starts from a stop (first leg, or after a stop).
    from_stop: bool,
}

impl Leg {
    /// Distance along the leg of the projection of `p`, clamped to the leg, m.
    fn along_m(&self, p: &Vec3) -> f64 {
        (p - self.start_m).dot(&self.dir).clamp(0.0, self.len_m)
    }
}

/// Route-following controller for one run.
#[derive(Debug, Clone)]
pub struct Guidance {
    legs: Vec<Leg>,
    hover_s: Vec<f64>,
    params: ControllerParams,
    /// `tan` of the vehicle's tilt limit.
    tan_max_tilt: f64,
    state: GuidanceState,
    /// Heading held on vertical legs and hovers, rad.
    yaw_hold_rad: f64,
    /// `(sin, cos)` of `yaw_hold_rad`, kept with it (the attitude command needs it every step).
    yaw_hold_sc: (f64, f64),
    /// Along-track speed set-point, m/s (ramped when `speed_ramp_mps2` is set).
    speed_sp_mps: f64,
    /// Time of the previous command, s.
    last_t_s: f64,
    /// Leg whose turn in place is done.
    aligned_leg: Option<usize>,
}

impl Guidance {
    /// A controller for the route `points_m` (ENU) with hover times per point and a cruise
    /// speed per leg; the first point's hover happens before the first leg. Needs at least two
    /// points.
    pub fn new(
        points_m: &[Vec3],
        hover_s: &[f64],
        leg_speeds_mps: &[f64],
        params: ControllerParams,
        vehicle: &VehicleParams,
    ) -> Self {
        debug_assert!(points_m.len() >= 2 && points_m.len() == hover_s.len());
        debug_assert_eq!(leg_speeds_mps.len() + 1, points_m.len());
        let last = points_m.len() - 1;
        let unit = |a: Vec3, b: Vec3| (b - a).try_normalize(1e-9).unwrap_or_else(Vec3::zeros);
        // A pass-through waypoint whose turn is sharper than MAX_PASS_TURN_DEG is a stop: no
        // multirotor (and no DJI waypoint mission) carries cruise speed into a right angle or
        // into a vertical descent; it would overshoot far off the next leg.
        let sharp_turn = |i: usize| {
            i + 2 <= last && {
                let (a, b) = (
                    unit(points_m[i], points_m[i + 1]),
                    unit(points_m[i + 1], points_m[i + 2]),
                );
                a.dot(&b) < params.corner_stop_deg.to_radians().cos()
            }
        };
        let mut legs: Vec<Leg> = points_m
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let d = w[1] - w[0];
                let len_m = d.norm();
                let dir = if len_m < 1e-9 {
                    Vec3::zeros()
                } else {
                    d / len_m
                };
                Leg {
                    start_m: w[0],
                    end_m: w[1],
                    dir,
                    len_m,
                    cruise_mps: leg_speeds_mps[i],
                    heading_rad: (horizontal_norm(dir.x, dir.y) > MIN_HORIZONTAL_SHARE)
                        .then(|| dir.y.atan2(dir.x)),
                    stops: i + 1 == last || hover_s[i + 1] > 0.0 || sharp_turn(i),
                    from_stop: true,
                }
            })
            .collect();
        for i in 1..legs.len() {
            legs[i].from_stop = legs[i - 1].stops;
        }
        let state = if hover_s[0] > 0.0 {
            GuidanceState::Hover {
                waypoint: 0,
                until_s: hover_s[0],
            }
        } else {
            GuidanceState::Leg(0)
        };
        let yaw_hold_rad = legs.iter().find_map(|l| l.heading_rad).unwrap_or(0.0);
        Self {
            legs,
            hover_s: hover_s.to_vec(),
            params,
            tan_max_tilt: vehicle.max_tilt_deg.to_radians().tan(),
            state,
            yaw_hold_rad,
            yaw_hold_sc: yaw_hold_rad.sin_cos(),
            speed_sp_mps: 0.0,
            last_t_s: 0.0,
            aligned_leg: None,
        }
    }

    /// Heading of the first leg with a horizontal part (vehicles take off facing it), rad.
    pub fn initial_yaw_rad(&self) -> f64 {
        self.legs.iter().find_map(|l| l.heading_rad).unwrap_or(0.0)
    }

    /// Current state.
    pub fn state(&self) -> GuidanceState {
        self.state
    }

    /// Waypoint `i` (ENU m).
    fn point(&self, i: usize) -> Vec3 {
        if i == self.legs.len() {
            self.legs[i - 1].end_m
        } else {
            self.legs[i].start_m
        }
    }

    /// Distance from the vehicle to the current leg (or hover point), m.
    pub fn track_error_m(&self, p: &Vec3) -> f64 {
        match self.state {
            GuidanceState::Leg(i) => {
                let leg = &self.legs[i];
                (p - (leg.start_m + leg.dir * leg.along_m(p))).norm()
            }
            GuidanceState::Hover { waypoint, .. } => (p - self.point(waypoint)).norm(),
            GuidanceState::Done => 0.0,
        }
    }

    /// Advances the route state machine and returns the actuator command. `wind_est_mps` is the
    /// controller's estimate of the wind at the vehicle (the steady field; turbulence is unknown
    /// to it) used for the airspeed target and drag feed-forward.
    pub fn command(
        &mut self,
        t_s: f64,
        s: &VehicleState,
        wind_est_mps: &Vec3,
        vehicle: &VehicleParams,
        total_mass_kg: f64,
        rho_kgpm3: f64,
    ) -> ActuatorCommand {
        self.advance(t_s, s);
        let dt_s = (t_s - self.last_t_s).max(0.0);
        self.last_t_s = t_s;
        let v_des = match self.state {
            GuidanceState::Leg(i) => self.leg_velocity(i, s, wind_est_mps, dt_s),
            GuidanceState::Hover { waypoint, .. } => self.hold_velocity(self.point(waypoint), s),
            GuidanceState::Done => self.hold_velocity(self.point(self.legs.len()), s),
        };
        let a_des = self.limit_accel((v_des - s.v_mps) * self.params.velocity_gain_per_s);
        let drag_ff = drag_force_n(vehicle, rho_kgpm3, &(s.v_mps - wind_est_mps));
        let force = total_mass_kg * (a_des + Vec3::new(0.0, 0.0, GRAVITY_MPS2)) - drag_ff;
        let force = limit_tilt(force, self.tan_max_tilt);
        ActuatorCommand {
            attitude: Attitude::from_thrust_direction_sc(
                &force,
                self.yaw_hold_rad,
                self.yaw_hold_sc,
            ),
            thrust_n: force.norm().min(vehicle.max_thrust_n),
        }
    }

    fn advance(&mut self, t_s: f64, s: &VehicleState) {
        loop {
            let next = match self.state {
                GuidanceState::Leg(i) => {
                    let leg = &self.legs[i];
                    if leg.stops {
                        let arrived = (leg.end_m - s.p_m).norm() < self.params.arrival_radius_m
                            && s.v_mps.norm() < self.params.arrival_speed_mps;
                        if !arrived {
                            return;
                        }
                        self.speed_sp_mps = 0.0;
                        GuidanceState::Hover {
                            waypoint: i + 1,
                            until_s: t_s + self.hover_s[i + 1],
                        }
                    } else {
                        if leg.len_m - leg.along_m(&s.p_m) > self.switch_distance_m(leg) {
                            return;
                        }
                        GuidanceState::Leg(i + 1)
                    }
                }
                GuidanceState::Hover { waypoint, until_s } => {
                    if t_s < until_s {
                        return;
                    }
                    if waypoint == self.legs.len() {
                        GuidanceState::Done
                    } else {
                        GuidanceState::Leg(waypoint)
                    }
                }
                GuidanceState::Done => return,
            };
            self.state = next;
        }
    }

    /// Distance before a pass-through waypoint at which the next leg takes over, m.
    fn switch_distance_m(&self, leg: &Leg) -> f64 {
        (0.5 * self.params.look_ahead_s * leg.cruise_mps).max(self.params.arrival_radius_m)
    }

    /// Desired velocity on leg `i`: towards the carrot at [`leg_speed_mps`] (ramped up at
    /// `speed_ramp_mps2`), slowing to stop at the leg's end when it is a stop; a leg from a stop
    /// first turns in place when the profile says so. Updates the held heading.
    fn leg_velocity(&mut self, i: usize, s: &VehicleState, wind: &Vec3, dt_s: f64) -> Vec3 {
        let leg = self.legs[i];
        if leg.len_m < 1e-9 {
            return self.hold_velocity(leg.end_m, s);
        }
        if let Some(h) = leg.heading_rad {
            if let (Some(rate_dps), true) = (
                self.params.corner_yaw_rate_dps,
                leg.from_stop && self.aligned_leg != Some(i),
            ) {
                let err = crate::math::wrap_pi(h - s.attitude.yaw_rad);
                if err.abs() > YAW_ALIGNED_RAD {
                    let step = rate_dps.to_radians() * dt_s;
                    self.set_yaw_hold(s.attitude.yaw_rad + err.clamp(-step, step));
                    return self.hold_velocity(leg.start_m, s);
                }
                self.aligned_leg = Some(i);
            }
            if h != self.yaw_hold_rad {
                self.set_yaw_hold(h);
            }
        }
        let vertical = leg.heading_rad.is_none();
        let mut speed = leg_speed_mps(&leg.dir, wind, leg.cruise_mps, s.p_m.z, &self.params);
        if leg.stops {
            let decel = if vertical {
                self.params.vertical_stop_decel_mps2
            } else {
                self.params.stop_decel_mps2
            };
            speed = speed.min((2.0 * decel * (s.p_m - leg.end_m).norm()).sqrt());
        }
        speed = match self.params.speed_ramp_mps2 {
            Some(a) if !vertical => speed.min(self.speed_sp_mps + a * dt_s),
            _ => speed,
        };
        self.speed_sp_mps = speed;
        let look = (self.params.look_ahead_s * speed).max(self.params.min_look_ahead_m);
        let carrot = leg.start_m + leg.dir * (leg.along_m(&s.p_m) + look).min(leg.len_m);
        let to_carrot = carrot - s.p_m;
        let dist = to_carrot.norm();
        if dist < 1e-6 {
            return Vec3::zeros();
        }
        // Never ask for more speed than closes the gap within one velocity-loop time constant.
        to_carrot / dist * speed.min(dist * self.params.velocity_gain_per_s.max(1.0))
    }

    fn set_yaw_hold(&mut self, yaw_rad: f64) {
        self.yaw_hold_rad = crate::math::wrap_pi(yaw_rad);
        self.yaw_hold_sc = self.yaw_hold_rad.sin_cos();
    }

    fn hold_velocity(&self, target: Vec3, s: &VehicleState) -> Vec3 {
        let v = (target - s.p_m) * self.params.hold_gain_per_s;
        let n = v.norm();
        if n > MAX_HOLD_SPEED_MPS {
            v * (MAX_HOLD_SPEED_MPS / n)
        } else {
            v
        }
    }

    fn limit_accel(&self, a: Vec3) -> Vec3 {
        let h = horizontal_norm(a.x, a.y);
        let k = if h > self.params.max_horizontal_accel_mps2 {
            self.params.max_horizontal_accel_mps2 / h
        } else {
            1.0
        };
        let z = a.z.clamp(
            -self.params.max_vertical_accel_mps2,
            self.params.max_vertical_accel_mps2,
        );
        Vec3::new(a.x * k, a.y * k, z)
    }
}

/// Ground speed `s` along unit `dir` with `|s dir - w| = airspeed` (the larger root). When the
/// cross wind exceeds the airspeed no such speed exists; the vehicle then creeps forward at
/// the along-track wind speed plus 1 m/s and its tilt limit decides whether it makes progress.
pub fn ground_speed_for_airspeed(dir: &Vec3, wind: &Vec3, airspeed_mps: f64) -> f64 {
    let along = dir.dot(wind);
    let disc = along * along - wind.norm_squared() + airspeed_mps * airspeed_mps;
    if disc < 0.0 {
        return along.max(0.0) + 1.0;
    }
    (along + disc.sqrt()).max(0.5)
}

/// Caps the tilt of a force vector (`tan_max_tilt` = tan of the limit), keeping its vertical part.
fn limit_tilt(f: Vec3, tan_max_tilt: f64) -> Vec3 {
    let fz = f.z.max(0.1);
    let h = horizontal_norm(f.x, f.y);
    let h_max = fz * tan_max_tilt;
    let k = if h > h_max { h_max / h } else { 1.0 };
    Vec3::new(f.x * k, f.y * k, fz)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn ground_speed_holds_airspeed_in_head_and_tail_wind() {
        let east = Vec3::x();
        // Tail wind of 3 m/s: ground speed 13 for airspeed 10.
        assert_relative_eq!(
            ground_speed_for_airspeed(&east, &Vec3::new(3.0, 0.0, 0.0), 10.0),
            13.0,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            ground_speed_for_airspeed(&east, &Vec3::new(-3.0, 0.0, 0.0), 10.0),
            7.0,
            epsilon = 1e-12
        );
        // Cross wind 6: ground speed 8 so that |(8, -6)| = 10.
        assert_relative_eq!(
            ground_speed_for_airspeed(&east, &Vec3::new(0.0, -6.0, 0.0), 10.0),
            8.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn a_headwind_near_the_airspeed_still_makes_ground() {
        let p = ControllerParams::default();
        let east = Vec3::x();
        // 9 m/s on the nose at 10 m/s airspeed would leave 1 m/s; the floor commands 3.
        let v = leg_speed_mps(&east, &Vec3::new(-9.0, 0.0, 0.0), 10.0, 50.0, &p);
        assert_relative_eq!(v, p.min_ground_speed_mps);
        // A moderate headwind keeps the airspeed: 10 - 4 = 6 m/s over the ground.
        let v = leg_speed_mps(&east, &Vec3::new(-4.0, 0.0, 0.0), 10.0, 50.0, &p);
        assert_relative_eq!(v, 6.0, epsilon = 1e-12);
        // Vertical legs are rate-limited, not floored.
        let v = leg_speed_mps(&Vec3::z(), &Vec3::new(-9.0, 0.0, 0.0), 10.0, 50.0, &p);
        assert_relative_eq!(v, p.max_climb_mps);
    }

    #[test]
    fn tilt_limit_keeps_vertical_force() {
        let f = limit_tilt(Vec3::new(100.0, 0.0, 10.0), 35f64.to_radians().tan());
        assert_relative_eq!(f.z, 10.0);
        assert_relative_eq!(f.x.atan2(f.z), 35f64.to_radians(), epsilon = 1e-12);
    }
}
