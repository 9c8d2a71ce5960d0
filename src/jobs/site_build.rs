//! Site-build jobs: OpenFOAM over an operator's buildings, [`SiteBuilds::cases_per_build`]
//! inlet directions at a time, from a thread of its own (the solver runs in child processes; the thread waits on them), so
//! neither the async runtime nor the Monte Carlo pools wait for a build. Progress is the share
//! of directions done; a dismissal or a shutdown kills the running solver within a fraction of
//! a second. A build interrupted by a shutdown starts again from its first direction.

use super::{JobRunner, Live, UseCaseError};
use crate::cfd::BuildControl;
use crate::site_build::{BuildError, SiteBuildRequest, SiteBuildResult, dto};
use crate::store::JobRecord;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

/// How this process builds sites.
#[derive(Debug, Clone)]
pub struct SiteBuilds {
    /// Builds this process runs at once, on workers of their own.
    pub max_concurrent: usize,
    /// Inlet directions one build runs at once (each one OpenFOAM process).
    pub cases_per_build: usize,
    /// Where the cases of running builds are written (each deleted once sampled): one folder
    /// per job, in it one per attempt (`attempt-N/`) beside the lock that names the server
    /// running it (`attempt-N.lock`), so two attempts never share a case folder.
    pub work_dir: PathBuf,
}

/// How old a job's case folder without a lock must be to count as a dead server's.
const LOCKLESS_GRACE: std::time::Duration = std::time::Duration::from_secs(60);

/// What an attempt's lock file says: the server process that runs it.
#[derive(serde::Serialize, serde::Deserialize)]
struct AttemptLock {
    pid: u32,
    owner: String,
    attempt: i64,
}

impl SiteBuilds {
    /// Claims the case folder of this attempt of `job` for this process: the lock first, then
    /// the empty folder.
    fn claim_attempt(&self, job: &JobRecord, owner: &str) -> std::io::Result<PathBuf> {
        let job_dir = self.work_dir.join(&job.id);
        std::fs::create_dir_all(&job_dir)?;
        let name = format!("attempt-{}", job.attempts);
        let lock = AttemptLock {
            pid: std::process::id(),
            owner: owner.to_string(),
            attempt: job.attempts,
        };
        std::fs::write(
            job_dir.join(format!("{name}.lock")),
            serde_json::to_vec(&lock).map_err(std::io::Error::other)?,
        )?;
        let dir = job_dir.join(name);
        if dir.exists() {
            std::fs::remove_dir_all(&dir)?;
        }
        std::fs::create_dir(&dir)?;
        Ok(dir)
    }

    /// Deletes an attempt's folder and lock, and the job's folder once empty.
    fn release_attempt(dir: &Path) {
        let _ = std::fs::remove_dir_all(dir);
        let _ = std::fs::remove_file(dir.with_extension("lock"));
        if let Some(job_dir) = dir.parent() {
            let _ = std::fs::remove_dir(job_dir);
        }
    }

    /// Cleans up after servers that died mid-build (SIGKILL, OOM): every attempt whose lock
    /// names a process that is gone, and every job folder without a lock older than
    /// a minute (left by a version before the locks), loses the solvers still working
    /// in it and is deleted. Attempts of
    /// live servers, this one included, are left alone. Returns the folders deleted.
    pub fn clean_stale(&self) -> usize {
        let Ok(jobs) = std::fs::read_dir(&self.work_dir) else {
            return 0;
        };
        let mut cleaned = 0;
        for job_dir in jobs
            .filter_map(|e| Some(e.ok()?.path()))
            .filter(|p| p.is_dir())
        {
            let locks: Vec<PathBuf> = std::fs::read_dir(&job_dir)
                .into_iter()
                .flatten()
                .filter_map(|e| Some(e.ok()?.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "lock"))
                .collect();
            if locks.is_empty() {
                // A live server writes its lock right after creating the folder: only an old
                // folder without one is a dead server's.
                let old = std::fs::metadata(&job_dir)
                    .and_then(|m| m.modified())
                    .is_ok_and(|t| t.elapsed().is_ok_and(|age| age > LOCKLESS_GRACE));
                if old {
                    crate::cfd::process::kill_processes_under(&job_dir);
                    cleaned += usize::from(std::fs::remove_dir_all(&job_dir).is_ok());
                }
                continue;
            }
            for lock in locks {
                let holder = std::fs::read(&lock)
                    .ok()
                    .and_then(|b| serde_json::from_slice::<AttemptLock>(&b).ok());
                if holder.is_some_and(|h| crate::cfd::process::alive(h.pid)) {
                    continue;
                }
                let dir = lock.with_extension("");
                crate::cfd::process::kill_processes_under(&dir);
                tracing::warn!(dir = %dir.display(), "deleting a dead server's site-build case");
                Self::release_attempt(&dir);
                cleaned += 1;
            }
        }
        cleaned
    }
}

