//! Behaviour of the store through [`JobStore`]: every test in [`behaviour`] runs on each
//! backend, then a few on what only one backend has (SQLite's file history).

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

/// A database of its own for one test, on one backend.
enum TestDb {
    Sqlite(std::path::PathBuf),
    /// A schema of its own in the test server's database (`url` reaches it).
    Postgres {
        admin_url: String,
        schema: String,
    },
}

/// The PostgreSQL server the tests use (`.ci/with-postgres` starts one and sets it).
const POSTGRES_URL_VAR: &str = "FLIGHTRISK_TEST_POSTGRES_URL";

impl TestDb {
    fn sqlite() -> Self {
        Self::Sqlite(temp_path())
    }

    /// A fresh schema on the test server; `None` (the test skips, saying so) without one,
    /// except under CI, where a missing server fails the run.
    async fn postgres(test: &str) -> Option<Self> {
        let Ok(admin_url) = std::env::var(POSTGRES_URL_VAR) else {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "{POSTGRES_URL_VAR} is not set: CI runs the tests under .ci/with-postgres"
            );
            eprintln!("{test}: skipped on PostgreSQL ({POSTGRES_URL_VAR} not set)");
            return None;
        };
        let schema = temp_path()
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .replace('-', "_");
        super::postgres::execute_once(&admin_url, &format!("CREATE SCHEMA {schema}"))
            .await
            .unwrap();
        Some(Self::Postgres { admin_url, schema })
    }

    /// A handle on the database; each call is another connection, as another process's.
    async fn open(&self) -> JobStore {
        let location = match self {
            Self::Sqlite(path) => StoreLocation::Sqlite(path.clone()),
            Self::Postgres { admin_url, schema } => {
                StoreLocation::Postgres(super::postgres::url_with_schema(admin_url, schema))
            }
        };
        let pool = PoolSettings {
            max_size: 4,
            timeout: std::time::Duration::from_secs(10),
        };
        JobStore::open(&location, pool).await.unwrap()
    }
}

impl Drop for TestDb {
    fn drop(&mut self) {
        match self {
            Self::Sqlite(path) => {
                for suffix in ["", "-wal", "-shm"] {
                    let mut p = path.clone().into_os_string();
                    p.push(suffix);
                    let _ = std::fs::remove_file(p);
                }
            }
            Self::Postgres { admin_url, schema } => {
                let (url, sql) = (admin_url.clone(), format!("DROP SCHEMA {schema} CASCADE"));
                // Drop may run inside the test's runtime: the clean-up gets a thread and a
                // runtime of its own.
                let _ = std::thread::spawn(move || {
                    tokio::runtime::Builder::new_current_thread()
                        .enable_all()
                        .build()
                        .unwrap()
                        .block_on(super::postgres::execute_once(&url, &sql))
                })
                .join();
            }
        }
    }
}

fn job(id: &str, kind: JobKind, request: &str) -> NewJob {
    NewJob {
        id: id.into(),
        kind,
        request: request.into(),
        idempotency_key: None,
        tenant: None,
        max_waiting: 10,
        chunks: Vec::new(),
        callback_url: None,
        payload_version: PAYLOAD_VERSION,
    }
}

fn keyed(id: &str, request: &str, key: &str) -> NewJob {
    NewJob {
        idempotency_key: Some(key.into()),
        ..job(id, JobKind::Assessment, request)
    }
}

/// A lease that has run out by the time anyone looks: the worker holding it vanished.
const GONE: i64 = -1;
const LEASE: i64 = 60_000;

/// The tests every backend passes, each given a fresh database.
mod behaviour {
    use super::*;

