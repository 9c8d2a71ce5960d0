//! `POST /v1/assessments` (synchronous) and `POST /v1/assessment-jobs` (durable job).

use super::AppState;
use super::extract::ApiJson;
use super::jobs::{JobStatusDto, enqueue};
use super::problem::shared::{JsonBodyProblems, Unauthorized};
use super::problem::{ApiError, Problem};
use crate::assess::dto::{AssessmentRequest, AssessmentResponse};
use crate::assess::{FieldError, validate_request};
use crate::jobs::{CancelOnDrop, Lane};
use crate::store::JobKind;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::Response;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Assess routes now.
///
/// For requests within the synchronous budget (`sync_max_runs` runs and `sync_max_flight_hours`
/// of simulated flight in total, what-if evaluations included) whose estimated computing here
/// (that flight at the cost per simulated flight-second this server measures) fits in the
/// request timeout, and typically in half of it; others get 422 with a pointer to
/// `/v1/assessment-jobs`. When all synchronous slots are busy the answer is 429 with
/// `Retry-After`.
#[utoipa::path(
    post,
    path = "/v1/assessments",
    tag = "assessments",
    request_body(content = AssessmentRequest, examples(
        ("uniform-wind" = (summary = "An out-and-back leg in a uniform wind", value = json!(super::examples::example_request()))),
        ("delivery-mission" = (summary = "A QGroundControl plan with a go / no-go decision and its payload and wind margins", value = json!(super::examples::delivery_mission_request())))
    )),
    responses(
        (status = 200, description = "Per-route energy distribution and risk", body = AssessmentResponse,
         example = json!(super::examples::example_response())),
        JsonBodyProblems,
        Unauthorized,
        (status = 422, description = "Invalid request, or too large for a synchronous answer", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "Saturated; retry later", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Timed out or not ready", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn create_assessment(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<AssessmentRequest>,
) -> Result<axum::Json<AssessmentResponse>, ApiError> {
    if req.callback_url.is_some() {
        return Err(ApiError::Invalid(vec![FieldError {
            field: "callback_url".into(),
            detail: "only a job calls back; this endpoint answers at once (POST the body to /v1/assessment-jobs for a webhook)".into(),
        }]));
    }
    let (req, valid) = super::off_runtime(&state, req, validate_request).await?;
    let valid = valid?;
    super::budgets::sync_assessment(&state.config, &valid, state.engine.flight_cost.get())?;
    let _slot = state.sync_slots.clone().try_acquire_owned().map_err(|_| {
        ApiError::TooManyRequests {
            retry_after_s: 1,
            detail: format!(
                "{} synchronous assessments are running; retry shortly or use /v1/assessment-jobs",
                state.config.max_concurrent_sync
            ),
        }
    })?;
    let cancel = Arc::new(AtomicBool::new(false));
    let _guard = CancelOnDrop(cancel.clone());
    let timeout = crate::config::ServerConfig::duration(state.config.request_timeout_s);
    let started = std::time::Instant::now();
    let run = state.engine.assess(
        Lane::Interactive,
        Arc::new(req),
        valid,
        Arc::new(|_, _| {}),
        cancel,
    );
    let out = tokio::time::timeout(timeout, run)
        .await
        .map_err(|_| ApiError::Timeout {
            seconds: state.config.request_timeout_s,
        })??;
    state.engine.flight_cost.observe(
        started.elapsed().as_secs_f64(),
        crate::assess::flight_seconds_flown(&out),
    );
    metrics::counter!("flightrisk_mc_runs_total")
        .increment(out.routes.iter().map(|r| r.runs).sum());
    metrics::histogram!("flightrisk_assessment_seconds", "mode" => "sync")
        .record(started.elapsed().as_secs_f64());
    Ok(axum::Json(out))
}

/// Queue an assessment as a durable job.
///
/// The request is validated first (an invalid one never becomes a job). 202 with
/// `Location: /v1/jobs/{id}`. With an `Idempotency-Key` header a retried POST returns the first
/// job (200) instead of creating a second one; the same key with a different body is a 422.
#[utoipa::path(
    post,
    path = "/v1/assessment-jobs",
    tag = "jobs",
    request_body(content = AssessmentRequest, examples(
        ("uniform-wind" = (summary = "An out-and-back leg in a uniform wind", value = json!(super::examples::example_request()))),
        ("delivery-mission" = (summary = "A QGroundControl plan with a go / no-go decision and its payload and wind margins", value = json!(super::examples::delivery_mission_request())))
    )),
    params(("Idempotency-Key" = Option<String>, Header, description = "Makes retries of this POST return the first job")),
    responses(
        (status = 202, description = "Job accepted", body = JobStatusDto,
         headers(("Location" = String, description = "The job's status URL"))),
        (status = 200, description = "Same Idempotency-Key and body as an earlier POST: that job", body = JobStatusDto),
        JsonBodyProblems,
        Unauthorized,
        (status = 422, description = "Invalid request, or Idempotency-Key reused with another body", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "Queue full; retry later", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn create_assessment_job(
    State(state): State<AppState>,
    headers: HeaderMap,
    axum::Extension(caller): axum::Extension<super::auth::Caller>,
    ApiJson(req): ApiJson<AssessmentRequest>,
) -> Result<Response, ApiError> {
    let (req, valid) = super::off_runtime(&state, req, validate_request).await?;
    super::budgets::assessment_job(&state.config, &valid?)?;
    let callback = req.callback_url.clone();
    enqueue(
        &state,
        &headers,
        &caller,
        JobKind::Assessment,
        &req,
        callback.as_deref(),
        Vec::new(),
    )
    .await
}
