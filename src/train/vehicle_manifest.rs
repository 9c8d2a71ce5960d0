//! A vehicle's manifest from its flights and its fitted files: the Matrice 100's from `models/`
//! (what `flightrisk vehicle manifest` writes to `vehicles/m100/vehicle.json`), and a package's
//! that `flightrisk vehicle fit` writes.

use super::data::{self, DataError};
use super::split::Split;
use crate::vehicle::VehicleParams;
use crate::vehicle::registry::{
    BatterySpec, DEFAULT_VEHICLE, EnergyModelRef, EnvelopeSpec, FileRef, PowerMetrics, Provenance,
    VehicleManifest,
};
use std::collections::BTreeMap;
use std::path::Path;

/// The citation of the Matrice 100 flights.
pub const M100_DATA: &str = "Rodrigues et al. (2021), In-flight positional and energy use data set of a DJI Matrice 100 quadcopter for small package delivery, Scientific Data 8, 155; data doi:10.1184/R1/12683453 (CC BY 4.0)";

/// The Matrice 100's manifest from the flights in `m100_dir`, the split and the files of
/// `models_dir`.
pub fn m100(
    m100_dir: &Path,
    split: &Split,
    split_file: &str,
    models_dir: &Path,
) -> Result<VehicleManifest, DataError> {
    build(&ManifestSpec {
        name: DEFAULT_VEHICLE,
        title: "DJI Matrice 100",
        generated_by: format!(
            "flightrisk vehicle manifest --split {split_file} --out vehicles/m100/vehicle.json"
        ),
        flights_dir: m100_dir,
        data: M100_DATA,
        split,
        split_file,
        files_dir: models_dir,
        files_shown_as: Some("models"),
        energy_models: &[
            ("s-tcn", "s-tcn.json"),
            ("b-tcn", "b-tcn.json"),
            ("liu2017", "liu.json"),
        ],
        airframe: VehicleParams::default(),
    })
}

/// What a manifest is built from.
pub struct ManifestSpec<'a> {
    pub name: &'a str,
    pub title: &'a str,
    pub generated_by: String,
    /// The flights (the Matrice 100 layout: `flights/`, `flight-sheet.csv`).
    pub flights_dir: &'a Path,
    /// What they are: their source and licence ([`M100_DATA`] for the shipped ones).
    pub data: &'a str,
    pub split: &'a Split,
    pub split_file: &'a str,
    /// Where the fitted files are read from (`flight-profile.json`, `replay-routes.json`,
    /// `VALIDATION.md` and each energy model's manifest).
    pub files_dir: &'a Path,
    /// How the manifest names that folder: `models` for the built-in Matrice 100 (paths
    /// relative to the repository); none for a package (bare names, relative to its folder).
    pub files_shown_as: Option<&'a str>,
    /// (name, manifest file), the default model first.
    pub energy_models: &'a [(&'a str, &'a str)],
    pub airframe: VehicleParams,
}

