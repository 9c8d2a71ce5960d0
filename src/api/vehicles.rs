//! `GET /v1/vehicles` and `GET /v1/vehicles/{name}`: the vehicles the service has figures for,
//! with the envelope their energy models were fitted and validated on.

use super::AppState;
use super::problem::shared::Unauthorized;
use super::problem::{ApiError, Problem};
use crate::assess::dto::VehicleDto;
use crate::vehicle::registry::VehicleManifest;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// A vehicle of the registry (`vehicles/NAME/vehicle.json`).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VehicleInfo {
    /// What a route's `vehicle.name` names it by.
    pub name: String,
    pub title: String,
    /// Its airframe: a route's `vehicle` defaults.
    pub airframe: VehicleDto,
    /// The flight profile its routes are flown by, and its fitted file.
    pub flight_profile: NamedFile,
    /// Its energy models, the service's default first, with their power figures per set.
    pub energy_models: Vec<VehicleEnergyModel>,
    pub battery: VehicleBattery,
    pub envelope: VehicleEnvelope,
    pub provenance: VehicleProvenance,
    /// The route-level replay of its real flights: energy and time bias, interval coverage.
    pub validation_report: String,
    /// The command that wrote the manifest.
    pub generated_by: String,
}

/// A named file of the repository.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct NamedFile {
    pub name: String,
    pub file: String,
}

/// An energy model of the vehicle: fitted on the training flights, early-stopped on the
/// validation flights, scored on the test and random-route flights.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VehicleEnergyModel {
    pub name: String,
    pub manifest: String,
    /// Per set (`train`, `validation`, `test`, `random`): mean over flights.
    pub metrics: BTreeMap<String, PowerFigures>,
}

/// A power model's figures on one set, %.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema)]
pub struct PowerFigures {
    /// MAPE of power per step.
    pub mape_percent: f64,
    /// Absolute error of each flight's energy, where the manifest gives it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy_error_percent: Option<f64>,
}

/// The battery the figures assume.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VehicleBattery {
    pub chemistry: String,
    /// A route's default `battery.usable_energy_kj`, kJ.
    pub usable_energy_kj: f64,
    pub source: String,
}

/// What the energy models were fitted and validated on (the training and validation flights),
/// and the bands past it answered with a warning (and a decision at best `uncertain`); beyond
/// a band a request is refused.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VehicleEnvelope {
    /// Flights the ranges are drawn from.
    pub flights: usize,
    /// The airframe flown (with battery, without payload), kg.
    pub airframe_mass_kg: f64,
    /// Payloads flown, kg: totals from `airframe_mass_kg` plus the first to plus the second.
    pub payload_kg: [f64; 2],
    /// Total masses (airframe and payload) answered at all, kg.
    pub total_mass_band_kg: [f64; 2],
    /// Commanded leg speeds flown, m/s.
    pub commanded_speed_mps: [f64; 2],
    /// Fastest leg speed answered at all, m/s.
    pub commanded_speed_band_mps: f64,
    /// Commanded altitudes flown, m above take-off.
    pub commanded_altitude_m: [f64; 2],
    /// Mean wind speeds the flights met (each flight's estimate), m/s.
    pub wind_speed_mps: [f64; 2],
    /// Strongest mean wind answered at all, m/s.
    pub wind_speed_band_mps: f64,
    /// Air densities flown, kg/m^3.
    pub air_density_kgpm3: [f64; 2],
    /// Flight durations, s. Not a guardrail: the models look back a few seconds only.
    pub flight_duration_s: [f64; 2],
}

/// Where the vehicle's figures come from.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VehicleProvenance {
    pub data: String,
    pub data_sha256: String,
    pub split_file: String,
    /// Flights per set of the split.
    pub flights: BTreeMap<String, usize>,
}