    pub async fn lifecycle_idempotency_and_requeue(db: TestDb) {
        let s = db.open().await;
        let Insert::Created(a) = s.insert(keyed("a", "{}", "k")).await.unwrap() else {
            panic!()
        };
        assert_eq!(a.status, JobStatus::Accepted);
        assert_eq!(
            s.insert(keyed("b", "{}", "k")).await.unwrap(),
            Insert::Existing(a.clone())
        );
        assert_eq!(
            s.insert(keyed("c", "{\"x\":1}", "k")).await.unwrap(),
            Insert::KeyConflict
        );
        let claimed = s.claim_next("w1", LEASE).await.unwrap().unwrap();
        assert_eq!(
            (claimed.id.as_str(), claimed.status),
            ("a", JobStatus::Running)
        );
        assert!(
            s.claim_next("w2", LEASE).await.unwrap().is_none(),
            "one job, claimed once, while its lease holds"
        );
        s.requeue("a", "w2").await.unwrap();
        assert_eq!(
            s.get("a").await.unwrap().unwrap().status,
            JobStatus::Running,
            "only the holder puts a job back"
        );
        s.requeue("a", "w1").await.unwrap();
        let again = s.claim_next("w2", LEASE).await.unwrap().unwrap();
        assert_eq!(again.attempts, 2);
        assert!(
            !s.finish("a", Some("w1"), Ok("{\"r\":0}".into()))
                .await
                .unwrap(),
            "the old holder's outcome is refused"
        );
        assert!(
            s.finish("a", Some("w2"), Ok("{\"r\":1}".into()))
                .await
                .unwrap()
        );
        let done = s.get("a").await.unwrap().unwrap();
        assert_eq!(done.status, JobStatus::Successful);
        assert_eq!(done.result.as_deref(), Some("{\"r\":1}"));
        // A finished job cannot be finished again; dismissed, it drops its result and keeps
        // its finishing time.
        assert!(!s.finish("a", None, Err("late".into())).await.unwrap());
        assert_eq!(
            s.get("a").await.unwrap().unwrap().status,
            JobStatus::Successful
        );
        let dismissed = s.dismiss("a").await.unwrap().unwrap();
        assert_eq!(dismissed.status, JobStatus::Dismissed);
        assert_eq!(dismissed.result, None);
        assert_eq!(dismissed.finished_at_ms, done.finished_at_ms);
        assert_eq!(s.dismiss("a").await.unwrap().unwrap(), dismissed, "once");
        assert!(!s.finish("a", None, Ok("{}".into())).await.unwrap());
        assert_eq!(s.purge_finished_before(now_ms() + 1).await.unwrap(), 1);
        assert!(s.get("a").await.unwrap().is_none());
    }

    /// A job whose worker vanished is taken over once its lease runs out, and only then; the
    /// vanished worker's renewals fail from then on, the new holder's succeed.
    pub async fn a_vanished_workers_job_is_taken_over(db: TestDb) {
        let s = db.open().await;
        s.insert(job("a", JobKind::Assessment, "{}")).await.unwrap();
        s.insert(job("b", JobKind::Assessment, "{}")).await.unwrap();
        let a = s.claim_next("w1", LEASE).await.unwrap().unwrap();
        assert!(s.renew_job("a", "w1", LEASE).await.unwrap());
        let b = s.claim_next("w2", GONE).await.unwrap().unwrap();
        assert_eq!((a.id.as_str(), b.id.as_str()), ("a", "b"));
        // w1 is alive: nothing of its is taken; w2's lease ran out: b is.
        let taken = s.claim_next("w3", LEASE).await.unwrap().unwrap();
        assert_eq!((taken.id.as_str(), taken.attempts), ("b", 2));
        assert!(!s.renew_job("b", "w2", LEASE).await.unwrap());
        assert!(s.renew_job("b", "w3", LEASE).await.unwrap());
        assert!(s.claim_next("w4", LEASE).await.unwrap().is_none());
        // A dismissed job's lease is not renewed: its worker stops.
        s.dismiss("a").await.unwrap();
        assert!(!s.renew_job("a", "w1", LEASE).await.unwrap());
    }

    /// A job whose worker vanishes under it MAX_LOST_ATTEMPTS times fails with a reason; a
    /// clean shutdown's re-queue does not use up an attempt.
    pub async fn a_job_that_keeps_killing_its_worker_fails(db: TestDb) {
        let s = db.open().await;
        s.insert(job("p", JobKind::Sweep, "{}")).await.unwrap();
        s.claim_next("w0", LEASE).await.unwrap().unwrap();
        s.requeue("p", "w0").await.unwrap(); // graceful shutdown
        for i in 0..MAX_LOST_ATTEMPTS {
            let owner = format!("w{}", i + 1);
            assert_eq!(s.claim_next(&owner, GONE).await.unwrap().unwrap().id, "p");
        }
        assert!(s.claim_next("w9", LEASE).await.unwrap().is_none());
        let failed = s.get("p").await.unwrap().unwrap();
        assert_eq!(failed.status, JobStatus::Failed);
        assert_eq!(failed.error.as_deref(), Some(LOST_ERROR));
        assert_eq!(failed.attempts, MAX_LOST_ATTEMPTS + 1);
        assert!(LOST_ERROR.contains(&MAX_LOST_ATTEMPTS.to_string()));
    }

