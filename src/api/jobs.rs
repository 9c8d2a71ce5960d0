//! `/v1/jobs`: status, result, cancel, list.

use super::AppState;
use super::problem::{ApiError, Problem};
use crate::assess::dto::AssessmentResponse;
use crate::jobs::JobError;
use crate::store::{JobRecord, JobStatus};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Where a job stands.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "id": "6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f", "kind": "assessment", "status": "running",
    "progress": 0.42, "created_at": "2026-12-13T16:00:00.000Z",
    "started_at": "2026-12-13T16:00:00.120Z", "finished_at": null, "attempts": 1,
    "links": {"self": "/v1/jobs/6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f",
              "result": "/v1/jobs/6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f/result"}
}))]
pub struct JobStatusDto {
    pub id: String,
    /// Job kind, e.g. `assessment`.
    pub kind: String,
    pub status: JobStatus,
    /// Fraction of Monte Carlo runs done, 0..1.
    pub progress: f64,
    /// RFC 3339, UTC.
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// Times a worker started the job (above 1 after a restart re-ran it).
    pub attempts: i64,
    /// Why it failed, when it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<JobError>,
    pub links: JobLinks,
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
    "jobs": [{
        "id": "6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f", "kind": "assessment", "status": "successful",
        "progress": 1.0, "created_at": "2026-12-13T16:00:00.000Z",
        "started_at": "2026-12-13T16:00:00.120Z", "finished_at": "2026-12-13T16:00:00.480Z",
        "attempts": 1,
        "links": {"self": "/v1/jobs/6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f",
                  "result": "/v1/jobs/6f1c0d1e8a0b4c6e9d2f3a4b5c6d7e8f/result"}
    }],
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

/// Paging of `GET /v1/jobs`.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct Paging {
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

/// The status body of a stored job (live progress where it runs in this process).
pub fn job_status(state: &AppState, job: &JobRecord) -> JobStatusDto {
    let progress = match job.status {
        JobStatus::Running => state.runner.live_progress(&job.id).unwrap_or(job.progress),
        JobStatus::Successful => 1.0,
        _ => job.progress,
    };
    JobStatusDto {
        id: job.id.clone(),
        kind: job.kind.clone(),
        status: job.status,
        progress,
        created_at: rfc3339(job.created_at_ms),
        started_at: job.started_at_ms.map(rfc3339),
        finished_at: job.finished_at_ms.map(rfc3339),
        attempts: job.attempts,
        error: job.error.as_deref().map(|e| {
            serde_json::from_str(e).unwrap_or(JobError {
                title: "failed".into(),
                detail: e.into(),
            })
        }),
        links: JobLinks {
            self_: format!("/v1/jobs/{}", job.id),
            result: format!("/v1/jobs/{}/result", job.id),
        },
    }
}

async fn load(state: &AppState, id: String) -> Result<JobRecord, ApiError> {
    let key = id.clone();
    state
        .store
        .call(move |s| s.get(&key))
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no job '{id}'")))
}

/// A job's status.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, body = JobStatusDto),
        (status = 401, body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<axum::Json<JobStatusDto>, ApiError> {
    let job = load(&state, id).await?;
    Ok(axum::Json(job_status(&state, &job)))
}

/// A finished job's result: for an assessment job, the body `POST /v1/assessments` returns.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/result",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, body = AssessmentResponse, example = json!(super::openapi::example_response())),
        (status = 401, body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Not successful (yet)", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_job_result(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = load(&state, id).await?;
    match (job.status, job.result) {
        (JobStatus::Successful, Some(result)) => Ok((
            [(
                header::CONTENT_TYPE,
                HeaderValue::from_static("application/json"),
            )],
            result,
        )
            .into_response()),
        (status, _) => Err(ApiError::Conflict(format!(
            "job {} is {}; a result exists only for successful jobs{}",
            job.id,
            status.as_str(),
            job.error
                .map(|e| format!(" (error: {e})"))
                .unwrap_or_default()
        ))),
    }
}

/// Cancel (dismiss) an accepted or running job.
#[utoipa::path(
    delete,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job, now dismissed", body = JobStatusDto),
        (status = 401, body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Already finished", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn delete_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<axum::Json<JobStatusDto>, ApiError> {
    let before = load(&state, id.clone()).await?;
    if before.status.is_final() {
        return Err(ApiError::Conflict(format!(
            "job {id} is already {}",
            before.status.as_str()
        )));
    }
    let key = id.clone();
    let after = state
        .store
        .call(move |s| s.dismiss(&key))
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no job '{id}'")))?;
    state.runner.cancel(&id);
    if after.status != JobStatus::Dismissed {
        return Err(ApiError::Conflict(format!(
            "job {id} finished as {} before it could be cancelled",
            after.status.as_str()
        )));
    }
    Ok(axum::Json(job_status(&state, &after)))
}

/// Jobs, newest first.
#[utoipa::path(
    get,
    path = "/v1/jobs",
    tag = "jobs",
    params(Paging),
    responses(
        (status = 200, body = JobList),
        (status = 400, description = "Unreadable query", body = Problem, content_type = "application/problem+json"),
        (status = 401, body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "limit or offset out of range", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn list_jobs(
    State(state): State<AppState>,
    paging: Result<Query<Paging>, axum::extract::rejection::QueryRejection>,
) -> Result<axum::Json<JobList>, ApiError> {
    let Query(paging) = paging.map_err(|e| ApiError::MalformedBody {
        field: "query".into(),
        detail: e.body_text(),
    })?;
    let limit = paging.limit.unwrap_or(20);
    if !(1..=100).contains(&limit) {
        return Err(ApiError::Invalid(vec![crate::assess::FieldError {
            field: "limit".into(),
            detail: format!("{limit} must be in [1, 100]"),
        }]));
    }
    let offset = paging.offset.unwrap_or(0);
    if offset > 1_000_000_000 {
        return Err(ApiError::Invalid(vec![crate::assess::FieldError {
            field: "offset".into(),
            detail: format!("{offset} must be at most 1000000000"),
        }]));
    }
    let (jobs, total) = state.store.call(move |s| s.list(limit, offset)).await?;
    let next = (offset + jobs.len() < total)
        .then(|| format!("/v1/jobs?limit={limit}&offset={}", offset + jobs.len()));
    Ok(axum::Json(JobList {
        jobs: jobs.iter().map(|j| job_status(&state, j)).collect(),
        total,
        limit,
        offset,
        next,
    }))
}