impl From<&VehicleManifest> for VehicleInfo {
    fn from(m: &VehicleManifest) -> Self {
        let e = &m.envelope;
        Self {
            name: m.name.clone(),
            title: m.title.clone(),
            airframe: VehicleDto::full(&m.name, m.airframe),
            flight_profile: NamedFile {
                name: m.flight_profile.name.clone(),
                file: m.flight_profile.file.clone(),
            },
            energy_models: m
                .energy_models
                .iter()
                .map(|r| VehicleEnergyModel {
                    name: r.name.clone(),
                    manifest: r.manifest.clone(),
                    metrics: r
                        .metrics
                        .iter()
                        .map(|(set, f)| {
                            (
                                set.clone(),
                                PowerFigures {
                                    mape_percent: f.mape_percent,
                                    energy_error_percent: f.energy_error_percent,
                                },
                            )
                        })
                        .collect(),
                })
                .collect(),
            battery: VehicleBattery {
                chemistry: m.battery.chemistry.clone(),
                usable_energy_kj: m.battery.usable_energy_kj,
                source: m.battery.source.clone(),
            },
            envelope: VehicleEnvelope {
                flights: e.flights,
                airframe_mass_kg: e.airframe_mass_kg,
                payload_kg: e.payload_kg,
                total_mass_band_kg: e.total_mass_band_kg,
                commanded_speed_mps: e.commanded_speed_mps,
                commanded_speed_band_mps: e.commanded_speed_band_mps,
                commanded_altitude_m: e.commanded_altitude_m,
                wind_speed_mps: e.wind_speed_mps,
                wind_speed_band_mps: e.wind_speed_band_mps,
                air_density_kgpm3: e.air_density_kgpm3,
                flight_duration_s: e.flight_duration_s,
            },
            provenance: VehicleProvenance {
                data: m.provenance.data.clone(),
                data_sha256: m.provenance.data_sha256.clone(),
                split_file: m.provenance.split_file.clone(),
                flights: m.provenance.flights.clone(),
            },
            validation_report: m.validation_report.clone(),
            generated_by: m.generated_by.clone(),
        }
    }
}

/// The vehicles the service has figures for.
#[utoipa::path(
    get,
    path = "/v1/vehicles",
    tag = "catalog",
    responses(
        (status = 200, body = Vec<VehicleInfo>, headers(("ETag" = String, description = "Strong tag of the bytes sent (each content encoding its own): send it back as If-None-Match"), ("Cache-Control" = String, description = "no-cache: keep the copy, revalidate it"))),
        (status = 304, description = "Not modified: the If-None-Match tag names the current representation; no body"),
        Unauthorized,
    ),
    security(("bearer" = []), ())
)]
pub async fn list_vehicles(
    State(state): State<AppState>,
) -> Result<axum::Json<Vec<VehicleInfo>>, ApiError> {
    let vehicles = state.engine.ctx.vehicles.clone();
    // A package another replica wrote is read from disk: off the runtime.
    let all = tokio::task::spawn_blocking(move || {
        vehicles.discover();
        vehicles.all()
    })
    .await
    .map_err(|e| ApiError::Internal(format!("reading the vehicles folder: {e}")))?;
    Ok(axum::Json(
        all.iter().map(|v| VehicleInfo::from(&v.manifest)).collect(),
    ))
}

/// One vehicle, with its envelope and figures.
#[utoipa::path(
    get,
    path = "/v1/vehicles/{name}",
    tag = "catalog",
    params(("name" = String, Path, description = "Vehicle name, as a route's `vehicle.name`")),
    responses(
        (status = 200, body = VehicleInfo, headers(("ETag" = String, description = "Strong tag of the bytes sent (each content encoding its own): send it back as If-None-Match"), ("Cache-Control" = String, description = "no-cache: keep the copy, revalidate it"))),
        (status = 304, description = "Not modified: the If-None-Match tag names the current representation; no body"),
        Unauthorized,
        (status = 404, body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_vehicle(
    State(state): State<AppState>,
    name: Result<Path<String>, PathRejection>,
) -> Result<axum::Json<VehicleInfo>, ApiError> {
    let Path(name) = name.map_err(|e| ApiError::MalformedBody {
        field: "name".into(),
        detail: e.body_text(),
    })?;
    let vehicles = state.engine.ctx.vehicles.clone();
    let asked = name.clone();
    // A package not loaded yet is read from disk: off the runtime.
    tokio::task::spawn_blocking(move || vehicles.get(&asked))
        .await
        .map_err(|e| ApiError::Internal(format!("reading the vehicles folder: {e}")))?
        .map(|v| axum::Json(VehicleInfo::from(&v.manifest)))
        .ok_or_else(|| {
            ApiError::NotFound(format!(
                "no vehicle '{}' (GET /v1/vehicles lists them)",
                name.chars().take(64).collect::<String>().escape_debug()
            ))
        })
}
