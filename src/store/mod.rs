//! The job store: the only module with SQL. One SQLite file (WAL mode), one `jobs` table, a
//! schema version in `PRAGMA user_version`. Calls are synchronous and short; async callers run
//! them through [`JobStore`]'s `spawn_blocking` wrappers so the runtime never waits on disk.
//!
//! Claiming a job is one UPDATE ... RETURNING on the oldest accepted row, so several workers (or,
//! with a shared database server later, several replicas) never run the same job twice.
//!
//! A job may be split into chunks (`job_chunks`, e.g. the goals of a sweep): a worker claims one
//! chunk at a time under a lease it renews while working, so workers of any replica can share a
//! job, a chunk whose worker vanished is taken over when its lease runs out, and finished chunks
//! are kept: a restarted job redoes only what was not done.

use rusqlite::{Connection, OptionalExtension, params};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

/// Times the process may die under one job (the job found running at start-up) before the job
/// fails instead of being run again. A clean shutdown's re-queue does not count.
pub const MAX_LOST_ATTEMPTS: i64 = 3;

/// The public reason of a job that used up its lost attempts.
pub const LOST_ERROR: &str =
    "the service stopped unexpectedly while running this job 3 times; it is not run again";

/// Lifecycle of a job (the OGC API - Processes vocabulary).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JobStatus {
    Accepted,
    Running,
    Successful,
    Failed,
    Dismissed,
}

impl JobStatus {
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Accepted,
        JobStatus::Running,
        JobStatus::Successful,
        JobStatus::Failed,
        JobStatus::Dismissed,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Accepted => "accepted",
            JobStatus::Running => "running",
            JobStatus::Successful => "successful",
            JobStatus::Failed => "failed",
            JobStatus::Dismissed => "dismissed",
        }
    }

    fn parse(s: &str) -> rusqlite::Result<Self> {
        Self::ALL
            .into_iter()
            .find(|v| v.as_str() == s)
            .ok_or_else(|| {
                rusqlite::Error::InvalidColumnType(0, s.into(), rusqlite::types::Type::Text)
            })
    }

    /// Whether the job will not change any more.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            JobStatus::Successful | JobStatus::Failed | JobStatus::Dismissed
        )
    }
}

/// One stored job.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRecord {
    pub id: String,
    /// Stable name of the job kind, e.g. `assessment`.
    pub kind: String,
    pub status: JobStatus,
    /// The request body, JSON.
    pub request: String,
    /// SHA-256 of the request body (idempotency checks).
    pub request_sha256: String,
    pub idempotency_key: Option<String>,
    pub progress: f64,
    pub created_at_ms: i64,
    pub started_at_ms: Option<i64>,
    pub finished_at_ms: Option<i64>,
    /// The result, JSON, when successful.
    pub result: Option<String>,
    /// Why it failed.
    pub error: Option<String>,
    /// How many times a worker started it (more than 1 after a restart).
    pub attempts: i64,
}

/// What an insert did.
#[derive(Debug, Clone, PartialEq)]
pub enum Insert {
    Created(JobRecord),
    /// The idempotency key was used before with the same body: the first job.
    Existing(JobRecord),
    /// The idempotency key was used before with a different body.
    KeyConflict,
    /// `waiting` jobs are already accepted, the most allowed.
    QueueFull {
        waiting: usize,
    },
}

/// A chunk a worker holds.
#[derive(Debug, Clone, PartialEq)]
pub struct ChunkClaim {
    pub job_id: String,
    pub chunk: i64,
    /// The items (e.g. goal indices) it covers.
    pub items: std::ops::Range<usize>,
}

/// Chunks and items of a job, all and done.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkProgress {
    pub chunks: usize,
    pub done_chunks: usize,
    pub items: usize,
    pub done_items: usize,
}

impl ChunkProgress {
    pub fn all_done(&self) -> bool {
        self.done_chunks == self.chunks
    }
}

/// A store failure; never the caller's fault.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// Another process held the database past the busy timeout: worth retrying.
    #[error("job store busy: {0}")]
    Busy(String),
    /// I/O, corruption, a schema from a newer build.
    #[error("job store: {0}")]
    Failed(String),
}

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        use rusqlite::ErrorCode::{DatabaseBusy, DatabaseLocked};
        match e.sqlite_error_code() {
            Some(DatabaseBusy | DatabaseLocked) => StoreError::Busy(e.to_string()),
            _ => StoreError::Failed(e.to_string()),
        }
    }
}