/// A manifest: the envelope from the training and validation flights, the figures from the
/// fitted files.
pub fn build(spec: &ManifestSpec) -> Result<VehicleManifest, DataError> {
    let (m100_dir, split, models_dir) = (spec.flights_dir, spec.split, spec.files_dir);
    let shown = |file: &str| match spec.files_shown_as {
        Some(dir) => format!("{dir}/{file}"),
        None => file.to_string(),
    };
    let fitted: Vec<u32> = [&split.train[..], &split.validation].concat();
    let sheet: BTreeMap<u32, data::SheetEntry> = data::load_sheet(m100_dir)?
        .into_iter()
        .map(|e| (e.flight, e))
        .collect();
    let mut ranges = Ranges::default();
    for id in &fitted {
        let f = data::load_flight(m100_dir, *id)?;
        ranges.payload.add(f.payload_kg);
        ranges.density.add(f.density_kgpm3);
        if let (Some(a), Some(b)) = (f.time_s.first(), f.time_s.last()) {
            ranges.duration.add(b - a);
        }
        if let Some(e) = sheet.get(id) {
            ranges.speed.add(e.speed_mps);
            ranges.altitude.add(e.altitude_m);
        }
    }
    let read_json = |file: &str| -> Result<serde_json::Value, DataError> {
        let path = models_dir.join(file);
        let err = |reason: String| DataError::Read {
            path: path.clone(),
            reason,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| err(e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| err(e.to_string()))
    };
    let replays = read_json("replay-routes.json")?;
    for f in replays["flights"].as_array().into_iter().flatten() {
        let id = f["flight"].as_u64().unwrap_or(u64::MAX);
        if let (true, Some(w)) = (
            fitted.contains(&(id as u32)),
            f["wind"]["speed_mps"].as_f64(),
        ) {
            ranges.wind.add(w);
        }
    }
    let airframe = spec.airframe;
    let [lo, hi] = ranges.payload.get();
    let span = hi - lo;
    let mut energy_models = Vec::new();
    let mut data_sha256 = String::new();
    for &(name, file) in spec.energy_models {
        let m = read_json(file)?;
        if data_sha256.is_empty() {
            data_sha256 = m["data_sha256"].as_str().unwrap_or_default().to_string();
        }
        energy_models.push(EnergyModelRef {
            name: name.into(),
            manifest: shown(file),
            metrics: metrics_of(&m),
        });
    }
    Ok(VehicleManifest {
        name: spec.name.into(),
        title: spec.title.into(),
        generated_by: spec.generated_by.clone(),
        provenance: Provenance {
            data: spec.data.into(),
            data_sha256,
            split_file: spec.split_file.into(),
            flights: [
                ("train", split.train.len()),
                ("validation", split.validation.len()),
                ("test", split.test.len()),
                ("random", split.random.len()),
            ]
            .into_iter()
            .map(|(k, n)| (k.to_string(), n))
            .collect(),
        },
        airframe,
        flight_profile: FileRef {
            name: "dji_waypoint".into(),
            file: shown("flight-profile.json"),
        },
        prediction_error: shown("prediction-error.json"),
        energy_models,
        battery: BatterySpec {
            chemistry: "LiPo, 6 cells (DJI TB47D or TB48D)".into(),
            usable_energy_kj: 369.36,
            source:
                "the usable energy of the CVaR paper's Matrice 100 case study (Choudhry et al.)"
                    .into(),
        },
        envelope: EnvelopeSpec {
            flights: fitted.len(),
            airframe_mass_kg: airframe.mass_kg,
            payload_kg: [lo, hi],
            total_mass_band_kg: [airframe.mass_kg + lo - span, airframe.mass_kg + hi + span]
                .map(round_mm),
            commanded_speed_mps: ranges.speed.get(),
            commanded_speed_band_mps: round_mm(1.5 * ranges.speed.get()[1]),
            commanded_altitude_m: ranges.altitude.get(),
            wind_speed_mps: ranges.wind.get().map(round_mm),
            wind_speed_band_mps: round_mm(1.5 * ranges.wind.get()[1]),
            air_density_kgpm3: ranges.density.get().map(round_mm),
            flight_duration_s: ranges.duration.get().map(round_mm),
        },
        validation_report: shown("VALIDATION.md"),
    })
}

/// The per-set figures of a model manifest (`metrics` of a TCN's, `mape_percent` of Liu's).
fn metrics_of(m: &serde_json::Value) -> BTreeMap<String, PowerMetrics> {
    let sets = ["train", "validation", "test", "random"];
    sets.iter()
        .filter_map(|set| {
            let tcn = &m["metrics"][set];
            let metrics = match tcn["mape_percent"].as_f64() {
                Some(mape) => PowerMetrics {
                    mape_percent: mape,
                    energy_error_percent: tcn["energy_error_percent"].as_f64(),
                },
                None => PowerMetrics {
                    mape_percent: m["mape_percent"][set].as_f64()?,
                    energy_error_percent: None,
                },
            };
            Some((set.to_string(), metrics))
        })
        .collect()
}

/// `x` to three decimals (the manifest's figures, not float noise).
fn round_mm(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

#[derive(Default)]
struct Ranges {
    payload: Range,
    density: Range,
    duration: Range,
    speed: Range,
    altitude: Range,
    wind: Range,
}

/// The least and greatest of the values added.
struct Range([f64; 2]);

impl Default for Range {
    fn default() -> Self {
        Self([f64::INFINITY, f64::NEG_INFINITY])
    }
}

impl Range {
    fn add(&mut self, x: f64) {
        if x.is_finite() {
            self.0 = [self.0[0].min(x), self.0[1].max(x)];
        }
    }

    fn get(&self) -> [f64; 2] {
        self.0
    }
}