    /// A worker that was alive when its lease ran out (a store outage, a stall) says so on
    /// reconnecting: the takeover is given back as a lost attempt, once, so outages never add
    /// up to the crash-loop guard; and its outcome, computed already, may still be stored (the
    /// worker that took over then finds the job finished at its next renewal).
    pub async fn a_live_worker_that_lost_its_lease_loses_no_attempt(db: TestDb) {
        let s = db.open().await;
        s.insert(job("p", JobKind::Assessment, "{}")).await.unwrap();
        s.claim_next("w0", GONE).await.unwrap().unwrap();
        for i in 1..=2 * MAX_LOST_ATTEMPTS {
            let (was, now) = (format!("w{}", i - 1), format!("w{i}"));
            let taken = s.claim_next(&now, GONE).await.unwrap();
            assert_eq!(taken.map(|j| j.attempts), Some(i + 1), "takeover {i}");
            assert!(!s.renew_job("p", &was, LEASE).await.unwrap());
            assert!(s.alive_after_all("p", &was).await.unwrap(), "given back");
            assert!(!s.alive_after_all("p", &was).await.unwrap(), "once");
            assert!(!s.alive_after_all("p", "w-never").await.unwrap());
        }
        // Twice the guard's takeovers, each given back: the job still runs.
        assert_eq!(
            s.get("p").await.unwrap().unwrap().status,
            JobStatus::Running
        );
        let last = format!("w{}", 2 * MAX_LOST_ATTEMPTS);
        // The worker it was taken from stores its outcome; the holder's renewal then fails.
        s.claim_next("w-next", LEASE).await.unwrap().unwrap();
        assert!(
            s.finish("p", Some(&last), Ok("{\"x\":1}".into()))
                .await
                .unwrap()
        );
        assert!(!s.renew_job("p", "w-next", LEASE).await.unwrap());
        let done = s.get("p").await.unwrap().unwrap();
        assert_eq!(done.status, JobStatus::Successful);
        assert_eq!(done.result.as_deref(), Some("{\"x\":1}"));
        assert!(
            !s.finish("p", Some("w-next"), Ok("{}".into()))
                .await
                .unwrap()
        );
        // Only the worker it was last taken from: one taken from earlier has no say.
        s.insert(job("q", JobKind::Assessment, "{}")).await.unwrap();
        s.claim_next("v0", GONE).await.unwrap().unwrap();
        s.claim_next("v1", GONE).await.unwrap().unwrap();
        s.claim_next("v2", LEASE).await.unwrap().unwrap();
        assert!(!s.alive_after_all("q", "v0").await.unwrap());
        assert!(!s.finish("q", Some("v0"), Ok("{}".into())).await.unwrap());
        assert!(s.finish("q", Some("v1"), Ok("{}".into())).await.unwrap());
    }

    /// Two handles (as two processes would) submitting at once: every submission is stored,
    /// none answers "busy"; and the queue's capacity holds across them (exactly `max_waiting`
    /// accepted), which needs the count and the insert in one serialised transaction.
    pub async fn two_writers_lose_no_submission_and_keep_the_capacity(db: TestDb) {
        async fn submit(s: JobStore, w: usize, n: usize, max_waiting: usize) -> usize {
            let mut stored = 0;
            for i in 0..n {
                let new = NewJob {
                    idempotency_key: Some(format!("key-{max_waiting}-{w}-{i}")),
                    max_waiting,
                    chunks: vec![0..16, 16..20],
                    ..job(&format!("w{max_waiting}-{w}-{i}"), JobKind::Sweep, "{}")
                };
                match s.insert(new).await {
                    Ok(Insert::Created(_)) => stored += 1,
                    Ok(Insert::QueueFull { .. }) => {}
                    other => panic!("{other:?}"),
                }
            }
            stored
        }
        let (s1, s2) = (db.open().await, db.open().await);
        let (a, b) = tokio::join!(
            tokio::spawn(submit(s1.clone(), 0, 150, 100_000)),
            tokio::spawn(submit(s2.clone(), 1, 150, 100_000))
        );
        assert_eq!(a.unwrap() + b.unwrap(), 300);
        let (a, b) = tokio::join!(
            tokio::spawn(submit(s1, 0, 40, 320)),
            tokio::spawn(submit(s2.clone(), 1, 40, 320))
        );
        assert_eq!(a.unwrap() + b.unwrap(), 20, "room for 20 more");
        let (_, total) = s2
            .list(
                &JobFilter {
                    status: Some(JobStatus::Accepted),
                    ..Default::default()
                },
                1,
                0,
            )
            .await
            .unwrap();
        assert_eq!(total, 320);
    }

    /// A replica of a newer build stored a job this build cannot read: it is left waiting for
    /// the replicas that can (visible, not failed), and the jobs behind it are taken as usual.
    pub async fn a_job_in_a_newer_payload_format_is_left_to_the_builds_that_read_it(db: TestDb) {
        let s = db.open().await;
        let newer = NewJob {
            payload_version: PAYLOAD_VERSION + 1,
            ..job("newer", JobKind::Assessment, "{\"from\":\"the future\"}")
        };
        s.insert(newer).await.unwrap();
        s.insert(job("current", JobKind::Assessment, "{}"))
            .await
            .unwrap();
        let claimed = s.claim_next("w1", LEASE).await.unwrap().unwrap();
        assert_eq!(claimed.id, "current");
        assert!(s.claim_next("w1", LEASE).await.unwrap().is_none());
        let left = s.get("newer").await.unwrap().unwrap();
        assert_eq!((left.status, left.attempts), (JobStatus::Accepted, 0));
    }

