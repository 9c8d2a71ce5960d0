//! The vehicles the service answers for, each a folder `vehicles/NAME/` whose `vehicle.json`
//! says in one place what the vehicle is, what its figures were fitted and validated on, and
//! where they come from. The Matrice 100 is compiled in: its manifest is written from the data
//! and `models/` by `flightrisk vehicle manifest` ([`crate::train::vehicle_manifest`]) and names
//! its files relative to the repository. A package `flightrisk vehicle fit` writes names them
//! relative to its own folder, and is served from the vehicles folder
//! ([`super::catalog::VehicleCatalog`]).

use super::VehicleParams;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The name a route gets without one.
pub const DEFAULT_VEHICLE: &str = "m100";

const M100_JSON: &str = include_str!("../../vehicles/m100/vehicle.json");

/// One vehicle's manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleManifest {
    /// What routes name it by.
    pub name: String,
    pub title: String,
    /// The command that wrote the manifest.
    pub generated_by: String,
    pub provenance: Provenance,
    /// The airframe's parameters: a route's defaults.
    pub airframe: VehicleParams,
    pub flight_profile: FileRef,
    /// Each energy model's prediction-error spread (`sim::PredictionErrorFit`), fitted with
    /// the flight profile.
    pub prediction_error: String,
    /// The energy models fitted for it, the service's default first.
    pub energy_models: Vec<EnergyModelRef>,
    pub battery: BatterySpec,
    pub envelope: EnvelopeSpec,
    /// The route-level replay of its real flights (energy, time, interval coverage).
    pub validation_report: String,
}

/// Where the vehicle's figures come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The flight logs, as cited.
    pub data: String,
    /// SHA-256 of the logs the models were trained on (from the default model's manifest).
    pub data_sha256: String,
    pub split_file: String,
    /// Flights per set of the split.
    pub flights: BTreeMap<String, usize>,
}

/// A file of the vehicle's, by name and path (see the module doc for what it is relative to).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileRef {
    pub name: String,
    pub file: String,
}

/// An energy model of the vehicle and its power figures per set of the split (from its
/// manifest: fitted on train, early-stopped on validation, scored on test and random).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnergyModelRef {
    pub name: String,
    pub manifest: String,
    pub metrics: BTreeMap<String, PowerMetrics>,
}

/// A power model's figures on one set, mean over flights, %.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PowerMetrics {
    pub mape_percent: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy_error_percent: Option<f64>,
}

/// The battery the figures assume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatterySpec {
    pub chemistry: String,
    /// A route's default usable energy, kJ.
    pub usable_energy_kj: f64,
    /// Where that figure comes from.
    pub source: String,
}

/// What the vehicle's energy models were fitted and validated on (the training and validation
/// flights), and the band past it that is answered with a warning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvelopeSpec {
    /// Flights the ranges are drawn from.
    pub flights: usize,
    /// The airframe flown (with battery, without payload), kg.
    pub airframe_mass_kg: f64,
    /// Payloads flown, kg.
    pub payload_kg: [f64; 2],
    /// Total masses answered at all: the trained span again on either side, kg.
    pub total_mass_band_kg: [f64; 2],
    /// Commanded (ground) speeds flown, m/s.
    pub commanded_speed_mps: [f64; 2],
    /// Fastest leg speed answered at all: half as fast again as the fastest flown, m/s.
    pub commanded_speed_band_mps: f64,
    /// Commanded altitudes flown, m above take-off.
    pub commanded_altitude_m: [f64; 2],
    /// Mean wind speeds the flights met, m/s (each flight's estimate from its anemometer
    /// readings, `models/replay-routes.json`).
    pub wind_speed_mps: [f64; 2],
    /// Strongest mean wind answered at all: half as strong again as the strongest met, m/s.
    pub wind_speed_band_mps: f64,
    /// Air densities of the flights' days, kg/m^3.
    pub air_density_kgpm3: [f64; 2],
    /// Flight durations, s. Not a guardrail: the models are causal over a few seconds (the
    /// s-TCN's receptive field is 6.3 s), so a longer flight is not an input they never saw;
    /// what a deeper discharge does to the pack's losses is not in the data, and said so.
    pub flight_duration_s: [f64; 2],
}

