//! Dryden turbulence, MIL-F-8785C low-altitude model (h < 1000 ft), exactly discretised.
//!
//! Scales (spec units: h in ft, W20 = wind speed at 20 ft; lengths come out in ft):
//! `L_w = h`, `L_u = L_v = h / (0.177 + 0.000823 h)^1.2`, `sigma_w = 0.1 W20`,
//! `sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4`. Because the sigmas are linear in
//! W20, W20 may be given in m/s; h is converted from metres and clamped to the spec's 10..1000 ft.
//!
//! Axes: `u` along the horizontal mean-wind direction, `v` horizontal and 90 degrees to its left,
//! `w` up. Shaping filters with `T = L / V` (V = airspeed, floored at [`MIN_AIRSPEED_MPS`]
//! because Taylor's frozen-turbulence hypothesis fails near hover):
//! `H_u = sigma_u sqrt(2T/pi) / (1 + T s)`,
//! `H_v,w = sigma sqrt(T/pi) (1 + sqrt(3) T s) / (1 + T s)^2`.
//! Their autocorrelations are `sigma^2 e^(-tau/T)` and `sigma^2 e^(-tau/T) (1 - tau / (2T))`.
//!
//! Discretisation: the second-order filter is written as two cascaded first-order lags,
//! `y = sqrt(3) x1 + (1 - sqrt(3)) x2`, whose transition matrix and process-noise covariance
//! have closed forms, so every step is exact for any dt and any T (no Euler error). The states
//! are kept at unit output variance; their stationary covariance does not depend on T, so the
//! process stays stationary when the vehicle's altitude or airspeed (hence T) changes.

use crate::math::{M_PER_FT, Vec3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Airspeed floor for the filter time constants, m/s.
pub const MIN_AIRSPEED_MPS: f64 = 1.0;

const SQRT3: f64 = 1.732_050_807_568_877_2;

/// Turbulence intensities (m/s) and scale lengths (m) at one altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrydenScales {
    pub sigma_u_mps: f64,
    pub sigma_v_mps: f64,
    pub sigma_w_mps: f64,
    pub l_u_m: f64,
    pub l_v_m: f64,
    pub l_w_m: f64,
}

/// MIL-F-8785C low-altitude scales at height `h_m` above ground for a 20-ft wind `w20_mps`.
pub fn dryden_scales(h_m: f64, w20_mps: f64) -> DrydenScales {
    let h_ft = (h_m / M_PER_FT).clamp(10.0, 1000.0);
    let base = 0.177 + 0.000_823 * h_ft;
    let l_w_ft = h_ft;
    let base_04 = base.powf(0.4); // one pow in the inner loop: base^1.2 = (base^0.4)^3
    let l_uv_ft = h_ft / (base_04 * base_04 * base_04);
    let sigma_w = 0.1 * w20_mps;
    let sigma_uv = sigma_w / base_04;
    DrydenScales {
        sigma_u_mps: sigma_uv,
        sigma_v_mps: sigma_uv,
        sigma_w_mps: sigma_w,
        l_u_m: l_uv_ft * M_PER_FT,
        l_v_m: l_uv_ft * M_PER_FT,
        l_w_m: l_w_ft * M_PER_FT,
    }
}

/// State of the three shaping filters; outputs have unit variance before scaling by sigma.
#[derive(Debug, Clone, Default)]
pub struct DrydenTurbulence {
    u: f64,
    v: [f64; 2],
    w: [f64; 2],
    /// 20-ft wind speed setting the intensities, m/s.
    w20_mps: f64,
}

impl DrydenTurbulence {
    /// Filters started from their stationary distribution, so the first sample is already
    /// representative.
    pub fn new<R: Rng + ?Sized>(w20_mps: f64, rng: &mut R) -> Self {
        let mut t = Self {
            w20_mps,
            ..Default::default()
        };
        t.u = normal(rng);
        t.v = stationary_pair(rng);
        t.w = stationary_pair(rng);
        t
    }

