//! The HTTP API: shared state, the router, and the server's lifecycle. Handlers are thin: they
//! map DTOs to the domain (`assess`), the job store and the runner, and errors to problem+json.

mod assessments;
mod auth;
mod budgets;
mod caching;
pub mod contract;
mod examples;
mod extract;
mod jobs;
pub mod listener;
mod models;
pub mod openapi;
mod ops;
pub mod problem;
mod sites;
mod sweeps;
mod vehicles;

pub use auth::ApiKeys;
pub use ops::prometheus;

use crate::config::ServerConfig;
use crate::jobs::{Engine, JobRunner};
use crate::store::JobStore;
use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderName, HeaderValue, Method, Request};
use axum::routing::get;
use problem::ApiError;
use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::request_id::{
    MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer,
};
use tower_http::trace::{DefaultOnResponse, TraceLayer};
use utoipa_swagger_ui::SwaggerUi;

/// What every handler shares; cheap to clone.
#[derive(Clone)]
pub struct AppState {
    pub engine: Engine,
    pub store: JobStore,
    pub runner: Arc<JobRunner>,
    pub config: Arc<ServerConfig>,
    /// Permits for synchronous assessments in flight; none left means 429.
    pub sync_slots: Arc<tokio::sync::Semaphore>,
    /// Permits for checking `POST /v1/sites` bodies (`sites::SITE_CHECK_SLOTS`), so that
    /// buildings files never hold more cores than that.
    pub site_checks: Arc<tokio::sync::Semaphore>,
    /// Requests this process is answering now, for `/metrics`.
    pub requests_in_flight: Arc<std::sync::atomic::AtomicUsize>,
    /// The loaded model's manifest, for `GET /v1/models`.
    pub model_manifest: Arc<serde_json::Value>,
    pub shutting_down: Arc<AtomicBool>,
}

const REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// Request ids: the process start time and a counter, unique and sortable.
#[derive(Clone)]
struct NextRequestId {
    prefix: String,
    counter: Arc<AtomicU64>,
}

impl MakeRequestId for NextRequestId {
    fn make_request_id<B>(&mut self, _: &Request<B>) -> Option<RequestId> {
        let n = self.counter.fetch_add(1, Ordering::Relaxed);
        HeaderValue::from_str(&format!("{}-{n}", self.prefix))
            .ok()
            .map(RequestId::new)
    }
}

/// Runs CPU-bound request work on `req` (validation: geometry against every building, sweep
/// planning checks) on tokio's blocking pool, so the async workers keep answering `/healthz` and
/// other requests meanwhile; the request comes back with the outcome.
pub(crate) async fn off_runtime<R: Send + 'static, T: Send + 'static>(
    state: &AppState,
    req: R,
    work: impl FnOnce(&R, &crate::assess::AssessContext) -> T + Send + 'static,
) -> Result<(R, T), problem::ApiError> {
    let ctx = state.engine.ctx.clone();
    tokio::task::spawn_blocking(move || {
        let out = work(&req, &ctx);
        (req, out)
    })
    .await
    .map_err(|e| problem::ApiError::Internal(format!("validation task failed: {e}")))
}

/// The CORS layer for `origins` (checked at start-up: each is `*` or an origin as browsers send
/// it, so none is dropped here).
fn cors(origins: &[String]) -> CorsLayer {
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        AllowOrigin::list(origins.iter().filter_map(|o| HeaderValue::from_str(o).ok()))
    };
    CorsLayer::new()
        .allow_origin(allow)
        .allow_methods([Method::GET, Method::POST, Method::DELETE])
        .allow_headers([
            axum::http::header::AUTHORIZATION,
            axum::http::header::CONTENT_TYPE,
            HeaderName::from_static("idempotency-key"),
            REQUEST_ID,
        ])
        .expose_headers([axum::http::header::LOCATION, REQUEST_ID])
}

/// Every documented operation, registered with its handler and its OpenAPI path at once: the
/// router and the document cannot drift apart.
pub fn routes() -> utoipa_axum::router::OpenApiRouter<AppState> {
    use utoipa_axum::routes;
    utoipa_axum::router::OpenApiRouter::with_openapi(<openapi::ApiDoc as utoipa::OpenApi>::openapi())
        .routes(routes!(assessments::create_assessment))
        .routes(routes!(assessments::create_assessment_job))
        .routes(routes!(sweeps::create_sweep))
        .routes(routes!(jobs::list_jobs))
        .routes(routes!(jobs::get_job, jobs::delete_job))
        .routes(routes!(jobs::get_job_result))
        .routes(routes!(jobs::get_job_map_geojson))
        .routes(routes!(jobs::get_job_map_png))
        .routes(routes!(sites::list_sites, sites::create_site))
        .routes(routes!(sites::get_site))
        .routes(routes!(sites::get_wind_map))
        .routes(routes!(models::list_models))
        .routes(routes!(vehicles::list_vehicles, vehicles::create_vehicle))
        .routes(routes!(vehicles::get_vehicle, vehicles::delete_vehicle))
        .routes(routes!(ops::healthz))
        .routes(routes!(ops::readyz))
        .routes(routes!(ops::metrics_text))
}