const SCHEMA_VERSION: i64 = 3;

const COLUMNS: &str = "id, kind, status, request, request_sha256, idempotency_key, progress, \
                       created_at_ms, started_at_ms, finished_at_ms, result, error, attempts";

fn row_to_job(r: &rusqlite::Row<'_>) -> rusqlite::Result<JobRecord> {
    Ok(JobRecord {
        id: r.get(0)?,
        kind: r.get(1)?,
        status: JobStatus::parse(&r.get::<_, String>(2)?)?,
        request: r.get(3)?,
        request_sha256: r.get(4)?,
        idempotency_key: r.get(5)?,
        progress: r.get(6)?,
        created_at_ms: r.get(7)?,
        started_at_ms: r.get(8)?,
        finished_at_ms: r.get(9)?,
        result: r.get(10)?,
        error: r.get(11)?,
        attempts: r.get(12)?,
    })
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// The synchronous store.
pub struct Store {
    conn: Connection,
}

impl Store {
    /// Opens (creating and migrating) the database at `path`.
    pub fn open(path: &Path) -> Result<Self, StoreError> {
        let conn = Connection::open(path)?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        let version: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
        if version > SCHEMA_VERSION {
            return Err(StoreError::Failed(format!(
                "{} has schema version {version}; this build knows {SCHEMA_VERSION}",
                path.display()
            )));
        }
        if version < 1 {
            conn.execute_batch(
                "CREATE TABLE IF NOT EXISTS jobs (
                    id TEXT PRIMARY KEY,
                    kind TEXT NOT NULL,
                    status TEXT NOT NULL,
                    request TEXT NOT NULL,
                    request_sha256 TEXT NOT NULL,
                    idempotency_key TEXT UNIQUE,
                    progress REAL NOT NULL DEFAULT 0,
                    created_at_ms INTEGER NOT NULL,
                    started_at_ms INTEGER,
                    finished_at_ms INTEGER,
                    result TEXT,
                    error TEXT,
                    attempts INTEGER NOT NULL DEFAULT 0
                 );
                 CREATE INDEX IF NOT EXISTS jobs_status_created ON jobs (status, created_at_ms);
                 PRAGMA user_version = 1;",
            )?;
        }
        if version < 2 {
            conn.execute_batch(
                "CREATE TABLE IF NOT EXISTS job_chunks (
                    job_id TEXT NOT NULL,
                    chunk INTEGER NOT NULL,
                    -- The chunk's items [item_start, item_end), e.g. goal indices.
                    item_start INTEGER NOT NULL,
                    item_end INTEGER NOT NULL,
                    status TEXT NOT NULL,
                    lease_until_ms INTEGER,
                    result TEXT,
                    PRIMARY KEY (job_id, chunk)
                 );
                 PRAGMA user_version = 2;",
            )?;
        }
        if version < 3 {
            // Starts that ended with the process gone (found running at start-up).
            conn.execute_batch(
                "ALTER TABLE jobs ADD COLUMN lost_attempts INTEGER NOT NULL DEFAULT 0;
                 PRAGMA user_version = 3;",
            )?;
        }
        Ok(Self { conn })
    }

    /// Stores a new accepted job unless `max_waiting` jobs already wait, or resolves its
    /// idempotency key (a retry finds its job even when the queue is full).
    pub fn insert(
        &mut self,
        id: &str,
        kind: &str,
        request: &str,
        idempotency_key: Option<&str>,
        max_waiting: usize,
    ) -> Result<Insert, StoreError> {
        self.insert_chunked(id, kind, request, idempotency_key, max_waiting, &[])
    }

    /// [`Store::insert`] with the job's chunks, each a range of items, stored with it in one
    /// transaction.
    pub fn insert_chunked(
        &mut self,
        id: &str,
        kind: &str,
        request: &str,
        idempotency_key: Option<&str>,
        max_waiting: usize,
        chunks: &[std::ops::Range<usize>],
    ) -> Result<Insert, StoreError> {
        let sha = sha256_hex(request.as_bytes());
        // IMMEDIATE: the write lock is taken (waiting up to the busy timeout) before the reads
        // it depends on. A deferred transaction upgrading its read lock gets SQLITE_BUSY at
        // once when another process writes, without waiting.
        let tx = self
            .conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        if let Some(key) = idempotency_key {
            let existing = tx
                .query_row(
                    &format!("SELECT {COLUMNS} FROM jobs WHERE idempotency_key = ?1"),
                    params![key],
                    row_to_job,
                )
                .optional()?;
            if let Some(job) = existing {
                return Ok(if job.request_sha256 == sha && job.kind == kind {
                    Insert::Existing(job)
                } else {
                    Insert::KeyConflict
                });
            }
        }
        let waiting: i64 = tx.query_row(
            "SELECT COUNT(*) FROM jobs WHERE status = 'accepted'",
            [],
            |r| r.get(0),
        )?;
        if waiting as usize >= max_waiting {
            return Ok(Insert::QueueFull {
                waiting: waiting as usize,
            });
        }
        tx.execute(
            "INSERT INTO jobs (id, kind, status, request, request_sha256, idempotency_key, created_at_ms)
             VALUES (?1, ?2, 'accepted', ?3, ?4, ?5, ?6)",
            params![id, kind, request, sha, idempotency_key, now_ms()],
        )?;
        {
            let mut add = tx.prepare(
                "INSERT INTO job_chunks (job_id, chunk, item_start, item_end, status)
                 VALUES (?1, ?2, ?3, ?4, 'pending')",
            )?;
            for (k, r) in chunks.iter().enumerate() {
                add.execute(params![id, k as i64, r.start as i64, r.end as i64])?;
            }
        }
        let job = tx.query_row(
            &format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1"),
            params![id],
            row_to_job,
        )?;
        tx.commit()?;
        Ok(Insert::Created(job))
    }

    pub fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        Ok(self
            .conn
            .query_row(
                &format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1"),
                params![id],
                row_to_job,
            )
            .optional()?)
    }

    /// Jobs newest first, `limit` from `offset`, with the total count; only those of `kind`
    /// and in `status` where given.
    pub fn list(
        &self,
        kind: Option<&str>,
        status: Option<JobStatus>,
        limit: usize,
        offset: usize,
    ) -> Result<(Vec<JobRecord>, usize), StoreError> {
        const FILTER: &str = "(?1 IS NULL OR kind = ?1) AND (?2 IS NULL OR status = ?2)";
        let status = status.map(JobStatus::as_str);
        let mut stmt = self.conn.prepare(&format!(
            "SELECT {COLUMNS} FROM jobs WHERE {FILTER}
             ORDER BY created_at_ms DESC, id DESC LIMIT ?3 OFFSET ?4"
        ))?;
        let jobs = stmt
            .query_map(
                params![kind, status, limit as i64, offset as i64],
                row_to_job,
            )?
            .collect::<Result<Vec<_>, _>>()?;
        let total: i64 = self.conn.query_row(
            &format!("SELECT COUNT(*) FROM jobs WHERE {FILTER}"),
            params![kind, status],
            |r| r.get(0),
        )?;
        Ok((jobs, total as usize))
    }

    /// Marks the oldest accepted job running and returns it.
    pub fn claim_next(&mut self) -> Result<Option<JobRecord>, StoreError> {
        Ok(self
            .conn
            .query_row(
                &format!(
                    "UPDATE jobs SET status = 'running', started_at_ms = ?1, progress = 0,
                            attempts = attempts + 1
                     WHERE id = (SELECT id FROM jobs WHERE status = 'accepted'
                                 ORDER BY created_at_ms, id LIMIT 1)
                     RETURNING {COLUMNS}"
                ),
                params![now_ms()],
                row_to_job,
            )
            .optional()?)
    }

    /// Stores a running job's progress; false when the job is no longer running (dismissed,
    /// finished elsewhere, or re-queued), so whoever works on it can stop.
    pub fn set_progress(&self, id: &str, progress: f64) -> Result<bool, StoreError> {
        Ok(self.conn.execute(
            "UPDATE jobs SET progress = ?2 WHERE id = ?1 AND status = 'running'",
            params![id, progress],
        )? == 1)
    }

    /// Records the outcome of a running job; a job dismissed meanwhile stays dismissed.
    pub fn finish(&self, id: &str, outcome: Result<&str, &str>) -> Result<(), StoreError> {
        let (status, result, error, progress) = match outcome {
            Ok(r) => ("successful", Some(r), None, 1.0),
            Err(e) => ("failed", None, Some(e), 0.0),
        };
        let tx = self.conn.unchecked_transaction()?;
        let finished = tx.execute(
            "UPDATE jobs SET status = ?2, result = ?3, error = ?4, finished_at_ms = ?5,
                    progress = MAX(progress, ?6)
             WHERE id = ?1 AND status = 'running'",
            params![id, status, result, error, now_ms(), progress],
        )?;
        if finished == 1 && outcome.is_ok() {
            // The result holds everything the chunks held.
            tx.execute("DELETE FROM job_chunks WHERE job_id = ?1", params![id])?;
        }
        tx.commit()?;
        Ok(())
    }

    /// Dismisses an accepted or running job; returns the job as it is afterwards.
    pub fn dismiss(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        self.conn.execute(
            "UPDATE jobs SET status = 'dismissed', finished_at_ms = ?2
             WHERE id = ?1 AND status IN ('accepted', 'running')",
            params![id, now_ms()],
        )?;
        self.get(id)
    }

    /// Puts a running job back in the queue (shutdown, or a worker that died).
    pub fn requeue(&self, id: &str) -> Result<(), StoreError> {
        self.conn.execute(
            "UPDATE jobs SET status = 'accepted', progress = 0 WHERE id = ?1 AND status = 'running'",
            params![id],
        )?;
        Ok(())
    }

    /// Puts every running job back in the queue, and their claimed chunks back to pending: at
    /// start-up of a single-process store, those were interrupted. (Replicas sharing a store
    /// skip this and rely on chunk leases running out.) A job the process has now died under
    /// [`MAX_LOST_ATTEMPTS`] times fails with that reason instead: a job that crashes the
    /// service must not crash-loop it. Returns how many jobs were found running.
    pub fn requeue_all_running(&self) -> Result<usize, StoreError> {
        self.conn.execute(
            "UPDATE job_chunks SET status = 'pending', lease_until_ms = NULL
             WHERE status = 'running'",
            [],
        )?;
        let found = self.conn.execute(
            "UPDATE jobs SET status = 'accepted', progress = 0, lost_attempts = lost_attempts + 1
             WHERE status = 'running'",
            [],
        )?;
        let gave_up = self.conn.execute(
            "UPDATE jobs SET status = 'failed', finished_at_ms = ?1, error = ?3
             WHERE status = 'accepted' AND lost_attempts >= ?2",
            params![now_ms(), MAX_LOST_ATTEMPTS, LOST_ERROR],
        )?;
        if gave_up > 0 {
            tracing::error!(
                jobs = gave_up,
                "jobs failed: the process died under each of them {MAX_LOST_ATTEMPTS} times"
            );
        }
        Ok(found)
    }

    /// Deletes final jobs that finished before `cutoff_ms`, with their chunks.
    pub fn purge_finished_before(&self, cutoff_ms: i64) -> Result<usize, StoreError> {
        let tx = self.conn.unchecked_transaction()?;
        tx.execute(
            "DELETE FROM job_chunks WHERE job_id IN (SELECT id FROM jobs
             WHERE status IN ('successful', 'failed', 'dismissed') AND finished_at_ms < ?1)",
            params![cutoff_ms],
        )?;
        let n = tx.execute(
            "DELETE FROM jobs WHERE status IN ('successful', 'failed', 'dismissed')
             AND finished_at_ms < ?1",
            params![cutoff_ms],
        )?;
        tx.commit()?;
        Ok(n)
    }

    /// Claims a chunk of a running job `job_id` (or, with `None`, of any running job) that is
    /// pending or whose lease ran out, leasing it for `lease_ms`.
    pub fn claim_chunk(
        &mut self,
        job_id: Option<&str>,
        lease_ms: i64,
    ) -> Result<Option<ChunkClaim>, StoreError> {
        let now = now_ms();
        Ok(self
            .conn
            .query_row(
                "UPDATE job_chunks SET status = 'running', lease_until_ms = ?1
                 WHERE rowid = (
                    SELECT c.rowid FROM job_chunks c JOIN jobs j ON j.id = c.job_id
                    WHERE j.status = 'running' AND (?2 IS NULL OR c.job_id = ?2)
                      AND (c.status = 'pending' OR (c.status = 'running' AND c.lease_until_ms < ?3))
                    ORDER BY j.created_at_ms, c.job_id, c.chunk LIMIT 1)
                 RETURNING job_id, chunk, item_start, item_end",
                params![now + lease_ms, job_id, now],
                |r| {
                    Ok(ChunkClaim {
                        job_id: r.get(0)?,
                        chunk: r.get(1)?,
                        items: r.get::<_, i64>(2)? as usize..r.get::<_, i64>(3)? as usize,
                    })
                },
            )
            .optional()?)
    }

    /// Extends the lease of a chunk this worker holds; false when the chunk or its job moved on
    /// (the job was dismissed, or another worker took the chunk over).
    pub fn renew_chunk(&self, job_id: &str, chunk: i64, lease_ms: i64) -> Result<bool, StoreError> {
        Ok(self.conn.execute(
            "UPDATE job_chunks SET lease_until_ms = ?3
             WHERE job_id = ?1 AND chunk = ?2 AND status = 'running'
               AND (SELECT status FROM jobs WHERE id = ?1) = 'running'",
            params![job_id, chunk, now_ms() + lease_ms],
        )? == 1)
    }

    /// Stores a chunk's result; false when it was done already (by a worker that took over).
    pub fn complete_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        result: &str,
    ) -> Result<bool, StoreError> {
        Ok(self.conn.execute(
            "UPDATE job_chunks SET status = 'done', result = ?3, lease_until_ms = NULL
             WHERE job_id = ?1 AND chunk = ?2 AND status != 'done'",
            params![job_id, chunk, result],
        )? == 1)
    }

    /// Gives a claimed chunk back (shutdown, cancellation) for any worker to take.
    pub fn release_chunk(&self, job_id: &str, chunk: i64) -> Result<(), StoreError> {
        self.conn.execute(
            "UPDATE job_chunks SET status = 'pending', lease_until_ms = NULL
             WHERE job_id = ?1 AND chunk = ?2 AND status = 'running'",
            params![job_id, chunk],
        )?;
        Ok(())
    }

    /// How the job's chunks stand.
    pub fn chunk_progress(&self, job_id: &str) -> Result<ChunkProgress, StoreError> {
        Ok(self.conn.query_row(
            "SELECT COUNT(*), COALESCE(SUM(status = 'done'), 0),
                    COALESCE(SUM(item_end - item_start), 0),
                    COALESCE(SUM(CASE WHEN status = 'done' THEN item_end - item_start END), 0)
             FROM job_chunks WHERE job_id = ?1",
            params![job_id],
            |r| {
                Ok(ChunkProgress {
                    chunks: r.get::<_, i64>(0)? as usize,
                    done_chunks: r.get::<_, i64>(1)? as usize,
                    items: r.get::<_, i64>(2)? as usize,
                    done_items: r.get::<_, i64>(3)? as usize,
                })
            },
        )?)
    }

    /// Results of the job's done chunks, in chunk order.
    pub fn chunk_results(&self, job_id: &str) -> Result<Vec<String>, StoreError> {
        let mut stmt = self.conn.prepare(
            "SELECT result FROM job_chunks WHERE job_id = ?1 AND status = 'done' ORDER BY chunk",
        )?;
        let rows = stmt
            .query_map(params![job_id], |r| r.get::<_, String>(0))?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(rows)
    }

    /// Number of jobs in each status.
    pub fn count_by_status(&self) -> Result<Vec<(JobStatus, usize)>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT status, COUNT(*) FROM jobs GROUP BY status")?;
        let counts = stmt
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?)))?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(JobStatus::ALL
            .into_iter()
            .map(|s| {
                let n = counts
                    .iter()
                    .find(|(name, _)| name == s.as_str())
                    .map_or(0, |(_, n)| *n as usize);
                (s, n)
            })
            .collect())
    }
}

