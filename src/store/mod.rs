//! The job store: the only module with SQL. Jobs, their chunks and their outcomes live in a
//! database so that an accepted job survives the process: one SQLite file ([`SqliteStore`],
//! the embedded default, for one host) or a PostgreSQL database ([`PgStore`]) that several
//! replicas share. [`JobStore`] is the one interface the service uses, whichever is behind it;
//! the same behaviour tests run against both.
//!
//! A worker claims a job under a lease it renews while it works; a job whose worker vanished
//! (a crash, a killed replica) is taken over by any worker once its lease runs out, and no
//! process takes over a job whose worker is alive. A job may be split into chunks (e.g. the
//! goals of a sweep), leased the same way, so several workers share a job, and finished
//! chunks are kept: a taken-over job redoes only what was not done.
//!
//! Files: [`model`] (what is stored: kinds, statuses, records), [`sqlite`] and [`postgres`]
//! (each backend's queries and migrations), `migrations/` (the SQL, applied by refinery).

pub mod model;
pub mod postgres;
pub mod sqlite;

pub use model::{
    CallbackAttempt, CallbackRecord, CallbackStatus, ChunkClaim, ChunkProgress, ChunkStatus,
    Insert, JobFilter, JobKind, JobRecord, JobStatus, KindFilter, scoped_idempotency_key,
};
pub use postgres::{PgStore, PoolSettings};
pub use sqlite::SqliteStore;

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

/// Times a job's worker may vanish under it (its lease ran out: a crash, a killed replica)
/// before the job fails instead of being run again. A clean shutdown's re-queue does not count.
pub const MAX_LOST_ATTEMPTS: i64 = 3;

/// The public reason of a job that used up its lost attempts.
pub const LOST_ERROR: &str =
    "the service stopped unexpectedly while running this job 3 times; it is not run again";

/// A store failure; never the caller's fault.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// Another process held the database past the busy timeout, or PostgreSQL's connection
    /// gave out or its pool had none free in time: worth retrying.
    #[error("job store busy: {0}")]
    Busy(#[source] StoreFault),
    /// I/O, corruption, a schema from a newer build.
    #[error("job store: {0}")]
    Failed(#[source] StoreFault),
}

/// What failed beneath the store, its source kept.
#[derive(Debug, thiserror::Error)]
pub enum StoreFault {
    #[error(transparent)]
    Sqlite(#[from] rusqlite::Error),
    /// tokio-postgres says "db error" and keeps the server's message in its source.
    #[error("{error}{detail}", error = .0, detail = postgres::source_detail(.0))]
    Postgres(#[from] tokio_postgres::Error),
    #[error("the PostgreSQL URL: {0}")]
    PostgresUrl(#[source] tokio_postgres::Error),
    #[error("PostgreSQL connection pool: {0}")]
    Pool(#[from] deadpool_postgres::PoolError),
    #[error("PostgreSQL connection pool: {0}")]
    PoolBuild(#[from] deadpool_postgres::BuildError),
    #[error("migrating {target}: {source}")]
    Migration {
        /// The SQLite file, or "PostgreSQL".
        target: String,
        source: refinery::Error,
    },
    /// Files of builds before refinery that stopped part-way up their ladder.
    #[error(
        "{} has schema version {version} of an early build, which this one cannot upgrade; \
         move it away and start with a new file",
        path.display()
    )]
    EarlySchema { path: PathBuf, version: i64 },
    #[error("store task: {0}")]
    Task(#[from] tokio::task::JoinError),
    #[error("store lock poisoned")]
    Poisoned,
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(bytes))
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// Jobs failed by the crash-loop guard (their worker vanished under each of them
/// [`MAX_LOST_ATTEMPTS`] times): logged, and counted with every other terminal job in
/// `flightrisk_job_outcomes_total` (outcome `failed_crash_loop`), since no worker runs them to
/// an end of their own.
fn record_crash_loop_failures(kinds: &[JobKind]) {
    if kinds.is_empty() {
        return;
    }
    tracing::error!(
        jobs = kinds.len(),
        "jobs failed: their worker vanished under each of them {MAX_LOST_ATTEMPTS} times"
    );
    for kind in kinds {
        metrics::counter!("flightrisk_job_outcomes_total", "kind" => kind.as_str(), "outcome" => "failed_crash_loop")
            .increment(1);
    }
}

/// The format of the job payloads this build writes and reads: the stored request, a sweep's
/// chunk results and the result. Raise it when a stored format changes in a way an older build
/// cannot read (a request field it would refuse, a result it could not parse). A build claims
/// only jobs, and chunks of jobs, stored in a format up to its own, so during a rolling upgrade
/// the older replicas leave the newer ones' jobs to them instead of failing them.
pub const PAYLOAD_VERSION: i64 = 1;

/// A job to store.
#[derive(Debug, Clone)]
pub struct NewJob {
    pub id: String,
    pub kind: JobKind,
    /// The request body, JSON.
    pub request: String,
    /// Scoped to `tenant`: another tenant's equal key is another key.
    pub idempotency_key: Option<String>,
    /// Whose it is (the API key's tenant); none on a server without keys.
    pub tenant: Option<String>,
    /// Refused ([`Insert::QueueFull`]) when this many jobs of its kind already wait.
    pub max_waiting: usize,
    /// The items of each chunk, if the job is split (a sweep's goals).
    pub chunks: Vec<Range<usize>>,
    /// Where to POST the job's webhook once it is final.
    pub callback_url: Option<String>,
    /// The format its payloads are written in: [`PAYLOAD_VERSION`] (another only where a test
    /// plays a replica of another build).
    pub payload_version: i64,
}

impl NewJob {
    /// Its idempotency key as both stores keep it: scoped to its tenant.
    pub fn stored_idempotency_key(&self) -> Option<String> {
        let key = self.idempotency_key.as_deref()?;
        Some(scoped_idempotency_key(self.tenant.as_deref(), key))
    }
}

/// Where the jobs live: `--db` is a file path (SQLite) or a `postgres://` URL.
#[derive(Clone, PartialEq, Eq)]
pub enum StoreLocation {
    Sqlite(PathBuf),
    Postgres(String),
}

impl StoreLocation {
    pub fn parse(db: &str) -> Self {
        if db.starts_with("postgres://") || db.starts_with("postgresql://") {
            Self::Postgres(db.to_owned())
        } else {
            Self::Sqlite(PathBuf::from(db))
        }
    }
}

impl std::fmt::Display for StoreLocation {
    /// The location as it may be logged: a URL's password is replaced by `***`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sqlite(path) => write!(f, "{}", path.display()),
            Self::Postgres(url) => f.write_str(&redact_password(url)),
        }
    }
}

impl std::fmt::Debug for StoreLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "StoreLocation({self})")
    }
}

