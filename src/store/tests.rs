//! Behaviour of the store, through its public operations.

use super::*;

/// A path no other test uses, for a database file.
fn temp_path() -> std::path::PathBuf {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    std::env::temp_dir().join(format!(
        "flightrisk-store-{}-{}-{n}.sqlite",
        std::process::id(),
        now_ms()
    ))
}

fn temp_store() -> (SqliteStore, std::path::PathBuf) {
    let path = temp_path();
    (SqliteStore::open(&path).unwrap(), path)
}

#[test]
fn lifecycle_idempotency_and_requeue() {
    let (mut s, path) = temp_store();
    let Insert::Created(a) = s
        .insert("a", JobKind::Assessment, "{}", Some("k"), 10)
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(a.status, JobStatus::Accepted);
    assert_eq!(
        s.insert("b", JobKind::Assessment, "{}", Some("k"), 10)
            .unwrap(),
        Insert::Existing(a.clone())
    );
    assert_eq!(
        s.insert("c", JobKind::Assessment, "{\"x\":1}", Some("k"), 10)
            .unwrap(),
        Insert::KeyConflict
    );
    let claimed = s.claim_next().unwrap().unwrap();
    assert_eq!(
        (claimed.id.as_str(), claimed.status),
        ("a", JobStatus::Running)
    );
    assert!(s.claim_next().unwrap().is_none(), "one job, claimed once");
    assert_eq!(s.requeue_all_running().unwrap(), 1);
    let again = s.claim_next().unwrap().unwrap();
    assert_eq!(again.attempts, 2);
    s.finish("a", Ok("{\"r\":1}")).unwrap();
    let done = s.get("a").unwrap().unwrap();
    assert_eq!(done.status, JobStatus::Successful);
    assert_eq!(done.result.as_deref(), Some("{\"r\":1}"));
    // A finished job cannot be dismissed or finished again.
    assert_eq!(
        s.dismiss("a").unwrap().unwrap().status,
        JobStatus::Successful
    );
    s.finish("a", Err("late")).unwrap();
    assert_eq!(s.get("a").unwrap().unwrap().status, JobStatus::Successful);
    assert_eq!(s.purge_finished_before(now_ms() + 1).unwrap(), 1);
    assert!(s.get("a").unwrap().is_none());
    drop(s);
    let _ = std::fs::remove_file(&path);
}

/// A job that kills the process under it is run MAX_LOST_ATTEMPTS times, then fails with a
/// reason; a clean shutdown's re-queue does not use up an attempt.
#[test]
fn a_job_that_keeps_killing_the_process_fails() {
    let (mut s, path) = temp_store();
    s.insert("p", JobKind::Sweep, "{}", None, 10).unwrap();
    s.claim_next().unwrap().unwrap();
    s.requeue("p").unwrap(); // graceful shutdown
    for _ in 0..MAX_LOST_ATTEMPTS {
        assert_eq!(s.claim_next().unwrap().unwrap().id, "p");
        assert_eq!(s.requeue_all_running().unwrap(), 1); // the start after a crash
    }
    assert!(s.claim_next().unwrap().is_none());
    let failed = s.get("p").unwrap().unwrap();
    assert_eq!(failed.status, JobStatus::Failed);
    assert_eq!(failed.error.as_deref(), Some(LOST_ERROR));
    assert_eq!(failed.attempts, MAX_LOST_ATTEMPTS + 1);
    assert!(LOST_ERROR.contains(&MAX_LOST_ATTEMPTS.to_string()));
    drop(s);
    let _ = std::fs::remove_file(&path);
}

