//! The wire types of `/v1/jobs` and the job-creating endpoints: a job's status, its webhook's
//! delivery and body, its kinds, paging and result formats.

use crate::assess::dto::AssessmentResponse;
use crate::jobs::JobError;
use crate::store::{CallbackRecord, CallbackStatus, JobKind, JobRecord, JobStatus};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

// The wire form of the store's `JobStatus`.
/// Lifecycle of a job (the OGC API - Processes vocabulary).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = JobStatus)]
pub enum JobState {
    Accepted,
    Running,
    Successful,
    Failed,
    Dismissed,
}

impl From<JobStatus> for JobState {
    fn from(s: JobStatus) -> Self {
        match s {
            JobStatus::Accepted => Self::Accepted,
            JobStatus::Running => Self::Running,
            JobStatus::Successful => Self::Successful,
            JobStatus::Failed => Self::Failed,
            JobStatus::Dismissed => Self::Dismissed,
        }
    }
}

impl From<JobState> for JobStatus {
    fn from(s: JobState) -> Self {
        match s {
            JobState::Accepted => Self::Accepted,
            JobState::Running => Self::Running,
            JobState::Successful => Self::Successful,
            JobState::Failed => Self::Failed,
            JobState::Dismissed => Self::Dismissed,
        }
    }
}

/// Why a job failed: a public title and detail (the cause is logged, not sent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = JobError)]
pub struct JobErrorDto {
    pub title: String,
    pub detail: String,
}

/// Where a job stands.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "id": "6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f", "kind": "assessment", "status": "running",
    "progress": 0.42, "created_at": "2026-12-13T16:00:00.000Z",
    "started_at": "2026-12-13T16:00:00.120Z", "finished_at": null, "attempts": 1,
    "links": {"self": "/v1/jobs/6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f",
              "result": "/v1/jobs/6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f/result"}
}))]
#[schema(as = Job)]
pub struct JobStatusDto {
    pub id: String,
    pub kind: JobKindDto,
    pub status: JobState,
    /// Fraction done, 0..1: of the Monte Carlo runs for an assessment, of the goals for a
    /// sweep, of the inlet directions for a site build.
    pub progress: f64,
    /// RFC 3339, UTC.
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// Times a worker started the job (above 1 after a shutdown, or after another worker took it
    /// over from one that vanished).
    pub attempts: i64,
    /// Why it failed, when it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<JobErrorDto>,
    /// The job's webhook, when it was given a `callback_url`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub callback: Option<CallbackDto>,
    pub links: JobLinks,
}

/// How a job's webhook stands: `pending` until a POST is answered with a 2xx (tried once the
/// job is final, then with backoff: 5 s, tripling, at most 1 h apart, 12 attempts),
/// `delivered`, or `failed` (given up; `last_error` says why).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Callback)]
pub struct CallbackDto {
    pub url: String,
    pub status: CallbackState,
    /// POSTs made so far.
    pub attempts: i64,
    /// RFC 3339, UTC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_attempt_at: Option<String>,
    /// What went wrong with the last attempt (`HTTP 503`, `cannot connect ...`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
    /// When the next attempt is due, while pending after a failed one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub next_attempt_at: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delivered_at: Option<String>,
}

// The wire form of the store's `CallbackStatus`.
/// Where a webhook's delivery stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = CallbackStatus)]
pub enum CallbackState {
    Pending,
    Delivered,
    Failed,
}

impl From<&CallbackRecord> for CallbackDto {
    fn from(c: &CallbackRecord) -> Self {
        let status = match c.status {
            CallbackStatus::Pending => CallbackState::Pending,
            CallbackStatus::Delivered => CallbackState::Delivered,
            CallbackStatus::Failed => CallbackState::Failed,
        };
        let retrying = c.status == CallbackStatus::Pending && c.attempts > 0;
        Self {
            url: c.url.clone(),
            status,
            attempts: c.attempts,
            last_attempt_at: c.last_attempt_at_ms.map(rfc3339),
            last_error: c.last_error.clone(),
            next_attempt_at: retrying.then(|| rfc3339(c.next_attempt_at_ms)),
            delivered_at: c.delivered_at_ms.map(rfc3339),
        }
    }
}

