//! The SQLite backend: one file in WAL mode, for one process (or several on one host). Schema
//! changes are refinery migrations (`migrations/sqlite/`), each applied in its own transaction.
//!
//! Claiming a job is one `UPDATE ... RETURNING` on the oldest accepted row; SQLite serialises
//! writers, so two workers never claim the same job or chunk.

use super::model::{CallbackAttempt, CallbackRecord, CallbackStatus};
use super::model::{
    ChunkClaim, ChunkProgress, ChunkStatus, Insert, JobFilter, JobKind, JobRecord, JobStatus,
    KindFilter,
};
use super::{
    LOST_ERROR, MAX_LOST_ATTEMPTS, NewJob, PAYLOAD_VERSION, StoreError, StoreFault, now_ms,
    sha256_hex,
};
use rusqlite::types::{FromSql, FromSqlError, FromSqlResult, ToSql, ToSqlOutput, ValueRef};
use rusqlite::{Connection, OptionalExtension, named_params, params};
use std::path::Path;
use std::time::Duration;

mod embedded {
    refinery::embed_migrations!("src/store/migrations/sqlite");
}

/// How long a statement waits for another connection's write lock before failing as busy.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

macro_rules! sql_by_stored_name {
    ($($ty:ty),+) => {$(
        impl ToSql for $ty {
            fn to_sql(&self) -> rusqlite::Result<ToSqlOutput<'_>> {
                Ok(ToSqlOutput::from(self.as_str()))
            }
        }

        impl FromSql for $ty {
            fn column_result(value: ValueRef<'_>) -> FromSqlResult<Self> {
                let name = value.as_str()?;
                <$ty>::from_stored(name).ok_or_else(|| {
                    FromSqlError::Other(
                        format!("'{name}' is not a stored {}", stringify!($ty)).into(),
                    )
                })
            }
        }
    )+};
}

sql_by_stored_name!(JobKind, JobStatus, ChunkStatus, CallbackStatus);

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        use rusqlite::ErrorCode::{DatabaseBusy, DatabaseLocked};
        match e.sqlite_error_code() {
            Some(DatabaseBusy | DatabaseLocked) => StoreError::Busy(e.into()),
            _ => StoreError::Failed(e.into()),
        }
    }
}

const COLUMNS: &str = "id, kind, status, request, request_sha256, idempotency_key, progress, \
                       created_at_ms, started_at_ms, finished_at_ms, result, error, attempts, \
                       lease_owner, tenant";

fn row_to_job(r: &rusqlite::Row<'_>) -> rusqlite::Result<JobRecord> {
    Ok(JobRecord {
        id: r.get(0)?,
        kind: r.get(1)?,
        status: r.get(2)?,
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
        lease_owner: r.get(13)?,
        tenant: r.get(14)?,
    })
}

const CALLBACK_COLUMNS: &str = "job_id, url, status, attempts, next_attempt_at_ms, \
                                last_attempt_at_ms, last_error, delivered_at_ms";

fn row_to_callback(r: &rusqlite::Row<'_>) -> rusqlite::Result<CallbackRecord> {
    Ok(CallbackRecord {
        job_id: r.get(0)?,
        url: r.get(1)?,
        status: r.get(2)?,
        attempts: r.get(3)?,
        next_attempt_at_ms: r.get(4)?,
        last_attempt_at_ms: r.get(5)?,
        last_error: r.get(6)?,
        delivered_at_ms: r.get(7)?,
    })
}

/// The synchronous SQLite store.
pub struct SqliteStore {
    conn: Connection,
}

impl SqliteStore {
    /// Opens (creating and migrating) the database at `path`.
    pub fn open(path: &Path) -> Result<Self, StoreError> {
        let mut conn = Connection::open(path)?;
        conn.busy_timeout(BUSY_TIMEOUT)?;
        // Switching a new file to WAL needs its exclusive lock; SQLite refuses at once, without
        // the busy wait, while another process opening it holds a lock.
        retry_contended(|| conn.pragma_update(None, "journal_mode", "WAL"))?;
        conn.pragma_update(None, "synchronous", "NORMAL")?;
        refuse_partial_ladder(&conn, path)?;
        let runner = embedded::migrations::runner();
        retry_contended(|| runner.run(&mut conn)).map_err(|source| {
            StoreError::Failed(StoreFault::Migration {
                target: path.display().to_string(),
                source,
            })
        })?;
        Ok(Self { conn })
    }