/// Two connections (as two processes would) submitting at once into one file: every
/// submission is stored, none answers "database is locked".
#[test]
fn two_writers_on_one_file_lose_no_submission() {
    let (s, path) = temp_store();
    drop(s);
    let writers: Vec<_> = (0..2)
        .map(|w| {
            let path = path.clone();
            std::thread::spawn(move || {
                let mut s = SqliteStore::open(&path).unwrap();
                (0..150)
                    .filter(|i| {
                        let id = format!("w{w}-{i}");
                        let key = format!("key-{w}-{i}");
                        let chunks = [0..16, 16..20];
                        let r = s.insert_chunked(
                            &id,
                            JobKind::Sweep,
                            "{}",
                            Some(&key),
                            100_000,
                            &chunks,
                        );
                        if let Err(e) = &r {
                            eprintln!("{id}: {e}");
                        }
                        matches!(r, Ok(Insert::Created(_)))
                    })
                    .count()
            })
        })
        .collect();
    let stored: usize = writers.into_iter().map(|w| w.join().unwrap()).sum();
    assert_eq!(stored, 300);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn chunks_are_leased_once_taken_over_after_expiry_and_survive_a_restart() {
    let (mut s, path) = temp_store();
    s.insert_chunked(
        "a",
        JobKind::Sweep,
        "{}",
        None,
        10,
        &[0..10, 10..20, 20..25],
    )
    .unwrap();
    assert!(
        s.claim_chunk(None, 60_000).unwrap().is_none(),
        "job not running yet"
    );
    s.claim_next().unwrap().unwrap();
    let c0 = s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
    assert_eq!((c0.chunk, c0.items.clone()), (0, 0..10));
    let c1 = s.claim_chunk(None, -1).unwrap().unwrap();
    assert_eq!(c1.chunk, 1, "another worker gets the next chunk");
    // Chunk 1's lease has run out: a third worker takes it over.
    let c1b = s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
    assert_eq!(c1b.chunk, 1);
    assert!(s.complete_chunk("a", 0, "[0]").unwrap());
    assert!(s.complete_chunk("a", 1, "[1]").unwrap());
    assert!(!s.complete_chunk("a", 1, "[1 again]").unwrap(), "done once");
    let p = s.chunk_progress("a").unwrap();
    assert_eq!(
        (p.chunks, p.done_chunks, p.items, p.done_items),
        (3, 2, 25, 20)
    );
    // Restart: the job is queued again, done chunks stay done, chunk 2 is left.
    s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
    s.requeue_all_running().unwrap();
    s.claim_next().unwrap().unwrap();
    let c2 = s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
    assert_eq!(c2.chunk, 2);
    assert!(s.claim_chunk(Some("a"), 60_000).unwrap().is_none());
    assert!(s.renew_chunk("a", 2, 60_000).unwrap());
    s.release_chunk("a", 2).unwrap();
    assert!(!s.renew_chunk("a", 2, 60_000).unwrap(), "released");
    assert_eq!(s.chunk_results("a").unwrap(), ["[0]", "[1]"]);
    // A dismissed job's chunks are not handed out or renewed.
    let c2 = s.claim_chunk(Some("a"), 60_000).unwrap().unwrap();
    s.dismiss("a").unwrap();
    assert!(!s.renew_chunk("a", c2.chunk, 60_000).unwrap());
    assert!(s.claim_chunk(None, 60_000).unwrap().is_none());
    assert_eq!(s.purge_finished_before(now_ms() + 1).unwrap(), 1);
    assert_eq!(s.chunk_progress("a").unwrap().chunks, 0, "chunks purged");
    drop(s);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_dismissed_running_job_stays_dismissed() {
    let (mut s, path) = temp_store();
    s.insert("a", JobKind::Assessment, "{}", None, 10).unwrap();
    assert_eq!(
        s.insert("b", JobKind::Assessment, "{}", None, 0).unwrap(),
        Insert::QueueFull { waiting: 1 }
    );
    s.claim_next().unwrap();
    assert!(s.set_progress("a", 0.5).unwrap());
    assert_eq!(
        s.dismiss("a").unwrap().unwrap().status,
        JobStatus::Dismissed
    );
    assert!(
        !s.set_progress("a", 0.6).unwrap(),
        "the worker learns of it"
    );
    s.finish("a", Ok("{}")).unwrap();
    assert_eq!(s.get("a").unwrap().unwrap().status, JobStatus::Dismissed);
    let counts = s.count_by_status().unwrap();
    assert!(counts.contains(&(JobStatus::Dismissed, 1)));
    s.insert("c", JobKind::Sweep, "{}", None, 10).unwrap();
    let ids = |kind, status| {
        let (jobs, total) = s.list(kind, status, 10, 0).unwrap();
        assert_eq!(jobs.len(), total);
        jobs.into_iter().map(|j| j.id).collect::<Vec<_>>()
    };
    assert_eq!(ids(None, None), ["c", "a"]);
    assert_eq!(ids(Some(JobKind::Sweep), None), ["c"]);
    assert_eq!(ids(None, Some(JobStatus::Dismissed)), ["a"]);
    assert!(ids(Some(JobKind::Sweep), Some(JobStatus::Dismissed)).is_empty());
    drop(s);
    let _ = std::fs::remove_file(&path);
}

/// The schema the hand-kept ladder of earlier builds wrote (user_version 3), with a job in it:
/// the refinery migration takes the file over and the job is still there.
#[test]
fn a_file_from_the_old_migration_ladder_opens_with_its_jobs() {
    let path = temp_path();
    {
        let conn = rusqlite::Connection::open(&path).unwrap();
        conn.execute_batch(include_str!("migrations/sqlite/V1__jobs_and_chunks.sql"))
            .unwrap();
        conn.execute_batch(
            "INSERT INTO jobs (id, kind, status, request, request_sha256, created_at_ms)
             VALUES ('old', 'sweep', 'accepted', '{}', 'x', 1);
             PRAGMA user_version = 3;",
        )
        .unwrap();
    }
    let mut s = SqliteStore::open(&path).unwrap();
    let old = s.claim_next().unwrap().unwrap();
    assert_eq!((old.id.as_str(), old.kind), ("old", JobKind::Sweep));
    drop(s);
    // Opening again applies nothing twice.
    SqliteStore::open(&path).unwrap();
    // A file an early build left part-way up its ladder is refused with a reason.
    rusqlite::Connection::open(&path)
        .unwrap()
        .pragma_update(None, "user_version", 2)
        .unwrap();
    let refused = SqliteStore::open(&path).err().unwrap().to_string();
    assert!(refused.contains("schema version 2"), "{refused}");
    let _ = std::fs::remove_file(&path);
}

/// Processes starting together on a new file each run the migrations; all of them open it.
#[test]
fn concurrent_first_opens_all_succeed() {
    let path = temp_path();
    let barrier = std::sync::Arc::new(std::sync::Barrier::new(4));
    let opens: Vec<_> = (0..4)
        .map(|_| {
            let (path, barrier) = (path.clone(), barrier.clone());
            std::thread::spawn(move || {
                barrier.wait();
                SqliteStore::open(&path)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            })
        })
        .collect();
    for o in opens {
        o.join().unwrap().unwrap();
    }
    let _ = std::fs::remove_file(&path);
}

/// A row whose status no build knows is an error naming it, not a panic or a guess.
#[test]
fn an_unknown_stored_status_is_an_error() {
    let (s, path) = temp_store();
    drop(s);
    rusqlite::Connection::open(&path)
        .unwrap()
        .execute_batch(
            "INSERT INTO jobs (id, kind, status, request, request_sha256, created_at_ms)
             VALUES ('odd', 'assessment', 'paused', '{}', 'x', 1)",
        )
        .unwrap();
    let s = SqliteStore::open(&path).unwrap();
    let e = s.get("odd").err().unwrap().to_string();
    assert!(e.contains("'paused' is not a stored JobStatus"), "{e}");
    let _ = std::fs::remove_file(&path);
}
