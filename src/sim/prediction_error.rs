//! The error of a prediction against real flights that the simulation does not draw: the energy
//! model's own, the battery's and the day's (temperature, take-off spot). Replayed on the real
//! flights, the simulated spread of wind and turbulence alone holds only about a third of the
//! measured energies inside its p05-p95; each run's energy is therefore scaled by a lognormal
//! factor of mean 1 whose log standard deviation `flightrisk validate --calibrate-spread` fits
//! per energy model on the training and validation flights (`models/prediction-error.json`,
//! compiled in: rebuild after refitting).

use crate::math::{normal_cdf, normal_quantile, normal_sf};
use crate::vehicle::FlightProfile;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The committed fit (see the module doc).
pub const PREDICTION_ERROR_FILE: &str = "models/prediction-error.json";

const PREDICTION_ERROR_JSON: &str = include_str!("../../models/prediction-error.json");

/// Per-run energy factor `exp(log_sigma z - log_sigma^2 / 2)`, z standard normal (mean 1).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PredictionError {
    /// Standard deviation of the log of the factor; 0 draws nothing and scales by 1.
    pub log_sigma: f64,
}

impl PredictionError {
    pub const NONE: Self = Self { log_sigma: 0.0 };

    /// The committed fit for `model` (its manifest name) flown with `profile`; [`Self::NONE`]
    /// where none was fitted (the airspeed_hold profile, models added later).
    pub fn fitted(profile: FlightProfile, model: &str) -> Self {
        Self::of_fit(committed(), profile, model)
    }

    /// `model`'s spread in `fit` flown with `profile` ([`Self::NONE`] where `fit` has none).
    pub fn of_fit(f: &PredictionErrorFit, profile: FlightProfile, model: &str) -> Self {
        if f.profile != profile {
            return Self::NONE;
        }
        f.models.get(model).map_or(Self::NONE, |m| Self {
            log_sigma: m.log_sigma,
        })
    }

    /// The factor of one run. Draws from `rng` only when there is a spread, so a scenario
    /// without one keeps its random stream.
    pub fn factor<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        if self.log_sigma == 0.0 {
            return 1.0;
        }
        let z: f64 = StandardNormal.sample(rng);
        (self.log_sigma * z - 0.5 * self.log_sigma * self.log_sigma).exp()
    }
}

/// Strata the factor's distribution is cut into when a run's risk is integrated over it
/// (conditional Monte Carlo: the factor is independent of the flight and its law is known, so
/// each run's risk is averaged over the strata instead of read at one draw).
pub const FACTOR_STRATA: usize = 32;

/// The factor's distribution as [`FACTOR_STRATA`] strata, finer towards the top, where the
/// CVaR's tail lies: stratum `j` holds the probabilities between `1 - (1 - j/M)^3` and
/// `1 - (1 - (j+1)/M)^3` (the top one 1/32768 of the mass, those around the 95 % quantile about
/// 1/80 each), and is represented by the factor's mean within it, so the strata keep the
/// factor's mean, 1, exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct FactorStrata {
    /// Each stratum's probability; they add up to 1.
    pub weights: Vec<f64>,
    /// The factor's conditional mean in each stratum, ascending.
    pub factors: Vec<f64>,
}

impl FactorStrata {
    /// One stratum of weight 1 at factor 1: no spread.
    pub fn none() -> Self {
        Self {
            weights: vec![1.0],
            factors: vec![1.0],
        }
    }

    pub fn len(&self) -> usize {
        self.weights.len()
    }

    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }
}

impl PredictionError {
    /// The factor's strata ([`FactorStrata`]); one stratum at 1 without a spread. With
    /// `z = ln(factor) / log_sigma + log_sigma / 2` standard normal, `E[factor; a < z < b] =
    /// P(a - log_sigma < Z < b - log_sigma)`.
    pub fn strata(&self) -> FactorStrata {
        if self.log_sigma == 0.0 {
            return FactorStrata::none();
        }
        let (above, z) = strata_bounds();
        let mass = |a: f64, b: f64| {
            if b <= 0.0 {
                normal_cdf(b) - normal_cdf(a)
            } else {
                normal_sf(a) - normal_sf(b)
            }
        };
        let weights: Vec<f64> = above.windows(2).map(|w| w[0] - w[1]).collect();
        let factors = z
            .windows(2)
            .zip(&weights)
            .map(|(b, w)| mass(b[0] - self.log_sigma, b[1] - self.log_sigma) / w)
            .collect();
        FactorStrata { weights, factors }
    }
}

/// The strata's bounds, whatever the spread: the upper-tail probability at each (1 at the
/// bottom, 0 at the top) and its standard normal quantile. Computed once: each quantile is a
/// bisection, and every route's risk asks for the strata.
fn strata_bounds() -> &'static (Vec<f64>, Vec<f64>) {
    static BOUNDS: OnceLock<(Vec<f64>, Vec<f64>)> = OnceLock::new();
    BOUNDS.get_or_init(|| {
        let m = FACTOR_STRATA as f64;
        let above: Vec<f64> = (0..=FACTOR_STRATA)
            .map(|j| (1.0 - j as f64 / m).powi(3))
            .collect();
        let z = above.iter().map(|&q| -normal_quantile(q)).collect();
        (above, z)
    })
}

/// `models/prediction-error.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionErrorFit {
    /// The command that wrote the file.
    pub generated_by: String,
    /// The flight profile the residuals were measured with.
    pub profile: FlightProfile,
    /// Flights the spread was fitted on (training and validation sets only).
    pub fitted_on_flights: Vec<u32>,
    /// By energy model name.
    pub models: BTreeMap<String, ModelSpread>,
}

