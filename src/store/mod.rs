//! The job store: the only module with SQL. Jobs, their chunks and their outcomes live in a
//! database so that an accepted job survives the process; today that is one SQLite file
//! ([`SqliteStore`]). Calls are synchronous and short; async callers run them through
//! [`JobStore::call`], on tokio's blocking pool, so the runtime never waits on disk.
//!
//! A job may be split into chunks (e.g. the goals of a sweep): a worker claims one chunk at a
//! time under a lease it renews while working, so several workers share a job, a chunk whose
//! worker vanished is taken over when its lease runs out, and finished chunks are kept: a
//! restarted job redoes only what was not done.
//!
//! Files: [`model`] (what is stored: kinds, statuses, records), [`sqlite`] (queries and
//! migrations of the SQLite backend), `migrations/` (the SQL, applied by refinery).

pub mod model;
pub mod sqlite;

pub use model::{ChunkClaim, ChunkProgress, ChunkStatus, Insert, JobKind, JobRecord, JobStatus};
pub use sqlite::SqliteStore;

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

/// Times the process may die under one job (the job found running at start-up) before the job
/// fails instead of being run again. A clean shutdown's re-queue does not count.
pub const MAX_LOST_ATTEMPTS: i64 = 3;

/// The public reason of a job that used up its lost attempts.
pub const LOST_ERROR: &str =
    "the service stopped unexpectedly while running this job 3 times; it is not run again";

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

/// The store shared by the async service: every call runs on tokio's blocking pool.
#[derive(Clone)]
pub struct JobStore {
    inner: Arc<Mutex<SqliteStore>>,
}

impl JobStore {
    pub fn open(path: &Path) -> Result<Self, StoreError> {
        Ok(Self {
            inner: Arc::new(Mutex::new(SqliteStore::open(path)?)),
        })
    }

    /// Runs `f` on the store off the async runtime.
    pub async fn call<T, F>(&self, f: F) -> Result<T, StoreError>
    where
        T: Send + 'static,
        F: FnOnce(&mut SqliteStore) -> Result<T, StoreError> + Send + 'static,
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
mod tests;
