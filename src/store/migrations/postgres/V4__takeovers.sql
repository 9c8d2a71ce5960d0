-- The lease owner a running job was last taken from when its lease ran out (a lost attempt),
-- and whether that owner has since said it was alive after all (its lease ran out in a store
-- outage, or while it stalled): then the takeover no longer counts toward the crash-loop
-- guard, and that owner may still store the outcome it computed.
ALTER TABLE jobs ADD COLUMN taken_from TEXT;
ALTER TABLE jobs ADD COLUMN taken_from_alive BOOLEAN NOT NULL DEFAULT FALSE;
