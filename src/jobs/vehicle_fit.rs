//! Vehicle-fit jobs: a vehicle package fitted from uploaded flights (`vehicle fit`'s pipeline)
//! on a thread of its own, so neither the async runtime nor the Monte Carlo pools wait for it;
//! progress follows the fit's steps and the TCN's epochs, and a dismissal or a shutdown stops
//! it at its next epoch or step. The package is written to a hidden staging folder and
//! installed with one rename; the upload is deleted once the job has its outcome. Only a
//! server built with `--features train` runs them (others spawn no fit workers, and their
//! `POST /v1/vehicles` answers 501).

use super::{JobRunner, Live, UseCaseError};
use crate::store::JobRecord;
use crate::vehicle_upload::VehicleFitRequest;

/// How this process fits vehicles.
#[derive(Debug, Clone)]
pub struct VehicleFits {
    /// Fits this process runs at once, on workers of their own (0 in a build without
    /// `--features train`, whatever is configured).
    pub max_concurrent: usize,
    /// The TCN's epoch cap and the replay runs per flight: `vehicle fit`'s defaults.
    pub max_epochs: usize,
    pub replay_runs: usize,
    pub distribution_runs: usize,
}

impl VehicleFits {
    /// `vehicle fit`'s defaults, `max_concurrent` at once where this build can fit.
    pub fn new(max_concurrent: usize) -> Self {
        Self {
            max_concurrent: if cfg!(feature = "train") {
                max_concurrent
            } else {
                0
            },
            max_epochs: 120,
            replay_runs: 8,
            distribution_runs: 100,
        }
    }
}

impl JobRunner {
    /// Runs a vehicle-fit job this worker claimed; the result as JSON.
    pub(super) async fn execute_vehicle_fit(
        &self,
        job: &JobRecord,
        live: &Live,
    ) -> Result<String, UseCaseError> {
        let req: VehicleFitRequest = serde_json::from_str(&job.request)
            .map_err(UseCaseError::stored("vehicle fit request"))?;
        let catalog = self.engine.ctx.vehicles.clone();
        let upload_dir = crate::vehicle_upload::upload_dir(&catalog, &req.upload);
        let settings = self.vehicle_fits.clone();
        let command = format!("POST /v1/vehicles (job {})", job.id);
        let thread_live = live.clone();
        let (tx, rx) = tokio::sync::oneshot::channel();
        let span = tracing::Span::current();
        let thread = std::thread::Builder::new()
            .name(format!("vehicle-fit-{}", &job.id[..job.id.len().min(8)]))
            .spawn(move || {
                let _entered = span.enter();
                let run = || fit::run(&req, &catalog, &settings, &thread_live, &command);
                let fitted = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run))
                    .unwrap_or_else(|_| Err(UseCaseError::Task("the vehicle fit panicked".into())));
                let _ = tx.send(fitted);
            })
            .map_err(|e| UseCaseError::Task(format!("cannot start the fit thread: {e}")))?;
        let outcome = self
            .with_ticks(&job.id, live, rx, None)
            .await
            .unwrap_or_else(|_| Err(UseCaseError::Task("the fit thread vanished".into())));
        let _ = tokio::task::spawn_blocking(move || thread.join()).await;
        // The upload goes once the outcome is final; a job that a shutdown puts back in the
        // queue keeps it for its next attempt.
        let requeued = matches!(outcome, Err(UseCaseError::Cancelled)) && self.stopping();
        if !requeued && let Some(dir) = upload_dir {
            let _ = tokio::task::spawn_blocking(move || std::fs::remove_dir_all(dir)).await;
        }
        let result = outcome?;
        tracing::info!(vehicle = %result.vehicle, wall_time_s = result.wall_time_s, "vehicle fitted and serving");
        serde_json::to_string(&result).map_err(UseCaseError::stored("vehicle fit result"))
    }
}

#[cfg(feature = "train")]
mod fit {
    use super::{Live, UseCaseError, VehicleFits};
    use crate::train::vehicle_fit::{self, Cancelled, FitControl, FitOptions};
    use crate::vehicle::VehicleCatalog;
    use crate::vehicle_upload::{
        self as upload, InstallError, VehicleFitRequest, VehicleFitResult,
    };

