//! `POST /v1/assessments` (synchronous) and `POST /v1/assessment-jobs` (durable job).

use super::AppState;
use super::extract::ApiJson;
use super::jobs::{JobStatusDto, enqueue};
use super::problem::shared::{JsonBodyProblems, Unauthorized};
use super::problem::{ApiError, Problem};
use crate::assess::dto::{AssessmentRequest, AssessmentResponse};
use crate::assess::{
    FieldError, UseCaseError, simulated_flight_hours, typical_flight_hours, validate_request,
};
use crate::jobs::{CancelOnDrop, Lane};
use crate::store::JobKind;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::Response;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The share of the request timeout a synchronous request's typical computing may take: the
/// rest is room for a busier moment than the one measured.
const SYNC_SHARE_OF_TIMEOUT: f64 = 0.5;

/// Why a synchronous request would not finish in time here, `None` when it would: at `cost` wall
/// seconds per simulated flight-second, its typical flight (`typical_h`, each what-if search at
/// its typical evaluations) must take at most [`SYNC_SHARE_OF_TIMEOUT`] of the timeout, and its
/// most (`budget_h`, every search at its budget) at most the whole timeout.
fn sync_refusal(cost: f64, typical_h: f64, budget_h: f64, timeout_s: f64) -> Option<String> {
    let (typical_s, most_s) = (typical_h * 3600.0 * cost, budget_h * 3600.0 * cost);
    let measured = format!(
        "{:.2} us per simulated flight-second, measured here",
        cost * 1e6
    );
    let allowed_s = SYNC_SHARE_OF_TIMEOUT * timeout_s;
    if typical_s > allowed_s {
        Some(format!(
            "about {typical_s:.0} s of computing on this server ({measured}, for {typical_h:.1} h of simulated flight), more than {allowed_s:.0} s of the {timeout_s} s request timeout"
        ))
    } else if most_s > timeout_s {
        Some(format!(
            "up to {most_s:.0} s of computing on this server ({measured}, for the {budget_h:.1} h of simulated flight its what-if searches may take), more than the {timeout_s} s request timeout"
        ))
    } else {
        None
    }
}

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
    let runs: usize = valid.iter().map(|v| v.budget_runs()).sum();
    if runs > state.config.sync_max_runs {
        return Err(ApiError::TooLargeForSync {
            detail: format!(
                "{runs} runs in total; synchronous requests take at most {}",
                state.config.sync_max_runs
            ),
        });
    }
    // Runs times route duration bounds the work, whatever the mix of runs and route lengths.
    let flight_hours = simulated_flight_hours(&valid);
    if flight_hours > state.config.sync_max_flight_hours {
        return Err(ApiError::TooLargeForSync {
            detail: format!(
                "{flight_hours:.0} h of simulated flight in total; synchronous requests take at most {} h",
                state.config.sync_max_flight_hours
            ),
        });
    }
    // What it would take here, at the cost per simulated flight-second measured on this
    // server: a request that cannot finish in time is sent to the jobs now, not after timing out.
    if let Some(detail) = sync_refusal(
        state.engine.flight_cost.get(),
        typical_flight_hours(&valid),
        flight_hours,
        state.config.request_timeout_s,
    ) {
        return Err(ApiError::TooLargeForSync { detail });
    }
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
    metrics::counter!("flightrisk_mc_runs_total").increment(runs as u64);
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
    let flight_hours = simulated_flight_hours(&valid?);
    if flight_hours > state.config.job_max_flight_hours {
        return Err(UseCaseError::Invalid(vec![FieldError {
            field: "routes".into(),
            detail: format!(
                "{flight_hours:.0} h of simulated flight in total (runs x route duration); a job takes at most {} h",
                state.config.job_max_flight_hours
            ),
        }])
        .into());
    }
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

#[cfg(test)]
mod tests {
    use super::sync_refusal;

    /// The typical flight must fit in half the timeout and the budget's most in all of it.
    #[test]
    fn a_synchronous_request_is_refused_when_its_typical_or_its_most_does_not_fit() {
        // 10 ms per flight-second: an hour of flight is 36 s.
        let cost = 1e-2;
        assert_eq!(sync_refusal(cost, 0.2, 0.8, 30.0), None); // 7.2 s and 28.8 s
        let typical = sync_refusal(cost, 0.5, 0.5, 30.0).unwrap(); // 18 s > 15 s
        assert!(
            typical.starts_with("about 18 s") && typical.contains("more than 15 s"),
            "{typical}"
        );
        let most = sync_refusal(cost, 0.2, 0.9, 30.0).unwrap(); // 32.4 s > 30 s
        assert!(
            most.starts_with("up to 32 s") && most.contains("what-if"),
            "{most}"
        );
        // Before anything is measured every request fits.
        assert_eq!(sync_refusal(0.0, 1e9, 1e9, 30.0), None);
    }
}