/// Every route with its layers: auth, limits, request ids, tracing, metrics, panics, CORS.
pub fn router(state: AppState, keys: ApiKeys) -> Router {
    let max_body = state.config.max_body_bytes;
    let (routes, _) = routes().split_for_parts();
    let api = routes
        .route(
            "/openapi.json",
            get(|| async {
                (
                    [(axum::http::header::CONTENT_TYPE, "application/json")],
                    openapi::openapi_json(),
                )
            }),
        )
        .fallback(|| async { ApiError::NotFound("no such endpoint".into()) })
        .method_not_allowed_fallback(|| async { ApiError::MethodNotAllowed })
        .with_state(state.clone());
    let prefix = format!("{:x}", crate::store::now_ms());
    Router::new()
        .merge(SwaggerUi::new("/docs").config(utoipa_swagger_ui::Config::from("/openapi.json")))
        .merge(api)
        // gzip or br as the client accepts (tower-http's default predicate: not for images or
        // event streams, nor bodies under 32 bytes); the catalogue's ETags are over what it
        // sends, so they wrap the compression.
        .layer(tower_http::compression::CompressionLayer::new())
        .layer(axum::middleware::from_fn(caching::conditional_get))
        .layer(axum::middleware::from_fn_with_state(keys, auth::require_key))
        .layer(axum::middleware::from_fn_with_state(
            state.requests_in_flight.clone(),
            ops::track,
        ))
        .layer(axum::middleware::from_fn_with_state(
            state.config.max_uri_bytes,
            limit_uri,
        ))
        .layer(DefaultBodyLimit::max(max_body))
        // A body must arrive in full within the deadline: a client trickling bytes cannot
        // hold a connection and a handler.
        .layer(tower_http::timeout::RequestBodyDeadlineLayer::new(
            crate::config::ServerConfig::duration(state.config.body_timeout_s),
        ))
        .layer(axum::Extension(extract::BodyLimit(max_body)))
        .layer(CatchPanicLayer::custom(|_: Box<dyn std::any::Any + Send>| {
            use axum::response::IntoResponse;
            ApiError::Internal("handler panicked".into()).into_response()
        }))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(|req: &Request<axum::body::Body>| {
                    let id = req
                        .headers()
                        .get(REQUEST_ID)
                        .and_then(|v| v.to_str().ok())
                        .unwrap_or("");
                    tracing::info_span!("request", request_id = %id, method = %req.method(), path = %req.uri().path())
                })
                .on_response(DefaultOnResponse::new().level(tracing::Level::INFO))
                .on_failure(log_failure),
        )
        .layer(PropagateRequestIdLayer::new(REQUEST_ID))
        .layer(SetRequestIdLayer::new(
            REQUEST_ID,
            NextRequestId {
                prefix,
                counter: Arc::new(AtomicU64::new(0)),
            },
        ))
        .layer(cors(&state.config.cors_origins))
}

/// A 5xx or a broken response at ERROR, as tower-http does, but for 501: the answer of a build
/// without a capability (`POST /v1/vehicles` without `--features train`), not a failure.
fn log_failure(
    class: tower_http::classify::ServerErrorsFailureClass,
    latency: std::time::Duration,
    span: &tracing::Span,
) {
    use tower_http::classify::ServerErrorsFailureClass;
    use tower_http::trace::OnFailure;
    if let ServerErrorsFailureClass::StatusCode(axum::http::StatusCode::NOT_IMPLEMENTED) = class {
        return;
    }
    tower_http::trace::DefaultOnFailure::new().on_failure(class, latency, span);
}

/// 414 for a long URI on a kept-alive connection (the first request's is checked by the
/// listener before hyper reads it).
async fn limit_uri(
    axum::extract::State(max_bytes): axum::extract::State<usize>,
    req: Request<axum::body::Body>,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    let len = req.uri().path_and_query().map_or(0, |p| p.as_str().len());
    if len > max_bytes {
        return ApiError::UriTooLong { max_bytes }.into_response();
    }
    next.run(req).await
}

/// Resolves on Ctrl-C or SIGTERM: what `flightrisk serve` stops on.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
    }
}

