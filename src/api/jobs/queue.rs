//! Storing a validated request as a job: the one place every job-creating endpoint ends in.

use super::super::AppState;
use super::super::problem::ApiError;
use super::status_with_callback;
use crate::api::auth::Caller;
use crate::store::{Insert, JobKind, NewJob};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// Stores a validated request as a job of `kind` (with its chunks and its webhook) and answers
/// 202 with `Location`, or, for a retry with the same `Idempotency-Key` and body, 200 with the
/// first job.
pub(in crate::api) async fn enqueue<T: Serialize>(
    state: &AppState,
    headers: &HeaderMap,
    caller: &Caller,
    kind: JobKind,
    req: &T,
    callback_url: Option<&str>,
    chunks: Vec<std::ops::Range<usize>>,
) -> Result<Response, ApiError> {
    if let Some(url) = callback_url {
        state.config.webhooks.check(url).map_err(|detail| {
            ApiError::Invalid(vec![crate::assess::FieldError {
                field: "callback_url".into(),
                detail,
            }])
        })?;
    }
    let key = match headers.get("idempotency-key") {
        Some(v) => Some(
            v.to_str()
                .ok()
                .filter(|k| !k.is_empty() && k.len() <= 255)
                .ok_or(ApiError::MalformedBody {
                    field: "Idempotency-Key".into(),
                    detail: "must be 1 to 255 visible ASCII characters".into(),
                })?
                .to_string(),
        ),
        None => None,
    };
    let body = serde_json::to_string(req).map_err(|e| ApiError::Internal(e.to_string()))?;
    let id = uuid::Uuid::new_v4().simple().to_string();
    let max_queued = match kind {
        JobKind::SiteBuild => state.config.max_queued_site_builds,
        JobKind::VehicleFit => state.config.max_queued_vehicle_fits,
        JobKind::Assessment | JobKind::Sweep => state.config.max_queued_jobs,
    };
    let outcome = state
        .store
        .insert(NewJob {
            id,
            kind,
            request: body,
            idempotency_key: key,
            tenant: caller.tenant().map(String::from),
            max_waiting: max_queued,
            chunks,
            callback_url: callback_url.map(str::to_owned),
            payload_version: crate::store::PAYLOAD_VERSION,
        })
        .await?;
    let (job, status) = match outcome {
        Insert::QueueFull { waiting } => {
            return Err(ApiError::TooManyRequests {
                retry_after_s: 5,
                detail: format!("{waiting} {kind} jobs are waiting; retry later"),
            });
        }
        Insert::KeyConflict => return Err(ApiError::IdempotencyMismatch),
        Insert::Existing(job) => (job, StatusCode::OK),
        Insert::Created(job) => {
            state.runner.notify(kind);
            tracing::info!(job_id = %job.id, %kind, "job accepted");
            (job, StatusCode::ACCEPTED)
        }
    };
    let location = format!("/v1/jobs/{}", job.id);
    let body = status_with_callback(state, &job).await?;
    let mut resp = (status, body).into_response();
    if let Ok(v) = HeaderValue::from_str(&location) {
        resp.headers_mut().insert(header::LOCATION, v);
    }
    Ok(resp)
}