    pub async fn chunks_are_leased_once_taken_over_after_expiry_and_kept(db: TestDb) {
        let s = db.open().await;
        let sweep = NewJob {
            chunks: vec![0..10, 10..20, 20..25],
            ..job("a", JobKind::Sweep, "{}")
        };
        s.insert(sweep).await.unwrap();
        assert!(
            s.claim_chunk(None, "w1", LEASE).await.unwrap().is_none(),
            "job not running yet"
        );
        s.claim_next("w1", LEASE).await.unwrap().unwrap();
        let c0 = s
            .claim_chunk(Some("a"), "w1", LEASE)
            .await
            .unwrap()
            .unwrap();
        assert_eq!((c0.chunk, c0.items.clone()), (0, 0..10));
        let c1 = s.claim_chunk(None, "w2", GONE).await.unwrap().unwrap();
        assert_eq!(c1.chunk, 1, "another worker gets the next chunk");
        // Chunk 1's lease has run out: a third worker takes it over.
        let c1b = s
            .claim_chunk(Some("a"), "w3", LEASE)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(c1b.chunk, 1);
        assert!(!s.renew_chunk("a", 1, "w2", LEASE).await.unwrap());
        assert!(s.complete_chunk("a", 0, "w1", "[0]".into()).await.unwrap());
        assert!(s.complete_chunk("a", 1, "w3", "[1]".into()).await.unwrap());
        assert!(
            !s.complete_chunk("a", 1, "w2", "[1 again]".into())
                .await
                .unwrap(),
            "done once"
        );
        assert_eq!(
            s.chunk_done_by("a").await.unwrap(),
            [(0, "w1".to_string()), (1, "w3".to_string())]
        );
        let p = s.chunk_progress("a").await.unwrap();
        assert_eq!(
            (p.chunks, p.done_chunks, p.items, p.done_items),
            (3, 2, 25, 20)
        );
        // A shutdown: the chunk and the job go back; done chunks stay done.
        let c2 = s
            .claim_chunk(Some("a"), "w1", LEASE)
            .await
            .unwrap()
            .unwrap();
        s.release_chunk("a", c2.chunk, "w2").await.unwrap();
        assert!(
            s.renew_chunk("a", 2, "w1", LEASE).await.unwrap(),
            "only the holder releases"
        );
        s.release_chunk("a", c2.chunk, "w1").await.unwrap();
        assert!(
            !s.renew_chunk("a", 2, "w1", LEASE).await.unwrap(),
            "released"
        );
        s.requeue("a", "w1").await.unwrap();
        s.claim_next("w2", LEASE).await.unwrap().unwrap();
        let c2 = s
            .claim_chunk(Some("a"), "w2", LEASE)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(c2.chunk, 2);
        assert!(
            s.claim_chunk(Some("a"), "w2", LEASE)
                .await
                .unwrap()
                .is_none()
        );
        assert_eq!(s.chunk_results("a").await.unwrap(), ["[0]", "[1]"]);
        assert_eq!(
            s.get("a").await.unwrap().unwrap().lease_owner.as_deref(),
            Some("w2")
        );
        // A dismissed job's chunks are not handed out or renewed.
        s.dismiss("a").await.unwrap();
        assert!(!s.renew_chunk("a", 2, "w2", LEASE).await.unwrap());
        assert!(s.claim_chunk(None, "w1", LEASE).await.unwrap().is_none());
        assert_eq!(s.purge_finished_before(now_ms() + 1).await.unwrap(), 1);
        assert_eq!(
            s.chunk_progress("a").await.unwrap().chunks,
            0,
            "chunks purged"
        );
    }

    /// A finished sweep keeps who did each chunk (the results move into the job's).
    pub async fn a_finished_job_keeps_who_did_its_chunks(db: TestDb) {
        let s = db.open().await;
        let sweep = NewJob {
            chunks: vec![0..1, 1..2],
            ..job("a", JobKind::Sweep, "{}")
        };
        s.insert(sweep).await.unwrap();
        s.claim_next("w1", LEASE).await.unwrap().unwrap();
        for (owner, chunk) in [("w1", 0), ("w2", 1)] {
            let c = s
                .claim_chunk(Some("a"), owner, LEASE)
                .await
                .unwrap()
                .unwrap();
            assert_eq!(c.chunk, chunk);
            assert!(
                s.complete_chunk("a", chunk, owner, "[]".into())
                    .await
                    .unwrap()
            );
        }
        assert!(s.finish("a", Some("w1"), Ok("{}".into())).await.unwrap());
        assert!(s.chunk_results("a").await.unwrap().is_empty());
        assert_eq!(
            s.chunk_done_by("a").await.unwrap(),
            [(0, "w1".to_string()), (1, "w2".to_string())]
        );
        assert_eq!(s.get("a").await.unwrap().unwrap().lease_owner, None);
    }