    /// Fits the package into a staging folder and installs it.
    pub(super) fn run(
        req: &VehicleFitRequest,
        catalog: &VehicleCatalog,
        settings: &VehicleFits,
        live: &Live,
        command: &str,
    ) -> Result<VehicleFitResult, UseCaseError> {
        let started = std::time::Instant::now();
        let logs_dir = upload::upload_dir(catalog, &req.upload)
            .ok_or_else(|| UseCaseError::Task("this server has no vehicles folder".into()))?;
        let staging = upload::staging_dir(catalog, &req.name)
            .ok_or_else(|| UseCaseError::Task("this server has no vehicles folder".into()))?;
        let _ = std::fs::remove_dir_all(&staging);
        let outcome = fit_into(req, settings, live, command, &logs_dir, &staging);
        let installed = outcome.and_then(|refused| {
            let vehicle = upload::install(&staging, catalog, &req.name).map_err(|e| match e {
                InstallError::Exists(name) => UseCaseError::invalid(
                    "name",
                    format!("a vehicle named '{name}' exists already (installed meanwhile)"),
                ),
                other => UseCaseError::Task(other.to_string()),
            })?;
            Ok((vehicle, refused))
        });
        let _ = std::fs::remove_dir_all(&staging);
        let (vehicle, refused) = installed?;
        let m = &vehicle.manifest;
        Ok(VehicleFitResult {
            kind: Default::default(),
            vehicle: m.name.clone(),
            title: m.title.clone(),
            flights: m.provenance.flights.clone(),
            refused,
            default_model: m
                .energy_models
                .first()
                .map(|e| e.name.clone())
                .unwrap_or_default(),
            wall_time_s: (started.elapsed().as_secs_f64() * 10.0).round() / 10.0,
            links: upload::VehicleLinks::of(&m.name),
        })
    }

    /// The fit itself, into `staging`; the refused flights.
    fn fit_into(
        req: &VehicleFitRequest,
        settings: &VehicleFits,
        live: &Live,
        command: &str,
        logs_dir: &std::path::Path,
        staging: &std::path::Path,
    ) -> Result<Vec<upload::RefusedFlight>, UseCaseError> {
        if !logs_dir.join(upload::SHEET_FILE).is_file() {
            return Err(UseCaseError::Task(
                "the upload's flights are gone from the vehicles folder".into(),
            ));
        }
        let opts = FitOptions {
            logs_dir: logs_dir.to_path_buf(),
            data_source: format!("the upload of `{command}`"),
            name: req.name.clone(),
            title: req.title.clone(),
            out_dir: staging.to_path_buf(),
            split: req.split.clone(),
            tcn: crate::train::tcn::TcnConfig {
                seed: req.split.seed,
                max_epochs: settings.max_epochs,
                ..Default::default()
            },
            runs: settings.replay_runs,
            distribution_runs: settings.distribution_runs,
            replay_seed: 7,
            command: command.to_string(),
        };
        let max_epochs = settings.max_epochs.max(1) as f64;
        let control = &mut FitControl {
            cancel: &live.cancel,
            on_step: &mut |done, what| {
                tracing::info!(done, "{what}");
                live.set_progress(done);
            },
            on_epoch: &mut |r| {
                live.set_progress(0.1 + 0.5 * (r.epoch as f64 / max_epochs).min(1.0))
            },
        };
        let outcome = vehicle_fit::fit(&opts, control).map_err(|e| {
            if e.is::<Cancelled>() || live.cancelled() {
                UseCaseError::Cancelled
            } else {
                UseCaseError::Task(format!("vehicle fit: {e}"))
            }
        })?;
        Ok(upload::refused_flights(outcome.refused))
    }
}

#[cfg(not(feature = "train"))]
mod fit {
    use super::{Live, UseCaseError, VehicleFits};
    use crate::vehicle::VehicleCatalog;
    use crate::vehicle_upload::{VehicleFitRequest, VehicleFitResult};