/// A running server: its address, and how to stop it.
pub struct Server {
    pub addr: std::net::SocketAddr,
    shutdown: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl Server {
    /// Stops accepting, lets in-flight requests finish, puts running jobs back in the queue.
    pub async fn stop(self) -> std::io::Result<()> {
        let _ = self.shutdown.send(true);
        self.task.await.map_err(std::io::Error::other)?
    }

    /// Runs until `signal` resolves, then stops gracefully.
    pub async fn run_until(self, signal: impl Future<Output = ()>) -> std::io::Result<()> {
        signal.await;
        tracing::info!("shutting down: finishing requests, re-queueing running jobs");
        self.stop().await
    }
}

/// Why the service did not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error("thread pool: {0}")]
    Pool(#[from] rayon::ThreadPoolBuildError),
    #[error("calibrating the engine: {0}")]
    Calibration(crate::error::UseCaseError),
    #[error("cannot listen on {bind}: {source}")]
    Bind {
        bind: std::net::SocketAddr,
        source: std::io::Error,
    },
    #[error(transparent)]
    Descriptors(#[from] listener::DescriptorError),
}

/// Binds, starts the job workers and serves. The model and sites in `ctx` are loaded already.
pub async fn start(
    config: ServerConfig,
    ctx: crate::assess::AssessContext,
    model_manifest: serde_json::Value,
) -> Result<Server, StartError> {
    let _ = prometheus();
    listener::ensure_descriptors(config.max_connections)?;
    let config = Arc::new(config);
    let store = JobStore::open(&config.db, config.pool()).await?;
    tracing::info!(db = %config.db, backend = store.backend_name(), "job store open");
    let engine = Engine::new(ctx, config.threads)?;
    engine.calibrate().await.map_err(StartError::Calibration)?;
    let site_builds = crate::jobs::SiteBuilds {
        max_concurrent: config.max_concurrent_site_builds,
        cases_per_build: config.site_build_cases,
        work_dir: std::env::temp_dir().join("flightrisk-site-builds"),
    };
    let stale = site_builds.clone();
    let cleaned = tokio::task::spawn_blocking(move || stale.clean_stale())
        .await
        .unwrap_or(0);
    if cleaned > 0 {
        tracing::warn!(
            cleaned,
            "deleted site-build cases of servers that died mid-build"
        );
    }
    if let Some(root) = engine.ctx.vehicles.root().map(std::path::Path::to_path_buf) {
        let age = std::time::Duration::from_secs(config.job_retention_s);
        let cleaned =
            tokio::task::spawn_blocking(move || crate::vehicle_upload::clean_stale(&root, age))
                .await
                .unwrap_or(0);
        if cleaned > 0 {
            tracing::warn!(cleaned, "deleted stale vehicle uploads and working folders");
        }
    }
    let vehicle_fits = crate::jobs::VehicleFits::new(config.max_concurrent_vehicle_fits);
    let runner = JobRunner::new(
        store.clone(),
        engine.clone(),
        config.lease_s,
        site_builds,
        vehicle_fits,
    );
    let workers = runner.spawn_workers(config.job_workers);
    let leases = runner.spawn_lease_keeper();
    let retention = runner.spawn_retention(config.job_retention_s);
    let webhooks = runner.spawn_webhooks(
        Arc::new(config.webhooks.clone()),
        Arc::new(jobs::webhook_body),
    );
    let keys = ApiKeys::new(&config.api_keys);
    let bind = config.effective_bind();
    if !keys.is_enabled() {
        tracing::warn!(
            %bind,
            "no API keys configured: authentication is off and the server listens on loopback only"
        );
    }
    let state = AppState {
        engine,
        store,
        runner: runner.clone(),
        sync_slots: Arc::new(tokio::sync::Semaphore::new(config.max_concurrent_sync)),
        site_checks: Arc::new(tokio::sync::Semaphore::new(sites::SITE_CHECK_SLOTS)),
        requests_in_flight: Arc::default(),
        config: config.clone(),
        model_manifest: Arc::new(model_manifest),
        shutting_down: Arc::new(AtomicBool::new(false)),
    };
    let shutting_down = state.shutting_down.clone();
    let app = router(state, keys);
    let bind_error = |source| StartError::Bind { bind, source };
    let listener = tokio::net::TcpListener::bind(bind)
        .await
        .map_err(bind_error)?;
    let addr = listener.local_addr().map_err(bind_error)?;
    tracing::info!(%addr, threads = config.threads, "flightrisk listening");
    let (tx, rx) = tokio::sync::watch::channel(false);
    let limits = listener::ConnectionLimits {
        header_read_timeout: ServerConfig::duration(config.header_read_timeout_s),
        max_connections: config.max_connections,
        max_uri_bytes: config.max_uri_bytes,
    };
    let deadline = ServerConfig::duration(config.shutdown_deadline_s);
    let mut stopping = rx.clone();
    let task = tokio::spawn(async move {
        let flag = async move {
            let _ = stopping.wait_for(|stop| *stop).await;
            shutting_down.store(true, Ordering::Relaxed);
        };
        let ((), ()) = tokio::join!(listener::serve(listener, app, limits, rx, deadline), flag);
        runner.shutdown(workers).await;
        retention.abort();
        leases.abort();
        if let Some(w) = webhooks {
            w.abort();
        }
        Ok(())
    });
    Ok(Server {
        addr,
        shutdown: tx,
        task,
    })
}
