//! `/v1/jobs`: status, result, cancel, list. The wire types are in [`dto`]; storing a new job,
//! which every job-creating endpoint ends in, in [`queue`].

mod dto;
mod queue;

pub use dto::*;
pub(in crate::api) use queue::enqueue;

use super::AppState;
use super::auth::Caller;
use super::problem::shared::Unauthorized;
use super::problem::{ApiError, Problem};
use crate::store::{CallbackRecord, JobKind, JobRecord, JobStatus};
use axum::extract::rejection::PathRejection;
use axum::extract::{Extension, Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::{IntoResponse, Response};

/// The status body of a stored job (live progress where it runs in this process) with its
/// webhook.
pub fn job_status(
    state: &AppState,
    job: &JobRecord,
    callback: Option<&CallbackRecord>,
) -> JobStatusDto {
    let progress = match job.status {
        JobStatus::Running => state.runner.live_progress(&job.id).unwrap_or(job.progress),
        _ => job.progress,
    };
    stored_status(job, progress, callback)
}

/// The webhook of job `id`, if it has one.
async fn callback_of(state: &AppState, id: &str) -> Result<Option<CallbackRecord>, ApiError> {
    Ok(state.store.callbacks(vec![id.to_owned()]).await?.pop())
}

/// Job `id` if `caller` may see it: another tenant's job is a 404 like a missing one.
async fn load(state: &AppState, id: String, caller: &Caller) -> Result<JobRecord, ApiError> {
    state
        .store
        .get(&id)
        .await?
        .filter(|job| caller.sees(job.tenant.as_deref()))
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
        Unauthorized,
        (status = 404, body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_job(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    id: Result<Path<String>, PathRejection>,
) -> Result<axum::Json<JobStatusDto>, ApiError> {
    let id = job_id(id)?;
    let job = load(&state, id, &caller).await?;
    status_with_callback(&state, &job).await
}

/// The status body of `job` with its webhook, read from the store.
async fn status_with_callback(
    state: &AppState,
    job: &JobRecord,
) -> Result<axum::Json<JobStatusDto>, ApiError> {
    let callback = callback_of(state, &job.id).await?;
    Ok(axum::Json(job_status(state, job, callback.as_ref())))
}

/// A finished job's result.
///
/// JSON for every job, its `kind` first (`JobResult` is a union on it). A sweep's map, as
/// GeoJSON or a PNG, has operations of its own (`/v1/jobs/{id}/map.geojson`, `.../map.png`),
/// so that a generated client returns each typed; `?format=geojson|png` and an `Accept` of
/// those types still choose them here, for clients of earlier releases.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/result",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The result", body = JobResult,
         example = json!(super::examples::example_response())),
        Unauthorized,
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Not successful (yet)", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_job_result(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    id: Result<Path<String>, PathRejection>,
    query: Result<Query<ResultQuery>, axum::extract::rejection::QueryRejection>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let id = job_id(id)?;
    let Query(query) = query.map_err(|e| ApiError::MalformedBody {
        field: "format".into(),
        detail: e.body_text(),
    })?;
    let format = query.format.unwrap_or_else(|| {
        ResultFormat::from_accept(headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()))
    });
    let mut response = job_result_as(&state, id, &caller, format).await?;
    // The representation follows Accept (where ?format does not choose it): caches must key
    // on it.
    response
        .headers_mut()
        .insert(header::VARY, HeaderValue::from_static("accept"));
    Ok(response)
}

/// A finished sweep's map as GeoJSON: a point per goal with its CVaR, the take-off, and the
/// area within the risk limit (WGS84; sweeps on a geo-referenced site).
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/map.geojson",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The sweep's map", body = GeoJson, content_type = "application/geo+json"),
        Unauthorized,
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 406, description = "Not a sweep, or its site has no geo reference", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Not successful (yet)", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_job_map_geojson(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    id: Result<Path<String>, PathRejection>,
) -> Result<Response, ApiError> {
    job_result_as(&state, job_id(id)?, &caller, ResultFormat::Geojson).await
}

/// A finished sweep's map as a PNG heatmap of CVaR over the site, with its buildings.
#[utoipa::path(
    get,
    path = "/v1/jobs/{id}/map.png",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The sweep's map", body = PngImage, content_type = "image/png"),
        Unauthorized,
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 406, description = "Not a sweep", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Not successful (yet)", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_job_map_png(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    id: Result<Path<String>, PathRejection>,
) -> Result<Response, ApiError> {
    job_result_as(&state, job_id(id)?, &caller, ResultFormat::Png).await
}

/// A caller's successful job's result in `format`: JSON for every kind, GeoJSON and PNG for
/// sweeps.
async fn job_result_as(
    state: &AppState,
    id: String,
    caller: &Caller,
    format: ResultFormat,
) -> Result<Response, ApiError> {
    let job = load(state, id, caller).await?;
    let result = match (job.status, job.result) {
        (JobStatus::Successful, Some(result)) => result,
        (status, _) => {
            return Err(ApiError::Conflict(format!(
                "job {} is {}; a result exists only for successful jobs{}",
                job.id,
                status.as_str(),
                job.error
                    .as_deref()
                    .map(|e| format!(" ({})", public_error(e).detail))
                    .unwrap_or_default()
            )));
        }
    };
    let body = match (format, job.kind) {
        (ResultFormat::Json, kind) => with_kind(result, kind),
        (_, JobKind::Sweep) => render_sweep(state, result, format).await?,
        (_, kind) => {
            return Err(ApiError::NotAcceptable(format!(
                "{kind} results are JSON only; GeoJSON and PNG exist for sweeps"
            )));
        }
    };
    Ok((
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static(format.media_type()),
        )],
        body,
    )
        .into_response())
}

