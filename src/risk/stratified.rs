//! Risk of runs whose energy is uncertain beyond the simulation: each run holds one risk per
//! stratum of its prediction-error factor, the strata weighted alike in every run, so a run's
//! risk is integrated over the factor instead of read at one draw of it (conditional Monte
//! Carlo). The factor is independent of the flight and its law is known, so this takes away
//! the share of the variance it drew, at no simulation cost.
//!
//! Point estimates are those of the mixture of the runs' strata. Intervals treat the runs,
//! not the strata, as the independent units: the CVaR's standard error is the spread over runs
//! of each run's mean influence, the VaR's that of each run's share of mass below the VaR.
//! With one stratum both are exactly [`super::summarise_risk`]'s.

use super::tail::{TailInterval, Z_95, check_finite, summarise_risk, thin_tail_warning};
use super::{RiskError, RiskLevel, RiskSummary};

/// Per-run risks, one per stratum.
#[derive(Debug, Clone, PartialEq)]
pub struct StratifiedRisks {
    /// Each stratum's probability, the same in every run; they add up to 1.
    weights: Vec<f64>,
    /// Run-major: run `i`'s strata are `values[i * M..(i + 1) * M]`.
    values: Vec<f64>,
}

impl StratifiedRisks {
    /// No runs yet, with strata of these probabilities (at least one, adding up to 1).
    pub fn new(weights: Vec<f64>) -> Self {
        assert!(!weights.is_empty(), "at least one stratum");
        Self {
            weights,
            values: Vec::new(),
        }
    }

    /// Adds a run's risk at each stratum (as many as there are strata).
    pub fn push_run(&mut self, risks: impl IntoIterator<Item = f64>) {
        let before = self.values.len();
        self.values.extend(risks);
        assert_eq!(
            self.values.len() - before,
            self.strata(),
            "one risk per stratum"
        );
    }

    /// Adds a run whose risk is `risk` whatever the factor (a failed run, at the maximum).
    pub fn push_certain(&mut self, risk: f64) {
        self.values
            .extend(std::iter::repeat_n(risk, self.weights.len()));
    }

    pub fn strata(&self) -> usize {
        self.weights.len()
    }

    pub fn runs(&self) -> usize {
        self.values.len() / self.strata()
    }

    /// The first `runs` runs alone.
    pub fn prefix(&self, runs: usize) -> Self {
        Self {
            weights: self.weights.clone(),
            values: self.values[..runs * self.strata()].to_vec(),
        }
    }

    /// Run `i`'s risks, one per stratum.
    fn run(&self, i: usize) -> &[f64] {
        let m = self.strata();
        &self.values[i * m..(i + 1) * m]
    }
}

/// Mean, VaR and CVaR of the runs' risks integrated over their strata, with 95 % intervals
/// whose units are the runs, and a warning when the tail holds few runs.
pub fn summarise_stratified_risk(
    r: &StratifiedRisks,
    level: RiskLevel,
) -> Result<RiskSummary, RiskError> {
    if r.strata() == 1 {
        return summarise_risk(&r.values, level);
    }
    check_finite(&r.values)?;
    let n = r.runs();
    let nu = level.get();
    let mixture = Mixture::of(r);
    let var = mixture.quantile(nu);
    let mean = mixture.mean();
    // No more than the largest value (the probabilities' rounding could put it a bit above).
    let cvar = (var + mixture.excess_over(var) / (1.0 - nu)).min(mixture.max());
    // Per run: its mean influence on the CVaR, and its mass at or below the VaR.
    let (influence, below): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|i| {
            let run = r.run(i);
            let excess: f64 = run
                .iter()
                .zip(&r.weights)
                .map(|(x, w)| w * (x - var).max(0.0))
                .sum();
            let below: f64 = run
                .iter()
                .zip(&r.weights)
                .filter(|(x, _)| **x <= var)
                .map(|(_, w)| w)
                .sum();
            (var + excess / (1.0 - nu), below)
        })
        .unzip();
    let cvar_se = (sample_variance(&influence) / n as f64).sqrt();
    // Var(F_i) at the true VaR, where E[F_i] = nu: nu (1 - nu) less what the runs' own spread
    // between 0 and 1 takes (for one stratum, F_i is 0 or 1 and this is nu (1 - nu)).
    let within = below.iter().map(|f| f * (1.0 - f)).sum::<f64>() / n as f64;
    let half = Z_95 * ((nu * (1.0 - nu) - within).max(0.0) / n as f64).sqrt();
    let interval = TailInterval {
        var_low: mixture.quantile(nu - half),
        var_high: mixture.quantile(nu + half),
        cvar_se,
        cvar_low: cvar - Z_95 * cvar_se,
        cvar_high: cvar + Z_95 * cvar_se,
    };
    let tail_samples = n as f64 * (1.0 - nu);
    Ok(RiskSummary {
        nu,
        mean,
        var,
        cvar,
        tail_samples,
        interval,
        warning: thin_tail_warning(n, level),
    })
}