impl PredictionErrorFit {
    /// No model's spread yet (replays with it draw no factor): what a spread is fitted from.
    pub fn empty(profile: FlightProfile) -> Self {
        Self {
            generated_by: String::new(),
            profile,
            fitted_on_flights: Vec::new(),
            models: BTreeMap::new(),
        }
    }
}

/// How one model's replays scatter around the real flights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpread {
    /// What the factor adds: `sqrt(max(0, residual_rms^2 - wind_spread_rms^2))`.
    pub log_sigma: f64,
    /// RMS of `ln(measured / predicted)` with the flight's estimated wind (bias included).
    pub residual_rms: f64,
    /// RMS over flights of the log standard deviation the simulation already draws from the
    /// flight's wind uncertainty and turbulence (from its p05-p95).
    pub wind_spread_rms: f64,
    pub flights: usize,
}

impl ModelSpread {
    /// The spread that, added to what the simulation draws, gives the residuals' RMS.
    pub fn from_residuals(log_residuals: &[f64], simulated_log_sigmas: &[f64]) -> Self {
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
        let residual_rms = rms(log_residuals);
        let wind_spread_rms = rms(simulated_log_sigmas);
        Self {
            log_sigma: (residual_rms.powi(2) - wind_spread_rms.powi(2))
                .max(0.0)
                .sqrt(),
            residual_rms,
            wind_spread_rms,
            flights: log_residuals.len(),
        }
    }
}

/// The committed fit (parsed once).
pub fn committed() -> &'static PredictionErrorFit {
    static FIT: OnceLock<PredictionErrorFit> = OnceLock::new();
    FIT.get_or_init(|| {
        serde_json::from_str(PREDICTION_ERROR_JSON).expect("models/prediction-error.json is valid")
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::run_rng;
    use approx::assert_abs_diff_eq;
    use rand::RngExt;

    #[test]
    fn the_factor_has_mean_one_and_the_fitted_log_spread() {
        let e = PredictionError { log_sigma: 0.05 };
        let mut rng = run_rng(7, 0);
        let logs: Vec<f64> = (0..100_000).map(|_| e.factor(&mut rng).ln()).collect();
        let mean = logs.iter().map(|l| l.exp()).sum::<f64>() / logs.len() as f64;
        let mu = logs.iter().sum::<f64>() / logs.len() as f64;
        let sd = (logs.iter().map(|l| (l - mu).powi(2)).sum::<f64>() / logs.len() as f64).sqrt();
        assert_abs_diff_eq!(mean, 1.0, epsilon = 1e-3);
        assert_abs_diff_eq!(sd, 0.05, epsilon = 1e-3);
    }

    /// The strata keep the factor's mean (1) and its log spread, ascend, and put the mass
    /// above a quantile where the lognormal does.
    #[test]
    fn the_strata_are_the_factors_distribution() {
        let e = PredictionError { log_sigma: 0.05 };
        let s = e.strata();
        assert_eq!(s.len(), FACTOR_STRATA);
        assert_abs_diff_eq!(s.weights.iter().sum::<f64>(), 1.0, epsilon = 1e-15);
        let mean: f64 = s.weights.iter().zip(&s.factors).map(|(w, k)| w * k).sum();
        assert_abs_diff_eq!(mean, 1.0, epsilon = 1e-14);
        assert!(s.factors.windows(2).all(|k| k[0] < k[1]));
        assert!(s.weights.windows(2).all(|w| w[0] > w[1]));
        // The variance is short only of the spread inside the strata: 1.5 % of it.
        let second: f64 = s
            .weights
            .iter()
            .zip(&s.factors)
            .map(|(w, k)| w * k * k)
            .sum();
        let exact = (0.05f64 * 0.05).exp();
        assert!((second - 1.0) / (exact - 1.0) > 0.98, "{second} vs {exact}");
        // The top stratum is the top 1/32768 of the mass, its mean above that quantile.
        let top = s.factors[FACTOR_STRATA - 1];
        let q = (0.05 * -normal_quantile(1.0 / 32768.0) - 0.5 * 0.05 * 0.05).exp();
        assert_abs_diff_eq!(s.weights[FACTOR_STRATA - 1], 1.0 / 32768.0, epsilon = 1e-18);
        assert!(top > q && top < q * 1.02, "{top} vs {q}");
        assert_eq!(PredictionError::NONE.strata(), FactorStrata::none());
    }

    #[test]
    fn no_spread_draws_nothing() {
        let mut a = run_rng(3, 1);
        let mut b = run_rng(3, 1);
        assert_eq!(PredictionError::NONE.factor(&mut a), 1.0);
        assert_eq!(a.random::<u64>(), b.random::<u64>());
    }

    #[test]
    fn the_spread_is_what_the_residuals_hold_beyond_the_simulation() {
        let s = ModelSpread::from_residuals(&[0.05, -0.05], &[0.03, 0.03]);
        assert_abs_diff_eq!(s.log_sigma, 0.04, epsilon = 1e-12);
        assert_eq!(ModelSpread::from_residuals(&[0.01], &[0.02]).log_sigma, 0.0);
    }

    #[test]
    fn the_committed_fit_parses_and_is_modest() {
        let f = committed();
        assert_eq!(f.profile, FlightProfile::DjiWaypoint);
        assert!(f.models.values().all(|m| (0.0..0.2).contains(&m.log_sigma)));
        assert_eq!(
            PredictionError::fitted(FlightProfile::AirspeedHold, "s-tcn"),
            PredictionError::NONE
        );
    }
}
