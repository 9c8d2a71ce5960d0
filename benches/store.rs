//! The job store's overhead, in two parts:
//! 1. Jobs per second through the store (submit, claim, finish; no work) on SQLite and on
//!    PostgreSQL with 1, 2 and 4 workers sharing one handle, as a replica's job workers do.
//!    Baselines measured in the same run: SQLite with one worker, and the machine's limit on
//!    durable commits (fsync of a 4 KiB write, per second, in the same temporary folder).
//!    PostgreSQL flushes its WAL at every commit; SQLite in WAL mode with `synchronous=NORMAL`
//!    only at checkpoints (a commit survives the process, not a power cut), so SQLite can
//!    exceed the fsync limit.
//! 2. A sweep's wall time with 1, 2 and 3 `flightrisk serve` replicas on one PostgreSQL
//!    (release binary; `campus`, 480 goals x 200 runs, 30 chunks), the one-replica time as
//!    the baseline. On a 2-core machine more replicas cannot be faster; the ratio is the cost
//!    of sharing the work.
//!
//! `.ci/with-postgres cargo bench --bench store` (PostgreSQL from
//! FLIGHTRISK_TEST_POSTGRES_URL; without it only the SQLite rows and the fsync baseline run).
//! FLIGHTRISK_BENCH_JOBS sets the jobs per row (default 2000).

use flightrisk::store::postgres::{execute_once, url_with_schema};
use flightrisk::store::{JobKind, JobStore, NewJob, PoolSettings, StoreLocation};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn temp(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "flightrisk-bench-store-{}-{tag}",
        std::process::id()
    ))
}

/// Durable commits per second this disk allows: 4 KiB written and fsynced, repeatedly.
fn fsyncs_per_s() -> f64 {
    use std::io::Write;
    let path = temp("fsync");
    let mut f = std::fs::File::create(&path).unwrap();
    let block = [7u8; 4096];
    let n = 500;
    let start = Instant::now();
    for _ in 0..n {
        f.write_all(&block).unwrap();
        f.sync_data().unwrap();
    }
    let rate = n as f64 / start.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(path);
    rate
}

/// `jobs` jobs, each submitted, claimed and finished, by `workers` tasks on one handle.
async fn jobs_per_s(store: &JobStore, workers: usize, jobs: usize, tag: &str) -> f64 {
    let start = Instant::now();
    let tasks: Vec<_> = (0..workers)
        .map(|w| {
            let store = store.clone();
            let tag = tag.to_string();
            tokio::spawn(async move {
                let owner = format!("bench-{w}");
                for i in 0..jobs / workers {
                    let job = NewJob {
                        id: format!("{tag}-{w}-{i}"),
                        kind: JobKind::Assessment,
                        request: "{}".into(),
                        idempotency_key: Some(format!("{tag}-{w}-{i}")),
                        tenant: None,
                        max_waiting: 1_000_000,
                        chunks: Vec::new(),
                        callback_url: None,
                        payload_version: flightrisk::store::PAYLOAD_VERSION,
                    };
                    store.insert(job).await.unwrap();
                    // Any accepted job, not necessarily this one: workers compete.
                    if let Some(claimed) = store.claim_next(&owner, 30_000).await.unwrap() {
                        let done = store.finish(&claimed.id, Some(&owner), Ok("{}".into()));
                        assert!(done.await.unwrap());
                    }
                }
            })
        })
        .collect();
    for t in tasks {
        t.await.unwrap();
    }
    // Jobs another worker's claim skipped are still waiting: finish them, timed too.
    while let Some(left) = store.claim_next("bench-drain", 30_000).await.unwrap() {
        store
            .finish(&left.id, Some("bench-drain"), Ok("{}".into()))
            .await
            .unwrap();
    }
    jobs as f64 / start.elapsed().as_secs_f64()
}

/// A fresh schema on the PostgreSQL server; its URL.
async fn fresh_schema(admin_url: &str, name: &str) -> String {
    let schema = format!("bench_{name}_{}", std::process::id());
    execute_once(
        admin_url,
        &format!("DROP SCHEMA IF EXISTS {schema} CASCADE; CREATE SCHEMA {schema}"),
    )
    .await
    .unwrap();
    url_with_schema(admin_url, &schema)
}

fn pool() -> PoolSettings {
    PoolSettings {
        max_size: 8,
        timeout: Duration::from_secs(10),
    }
}