/// The body of a job's webhook, POSTed once the job is final. Headers: `Flightrisk-Event:
/// job.finished`; `Flightrisk-Delivery`, the job's id, the same on every attempt (deduplicate
/// on it: delivery is at least once); `Flightrisk-Signature-256: sha256=` and the hex
/// HMAC-SHA256 of the body's bytes under the server's webhook secret.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"event": "job.finished", "job": finished_job_example()}))]
pub struct WebhookEvent {
    /// `job.finished`.
    pub event: String,
    /// The job's status as `GET /v1/jobs/{id}` gives it (without `callback`).
    pub job: JobStatusDto,
}

/// A successful job's status, the examples of the list and the webhook body.
fn finished_job_example() -> serde_json::Value {
    serde_json::json!({
        "id": "6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f", "kind": "assessment", "status": "successful",
        "progress": 1.0, "created_at": "2026-12-13T16:00:00.000Z",
        "started_at": "2026-12-13T16:00:00.120Z", "finished_at": "2026-12-13T16:00:00.480Z",
        "attempts": 1,
        "links": {"self": "/v1/jobs/6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f",
                  "result": "/v1/jobs/6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f/result"}
    })
}

/// Writes a finished job's webhook body.
pub fn webhook_body(job: &JobRecord) -> String {
    let event = WebhookEvent {
        event: "job.finished".into(),
        job: stored_status(job, job.progress, None),
    };
    serde_json::to_string(&event).unwrap_or_default()
}

/// Related resources.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct JobLinks {
    #[serde(rename = "self")]
    pub self_: String,
    pub result: String,
}

/// A page of jobs, newest first.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "jobs": [finished_job_example()],
    "total": 21, "limit": 1, "offset": 0, "next": "/v1/jobs?limit=1&offset=1"
}))]
pub struct JobList {
    pub jobs: Vec<JobStatusDto>,
    pub total: usize,
    pub limit: usize,
    pub offset: usize,
    /// The next page, when there is one.
    pub next: Option<String>,
}

// The wire form of the store's `JobKind`.
/// What a job computes: an assessment (`POST /v1/assessment-jobs`), a coverage sweep
/// (`POST /v1/sweeps`), a site's wind fields (`POST /v1/sites`) or a vehicle package fitted
/// from uploaded flights (`POST /v1/vehicles`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = JobKind)]
pub enum JobKindDto {
    Assessment,
    Sweep,
    SiteBuild,
    VehicleFit,
}

impl From<JobKind> for JobKindDto {
    fn from(k: JobKind) -> Self {
        match k {
            JobKind::Assessment => Self::Assessment,
            JobKind::Sweep => Self::Sweep,
            JobKind::SiteBuild => Self::SiteBuild,
            JobKind::VehicleFit => Self::VehicleFit,
        }
    }
}

impl From<JobKindDto> for JobKind {
    fn from(k: JobKindDto) -> Self {
        match k {
            JobKindDto::Assessment => Self::Assessment,
            JobKindDto::Sweep => Self::Sweep,
            JobKindDto::SiteBuild => Self::SiteBuild,
            JobKindDto::VehicleFit => Self::VehicleFit,
        }
    }
}

/// Filters and paging of `GET /v1/jobs`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct Paging {
    /// Only jobs of this kind.
    pub kind: Option<JobKindDto>,
    /// Only jobs in this state.
    pub status: Option<JobState>,
    /// Jobs per page, 1..=100. Default 20.
    #[param(minimum = 1, maximum = 100)]
    pub limit: Option<usize>,
    /// Jobs to skip. Default 0.
    #[param(minimum = 0, maximum = 1000000000)]
    pub offset: Option<usize>,
}

