//! One recorded flight flown again by the engine, and the comparison with what was measured.

use super::reconstruct::{ReconstructedRoute, reconstruct};
use super::wind::WindEstimate;
use crate::energy::{EnergyModel, FeatureSequence};
use crate::math::Vec3;
use crate::risk::EnergySummary;
use crate::sim::{
    MonteCarloError, PredictionError, Route, RouteError, RunCount, Scenario, SimParams,
    TurbulenceSpec, WindSpec, run_monte_carlo,
};
use crate::train::data::{DataError, FlightLog, SheetEntry, load_log};
use crate::train::resample::resample;
use crate::vehicle::FlightProfile;
use crate::wind::InletDistribution;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// Which set of `models/split.json` a flight is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightSet {
    Train,
    Validation,
    Test,
    Random,
}

impl FlightSet {
    pub fn of(split: &crate::train::split::Split, id: u32) -> Option<Self> {
        [
            (&split.train, FlightSet::Train),
            (&split.validation, FlightSet::Validation),
            (&split.test, FlightSet::Test),
            (&split.random, FlightSet::Random),
        ]
        .into_iter()
        .find_map(|(ids, set)| ids.contains(&id).then_some(set))
    }

    /// Whether constants may be fitted on the set.
    pub fn for_fitting(self) -> bool {
        matches!(self, FlightSet::Train | FlightSet::Validation)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            FlightSet::Train => "train",
            FlightSet::Validation => "validation",
            FlightSet::Test => "test",
            FlightSet::Random => "random",
        }
    }
}

/// A recorded flight ready to replay.
#[derive(Debug, Clone)]
pub struct ReplayCase {
    pub set: FlightSet,
    pub sheet: SheetEntry,
    pub log: FlightLog,
    pub route: ReconstructedRoute,
    /// Energy over the processed rows (trapezoid on their own time steps), kJ.
    pub measured_energy_kj: f64,
    /// Time from the first to the last processed row, s.
    pub measured_time_s: f64,
}

/// Loads flight `id` and recovers its route.
pub fn load_case(dir: &Path, sheet: SheetEntry, set: FlightSet) -> Result<ReplayCase, DataError> {
    let log = load_log(dir, sheet.flight)?;
    let route = reconstruct(&log, sheet.speed_mps);
    let f = &log.flight;
    let measured_energy_kj = f
        .time_s
        .windows(2)
        .zip(f.power_w.windows(2))
        .map(|(t, p)| 0.5 * (p[0] + p[1]) * (t[1] - t[0]))
        .sum::<f64>()
        / 1000.0;
    let measured_time_s = f.time_s[f.time_s.len() - 1] - f.time_s[0];
    Ok(ReplayCase {
        set,
        sheet,
        log,
        route,
        measured_energy_kj,
        measured_time_s,
    })
}

/// How the wind of a replay is set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WindMode {
    /// No wind, no turbulence.
    Calm,
    /// The flight's estimate as a fixed uniform wind, no turbulence.
    Estimated,
    /// The estimate with its uncertainty as the run-to-run distribution, Dryden turbulence on.
    Distribution,
}

impl WindMode {
    pub fn as_str(self) -> &'static str {
        match self {
            WindMode::Calm => "calm",
            WindMode::Estimated => "estimated",
            WindMode::Distribution => "distribution",
        }
    }
}

/// The fitted constants a replay flies with: the flight profile (drag, waypoint behaviour,
/// anemometer) and the prediction error. The committed ones for `flightrisk validate`; a
/// vehicle fitted from its own flights (`flightrisk vehicle fit`) replays with its own before
/// anything is rebuilt.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayConstants {
    pub profile: crate::vehicle::calibration::M100Calibration,
    pub spread: crate::sim::PredictionErrorFit,
}

impl ReplayConstants {
    /// What models/flight-profile.json and models/prediction-error.json hold (compiled in).
    pub fn committed() -> Self {
        Self {
            profile: crate::vehicle::calibration::m100().clone(),
            spread: crate::sim::committed_prediction_error().clone(),
        }
    }
}