/// Why a manifest names no file its folder can hold.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: '{path}' must be a file name inside the package folder")]
pub struct OutsidePackage {
    pub field: String,
    pub path: String,
}

impl VehicleManifest {
    /// The files the manifest names, by field: each must lie inside the package folder (a
    /// relative path without `..`), since a package may come from an upload.
    pub fn package_files(&self) -> Result<PackageFiles, OutsidePackage> {
        let inside = |field: &str, path: &str| {
            let p = std::path::Path::new(path);
            let ok = !path.is_empty()
                && p.components()
                    .all(|c| matches!(c, std::path::Component::Normal(_)));
            if ok {
                Ok(p.to_path_buf())
            } else {
                Err(OutsidePackage {
                    field: field.into(),
                    path: path.into(),
                })
            }
        };
        Ok(PackageFiles {
            flight_profile: inside("flight_profile.file", &self.flight_profile.file)?,
            prediction_error: inside("prediction_error", &self.prediction_error)?,
            energy_models: self
                .energy_models
                .iter()
                .enumerate()
                .map(|(i, m)| inside(&format!("energy_models[{i}].manifest"), &m.manifest))
                .collect::<Result<_, _>>()?,
            validation_report: inside("validation_report", &self.validation_report)?,
        })
    }
}

/// The files of a package, relative to its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct PackageFiles {
    pub flight_profile: std::path::PathBuf,
    pub prediction_error: std::path::PathBuf,
    /// In the manifest's order, the default first.
    pub energy_models: Vec<std::path::PathBuf>,
    pub validation_report: std::path::PathBuf,
}

/// The vehicles compiled in.
pub fn builtin() -> &'static [VehicleManifest] {
    static ALL: OnceLock<Vec<VehicleManifest>> = OnceLock::new();
    ALL.get_or_init(|| {
        vec![serde_json::from_str(M100_JSON).expect("vehicles/m100/vehicle.json is valid")]
    })
}

/// The vehicle named `name`, if there is one.
pub fn find(name: &str) -> Option<&'static VehicleManifest> {
    builtin().iter().find(|v| v.name == name)
}

/// The Matrice 100's manifest.
pub fn m100() -> &'static VehicleManifest {
    find(DEFAULT_VEHICLE).expect("the Matrice 100 is compiled in")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The compiled-in manifest agrees with what the code assumes of the Matrice 100: its
    /// airframe is a route's default, its first model the shipped one, its battery the default.
    #[test]
    fn the_m100_manifest_is_the_services_defaults() {
        let m = m100();
        assert_eq!(m.airframe, VehicleParams::default());
        assert_eq!(m.energy_models[0].name, "s-tcn");
        assert_eq!(m.energy_models[0].manifest, "models/s-tcn.json");
        assert_eq!(m.battery.usable_energy_kj, 369.36);
        assert_eq!(m.envelope.payload_kg, [0.0, 0.5]);
        assert_eq!(m.envelope.total_mass_band_kg, [3.21, 4.71]);
        assert_eq!(m.envelope.commanded_speed_mps, [4.0, 12.0]);
        assert!(find("m200").is_none());
        assert_eq!(m.prediction_error, "models/prediction-error.json");
    }

    /// A package names its files inside its folder; a path that climbs out or is absolute is
    /// refused naming the field.
    #[test]
    fn a_package_names_only_files_inside_its_folder() {
        let mut m = m100().clone();
        m.flight_profile.file = "flight-profile.json".into();
        m.prediction_error = "prediction-error.json".into();
        m.energy_models[0].manifest = "s-tcn.json".into();
        m.energy_models[1].manifest = "b-tcn.json".into();
        m.energy_models[2].manifest = "liu.json".into();
        m.validation_report = "VALIDATION.md".into();
        let files = m.package_files().unwrap();
        assert_eq!(files.energy_models[0], std::path::Path::new("s-tcn.json"));
        for bad in ["../s-tcn.json", "/etc/passwd", "a/../../b", ""] {
            m.energy_models[1].manifest = bad.into();
            let e = m.package_files().unwrap_err();
            assert_eq!(e.field, "energy_models[1].manifest", "{bad}");
        }
    }
}