/// Every run's strata as one distribution: values ascending with their probabilities.
struct Mixture {
    values: Vec<f64>,
    /// Cumulative probability up to and including each value.
    cumulative: Vec<f64>,
}

impl Mixture {
    fn of(r: &StratifiedRisks) -> Self {
        let per_run = 1.0 / r.runs() as f64;
        let mut pairs: Vec<(f64, f64)> = r
            .values
            .iter()
            .zip(r.weights.iter().cycle())
            .map(|(&x, &w)| (x, w * per_run))
            .collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut acc = 0.0;
        let cumulative = pairs
            .iter()
            .map(|(_, w)| {
                acc += w;
                acc
            })
            .collect();
        Self {
            values: pairs.iter().map(|(x, _)| *x).collect(),
            cumulative,
        }
    }

    /// The lower `p`-quantile, `inf { x : F(x) >= p }` (the tolerance absorbs the rounding of
    /// the summed probabilities), clamped to the values' range.
    fn quantile(&self, p: f64) -> f64 {
        let k = self.cumulative.partition_point(|&c| c < p - 1e-12);
        self.values[k.min(self.values.len() - 1)]
    }

    fn max(&self) -> f64 {
        self.values[self.values.len() - 1]
    }

    fn mean(&self) -> f64 {
        self.weighted().map(|(x, w)| x * w).sum()
    }

    /// `E[(X - v)+]`.
    fn excess_over(&self, v: f64) -> f64 {
        self.weighted().map(|(x, w)| w * (x - v).max(0.0)).sum()
    }

    fn weighted(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let mut prev = 0.0;
        self.values
            .iter()
            .zip(&self.cumulative)
            .map(move |(&x, &c)| {
                let w = c - prev;
                prev = c;
                (x, w)
            })
    }
}

/// Sample variance (N - 1 denominator; 0 for one value).
fn sample_variance(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return 0.0;
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
}

#[cfg(test)]
mod tests {
    use super::super::tail::tests::assert_covers_95;
    use super::*;
    use crate::math::{normal_quantile, normal_sf};
    use crate::sim::PredictionError;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn level(nu: f64) -> RiskLevel {
        RiskLevel::new(nu).unwrap()
    }

    /// One stratum is the plain estimator, bit for bit.
    #[test]
    fn one_stratum_is_the_plain_estimator() {
        let xs: Vec<f64> = (0..300).map(|i| ((i * 37) % 101) as f64 * 0.01).collect();
        let mut r = StratifiedRisks::new(vec![1.0]);
        for &x in &xs {
            r.push_run([x]);
        }
        assert_eq!(
            summarise_stratified_risk(&r, level(0.9)).unwrap(),
            summarise_risk(&xs, level(0.9)).unwrap()
        );
    }

    /// Runs whose strata are all alike give the plain estimates of those values, and strata
    /// given explicitly give the mixture's hand-computed CVaR.
    #[test]
    fn strata_are_weighted_mass() {
        // Two runs, strata of weights 0.75 and 0.25: the mixture is 1 (3/8), 2 (1/8),
        // 3 (3/8), 4 (1/8). Its 75 % tail: 4 (1/8) and 3 (1/8): CVaR 3.5, VaR 3.
        let mut r = StratifiedRisks::new(vec![0.75, 0.25]);
        r.push_run([1.0, 2.0]);
        r.push_run([3.0, 4.0]);
        let s = summarise_stratified_risk(&r, level(0.75)).unwrap();
        assert_eq!((s.var, s.cvar), (3.0, 3.5));
        assert!((s.mean - 2.25).abs() < 1e-15);
        // A run certain of its risk is that risk at every stratum.
        let mut c = StratifiedRisks::new(vec![0.5, 0.5]);
        c.push_certain(7.0);
        c.push_run([1.0, 3.0]);
        let s = summarise_stratified_risk(&c, level(0.5)).unwrap();
        assert_eq!((s.var, s.cvar), (3.0, 7.0));
        // The CVaR is never above the largest risk, whatever the probabilities' rounding.
        let mut thirds = StratifiedRisks::new(vec![0.1, 0.3, 0.6]);
        for _ in 0..7 {
            thirds.push_run([0.3, 0.9, 1.0]);
        }
        let s = summarise_stratified_risk(&thirds, level(0.95)).unwrap();
        assert_eq!((s.var, s.cvar), (1.0, 1.0));
        assert_eq!(c.prefix(1).runs(), 1);
        assert!(
            summarise_stratified_risk(&c.prefix(1), level(0.5))
                .unwrap()
                .cvar
                == 7.0
        );
    }

