-- A job's webhook: the URL it is POSTed to once the job is final, and how delivery went.
-- Kept in the store so that a delivery due when a replica dies is made by another one.
CREATE TABLE job_callbacks (
    job_id TEXT PRIMARY KEY REFERENCES jobs (id) ON DELETE CASCADE,
    url TEXT NOT NULL,
    status TEXT NOT NULL,
    attempts BIGINT NOT NULL DEFAULT 0,
    -- Due from then on, once the job is final.
    next_attempt_at_ms BIGINT NOT NULL DEFAULT 0,
    last_attempt_at_ms BIGINT,
    last_error TEXT,
    delivered_at_ms BIGINT,
    -- The process making an attempt now, and until when (a crash mid-POST frees it).
    lease_owner TEXT,
    lease_until_ms BIGINT
);
CREATE INDEX job_callbacks_due ON job_callbacks (status, next_attempt_at_ms);
