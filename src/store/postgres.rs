//! The PostgreSQL backend: a store several replicas share. Schema changes are refinery
//! migrations (`migrations/postgres/`), applied under an advisory lock so replicas starting
//! together migrate once.
//!
//! Concurrency, at PostgreSQL's default READ COMMITTED isolation:
//! - claims (of a job or a chunk) pick their row with `FOR UPDATE SKIP LOCKED`, so workers of
//!   different replicas never wait on each other or claim the same row twice;
//! - a submission takes a transaction-scoped advisory lock before it reads the idempotency key
//!   and counts the queue, so the capacity check and the key hold with any number of writers
//!   (the key's UNIQUE constraint backs the second);
//! - every other write is one conditional `UPDATE` (status, and the lease's owner where there
//!   is one), which re-reads its row after waiting for a concurrent writer's lock, so an outcome
//!   or a chunk result is stored once.
//!
//! Times are taken from the database's clock, so leases mean the same on every replica
//! whatever their clocks say.

use super::model::{CallbackAttempt, CallbackRecord, CallbackStatus};
use super::model::{
    ChunkClaim, ChunkProgress, ChunkStatus, Insert, JobFilter, JobKind, JobRecord, JobStatus,
    KindFilter,
};
use super::{
    LOST_ERROR, MAX_LOST_ATTEMPTS, NewJob, PAYLOAD_VERSION, StoreError, StoreFault, sha256_hex,
};
use deadpool_postgres::{Manager, ManagerConfig, Pool, RecyclingMethod, Runtime};
use std::time::Duration;
use tokio_postgres::types::{FromSql, IsNull, ToSql, Type, to_sql_checked};
use tokio_postgres::{NoTls, Row};

mod embedded {
    refinery::embed_migrations!("src/store/migrations/postgres");
}

/// The database's clock, ms since the Unix epoch.
const NOW_MS: &str = "(extract(epoch from clock_timestamp()) * 1000)::bigint";

/// Advisory lock keys (any 64-bit numbers no other application on the database uses).
const MIGRATION_LOCK: i64 = 0x666c_7472_6b01;
const SUBMISSION_LOCK: i64 = 0x666c_7472_6b02;

/// Connection pool settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoolSettings {
    /// Connections held at most.
    pub max_size: usize,
    /// How long connecting, waiting for a free connection, and one statement may each take.
    pub timeout: Duration,
}

macro_rules! pg_by_stored_name {
    ($($ty:ty),+) => {$(
        impl ToSql for $ty {
            fn to_sql(
                &self,
                ty: &Type,
                out: &mut bytes::BytesMut,
            ) -> Result<IsNull, Box<dyn std::error::Error + Sync + Send>> {
                self.as_str().to_sql(ty, out)
            }

            fn accepts(ty: &Type) -> bool {
                <&str as ToSql>::accepts(ty)
            }

            to_sql_checked!();
        }

        impl<'a> FromSql<'a> for $ty {
            fn from_sql(
                ty: &Type,
                raw: &'a [u8],
            ) -> Result<Self, Box<dyn std::error::Error + Sync + Send>> {
                let name = <&str as FromSql>::from_sql(ty, raw)?;
                <$ty>::from_stored(name).ok_or_else(|| {
                    format!("'{name}' is not a stored {}", stringify!($ty)).into()
                })
            }

            fn accepts(ty: &Type) -> bool {
                <&str as FromSql>::accepts(ty)
            }
        }
    )+};
}

pg_by_stored_name!(JobKind, JobStatus, ChunkStatus, CallbackStatus);