    /// Advances by `dt_s` at height `h_m` and airspeed `airspeed_mps`, then returns the
    /// turbulence velocity in ENU m/s; `mean_wind_dir_enu` orients the u axis (any horizontal
    /// vector; East is used when it is near zero).
    pub fn step<R: Rng + ?Sized>(
        &mut self,
        dt_s: f64,
        h_m: f64,
        airspeed_mps: f64,
        mean_wind_dir_enu: &Vec3,
        rng: &mut R,
    ) -> Vec3 {
        if self.w20_mps == 0.0 {
            return Vec3::zeros();
        }
        let s = dryden_scales(h_m, self.w20_mps);
        let v_air = airspeed_mps.max(MIN_AIRSPEED_MPS);
        let a = (-dt_s * v_air / s.l_u_m).exp();
        self.u = a * self.u + (1.0 - a * a).sqrt() * normal(rng);
        step_pair(&mut self.v, dt_s, s.l_v_m / v_air, rng);
        step_pair(&mut self.w, dt_s, s.l_w_m / v_air, rng);
        let along = horizontal_unit(mean_wind_dir_enu);
        let left = Vec3::new(-along.y, along.x, 0.0);
        along * (s.sigma_u_mps * self.u)
            + left * (s.sigma_v_mps * pair_output(&self.v))
            + Vec3::z() * (s.sigma_w_mps * pair_output(&self.w))
    }
}

fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

fn horizontal_unit(v: &Vec3) -> Vec3 {
    let h = Vec3::new(v.x, v.y, 0.0);
    let n = h.norm();
    if n < 1e-6 { Vec3::x() } else { h / n }
}

#[inline]
fn pair_output(x: &[f64; 2]) -> f64 {
    SQRT3 * x[0] + (1.0 - SQRT3) * x[1]
}

/// Stationary covariance of the cascade at unit output variance: [[1/2, 1/4], [1/4, 1/4]].
fn stationary_pair<R: Rng + ?Sized>(rng: &mut R) -> [f64; 2] {
    let (l11, l21, l22) = cholesky2(0.5, 0.25, 0.25);
    let (n1, n2) = (normal(rng), normal(rng));
    [l11 * n1, l21 * n1 + l22 * n2]
}

/// Exact step of `T x1' = -x1 + xi`, `T x2' = -x2 + x1`, xi white with intensity T (unit output
/// variance).
fn step_pair<R: Rng + ?Sized>(x: &mut [f64; 2], h: f64, t: f64, rng: &mut R) {
    let e = (-h / t).exp();
    let x1 = e * x[0];
    let x2 = e * (h / t * x[0] + x[1]);
    let (q11, q12, q22) = pair_noise_cov(h, t, e);
    let (l11, l21, l22) = cholesky2(q11, q12, q22);
    let (n1, n2) = (normal(rng), normal(rng));
    x[0] = x1 + l11 * n1;
    x[1] = x2 + l21 * n1 + l22 * n2;
}

/// Process-noise covariance of one step: `(q / T^2) int_0^h e^(-2 tau / T) [1, tau/T; tau/T,
/// (tau/T)^2] d tau` with q = T, in closed form (series for tiny h/T to avoid cancellation).
/// `e_h = e^(-h/T)`, which the caller has already computed.
fn pair_noise_cov(h: f64, t: f64, e_h: f64) -> (f64, f64, f64) {
    let a = 2.0 / t;
    let ah = a * h;
    let (i0, i1, i2) = if ah < 1e-4 {
        (
            h - a * h * h / 2.0,
            h * h / 2.0 - a * h.powi(3) / 3.0,
            h.powi(3) / 3.0 - a * h.powi(4) / 4.0,
        )
    } else {
        let e = e_h * e_h;
        (
            (1.0 - e) / a,
            (1.0 - e * (1.0 + ah)) / (a * a),
            (2.0 - e * (2.0 + 2.0 * ah + ah * ah)) / (a * a * a),
        )
    };
    (i0 / t, i1 / (t * t), i2 / (t * t * t))
}

