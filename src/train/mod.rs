//! Training data and model fitting: loading the Matrice 100 flights, the fixed split, and the
//! Liu baseline fit, and (feature `train`) the TCN training pipeline.

pub mod data;
pub mod dataflash;
pub mod log_checks;
#[cfg(feature = "train")]
pub mod lstm;
pub mod metrics;
#[cfg(feature = "train")]
pub mod payload_holdout;
#[cfg(feature = "train")]
pub mod pipeline;
pub mod plots;
pub mod raw;
pub mod resample;
pub mod split;
#[cfg(feature = "train")]
pub mod tcn;
pub mod ulog;
#[cfg(feature = "train")]
pub mod vehicle_fit;
pub mod vehicle_manifest;

use crate::energy::{LiuModel, LiuParams, LiuSample, ModelInfo, fit_liu};
use data::{DataError, Flight};
use split::Split;
use std::collections::BTreeMap;
use std::path::Path;

/// Rows below this power are logger drop-outs (144 in the data set, down to -1.6 W) and are left
/// out of fits.
pub const MIN_VALID_POWER_W: f64 = 100.0;

/// Fits the Liu model on the given flights.
pub fn fit_liu_on(flights: &[&Flight], mass_kg: f64) -> LiuParams {
    let samples: Vec<LiuSample> = flights
        .iter()
        .flat_map(|f| {
            f.rows
                .iter()
                .zip(&f.power_w)
                .filter(|(_, p)| **p >= MIN_VALID_POWER_W)
                .map(|(r, &p)| LiuSample {
                    row: *r,
                    payload_kg: f.payload_kg,
                    power_w: p,
                })
        })
        .collect();
    fit_liu(&samples, mass_kg)
}

/// The Liu model with its provenance and metrics, as written to `models/liu.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LiuManifest {
    #[serde(flatten)]
    pub model: LiuModel,
    /// Command that regenerates the file.
    pub generated_by: String,
    /// Split the parameters were fitted on.
    pub split_file: String,
    /// Mean over flights of the per-flight power MAPE, %, per set of the split.
    pub mape_percent: BTreeMap<String, f64>,
}

/// Fits the Liu model on the split's training flights (vehicle mass: the Matrice 100 default)
/// and evaluates it on every set. Provenance fields are left for the caller to fill.
pub fn fit_liu_manifest(flights_dir: &Path, split: &Split) -> Result<LiuManifest, DataError> {
    let load = |ids: &[u32]| {
        ids.iter()
            .map(|&i| data::load_flight(flights_dir, i))
            .collect::<Result<Vec<_>, _>>()
    };
    let sets = [
        ("train", load(&split.train)?),
        ("validation", load(&split.validation)?),
        ("test", load(&split.test)?),
        ("random", load(&split.random)?),
    ];
    let params = fit_liu_on(
        &sets[0].1.iter().collect::<Vec<_>>(),
        crate::vehicle::VehicleParams::default().mass_kg,
    );
    let mape_percent = sets
        .iter()
        .map(|(name, flights)| {
            let per_flight: Vec<f64> = flights
                .iter()
                .map(|f| {
                    let pred: Vec<f64> = f
                        .rows
                        .iter()
                        .map(|r| params.power_of_row(r, f.payload_kg))
                        .collect();
                    mape_percent(&pred, &f.power_w)
                })
                .collect();
            (
                name.to_string(),
                per_flight.iter().sum::<f64>() / per_flight.len() as f64,
            )
        })
        .collect();
    Ok(LiuManifest {
        model: LiuModel {
            info: ModelInfo {
                name: "liu2017".into(),
                version: "1".into(),
                sample_period_s: 0.1,
                flops_per_step: None,
                runtime: String::new(),
            },
            params,
        },
        generated_by: String::new(),
        split_file: String::new(),
        mape_percent,
    })
}

pub use metrics::mape_percent;