/// `postgres://user:secret@host/db` as `postgres://user:***@host/db`.
fn redact_password(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_owned();
    };
    let authority_end = rest.find(['/', '?']).unwrap_or(rest.len());
    let (authority, tail) = rest.split_at(authority_end);
    match authority.rsplit_once('@') {
        Some((userinfo, host)) => match userinfo.split_once(':') {
            Some((user, _)) => format!("{scheme}://{user}:***@{host}{tail}"),
            None => url.to_owned(),
        },
        None => url.to_owned(),
    }
}

/// The store the service uses, whichever database is behind it. Every operation is one short
/// transaction; SQLite's run on tokio's blocking pool, so the runtime never waits on disk.
#[derive(Clone)]
pub struct JobStore {
    backend: Backend,
}

#[derive(Clone)]
enum Backend {
    Sqlite(Arc<Mutex<SqliteStore>>),
    Postgres(PgStore),
}

/// Runs `f` on the SQLite store off the async runtime.
async fn blocking<T, F>(db: &Arc<Mutex<SqliteStore>>, f: F) -> Result<T, StoreError>
where
    T: Send + 'static,
    F: FnOnce(&mut SqliteStore) -> Result<T, StoreError> + Send + 'static,
{
    let db = db.clone();
    tokio::task::spawn_blocking(move || {
        let mut store = db
            .lock()
            .map_err(|_| StoreError::Failed(StoreFault::Poisoned))?;
        f(&mut store)
    })
    .await
    .map_err(|e| StoreError::Failed(e.into()))?
}

/// One operation on whichever backend: both backends have the method `$call` names, with the
/// same parameters; SQLite's (synchronous) runs off the runtime, PostgreSQL's is awaited.
macro_rules! on_backend {
    ($self:ident, |$s:ident| $call:expr) => {
        match &$self.backend {
            Backend::Sqlite(db) => blocking(db, move |$s| $call).await,
            Backend::Postgres($s) => $call.await,
        }
    };
}

impl JobStore {
    /// Opens (creating and migrating) the store at `location`; `pool` sizes PostgreSQL's
    /// connection pool.
    pub async fn open(location: &StoreLocation, pool: PoolSettings) -> Result<Self, StoreError> {
        match location {
            StoreLocation::Sqlite(path) => {
                let path = path.clone();
                tokio::task::spawn_blocking(move || Self::open_sqlite(&path))
                    .await
                    .map_err(|e| StoreError::Failed(e.into()))?
            }
            StoreLocation::Postgres(url) => Ok(Self {
                backend: Backend::Postgres(PgStore::connect(url, pool).await?),
            }),
        }
    }