impl From<tokio_postgres::Error> for StoreError {
    /// Lost connections, a server shutting down, timeouts and serialisation conflicts are
    /// worth retrying; the rest (a bad row, a schema from a newer build) are not.
    fn from(e: tokio_postgres::Error) -> Self {
        let transient = match e.code() {
            Some(code) => {
                let class = &code.code()[..2];
                // 08: connection; 40: transaction rollback; 53: insufficient resources;
                // 57: operator intervention (shutdown, statement timeout).
                matches!(class, "08" | "40" | "53" | "57")
            }
            // No SQLSTATE: the connection or the socket failed.
            None => {
                e.is_closed()
                    || std::error::Error::source(&e).is_some_and(|s| s.is::<std::io::Error>())
            }
        };
        if transient {
            StoreError::Busy(e.into())
        } else {
            StoreError::Failed(e.into())
        }
    }
}

pub(super) fn source_detail(e: &tokio_postgres::Error) -> String {
    std::error::Error::source(e).map_or(String::new(), |s| format!(": {s}"))
}

impl From<deadpool_postgres::PoolError> for StoreError {
    fn from(e: deadpool_postgres::PoolError) -> Self {
        match e {
            deadpool_postgres::PoolError::Backend(e) => e.into(),
            // Timeouts waiting for a free or a new connection: the database is slow or gone.
            other => StoreError::Busy(other.into()),
        }
    }
}

const COLUMNS: &str = "id, kind, status, request, request_sha256, idempotency_key, progress, \
                       created_at_ms, started_at_ms, finished_at_ms, result, error, attempts, \
                       lease_owner, tenant";

fn row_to_job(r: &Row) -> Result<JobRecord, StoreError> {
    Ok(JobRecord {
        id: r.try_get(0)?,
        kind: r.try_get(1)?,
        status: r.try_get(2)?,
        request: r.try_get(3)?,
        request_sha256: r.try_get(4)?,
        idempotency_key: r.try_get(5)?,
        progress: r.try_get(6)?,
        created_at_ms: r.try_get(7)?,
        started_at_ms: r.try_get(8)?,
        finished_at_ms: r.try_get(9)?,
        result: r.try_get(10)?,
        error: r.try_get(11)?,
        attempts: r.try_get(12)?,
        lease_owner: r.try_get(13)?,
        tenant: r.try_get(14)?,
    })
}

const CALLBACK_COLUMNS: &str = "job_id, url, status, attempts, next_attempt_at_ms, \
                                last_attempt_at_ms, last_error, delivered_at_ms";

fn row_to_callback(r: &Row) -> Result<CallbackRecord, StoreError> {
    Ok(CallbackRecord {
        job_id: r.try_get(0)?,
        url: r.try_get(1)?,
        status: r.try_get(2)?,
        attempts: r.try_get(3)?,
        next_attempt_at_ms: r.try_get(4)?,
        last_attempt_at_ms: r.try_get(5)?,
        last_error: r.try_get(6)?,
        delivered_at_ms: r.try_get(7)?,
    })
}

fn count(r: &Row, i: usize) -> Result<usize, StoreError> {
    Ok(r.try_get::<_, i64>(i)?.max(0) as usize)
}

/// `url` with every connection's `search_path` set to `schema`: a store of its own inside a
/// shared database (tests and benchmarks use one per run).
pub fn url_with_schema(url: &str, schema: &str) -> String {
    let sep = if url.contains('?') { '&' } else { '?' };
    format!("{url}{sep}options=-c%20search_path%3D{schema}")
}

/// Runs `sql` (one or more statements) on a connection of its own, for set-up outside the
/// store: creating or dropping a schema.
pub async fn execute_once(url: &str, sql: &str) -> Result<(), StoreError> {
    let (client, connection) = tokio_postgres::connect(url, NoTls).await?;
    let task = tokio::spawn(connection);
    let done = client.batch_execute(sql).await;
    drop(client);
    let _ = task.await;
    Ok(done?)
}

/// The PostgreSQL store: a connection pool.
#[derive(Clone)]
pub struct PgStore {
    pool: Pool,
}

