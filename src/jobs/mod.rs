//! Durable background jobs: kinds with stable names, the workers that claim them from the
//! [`JobStore`], run them on the [`Engine`], and record the outcome.
//!
//! Durability: a job is in the database before its 202 is sent; a worker claims it atomically
//! under a lease that this process renews while it runs the job; at shutdown running jobs go
//! back to `accepted`, and a job whose process vanished (a crash, a killed replica) is taken
//! over by any worker of any process once its lease runs out, so no accepted job is lost and
//! no process takes over a job another one is still running. Runs are seeded, so a re-run
//! gives the same result.

mod engine;
mod site_build;
mod sweep;
mod vehicle_fit;
mod webhooks;

pub use engine::{CancelOnDrop, Engine, Lane, Progress};
pub use site_build::SiteBuilds;
pub use sweep::chunk_ranges;
pub use vehicle_fit::VehicleFits;
pub use webhooks::{HttpUrl, RenderWebhook, WebhookSecret, Webhooks};

use crate::assess::dto::AssessmentRequest;
use crate::error::UseCaseError;
use crate::store::{JobKind, JobRecord, JobStatus, JobStore, KindFilter, StoreError, now_ms};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{Notify, watch};

/// How often a running job's progress is written to the store.
const PROGRESS_PERIOD: Duration = Duration::from_millis(500);
/// How often workers look for work when nobody notifies them (jobs from another replica).
const POLL_PERIOD: Duration = Duration::from_secs(1);
/// First wait before a store write that failed transiently is tried again; it doubles up to
/// [`STORE_RETRY_MAX`].
const STORE_RETRY_FIRST: Duration = Duration::from_millis(100);
/// Longest wait between tries of a store write.
const STORE_RETRY_MAX: Duration = Duration::from_secs(5);

/// Why a job failed, as stored and shown in its status.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JobError {
    pub title: String,
    pub detail: String,
}

/// The cancel flag and live progress of a job (or a helper's chunk) this process runs.
#[derive(Clone)]
struct Live {
    cancel: Arc<AtomicBool>,
    /// f64 bits of the progress in [0, 1].
    progress: Arc<AtomicU64>,
}

impl Live {
    fn progress(&self) -> f64 {
        f64::from_bits(self.progress.load(Ordering::Relaxed))
    }