    /// Each kind waits in a queue of its own: site builds that fill theirs (here 2) refuse the
    /// next build, while an assessment job with the same limit is still taken, and so is a
    /// sweep; a build that starts frees its place.
    pub async fn each_kind_waits_in_a_queue_of_its_own(db: TestDb) {
        let s = db.open().await;
        let with_limit = |id: &str, kind| NewJob {
            max_waiting: 2,
            ..job(id, kind, "{}")
        };
        for id in ["b1", "b2"] {
            let created = s.insert(with_limit(id, JobKind::SiteBuild)).await.unwrap();
            assert!(matches!(created, Insert::Created(_)), "{created:?}");
        }
        assert_eq!(
            s.insert(with_limit("b3", JobKind::SiteBuild))
                .await
                .unwrap(),
            Insert::QueueFull { waiting: 2 }
        );
        for (id, kind) in [("a1", JobKind::Assessment), ("s1", JobKind::Sweep)] {
            let created = s.insert(with_limit(id, kind)).await.unwrap();
            assert!(matches!(created, Insert::Created(_)), "{kind}: {created:?}");
        }
        let counts = s.count_by_kind_and_status().await.unwrap();
        assert!(
            counts.contains(&(JobKind::SiteBuild, JobStatus::Accepted, 2)),
            "{counts:?}"
        );
        assert!(
            counts.contains(&(JobKind::Assessment, JobStatus::Accepted, 1)),
            "{counts:?}"
        );
        let claimed = s
            .claim_next_of("w1", LEASE, KindFilter::Only(JobKind::SiteBuild))
            .await
            .unwrap();
        assert!(claimed.is_some());
        let created = s
            .insert(with_limit("b3", JobKind::SiteBuild))
            .await
            .unwrap();
        assert!(matches!(created, Insert::Created(_)), "{created:?}");
    }

    pub async fn a_dismissed_running_job_stays_dismissed(db: TestDb) {
        let s = db.open().await;
        s.insert(job("a", JobKind::Assessment, "{}")).await.unwrap();
        let full = NewJob {
            max_waiting: 1,
            ..job("b", JobKind::Assessment, "{}")
        };
        assert_eq!(
            s.insert(full).await.unwrap(),
            Insert::QueueFull { waiting: 1 }
        );
        s.claim_next("w1", LEASE).await.unwrap();
        assert!(s.set_progress("a", 0.5).await.unwrap());
        assert_eq!(
            s.get("a").await.unwrap().unwrap().progress,
            0.5,
            "progress is seen by every handle"
        );
        assert_eq!(
            s.dismiss("a").await.unwrap().unwrap().status,
            JobStatus::Dismissed
        );
        assert!(
            !s.set_progress("a", 0.6).await.unwrap(),
            "the worker learns of it"
        );
        assert!(!s.finish("a", Some("w1"), Ok("{}".into())).await.unwrap());
        assert_eq!(
            s.get("a").await.unwrap().unwrap().status,
            JobStatus::Dismissed
        );
        let counts = s.count_by_kind_and_status().await.unwrap();
        let kind_of_a = s.get("a").await.unwrap().unwrap().kind;
        assert!(
            counts.contains(&(kind_of_a, JobStatus::Dismissed, 1)),
            "{counts:?}"
        );
        assert_eq!(counts.len(), JobKind::ALL.len() * JobStatus::ALL.len());
        s.insert(job("c", JobKind::Sweep, "{}")).await.unwrap();
        let ids = async |kind, status| {
            let filter = JobFilter {
                kind,
                status,
                tenant: None,
            };
            let (jobs, total) = s.list(&filter, 10, 0).await.unwrap();
            assert_eq!(jobs.len(), total);
            jobs.into_iter().map(|j| j.id).collect::<Vec<_>>()
        };
        assert_eq!(ids(None, None).await, ["c", "a"]);
        assert_eq!(ids(Some(JobKind::Sweep), None).await, ["c"]);
        assert_eq!(ids(None, Some(JobStatus::Dismissed)).await, ["a"]);
        assert!(
            ids(Some(JobKind::Sweep), Some(JobStatus::Dismissed))
                .await
                .is_empty()
        );
        s.ping().await.unwrap();
    }

