//! The vehicles a process answers for: the compiled-in Matrice 100, and every package in its
//! vehicles folder (`NAME/vehicle.json` and the files it names, as `flightrisk vehicle fit`
//! writes them). Each is loaded once with all a route flown by it needs: its envelope, its
//! mass scaling, its flight-profile fit, its prediction-error spread and its energy model.

use super::M100Calibration;
use super::envelope::Envelope;
use super::registry::{self, VehicleManifest};
use crate::energy::{EnergyModel, MassScaling};
use crate::sim::PredictionErrorFit;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

/// The manifest's file name in a package folder.
pub const MANIFEST_FILE: &str = "vehicle.json";

/// The energy model a package must ship besides its default: the physics its mass scaling
/// uses outside the trained masses ([`MassScaling`]).
pub const LIU_MODEL: &str = "liu2017";

/// Why a package folder does not load.
#[derive(Debug, thiserror::Error)]
#[error("vehicle package {dir}: {reason}")]
pub struct PackageError {
    pub dir: PathBuf,
    pub reason: String,
}

/// A vehicle, loaded.
pub struct Vehicle {
    pub manifest: VehicleManifest,
    /// Its package folder; none for a compiled-in vehicle.
    pub dir: Option<PathBuf>,
    pub envelope: Envelope,
    pub mass_scaling: MassScaling,
    /// How it flies its routes (the dji_waypoint profile's fit).
    pub calibration: M100Calibration,
    pub spread: PredictionErrorFit,
    /// The energy model its routes fly with: a package's default, or for the compiled-in
    /// Matrice 100 the process's own (`--model`: any of the shipped Matrice 100 models).
    pub model: Arc<dyn EnergyModel>,
}

impl std::fmt::Debug for Vehicle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Vehicle")
            .field("name", &self.manifest.name)
            .field("dir", &self.dir)
            .field("model", &self.model.info().name)
            .finish_non_exhaustive()
    }
}

impl Vehicle {
    /// Whether its package is still in its folder (a compiled-in vehicle always is).
    fn present(&self) -> bool {
        self.dir
            .as_ref()
            .is_none_or(|d| d.join(MANIFEST_FILE).is_file())
    }

    /// The compiled-in Matrice 100 (the files of `models/`), flying with `model`.
    pub fn m100(model: Arc<dyn EnergyModel>) -> Self {
        Self {
            manifest: registry::m100().clone(),
            dir: None,
            envelope: super::envelope::m100().clone(),
            mass_scaling: MassScaling::m100(),
            calibration: super::calibration::m100().clone(),
            spread: crate::sim::committed_prediction_error().clone(),
            model,
        }
    }

    /// A package folder: its manifest and every file it names, checked.
    pub fn load(dir: &Path) -> Result<Self, PackageError> {
        let fail = |reason: String| PackageError {
            dir: dir.to_path_buf(),
            reason,
        };
        let read = |file: &Path| {
            std::fs::read_to_string(dir.join(file))
                .map_err(|e| fail(format!("{}: {e}", file.display())))
        };
        let manifest: VehicleManifest = serde_json::from_str(&read(Path::new(MANIFEST_FILE))?)
            .map_err(|e| fail(format!("{MANIFEST_FILE}: {e}")))?;
        check_name(&manifest.name).map_err(&fail)?;
        if dir.file_name() != Some(manifest.name.as_ref()) {
            return Err(fail(format!(
                "the folder must be named as the vehicle ('{}')",
                manifest.name
            )));
        }
        check_envelope(&manifest).map_err(&fail)?;
        let files = manifest.package_files().map_err(|e| fail(e.to_string()))?;
        let profile = crate::vehicle::FlightProfile::DjiWaypoint;
        // Packages fitted before the wire names became snake_case say `dji-waypoint`.
        let named: Option<crate::vehicle::FlightProfile> = serde_json::from_value(
            serde_json::Value::String(manifest.flight_profile.name.clone()),
        )
        .ok();
        if named != Some(profile) {
            return Err(fail(format!(
                "flight_profile.name: '{}'; packages are fitted for {}",
                manifest.flight_profile.name,
                profile.as_str()
            )));
        }
        let calibration: M100Calibration = serde_json::from_str(&read(&files.flight_profile)?)
            .map_err(|e| fail(format!("{}: {e}", files.flight_profile.display())))?;
        let spread: PredictionErrorFit = serde_json::from_str(&read(&files.prediction_error)?)
            .map_err(|e| fail(format!("{}: {e}", files.prediction_error.display())))?;
        let liu = manifest
            .energy_models
            .iter()
            .zip(&files.energy_models)
            .find(|(m, _)| m.name == LIU_MODEL)
            .ok_or_else(|| {
                fail(format!(
                    "energy_models: needs a '{LIU_MODEL}' fit (the mass scaling's physics)"
                ))
            })?
            .1;
        let physics = crate::energy::liu_params(&read(liu)?)
            .map_err(|e| fail(format!("{}: {e}", liu.display())))?;
        let default = files
            .energy_models
            .first()
            .ok_or_else(|| fail("energy_models: none".into()))?;
        let model =
            crate::energy::load_model(&dir.join(default)).map_err(|e| fail(e.to_string()))?;
        let envelope = Envelope::of(&manifest);
        Ok(Self {
            mass_scaling: MassScaling::of(&envelope, physics),
            envelope,
            calibration,
            spread,
            model,
            dir: Some(dir.to_path_buf()),
            manifest,
        })
    }