    fn set_progress(&self, value: f64) {
        self.progress.store(value.to_bits(), Ordering::Relaxed);
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// The workers and what they are running.
pub struct JobRunner {
    store: JobStore,
    /// This process's name on the leases it holds (host, pid and a random tag).
    owner: String,
    /// How long a job or chunk stays claimed without renewal, ms.
    lease_ms: i64,
    engine: Engine,
    /// Wake a general worker, a site-build worker, and a vehicle-fit worker.
    notify: Notify,
    notify_builds: Notify,
    notify_fits: Notify,
    /// Wake the webhook deliverer.
    notify_webhooks: Notify,
    live: Mutex<HashMap<String, Live>>,
    /// The last [`sweep::PLANS_KEPT`] sweeps' plans, by job id.
    sweep_plans: Mutex<Vec<(String, Arc<sweep::LoadedSweep>)>>,
    site_builds: SiteBuilds,
    vehicle_fits: VehicleFits,
    stop: watch::Sender<bool>,
}

impl JobRunner {
    /// The runner of this process (no workers yet); jobs and chunks it claims are leased for
    /// `lease_s`.
    pub fn new(
        store: JobStore,
        engine: Engine,
        lease_s: f64,
        site_builds: SiteBuilds,
        vehicle_fits: VehicleFits,
    ) -> Arc<Self> {
        let owner = process_name();
        tracing::info!(%owner, lease_s, "job runner ready");
        Arc::new(Self {
            store,
            owner,
            lease_ms: (lease_s * 1000.0).round() as i64,
            engine,
            notify: Notify::new(),
            notify_builds: Notify::new(),
            notify_fits: Notify::new(),
            notify_webhooks: Notify::new(),
            live: Mutex::new(HashMap::new()),
            sweep_plans: Mutex::new(Vec::new()),
            site_builds,
            vehicle_fits,
            stop: watch::channel(false).0,
        })
    }

    /// The name this process's leases carry.
    pub fn owner(&self) -> &str {
        &self.owner
    }

    /// Starts `n` workers for assessments and sweeps, the site-build workers
    /// ([`SiteBuilds::max_concurrent`]) and the vehicle-fit workers
    /// ([`VehicleFits::max_concurrent`]): a build or a fit holds its worker for minutes to an
    /// hour, so they never take the workers that sweeps need, and at most that many of each run
    /// here at once.
    pub fn spawn_workers(self: &Arc<Self>, n: usize) -> Vec<tokio::task::JoinHandle<()>> {
        let general = (0..n).map(|_| KindFilter::Short);
        let builders =
            (0..self.site_builds.max_concurrent).map(|_| KindFilter::Only(JobKind::SiteBuild));
        let fitters =
            (0..self.vehicle_fits.max_concurrent).map(|_| KindFilter::Only(JobKind::VehicleFit));
        general
            .chain(builders)
            .chain(fitters)
            .enumerate()
            .map(|(i, filter)| {
                let me = self.clone();
                tokio::spawn(async move { me.worker(i, filter).await })
            })
            .collect()
    }

    /// Wakes a worker that takes `kind` (a job of it was just stored).
    pub fn notify(&self, kind: JobKind) {
        match kind {
            JobKind::SiteBuild => self.notify_builds.notify_one(),
            JobKind::VehicleFit => self.notify_fits.notify_one(),
            JobKind::Assessment | JobKind::Sweep => self.notify.notify_one(),
        }
    }

    /// Stops the job's Monte Carlo if it runs here.
    pub fn cancel(&self, id: &str) {
        if let Some(l) = self.live.lock().expect("live jobs").get(id) {
            l.cancel.store(true, Ordering::Relaxed);
        }
    }

    /// Progress of a job running in this process.
    pub fn live_progress(&self, id: &str) -> Option<f64> {
        self.live
            .lock()
            .expect("live jobs")
            .get(id)
            .map(Live::progress)
    }

    /// Stops claiming, interrupts running jobs (they go back to the queue) and waits for the
    /// workers.
    pub async fn shutdown(&self, workers: Vec<tokio::task::JoinHandle<()>>) {
        let _ = self.stop.send(true);
        for l in self.live.lock().expect("live jobs").values() {
            l.cancel.store(true, Ordering::Relaxed);
        }
        for w in workers {
            let _ = w.await;
        }
    }

    fn stopping(&self) -> bool {
        *self.stop.borrow()
    }

    async fn worker(self: Arc<Self>, index: usize, filter: KindFilter) {
        let mut stop = self.stop.subscribe();
        // Site builds and vehicle fits have no chunks to help with.
        let (notify, long) = match filter.only() {
            Some(JobKind::SiteBuild) => (&self.notify_builds, true),
            Some(JobKind::VehicleFit) => (&self.notify_fits, true),
            _ => (&self.notify, false),
        };
        while !self.stopping() {
            match self
                .store
                .claim_next_of(&self.owner, self.lease_ms, filter)
                .await
            {
                Ok(Some(job)) => self.run(job).await,
                Ok(None) => {
                    let helped = if long {
                        Ok(false)
                    } else {
                        self.help_with_a_chunk().await
                    };
                    match helped {
                        Ok(true) => continue,
                        Ok(false) => {}
                        Err(e) => tracing::warn!(worker = index, error = %e, "cannot take a chunk"),
                    }
                    tokio::select! {
                        _ = notify.notified() => {}
                        _ = tokio::time::sleep(POLL_PERIOD) => {}
                        _ = stop.changed() => {}
                    }
                }
                Err(e) => {
                    tracing::error!(worker = index, error = %e, "cannot claim a job");
                    tokio::time::sleep(POLL_PERIOD).await;
                }
            }
        }
    }

    #[tracing::instrument(skip_all, fields(job_id = %job.id, kind = %job.kind, attempt = job.attempts))]
    async fn run(&self, job: JobRecord) {
        let started = std::time::Instant::now();
        let live = self.track(&job.id);
        let outcome = match job.kind {
            JobKind::Assessment => self.execute_assessment(&job, &live).await,
            JobKind::Sweep => self.execute_sweep(&job, &live).await,
            JobKind::SiteBuild => self.execute_site_build(&job, &live).await,
            JobKind::VehicleFit => self.execute_vehicle_fit(&job, &live).await,
        };
        let outcome = self.why_cancelled(&job.id, outcome).await;
        record_outcome(
            &job,
            &outcome,
            self.stopping(),
            started.elapsed().as_secs_f64(),
        );
        let id = job.id.clone();
        // Still tracked while the outcome is written: the lease keeper renews the lease while
        // the write waits out a store outage, so nobody takes the job over and runs it again.
        let write = match outcome {
            Ok(result) => {
                tracing::info!(
                    elapsed_s = started.elapsed().as_secs_f64(),
                    "job successful"
                );
                self.record(&id, Ok(result)).await
            }
            Err(UseCaseError::Cancelled) if self.stopping() => {
                tracing::info!("job interrupted by shutdown; queued again");
                self.store.requeue(&id, &self.owner).await
            }
            Err(UseCaseError::Store(StoreError::Busy(e))) => {
                // The store was busy or unreachable under the job, which did nothing wrong: it
                // runs again (a sweep keeps its finished chunks), and it is not a lost attempt.
                // (A store that fails for good, `StoreError::Failed`, fails the job below
                // instead of queueing it round and round.)
                tracing::warn!(error = %e, "the job store failed while the job ran; queued again");
                self.until_stored("the job's return to the queue", || {
                    self.store.requeue(&id, &self.owner)
                })
                .await
            }
            Err(UseCaseError::Cancelled) => {
                tracing::info!("job dismissed");
                Ok(())
            }
            Err(UseCaseError::FinishedElsewhere) => {
                tracing::info!("job finished or taken over by another worker");
                Ok(())
            }
            Err(e) => {
                tracing::warn!(error = %e, "job failed");
                self.record(&id, Err(stored_failure(&e))).await
            }
        };
        if let Err(e) = write {
            tracing::error!(error = %e, "cannot record the job's outcome");
        }
        self.untrack(&job.id);
        self.webhook_due();
    }

    /// A job cancelled without a shutdown was dismissed, or finished or taken over by another
    /// worker (its lease or its status moved on): the store tells which, so the log and the
    /// outcome metric do not call a takeover a dismissal.
    async fn why_cancelled(
        &self,
        id: &str,
        outcome: Result<String, UseCaseError>,
    ) -> Result<String, UseCaseError> {
        if !matches!(outcome, Err(UseCaseError::Cancelled)) || self.stopping() {
            return outcome;
        }
        match self.store.get(id).await {
            Ok(Some(job)) if job.status != JobStatus::Dismissed => {
                Err(UseCaseError::FinishedElsewhere)
            }
            _ => outcome,
        }
    }

    /// Stores the outcome of a job this process holds, waiting out a store outage.
    async fn record(&self, id: &str, outcome: Result<String, String>) -> Result<(), StoreError> {
        let finished = self
            .until_stored("the job's outcome", || {
                self.store.finish(id, Some(&self.owner), outcome.clone())
            })
            .await?;
        if !finished {
            tracing::info!("outcome not stored: the job was dismissed or finished meanwhile");
        }
        Ok(())
    }

    /// Runs the store operation `op` until it succeeds or fails for good. A busy or unreachable
    /// store (a failover, a restart, a network cut) is waited out with backoff, the caller's
    /// result kept in memory meanwhile; a shutdown ends the waiting after one more try.
    async fn until_stored<T, Fut>(
        &self,
        what: &str,
        mut op: impl FnMut() -> Fut,
    ) -> Result<T, StoreError>
    where
        Fut: std::future::Future<Output = Result<T, StoreError>>,
    {
        let mut wait = STORE_RETRY_FIRST;
        let mut stop = self.stop.subscribe();
        loop {
            match op().await {
                Err(StoreError::Busy(e)) if !self.stopping() => {
                    tracing::warn!(what, error = %e, retry_in_s = wait.as_secs_f64(), "cannot store yet; retrying");
                    tokio::select! {
                        () = tokio::time::sleep(wait) => {}
                        _ = stop.changed() => {}
                    }
                    wait = (wait * 2).min(STORE_RETRY_MAX);
                }
                other => return other,
            }
        }
    }

    /// Registers a job running in this process, for cancellation and live progress. A job
    /// claimed while a shutdown began starts cancelled: [`Self::shutdown`] cancels what is
    /// registered when it looks, and under the same lock this sees the stop it sent first
    /// (before, such a job ran to its end while the shutdown waited for it).
    fn track(&self, id: &str) -> Live {
        let live = Live {
            cancel: Arc::new(AtomicBool::new(false)),
            progress: Arc::new(AtomicU64::new(0f64.to_bits())),
        };
        let mut registered = self.live.lock().expect("live jobs");
        registered.insert(id.to_string(), live.clone());
        if self.stopping() {
            live.cancel.store(true, Ordering::Relaxed);
        }
        live
    }

    fn untrack(&self, id: &str) {
        self.live.lock().expect("live jobs").remove(id);
    }

    /// Awaits `work`, writing the live progress to the store meanwhile and renewing the lease
    /// of `chunk`, if any; a lease that cannot be renewed (the job was dismissed, or the chunk
    /// taken over) cancels the work.
    async fn with_ticks<T>(
        &self,
        job_id: &str,
        live: &Live,
        work: impl std::future::Future<Output = T>,
        chunk: Option<i64>,
    ) -> T {
        tokio::pin!(work);
        let mut tick = tokio::time::interval(PROGRESS_PERIOD);
        loop {
            tokio::select! {
                r = &mut work => return r,
                _ = tick.tick() => self.tick(job_id, live, chunk).await,
            }
        }
    }

    /// One trip to the store: the live progress, and the lease of `chunk` if the work holds
    /// one. A job no longer running or a lease that cannot be renewed cancels the work: the
    /// store, not this process's cancel flag alone, says whether a job is wanted (a dismissal
    /// can land before the worker registered the job, or on another replica).
    async fn tick(&self, job_id: &str, live: &Live, chunk: Option<i64>) {
        let wanted = async {
            let running = self.store.set_progress(job_id, live.progress()).await?;
            let leased = match chunk {
                Some(k) => {
                    self.store
                        .renew_chunk(job_id, k, &self.owner, self.lease_ms)
                        .await?
                }
                None => true,
            };
            Ok::<_, StoreError>(running && leased)
        }
        .await;
        match wanted {
            Ok(true) => {}
            Ok(false) => live.cancel.store(true, Ordering::Relaxed),
            Err(e) => tracing::warn!(error = %e, "cannot store progress or renew the lease"),
        }
    }

    /// Runs an assessment job; the result as JSON.
    async fn execute_assessment(
        &self,
        job: &JobRecord,
        live: &Live,
    ) -> Result<String, UseCaseError> {
        // Parsed and validated again (limits or sites may have changed since the job was
        // accepted) off the async runtime: a mission file and its legs against every building
        // take CPU time.
        let (request, ctx) = (job.request.clone(), self.engine.ctx.clone());
        let (req, routes) = tokio::task::spawn_blocking(move || {
            let req: AssessmentRequest =
                serde_json::from_str(&request).map_err(UseCaseError::stored("request"))?;
            let routes = crate::assess::validate_request(&req, &ctx)?;
            Ok::<_, UseCaseError>((req, routes))
        })
        .await
        .map_err(|e| UseCaseError::Task(format!("assessment validation: {e}")))??;
        let p = live.progress.clone();
        let report: Progress = Arc::new(move |done, total| {
            p.store(
                (done as f64 / total.max(1) as f64).to_bits(),
                Ordering::Relaxed,
            );
        });
        let run = self.engine.assess(
            Lane::Batch,
            Arc::new(req),
            routes,
            report,
            live.cancel.clone(),
        );
        let result = self.with_ticks(&job.id, live, run, None).await?;
        metrics::counter!("flightrisk_mc_runs_total")
            .increment(result.routes.iter().map(|r| r.runs).sum());
        serde_json::to_string(&result).map_err(UseCaseError::stored("result"))
    }

    /// Renews the leases of the jobs this process runs, three times per lease, until shutdown;
    /// a job whose lease cannot be renewed (dismissed, or taken over after this process
    /// stalled past its lease or could not reach the store) is cancelled here, and a takeover
    /// is given back as a lost attempt: this process was alive.
    pub fn spawn_lease_keeper(self: &Arc<Self>) -> tokio::task::JoinHandle<()> {
        let me = self.clone();
        tokio::spawn(async move {
            let mut stop = me.stop.subscribe();
            let period = Duration::from_millis((me.lease_ms / 3).max(1) as u64);
            let mut tick = tokio::time::interval(period);
            loop {
                tokio::select! {
                    _ = tick.tick() => {}
                    _ = stop.changed() => return,
                }
                for (id, live) in me.owned_jobs() {
                    match me.store.renew_job(&id, &me.owner, me.lease_ms).await {
                        Ok(true) => {}
                        Ok(false) => {
                            live.cancel.store(true, Ordering::Relaxed);
                            me.say_alive(&id).await;
                        }
                        Err(e) => tracing::warn!(job_id = %id, error = %e, "cannot renew a lease"),
                    }
                }
            }
        })
    }

    /// Tells the store that this process, whose job was taken over, was alive: the takeover is
    /// then not a lost attempt (many store outages must not add up to the crash-loop guard).
    async fn say_alive(&self, id: &str) {
        match self.store.alive_after_all(id, &self.owner).await {
            Ok(true) => {
                tracing::info!(job_id = %id, "job taken over while this process lived; not a lost attempt")
            }
            Ok(false) => {}
            Err(e) => tracing::warn!(job_id = %id, error = %e, "cannot give back a lost attempt"),
        }
    }

    /// The jobs (not helpers' chunks, which renew their own leases) this process runs.
    fn owned_jobs(&self) -> Vec<(String, Live)> {
        self.live
            .lock()
            .expect("live jobs")
            .iter()
            .filter(|(key, _)| !key.contains('/'))
            .map(|(key, live)| (key.clone(), live.clone()))
            .collect()
    }

    /// Deletes finished jobs older than the retention, every minute, until shutdown.
    pub fn spawn_retention(self: &Arc<Self>, retention_s: u64) -> tokio::task::JoinHandle<()> {
        let me = self.clone();
        tokio::spawn(async move {
            let mut stop = me.stop.subscribe();
            let mut tick = tokio::time::interval(Duration::from_secs(60));
            loop {
                tokio::select! {
                    _ = tick.tick() => {}
                    _ = stop.changed() => return,
                }
                let cutoff = now_ms() - (retention_s as i64).saturating_mul(1000);
                match me.store.purge_finished_before(cutoff).await {
                    Ok(0) => {}
                    Ok(n) => tracing::info!(purged = n, "expired jobs deleted"),
                    Err(e) => tracing::warn!(error = %e, "cannot purge expired jobs"),
                }
            }
        })
    }
}

/// Job metrics: how long each run of a job took and how it ended, by kind and outcome
/// (`successful`, `failed_invalid`, `failed_engine`, `dismissed`, `finished_elsewhere`,
/// `requeued_shutdown`, `requeued_store_busy`; the store counts `failed_crash_loop`), and the
/// attempt it was on.
fn record_outcome(
    job: &JobRecord,
    outcome: &Result<String, UseCaseError>,
    stopping: bool,
    seconds: f64,
) {
    let ended = match outcome {
        Ok(_) => "successful",
        Err(UseCaseError::Invalid(_)) => "failed_invalid",
        // The API's word: a client's DELETE dismisses a job (OGC API - Processes).
        Err(UseCaseError::Cancelled) if stopping => "requeued_shutdown",
        Err(UseCaseError::Cancelled) => "dismissed",
        Err(UseCaseError::FinishedElsewhere) => "finished_elsewhere",
        Err(UseCaseError::Store(StoreError::Busy(_))) => "requeued_store_busy",
        Err(_) => "failed_engine",
    };
    let kind = job.kind.as_str();
    metrics::histogram!("flightrisk_job_seconds", "kind" => kind, "outcome" => ended)
        .record(seconds);
    metrics::counter!("flightrisk_job_outcomes_total", "kind" => kind, "outcome" => ended)
        .increment(1);
    metrics::histogram!("flightrisk_job_attempt", "kind" => kind).record(job.attempts as f64);
}

/// This process's lease name: host, process id and a random tag (a restarted container keeps
/// its host name and often its pid).
fn process_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "host".into());
    let tag = &uuid::Uuid::new_v4().simple().to_string()[..6];
    format!("{host}-{}-{tag}", std::process::id())
}

/// The stored form of a failure: a [`JobError`] as JSON, with a public message only (what
/// clients see); the cause is logged.
pub(super) fn stored_failure(failure: &UseCaseError) -> String {
    let err = match failure {
        UseCaseError::Invalid(errors) => JobError {
            title: "invalid request".into(),
            detail: errors
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("; "),
        },
        // Store, tract or panic text stays in the log (with the job's id from the span).
        other => {
            tracing::error!(cause = %other, "job failed in the engine");
            JobError {
                title: "engine failure".into(),
                detail: "the engine failed while running this job; the cause is in the \
                             service's log under the job's id"
                    .into(),
            }
        }
    };
    serde_json::to_string(&err).unwrap_or_default()
}
