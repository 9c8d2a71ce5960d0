//! The wind of a recorded flight, from its anemometer against the commanded ground velocity.
//!
//! On leg k (world EN frame) the vehicle moves over the ground at `g_k = v d_k` (DJI holds the
//! ground speed) and the anemometer reads `m_k = A (g_k - w)`, A a gain times a rotation (the
//! sensor's scale and angle bias), w the wind. Differences between legs cancel w:
//! `m_k - mean(m) = A (g_k - mean(g))`, which is linear in A's two numbers and is fitted over
//! the calibration flights; each flight's wind then follows from its own legs,
//! `w = mean(g) - A^-1 mean(m)`, with the leg residuals as its uncertainty.

use super::reconstruct::ReconstructedRoute;

/// Gain `a` and cross term `c` of `A = [[a, -c], [c, a]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorMatrix {
    pub a: f64,
    pub c: f64,
}

impl SensorMatrix {
    pub fn gain(&self) -> f64 {
        self.a.hypot(self.c)
    }

    /// Angle bias, degrees counter-clockwise.
    pub fn angle_bias_deg(&self) -> f64 {
        self.c.atan2(self.a).to_degrees()
    }

    pub fn from_gain_bias(gain: f64, angle_bias_deg: f64) -> Self {
        let (s, c) = angle_bias_deg.to_radians().sin_cos();
        Self {
            a: gain * c,
            c: gain * s,
        }
    }

    fn apply(&self, v: [f64; 2]) -> [f64; 2] {
        [self.a * v[0] - self.c * v[1], self.c * v[0] + self.a * v[1]]
    }

    fn solve(&self, m: [f64; 2]) -> [f64; 2] {
        let d = self.a * self.a + self.c * self.c;
        [
            (self.a * m[0] + self.c * m[1]) / d,
            (-self.c * m[0] + self.a * m[1]) / d,
        ]
    }
}

/// One leg's commanded ground velocity and mean reading, world EN, m/s.
fn leg_vectors(route: &ReconstructedRoute) -> Vec<([f64; 2], [f64; 2])> {
    route
        .legs
        .iter()
        .map(|l| {
            let nose = l.direction_en();
            let left = [-nose[1], nose[0]];
            let [x, y] = l.plateau_air_body_mps;
            (
                [route.speed_mps * nose[0], route.speed_mps * nose[1]],
                [x * nose[0] + y * left[0], x * nose[1] + y * left[1]],
            )
        })
        .collect()
}

fn mean(v: &[[f64; 2]]) -> [f64; 2] {
    let n = v.len().max(1) as f64;
    let s = v.iter().fold([0.0, 0.0], |s, x| [s[0] + x[0], s[1] + x[1]]);
    [s[0] / n, s[1] / n]
}

/// Least-squares A over the legs of `routes` (each needs two legs of different direction).
pub fn fit_sensor(routes: &[&ReconstructedRoute]) -> Option<SensorMatrix> {
    let (mut sdd, mut sa, mut sc) = (0.0, 0.0, 0.0);
    for r in routes {
        let legs = leg_vectors(r);
        if legs.len() < 2 {
            continue;
        }
        let (g, m): (Vec<_>, Vec<_>) = legs.into_iter().unzip();
        let (gm, mm) = (mean(&g), mean(&m));
        for (gk, mk) in g.iter().zip(&m) {
            let d = [gk[0] - gm[0], gk[1] - gm[1]];
            let t = [mk[0] - mm[0], mk[1] - mm[1]];
            // t = a d + c (-d_y, d_x): normal equations decouple (the two regressors are
            // orthogonal with equal norms).
            sdd += d[0] * d[0] + d[1] * d[1];
            sa += t[0] * d[0] + t[1] * d[1];
            sc += -t[0] * d[1] + t[1] * d[0];
        }
    }
    (sdd > 0.0).then(|| SensorMatrix {
        a: sa / sdd,
        c: sc / sdd,
    })
}