async fn store_rows(pg: Option<&str>, jobs: usize) {
    let fsync = fsyncs_per_s();
    println!("durable commits this disk allows (4 KiB write + fsync): {fsync:.0}/s");
    println!(
        "| store | workers | jobs/s | vs SQLite, 1 worker | commits/s (3 per job) vs fsync limit |"
    );
    println!("|---|---|---|---|---|");
    let mut baseline = None;
    for backend in ["sqlite", "postgres"] {
        for workers in [1, 2, 4] {
            let tag = format!("{backend}{workers}");
            let store = match backend {
                "sqlite" => {
                    let path = temp(&format!("{tag}.sqlite"));
                    JobStore::open(&StoreLocation::Sqlite(path), pool())
                        .await
                        .unwrap()
                }
                _ => {
                    let Some(admin) = pg else { continue };
                    let url = fresh_schema(admin, &tag).await;
                    JobStore::open(&StoreLocation::Postgres(url), pool())
                        .await
                        .unwrap()
                }
            };
            let rate = jobs_per_s(&store, workers, jobs, &tag).await;
            let base = *baseline.get_or_insert(rate);
            println!(
                "| {backend} | {workers} | {rate:.0} | {:.2} | {:.2} |",
                rate / base,
                3.0 * rate / fsync
            );
            if backend == "sqlite" {
                for suffix in ["", "-wal", "-shm"] {
                    let _ = std::fs::remove_file(temp(&format!("{tag}.sqlite{suffix}")));
                }
            }
        }
    }
}

/// A `flightrisk serve` replica.
struct Replica {
    child: Child,
    base: String,
}

impl Drop for Replica {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

async fn start_replica(root: &Path, url: &str) -> Replica {
    let port = free_port();
    let child = Command::new(env!("CARGO_BIN_EXE_flightrisk"))
        .current_dir(root)
        .args(["serve", "--bind", &format!("127.0.0.1:{port}"), "--db", url])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let replica = Replica {
        child,
        base: format!("http://127.0.0.1:{port}"),
    };
    let client = reqwest::Client::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    while !client
        .get(format!("{}/readyz", replica.base))
        .send()
        .await
        .is_ok_and(|r| r.status().is_success())
    {
        assert!(Instant::now() < deadline, "replica not ready");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    replica
}

fn campus_sweep() -> serde_json::Value {
    serde_json::json!({
        "site": "campus", "takeoff": {"east_m": -60.0, "north_m": -80.0}, "radius_m": 100.0,
        "goals": 480, "mission": {"cruise_alt_m": 25.0, "band_m": 3.0},
        "wind": {"direction_from_deg": {"mean": 270.0, "std": 20.0}, "speed_mps": {"mean": 4.0, "std": 1.5}},
        "battery": {"usable_energy_kj": 120.0}, "runs_per_goal": 200, "risk_limit": 0.5, "seed": 1
    })
}

/// Wall time from submitting the sweep to one replica to its result.
async fn sweep_wall_s(root: &Path, admin: &str, replicas: usize) -> f64 {
    let url = fresh_schema(admin, &format!("sweep{replicas}")).await;
    let mut running = Vec::new();
    for _ in 0..replicas {
        running.push(start_replica(root, &url).await);
    }
    let client = reqwest::Client::new();
    let start = Instant::now();
    let job: serde_json::Value = client
        .post(format!("{}/v1/sweeps", running[0].base))
        .json(&campus_sweep())
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap();
    loop {
        let status: serde_json::Value = client
            .get(format!("{}/v1/jobs/{id}", running[0].base))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        match status["status"].as_str() {
            Some("successful") => break,
            Some("accepted" | "running") => tokio::time::sleep(Duration::from_millis(50)).await,
            other => panic!("sweep ended {other:?}: {status}"),
        }
    }
    start.elapsed().as_secs_f64()
}

#[tokio::main(flavor = "multi_thread")]
async fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let jobs: usize = std::env::var("FLIGHTRISK_BENCH_JOBS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let pg = std::env::var("FLIGHTRISK_TEST_POSTGRES_URL").ok();
    if pg.is_none() {
        println!(
            "FLIGHTRISK_TEST_POSTGRES_URL not set: SQLite rows only (run under .ci/with-postgres)"
        );
    }
    store_rows(pg.as_deref(), jobs).await;
    let Some(admin) = pg else { return };
    println!();
    println!("| replicas on PostgreSQL | sweep wall time (480 goals x 200 runs) | vs 1 replica |");
    println!("|---|---|---|");
    let mut base = None;
    for replicas in [1, 2, 3] {
        let wall = sweep_wall_s(root, &admin, replicas).await;
        let b = *base.get_or_insert(wall);
        println!("| {replicas} | {wall:.1} s | {:.2} |", wall / b);
    }
}