    /// What routes name it by.
    pub fn name(&self) -> &str {
        &self.manifest.name
    }
}

/// A package's name: what routes name it by and its folder's name, and none a compiled-in
/// vehicle has.
pub fn check_name(name: &str) -> Result<(), String> {
    if registry::find(name).is_some() {
        return Err(format!(
            "'{name}' is compiled in; a package needs a name of its own"
        ));
    }
    let plain = (1..=64).contains(&name.len())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_');
    if plain {
        Ok(())
    } else {
        Err(format!(
            "name '{}' must be 1 to 64 of a-z, 0-9, '-' and '_'",
            name.chars().take(64).collect::<String>().escape_debug()
        ))
    }
}

/// The envelope's ranges are finite and ordered, and each band holds what was flown.
fn check_envelope(m: &VehicleManifest) -> Result<(), String> {
    let e = &m.envelope;
    let ordered = |field: &str, [lo, hi]: [f64; 2]| {
        if lo.is_finite() && hi.is_finite() && lo <= hi {
            Ok(())
        } else {
            Err(format!("envelope.{field}: [{lo}, {hi}] is no range"))
        }
    };
    ordered("payload_kg", e.payload_kg)?;
    ordered("total_mass_band_kg", e.total_mass_band_kg)?;
    ordered("commanded_speed_mps", e.commanded_speed_mps)?;
    ordered("wind_speed_mps", e.wind_speed_mps)?;
    ordered("air_density_kgpm3", e.air_density_kgpm3)?;
    let [lo, hi] = e.total_mass_band_kg;
    let trained = [e.payload_kg[0], e.payload_kg[1]].map(|p| e.airframe_mass_kg + p);
    if !(e.airframe_mass_kg > 0.0 && lo <= trained[0] && trained[1] <= hi) {
        return Err(format!(
            "envelope.total_mass_band_kg: [{lo}, {hi}] must hold the trained totals {trained:?}"
        ));
    }
    if e.commanded_speed_band_mps.is_nan() || e.commanded_speed_band_mps < e.commanded_speed_mps[1]
    {
        return Err("envelope.commanded_speed_band_mps: below the fastest speed flown".into());
    }
    if e.wind_speed_band_mps.is_nan() || e.wind_speed_band_mps < e.wind_speed_mps[1] {
        return Err("envelope.wind_speed_band_mps: below the strongest wind met".into());
    }
    Ok(())
}

/// Why a vehicle was not deleted.
#[derive(Debug, thiserror::Error)]
pub enum DeleteError {
    #[error("compiled into the service: it cannot be deleted")]
    BuiltIn,
    #[error("no such vehicle package")]
    NotFound,
    #[error("removing its folder: {0}")]
    Failed(String),
}

/// The vehicles of a process. Shared behind `Arc` and changed in place like the site catalogue:
/// a package written into the vehicles folder by another process (a replica on a shared
/// volume) is loaded on its first request.
#[derive(Debug)]
pub struct VehicleCatalog {
    vehicles: RwLock<BTreeMap<String, Arc<Vehicle>>>,
    vehicles_dir: Option<PathBuf>,
}

impl VehicleCatalog {
    /// The compiled-in vehicles alone, the Matrice 100 flying with `model`.
    pub fn builtin(model: Arc<dyn EnergyModel>) -> Self {
        let m100 = Vehicle::m100(model);
        Self {
            vehicles: RwLock::new(BTreeMap::from([(m100.name().to_string(), Arc::new(m100))])),
            vehicles_dir: None,
        }
    }

    /// The compiled-in vehicles and every package folder under `vehicles_dir` (a missing folder
    /// has none). A folder named as a compiled-in vehicle is that vehicle's source (the
    /// repository's `vehicles/m100`) and is not loaded; hidden folders are staging. A package
    /// that does not load is an error: a process does not start half-configured.
    pub fn load(vehicles_dir: &Path, model: Arc<dyn EnergyModel>) -> Result<Self, PackageError> {
        let mut cat = Self::builtin(model);
        cat.vehicles_dir = Some(vehicles_dir.to_path_buf());
        for dir in package_folders(vehicles_dir) {
            cat.insert(Vehicle::load(&dir)?);
        }
        Ok(cat)
    }

    /// Adds or replaces a vehicle.
    pub fn insert(&self, v: Vehicle) {
        self.write().insert(v.name().to_string(), Arc::new(v));
    }

