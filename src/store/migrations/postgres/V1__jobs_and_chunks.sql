-- Jobs and their chunks on PostgreSQL: the SQLite schema after its V2, in PostgreSQL's types.
-- Times are milliseconds since the Unix epoch, from the database's clock (every replica
-- compares leases against the same clock). Status columns hold the stored names of
-- flightrisk::store::model's enums.
CREATE TABLE jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    status TEXT NOT NULL,
    request TEXT NOT NULL,
    request_sha256 TEXT NOT NULL,
    idempotency_key TEXT UNIQUE,
    progress DOUBLE PRECISION NOT NULL DEFAULT 0,
    created_at_ms BIGINT NOT NULL,
    started_at_ms BIGINT,
    finished_at_ms BIGINT,
    result TEXT,
    error TEXT,
    attempts BIGINT NOT NULL DEFAULT 0,
    -- Claims that ended with their worker gone (its lease ran out).
    lost_attempts BIGINT NOT NULL DEFAULT 0,
    -- The worker holding a running job, and until when.
    lease_owner TEXT,
    lease_until_ms BIGINT
);
CREATE INDEX jobs_status_created ON jobs (status, created_at_ms, id);

CREATE TABLE job_chunks (
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    chunk BIGINT NOT NULL,
    -- The chunk's items [item_start, item_end), e.g. goal indices.
    item_start BIGINT NOT NULL,
    item_end BIGINT NOT NULL,
    status TEXT NOT NULL,
    lease_owner TEXT,
    lease_until_ms BIGINT,
    result TEXT,
    -- Who stored the result.
    done_by TEXT,
    PRIMARY KEY (job_id, chunk)
);
