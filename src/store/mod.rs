//! The job store: the only module with SQL. One SQLite file (WAL mode), one `jobs` table, a
//! schema version in `PRAGMA user_version`. Calls are synchronous and short; async callers run
//! them through [`JobStore`]'s `spawn_blocking` wrappers so the runtime never waits on disk.
//!
//! Claiming a job is one UPDATE ... RETURNING on the oldest accepted row, so several workers (or,
//! with a shared database server later, several replicas) never run the same job twice.

use rusqlite::{Connection, OptionalExtension, params};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

/// Lifecycle of a job (the OGC API - Processes vocabulary).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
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

/// A store failure (I/O, corruption); never the caller's fault.
#[derive(Debug, thiserror::Error)]
#[error("job store: {0}")]
pub struct StoreError(String);

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        StoreError(e.to_string())
    }
}

const SCHEMA_VERSION: i64 = 1;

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
            return Err(StoreError(format!(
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
        let sha = sha256_hex(request.as_bytes());
        let tx = self.conn.transaction()?;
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

    /// Jobs newest first, `limit` from `offset`, with the total count.
    pub fn list(&self, limit: usize, offset: usize) -> Result<(Vec<JobRecord>, usize), StoreError> {
        let mut stmt = self.conn.prepare(&format!(
            "SELECT {COLUMNS} FROM jobs ORDER BY created_at_ms DESC, id DESC LIMIT ?1 OFFSET ?2"
        ))?;
        let jobs = stmt
            .query_map(params![limit as i64, offset as i64], row_to_job)?
            .collect::<Result<Vec<_>, _>>()?;
        let total: i64 = self
            .conn
            .query_row("SELECT COUNT(*) FROM jobs", [], |r| r.get(0))?;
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

    pub fn set_progress(&self, id: &str, progress: f64) -> Result<(), StoreError> {
        self.conn.execute(
            "UPDATE jobs SET progress = ?2 WHERE id = ?1 AND status = 'running'",
            params![id, progress],
        )?;
        Ok(())
    }

    /// Records the outcome of a running job; a job dismissed meanwhile stays dismissed.
    pub fn finish(&self, id: &str, outcome: Result<&str, &str>) -> Result<(), StoreError> {
        let (status, result, error, progress) = match outcome {
            Ok(r) => ("successful", Some(r), None, 1.0),
            Err(e) => ("failed", None, Some(e), 0.0),
        };
        self.conn.execute(
            "UPDATE jobs SET status = ?2, result = ?3, error = ?4, finished_at_ms = ?5,
                    progress = MAX(progress, ?6)
             WHERE id = ?1 AND status = 'running'",
            params![id, status, result, error, now_ms(), progress],
        )?;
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

    /// Puts every running job back in the queue: at start-up, those were interrupted.
    pub fn requeue_all_running(&self) -> Result<usize, StoreError> {
        Ok(self.conn.execute(
            "UPDATE jobs SET status = 'accepted', progress = 0 WHERE status = 'running'",
            [],
        )?)
    }

    /// Deletes final jobs that finished more than `retention_ms` ago.
    pub fn purge_finished_before(&self, cutoff_ms: i64) -> Result<usize, StoreError> {
        Ok(self.conn.execute(
            "DELETE FROM jobs WHERE status IN ('successful', 'failed', 'dismissed')
             AND finished_at_ms < ?1",
            params![cutoff_ms],
        )?)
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
                .map_err(|_| StoreError("store lock poisoned".into()))?;
            f(&mut store)
        })
        .await
        .map_err(|e| StoreError(format!("store task: {e}")))?
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_store() -> (Store, std::path::PathBuf) {
        let path = std::env::temp_dir().join(format!(
            "flightrisk-store-{}-{}.sqlite",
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

    #[test]
    fn a_dismissed_running_job_stays_dismissed() {
        let (mut s, path) = temp_store();
        s.insert("a", "assessment", "{}", None, 10).unwrap();
        assert_eq!(
            s.insert("b", "assessment", "{}", None, 0).unwrap(),
            Insert::QueueFull { waiting: 1 }
        );
        s.claim_next().unwrap();
        assert_eq!(
            s.dismiss("a").unwrap().unwrap().status,
            JobStatus::Dismissed
        );
        s.finish("a", Ok("{}")).unwrap();
        assert_eq!(s.get("a").unwrap().unwrap().status, JobStatus::Dismissed);
        let counts = s.count_by_status().unwrap();
        assert!(counts.contains(&(JobStatus::Dismissed, 1)));
        drop(s);
        let _ = std::fs::remove_file(&path);
    }
}