/// The scenario of a replay in setting `s` for `model` with the constants `k`: the recovered route at the commanded
/// speed, the flight's payload and density, the wind by `s.wind` (calm when the flight has no
/// estimate), the profile's anemometer (or the true flow), the model's fitted prediction error
/// when the setting asks for it.
pub fn scenario(
    case: &ReplayCase,
    s: &Setting,
    wind: Option<&WindEstimate>,
    model: &crate::energy::ModelInfo,
    k: &ReplayConstants,
) -> Result<Scenario, ReplayError> {
    let route_error = |source| ReplayError::Route {
        flight: case.sheet.flight,
        source,
    };
    let points: Vec<Vec3> = case
        .route
        .waypoints_m
        .iter()
        .map(|p| Vec3::new(p[0], p[1], p[2].max(0.0)))
        .collect();
    let hover = vec![0.0; points.len()];
    let route = Route::new(points, hover, case.sheet.speed_mps).map_err(route_error)?;
    let fixed = |w: &WindEstimate| InletDistribution::fixed(w.direction_from_deg, w.speed_mps);
    let (inlet, turbulence) = match (s.wind, wind) {
        (WindMode::Calm, _) | (_, None) => {
            (InletDistribution::fixed(0.0, 0.0), TurbulenceSpec::Off)
        }
        (WindMode::Estimated, Some(w)) => (fixed(w), TurbulenceSpec::Off),
        (WindMode::Distribution, Some(w)) => {
            let dir_std_deg = (w.std_error_mps / w.speed_mps.max(0.1))
                .atan()
                .to_degrees()
                .min(180.0);
            (
                InletDistribution::new(
                    w.direction_from_deg,
                    dir_std_deg,
                    w.speed_mps,
                    w.std_error_mps,
                ),
                TurbulenceSpec::Dryden { w20_mps: None },
            )
        }
    };
    Ok(Scenario {
        route,
        vehicle: k.profile.airframe(),
        controller: s.profile.controller_with(&k.profile.waypoint),
        anemometer: if s.ideal_anemometer {
            crate::vehicle::AnemometerModel::IDEAL
        } else {
            s.profile.anemometer_with(k.profile.anemometer)
        },
        payload_kg: case.log.flight.payload_kg,
        mass_scaling: crate::energy::MassScaling::m100(),
        density_kgpm3: case.log.flight.density_kgpm3,
        wind: WindSpec {
            site: None,
            inlet: inlet.expect("a wind estimate is finite and non-negative"),
            turbulence,
        },
        prediction_error: if s.prediction_error {
            PredictionError::of_fit(&k.spread, s.profile, &model.name)
        } else {
            PredictionError::NONE
        },
        sim: SimParams {
            sample_period_s: model.sample_period_s,
            ..SimParams::default()
        },
    })
}

/// Predicted against measured, one flight, one setting.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayResult {
    pub flight: u32,
    pub set: FlightSet,
    pub profile: FlightProfile,
    pub wind: WindMode,
    /// Whether the runs carried the fitted prediction error.
    pub prediction_error: bool,
    pub model: String,
    pub measured_energy_kj: f64,
    pub measured_time_s: f64,
    /// Mean over completed runs, kJ.
    pub energy_kj: f64,
    pub energy_p05_kj: f64,
    pub energy_p95_kj: f64,
    /// Mean flight time of completed runs, s.
    pub time_s: f64,
    pub completed_runs: usize,
    pub runs: usize,
}

impl ReplayResult {
    pub fn energy_error(&self) -> f64 {
        self.energy_kj / self.measured_energy_kj - 1.0
    }

    pub fn time_error(&self) -> f64 {
        self.time_s / self.measured_time_s - 1.0
    }

    pub fn inside_p05_p95(&self) -> bool {
        (self.energy_p05_kj..=self.energy_p95_kj).contains(&self.measured_energy_kj)
    }
}

/// Why a replay produced no result.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("flight {flight}: route not replayable: {source}")]
    Route { flight: u32, source: RouteError },
    #[error("flight {flight}: {source}")]
    Engine {
        flight: u32,
        source: MonteCarloError,
    },
    #[error("flight {flight}: no run completed")]
    NoCompletedRun { flight: u32 },
}