/// A flight's wind estimate (the air's velocity, ENU), with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindEstimate {
    /// Wind velocity (where the air goes), east and north, m/s.
    pub velocity_en_mps: [f64; 2],
    /// Standard error of each component, m/s.
    pub std_error_mps: f64,
    /// Compass bearing the wind blows from, degrees.
    pub direction_from_deg: f64,
    pub speed_mps: f64,
}

/// The wind of one flight from its legs; `None` with fewer than two legs.
pub fn estimate_wind(route: &ReconstructedRoute, sensor: &SensorMatrix) -> Option<WindEstimate> {
    let legs = leg_vectors(route);
    if legs.len() < 2 {
        return None;
    }
    let (g, m): (Vec<_>, Vec<_>) = legs.into_iter().unzip();
    let (gm, mm) = (mean(&g), mean(&m));
    let u = sensor.solve(mm);
    let w = [gm[0] - u[0], gm[1] - u[1]];
    let rss: f64 = g
        .iter()
        .zip(&m)
        .map(|(gk, mk)| {
            let p = sensor.apply([gk[0] - w[0], gk[1] - w[1]]);
            (mk[0] - p[0]).powi(2) + (mk[1] - p[1]).powi(2)
        })
        .sum();
    let n = g.len() as f64;
    let sigma = (rss / (2.0 * n - 2.0).max(1.0)).sqrt();
    let speed = w[0].hypot(w[1]);
    Some(WindEstimate {
        velocity_en_mps: w,
        std_error_mps: sigma / (sensor.gain() * n.sqrt()),
        direction_from_deg: (-w[0]).atan2(-w[1]).to_degrees().rem_euclid(360.0),
        speed_mps: speed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::reconstruct::LegEstimate;

    /// Legs of a triangle flown at 8 m/s in a wind of (2, -1) m/s, read by a sensor of gain
    /// 0.9 rotated by -12 degrees: the fit recovers the sensor and the wind exactly.
    #[test]
    fn sensor_and_wind_are_recovered_from_consistent_legs() {
        let sensor = SensorMatrix::from_gain_bias(0.9, -12.0);
        let wind = [2.0, -1.0];
        let legs = [0.4f64, 2.7, -1.6]
            .iter()
            .map(|&theta| {
                let nose = [-theta.sin(), theta.cos()];
                let left = [-nose[1], nose[0]];
                let m = sensor.apply([8.0 * nose[0] - wind[0], 8.0 * nose[1] - wind[1]]);
                LegEstimate {
                    heading_rad: theta,
                    heading_std_rad: 0.0,
                    length_m: 100.0,
                    t_start_s: 0.0,
                    t_end_s: 12.5,
                    end_height_m: 50.0,
                    plateau_reading_mps: m[0].hypot(m[1]),
                    plateau_air_body_mps: [
                        m[0] * nose[0] + m[1] * nose[1],
                        m[0] * left[0] + m[1] * left[1],
                    ],
                }
            })
            .collect();
        let route = ReconstructedRoute {
            flight: 1,
            speed_mps: 8.0,
            waypoints_m: vec![],
            legs,
            hover_reading_mps: 2.5,
            problems: vec![],
        };
        let fit = fit_sensor(&[&route]).unwrap();
        assert!((fit.gain() - 0.9).abs() < 1e-9);
        assert!((fit.angle_bias_deg() + 12.0).abs() < 1e-9);
        let w = estimate_wind(&route, &fit).unwrap();
        assert!((w.velocity_en_mps[0] - 2.0).abs() < 1e-9);
        assert!((w.velocity_en_mps[1] + 1.0).abs() < 1e-9);
        assert!(w.std_error_mps < 1e-9);
        // Blowing towards east-south-east: from west-north-west.
        assert!((w.direction_from_deg - (360.0 - 63.43)).abs() < 0.01);
    }
}
