//! A go / no-go verdict on a route from its runs: the CVaR against a risk limit with the
//! CVaR's own uncertainty, the chance of landing below a reserve, and the battery left.

use super::stats::quantile_sorted;

/// The verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The whole 95 % interval of the CVaR is at or below the limit.
    Go,
    /// The whole interval is above the limit.
    NoGo,
    /// The interval straddles the limit: more runs would decide.
    Uncertain,
}

/// What the dispatcher asks: the CVaR may not exceed `risk_limit`; landing with less than
/// `reserve_kj` of the usable `battery_kj` left counts as landing below the reserve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecisionRule {
    pub risk_limit: f64,
    pub reserve_kj: f64,
    pub battery_kj: f64,
}

/// The verdict with its reasons and the landing statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub verdict: Verdict,
    pub reason: String,
    /// Share of runs that land with less than the reserve left (failed runs included).
    pub p_below_reserve: f64,
    /// Wilson 95 % interval of that share.
    pub p_below_reserve_ci95: (f64, f64),
    /// Share of the usable energy left at landing, mean and 5th percentile over the runs (a
    /// failed run counts as 0).
    pub landing_share_mean: f64,
    pub landing_share_p05: f64,
}

/// The 97.5 % standard normal quantile.
const Z_95: f64 = 1.959_963_984_540_054;

/// Wilson score interval (95 %) of `k` successes in `n` trials.
pub fn wilson_95(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = Z_95 * Z_95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z_95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    // At 0 or n the bound is 0 or 1 exactly, not a rounding residue of it.
    let low = if k == 0.0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let high = if k == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    (low, high)
}

/// Decides from each run's energy (`None`: the run failed) and the CVaR with its interval.
pub fn decide(
    rule: &DecisionRule,
    energies_kj: &[Option<f64>],
    cvar: f64,
    cvar_ci95: (f64, f64),
) -> Decision {
    let n = energies_kj.len();
    let mut left: Vec<f64> = energies_kj
        .iter()
        .map(|e| e.map_or(0.0, |e| ((rule.battery_kj - e) / rule.battery_kj).max(0.0)))
        .collect();
    left.sort_by(f64::total_cmp);
    let below = energies_kj
        .iter()
        .filter(|e| e.is_none_or(|e| rule.battery_kj - e < rule.reserve_kj))
        .count();
    let (lo, hi) = cvar_ci95;
    let limit = rule.risk_limit;
    let interval = format!("CVaR {cvar:.4} (95 % interval {lo:.4} to {hi:.4})");
    let (verdict, reason) = if hi <= limit {
        (
            Verdict::Go,
            format!("{interval} is below the risk limit {limit}"),
        )
    } else if lo > limit {
        (
            Verdict::NoGo,
            format!("{interval} is above the risk limit {limit}"),
        )
    } else {
        (
            Verdict::Uncertain,
            format!("{interval} straddles the risk limit {limit}; more runs would decide"),
        )
    };
    Decision {
        verdict,
        reason,
        p_below_reserve: below as f64 / n.max(1) as f64,
        p_below_reserve_ci95: wilson_95(below, n),
        landing_share_mean: left.iter().sum::<f64>() / n.max(1) as f64,
        landing_share_p05: if left.is_empty() {
            0.0
        } else {
            quantile_sorted(&left, 0.05)
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Wilson's interval for 10 of 100 (0.0552 to 0.1744, the textbook example) and the edge
    /// cases.
    #[test]
    fn wilson_interval() {
        let (lo, hi) = wilson_95(10, 100);
        assert!(
            (lo - 0.055_229).abs() < 1e-5 && (hi - 0.174_366).abs() < 1e-5,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_95(0, 50);
        assert_eq!(lo, 0.0);
        assert_eq!(wilson_95(50, 50).1, 1.0);
        assert!((hi - 0.071_349).abs() < 1e-5, "{hi}");
        assert_eq!(wilson_95(0, 0), (0.0, 1.0));
    }

    #[test]
    fn verdicts_follow_the_interval_and_landing_counts_failures() {
        let rule = DecisionRule {
            risk_limit: 0.5,
            reserve_kj: 20.0,
            battery_kj: 100.0,
        };
        // Energies 70..=89 kJ leave 30 to 11 kJ; 81..=89 leave less than the 20 kJ reserve (9
        // runs), and one run failed: 10 of 21 below.
        let mut e: Vec<Option<f64>> = (70..90).map(|x| Some(f64::from(x))).collect();
        e.push(None);
        let d = decide(&rule, &e, 0.3, (0.25, 0.35));
        assert_eq!(d.verdict, Verdict::Go);
        assert!((d.p_below_reserve - 10.0 / 21.0).abs() < 1e-12);
        let mean_left = ((11..=30).map(f64::from).sum::<f64>() / 100.0) / 21.0;
        assert!((d.landing_share_mean - mean_left).abs() < 1e-12);
        assert_eq!(
            d.landing_share_p05, 0.11,
            "the 5th percentile of 21 values is the second"
        );
        assert_eq!(decide(&rule, &e, 0.7, (0.6, 0.8)).verdict, Verdict::NoGo);
        let u = decide(&rule, &e, 0.5, (0.45, 0.55));
        assert_eq!(u.verdict, Verdict::Uncertain);
        assert!(u.reason.contains("straddles"), "{}", u.reason);
    }
}