    /// Opens (creating and migrating) the SQLite file at `path`.
    pub fn open_sqlite(path: &Path) -> Result<Self, StoreError> {
        Ok(Self {
            backend: Backend::Sqlite(Arc::new(Mutex::new(SqliteStore::open(path)?))),
        })
    }

    /// Which backend this is, for logs and metrics.
    pub fn backend_name(&self) -> &'static str {
        match self.backend {
            Backend::Sqlite(_) => "sqlite",
            Backend::Postgres(_) => "postgres",
        }
    }

    /// Stores a new accepted job with its chunks and webhook, or resolves its idempotency key.
    pub async fn insert(&self, job: NewJob) -> Result<Insert, StoreError> {
        on_backend!(self, |s| s.insert(&job))
    }

    pub async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let id = id.to_owned();
        on_backend!(self, |s| s.get(&id))
    }

    /// Jobs newest first, a page of `limit` from `offset`, with the total count; those of
    /// `filter`'s kind, state and tenant where given.
    pub async fn list(
        &self,
        filter: &JobFilter,
        limit: usize,
        offset: usize,
    ) -> Result<(Vec<JobRecord>, usize), StoreError> {
        let filter = filter.clone();
        on_backend!(self, |s| s.list(&filter, limit, offset))
    }

    /// Claims the next job for `owner` (see [`SqliteStore::claim_next`]).
    pub async fn claim_next(
        &self,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Option<JobRecord>, StoreError> {
        self.claim_next_of(owner, lease_ms, KindFilter::Any).await
    }

    /// [`Self::claim_next`] of the kinds `filter` lets through (site builds have workers of
    /// their own, so an hour-long build never holds up a sweep).
    pub async fn claim_next_of(
        &self,
        owner: &str,
        lease_ms: i64,
        filter: KindFilter,
    ) -> Result<Option<JobRecord>, StoreError> {
        let owner = owner.to_owned();
        on_backend!(self, |s| s.claim_next(&owner, lease_ms, filter))
    }

    /// Extends `owner`'s lease on a running job; false when it moved on.
    pub async fn renew_job(
        &self,
        id: &str,
        owner: &str,
        lease_ms: i64,
    ) -> Result<bool, StoreError> {
        let (id, owner) = (id.to_owned(), owner.to_owned());
        on_backend!(self, |s| s.renew_job(&id, &owner, lease_ms))
    }

    /// Says that `owner`, which the job was taken from when its lease ran out, is alive after
    /// all (its lease ran out in a store outage or a stall): the takeover is not a lost
    /// attempt, so outages never add up to the crash-loop guard. True when one was given back.
    pub async fn alive_after_all(&self, id: &str, owner: &str) -> Result<bool, StoreError> {
        let (id, owner) = (id.to_owned(), owner.to_owned());
        on_backend!(self, |s| s.alive_after_all(&id, &owner))
    }

    /// Stores a running job's progress; false when the job is no longer running.
    pub async fn set_progress(&self, id: &str, progress: f64) -> Result<bool, StoreError> {
        let id = id.to_owned();
        on_backend!(self, |s| s.set_progress(&id, progress))
    }

    /// Records the outcome (result JSON, or the stored failure) of `owner`'s running job
    /// (`None`: whoever holds it); false when it was dismissed or finished meanwhile. An owner
    /// the job was last taken from may still record it: its outcome is the same (seeded), and
    /// the worker that took over stops at its next renewal instead of computing it again.
    pub async fn finish(
        &self,
        id: &str,
        owner: Option<&str>,
        outcome: Result<String, String>,
    ) -> Result<bool, StoreError> {
        let (id, owner) = (id.to_owned(), owner.map(str::to_owned));
        on_backend!(self, |s| s.finish(
            &id,
            owner.as_deref(),
            outcome.as_deref().map_err(|e| e.as_str())
        ))
    }

    /// Dismisses a job (OGC API - Processes' DELETE): an accepted or running one is cancelled
    /// (its worker learns of it at its next write), a finished one loses its result and keeps
    /// its finishing time (so retention purges it as before); a dismissed one stays as it is.
    /// The job as it is afterwards.
    pub async fn dismiss(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let id = id.to_owned();
        on_backend!(self, |s| s.dismiss(&id))
    }

    /// Puts `owner`'s running job back in the queue (graceful shutdown).
    pub async fn requeue(&self, id: &str, owner: &str) -> Result<(), StoreError> {
        let (id, owner) = (id.to_owned(), owner.to_owned());
        on_backend!(self, |s| s.requeue(&id, &owner))
    }

    /// Deletes final jobs that finished before `cutoff_ms`; how many.
    pub async fn purge_finished_before(&self, cutoff_ms: i64) -> Result<usize, StoreError> {
        on_backend!(self, |s| s.purge_finished_before(cutoff_ms))
    }

    /// Claims a chunk of job `job_id` (or of any running job) for `owner`.
    pub async fn claim_chunk(
        &self,
        job_id: Option<&str>,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Option<ChunkClaim>, StoreError> {
        let (job_id, owner) = (job_id.map(str::to_owned), owner.to_owned());
        on_backend!(self, |s| s.claim_chunk(job_id.as_deref(), &owner, lease_ms))
    }

    /// Extends `owner`'s lease on a chunk; false when the chunk or its job moved on.
    pub async fn renew_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        owner: &str,
        lease_ms: i64,
    ) -> Result<bool, StoreError> {
        let (job_id, owner) = (job_id.to_owned(), owner.to_owned());
        on_backend!(self, |s| s.renew_chunk(&job_id, chunk, &owner, lease_ms))
    }

    /// Stores a chunk's result as `owner`'s; false when it was done already.
    pub async fn complete_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        owner: &str,
        result: String,
    ) -> Result<bool, StoreError> {
        let (job_id, owner) = (job_id.to_owned(), owner.to_owned());
        on_backend!(self, |s| s.complete_chunk(&job_id, chunk, &owner, &result))
    }

    /// Gives `owner`'s chunk back for any worker to take.
    pub async fn release_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        owner: &str,
    ) -> Result<(), StoreError> {
        let (job_id, owner) = (job_id.to_owned(), owner.to_owned());
        on_backend!(self, |s| s.release_chunk(&job_id, chunk, &owner))
    }

    pub async fn chunk_progress(&self, job_id: &str) -> Result<ChunkProgress, StoreError> {
        let job_id = job_id.to_owned();
        on_backend!(self, |s| s.chunk_progress(&job_id))
    }

    /// Results of the job's done chunks, in chunk order.
    pub async fn chunk_results(&self, job_id: &str) -> Result<Vec<String>, StoreError> {
        let job_id = job_id.to_owned();
        on_backend!(self, |s| s.chunk_results(&job_id))
    }

    /// Who stored each done chunk's result: `(chunk, owner)` in chunk order.
    pub async fn chunk_done_by(&self, job_id: &str) -> Result<Vec<(i64, String)>, StoreError> {
        let job_id = job_id.to_owned();
        on_backend!(self, |s| s.chunk_done_by(&job_id))
    }

    /// The webhooks of the jobs `ids` (those that have one).
    pub async fn callbacks(&self, ids: Vec<String>) -> Result<Vec<CallbackRecord>, StoreError> {
        on_backend!(self, |s| s.callbacks(&ids))
    }

    /// Claims the webhook due soonest for `owner` (see [`SqliteStore::claim_callback`]).
    pub async fn claim_callback(
        &self,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Option<(CallbackRecord, JobRecord)>, StoreError> {
        let owner = owner.to_owned();
        on_backend!(self, |s| s.claim_callback(&owner, lease_ms))
    }

    /// Records `owner`'s attempt at job `job_id`'s webhook; false when another holds it now.
    pub async fn record_callback_attempt(
        &self,
        job_id: &str,
        owner: &str,
        attempt: CallbackAttempt,
    ) -> Result<bool, StoreError> {
        let (job_id, owner) = (job_id.to_owned(), owner.to_owned());
        on_backend!(self, |s| s
            .record_callback_attempt(&job_id, &owner, &attempt))
    }

    /// Jobs of every kind in every status, zeros included.
    pub async fn count_by_kind_and_status(
        &self,
    ) -> Result<Vec<(JobKind, JobStatus, usize)>, StoreError> {
        let found = on_backend!(self, |s| s.count_by_kind_and_status())?;
        Ok(JobKind::ALL
            .iter()
            .flat_map(|&k| JobStatus::ALL.iter().map(move |&s| (k, s)))
            .map(|(k, s)| {
                let n = found
                    .iter()
                    .find(|(fk, fs, _)| (*fk, *fs) == (k, s))
                    .map_or(0, |f| f.2);
                (k, s, n)
            })
            .collect())
    }

    /// Whether the database answers.
    pub async fn ping(&self) -> Result<(), StoreError> {
        on_backend!(self, |s| s.ping())
    }
}

#[cfg(test)]
mod tests;