    /// General workers pass over site builds and vehicle fits to the next job; site-build
    /// workers take only builds, fit workers only fits.
    pub async fn claims_take_only_the_kinds_asked_for(db: TestDb) {
        let s = db.open().await;
        s.insert(job("build", JobKind::SiteBuild, "{}"))
            .await
            .unwrap();
        s.insert(job("sweep", JobKind::Sweep, "{}")).await.unwrap();
        s.insert(job("x-build", JobKind::SiteBuild, "{}"))
            .await
            .unwrap();
        let general = || s.claim_next_of("w1", LEASE, KindFilter::Short);
        let builder = || s.claim_next_of("w2", LEASE, KindFilter::Only(JobKind::SiteBuild));
        assert_eq!(general().await.unwrap().unwrap().id, "sweep");
        assert!(general().await.unwrap().is_none(), "only builds are left");
        assert_eq!(builder().await.unwrap().unwrap().id, "build");
        s.insert(job("y-sweep", JobKind::Sweep, "{}"))
            .await
            .unwrap();
        assert_eq!(
            builder().await.unwrap().unwrap().id,
            "x-build",
            "the sweep is not its"
        );
        assert!(builder().await.unwrap().is_none());
        assert_eq!(
            s.claim_next("w3", LEASE).await.unwrap().unwrap().id,
            "y-sweep"
        );
        s.insert(job("fit", JobKind::VehicleFit, "{}"))
            .await
            .unwrap();
        assert!(general().await.unwrap().is_none(), "the fit is not theirs");
        assert!(builder().await.unwrap().is_none(), "nor the builders'");
        let fitter = || s.claim_next_of("w4", LEASE, KindFilter::Only(JobKind::VehicleFit));
        assert_eq!(fitter().await.unwrap().unwrap().id, "fit");
    }

    /// Processes starting together on a new database each run the migrations; all of them
    /// open it.
    /// A webhook is due only once its job is final; it is claimed by one process at a time,
    /// retried after its backoff, taken over when its claimant vanished, recorded once, and
    /// deleted with its job.
    pub async fn webhooks_wait_for_the_job_and_are_delivered_once(db: TestDb) {
        let s = db.open().await;
        let hooked = |id: &str| NewJob {
            callback_url: Some(format!("http://127.0.0.1:9/{id}")),
            ..job(id, JobKind::Assessment, "{}")
        };
        s.insert(hooked("a")).await.unwrap();
        s.insert(hooked("b")).await.unwrap();
        s.insert(job("plain", JobKind::Assessment, "{}"))
            .await
            .unwrap();
        let all = ["a", "b", "plain"].map(String::from).to_vec();
        let pending = s.callbacks(all.clone()).await.unwrap();
        assert_eq!(pending.len(), 2, "{pending:?}");
        assert!(
            pending
                .iter()
                .all(|c| c.status == CallbackStatus::Pending && c.attempts == 0)
        );
        assert!(
            s.claim_callback("w1", LEASE).await.unwrap().is_none(),
            "nothing is due before a job is final"
        );
        let a = s.claim_next("w1", LEASE).await.unwrap().unwrap();
        s.finish(&a.id, Some("w1"), Ok("{}".into())).await.unwrap();
        s.dismiss("b").await.unwrap();
        let (first, job_a) = s.claim_callback("w1", LEASE).await.unwrap().unwrap();
        assert_eq!(
            (first.job_id.as_str(), job_a.status),
            ("a", JobStatus::Successful)
        );
        assert_eq!(first.url, "http://127.0.0.1:9/a");
        // a is held by w1; b (dismissed) is the only other one due.
        let (second, job_b) = s.claim_callback("w2", GONE).await.unwrap().unwrap();
        assert_eq!(
            (second.job_id.as_str(), job_b.status),
            ("b", JobStatus::Dismissed)
        );
        // w2 vanished mid-attempt: b is taken over, and w2's late record is refused.
        let (again, _) = s.claim_callback("w3", LEASE).await.unwrap().unwrap();
        assert_eq!(again.job_id, "b");
        assert!(
            !s.record_callback_attempt("b", "w2", CallbackAttempt::Delivered)
                .await
                .unwrap()
        );
        let retry = CallbackAttempt::Retry {
            error: "HTTP 503".into(),
            retry_in_ms: 60_000,
        };
        assert!(s.record_callback_attempt("b", "w3", retry).await.unwrap());
        assert!(
            s.record_callback_attempt("a", "w1", CallbackAttempt::Delivered)
                .await
                .unwrap()
        );
        assert!(
            s.claim_callback("w1", LEASE).await.unwrap().is_none(),
            "a is delivered, b waits out its backoff"
        );
        let mut now = s.callbacks(all).await.unwrap();
        now.sort_by(|x, y| x.job_id.cmp(&y.job_id));
        let (a, b) = (&now[0], &now[1]);
        assert_eq!((a.status, a.attempts), (CallbackStatus::Delivered, 1));
        assert!(a.delivered_at_ms.is_some() && a.last_error.is_none());
        assert_eq!((b.status, b.attempts), (CallbackStatus::Pending, 1));
        assert_eq!(b.last_error.as_deref(), Some("HTTP 503"));
        assert!(b.next_attempt_at_ms >= b.last_attempt_at_ms.unwrap() + 60_000);
        assert!(
            !s.record_callback_attempt("a", "w1", CallbackAttempt::Delivered)
                .await
                .unwrap(),
            "a delivered webhook is recorded once"
        );
        assert_eq!(s.purge_finished_before(now_ms() + 1).await.unwrap(), 2);
        assert!(
            s.callbacks(vec!["a".into(), "b".into()])
                .await
                .unwrap()
                .is_empty()
        );
    }