/// One replay setting.
#[derive(Debug, Clone, Copy)]
pub struct Setting {
    pub profile: FlightProfile,
    pub wind: WindMode,
    pub runs: RunCount,
    /// Whether each run's energy carries the fitted [`PredictionError`] (the full predictive
    /// distribution, as the service answers) or not (the simulation alone).
    pub prediction_error: bool,
    /// Whether the energy model reads the true air-relative velocity instead of the profile's
    /// simulated anemometer (models trained with `model train --true-airspeed`).
    pub ideal_anemometer: bool,
}

/// Flies `case` `s.runs` times (seeded) with the constants `k` and compares with the
/// measurement.
pub fn replay(
    case: &ReplayCase,
    s: Setting,
    wind: Option<&WindEstimate>,
    model: &dyn EnergyModel,
    k: &ReplayConstants,
    seed: u64,
) -> Result<ReplayResult, ReplayError> {
    let flight = case.sheet.flight;
    let info = model.info();
    let scn = scenario(case, &s, wind, info, k)?;
    let mc = run_monte_carlo(&scn, s.runs, seed, model, &|_| {}, &AtomicBool::new(false))
        .map_err(|source| ReplayError::Engine { flight, source })?;
    let energies = mc.completed_energies_kj();
    let summary =
        EnergySummary::new(&energies, 1).map_err(|_| ReplayError::NoCompletedRun { flight })?;
    let times = mc.completed_flight_times_s();
    Ok(ReplayResult {
        flight,
        set: case.set,
        profile: s.profile,
        wind: s.wind,
        prediction_error: s.prediction_error,
        model: info.name.clone(),
        measured_energy_kj: case.measured_energy_kj,
        measured_time_s: case.measured_time_s,
        energy_kj: summary.mean,
        energy_p05_kj: summary.quantiles.p05,
        energy_p95_kj: summary.quantiles.p95,
        time_s: times.iter().sum::<f64>() / times.len() as f64,
        completed_runs: energies.len(),
        runs: mc.runs.len(),
    })
}

/// The energy model fed the flight's *recorded* features (resampled to its period), kJ: the
/// model's own error, without the simulator's.
pub fn recorded_features_energy_kj(
    case: &ReplayCase,
    model: &dyn EnergyModel,
) -> Result<f64, crate::energy::EnergyError> {
    let dt = model.info().sample_period_s;
    let f = resample(&case.log.flight, dt);
    let seq = FeatureSequence {
        rows: f.rows,
        density_kgpm3: f.density_kgpm3 as f32,
        payload_kg: f.payload_kg as f32,
    };
    let p = model.predict_power_w(std::slice::from_ref(&seq))?;
    Ok(crate::energy::energy_kj(&p[0], dt))
}

/// Power of one simulated run of `case` (run 0 of `seed`), as `(time since take-off s, W)`,
/// for plotting against the measurement (with the prediction error of `s`, if any, left out:
/// it scales energy, not power).
pub fn simulated_power(
    case: &ReplayCase,
    s: Setting,
    wind: Option<&WindEstimate>,
    model: &dyn EnergyModel,
    k: &ReplayConstants,
    seed: u64,
) -> Result<(Vec<f64>, Vec<f64>), ReplayError> {
    let flight = case.sheet.flight;
    let dt = model.info().sample_period_s;
    let scn = scenario(case, &s, wind, model.info(), k)?;
    let run = crate::sim::simulate_flight(&scn, &mut crate::sim::run_rng(seed, 0));
    if run.failure.is_some() {
        return Err(ReplayError::NoCompletedRun { flight });
    }
    let seq = crate::energy::features_from_samples(
        &run.samples,
        scn.density_kgpm3,
        scn.payload_kg,
        &scn.anemometer,
    );
    let power = model
        .predict_power_w(std::slice::from_ref(&seq))
        .map_err(|e| ReplayError::Engine {
            flight,
            source: MonteCarloError::Energy(e),
        })?
        .swap_remove(0);
    let time = (0..power.len()).map(|k| k as f64 * dt).collect();
    Ok((time, power.into_iter().map(f64::from).collect()))
}