fn rfc3339(ms: i64) -> String {
    let t = std::time::UNIX_EPOCH + std::time::Duration::from_millis(ms.max(0) as u64);
    humantime::format_rfc3339_millis(t).to_string()
}

pub(super) fn stored_status(
    job: &JobRecord,
    progress: f64,
    callback: Option<&CallbackRecord>,
) -> JobStatusDto {
    let progress = if job.status == JobStatus::Successful {
        1.0
    } else {
        progress
    };
    JobStatusDto {
        id: job.id.clone(),
        kind: job.kind.into(),
        status: job.status.into(),
        progress,
        created_at: rfc3339(job.created_at_ms),
        started_at: job.started_at_ms.map(rfc3339),
        finished_at: job.finished_at_ms.map(rfc3339),
        attempts: job.attempts,
        error: job.error.as_deref().map(public_error),
        callback: callback.map(CallbackDto::from),
        links: JobLinks {
            self_: format!("/v1/jobs/{}", job.id),
            result: format!("/v1/jobs/{}/result", job.id),
        },
    }
}

/// The body of a successful job: what `POST /v1/assessments` returns for an assessment job,
/// the sweep's result for a sweep, the built site's figures for a site build, the fitted
/// vehicle's for a vehicle fit; `kind` says which (the job's kind).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
#[schema(discriminator(property_name = "kind", mapping(
    ("assessment" = "#/components/schemas/AssessmentResponse"),
    ("sweep" = "#/components/schemas/SweepResult"),
    ("site_build" = "#/components/schemas/SiteBuildResult"),
    ("vehicle_fit" = "#/components/schemas/VehicleFitResult"),
)))]
pub enum JobResult {
    Assessment(AssessmentResponse),
    Sweep(crate::sweep::SweepResult),
    SiteBuild(crate::site_build::SiteBuildResult),
    VehicleFit(crate::vehicle_upload::VehicleFitResult),
}

/// A PNG image (schema only: the body is the bytes).
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
#[expect(dead_code, reason = "an OpenAPI schema, never built")]
pub struct PngImage(Vec<u8>);

/// A sweep's map as an RFC 7946 FeatureCollection in WGS84 (`[lon, lat]` degrees, 7
/// decimals): a Point per goal (`properties.kind` `goal`), a LineString of each planned round
/// trip with its goal's CVaR (`planned_path`), a Point for the take-off (`takeoff`), and a
/// MultiPolygon of the area within the risk limit (`coverage_contour`: exterior rings
/// counterclockwise, holes clockwise). Schema only: `sweep::sweep_geojson` writes it.
#[derive(Serialize, ToSchema)]
pub struct GeoJson {
    #[serde(rename = "type")]
    collection: GeoJsonCollectionType,
    features: Vec<GeoJsonFeature>,
}

#[derive(Serialize, ToSchema)]
#[expect(dead_code, reason = "an OpenAPI schema, never built")]
enum GeoJsonCollectionType {
    FeatureCollection,
}

/// One feature of a sweep's map.
#[derive(Serialize, ToSchema)]
pub struct GeoJsonFeature {
    #[serde(rename = "type")]
    feature: GeoJsonFeatureType,
    /// Unique in the collection: `goal-INDEX`, `path-INDEX`, `takeoff`, `coverage_contour`.
    id: String,
    geometry: GeoJsonGeometry,
    properties: GeoJsonProperties,
}

#[derive(Serialize, ToSchema)]
#[expect(dead_code, reason = "an OpenAPI schema, never built")]
enum GeoJsonFeatureType {
    Feature,
}

/// A Point (`[lon, lat]`), a LineString (positions) or a MultiPolygon (polygons of rings of
/// positions).
#[derive(Serialize, ToSchema)]
pub struct GeoJsonGeometry {
    #[serde(rename = "type")]
    geometry: GeoJsonGeometryType,
    /// Numbers for a Point, positions for a LineString, nested arrays of positions for a
    /// MultiPolygon.
    coordinates: Vec<serde_json::Value>,
}

