-- Leases on whole jobs, owners on chunks (several processes sharing the file each take over
-- only what a vanished worker held), and who stored each chunk's result.
ALTER TABLE jobs ADD COLUMN lease_owner TEXT;
ALTER TABLE jobs ADD COLUMN lease_until_ms INTEGER;
ALTER TABLE job_chunks ADD COLUMN lease_owner TEXT;
ALTER TABLE job_chunks ADD COLUMN done_by TEXT;