impl JobRunner {
    /// Runs a site-build job this worker claimed; the result as JSON.
    pub(super) async fn execute_site_build(
        &self,
        job: &JobRecord,
        live: &Live,
    ) -> Result<String, UseCaseError> {
        let req: SiteBuildRequest = serde_json::from_str(&job.request)
            .map_err(UseCaseError::stored("site build request"))?;
        let catalog = self.engine.ctx.sites.clone();
        let work_dir = self
            .site_builds
            .claim_attempt(job, &self.owner)
            .map_err(|e| {
                UseCaseError::Task(format!("cannot create the build's case folder: {e}"))
            })?;
        let command = format!("POST /v1/sites (job {})", job.id);
        let cases = self.site_builds.cases_per_build;
        let (cancel, progress) = (live.cancel.clone(), live.progress.clone());
        let (tx, rx) = tokio::sync::oneshot::channel();
        let span = tracing::Span::current();
        let thread = std::thread::Builder::new()
            .name(format!("site-build-{}", &job.id[..job.id.len().min(8)]))
            .spawn(move || {
                let _entered = span.enter();
                let run = || {
                    let report = |done: usize, total: usize| {
                        tracing::info!(done, total, "inlet direction done");
                        let share = done as f64 / total.max(1) as f64;
                        progress.store(share.to_bits(), Ordering::Relaxed);
                    };
                    let control = BuildControl {
                        cancel: &cancel,
                        on_direction: &report,
                        keep_cases: false,
                    };
                    let built = build(&req, &catalog, &work_dir, cases, &control, &command);
                    SiteBuilds::release_attempt(&work_dir);
                    built
                };
                let built = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run))
                    .unwrap_or_else(|_| Err(UseCaseError::Task("the site build panicked".into())));
                let _ = tx.send(built);
            })
            .map_err(|e| UseCaseError::Task(format!("cannot start the build thread: {e}")))?;
        let outcome = self
            .with_ticks(&job.id, live, rx, None)
            .await
            .unwrap_or_else(|_| Err(UseCaseError::Task("the build thread vanished".into())));
        let _ = tokio::task::spawn_blocking(move || thread.join()).await;
        let result = outcome?;
        tracing::info!(site = %result.site, cells = result.cells, wall_time_s = result.wall_time_s, "site built and serving");
        serde_json::to_string(&result).map_err(UseCaseError::stored("site build result"))
    }
}

/// Validates the request again (the catalogue may have gained the name since), builds and
/// installs the site; the job's result.
fn build(
    req: &SiteBuildRequest,
    catalog: &crate::site::SiteCatalog,
    work_dir: &std::path::Path,
    cases: usize,
    control: &BuildControl,
    command: &str,
) -> Result<SiteBuildResult, UseCaseError> {
    let spec = req.spec().map_err(UseCaseError::Invalid)?;
    let estimated_cells = crate::cfd::estimated_cells(&spec);
    let installed = crate::site_build::install(&spec, catalog, work_dir, cases, control, command)
        .map_err(|e| match e {
        BuildError::Cancelled => UseCaseError::Cancelled,
        BuildError::Exists(name) => UseCaseError::invalid(
            "name",
            format!("a site named '{name}' exists already (built meanwhile)"),
        ),
        // The client's to act on (a finer mesh), so its words are public.
        BuildError::Quality(miss) => UseCaseError::invalid(
            "resolution_m",
            format!("the wind fields miss the quality gate: {miss}"),
        ),
        other => UseCaseError::Task(format!("site build: {other}")),
    })?;
    result_of(&spec, estimated_cells, &installed)
}

/// The job's result from what the build wrote.
fn result_of(
    spec: &crate::cfd::SiteSpec,
    estimated_cells: usize,
    installed: &crate::site_build::Installed,
) -> Result<SiteBuildResult, UseCaseError> {
    let provenance = &installed.manifest.provenance;
    let cells = provenance["directions"].as_array().map_or(0, |d| {
        d.iter()
            .filter_map(|r| r["case"]["cells"].as_u64())
            .max()
            .unwrap_or(0) as usize
    });
    let quality = crate::cfd::QualityFigures::of_site(&installed.dir, &installed.manifest)
        .ok_or_else(|| UseCaseError::Inconsistent("a built site without quality figures".into()))?;
    Ok(SiteBuildResult {
        kind: Default::default(),
        site: spec.name.clone(),
        inlet_directions_from_deg: spec.directions_from_deg.clone(),
        cells,
        estimated_cells,
        quality: quality.into(),
        quality_gate_applied: spec.quality_gate,
        import: serde_json::to_value(&spec.import).unwrap_or_default(),
        wall_time_s: (installed.wall_time_s * 10.0).round() / 10.0,
        links: dto::SiteLinks::of(&spec.name),
    })
}