impl PgStore {
    /// Connects to `url` (a libpq-style `postgres://` URL; plain TCP, no TLS) and applies the
    /// migrations.
    pub async fn connect(url: &str, settings: PoolSettings) -> Result<Self, StoreError> {
        let mut config: tokio_postgres::Config = url
            .parse()
            .map_err(|e| StoreError::Failed(StoreFault::PostgresUrl(e)))?;
        let timeout_ms = settings.timeout.as_millis().max(1);
        let options = [
            config.get_options().unwrap_or_default().to_string(),
            format!("-c statement_timeout={timeout_ms}"),
        ]
        .join(" ");
        config
            .options(options.trim())
            .connect_timeout(settings.timeout)
            .application_name("flightrisk");
        let manager = Manager::from_config(
            config,
            NoTls,
            ManagerConfig {
                recycling_method: RecyclingMethod::Fast,
            },
        );
        let pool = Pool::builder(manager)
            .max_size(settings.max_size)
            .runtime(Runtime::Tokio1)
            .wait_timeout(Some(settings.timeout))
            .create_timeout(Some(settings.timeout))
            .recycle_timeout(Some(settings.timeout))
            .build()
            .map_err(|e| StoreError::Failed(e.into()))?;
        let store = Self { pool };
        store.migrate().await?;
        Ok(store)
    }

    /// Applies the migrations once however many replicas start together: the first to take
    /// the advisory lock migrates, the others find nothing left to do.
    async fn migrate(&self) -> Result<(), StoreError> {
        let mut conn = self.pool.get().await?;
        conn.execute("SELECT pg_advisory_lock($1)", &[&MIGRATION_LOCK])
            .await?;
        let client: &mut tokio_postgres::Client = &mut conn;
        let migrated = embedded::migrations::runner()
            .run_async(client)
            .await
            .map_err(|source| {
                StoreError::Failed(StoreFault::Migration {
                    target: "PostgreSQL".into(),
                    source,
                })
            });
        conn.execute("SELECT pg_advisory_unlock($1)", &[&MIGRATION_LOCK])
            .await?;
        migrated.map(|_| ())
    }

    async fn conn(&self) -> Result<deadpool_postgres::Object, StoreError> {
        Ok(self.pool.get().await?)
    }