    /// A webhook given up on stays failed with its reason.
    pub async fn a_webhook_given_up_on_stays_failed(db: TestDb) {
        let s = db.open().await;
        s.insert(NewJob {
            callback_url: Some("http://127.0.0.1:9/x".into()),
            ..job("x", JobKind::Sweep, "{}")
        })
        .await
        .unwrap();
        s.dismiss("x").await.unwrap();
        s.claim_callback("w1", LEASE).await.unwrap().unwrap();
        let give_up = CallbackAttempt::GiveUp {
            error: "not allowed".into(),
        };
        assert!(s.record_callback_attempt("x", "w1", give_up).await.unwrap());
        assert!(s.claim_callback("w1", LEASE).await.unwrap().is_none());
        let c = &s.callbacks(vec!["x".into()]).await.unwrap()[0];
        assert_eq!((c.status, c.attempts), (CallbackStatus::Failed, 1));
        assert_eq!(c.last_error.as_deref(), Some("not allowed"));
    }

    pub async fn concurrent_first_opens_all_succeed(db: TestDb) {
        let db = std::sync::Arc::new(db);
        let opens: Vec<_> = (0..4)
            .map(|_| {
                let db = db.clone();
                tokio::spawn(async move { db.open().await.ping().await })
            })
            .collect();
        for o in opens {
            o.await.unwrap().unwrap();
        }
    }

    /// A job keeps its tenant; a listing for a tenant holds its jobs alone (and counts them
    /// alone); one idempotency key used by two tenants is two keys, two jobs.
    pub async fn tenants_list_their_own_jobs_and_keys(db: TestDb) {
        let s = db.open().await;
        let of = |id: &str, tenant: Option<&str>, key: &str| NewJob {
            tenant: tenant.map(String::from),
            ..keyed(id, "{}", key)
        };
        for (id, tenant) in [
            ("a1", Some("acme")),
            ("b1", Some("bolt")),
            ("a2", Some("acme")),
        ] {
            let created = s.insert(of(id, tenant, &format!("k-{id}"))).await.unwrap();
            assert!(matches!(created, Insert::Created(_)), "{created:?}");
        }
        s.insert(job("open", JobKind::Assessment, "{}"))
            .await
            .unwrap();
        assert_eq!(
            s.get("a1").await.unwrap().unwrap().tenant.as_deref(),
            Some("acme")
        );
        assert_eq!(s.get("open").await.unwrap().unwrap().tenant, None);
        let listed = async |tenant: Option<&str>| {
            let filter = JobFilter {
                tenant: tenant.map(String::from),
                ..Default::default()
            };
            let (jobs, total) = s.list(&filter, 10, 0).await.unwrap();
            assert_eq!(jobs.len(), total);
            jobs.into_iter().map(|j| j.id).collect::<Vec<_>>()
        };
        assert_eq!(listed(Some("acme")).await, ["a2", "a1"]);
        assert_eq!(listed(Some("bolt")).await, ["b1"]);
        assert!(listed(Some("nobody")).await.is_empty());
        assert_eq!(listed(None).await.len(), 4);
        // The same key: the tenant's own retry finds its job, another tenant's is new.
        let again = s
            .insert(of("a1-retry", Some("acme"), "k-a1"))
            .await
            .unwrap();
        assert!(
            matches!(again, Insert::Existing(ref j) if j.id == "a1"),
            "{again:?}"
        );
        let other = s.insert(of("b2", Some("bolt"), "k-a1")).await.unwrap();
        assert!(
            matches!(other, Insert::Created(ref j) if j.id == "b2"),
            "{other:?}"
        );
        let open = s.insert(of("o2", None, "k-a1")).await.unwrap();
        assert!(
            matches!(open, Insert::Created(ref j) if j.id == "o2"),
            "{open:?}"
        );
    }
}

/// One `#[tokio::test]` per behaviour and backend.
macro_rules! on_every_backend {
    ($($name:ident),+ $(,)?) => {
        mod sqlite {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $name() {
                    super::behaviour::$name(super::TestDb::sqlite()).await
                }
            )+
        }

        mod postgres {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $name() {
                    if let Some(db) = super::TestDb::postgres(stringify!($name)).await {
                        super::behaviour::$name(db).await
                    }
                }
            )+
        }
    };
}

on_every_backend!(
    lifecycle_idempotency_and_requeue,
    a_job_in_a_newer_payload_format_is_left_to_the_builds_that_read_it,
    a_vanished_workers_job_is_taken_over,
    a_job_that_keeps_killing_its_worker_fails,
    a_live_worker_that_lost_its_lease_loses_no_attempt,
    two_writers_lose_no_submission_and_keep_the_capacity,
    chunks_are_leased_once_taken_over_after_expiry_and_kept,
    a_dismissed_running_job_stays_dismissed,
    each_kind_waits_in_a_queue_of_its_own,
    a_finished_job_keeps_who_did_its_chunks,
    claims_take_only_the_kinds_asked_for,
    concurrent_first_opens_all_succeed,
    webhooks_wait_for_the_job_and_are_delivered_once,
    a_webhook_given_up_on_stays_failed,
    tenants_list_their_own_jobs_and_keys,
);

