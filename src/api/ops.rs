//! Operations endpoints: liveness, readiness, Prometheus metrics, and the request metrics layer.

use super::AppState;
use super::problem::shared::Unauthorized;
use super::problem::{ApiError, Problem};
use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderValue, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use utoipa::ToSchema;

/// The process-wide Prometheus recorder (a recorder can be installed once per process).
pub fn prometheus() -> &'static PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE.get_or_init(|| {
        let recorder = PrometheusBuilder::new()
            .set_buckets(&[
                0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0,
                300.0,
            ])
            .expect("static buckets")
            // A job runs for up to hours (a site build takes half an hour): buckets to 4 h.
            .set_buckets_for_metric(
                Matcher::Full("flightrisk_job_seconds".into()),
                &[
                    0.1, 0.5, 1.0, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1200.0, 1800.0,
                    3600.0, 7200.0, 14400.0,
                ],
            )
            .expect("static buckets")
            .build_recorder();
        let handle = recorder.handle();
        if metrics::set_global_recorder(recorder).is_err() {
            tracing::warn!("a metrics recorder was already installed; /metrics will be empty");
        }
        describe_metrics();
        handle
    })
}

/// Every metric's `# HELP` text, which Prometheus tooling (`promtool check metrics`) requires.
fn describe_metrics() {
    use metrics::{describe_counter, describe_gauge, describe_histogram};
    describe_counter!(
        "flightrisk_http_requests_total",
        "HTTP requests answered, by method, route and status"
    );
    describe_histogram!(
        "flightrisk_http_request_seconds",
        "Time to answer an HTTP request, s, by method and route"
    );
    describe_gauge!(
        "flightrisk_http_requests_in_flight",
        "HTTP requests being answered now"
    );
    describe_counter!(
        "flightrisk_connections_rejected_total",
        "Connections refused past the connection cap"
    );
    describe_gauge!(
        "flightrisk_sync_assessments_in_flight",
        "Synchronous assessments running now"
    );
    describe_histogram!(
        "flightrisk_assessment_seconds",
        "Wall time of an assessment, s"
    );
    describe_counter!("flightrisk_mc_runs_total", "Monte Carlo runs simulated");
    describe_counter!("flightrisk_sweep_goals_total", "Sweep goals assessed");
    describe_gauge!("flightrisk_jobs", "Jobs in the store, by status");
    describe_gauge!("flightrisk_job_queue_depth", "Jobs waiting to run, by kind");
    describe_counter!(
        "flightrisk_job_outcomes_total",
        "Jobs ended, by kind and outcome (successful, failed_invalid, failed_engine, failed_crash_loop, dismissed, requeued_shutdown, requeued_store_busy, finished_elsewhere)"
    );
    describe_histogram!(
        "flightrisk_job_seconds",
        "Wall time of a job's attempt, s, by kind and outcome"
    );
    describe_histogram!(
        "flightrisk_job_attempt",
        "The attempt a job ended on, by kind"
    );
    describe_counter!(
        "flightrisk_webhook_attempts_total",
        "Job webhook POSTs, by outcome (delivered, retry, failed: given up)"
    );
}

/// Liveness and readiness body.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"status": "ok"}))]
pub struct Health {
    /// `ok`.
    pub status: String,
}

/// The process is up.
#[utoipa::path(
    get,
    path = "/healthz",
    tag = "operations",
    responses(
        (status = 200, body = Health),
        (status = 414, description = "The URI is longer than `max_uri_bytes`", body = Problem, content_type = "application/problem+json"),
    ),
    security(())
)]
pub async fn healthz() -> axum::Json<Health> {
    axum::Json(Health {
        status: "ok".into(),
    })
}

/// The model and wind fields are loaded and the job store answers.
#[utoipa::path(
    get,
    path = "/readyz",
    tag = "operations",
    responses(
        (status = 200, body = Health),
        (status = 414, description = "The URI is longer than `max_uri_bytes`", body = Problem, content_type = "application/problem+json"),
        (status = 503, body = Problem, content_type = "application/problem+json"),
    ),
    security(())
)]
pub async fn readyz(State(state): State<AppState>) -> Result<axum::Json<Health>, ApiError> {
    if state
        .shutting_down
        .load(std::sync::atomic::Ordering::Relaxed)
    {
        return Err(ApiError::Unavailable("shutting down".into()));
    }
    state
        .store
        .ping()
        .await
        .map_err(|e| ApiError::Unavailable(format!("job store: {e}")))?;
    Ok(axum::Json(Health {
        status: "ok".into(),
    }))
}

/// Prometheus text exposition: request counts and latency, Monte Carlo runs, assessment
/// durations, queue depth, jobs by state, synchronous slots in use.
#[utoipa::path(
    get,
    path = "/metrics",
    tag = "operations",
    responses(
        (status = 200, description = "Prometheus text format", body = String, content_type = "text/plain"),
        Unauthorized,
    ),
    security(("bearer" = []), ())
)]
pub async fn metrics_text(State(state): State<AppState>) -> Result<Response, ApiError> {
    let counts = state.store.count_by_kind_and_status().await?;
    for &status in crate::store::JobStatus::ALL {
        let n: usize = counts.iter().filter(|c| c.1 == status).map(|c| c.2).sum();
        metrics::gauge!("flightrisk_jobs", "state" => status.as_str()).set(n as f64);
    }
    // Each kind waits in a queue of its own (`max_queued_jobs`, `max_queued_site_builds`).
    for (kind, status, n) in &counts {
        if *status == crate::store::JobStatus::Accepted {
            metrics::gauge!("flightrisk_job_queue_depth", "kind" => kind.as_str()).set(*n as f64);
        }
    }
    let in_use = state.config.max_concurrent_sync - state.sync_slots.available_permits();
    metrics::gauge!("flightrisk_sync_assessments_in_flight").set(in_use as f64);
    // This scrape is one of them.
    let requests = state.requests_in_flight.load(Ordering::Relaxed);
    metrics::gauge!("flightrisk_http_requests_in_flight").set(requests as f64);
    let handle = prometheus();
    handle.run_upkeep();
    Ok((
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("text/plain; version=0.0.4"),
        )],
        handle.render(),
    )
        .into_response())
}

/// Counts and times every request by method, route template and status, and counts the
/// requests in flight (from the head's arrival, so a body still being read counts).
pub async fn track(
    State(in_flight): State<Arc<AtomicUsize>>,
    req: Request,
    next: Next,
) -> Response {
    in_flight.fetch_add(1, Ordering::Relaxed);
    let _done = InFlight(in_flight);
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_string(), |p| p.as_str().to_string());
    let method = req.method().to_string();
    let started = std::time::Instant::now();
    let resp = next.run(req).await;
    let status = resp.status().as_u16().to_string();
    metrics::counter!("flightrisk_http_requests_total", "method" => method.clone(), "route" => route.clone(), "status" => status)
        .increment(1);
    metrics::histogram!("flightrisk_http_request_seconds", "method" => method, "route" => route)
        .record(started.elapsed().as_secs_f64());
    resp
}

/// Counts a request out of [`AppState::requests_in_flight`] when it ends, however it ends (a
/// client that goes away drops the handler).
struct InFlight(Arc<AtomicUsize>);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}
