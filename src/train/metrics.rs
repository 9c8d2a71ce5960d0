//! The paper's evaluation metrics, per flight: MAPE of power, RE (mean relative error of energy
//! over flight sections cut at yaw changes), and the relative error of total energy.
//!
//! Sections: change points of the unwrapped heading by PELT (Killick et al. 2012) with the L2
//! cost, penalty [`PELT_PENALTY`] rad^2 and segments of at least [`MIN_SECTION_STEPS`] samples.
//! The paper's code uses `ruptures.Pelt(model="l2")` with penalty 5 on the raw heading.

use super::MIN_VALID_POWER_W;

/// PELT penalty per change point, rad^2.
pub const PELT_PENALTY: f64 = 5.0;
/// Shortest section, samples (2 s at 0.1 s).
pub const MIN_SECTION_STEPS: usize = 20;

/// Mean absolute percentage error over rows whose measured power is valid, %.
pub fn mape_percent(predicted_w: &[f64], measured_w: &[f64]) -> f64 {
    let (sum, n) = predicted_w
        .iter()
        .zip(measured_w)
        .filter(|(_, m)| **m >= MIN_VALID_POWER_W)
        .fold((0.0, 0usize), |(s, n), (p, m)| {
            (s + ((p - m) / m).abs(), n + 1)
        });
    if n == 0 {
        f64::NAN
    } else {
        100.0 * sum / n as f64
    }
}

/// Trapezoid energy of a uniformly sampled power series, J.
pub fn energy_j(p: &[f64], dt_s: f64) -> f64 {
    if p.len() < 2 {
        return 0.0;
    }
    (p.iter().sum::<f64>() - 0.5 * (p[0] + p[p.len() - 1])) * dt_s
}

/// Relative error of total energy, %.
pub fn total_energy_error_percent(predicted_w: &[f64], measured_w: &[f64], dt_s: f64) -> f64 {
    let (e_p, e_m) = (energy_j(predicted_w, dt_s), energy_j(measured_w, dt_s));
    100.0 * (e_p - e_m).abs() / e_m
}

/// RE: mean over sections `[b_i, b_{i+1})` of the relative energy error, %.
pub fn section_energy_error_percent(
    predicted_w: &[f64],
    measured_w: &[f64],
    bounds: &[usize],
    dt_s: f64,
) -> f64 {
    let errs: Vec<f64> = bounds
        .windows(2)
        .filter(|w| w[1] - w[0] >= 2)
        .map(|w| {
            let (p, m) = (&predicted_w[w[0]..w[1]], &measured_w[w[0]..w[1]]);
            (energy_j(p, dt_s) - energy_j(m, dt_s)).abs() / energy_j(m, dt_s)
        })
        .collect();
    100.0 * errs.iter().sum::<f64>() / errs.len().max(1) as f64
}

/// Section boundaries (first 0, last `x.len()`) from PELT with the L2 cost.
pub fn pelt_l2(x: &[f64], penalty: f64, min_size: usize) -> Vec<usize> {
    let n = x.len();
    let (mut s1, mut s2) = (vec![0.0; n + 1], vec![0.0; n + 1]);
    for i in 0..n {
        s1[i + 1] = s1[i] + x[i];
        s2[i + 1] = s2[i] + x[i] * x[i];
    }
    let cost = |a: usize, b: usize| {
        let m = (b - a) as f64;
        s2[b] - s2[a] - (s1[b] - s1[a]).powi(2) / m
    };
    let mut f = vec![f64::INFINITY; n + 1];
    let mut last = vec![0usize; n + 1];
    f[0] = -penalty;
    let mut candidates: Vec<usize> = vec![0];
    for t in min_size..=n {
        let (best, arg) = candidates
            .iter()
            .filter(|&&tau| t - tau >= min_size)
            .map(|&tau| (f[tau] + cost(tau, t) + penalty, tau))
            .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a });
        if best.is_finite() {
            f[t] = best;
            last[t] = arg;
        }
        candidates.retain(|&tau| t - tau < min_size || f[tau] + cost(tau, t) <= f[t]);
        if t + min_size <= n || t == n {
            candidates.push(t);
        }
    }
    let mut bounds = vec![n];
    let mut t = n;
    while t > 0 {
        t = last[t];
        bounds.push(t);
    }
    bounds.reverse();
    bounds
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_hand_computed() {
        assert!((mape_percent(&[110.0, 180.0, 5.0], &[100.0, 200.0, 1.0]) - 10.0).abs() < 1e-12);
        // Constant 200 W vs 100 W over 1 s: 100 % total error.
        let p = [200.0; 11];
        let m = [100.0; 11];
        assert!((total_energy_error_percent(&p, &m, 0.1) - 100.0).abs() < 1e-9);
        // Two sections: one exact, one 50 % high: RE 25 %.
        let pred = [100.0, 100.0, 100.0, 150.0, 150.0, 150.0];
        let meas = [100.0; 6];
        assert!((section_energy_error_percent(&pred, &meas, &[0, 3, 6], 0.1) - 25.0).abs() < 1e-9);
    }

    #[test]
    fn pelt_finds_heading_steps() {
        let mut x = vec![0.0; 100];
        x.extend(vec![1.5; 80]);
        x.extend(vec![-1.0; 120]);
        for (i, v) in x.iter_mut().enumerate() {
            *v += 0.01 * ((i * 7919) % 13) as f64 / 13.0;
        }
        assert_eq!(
            pelt_l2(&x, PELT_PENALTY, MIN_SECTION_STEPS),
            vec![0, 100, 180, 300]
        );
        assert_eq!(
            pelt_l2(&vec![0.3; 50], PELT_PENALTY, MIN_SECTION_STEPS),
            vec![0, 50]
        );
    }
}