#[derive(Serialize, ToSchema)]
#[expect(dead_code, reason = "an OpenAPI schema, never built")]
enum GeoJsonGeometryType {
    Point,
    LineString,
    MultiPolygon,
}

/// What a feature is, and its figures (each kind has its own; the others are absent).
#[derive(Serialize, ToSchema)]
pub struct GeoJsonProperties {
    kind: GeoJsonFeatureKind,
    /// A goal's (or its path's) index in the sweep's `goals`.
    index: Option<usize>,
    /// A goal's status (`GoalStatus`).
    status: Option<String>,
    /// A goal's CVaR, on its point and its path (absent where it was not assessed).
    cvar: Option<f64>,
    mean_energy_kj: Option<f64>,
    failed_runs: Option<u64>,
    runs: Option<u64>,
    /// Whether a goal's CVaR is within the risk limit.
    covered: Option<bool>,
    /// A planned path's round-trip length, m.
    route_length_m: Option<f64>,
    /// The contour's risk limit, its area and the sweep's coverage, km².
    risk_limit: Option<f64>,
    contour_area_km2: Option<f64>,
    coverage_km2: Option<f64>,
}

#[derive(Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[expect(dead_code, reason = "an OpenAPI schema, never built")]
enum GeoJsonFeatureKind {
    Goal,
    PlannedPath,
    Takeoff,
    CoverageContour,
}

/// Representations of a job's result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum ResultFormat {
    Json,
    Geojson,
    Png,
}

impl ResultFormat {
    pub(super) fn media_type(self) -> &'static str {
        match self {
            ResultFormat::Json => "application/json",
            ResultFormat::Geojson => "application/geo+json",
            ResultFormat::Png => "image/png",
        }
    }

    /// The best of the three for an `Accept` header (q-values honoured; JSON when nothing
    /// matches or the header is absent).
    pub(super) fn from_accept(accept: Option<&str>) -> Self {
        let Some(accept) = accept else {
            return ResultFormat::Json;
        };
        let mut best = (ResultFormat::Json, -1.0f64);
        for range in accept.split(',') {
            let mut parts = range.split(';').map(str::trim);
            let media = parts.next().unwrap_or("").to_ascii_lowercase();
            let q = parts
                .find_map(|p| p.strip_prefix("q="))
                .and_then(|q| q.parse::<f64>().ok())
                .unwrap_or(1.0);
            let format = match media.as_str() {
                "application/json" | "application/*" | "*/*" => ResultFormat::Json,
                "application/geo+json" => ResultFormat::Geojson,
                "image/png" | "image/*" => ResultFormat::Png,
                _ => continue,
            };
            if q > best.1 {
                best = (format, q);
            }
        }
        best.0
    }
}

/// Format of `GET /v1/jobs/{id}/result`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ResultQuery {
    /// `json`, `geojson` or `png` (sweeps only for the last two). Overrides `Accept`.
    pub format: Option<ResultFormat>,
}

/// A stored failure as clients see it: the stored [`JobError`], or a plain reason the store
/// wrote itself (such as the lost-attempts limit).
pub(super) fn public_error(stored: &str) -> JobErrorDto {
    let e = serde_json::from_str(stored).unwrap_or_else(|_| JobError {
        title: "failed".into(),
        detail: stored.into(),
    });
    JobErrorDto {
        title: e.title,
        detail: e.detail,
    }
}

#[cfg(test)]
mod tests {
    use super::ResultFormat;

    #[test]
    fn accept_picks_the_preferred_supported_format() {
        let f = ResultFormat::from_accept;
        assert_eq!(f(None), ResultFormat::Json);
        assert_eq!(f(Some("image/png")), ResultFormat::Png);
        assert_eq!(
            f(Some("application/geo+json, */*;q=0.1")),
            ResultFormat::Geojson
        );
        assert_eq!(
            f(Some("image/png;q=0.5, application/json")),
            ResultFormat::Json
        );
        assert_eq!(f(Some("text/html")), ResultFormat::Json);
    }
}