fn cholesky2(a11: f64, a12: f64, a22: f64) -> (f64, f64, f64) {
    let l11 = a11.max(0.0).sqrt();
    let l21 = if l11 > 0.0 { a12 / l11 } else { 0.0 };
    let l22 = (a22 - l21 * l21).max(0.0).sqrt();
    (l11, l21, l22)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::SeedableRng;

    #[test]
    fn scales_match_hand_computation_at_50_m() {
        let s = dryden_scales(50.0, 5.0);
        let h_ft = 50.0 / 0.3048;
        let base: f64 = 0.177 + 0.000823 * h_ft;
        assert_relative_eq!(s.l_w_m, 50.0, epsilon = 1e-9);
        assert_relative_eq!(s.l_u_m, 202.26, max_relative = 1e-3);
        assert_relative_eq!(s.sigma_w_mps, 0.5, epsilon = 1e-12);
        assert_relative_eq!(s.sigma_u_mps, 0.5 / base.powf(0.4), epsilon = 1e-12);
        assert_relative_eq!(s.sigma_u_mps / s.sigma_w_mps, 1.5934, max_relative = 1e-3);
    }

    #[test]
    fn height_is_clamped_to_spec_range() {
        assert_eq!(dryden_scales(0.0, 3.0), dryden_scales(3.048, 3.0));
        assert_eq!(dryden_scales(1000.0, 3.0), dryden_scales(304.8, 3.0));
    }

    #[test]
    fn noise_covariance_tends_to_stationary() {
        let cov = |h: f64, t: f64| pair_noise_cov(h, t, (-h / t).exp());
        let (a, b, c) = cov(1e4, 1.0);
        assert_relative_eq!(a, 0.5, epsilon = 1e-12);
        assert_relative_eq!(b, 0.25, epsilon = 1e-12);
        assert_relative_eq!(c, 0.25, epsilon = 1e-12);
        // Series and closed form agree at the switch-over.
        let t = 10.0;
        let lo = cov(0.999e-4 * t / 2.0, t);
        let hi = cov(1.001e-4 * t / 2.0, t);
        assert_relative_eq!(lo.0, hi.0, max_relative = 1e-2);
        assert_relative_eq!(lo.2, hi.2, max_relative = 1e-2);
    }

    /// Sample variance and autocorrelation of each axis against the Dryden theory.
    #[test]
    fn variances_and_autocorrelations_match_theory() {
        let (h_m, w20, v_air, dt) = (30.0, 6.0, 8.0, 0.1);
        let s = dryden_scales(h_m, w20);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut turb = DrydenTurbulence::new(w20, &mut rng);
        let n = 400_000;
        let mean_dir = Vec3::new(0.0, 1.0, 0.0); // u along North, v towards West
        let xs: Vec<Vec3> = (0..n)
            .map(|_| turb.step(dt, h_m, v_air, &mean_dir, &mut rng))
            .collect();
        type Axis = (fn(&Vec3) -> f64, f64, f64, bool);
        let axes: [Axis; 3] = [
            (|x: &Vec3| x.y, s.sigma_u_mps, s.l_u_m, false),
            (|x: &Vec3| -x.x, s.sigma_v_mps, s.l_v_m, true),
            (|x: &Vec3| x.z, s.sigma_w_mps, s.l_w_m, true),
        ];
        for (get, sigma, l, second_order) in axes {
            let y: Vec<f64> = xs.iter().map(get).collect();
            let var = y.iter().map(|v| v * v).sum::<f64>() / n as f64;
            assert_relative_eq!(var, sigma * sigma, max_relative = 0.08);
            let t = l / v_air;
            for lag_s in [0.5 * t, t, 2.0 * t] {
                let k = (lag_s / dt).round() as usize;
                let tau = k as f64 * dt;
                let r = y[..n - k]
                    .iter()
                    .zip(&y[k..])
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    / (n - k) as f64;
                let rho = r / var;
                let theory = if second_order {
                    (-tau / t).exp() * (1.0 - tau / (2.0 * t))
                } else {
                    (-tau / t).exp()
                };
                assert!(
                    (rho - theory).abs() < 0.06,
                    "lag {tau}: rho {rho} theory {theory} (L {l})"
                );
            }
        }
    }

    #[test]
    fn zero_wind_means_no_turbulence() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut t = DrydenTurbulence::new(0.0, &mut rng);
        assert_eq!(t.step(0.1, 20.0, 5.0, &Vec3::x(), &mut rng), Vec3::zeros());
    }
}
