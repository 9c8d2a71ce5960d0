use super::{RiskError, RiskLevel};

/// Below this many samples in the tail (`N (1 - nu)`) the CVaR estimate carries a warning.
pub const MIN_TAIL_SAMPLES: f64 = 10.0;

/// VaR and CVaR of one sample set at one level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TailEstimate {
    /// Value at risk: the lower nu-quantile `inf { x : F(x) >= nu }` of the empirical distribution.
    pub var: f64,
    /// Conditional value at risk: the mean of the worst `1 - nu` of the probability mass.
    pub cvar: f64,
}

/// VaR and CVaR of the empirical distribution of `samples` (equal weights).
///
/// Estimator: Rockafellar-Uryasev, `CVaR = VaR + E[(X - VaR)+] / (1 - nu)`, evaluated at the
/// exact empirical VaR. For equally weighted samples this equals the average of the upper tail of
/// mass `1 - nu` in which the sample at the VaR contributes only its fractional atom
/// `F(VaR) - nu`, so it is exact for any N, including `N (1 - nu)` not an integer.
pub fn tail_of(samples: &[f64], level: RiskLevel) -> Result<TailEstimate, RiskError> {
    Ok(tail_of_sorted(&sorted_finite(samples)?, level))
}

/// `samples` sorted ascending, once they are known to be finite and not empty.
fn sorted_finite(samples: &[f64]) -> Result<Vec<f64>, RiskError> {
    check_finite(samples)?;
    let mut sorted = samples.to_vec();
    sorted.sort_by(f64::total_cmp);
    Ok(sorted)
}

/// [`tail_of`] on samples already sorted ascending (and finite, not empty).
fn tail_of_sorted(sorted: &[f64], level: RiskLevel) -> TailEstimate {
    let n = sorted.len() as f64;
    let nu = level.get();
    // Smallest k (1-based) with k / N >= nu; the tolerance absorbs rounding of nu * N.
    let k = ((nu * n - 1e-9).ceil() as usize).clamp(1, sorted.len());
    let var = sorted[k - 1];
    let excess: f64 = sorted[k..].iter().map(|x| x - var).sum();
    // No more than the largest sample (rounding could put it a bit above).
    let cvar = (var + excess / (n * (1.0 - nu))).min(sorted[sorted.len() - 1]);
    TailEstimate { var, cvar }
}

/// Two-sided 95 % confidence intervals for the VaR and the CVaR of an estimate from `N`
/// independent runs, and the CVaR's standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TailInterval {
    /// Distribution-free interval for the VaR: the order statistics `X_(lo)`, `X_(hi)` whose
    /// ranks are `N nu -/+ 1.96 sqrt(N nu (1 - nu))` (the normal approximation of the binomial
    /// count below the true quantile).
    pub var_low: f64,
    pub var_high: f64,
    /// Asymptotic standard error of the CVaR estimate: the sample standard deviation of its
    /// influence function `VaR + (X - VaR)+ / (1 - nu)` over `sqrt(N)` (Hong and Liu 2009).
    pub cvar_se: f64,
    /// `CVaR -/+ 1.96 cvar_se`.
    pub cvar_low: f64,
    pub cvar_high: f64,
}

impl TailInterval {
    /// Half the width of the CVaR's interval: what an adaptive run count aims at.
    pub fn cvar_halfwidth(&self) -> f64 {
        0.5 * (self.cvar_high - self.cvar_low)
    }
}

/// The 97.5 % standard normal quantile.
pub(super) const Z_95: f64 = 1.959_963_984_540_054;

/// 95 % intervals around [`tail_of`]'s estimates of `samples`.
pub fn tail_interval(samples: &[f64], level: RiskLevel) -> Result<TailInterval, RiskError> {
    let sorted = sorted_finite(samples)?;
    Ok(interval_of_sorted(
        &sorted,
        tail_of_sorted(&sorted, level),
        level,
    ))
}

/// [`tail_interval`] on sorted samples whose tail estimate is `tail`.
fn interval_of_sorted(sorted: &[f64], tail: TailEstimate, level: RiskLevel) -> TailInterval {
    let n = sorted.len() as f64;
    let nu = level.get();
    let half = Z_95 * (n * nu * (1.0 - nu)).sqrt();
    let rank = |r: f64| (r.round() as usize).clamp(1, sorted.len()) - 1;
    let (var_low, var_high) = (
        sorted[rank(n * nu - half)],
        sorted[rank(n * nu + half + 1.0)],
    );
    let influence = |x: f64| tail.var + (x - tail.var).max(0.0) / (1.0 - nu);
    let mean = sorted.iter().map(|&x| influence(x)).sum::<f64>() / n;
    let variance = if sorted.len() > 1 {
        sorted
            .iter()
            .map(|&x| (influence(x) - mean).powi(2))
            .sum::<f64>()
            / (n - 1.0)
    } else {
        0.0
    };
    let cvar_se = (variance / n).sqrt();
    TailInterval {
        var_low,
        var_high,
        cvar_se,
        cvar_low: tail.cvar - Z_95 * cvar_se,
        cvar_high: tail.cvar + Z_95 * cvar_se,
    }
}