/// The store shared by the async service: every call runs on tokio's blocking pool.
#[derive(Clone)]
pub struct JobStore {
    inner: Arc<Mutex<Store>>,
}

impl JobStore {
    pub fn open(path: &Path) -> Result<Self, StoreError> {
        Ok(Self {
            inner: Arc::new(Mutex::new(Store::open(path)?)),
        })
    }

    /// Runs `f` on the store off the async runtime.
    pub async fn call<T, F>(&self, f: F) -> Result<T, StoreError>
    where
        T: Send + 'static,
        F: FnOnce(&mut Store) -> Result<T, StoreError> + Send + 'static,
    {
        let inner = self.inner.clone();
        tokio::task::spawn_blocking(move || {
            let mut store = inner
                .lock()
                .map_err(|_| StoreError::Failed("store lock poisoned".into()))?;
            f(&mut store)
        })
        .await
        .map_err(|e| StoreError::Failed(format!("store task: {e}")))?
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_store() -> (Store, std::path::PathBuf) {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!(
            "flightrisk-store-{}-{}-{n}.sqlite",
            std::process::id(),
            now_ms()
        ));
        (Store::open(&path).unwrap(), path)
    }

    #[test]
    fn lifecycle_idempotency_and_requeue() {
        let (mut s, path) = temp_store();
        let Insert::Created(a) = s.insert("a", "assessment", "{}", Some("k"), 10).unwrap() else {
            panic!()
        };
        assert_eq!(a.status, JobStatus::Accepted);
        assert_eq!(
            s.insert("b", "assessment", "{}", Some("k"), 10).unwrap(),
            Insert::Existing(a.clone())
        );
        assert_eq!(
            s.insert("c", "assessment", "{\"x\":1}", Some("k"), 10)
                .unwrap(),
            Insert::KeyConflict
        );
        let claimed = s.claim_next().unwrap().unwrap();
        assert_eq!(
            (claimed.id.as_str(), claimed.status),
            ("a", JobStatus::Running)
        );
        assert!(s.claim_next().unwrap().is_none(), "one job, claimed once");
        assert_eq!(s.requeue_all_running().unwrap(), 1);
        let again = s.claim_next().unwrap().unwrap();
        assert_eq!(again.attempts, 2);
        s.finish("a", Ok("{\"r\":1}")).unwrap();
        let done = s.get("a").unwrap().unwrap();
        assert_eq!(done.status, JobStatus::Successful);
        assert_eq!(done.result.as_deref(), Some("{\"r\":1}"));
        // A finished job cannot be dismissed or finished again.
        assert_eq!(
            s.dismiss("a").unwrap().unwrap().status,
            JobStatus::Successful
        );
        s.finish("a", Err("late")).unwrap();
        assert_eq!(s.get("a").unwrap().unwrap().status, JobStatus::Successful);
        assert_eq!(s.purge_finished_before(now_ms() + 1).unwrap(), 1);
        assert!(s.get("a").unwrap().is_none());
        drop(s);
        let _ = std::fs::remove_file(&path);
    }

