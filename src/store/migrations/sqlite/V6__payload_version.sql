-- The format a job's payloads (request, chunk results, result) were written in
-- (store::PAYLOAD_VERSION of the build that stored it): a build claims only the jobs it can
-- read, so an older replica leaves a newer one's jobs alone during a rolling upgrade.
ALTER TABLE jobs ADD COLUMN payload_version INTEGER NOT NULL DEFAULT 1;