    #[test]
    fn non_finite_risks_are_refused() {
        let mut r = StratifiedRisks::new(vec![0.5, 0.5]);
        r.push_run([1.0, f64::NAN]);
        assert!(summarise_stratified_risk(&r, level(0.9)).is_err());
        let empty = StratifiedRisks::new(vec![0.5, 0.5]);
        assert!(summarise_stratified_risk(&empty, level(0.9)).is_err());
    }

    /// The coverage test of [`super::super::tail`] for the stratified estimator: each run's
    /// value is `s_i k` with `s_i` lognormal (the simulation's spread, `tau`) and `k` the
    /// prediction error's factor (`sigma`) integrated over its strata, so the true
    /// distribution is lognormal with log spread `sqrt(tau^2 + sigma^2)` and known VaR and
    /// CVaR. Over 1000 seeded repetitions of 1000 runs, both intervals contain the truth in 93
    /// to 97 % of them, with the factor a match for the simulation's spread and with it
    /// dominant (as on the Matrice 100: 0.033 against 0.009); and the CVaR's interval is
    /// narrower than one draw per run gives, by more where the factor dominates.
    #[test]
    fn stratified_intervals_cover_the_true_tail_95_percent_of_the_time() {
        let nu = 0.95;
        let z_nu = normal_quantile(nu);
        for (tau, sigma, narrower) in [(0.1, 0.1, 1.3), (0.03, 0.1, 2.5)] {
            let strata = PredictionError { log_sigma: sigma }.strata();
            let spread: f64 = (tau * tau + sigma * sigma).sqrt();
            let mu = -0.5 * spread * spread;
            let true_var = (mu + spread * z_nu).exp();
            let true_cvar =
                (mu + 0.5 * spread * spread).exp() * normal_sf(z_nu - spread) / (1.0 - nu);
            let (mut var_hits, mut cvar_hits) = (0, 0);
            let (mut width, mut plain_width) = (0.0, 0.0);
            let repetitions = 1000;
            for seed in 0..repetitions {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                let mut r = StratifiedRisks::new(strata.weights.clone());
                let mut drawn = Vec::new();
                for _ in 0..1000 {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    let s = (tau * z - 0.5 * tau * tau).exp();
                    r.push_run(strata.factors.iter().map(|k| s * k));
                    let z: f64 = StandardNormal.sample(&mut rng);
                    drawn.push(s * (sigma * z - 0.5 * sigma * sigma).exp());
                }
                let summary = summarise_stratified_risk(&r, level(nu)).unwrap();
                let ci = summary.interval;
                var_hits += usize::from(ci.var_low <= true_var && true_var <= ci.var_high);
                cvar_hits += usize::from(ci.cvar_low <= true_cvar && true_cvar <= ci.cvar_high);
                width += ci.cvar_halfwidth();
                plain_width += summarise_risk(&drawn, level(nu))
                    .unwrap()
                    .interval
                    .cvar_halfwidth();
            }
            let share = |hits: usize| hits as f64 / repetitions as f64;
            eprintln!(
                "tau {tau}, sigma {sigma}: coverage VaR {:.3}, CVaR {:.3}; CVaR half-width {:.3} x narrower than one draw per run",
                share(var_hits),
                share(cvar_hits),
                plain_width / width
            );
            assert_covers_95(share(var_hits), share(cvar_hits));
            assert!(plain_width / width > narrower, "{}", plain_width / width);
        }
    }
}
