//! `GET /v1/vehicles` and `GET /v1/vehicles/{name}`: the vehicles the service has figures for,
//! with the envelope their energy models were fitted and validated on; `POST /v1/vehicles`
//! fits one from uploaded flights (a job), `DELETE /v1/vehicles/{name}` removes a package.

use super::AppState;
use super::jobs::enqueue;
use super::problem::shared::Unauthorized;
use super::problem::{ApiError, Problem};
use crate::assess::FieldError;
use crate::assess::dto::VehicleDto;
use crate::store::JobKind;
use crate::vehicle::catalog::{DeleteError, check_name};
use crate::vehicle::registry::VehicleManifest;
use crate::vehicle_upload::{self, PrepareError};
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::{IntoParams, ToSchema};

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
    let name = vehicle_name(name)?;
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

/// Query of `POST /v1/vehicles`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct VehicleFitParams {
    /// The vehicle's name, what routes will name it by: 1 to 64 of `a-z`, `0-9`, `-`, `_`,
    /// not one in use.
    #[param(pattern = "^[a-z0-9_-]{1,64}$")]
    pub name: String,
    /// Its title in the registry, at most 200 characters. Default: the name.
    #[param(min_length = 1, max_length = 200)]
    pub title: Option<String>,
    /// POSTed the job's final status once it succeeds, fails or is dismissed, signed with the
    /// server's secret (`Flightrisk-Signature-256`); it must lie under one of the server's
    /// `webhook_allow` prefixes (plain `http://`).
    #[param(max_length = 2048, format = "uri")]
    pub callback_url: Option<String>,
}

/// A tar archive, gzip-compressed or not (schema only: the body is the bytes).
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
#[expect(dead_code, reason = "an OpenAPI schema, never built")]
pub struct FlightsArchive(Vec<u8>);

/// What `POST /v1/vehicles` takes, in words.
const ARCHIVE_TYPES: &str = "application/octet-stream, application/x-tar or application/gzip (a tar archive of the flights, gzip-compressed or not)";

/// Fits a vehicle package from its own flights, as `flightrisk vehicle fit` does: the flight
/// profile, an s-TCN and the Liu 2017 baseline fitted on the training and validation flights,
/// each model's prediction-error spread, the replay of the held-out flights, and the envelope
/// the fitting flights span. The body is a tar archive (gzip or not) in the Matrice 100 CSV
/// layout: `flight-sheet.csv` and `flights/<id>.csv`, optionally `split.json` (else the
/// protocol's 60/20/20 split with seed 42), at its top or in one folder. The archive and its
/// flights are checked first: an archive that cannot be fitted is a 422 naming why, and never
/// a job; flights that cannot be used (no current, too short, clock gaps) are named in the
/// result and left out. 202 with `Location: /v1/jobs/{id}`; minutes on every core (about 2 on
/// 2 cores for 187 flights). When the job succeeds the vehicle is served at once
/// (`GET /v1/vehicles/{name}`, routes with `"vehicle": {"name": ...}`); its package persists in
/// the vehicles folder, installed with one rename, and replicas sharing that folder load it on
/// their first request for it. Only a server built with `--features train` fits (501 from
/// others, after the checks).
#[utoipa::path(
    post,
    path = "/v1/vehicles",
    tag = "catalog",
    params(VehicleFitParams, ("Idempotency-Key" = Option<String>, Header, description = "Makes retries of this POST return the first job")),
    request_body(
        content = FlightsArchive,
        content_type = "application/octet-stream",
        description = "The flights: a tar archive, gzip-compressed or not (told apart by its first bytes). `application/x-tar` and `application/gzip` are taken too"
    ),
    responses(
        (status = 202, description = "Fit accepted", body = crate::api::jobs::JobStatusDto,
         headers(("Location" = String, description = "The job's status URL"))),
        (status = 200, description = "Same Idempotency-Key and body as an earlier POST: that job", body = crate::api::jobs::JobStatusDto),
        (status = 400, description = "Query parameters missing or malformed", body = Problem, content_type = "application/problem+json"),
        Unauthorized,
        (status = 408, description = "The body did not arrive in full within `body_timeout_s`", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "The archive is larger than `max_vehicle_upload_bytes`", body = Problem, content_type = "application/problem+json"),
        (status = 414, description = "The URI (its query) is longer than `max_uri_bytes`", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Content-Type is none of application/octet-stream, application/x-tar and application/gzip", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A name that is invalid or in use, an archive that is not one or holds no usable flights, or Idempotency-Key reused with another body", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "Queue full; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 501, description = "This server was built without `--features train`: it serves vehicles but fits none", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "This server fits no vehicles (`max_concurrent_vehicle_fits` 0) or has no vehicles folder", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn create_vehicle(
    State(state): State<AppState>,
    headers: HeaderMap,
    axum::Extension(caller): axum::Extension<super::auth::Caller>,
    query: Result<Query<VehicleFitParams>, QueryRejection>,
    body: axum::body::Body,
) -> Result<Response, ApiError> {
    let Query(params) = query.map_err(|e| ApiError::MalformedBody {
        field: "name".into(),
        detail: e.body_text(),
    })?;
    let title = checked_params(&params)?;
    if !is_archive(&headers) {
        return Err(ApiError::UnsupportedMediaType(ARCHIVE_TYPES));
    }
    let max_bytes = state.config.max_vehicle_upload_bytes;
    let archive = http_body_util::BodyExt::collect(http_body_util::Limited::new(body, max_bytes))
        .await
        .map_err(|e| {
            if e.is::<http_body_util::LengthLimitError>() {
                ApiError::PayloadTooLarge { max_bytes }
            } else {
                ApiError::BodyNotReceived
            }
        })?
        .to_bytes();
    let catalog = state.engine.ctx.vehicles.clone();
    let name = params.name.clone();
    let limits = vehicle_upload::UploadLimits::for_upload(max_bytes);
    // Reading, unpacking and checking 187 flights takes a second or two: off the runtime.
    let prepared = tokio::task::spawn_blocking(move || {
        vehicle_upload::prepare(&catalog, &name, &archive, limits)
    })
    .await
    .map_err(|e| ApiError::Internal(format!("checking the upload: {e}")))?;
    let checked = prepared.map_err(|e| match e {
        PrepareError::Invalid { field, detail } => ApiError::Invalid(vec![FieldError {
            field: field.into(),
            detail,
        }]),
        PrepareError::NoFolder => {
            ApiError::Unavailable("this server has no vehicles folder".into())
        }
        PrepareError::Io(e) => ApiError::Internal(format!("unpacking the upload: {e}")),
    })?;
    // After the checks: a client learns what is wrong with its upload from any server.
    let refusal = if !cfg!(feature = "train") {
        Some(ApiError::NotImplemented(
            "this server was built without `--features train`: it serves vehicles but fits none (`cargo build --release --features train`)".into(),
        ))
    } else if state.config.max_concurrent_vehicle_fits == 0 {
        Some(ApiError::Unavailable(
            "this server fits no vehicles (max_concurrent_vehicle_fits is 0)".into(),
        ))
    } else {
        None
    };
    if let Some(refusal) = refusal {
        if checked.fresh {
            let _ = tokio::task::spawn_blocking(move || std::fs::remove_dir_all(checked.dir)).await;
        }
        return Err(refusal);
    }
    let req = vehicle_upload::VehicleFitRequest {
        name: params.name,
        title,
        upload: checked.upload,
        split: checked.split,
        callback_url: params.callback_url,
    };
    let callback = req.callback_url.clone();
    enqueue(
        &state,
        &headers,
        &caller,
        JobKind::VehicleFit,
        &req,
        callback.as_deref(),
        Vec::new(),
    )
    .await
}

/// The title to record (default: the name); 422 naming the parameter that is wrong.
fn checked_params(params: &VehicleFitParams) -> Result<String, ApiError> {
    let invalid = |field: &str, detail: String| {
        ApiError::Invalid(vec![FieldError {
            field: field.into(),
            detail,
        }])
    };
    check_name(&params.name).map_err(|why| invalid("name", why))?;
    let title = params.title.clone().unwrap_or_else(|| params.name.clone());
    if title.chars().count() > 200 || title.trim().is_empty() || title.chars().any(char::is_control)
    {
        return Err(invalid(
            "title",
            "1 to 200 characters, not only spaces, no control characters".into(),
        ));
    }
    Ok(title)
}

fn is_archive(headers: &HeaderMap) -> bool {
    headers
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|ct| {
            let mime = ct
                .split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase();
            [
                "application/octet-stream",
                "application/x-tar",
                "application/gzip",
                "application/x-gzip",
                "application/x-gtar",
            ]
            .contains(&mime.as_str())
        })
}