    /// Never claimed here (this build spawns no fit workers); a job that reaches it anyway
    /// fails with the reason.
    pub(super) fn run(
        _: &VehicleFitRequest,
        _: &VehicleCatalog,
        _: &VehicleFits,
        _: &Live,
        _: &str,
    ) -> Result<VehicleFitResult, UseCaseError> {
        Err(UseCaseError::Task(
            "this server was built without `--features train` and fits no vehicles".into(),
        ))
    }
}

#[cfg(all(test, feature = "train"))]
mod tests {
    use super::*;
    use crate::assess::{AssessContext, Limits, assess, dto::AssessmentRequest};
    use crate::jobs::{Engine, SiteBuilds};
    use crate::store::{JobKind, JobStatus, JobStore, NewJob};
    use crate::vehicle::VehicleCatalog;
    use crate::vehicle_upload::{self as upload, VehicleFitResult};
    use std::path::{Path, PathBuf};
    use std::sync::Arc;

    fn repo(file: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(file)
    }

    /// Stores a fit of `name` from the prepared upload of `archive`; its job id.
    async fn submit(
        store: &JobStore,
        catalog: &VehicleCatalog,
        name: &str,
        archive: &[u8],
    ) -> String {
        let limits = upload::UploadLimits::for_upload(64 << 20);
        let prepared = upload::prepare(catalog, name, archive, limits).unwrap();
        let req = VehicleFitRequest {
            name: name.into(),
            title: format!("{name}, fitted from its uploaded flights"),
            upload: prepared.upload,
            split: prepared.split,
            callback_url: None,
        };
        let id = format!("fit-{name}");
        store
            .insert(NewJob {
                id: id.clone(),
                kind: JobKind::VehicleFit,
                request: serde_json::to_string(&req).unwrap(),
                idempotency_key: None,
                tenant: None,
                max_waiting: 4,
                chunks: Vec::new(),
                callback_url: None,
                payload_version: crate::store::PAYLOAD_VERSION,
            })
            .await
            .unwrap();
        id
    }

    /// Waits (up to 10 minutes) until `until` holds of the job.
    async fn wait_for(
        store: &JobStore,
        id: &str,
        until: impl Fn(&crate::store::JobRecord) -> bool,
    ) -> crate::store::JobRecord {
        for _ in 0..1200 {
            let job = store.get(id).await.unwrap().unwrap();
            if until(&job) {
                return job;
            }
            tokio::time::sleep(std::time::Duration::from_millis(500)).await;
        }
        panic!("job {id} never got there");
    }

    fn hidden_folders(root: &Path) -> Vec<String> {
        std::fs::read_dir(root)
            .unwrap()
            .filter_map(|e| e.ok()?.file_name().to_str().map(String::from))
            .filter(|n| n.starts_with(".fitting-"))
            .collect()
    }