    /// Stores a new accepted job with its chunks (each a range of items) and its webhook, in one
    /// transaction, unless `max_waiting` jobs of its kind already wait; or resolves its
    /// idempotency key (a retry finds its job even when the queue is full).
    pub fn insert(&mut self, job: &NewJob) -> Result<Insert, StoreError> {
        let (id, kind, request) = (&job.id, job.kind, &job.request);
        let tenant = job.tenant.as_deref();
        let idempotency_key = job.stored_idempotency_key();
        let (idempotency_key, max_waiting) = (idempotency_key.as_deref(), job.max_waiting);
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
                    [key],
                    row_to_job,
                )
                .optional()?;
            if let Some(job) = existing {
                return Ok(Insert::retried(job, kind, &sha));
            }
        }
        let waiting: i64 = tx.query_row(
            "SELECT COUNT(*) FROM jobs WHERE status = ?1 AND kind = ?2",
            params![JobStatus::Accepted, kind],
            |r| r.get(0),
        )?;
        if waiting as usize >= max_waiting {
            return Ok(Insert::QueueFull {
                waiting: waiting as usize,
            });
        }
        tx.execute(
            "INSERT INTO jobs (id, kind, status, request, request_sha256, idempotency_key,
                               created_at_ms, tenant, payload_version)
             VALUES (:id, :kind, :accepted, :request, :sha, :key, :now, :tenant, :version)",
            named_params! {
                ":id": id, ":kind": kind, ":accepted": JobStatus::Accepted,
                ":request": request, ":sha": sha, ":key": idempotency_key, ":now": now_ms(),
                ":tenant": tenant, ":version": job.payload_version,
            },
        )?;
        {
            let mut add = tx.prepare(
                "INSERT INTO job_chunks (job_id, chunk, item_start, item_end, status)
                 VALUES (:id, :chunk, :start, :end, :pending)",
            )?;
            for (k, r) in job.chunks.iter().enumerate() {
                add.execute(named_params! {
                    ":id": id, ":chunk": k as i64, ":start": r.start as i64,
                    ":end": r.end as i64, ":pending": ChunkStatus::Pending,
                })?;
            }
        }
        if let Some(url) = &job.callback_url {
            tx.execute(
                "INSERT INTO job_callbacks (job_id, url, status) VALUES (?1, ?2, ?3)",
                params![id, url, CallbackStatus::Pending],
            )?;
        }
        let job = tx.query_row(
            &format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1"),
            [id],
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
                [id],
                row_to_job,
            )
            .optional()?)
    }

    /// Jobs newest first, `limit` from `offset`, with the total count; only those `filter`
    /// lets through.
    pub fn list(
        &self,
        filter: &JobFilter,
        limit: usize,
        offset: usize,
    ) -> Result<(Vec<JobRecord>, usize), StoreError> {
        const FILTER: &str =
            "(:kind IS NULL OR kind = :kind) AND (:status IS NULL OR status = :status)
             AND (:tenant IS NULL OR tenant = :tenant)";
        let (kind, status, tenant) = (filter.kind, filter.status, filter.tenant.as_deref());
        let mut stmt = self.conn.prepare(&format!(
            "SELECT {COLUMNS} FROM jobs WHERE {FILTER}
             ORDER BY created_at_ms DESC, id DESC LIMIT :limit OFFSET :offset"
        ))?;
        let jobs = stmt
            .query_map(
                named_params! {
                    ":kind": kind, ":status": status, ":tenant": tenant,
                    ":limit": limit as i64, ":offset": offset as i64,
                },
                row_to_job,
            )?
            .collect::<Result<Vec<_>, _>>()?;
        let total: i64 = self.conn.query_row(
            &format!("SELECT COUNT(*) FROM jobs WHERE {FILTER}"),
            named_params! { ":kind": kind, ":status": status, ":tenant": tenant },
            |r| r.get(0),
        )?;
        Ok((jobs, total as usize))
    }

    /// Claims the oldest job that is accepted, or running under a lease that ran out (its
    /// worker vanished: a lost attempt), for `owner` until `lease_ms` from now. A job whose
    /// worker vanished [`MAX_LOST_ATTEMPTS`] times fails with [`LOST_ERROR`] instead: a job
    /// that kills the service must not kill every replica in turn.
    pub fn claim_next(
        &mut self,
        owner: &str,
        lease_ms: i64,
        filter: KindFilter,
    ) -> Result<Option<JobRecord>, StoreError> {
        let now = now_ms();
        let tx = self
            .conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let gave_up = tx
            .prepare(
                "UPDATE jobs SET status = :failed, finished_at_ms = :now, error = :error,
                        lease_owner = NULL
                 WHERE status = :running AND lease_until_ms < :now
                   AND lost_attempts + 1 >= :max_lost
                 RETURNING kind",
            )?
            .query_map(
                named_params! {
                    ":failed": JobStatus::Failed, ":running": JobStatus::Running, ":now": now,
                    ":error": LOST_ERROR, ":max_lost": MAX_LOST_ATTEMPTS,
                },
                |r| r.get::<_, JobKind>(0),
            )?
            .collect::<Result<Vec<_>, _>>()?;
        let job = tx
            .query_row(
                &format!(
                    "UPDATE jobs SET status = :running, started_at_ms = :now, progress = 0,
                            attempts = attempts + 1,
                            lost_attempts = lost_attempts + (status = :running),
                            taken_from = CASE WHEN status = :running THEN lease_owner END,
                            taken_from_alive = 0,
                            lease_owner = :owner, lease_until_ms = :until
                     WHERE id = (SELECT id FROM jobs
                                 WHERE (status = :accepted
                                        OR (status = :running AND lease_until_ms < :now))
                                   AND (:only IS NULL OR kind = :only)
                                   AND (NOT :short OR kind NOT IN ({long}))
                                   AND payload_version <= {PAYLOAD_VERSION}
                                 ORDER BY created_at_ms, id LIMIT 1)
                     RETURNING {COLUMNS}",
                    long = JobKind::long_sql_list()
                ),
                named_params! {
                    ":running": JobStatus::Running, ":accepted": JobStatus::Accepted,
                    ":now": now, ":owner": owner, ":until": now + lease_ms,
                    ":only": filter.only(), ":short": filter.short(),
                },
                row_to_job,
            )
            .optional()?;
        tx.commit()?;
        super::record_crash_loop_failures(&gave_up);
        Ok(job)
    }

    /// Extends `owner`'s lease on a running job; false when the job is no longer running or
    /// another worker took it over, so its worker can stop.
    pub fn renew_job(&self, id: &str, owner: &str, lease_ms: i64) -> Result<bool, StoreError> {
        Ok(self.conn.execute(
            "UPDATE jobs SET lease_until_ms = :until
             WHERE id = :id AND status = :running AND lease_owner = :owner",
            named_params! {
                ":id": id, ":owner": owner, ":until": now_ms() + lease_ms,
                ":running": JobStatus::Running,
            },
        )? == 1)
    }

    /// `owner` is alive after all: if the job was taken from it when its lease ran out, that
    /// takeover is no longer a lost attempt. True when one was given back (once per takeover).
    pub fn alive_after_all(&self, id: &str, owner: &str) -> Result<bool, StoreError> {
        Ok(self.conn.execute(
            "UPDATE jobs SET lost_attempts = lost_attempts - 1, taken_from_alive = 1
             WHERE id = :id AND taken_from = :owner AND NOT taken_from_alive
               AND lost_attempts > 0",
            named_params! { ":id": id, ":owner": owner },
        )? == 1)
    }

    /// Stores a running job's progress; false when the job is no longer running (dismissed,
    /// finished elsewhere, or re-queued), so whoever works on it can stop.
    pub fn set_progress(&self, id: &str, progress: f64) -> Result<bool, StoreError> {
        Ok(self.conn.execute(
            "UPDATE jobs SET progress = :progress WHERE id = :id AND status = :running",
            named_params! { ":id": id, ":progress": progress, ":running": JobStatus::Running },
        )? == 1)
    }

    /// Records the outcome of `owner`'s running job (with `None`, of the job whoever holds it:
    /// a sweep chunk's failure, which every worker would meet); false (nothing written) when
    /// the job was dismissed meanwhile or another worker took it over, so an outcome is stored
    /// once.
    pub fn finish(
        &self,
        id: &str,
        owner: Option<&str>,
        outcome: Result<&str, &str>,
    ) -> Result<bool, StoreError> {
        let (status, result, error, progress) = match outcome {
            Ok(r) => (JobStatus::Successful, Some(r), None, 1.0),
            Err(e) => (JobStatus::Failed, None, Some(e), 0.0),
        };
        let tx = self.conn.unchecked_transaction()?;
        let finished = tx.execute(
            "UPDATE jobs SET status = :status, result = :result, error = :error,
                    finished_at_ms = :now, progress = MAX(progress, :progress),
                    lease_owner = NULL, lease_until_ms = NULL
             WHERE id = :id AND status = :running
               AND (:owner IS NULL OR lease_owner = :owner OR taken_from = :owner)",
            named_params! {
                ":id": id, ":owner": owner, ":status": status, ":result": result,
                ":error": error, ":now": now_ms(), ":progress": progress,
                ":running": JobStatus::Running,
            },
        )? == 1;
        if finished && outcome.is_ok() {
            // The result holds everything the chunks held; who did each is kept.
            tx.execute(
                "UPDATE job_chunks SET result = NULL WHERE job_id = ?1",
                [id],
            )?;
        }
        tx.commit()?;
        Ok(finished)
    }

    /// Dismisses an accepted or running job; returns the job as it is afterwards.
    pub fn dismiss(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        self.conn.execute(
            "UPDATE jobs SET status = :dismissed, result = NULL,
                    finished_at_ms = COALESCE(finished_at_ms, :now)
             WHERE id = :id AND status != :dismissed",
            named_params! {
                ":id": id, ":now": now_ms(), ":dismissed": JobStatus::Dismissed,
            },
        )?;
        self.get(id)
    }

    /// Puts `owner`'s running job back in the queue (a graceful shutdown), not counted as a
    /// lost attempt.
    pub fn requeue(&self, id: &str, owner: &str) -> Result<(), StoreError> {
        self.conn.execute(
            "UPDATE jobs SET status = :accepted, progress = 0, lease_owner = NULL,
                    lease_until_ms = NULL
             WHERE id = :id AND status = :running AND lease_owner = :owner",
            named_params! {
                ":id": id, ":owner": owner,
                ":accepted": JobStatus::Accepted, ":running": JobStatus::Running,
            },
        )?;
        Ok(())
    }

    /// Deletes final jobs that finished before `cutoff_ms`, with their chunks and webhooks.
    pub fn purge_finished_before(&self, cutoff_ms: i64) -> Result<usize, StoreError> {
        const EXPIRED: &str =
            "status IN (:successful, :failed, :dismissed) AND finished_at_ms < :cutoff";
        let [successful, failed, dismissed] = JobStatus::FINAL;
        let params = named_params! {
            ":successful": successful, ":failed": failed, ":dismissed": dismissed,
            ":cutoff": cutoff_ms,
        };
        let tx = self.conn.unchecked_transaction()?;
        for table in ["job_chunks", "job_callbacks"] {
            tx.execute(
                &format!(
                    "DELETE FROM {table} WHERE job_id IN (SELECT id FROM jobs WHERE {EXPIRED})"
                ),
                params,
            )?;
        }
        let n = tx.execute(&format!("DELETE FROM jobs WHERE {EXPIRED}"), params)?;
        tx.commit()?;
        Ok(n)
    }

    /// Claims a chunk of a running job `job_id` (or, with `None`, of any running job) that is
    /// pending or whose lease ran out, leasing it to `owner` for `lease_ms`.
    pub fn claim_chunk(
        &mut self,
        job_id: Option<&str>,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Option<ChunkClaim>, StoreError> {
        let now = now_ms();
        Ok(self
            .conn
            .query_row(
                "UPDATE job_chunks SET status = :running, lease_owner = :owner,
                        lease_until_ms = :lease_until
                 WHERE rowid = (
                    SELECT c.rowid FROM job_chunks c JOIN jobs j ON j.id = c.job_id
                    WHERE j.status = :job_running AND (:job IS NULL OR c.job_id = :job)
                      AND j.payload_version <= :version
                      AND (c.status = :pending
                           OR (c.status = :running AND c.lease_until_ms < :now))
                    ORDER BY j.created_at_ms, c.job_id, c.chunk LIMIT 1)
                 RETURNING job_id, chunk, item_start, item_end",
                named_params! {
                    ":lease_until": now + lease_ms, ":job": job_id, ":now": now, ":owner": owner,
                    ":running": ChunkStatus::Running, ":pending": ChunkStatus::Pending,
                    ":job_running": JobStatus::Running, ":version": PAYLOAD_VERSION,
                },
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

    /// Extends `owner`'s lease on a chunk; false when the chunk or its job moved on (the job
    /// was dismissed, or another worker took the chunk over).
    pub fn renew_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        owner: &str,
        lease_ms: i64,
    ) -> Result<bool, StoreError> {
        Ok(self.conn.execute(
            "UPDATE job_chunks SET lease_until_ms = :lease_until
             WHERE job_id = :job AND chunk = :chunk AND status = :running
               AND lease_owner = :owner
               AND (SELECT status FROM jobs WHERE id = :job) = :job_running",
            named_params! {
                ":job": job_id, ":chunk": chunk, ":lease_until": now_ms() + lease_ms,
                ":owner": owner,
                ":running": ChunkStatus::Running, ":job_running": JobStatus::Running,
            },
        )? == 1)
    }

    /// Stores a chunk's result as `owner`'s; false when it was done already (by a worker that
    /// took over), so a chunk is finished once.
    pub fn complete_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        owner: &str,
        result: &str,
    ) -> Result<bool, StoreError> {
        Ok(self.conn.execute(
            "UPDATE job_chunks SET status = :done, result = :result, lease_until_ms = NULL,
                    lease_owner = NULL, done_by = :owner
             WHERE job_id = :job AND chunk = :chunk AND status != :done",
            named_params! {
                ":job": job_id, ":chunk": chunk, ":result": result, ":owner": owner,
                ":done": ChunkStatus::Done,
            },
        )? == 1)
    }

    /// Gives `owner`'s chunk back (shutdown, cancellation) for any worker to take.
    pub fn release_chunk(&self, job_id: &str, chunk: i64, owner: &str) -> Result<(), StoreError> {
        self.conn.execute(
            "UPDATE job_chunks SET status = :pending, lease_until_ms = NULL, lease_owner = NULL
             WHERE job_id = :job AND chunk = :chunk AND status = :running
               AND lease_owner = :owner",
            named_params! {
                ":job": job_id, ":chunk": chunk, ":owner": owner,
                ":pending": ChunkStatus::Pending, ":running": ChunkStatus::Running,
            },
        )?;
        Ok(())
    }

    /// How the job's chunks stand.
    pub fn chunk_progress(&self, job_id: &str) -> Result<ChunkProgress, StoreError> {
        Ok(self.conn.query_row(
            "SELECT COUNT(*), COALESCE(SUM(status = :done), 0),
                    COALESCE(SUM(item_end - item_start), 0),
                    COALESCE(SUM(CASE WHEN status = :done THEN item_end - item_start END), 0)
             FROM job_chunks WHERE job_id = :job",
            named_params! { ":job": job_id, ":done": ChunkStatus::Done },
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
            "SELECT result FROM job_chunks
             WHERE job_id = :job AND status = :done AND result IS NOT NULL ORDER BY chunk",
        )?;
        let rows = stmt
            .query_map(
                named_params! { ":job": job_id, ":done": ChunkStatus::Done },
                |r| r.get::<_, String>(0),
            )?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(rows)
    }

    /// Who stored each done chunk's result, in chunk order.
    pub fn chunk_done_by(&self, job_id: &str) -> Result<Vec<(i64, String)>, StoreError> {
        let mut stmt = self.conn.prepare(
            "SELECT chunk, COALESCE(done_by, '') FROM job_chunks
             WHERE job_id = :job AND status = :done ORDER BY chunk",
        )?;
        let rows = stmt
            .query_map(
                named_params! { ":job": job_id, ":done": ChunkStatus::Done },
                |r| Ok((r.get(0)?, r.get(1)?)),
            )?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(rows)
    }

    /// Whether the database answers (readiness).
    /// The webhooks of the jobs `ids` (those that have one).
    pub fn callbacks(&self, ids: &[String]) -> Result<Vec<CallbackRecord>, StoreError> {
        let mut stmt = self.conn.prepare_cached(&format!(
            "SELECT {CALLBACK_COLUMNS} FROM job_callbacks WHERE job_id = ?1"
        ))?;
        let mut found = Vec::new();
        for id in ids {
            if let Some(c) = stmt.query_row([id], row_to_callback).optional()? {
                found.push(c);
            }
        }
        Ok(found)
    }

    /// Claims the webhook due soonest, of a final job, for `owner` until `lease_ms` from now:
    /// pending, its next attempt due, and nobody making an attempt (or whoever was, vanished).
    /// The webhook with its job, as the job is now.
    pub fn claim_callback(
        &mut self,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Option<(CallbackRecord, JobRecord)>, StoreError> {
        let now = now_ms();
        let tx = self
            .conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let [successful, failed, dismissed] = JobStatus::FINAL;
        let claimed = tx
            .query_row(
                &format!(
                    "UPDATE job_callbacks SET lease_owner = :owner, lease_until_ms = :until
                     WHERE job_id = (
                        SELECT c.job_id FROM job_callbacks c JOIN jobs j ON j.id = c.job_id
                        WHERE c.status = :pending AND c.next_attempt_at_ms <= :now
                          AND (c.lease_until_ms IS NULL OR c.lease_until_ms < :now)
                          AND j.status IN (:successful, :failed, :dismissed)
                        ORDER BY c.next_attempt_at_ms, c.job_id LIMIT 1)
                     RETURNING {CALLBACK_COLUMNS}"
                ),
                named_params! {
                    ":owner": owner, ":until": now + lease_ms, ":now": now,
                    ":pending": CallbackStatus::Pending, ":successful": successful,
                    ":failed": failed, ":dismissed": dismissed,
                },
                row_to_callback,
            )
            .optional()?;
        let Some(callback) = claimed else {
            return Ok(None);
        };
        let job = tx.query_row(
            &format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1"),
            [&callback.job_id],
            row_to_job,
        )?;
        tx.commit()?;
        Ok(Some((callback, job)))
    }

    /// Records how `owner`'s attempt at a webhook ended and frees it; false (nothing written)
    /// when `owner` no longer holds it (its lease ran out and another process took it).
    pub fn record_callback_attempt(
        &self,
        job_id: &str,
        owner: &str,
        attempt: &CallbackAttempt,
    ) -> Result<bool, StoreError> {
        let now = now_ms();
        let (status, error, next, delivered) = match attempt {
            CallbackAttempt::Delivered => (CallbackStatus::Delivered, None, now, Some(now)),
            CallbackAttempt::Retry { error, retry_in_ms } => (
                CallbackStatus::Pending,
                Some(error),
                now + retry_in_ms,
                None,
            ),
            CallbackAttempt::GiveUp { error } => (CallbackStatus::Failed, Some(error), now, None),
        };
        Ok(self.conn.execute(
            "UPDATE job_callbacks SET status = :status, attempts = attempts + 1,
                    last_attempt_at_ms = :now, last_error = :error,
                    next_attempt_at_ms = :next, delivered_at_ms = :delivered,
                    lease_owner = NULL, lease_until_ms = NULL
             WHERE job_id = :id AND lease_owner = :owner AND status = :pending",
            named_params! {
                ":id": job_id, ":owner": owner, ":status": status, ":now": now,
                ":error": error, ":next": next, ":delivered": delivered,
                ":pending": CallbackStatus::Pending,
            },
        )? == 1)
    }

    pub fn ping(&self) -> Result<(), StoreError> {
        self.conn.query_row("SELECT 1", [], |_| Ok(()))?;
        Ok(())
    }

    /// Number of jobs in each status that has any.
    pub fn count_by_kind_and_status(&self) -> Result<Vec<(JobKind, JobStatus, usize)>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT kind, status, COUNT(*) FROM jobs GROUP BY kind, status")?;
        let counts = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, JobKind>(0)?,
                    r.get::<_, JobStatus>(1)?,
                    r.get::<_, i64>(2)? as usize,
                ))
            })?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(counts)
    }
}

/// Files of builds before refinery that stopped part-way up their ladder (user_version 1 or
/// 2) lack columns V1 would not add; they are refused rather than half-migrated.
fn refuse_partial_ladder(conn: &Connection, path: &Path) -> Result<(), StoreError> {
    let version: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
    match version {
        0 | 3 => Ok(()),
        version => Err(StoreError::Failed(StoreFault::EarlySchema {
            path: path.to_owned(),
            version,
        })),
    }
}

/// Runs `step` again while it fails, for up to [`BUSY_TIMEOUT`], for the steps of opening a
/// file that another process may be opening too. Refinery's transactions are deferred, so
/// SQLite answers a contended one at once instead of waiting; a loser of the race fails on
/// refinery's history table, and its next pass finds nothing left to do.
fn retry_contended<T, E: std::fmt::Display>(
    mut step: impl FnMut() -> Result<T, E>,
) -> Result<T, E> {
    const TRIES: u32 = 50;
    let mut tries = 1;
    loop {
        match step() {
            Err(e) if tries < TRIES => {
                tracing::debug!(error = %e, tries, "opening the store raced another process");
                std::thread::sleep(BUSY_TIMEOUT / TRIES);
                tries += 1;
            }
            done => return done,
        }
    }
}