    /// As [`SqliteStore::insert`](super::SqliteStore::insert): the job, its chunks and its
    /// webhook in one transaction.
    pub async fn insert(&self, job: &NewJob) -> Result<Insert, StoreError> {
        let (id, kind, request) = (&job.id, job.kind, &job.request);
        let tenant = job.tenant.as_deref();
        let idempotency_key = job.stored_idempotency_key();
        let (idempotency_key, max_waiting) = (idempotency_key.as_deref(), job.max_waiting);
        let sha = sha256_hex(request.as_bytes());
        let mut conn = self.conn().await?;
        let tx = conn.transaction().await?;
        tx.execute("SELECT pg_advisory_xact_lock($1)", &[&SUBMISSION_LOCK])
            .await?;
        if let Some(key) = idempotency_key {
            let existing = tx
                .query_opt(
                    &format!("SELECT {COLUMNS} FROM jobs WHERE idempotency_key = $1"),
                    &[&key],
                )
                .await?;
            if let Some(row) = existing {
                let job = row_to_job(&row)?;
                return Ok(Insert::retried(job, kind, &sha));
            }
        }
        let waiting = count(
            &tx.query_one(
                "SELECT COUNT(*) FROM jobs WHERE status = $1 AND kind = $2",
                &[&JobStatus::Accepted, &kind],
            )
            .await?,
            0,
        )?;
        if waiting >= max_waiting {
            return Ok(Insert::QueueFull { waiting });
        }
        let row = tx
            .query_one(
                &format!(
                    "INSERT INTO jobs (id, kind, status, request, request_sha256,
                                       idempotency_key, created_at_ms, tenant, payload_version)
                     VALUES ($1, $2, $3, $4, $5, $6, {NOW_MS}, $7, $8)
                     RETURNING {COLUMNS}"
                ),
                &[
                    &id,
                    &kind,
                    &JobStatus::Accepted,
                    &request,
                    &sha,
                    &idempotency_key,
                    &tenant,
                    &job.payload_version,
                ],
            )
            .await?;
        if !job.chunks.is_empty() {
            let starts: Vec<i64> = job.chunks.iter().map(|r| r.start as i64).collect();
            let ends: Vec<i64> = job.chunks.iter().map(|r| r.end as i64).collect();
            tx.execute(
                "INSERT INTO job_chunks (job_id, chunk, item_start, item_end, status)
                 SELECT $1, c.ord - 1, c.item_start, c.item_end, $4
                 FROM UNNEST($2::bigint[], $3::bigint[])
                      WITH ORDINALITY AS c (item_start, item_end, ord)",
                &[&id, &starts, &ends, &ChunkStatus::Pending],
            )
            .await?;
        }
        if let Some(url) = &job.callback_url {
            tx.execute(
                "INSERT INTO job_callbacks (job_id, url, status) VALUES ($1, $2, $3)",
                &[&id, &url, &CallbackStatus::Pending],
            )
            .await?;
        }
        let job = row_to_job(&row)?;
        tx.commit().await?;
        Ok(Insert::Created(job))
    }

    pub async fn get(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let conn = self.conn().await?;
        let row = conn
            .query_opt(&format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"), &[&id])
            .await?;
        row.as_ref().map(row_to_job).transpose()
    }

    /// Jobs newest first, `limit` from `offset`, with the total count; only those `filter`
    /// lets through.
    pub async fn list(
        &self,
        filter: &JobFilter,
        limit: usize,
        offset: usize,
    ) -> Result<(Vec<JobRecord>, usize), StoreError> {
        const FILTER: &str = "($1::text IS NULL OR kind = $1) AND ($2::text IS NULL OR status = $2)
             AND ($3::text IS NULL OR tenant = $3)";
        let (kind, status, tenant) = (filter.kind, filter.status, filter.tenant.as_deref());
        let conn = self.conn().await?;
        let rows = conn
            .query(
                &format!(
                    "SELECT {COLUMNS} FROM jobs WHERE {FILTER}
                     ORDER BY created_at_ms DESC, id DESC LIMIT $4 OFFSET $5"
                ),
                &[&kind, &status, &tenant, &(limit as i64), &(offset as i64)],
            )
            .await?;
        let total = conn
            .query_one(
                &format!("SELECT COUNT(*) FROM jobs WHERE {FILTER}"),
                &[&kind, &status, &tenant],
            )
            .await?;
        let jobs = rows.iter().map(row_to_job).collect::<Result<_, _>>()?;
        Ok((jobs, count(&total, 0)?))
    }

    /// As [`SqliteStore::claim_next`](super::SqliteStore::claim_next), the row picked with
    /// `SKIP LOCKED`.
    pub async fn claim_next(
        &self,
        owner: &str,
        lease_ms: i64,
        filter: KindFilter,
    ) -> Result<Option<JobRecord>, StoreError> {
        let mut conn = self.conn().await?;
        let tx = conn.transaction().await?;
        let gave_up: Vec<JobKind> = tx
            .query(
                &format!(
                    "UPDATE jobs SET status = $1, finished_at_ms = {NOW_MS}, error = $2,
                            lease_owner = NULL
                     WHERE id IN (SELECT id FROM jobs
                                  WHERE status = $3 AND lease_until_ms < {NOW_MS}
                                    AND lost_attempts + 1 >= $4
                                  FOR UPDATE SKIP LOCKED)
                     RETURNING kind"
                ),
                &[
                    &JobStatus::Failed,
                    &LOST_ERROR,
                    &JobStatus::Running,
                    &MAX_LOST_ATTEMPTS,
                ],
            )
            .await?
            .iter()
            .map(|r| r.try_get::<_, JobKind>(0))
            .collect::<Result<_, _>>()?;
        let row = tx
            .query_opt(
                &format!(
                    "UPDATE jobs SET status = $1, started_at_ms = {NOW_MS}, progress = 0,
                            attempts = attempts + 1,
                            lost_attempts = lost_attempts + (status = $1)::int,
                            taken_from = CASE WHEN status = $1 THEN lease_owner END,
                            taken_from_alive = FALSE,
                            lease_owner = $3, lease_until_ms = {NOW_MS} + $4
                     WHERE id = (SELECT id FROM jobs
                                 WHERE (status = $2
                                        OR (status = $1 AND lease_until_ms < {NOW_MS}))
                                   AND ($5::text IS NULL OR kind = $5)
                                   AND (NOT $6 OR kind NOT IN ({long}))
                                   AND payload_version <= {PAYLOAD_VERSION}
                                 ORDER BY created_at_ms, id LIMIT 1
                                 FOR UPDATE SKIP LOCKED)
                     RETURNING {COLUMNS}",
                    long = JobKind::long_sql_list()
                ),
                &[
                    &JobStatus::Running,
                    &JobStatus::Accepted,
                    &owner,
                    &lease_ms,
                    &filter.only(),
                    &filter.short(),
                ],
            )
            .await?;
        let job = row.as_ref().map(row_to_job).transpose()?;
        tx.commit().await?;
        super::record_crash_loop_failures(&gave_up);
        Ok(job)
    }

    pub async fn renew_job(
        &self,
        id: &str,
        owner: &str,
        lease_ms: i64,
    ) -> Result<bool, StoreError> {
        let conn = self.conn().await?;
        Ok(conn
            .execute(
                &format!(
                    "UPDATE jobs SET lease_until_ms = {NOW_MS} + $3
                     WHERE id = $1 AND status = $4 AND lease_owner = $2"
                ),
                &[&id, &owner, &lease_ms, &JobStatus::Running],
            )
            .await?
            == 1)
    }

    pub async fn alive_after_all(&self, id: &str, owner: &str) -> Result<bool, StoreError> {
        let conn = self.conn().await?;
        Ok(conn
            .execute(
                "UPDATE jobs SET lost_attempts = lost_attempts - 1, taken_from_alive = TRUE
                 WHERE id = $1 AND taken_from = $2 AND NOT taken_from_alive
                   AND lost_attempts > 0",
                &[&id, &owner],
            )
            .await?
            == 1)
    }

    pub async fn set_progress(&self, id: &str, progress: f64) -> Result<bool, StoreError> {
        let conn = self.conn().await?;
        Ok(conn
            .execute(
                "UPDATE jobs SET progress = $2 WHERE id = $1 AND status = $3",
                &[&id, &progress, &JobStatus::Running],
            )
            .await?
            == 1)
    }

    /// As [`SqliteStore::finish`](super::SqliteStore::finish); a success's chunks lose their
    /// results (the job's holds them) in the same transaction.
    pub async fn finish(
        &self,
        id: &str,
        owner: Option<&str>,
        outcome: Result<&str, &str>,
    ) -> Result<bool, StoreError> {
        let (status, result, error, progress) = match outcome {
            Ok(r) => (JobStatus::Successful, Some(r), None, 1.0),
            Err(e) => (JobStatus::Failed, None, Some(e), 0.0),
        };
        let mut conn = self.conn().await?;
        let tx = conn.transaction().await?;
        let finished = tx
            .execute(
                &format!(
                    "UPDATE jobs SET status = $3, result = $4, error = $5,
                            finished_at_ms = {NOW_MS}, progress = GREATEST(progress, $6),
                            lease_owner = NULL, lease_until_ms = NULL
                     WHERE id = $1 AND status = $7
                       AND ($2::text IS NULL OR lease_owner = $2 OR taken_from = $2)"
                ),
                &[
                    &id,
                    &owner,
                    &status,
                    &result,
                    &error,
                    &progress,
                    &JobStatus::Running,
                ],
            )
            .await?
            == 1;
        if finished && outcome.is_ok() {
            // The result holds everything the chunks held; who did each is kept.
            tx.execute(
                "UPDATE job_chunks SET result = NULL WHERE job_id = $1",
                &[&id],
            )
            .await?;
        }
        tx.commit().await?;
        Ok(finished)
    }

    pub async fn dismiss(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let conn = self.conn().await?;
        conn.execute(
            &format!(
                "UPDATE jobs SET status = $2, result = NULL,
                        finished_at_ms = COALESCE(finished_at_ms, {NOW_MS})
                 WHERE id = $1 AND status <> $2"
            ),
            &[&id, &JobStatus::Dismissed],
        )
        .await?;
        drop(conn);
        self.get(id).await
    }

    pub async fn requeue(&self, id: &str, owner: &str) -> Result<(), StoreError> {
        let conn = self.conn().await?;
        conn.execute(
            "UPDATE jobs SET status = $3, progress = 0, lease_owner = NULL, lease_until_ms = NULL
             WHERE id = $1 AND status = $4 AND lease_owner = $2",
            &[&id, &owner, &JobStatus::Accepted, &JobStatus::Running],
        )
        .await?;
        Ok(())
    }

    /// Deletes final jobs that finished before `cutoff_ms` (their chunks and webhooks go with
    /// them).
    pub async fn purge_finished_before(&self, cutoff_ms: i64) -> Result<usize, StoreError> {
        let conn = self.conn().await?;
        let [successful, failed, dismissed] = JobStatus::FINAL;
        Ok(conn
            .execute(
                "DELETE FROM jobs WHERE status IN ($1, $2, $3) AND finished_at_ms < $4",
                &[&successful, &failed, &dismissed, &cutoff_ms],
            )
            .await? as usize)
    }

    /// The webhooks of the jobs `ids` (those that have one).
    pub async fn callbacks(&self, ids: &[String]) -> Result<Vec<CallbackRecord>, StoreError> {
        let conn = self.conn().await?;
        let rows = conn
            .query(
                &format!("SELECT {CALLBACK_COLUMNS} FROM job_callbacks WHERE job_id = ANY($1)"),
                &[&ids],
            )
            .await?;
        rows.iter().map(row_to_callback).collect()
    }

    /// As [`SqliteStore::claim_callback`](super::SqliteStore::claim_callback), the row picked
    /// with `SKIP LOCKED`.
    pub async fn claim_callback(
        &self,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Option<(CallbackRecord, JobRecord)>, StoreError> {
        let mut conn = self.conn().await?;
        let tx = conn.transaction().await?;
        let [successful, failed, dismissed] = JobStatus::FINAL;
        let claimed = tx
            .query_opt(
                &format!(
                    "UPDATE job_callbacks SET lease_owner = $1, lease_until_ms = {NOW_MS} + $2
                     WHERE job_id = (
                        SELECT c.job_id FROM job_callbacks c JOIN jobs j ON j.id = c.job_id
                        WHERE c.status = $3 AND c.next_attempt_at_ms <= {NOW_MS}
                          AND (c.lease_until_ms IS NULL OR c.lease_until_ms < {NOW_MS})
                          AND j.status IN ($4, $5, $6)
                        ORDER BY c.next_attempt_at_ms, c.job_id LIMIT 1
                        FOR UPDATE OF c SKIP LOCKED)
                     RETURNING {CALLBACK_COLUMNS}"
                ),
                &[
                    &owner,
                    &lease_ms,
                    &CallbackStatus::Pending,
                    &successful,
                    &failed,
                    &dismissed,
                ],
            )
            .await?;
        let Some(row) = claimed else {
            return Ok(None);
        };
        let callback = row_to_callback(&row)?;
        let job = tx
            .query_one(
                &format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"),
                &[&callback.job_id],
            )
            .await?;
        let job = row_to_job(&job)?;
        tx.commit().await?;
        Ok(Some((callback, job)))
    }

    /// As [`SqliteStore::record_callback_attempt`](super::SqliteStore::record_callback_attempt).
    pub async fn record_callback_attempt(
        &self,
        job_id: &str,
        owner: &str,
        attempt: &CallbackAttempt,
    ) -> Result<bool, StoreError> {
        let (status, error, retry_in_ms, delivered) = match attempt {
            CallbackAttempt::Delivered => (CallbackStatus::Delivered, None, 0i64, true),
            CallbackAttempt::Retry { error, retry_in_ms } => {
                (CallbackStatus::Pending, Some(error), *retry_in_ms, false)
            }
            CallbackAttempt::GiveUp { error } => (CallbackStatus::Failed, Some(error), 0, false),
        };
        let conn = self.conn().await?;
        Ok(conn
            .execute(
                &format!(
                    // One clock reading for the three times: clock_timestamp() advances
                    // within a statement, so a backoff could come out a millisecond short.
                    "UPDATE job_callbacks SET status = $3, attempts = attempts + 1,
                            last_attempt_at_ms = t.now_ms, last_error = $4,
                            next_attempt_at_ms = t.now_ms + $5,
                            delivered_at_ms = CASE WHEN $6 THEN t.now_ms END,
                            lease_owner = NULL, lease_until_ms = NULL
                     FROM (SELECT {NOW_MS} AS now_ms) t
                     WHERE job_id = $1 AND lease_owner = $2 AND status = $7"
                ),
                &[
                    &job_id,
                    &owner,
                    &status,
                    &error,
                    &retry_in_ms,
                    &delivered,
                    &CallbackStatus::Pending,
                ],
            )
            .await?
            == 1)
    }

    pub async fn claim_chunk(
        &self,
        job_id: Option<&str>,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Option<ChunkClaim>, StoreError> {
        let conn = self.conn().await?;
        let row = conn
            .query_opt(
                &format!(
                    "UPDATE job_chunks SET status = $1, lease_owner = $2,
                            lease_until_ms = {NOW_MS} + $3
                     WHERE (job_id, chunk) = (
                        SELECT c.job_id, c.chunk FROM job_chunks c JOIN jobs j ON j.id = c.job_id
                        WHERE j.status = $5 AND ($4::text IS NULL OR c.job_id = $4)
                          AND j.payload_version <= {PAYLOAD_VERSION}
                          AND (c.status = $6
                               OR (c.status = $1 AND c.lease_until_ms < {NOW_MS}))
                        ORDER BY j.created_at_ms, c.job_id, c.chunk LIMIT 1
                        FOR UPDATE OF c SKIP LOCKED)
                     RETURNING job_id, chunk, item_start, item_end"
                ),
                &[
                    &ChunkStatus::Running,
                    &owner,
                    &lease_ms,
                    &job_id,
                    &JobStatus::Running,
                    &ChunkStatus::Pending,
                ],
            )
            .await?;
        row.map(|r| {
            Ok(ChunkClaim {
                job_id: r.try_get(0)?,
                chunk: r.try_get(1)?,
                items: r.try_get::<_, i64>(2)? as usize..r.try_get::<_, i64>(3)? as usize,
            })
        })
        .transpose()
    }

    pub async fn renew_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        owner: &str,
        lease_ms: i64,
    ) -> Result<bool, StoreError> {
        let conn = self.conn().await?;
        Ok(conn
            .execute(
                &format!(
                    "UPDATE job_chunks SET lease_until_ms = {NOW_MS} + $4
                     WHERE job_id = $1 AND chunk = $2 AND status = $5 AND lease_owner = $3
                       AND (SELECT status FROM jobs WHERE id = $1) = $6"
                ),
                &[
                    &job_id,
                    &chunk,
                    &owner,
                    &lease_ms,
                    &ChunkStatus::Running,
                    &JobStatus::Running,
                ],
            )
            .await?
            == 1)
    }

    pub async fn complete_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        owner: &str,
        result: &str,
    ) -> Result<bool, StoreError> {
        let conn = self.conn().await?;
        Ok(conn
            .execute(
                "UPDATE job_chunks SET status = $5, result = $4, lease_until_ms = NULL,
                        lease_owner = NULL, done_by = $3
                 WHERE job_id = $1 AND chunk = $2 AND status != $5",
                &[&job_id, &chunk, &owner, &result, &ChunkStatus::Done],
            )
            .await?
            == 1)
    }

    pub async fn release_chunk(
        &self,
        job_id: &str,
        chunk: i64,
        owner: &str,
    ) -> Result<(), StoreError> {
        let conn = self.conn().await?;
        conn.execute(
            "UPDATE job_chunks SET status = $4, lease_until_ms = NULL, lease_owner = NULL
             WHERE job_id = $1 AND chunk = $2 AND status = $5 AND lease_owner = $3",
            &[
                &job_id,
                &chunk,
                &owner,
                &ChunkStatus::Pending,
                &ChunkStatus::Running,
            ],
        )
        .await?;
        Ok(())
    }

    pub async fn chunk_progress(&self, job_id: &str) -> Result<ChunkProgress, StoreError> {
        let conn = self.conn().await?;
        let r = conn
            .query_one(
                "SELECT COUNT(*), COUNT(*) FILTER (WHERE status = $2),
                        COALESCE(SUM(item_end - item_start), 0)::bigint,
                        COALESCE(SUM(item_end - item_start) FILTER (WHERE status = $2), 0)::bigint
                 FROM job_chunks WHERE job_id = $1",
                &[&job_id, &ChunkStatus::Done],
            )
            .await?;
        Ok(ChunkProgress {
            chunks: count(&r, 0)?,
            done_chunks: count(&r, 1)?,
            items: count(&r, 2)?,
            done_items: count(&r, 3)?,
        })
    }

    pub async fn chunk_results(&self, job_id: &str) -> Result<Vec<String>, StoreError> {
        let conn = self.conn().await?;
        let rows = conn
            .query(
                "SELECT result FROM job_chunks
                 WHERE job_id = $1 AND status = $2 AND result IS NOT NULL ORDER BY chunk",
                &[&job_id, &ChunkStatus::Done],
            )
            .await?;
        rows.iter().map(|r| Ok(r.try_get(0)?)).collect()
    }

    pub async fn chunk_done_by(&self, job_id: &str) -> Result<Vec<(i64, String)>, StoreError> {
        let conn = self.conn().await?;
        let rows = conn
            .query(
                "SELECT chunk, COALESCE(done_by, '') FROM job_chunks
                 WHERE job_id = $1 AND status = $2 ORDER BY chunk",
                &[&job_id, &ChunkStatus::Done],
            )
            .await?;
        rows.iter()
            .map(|r| Ok((r.try_get(0)?, r.try_get(1)?)))
            .collect()
    }

    pub async fn ping(&self) -> Result<(), StoreError> {
        self.conn().await?.execute("SELECT 1", &[]).await?;
        Ok(())
    }

    /// Number of jobs in each status that has any.
    pub async fn count_by_kind_and_status(
        &self,
    ) -> Result<Vec<(JobKind, JobStatus, usize)>, StoreError> {
        let conn = self.conn().await?;
        let rows = conn
            .query(
                "SELECT kind, status, COUNT(*) FROM jobs GROUP BY kind, status",
                &[],
            )
            .await?;
        rows.iter()
            .map(|r| {
                Ok((
                    r.try_get::<_, JobKind>(0)?,
                    r.try_get::<_, JobStatus>(1)?,
                    count(r, 2)?,
                ))
            })
            .collect()
    }
}