pub(super) fn check_finite(samples: &[f64]) -> Result<(), RiskError> {
    if samples.is_empty() {
        return Err(RiskError::Empty);
    }
    match samples.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(RiskError::NonFinite {
            index,
            value: samples[index],
        }),
        None => Ok(()),
    }
}

/// Risk statistics of a set of per-run risks.
#[derive(Debug, Clone, PartialEq)]
pub struct RiskSummary {
    /// The level the tail statistics refer to.
    pub nu: f64,
    /// Mean risk.
    pub mean: f64,
    /// VaR_nu of the risk.
    pub var: f64,
    /// CVaR_nu of the risk.
    pub cvar: f64,
    /// Expected number of samples in the tail, `N (1 - nu)`.
    pub tail_samples: f64,
    /// 95 % confidence intervals of the VaR and the CVaR.
    pub interval: TailInterval,
    /// Set when the tail holds fewer than [`MIN_TAIL_SAMPLES`] samples.
    pub warning: Option<String>,
}

/// Mean, VaR and CVaR of per-run risks with their 95 % intervals, and a warning when the tail
/// is thin.
pub fn summarise_risk(risks: &[f64], level: RiskLevel) -> Result<RiskSummary, RiskError> {
    let sorted = sorted_finite(risks)?;
    let tail = tail_of_sorted(&sorted, level);
    let interval = interval_of_sorted(&sorted, tail, level);
    let n = risks.len() as f64;
    let tail_samples = n * (1.0 - level.get());
    let warning = thin_tail_warning(risks.len(), level);
    Ok(RiskSummary {
        nu: level.get(),
        mean: risks.iter().sum::<f64>() / n,
        var: tail.var,
        cvar: tail.cvar,
        tail_samples,
        interval,
        warning,
    })
}