/// The `{name}` of a vehicle's path; 400 naming it when unreadable.
fn vehicle_name(name: Result<Path<String>, PathRejection>) -> Result<String, ApiError> {
    name.map(|Path(n)| n).map_err(|e| ApiError::MalformedBody {
        field: "name".into(),
        detail: e.body_text(),
    })
}

/// Deletes a vehicle package fitted or installed here: its folder leaves the vehicles folder
/// (replicas sharing it forget the vehicle on their next request for it) and its name is free.
/// Assessments already accepted keep flying it. Compiled-in vehicles cannot be deleted (409).
/// The catalogue is every tenant's: with API keys configured, only an admin key deletes (403).
#[utoipa::path(
    delete,
    path = "/v1/vehicles/{name}",
    tag = "catalog",
    params(("name" = String, Path, description = "Vehicle name, as a route's `vehicle.name`")),
    responses(
        (status = 204, description = "Deleted"),
        Unauthorized,
        (status = 403, description = "Not an admin key (the catalogue is every tenant's)", body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "A compiled-in vehicle", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn delete_vehicle(
    State(state): State<AppState>,
    axum::Extension(caller): axum::Extension<super::auth::Caller>,
    name: Result<Path<String>, PathRejection>,
) -> Result<StatusCode, ApiError> {
    if !caller.is_admin() {
        return Err(ApiError::Forbidden(
            "only an admin key deletes a vehicle: the catalogue is every tenant's".into(),
        ));
    }
    let name = vehicle_name(name)?;
    let vehicles = state.engine.ctx.vehicles.clone();
    let asked = name.clone();
    let deleted = tokio::task::spawn_blocking(move || vehicles.delete(&asked))
        .await
        .map_err(|e| ApiError::Internal(format!("deleting the vehicle: {e}")))?;
    let shown = name.chars().take(64).collect::<String>();
    match deleted {
        Ok(()) => {
            tracing::info!(vehicle = %shown, "vehicle package deleted");
            Ok(StatusCode::NO_CONTENT)
        }
        Err(DeleteError::BuiltIn) => Err(ApiError::Conflict(format!(
            "'{shown}' is compiled into the service and cannot be deleted"
        ))),
        Err(DeleteError::NotFound) => Err(ApiError::NotFound(format!(
            "no vehicle package '{}' (GET /v1/vehicles lists them)",
            shown.escape_debug()
        ))),
        Err(DeleteError::Failed(e)) => Err(ApiError::Internal(format!("deleting '{shown}': {e}"))),
    }
}
