-- A job's webhook: the URL it is POSTed to once the job is final, and how delivery went.
-- Kept in the store so that a delivery due when a process dies is made by the next one.
CREATE TABLE IF NOT EXISTS job_callbacks (
    job_id TEXT PRIMARY KEY REFERENCES jobs (id) ON DELETE CASCADE,
    url TEXT NOT NULL,
    status TEXT NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0,
    -- Due from then on, once the job is final.
    next_attempt_at_ms INTEGER NOT NULL DEFAULT 0,
    last_attempt_at_ms INTEGER,
    last_error TEXT,
    delivered_at_ms INTEGER,
    -- The process making an attempt now, and until when (a crash mid-POST frees it).
    lease_owner TEXT,
    lease_until_ms INTEGER
);
CREATE INDEX IF NOT EXISTS job_callbacks_due ON job_callbacks (status, next_attempt_at_ms);