/// A stored result as served: one stored before results carried their `kind` gets it, spliced
/// in front rather than re-parsed (a sweep's result runs to megabytes).
fn with_kind(result: String, kind: JobKind) -> Vec<u8> {
    let Some(rest) = result.strip_prefix('{') else {
        return result.into_bytes();
    };
    if rest.starts_with("\"kind\":") {
        return result.into_bytes();
    }
    let comma = if rest.trim_start().starts_with('}') {
        ""
    } else {
        ","
    };
    format!("{{\"kind\":\"{}\"{comma}{rest}", kind.as_str()).into_bytes()
}

/// A stored sweep result as GeoJSON or PNG, rendered off the async runtime.
async fn render_sweep(
    state: &AppState,
    result: String,
    format: ResultFormat,
) -> Result<Vec<u8>, ApiError> {
    let sites = state.engine.ctx.sites.clone();
    tokio::task::spawn_blocking(move || {
        let r: crate::sweep::SweepResult = serde_json::from_str(&result)
            .map_err(|e| ApiError::Internal(format!("stored sweep result unreadable: {e}")))?;
        let site = sites.get(&r.site).ok_or_else(|| {
            ApiError::NotAcceptable(format!("site '{}' is no longer loaded", r.site))
        })?;
        match format {
            ResultFormat::Geojson => {
                let origin = site.geo_origin.ok_or_else(|| {
                    ApiError::NotAcceptable(format!(
                        "site '{}' has no geo reference, so no GeoJSON; use json or png",
                        r.site
                    ))
                })?;
                serde_json::to_vec(&crate::sweep::sweep_geojson(&r, &origin))
                    .map_err(|e| ApiError::Internal(e.to_string()))
            }
            _ => crate::sweep::sweep_png(&r, &site).map_err(|e| ApiError::Internal(e.to_string())),
        }
    })
    .await
    .map_err(|e| ApiError::Internal(format!("render task: {e}")))?
}

/// Dismiss a job, as OGC API - Processes does: an accepted or running job is cancelled (its runs
/// stop within a moment), a finished one's result is dropped (a built site stays installed); the
/// job stays readable with status `dismissed` until the retention purges it. Dismissing a
/// dismissed job answers it again.
#[utoipa::path(
    delete,
    path = "/v1/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job, now dismissed", body = JobStatusDto),
        Unauthorized,
        (status = 404, body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn delete_job(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
    id: Result<Path<String>, PathRejection>,
) -> Result<axum::Json<JobStatusDto>, ApiError> {
    let id = job_id(id)?;
    // Another tenant's job is not this caller's to dismiss, nor to learn of.
    let id = load(&state, id, &caller).await?.id;
    let after = state
        .store
        .dismiss(&id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no job '{id}'")))?;
    // A running one stops within a moment; its webhook, if any, says dismissed.
    state.runner.cancel(&id);
    state.runner.webhook_due();
    status_with_callback(&state, &after).await
}

/// Jobs, newest first, optionally of one kind or in one state: the caller's tenant's (every
/// tenant's for an admin key).
#[utoipa::path(
    get,
    path = "/v1/jobs",
    tag = "jobs",
    params(Paging),
    responses(
        (status = 200, body = JobList),
        (status = 400, description = "Unreadable query", body = Problem, content_type = "application/problem+json"),
        Unauthorized,
        (status = 422, description = "limit or offset out of range", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn list_jobs(
    State(state): State<AppState>,
    Extension(caller): Extension<Caller>,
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
    let (kind, status) = (
        paging.kind.map(JobKind::from),
        paging.status.map(JobStatus::from),
    );
    let filter = crate::store::JobFilter {
        kind,
        status,
        tenant: caller.listing(),
    };
    let (jobs, total) = state.store.list(&filter, limit, offset).await?;
    let filters: String = [
        kind.map(|k| format!("&kind={}", k.as_str())),
        status.map(|s| format!("&status={}", s.as_str())),
    ]
    .into_iter()
    .flatten()
    .collect();
    let next = (offset + jobs.len() < total).then(|| {
        format!(
            "/v1/jobs?limit={limit}&offset={}{filters}",
            offset + jobs.len()
        )
    });
    let callbacks = state
        .store
        .callbacks(jobs.iter().map(|j| j.id.clone()).collect())
        .await?;
    let callback = |id: &str| callbacks.iter().find(|c| c.job_id == id);
    Ok(axum::Json(JobList {
        jobs: jobs
            .iter()
            .map(|j| job_status(&state, j, callback(&j.id)))
            .collect(),
        total,
        limit,
        offset,
        next,
    }))
}

/// The `{id}` of a job path; a path that does not decode (`/v1/jobs/%ff`) is a problem+json
/// 404 like any unknown job, not axum's plain-text rejection.
fn job_id(path: Result<Path<String>, PathRejection>) -> Result<String, ApiError> {
    path.map(|Path(id)| id)
        .map_err(|_| ApiError::NotFound("no such job (the id does not decode)".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A result stored before results carried `kind` is served with it; one that has it, as
    /// stored; either way the body is the stored result's fields.
    #[test]
    fn stored_results_are_served_with_their_kind() {
        let old = with_kind(r#"{"routes":[{"seed":7}]}"#.into(), JobKind::Assessment);
        let v: serde_json::Value = serde_json::from_slice(&old).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"kind": "assessment", "routes": [{"seed": 7}]})
        );
        let new = r#"{"kind":"sweep","site":"campus"}"#;
        assert_eq!(with_kind(new.into(), JobKind::Sweep), new.as_bytes());
        let empty = with_kind("{}".into(), JobKind::SiteBuild);
        assert_eq!(empty, br#"{"kind":"site_build"}"#);
    }
}