/// The warning of a tail of fewer than [`MIN_TAIL_SAMPLES`] of `runs` runs.
pub(super) fn thin_tail_warning(runs: usize, level: RiskLevel) -> Option<String> {
    let n = runs as f64;
    let tail_samples = n * (1.0 - level.get());
    (tail_samples < MIN_TAIL_SAMPLES).then(|| {
        format!(
            "only {tail_samples:.1} of {n} runs lie in the {:.0}% tail; CVaR is a noisy estimate, \
             use at least {} runs",
            (1.0 - level.get()) * 100.0,
            (MIN_TAIL_SAMPLES / (1.0 - level.get())).ceil()
        )
    })
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::risk::RiskProfile;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// Obvious reference: walk down the sorted samples, giving each weight 1/N, until the tail
    /// mass 1 - nu is filled; the last sample gets the fractional remainder.
    fn reference_cvar(samples: &[f64], nu: f64) -> f64 {
        let mut s = samples.to_vec();
        s.sort_by(|a, b| b.total_cmp(a));
        let w = 1.0 / s.len() as f64;
        let mut left = 1.0 - nu;
        let mut acc = 0.0;
        for x in s {
            let take = w.min(left);
            acc += take * x;
            left -= take;
            if left <= 1e-15 {
                break;
            }
        }
        acc / (1.0 - nu)
    }

    #[test]
    fn hand_computed_ten_samples() {
        let x: Vec<f64> = (1..=10).map(f64::from).collect();
        // nu = 0.8: VaR is the 8th value, the tail is {9, 10}.
        let t = tail_of(&x, RiskLevel::new(0.8).unwrap()).unwrap();
        assert_relative_eq!(t.var, 8.0);
        assert_relative_eq!(t.cvar, 9.5, epsilon = 1e-12);
        // nu = 0.75: VaR = 8 (F(8) = 0.8 >= 0.75); tail mass 0.25 = 9, 10 and half of 8's atom.
        let t = tail_of(&x, RiskLevel::new(0.75).unwrap()).unwrap();
        assert_relative_eq!(t.var, 8.0);
        assert_relative_eq!(
            t.cvar,
            (0.1 * 10.0 + 0.1 * 9.0 + 0.05 * 8.0) / 0.25,
            epsilon = 1e-12
        );
    }

    #[test]
    fn single_sample_has_cvar_equal_to_it() {
        let t = tail_of(&[3.5], RiskLevel::default()).unwrap();
        assert_eq!((t.var, t.cvar), (3.5, 3.5));
    }

    #[test]
    fn thin_tail_warns() {
        let s = summarise_risk(&[0.1; 100], RiskLevel::default()).unwrap();
        assert!(s.warning.is_some());
        let s = summarise_risk(&[0.1; 1000], RiskLevel::default()).unwrap();
        assert!(s.warning.is_none());
    }

    #[test]
    fn rejects_nan_and_empty() {
        assert_eq!(tail_of(&[], RiskLevel::default()), Err(RiskError::Empty));
        assert!(matches!(
            tail_of(&[1.0, f64::NAN], RiskLevel::default()),
            Err(RiskError::NonFinite { index: 1, .. })
        ));
    }

    /// The paper's illustration: with gamma 6.93, lambda 10, b 40, a longer right tail of energy
    /// raises CVaR clearly while mean risk and VaR barely move.
    #[test]
    fn longer_tail_raises_cvar_not_mean_or_var() {
        let p = RiskProfile::new(40.0, 10.0, Some(6.93)).unwrap();
        let level = RiskLevel::new(0.95).unwrap();
        let n = 2000;
        // Energies (J here, as in the paper's toy): a narrow body around 20; the long-tail set
        // moves its worst 3% (beyond the VaR quantile) out towards the reserve.
        let body: Vec<f64> = (0..n)
            .map(|i| 18.0 + 4.0 * (i as f64 + 0.5) / n as f64)
            .collect();
        let mut long = body.clone();
        for e in long.iter_mut().rev().take(n * 3 / 100) {
            *e += 12.0;
        }
        let r = |es: &[f64]| es.iter().map(|&e| p.risk(e)).collect::<Vec<_>>();
        let a = summarise_risk(&r(&body), level).unwrap();
        let b = summarise_risk(&r(&long), level).unwrap();
        assert!(b.cvar > a.cvar * 1.3, "cvar {} vs {}", b.cvar, a.cvar);
        assert!(
            (b.mean - a.mean).abs() < 0.05 * a.mean,
            "mean {} vs {}",
            b.mean,
            a.mean
        );
        assert!(
            (b.var - a.var).abs() < 0.01 * a.var,
            "var {} vs {}",
            b.var,
            a.var
        );
    }

    /// Coverage of the 95 % intervals on a distribution with known tail values: unit
    /// exponential energies, nu = 0.95, so VaR = ln 20 and CVaR = ln 20 + 1. Over 1000 seeded
    /// repetitions of 2000 runs each, both intervals must contain the true value in 93 to 97 %
    /// of them.
    #[test]
    fn intervals_cover_the_true_tail_95_percent_of_the_time() {
        use rand::{RngExt, SeedableRng};
        let level = RiskLevel::new(0.95).unwrap();
        let (true_var, true_cvar) = (20f64.ln(), 20f64.ln() + 1.0);
        let (mut var_hits, mut cvar_hits) = (0, 0);
        let repetitions = 1000;
        for seed in 0..repetitions {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let xs: Vec<f64> = (0..2000)
                .map(|_| -(1.0 - rng.random::<f64>()).ln())
                .collect();
            let ci = tail_interval(&xs, level).unwrap();
            var_hits += usize::from(ci.var_low <= true_var && true_var <= ci.var_high);
            cvar_hits += usize::from(ci.cvar_low <= true_cvar && true_cvar <= ci.cvar_high);
        }
        let share = |hits: usize| hits as f64 / repetitions as f64;
        eprintln!(
            "coverage of 95 % intervals: VaR {:.3}, CVaR {:.3}",
            share(var_hits),
            share(cvar_hits)
        );
        assert_covers_95(share(var_hits), share(cvar_hits));
    }

    /// Shares of repetitions whose VaR and CVaR intervals held the truth: 93 to 97 % each.
    pub(in crate::risk) fn assert_covers_95(var_share: f64, cvar_share: f64) {
        assert!((0.93..=0.97).contains(&var_share), "VaR {var_share}");
        assert!((0.93..=0.97).contains(&cvar_share), "CVaR {cvar_share}");
    }

    #[test]
    fn intervals_bracket_the_estimates_and_shrink_with_runs() {
        let level = RiskLevel::new(0.9).unwrap();
        let xs = |n: usize| -> Vec<f64> { (0..n).map(|i| (i as f64 + 0.5) / n as f64).collect() };
        let (small, large) = (
            tail_interval(&xs(200), level).unwrap(),
            tail_interval(&xs(20_000), level).unwrap(),
        );
        let t = tail_of(&xs(200), level).unwrap();
        assert!(small.var_low <= t.var && t.var <= small.var_high);
        assert!(small.cvar_low < t.cvar && t.cvar < small.cvar_high);
        assert!(
            large.cvar_se < small.cvar_se / 5.0,
            "{large:?} vs {small:?}"
        );
        let one = tail_interval(&[2.0], level).unwrap();
        assert_eq!((one.var_low, one.var_high, one.cvar_se), (2.0, 2.0, 0.0));
    }

    proptest! {
        #[test]
        fn cvar_matches_sort_based_reference(
            xs in prop::collection::vec(-1e3f64..1e3, 1..300),
            nu in 0.01f64..0.99,
        ) {
            let t = tail_of(&xs, RiskLevel::new(nu).unwrap()).unwrap();
            let r = reference_cvar(&xs, nu);
            prop_assert!((t.cvar - r).abs() <= 1e-9 * (1.0 + r.abs()), "{} vs {}", t.cvar, r);
            prop_assert!(t.cvar >= t.var - 1e-12);
        }
    }
}