#[test]
fn a_logged_database_url_hides_its_password() {
    let url = "postgres://flightrisk:s3cret@db.internal:5432/jobs?application_name=x";
    let location = StoreLocation::parse(url);
    assert_eq!(location, StoreLocation::Postgres(url.into()));
    let shown = format!("{location} {location:?}");
    assert!(!shown.contains("s3cret"), "{shown}");
    assert!(
        shown.contains("postgres://flightrisk:***@db.internal:5432/jobs"),
        "{shown}"
    );
    assert_eq!(
        StoreLocation::parse("jobs.sqlite"),
        StoreLocation::Sqlite("jobs.sqlite".into())
    );
}

/// The schema the hand-kept ladder of earlier builds wrote (user_version 3), with a job in it:
/// the refinery migrations take the file over and the job is still there.
#[test]
fn a_file_from_the_old_migration_ladder_opens_with_its_jobs() {
    let db = TestDb::sqlite();
    let TestDb::Sqlite(path) = &db else {
        unreachable!()
    };
    {
        let conn = rusqlite::Connection::open(path).unwrap();
        conn.execute_batch(include_str!("migrations/sqlite/V1__jobs_and_chunks.sql"))
            .unwrap();
        conn.execute_batch(
            "INSERT INTO jobs (id, kind, status, request, request_sha256, created_at_ms)
             VALUES ('old', 'sweep', 'accepted', '{}', 'x', 1);
             PRAGMA user_version = 3;",
        )
        .unwrap();
    }
    let mut s = SqliteStore::open(path).unwrap();
    let old = s.claim_next("w1", LEASE, KindFilter::Any).unwrap().unwrap();
    assert_eq!((old.id.as_str(), old.kind), ("old", JobKind::Sweep));
    drop(s);
    // Opening again applies nothing twice.
    SqliteStore::open(path).unwrap();
    // A file an early build left part-way up its ladder is refused with a reason.
    rusqlite::Connection::open(path)
        .unwrap()
        .pragma_update(None, "user_version", 2)
        .unwrap();
    let refused = SqliteStore::open(path).err().unwrap();
    assert!(
        matches!(
            refused,
            StoreError::Failed(StoreFault::EarlySchema { version: 2, .. })
        ),
        "{refused:?}"
    );
    assert!(
        refused.to_string().contains("schema version 2"),
        "{refused}"
    );
}

/// A newer build's sweep, running on its replica: this build helps with no chunk of it (it
/// could not read the request the chunks are flown from).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn chunks_of_a_newer_builds_job_are_left_to_it() {
    let db = TestDb::sqlite();
    let TestDb::Sqlite(path) = &db else {
        unreachable!()
    };
    let s = db.open().await;
    let newer = NewJob {
        chunks: vec![0..10, 10..20],
        payload_version: PAYLOAD_VERSION + 1,
        ..job("newer", JobKind::Sweep, "{}")
    };
    s.insert(newer).await.unwrap();
    // What the newer replica's claim did.
    rusqlite::Connection::open(path)
        .unwrap()
        .execute_batch(
            "UPDATE jobs SET status = 'running', lease_owner = 'newer-build', lease_until_ms = 1e15",
        )
        .unwrap();
    assert!(s.claim_chunk(None, "w1", LEASE).await.unwrap().is_none());
    assert!(
        s.claim_chunk(Some("newer"), "w1", LEASE)
            .await
            .unwrap()
            .is_none()
    );
    rusqlite::Connection::open(path)
        .unwrap()
        .execute_batch(&format!(
            "UPDATE jobs SET payload_version = {PAYLOAD_VERSION}"
        ))
        .unwrap();
    let c = s.claim_chunk(None, "w1", LEASE).await.unwrap().unwrap();
    assert_eq!((c.job_id.as_str(), c.chunk), ("newer", 0));
}

/// A row whose status no build knows is an error naming it, not a panic or a guess.
#[test]
fn an_unknown_stored_status_is_an_error() {
    let db = TestDb::sqlite();
    let TestDb::Sqlite(path) = &db else {
        unreachable!()
    };
    drop(SqliteStore::open(path).unwrap());
    rusqlite::Connection::open(path)
        .unwrap()
        .execute_batch(
            "INSERT INTO jobs (id, kind, status, request, request_sha256, created_at_ms)
             VALUES ('odd', 'assessment', 'paused', '{}', 'x', 1)",
        )
        .unwrap();
    let s = SqliteStore::open(path).unwrap();
    let e = s.get("odd").err().unwrap().to_string();
    assert!(e.contains("'paused' is not a stored JobStatus"), "{e}");
}
