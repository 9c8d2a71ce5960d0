//! `POST /v1/sweeps`: coverage sweeps as durable, chunked jobs.

use super::AppState;
use super::extract::ApiJson;
use super::jobs::{JobStatusDto, enqueue};
use super::problem::shared::{JsonBodyProblems, Unauthorized};
use super::problem::{ApiError, Problem};
use crate::jobs::chunk_ranges;
use crate::store::JobKind;
use crate::sweep::SweepRequest;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::Response;

/// Queue a coverage sweep.
///
/// Every field is checked first, and the goals placed (an invalid sweep never becomes a job).
/// 202 with `Location: /v1/jobs/{id}`; the status reports the share of goals done. The sweep
/// runs in chunks of goals that any worker of any replica may take, and a worker taking over
/// from one that stopped redoes only unfinished chunks. The result, at `/v1/jobs/{id}/result`, comes as JSON, GeoJSON or a PNG heatmap.
/// With an `Idempotency-Key` header a retried POST returns the first job (200).
#[utoipa::path(
    post,
    path = "/v1/sweeps",
    tag = "sweeps",
    request_body(content = SweepRequest),
    params(("Idempotency-Key" = Option<String>, Header, description = "Makes retries of this POST return the first job")),
    responses(
        (status = 202, description = "Sweep accepted", body = JobStatusDto,
         headers(("Location" = String, description = "The job's status URL"))),
        (status = 200, description = "Same Idempotency-Key and body as an earlier POST: that job", body = JobStatusDto),
        JsonBodyProblems,
        Unauthorized,
        (status = 422, description = "Invalid sweep, more runs than `sweep_max_runs`, or Idempotency-Key reused with another body", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "Queue full; retry later", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn create_sweep(
    State(state): State<AppState>,
    headers: HeaderMap,
    axum::Extension(caller): axum::Extension<super::auth::Caller>,
    ApiJson(req): ApiJson<SweepRequest>,
) -> Result<Response, ApiError> {
    let (req, plan) = super::off_runtime(&state, req, |r, ctx| r.plan(ctx)).await?;
    let goals = plan?.goals.len();
    super::budgets::sweep(&state.config, goals, req.runs_per_goal)?;
    let callback = req.callback_url.as_deref();
    enqueue(
        &state,
        &headers,
        &caller,
        JobKind::Sweep,
        &req,
        callback,
        chunk_ranges(goals),
    )
    .await
}