    /// A job that kills the process under it is run MAX_LOST_ATTEMPTS times, then fails with a
    /// reason; a clean shutdown's re-queue does not use up an attempt.
    #[test]
    fn a_job_that_keeps_killing_the_process_fails() {
        let (mut s, path) = temp_store();
        s.insert("p", "sweep", "{}", None, 10).unwrap();
        s.claim_next().unwrap().unwrap();
        s.requeue("p").unwrap(); // graceful shutdown
        for _ in 0..MAX_LOST_ATTEMPTS {
            assert_eq!(s.claim_next().unwrap().unwrap().id, "p");
            assert_eq!(s.requeue_all_running().unwrap(), 1); // the start after a crash
        }
        assert!(s.claim_next().unwrap().is_none());
        let failed = s.get("p").unwrap().unwrap();
        assert_eq!(failed.status, JobStatus::Failed);
        assert_eq!(failed.error.as_deref(), Some(LOST_ERROR));
        assert_eq!(failed.attempts, MAX_LOST_ATTEMPTS + 1);
        assert!(LOST_ERROR.contains(&MAX_LOST_ATTEMPTS.to_string()));
        drop(s);
        let _ = std::fs::remove_file(&path);
    }

    /// Two connections (as two processes would) submitting at once into one file: every
    /// submission is stored, none answers "database is locked".
    #[test]
    fn two_writers_on_one_file_lose_no_submission() {
        let (s, path) = temp_store();
        drop(s);
        let writers: Vec<_> = (0..2)
            .map(|w| {
                let path = path.clone();
                std::thread::spawn(move || {
                    let mut s = Store::open(&path).unwrap();
                    (0..150)
                        .filter(|i| {
                            let id = format!("w{w}-{i}");
                            let key = format!("key-{w}-{i}");
                            let chunks = [0..16, 16..20];
                            let r =
                                s.insert_chunked(&id, "sweep", "{}", Some(&key), 100_000, &chunks);
                            if let Err(e) = &r {
                                eprintln!("{id}: {e}");
                            }
                            matches!(r, Ok(Insert::Created(_)))
                        })
                        .count()
                })
            })
            .collect();
        let stored: usize = writers.into_iter().map(|w| w.join().unwrap()).sum();
        assert_eq!(stored, 300);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn chunks_are_leased_once_taken_over_after_expiry_and_survive_a_restart() {
        let (mut s, path) = temp_store();
        s.insert_chunked("a", "sweep", "{}", None, 10, &[0..10, 10..20, 20..25])
            .unwrap();
        assert!(
            s.claim_chunk(None, 60_000).unwrap().is_none(),
            "job not running yet"
        );
        s.claim_next().unwrap().unwrap();
        let c0 = s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
        assert_eq!((c0.chunk, c0.items.clone()), (0, 0..10));
        let c1 = s.claim_chunk(None, -1).unwrap().unwrap();
        assert_eq!(c1.chunk, 1, "another worker gets the next chunk");
        // Chunk 1's lease has run out: a third worker takes it over.
        let c1b = s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
        assert_eq!(c1b.chunk, 1);
        assert!(s.complete_chunk("a", 0, "[0]").unwrap());
        assert!(s.complete_chunk("a", 1, "[1]").unwrap());
        assert!(!s.complete_chunk("a", 1, "[1 again]").unwrap(), "done once");
        let p = s.chunk_progress("a").unwrap();
        assert_eq!(
            (p.chunks, p.done_chunks, p.items, p.done_items),
            (3, 2, 25, 20)
        );
        // Restart: the job is queued again, done chunks stay done, chunk 2 is left.
        s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
        s.requeue_all_running().unwrap();
        s.claim_next().unwrap().unwrap();
        let c2 = s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
        assert_eq!(c2.chunk, 2);
        assert!(s.claim_chunk(Some("a"), 60_000).unwrap().is_none());
        assert!(s.renew_chunk("a", 2, 60_000).unwrap());
        s.release_chunk("a", 2).unwrap();
        assert!(!s.renew_chunk("a", 2, 60_000).unwrap(), "released");
        assert_eq!(s.chunk_results("a").unwrap(), ["[0]", "[1]"]);
        // A dismissed job's chunks are not handed out or renewed.
        let c2 = s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
        s.dismiss("a").unwrap();
        assert!(!s.renew_chunk("a", c2.chunk, 60_000).unwrap());
        assert!(s.claim_chunk(None, 60_000).unwrap().is_none());
        assert_eq!(s.purge_finished_before(now_ms() + 1).unwrap(), 1);
        assert_eq!(s.chunk_progress("a").unwrap().chunks, 0, "chunks purged");
        drop(s);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_dismissed_running_job_stays_dismissed() {
        let (mut s, path) = temp_store();
        s.insert("a", "assessment", "{}", None, 10).unwrap();
        assert_eq!(
            s.insert("b", "assessment", "{}", None, 0).unwrap(),
            Insert::QueueFull { waiting: 1 }
        );
        s.claim_next().unwrap();
        assert!(s.set_progress("a", 0.5).unwrap());
        assert_eq!(
            s.dismiss("a").unwrap().unwrap().status,
            JobStatus::Dismissed
        );
        assert!(
            !s.set_progress("a", 0.6).unwrap(),
            "the worker learns of it"
        );
        s.finish("a", Ok("{}")).unwrap();
        assert_eq!(s.get("a").unwrap().unwrap().status, JobStatus::Dismissed);
        let counts = s.count_by_status().unwrap();
        assert!(counts.contains(&(JobStatus::Dismissed, 1)));
        s.insert("c", "sweep", "{}", None, 10).unwrap();
        let ids = |kind, status| {
            let (jobs, total) = s.list(kind, status, 10, 0).unwrap();
            assert_eq!(jobs.len(), total);
            jobs.into_iter().map(|j| j.id).collect::<Vec<_>>()
        };
        assert_eq!(ids(None, None), ["c", "a"]);
        assert_eq!(ids(Some("sweep"), None), ["c"]);
        assert_eq!(ids(None, Some(JobStatus::Dismissed)), ["a"]);
        assert!(ids(Some("sweep"), Some(JobStatus::Dismissed)).is_empty());
        drop(s);
        let _ = std::fs::remove_file(&path);
    }
}