    /// From an upload to a verdict: a fit dismissed mid-training stops, installs nothing and
    /// drops its upload; a fit run to its end installs the package (no staging folder left,
    /// the upload gone), names the refused flight, and routes naming the vehicle fly it.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_uploaded_fleet_is_fitted_installed_and_flown() {
        let Some(data) = upload::tests::m100_dir() else {
            return;
        };
        let _ = tracing_subscriber::fmt().with_test_writer().try_init();
        let root = std::env::temp_dir().join(format!("flightrisk-fit-job-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let model = crate::energy::load_model(&repo("models/s-tcn.json")).unwrap();
        let mut ctx = AssessContext::new(Default::default(), model.clone(), Limits::default());
        ctx.vehicles = Arc::new(VehicleCatalog::load(&root, model).unwrap());
        let catalog = ctx.vehicles.clone();
        let store = JobStore::open_sqlite(&root.join("jobs.sqlite")).unwrap();
        let engine = Engine::new(ctx, Some(2)).unwrap();
        let fits = VehicleFits {
            max_concurrent: 1,
            max_epochs: 40,
            replay_runs: 2,
            distribution_runs: 10,
        };
        let builds = SiteBuilds {
            max_concurrent: 0,
            cases_per_build: 1,
            work_dir: root.join("cases"),
        };
        let runner = JobRunner::new(store.clone(), engine.clone(), 30.0, builds, fits);
        let workers = runner.spawn_workers(0);
        let (archive, ids) = upload::tests::m100_archive(&data, 30);

        let doomed = submit(&store, &catalog, "quad-x", &archive).await;
        runner.notify(JobKind::VehicleFit);
        wait_for(&store, &doomed, |j| {
            j.status == JobStatus::Running && j.progress > 0.1
        })
        .await;
        store.dismiss(&doomed).await.unwrap();
        let doomed_upload = root
            .join(upload::UPLOADS_DIR)
            .join(upload::upload_key("quad-x", &archive));
        for _ in 0..120 {
            if !doomed_upload.exists() && hidden_folders(&root).is_empty() {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(500)).await;
        }
        assert!(!doomed_upload.exists(), "the dismissed fit's upload stayed");
        assert_eq!(hidden_folders(&root), Vec::<String>::new());
        assert!(catalog.get("quad-x").is_none() && !root.join("quad-x").exists());

        let id = submit(&store, &catalog, "quad", &archive).await;
        runner.notify(JobKind::VehicleFit);
        let job = wait_for(&store, &id, |j| j.finished_at_ms.is_some()).await;
        assert_eq!(job.status, JobStatus::Successful, "{:?}", job.error);
        let result: VehicleFitResult =
            serde_json::from_str(job.result.as_deref().unwrap()).unwrap();
        assert_eq!(result.vehicle, "quad");
        assert_eq!(result.default_model, "s-tcn");
        assert_eq!(result.links.vehicle, "/v1/vehicles/quad");
        let refused: Vec<&str> = result.refused.iter().map(|r| r.file.as_str()).collect();
        assert_eq!(refused, [format!("flights/{}.csv", ids[1])]);
        assert_eq!(result.flights.values().sum::<usize>(), ids.len() - 1);
        assert!(
            !root
                .join(upload::UPLOADS_DIR)
                .join(upload::upload_key("quad", &archive))
                .exists()
        );
        assert_eq!(hidden_folders(&root), Vec::<String>::new());
        assert!(root.join("quad/vehicle.json").is_file() && root.join("quad/s-tcn.onnx").is_file());

        let req: AssessmentRequest = serde_json::from_value(serde_json::json!({"routes": [{
            "waypoints": [
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 30.0},
                {"east_m": 500.0, "north_m": 0.0, "alt_m": 30.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 30.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0}
            ],
            "vehicle": {"name": "quad"},
            "decision": {"risk_limit": 0.9},
            "runs": 20, "seed": 3
        }]}))
        .unwrap();
        let route = assess(&req, &engine.ctx, &|_, _| {})
            .unwrap()
            .routes
            .remove(0);
        assert_eq!(route.model.name, "s-tcn");
        assert!(route.decision.is_some() && route.energy_kj.unwrap().mean > 0.0);
        runner.shutdown(workers).await;
        // The package's report speaks of its own flights, held-out sets only where they have
        // flights, and names files as in the archive.
        let report = std::fs::read_to_string(root.join("quad/VALIDATION.md")).unwrap();
        assert!(
            report.contains("Every flight of the upload of `POST /v1/vehicles (job fit-quad)`")
        );
        assert!(report.contains("| s-tcn | dji_waypoint | estimated | test |"));
        assert!(!report.contains("| random |"), "{report}");
        assert!(!report.contains(&*root.to_string_lossy()), "{report}");
        assert!(report.contains(&format!("- flights/{}.csv: not a readable log", ids[1])));
        let manifest = engine.ctx.vehicles.get("quad").unwrap().manifest.clone();
        assert_eq!(
            manifest.provenance.data,
            "the upload of `POST /v1/vehicles (job fit-quad)`"
        );
        assert!(!manifest.energy_models[0].metrics.contains_key("random"));
        std::fs::remove_dir_all(&root).unwrap();
    }
}
