-- Jobs and their chunks. This is the schema the hand-kept ladder of earlier builds reached
-- (PRAGMA user_version 3); IF NOT EXISTS makes it a no-op on their files, so they open with
-- their jobs kept. Status columns hold the stored names of flightrisk::store::model's enums.
CREATE TABLE IF NOT EXISTS jobs (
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
    attempts INTEGER NOT NULL DEFAULT 0,
    -- Starts that ended with the process gone (found running at start-up).
    lost_attempts INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS jobs_status_created ON jobs (status, created_at_ms);

CREATE TABLE IF NOT EXISTS job_chunks (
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
