//! The validation protocol: every flight of the data set replayed with each profile, wind
//! setting and energy model, summarised per set of the split. Nothing is fitted here; the sensor
//! matrix comes from the committed calibration (itself fitted on training and validation
//! flights only).

use super::run::{
    FlightSet, ReplayCase, ReplayConstants, ReplayError, ReplayResult, Setting, load_case,
    recorded_features_energy_kj, replay,
};
use super::wind::{SensorMatrix, WindEstimate, estimate_wind};
use crate::energy::EnergyModel;
use crate::train::data::{DataError, load_sheet};
use crate::train::split::Split;
use crate::vehicle::calibration;
use rayon::prelude::*;
use std::path::Path;

/// The triangle that 177 of the 187 flights fly.
pub const TRIANGLE_ROUTE: &str = "5";

/// The flights to replay: those with a CSV, a set in the split and a commanded speed.
pub fn load_cases(data_dir: &Path, split: &Split) -> Result<Vec<ReplayCase>, DataError> {
    let ids = crate::train::data::flight_ids(data_dir)?;
    let sheet = load_sheet(data_dir)?;
    let mut cases: Vec<ReplayCase> = ids
        .par_iter()
        .filter_map(|&id| {
            let entry = sheet.iter().find(|e| e.flight == id)?.clone();
            let set = FlightSet::of(split, id)?;
            Some(load_case(data_dir, entry, set))
        })
        .collect::<Result<_, _>>()?;
    cases.sort_by_key(|c| c.sheet.flight);
    Ok(cases)
}

/// Most distance between the start of the first leg and the end of the last of a recovered
/// triangle (route 5 is closed; the take-off spot moved by about 5 m between days), m.
pub const MAX_TRIANGLE_CLOSURE_M: f64 = 25.0;

/// Whether a case's recovered route can be trusted: no reconstruction problem and, on the
/// triangle, three legs that close.
pub fn reliable(case: &ReplayCase) -> bool {
    let r = &case.route;
    r.problems.is_empty()
        && (case.sheet.route != TRIANGLE_ROUTE
            || (r.legs.len() == 3 && r.closure_m() <= MAX_TRIANGLE_CLOSURE_M))
}

/// The sensor matrix of the committed calibration.
pub fn calibrated_sensor() -> SensorMatrix {
    sensor_of(&calibration::m100().anemometer)
}

/// The sensor matrix of a fitted anemometer.
pub fn sensor_of(a: &calibration::AnemometerModel) -> SensorMatrix {
    SensorMatrix::from_gain_bias(a.gain, a.angle_bias_deg)
}

/// Replays every case in every setting with `model` and the constants `k`; flights whose
/// route is not replayable are returned as errors beside the results.
pub fn replay_all(
    cases: &[&ReplayCase],
    winds: &[Option<WindEstimate>],
    settings: &[Setting],
    model: &dyn EnergyModel,
    k: &ReplayConstants,
    seed: u64,
) -> (Vec<ReplayResult>, Vec<ReplayError>) {
    let jobs: Vec<(usize, Setting)> = (0..cases.len())
        .flat_map(|i| settings.iter().map(move |s| (i, *s)))
        .collect();
    let out: Vec<Result<ReplayResult, ReplayError>> = jobs
        .par_iter()
        .map(|&(i, s)| {
            replay(
                cases[i],
                s,
                winds[i].as_ref(),
                model,
                k,
                seed.wrapping_add(cases[i].sheet.flight as u64),
            )
        })
        .collect();
    let (mut ok, mut err) = (Vec::new(), Vec::new());
    for r in out {
        match r {
            Ok(r) => ok.push(r),
            Err(e) => err.push(e),
        }
    }
    (ok, err)
}

/// Bias and mean absolute error of relative errors, %.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ErrorStats {
    pub flights: usize,
    pub bias_percent: f64,
    pub mape_percent: f64,
}

impl ErrorStats {
    pub fn of(errors: impl Iterator<Item = f64>) -> Self {
        let e: Vec<f64> = errors.collect();
        let n = e.len().max(1) as f64;
        Self {
            flights: e.len(),
            bias_percent: 100.0 * e.iter().sum::<f64>() / n,
            mape_percent: 100.0 * e.iter().map(|x| x.abs()).sum::<f64>() / n,
        }
    }
}

/// Energy and time errors and interval coverage of a group of results.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GroupSummary {
    pub energy: ErrorStats,
    pub time: ErrorStats,
    /// Share of flights whose measured energy is inside the predicted p05-p95, %.
    pub coverage_percent: f64,
}

pub fn summarise<'a>(results: impl Iterator<Item = &'a ReplayResult> + Clone) -> GroupSummary {
    let n = results.clone().count().max(1) as f64;
    GroupSummary {
        energy: ErrorStats::of(results.clone().map(|r| r.energy_error())),
        time: ErrorStats::of(results.clone().map(|r| r.time_error())),
        coverage_percent: 100.0 * results.filter(|r| r.inside_p05_p95()).count() as f64 / n,
    }
}

/// The model's energy error on recorded features, per case (`None` where inference failed).
pub fn recorded_errors(cases: &[&ReplayCase], model: &dyn EnergyModel) -> Vec<Option<f64>> {
    cases
        .par_iter()
        .map(|c| {
            recorded_features_energy_kj(c, model)
                .ok()
                .map(|e| e / c.measured_energy_kj - 1.0)
        })
        .collect()
}

/// Wind estimates of every case read through the anemometer `sensor` (the fitted one).
pub fn winds(
    cases: &[ReplayCase],
    sensor: &calibration::AnemometerModel,
) -> Vec<Option<WindEstimate>> {
    let sensor = sensor_of(sensor);
    cases
        .iter()
        .map(|c| estimate_wind(&c.route, &sensor))
        .collect()
}
