-- The tenant a job belongs to (the API key's, from the keys file); NULL when the server ran
-- without keys. A key sees only its tenant's jobs, an admin key every job.
ALTER TABLE jobs ADD COLUMN tenant TEXT;
CREATE INDEX IF NOT EXISTS jobs_by_tenant ON jobs (tenant, created_at_ms);