    /// The vehicle of that name; a package folder written since (by another process) is loaded
    /// now. One that does not load is logged and the vehicle stays unknown.
    pub fn get(&self, name: &str) -> Option<Arc<Vehicle>> {
        let known = self.read().get(name).cloned();
        if let Some(v) = known {
            if v.present() {
                return Some(v);
            }
            self.forget_vanished();
            return None;
        }
        let dir = self.package_dir(name)?;
        if !dir.join(MANIFEST_FILE).is_file() {
            return None;
        }
        match Vehicle::load(&dir) {
            Ok(v) => {
                tracing::info!(vehicle = name, dir = %dir.display(), "vehicle package found and loaded");
                self.insert(v);
                self.read().get(name).cloned()
            }
            Err(e) => {
                tracing::warn!(vehicle = name, error = %e, "vehicle package present but not loadable");
                None
            }
        }
    }

    /// Loads the package folders that appeared in the vehicles folder since (written by another
    /// process); one that does not load is logged and skipped. Returns how many were added.
    pub fn discover(&self) -> usize {
        let Some(root) = self.vehicles_dir.as_deref() else {
            return 0;
        };
        let known: Vec<PathBuf> = self.read().values().filter_map(|v| v.dir.clone()).collect();
        let mut added = 0;
        for dir in package_folders(root)
            .into_iter()
            .filter(|d| !known.contains(d))
        {
            match Vehicle::load(&dir) {
                Ok(v) => {
                    tracing::info!(vehicle = %v.name(), dir = %dir.display(), "vehicle package found and loaded");
                    self.insert(v);
                    added += 1;
                }
                Err(e) => tracing::warn!(error = %e, "vehicle package present but not loadable"),
            }
        }
        added
    }

    /// Drops the packages whose folder is gone (deleted by another process sharing the
    /// vehicles folder).
    fn forget_vanished(&self) {
        self.write().retain(|name, v| {
            let present = v.present();
            if !present {
                tracing::info!(vehicle = %name, "vehicle package gone from its folder; forgotten");
            }
            present
        });
    }

    /// Deletes a package: its folder is renamed to a hidden name first (no reader sees half a
    /// package, and the name is free at once), then removed. Routes validated before keep the
    /// vehicle they hold.
    pub fn delete(&self, name: &str) -> Result<(), DeleteError> {
        if registry::find(name).is_some() {
            return Err(DeleteError::BuiltIn);
        }
        let dir = self
            .get(name)
            .and_then(|v| v.dir.clone())
            .ok_or(DeleteError::NotFound)?;
        let parent = dir.parent().ok_or(DeleteError::NotFound)?;
        let doomed = parent.join(format!(".deleting-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&doomed);
        std::fs::rename(&dir, &doomed).map_err(|e| match e.kind() {
            // Deleted meanwhile (by another request or replica).
            std::io::ErrorKind::NotFound => DeleteError::NotFound,
            _ => DeleteError::Failed(e.to_string()),
        })?;
        self.write().remove(name);
        std::fs::remove_dir_all(&doomed).map_err(|e| DeleteError::Failed(e.to_string()))
    }

    /// Every vehicle loaded, the compiled-in ones first, then by name.
    pub fn all(&self) -> Vec<Arc<Vehicle>> {
        self.forget_vanished();
        let mut all: Vec<Arc<Vehicle>> = self.read().values().cloned().collect();
        all.sort_by_key(|v| (v.dir.is_some(), v.name().to_string()));
        all
    }

    /// Names, as [`Self::all`] orders them.
    pub fn names(&self) -> Vec<String> {
        self.all().iter().map(|v| v.name().to_string()).collect()
    }

    /// The vehicles folder, if this catalogue has one.
    pub fn root(&self) -> Option<&Path> {
        self.vehicles_dir.as_deref()
    }

    /// Where the package of that name is, or would be written; none without a vehicles folder,
    /// or for a name that is no vehicle name or a compiled-in one.
    pub fn package_dir(&self, name: &str) -> Option<PathBuf> {
        if check_name(name).is_err() {
            return None;
        }
        self.vehicles_dir.as_ref().map(|d| d.join(name))
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<String, Arc<Vehicle>>> {
        // Inserts are one call: a poisoned lock still holds a consistent map.
        self.vehicles.read().unwrap_or_else(|p| p.into_inner())
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, BTreeMap<String, Arc<Vehicle>>> {
        self.vehicles.write().unwrap_or_else(|p| p.into_inner())
    }
}

/// The package folders under `root`: those with a manifest, neither hidden nor named as a
/// compiled-in vehicle, sorted.
fn package_folders(root: &Path) -> Vec<PathBuf> {
    let mut dirs = crate::folders::with_manifest(root, MANIFEST_FILE);
    dirs.retain(|p| {
        p.file_name()
            .is_some_and(|n| registry::find(&n.to_string_lossy()).is_none())
    });
    dirs
}
