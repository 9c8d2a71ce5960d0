//! The service as an attacker or an unlucky operator meets it, with real `flightrisk serve`
//! processes (the binary the README starts): memory under long flights, SIGKILL during a job and
//! a sweep, two processes on one job store. The in-process API tests cover the rest (poison
//! inputs, slow clients, budgets).

use crate::common;

use common::{LIVENESS_S, wait_for_solvers};
use flightrisk::store::postgres::{execute_once, url_with_schema};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A `flightrisk serve` process on an ephemeral loopback port.
struct Server {
    port: u16,
    child: Child,
    base: String,
    client: reqwest::Client,
}

fn temp_path(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "flightrisk-adversarial-{}-{tag}",
        std::process::id()
    ))
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

impl Server {
    /// Starts a process on the SQLite file `db` and waits until it is ready.
    async fn start(data: &Path, db: &Path, extra: &[&str]) -> Server {
        Self::start_on(data, db.as_os_str(), extra).await
    }

    /// Starts a process on `db` (a path or a URL) and waits until it is ready; its log is
    /// [`Server::log_path`].
    async fn start_on(data: &Path, db: &std::ffi::OsStr, extra: &[&str]) -> Server {
        Self::start_with(data, db, extra, |_| {}).await
    }

    /// [`Server::start_on`], with `prepare` adding to the command first (its environment,
    /// options before `serve`).
    async fn start_with(
        data: &Path,
        db: &std::ffi::OsStr,
        extra: &[&str],
        prepare: impl FnOnce(&mut Command),
    ) -> Server {
        let port = free_port();
        let log = std::fs::File::create(Self::log_path(port)).unwrap();
        let mut command = Command::new(env!("CARGO_BIN_EXE_flightrisk"));
        prepare(&mut command);
        let child = command
            .arg("--data-dir")
            .arg(data)
            .args([
                "serve",
                "--bind",
                &format!("127.0.0.1:{port}"),
                "--threads",
                "2",
            ])
            .arg("--db")
            .arg(db)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        let server = Server {
            port,
            child,
            base: format!("http://127.0.0.1:{port}"),
            client: reqwest::Client::new(),
        };
        let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
        loop {
            let ready = server
                .client
                .get(format!("{}/readyz", server.base))
                .send()
                .await;
            if ready.is_ok_and(|r| r.status().is_success()) {
                return server;
            }
            assert!(Instant::now() < deadline, "the server did not become ready");
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }

    async fn post(&self, path: &str, body: &Value) -> reqwest::Response {
        self.client
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .await
            .unwrap()
    }

    async fn get(&self, path: &str) -> Value {
        let resp = self
            .client
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .unwrap();
        assert!(resp.status().is_success(), "{path}: {}", resp.status());
        resp.json().await.unwrap()
    }

    /// Dismisses a job; the answer's status.
    async fn delete_job(&self, id: &str) -> u16 {
        self.client
            .delete(format!("{}/v1/jobs/{id}", self.base))
            .send()
            .await
            .unwrap()
            .status()
            .as_u16()
    }

    /// Polls a job until `done` holds for its status (or `within_s` passes).
    async fn wait_for(&self, id: &str, done: impl Fn(&Value) -> bool, within_s: u64) -> Value {
        let deadline = Instant::now() + Duration::from_secs(within_s);
        loop {
            let job = self.get(&format!("/v1/jobs/{id}")).await;
            if done(&job) || Instant::now() > deadline {
                return job;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// The process's peak resident memory, bytes (Linux `VmHWM`).
    fn peak_rss_bytes(&self) -> u64 {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).unwrap();
        let kb: u64 = status
            .lines()
            .find_map(|l| l.strip_prefix("VmHWM:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap();
        kb * 1024
    }

    fn log_path(port: u16) -> PathBuf {
        temp_path(&format!("serve-{port}.log"))
    }

    /// What the process logged so far.
    fn log(&self) -> String {
        std::fs::read_to_string(Self::log_path(self.port)).unwrap_or_default()
    }

    /// Whether `owner` (a lease holder's name: host, pid, tag) is this process.
    fn is(&self, owner: &str) -> bool {
        owner.contains(&format!("-{}-", self.child.id()))
    }

    fn sigkill(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A route of `hover_s` hovers at four points around a 200 m square, uniform wind.
fn hover_route(hover_s: f64, runs: u64, seed: u64) -> Value {
    let corner =
        |e: f64, n: f64, h: f64| json!({"east_m": e, "north_m": n, "alt_m": 30.0, "hover_s": h});
    json!({"routes": [{
        "waypoints": [
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0},
            corner(0.0, 0.0, hover_s), corner(200.0, 0.0, hover_s),
            corner(200.0, 200.0, hover_s), corner(0.0, 200.0, hover_s),
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0}
        ],
        "wind": {"direction_from_deg": {"mean": 270.0, "std": 10.0}, "speed_mps": {"mean": 4.0, "std": 1.0}},
        "runs": runs, "seed": seed
    }]})
}

/// One run's flight is capped (max_run_hours, 4 by default): a 100 h route is refused before
/// any work (it once took 1.8 GB, when runs kept their samples until inference), and a job of
/// 3.4 h runs stays under 400 MB (each run's energy is taken as it flies).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn long_flights_keep_memory_bounded() {
    let data = common::data_path();
    let db = temp_path("memory.sqlite");
    let server = Server::start(&data, &db, &[]).await;
    // 100 hovers of an hour: 100 h, refused before any work, naming the route.
    let refused = server
        .post("/v1/assessment-jobs", &{
            let mut r = hover_route(3600.0, 1, 0);
            let w = r["routes"][0]["waypoints"].as_array().unwrap().clone();
            let mut longer = w.clone();
            for _ in 0..24 {
                longer.splice(1..1, w[1..5].iter().cloned());
            }
            r["routes"][0]["waypoints"] = json!(longer);
            r
        })
        .await;
    let problem: Value = refused.json().await.unwrap();
    assert_eq!(problem["status"], 422, "{problem}");
    assert_eq!(
        problem["errors"][0]["field"], "routes[0].waypoints",
        "{problem}"
    );
    assert!(
        problem["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("at most 4.0 h"),
        "{problem}"
    );
    let job: Value = server
        .post("/v1/assessment-jobs", &hover_route(3000.0, 12, 1))
        .await
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap();
    let done = server
        .wait_for(
            id,
            |j| j["status"] != "accepted" && j["status"] != "running",
            600,
        )
        .await;
    assert_eq!(done["status"], "successful", "{done}");
    let result = server.get(&format!("/v1/jobs/{id}/result")).await;
    let t = result["routes"][0]["flight_time_s"]["mean"]
        .as_f64()
        .unwrap();
    assert!(t > 12_000.0, "the runs were not long: {t} s");
    let peak = server.peak_rss_bytes();
    eprintln!(
        "peak RSS {} MB for 12 runs of {:.1} h",
        peak >> 20,
        t / 3600.0
    );
    assert!(peak < 400 << 20, "peak RSS {} MB", peak >> 20);
    drop(server);
    let _ = std::fs::remove_file(db);
}

/// Results without their wall-clock measurements.
fn without_timing(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("timing");
    for key in ["routes", "goals"] {
        for item in v[key].as_array_mut().into_iter().flatten() {
            item.as_object_mut().unwrap().remove("timing");
        }
    }
    v
}

/// Runs the CLI on `body` written to a file (`args` around it) and returns its standard output.
fn cli(data: &Path, command: &str, body: &Value, tag: &str, args: &[&std::ffi::OsStr]) -> Vec<u8> {
    let file = temp_path(tag);
    std::fs::write(&file, body.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_flightrisk"))
        .arg("--data-dir")
        .arg(data)
        .arg(command)
        .arg(&file)
        .args(args)
        .args(["--threads", "2"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_file(file);
    out.stdout
}

/// What the CLI prints for the same assessment body: the reference a job's result must equal.
fn cli_assess(data: &Path, body: &Value, tag: &str) -> Value {
    serde_json::from_slice(&cli(data, "assess", body, tag, &[])).unwrap()
}

/// The CLI's sweep of the same body.
fn cli_sweep(data: &Path, body: &Value, tag: &str) -> Value {
    let dir = temp_path(&format!("{tag}-out"));
    cli(
        data,
        "sweep",
        body,
        tag,
        &["--out".as_ref(), dir.as_os_str()],
    );
    let text = std::fs::read_to_string(dir.join("sweep.json")).unwrap();
    let _ = std::fs::remove_dir_all(dir);
    serde_json::from_str(&text).unwrap()
}

fn campus_sweep(goals: u64, runs: u64) -> Value {
    json!({
        "site": "campus", "takeoff": {"east_m": -60.0, "north_m": -80.0}, "radius_m": 100.0,
        "goals": goals, "mission": {"cruise_alt_m": 25.0, "band_m": 3.0},
        "wind": {"direction_from_deg": {"mean": 270.0, "std": 20.0}, "speed_mps": {"mean": 4.0, "std": 1.5}},
        "battery": {"usable_energy_kj": 120.0}, "runs_per_goal": runs, "risk_limit": 0.5, "seed": 1
    })
}

/// SIGKILL while an assessment job runs, restart, SIGKILL while the sweep queued behind it
/// runs, restart (each process taking over the last one's work when its lease runs out): both
/// finish, and their results equal the CLI's for the same bodies (seeded
/// runs, chunks done once and kept).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_during_a_job_and_a_sweep_loses_nothing() {
    let data = common::data_path();
    let db = temp_path("sigkill.sqlite");
    let job_body = hover_route(120.0, 600, 5);
    let sweep_body = campus_sweep(60, 100);
    // A killed process's jobs and chunks are taken over when their 2 s leases run out.
    const LEASE: &[&str] = &["--lease-s", "2"];
    let server = Server::start(&data, &db, LEASE).await;
    let job: Value = server
        .post("/v1/assessment-jobs", &job_body)
        .await
        .json()
        .await
        .unwrap();
    let sweep: Value = server
        .post("/v1/sweeps", &sweep_body)
        .await
        .json()
        .await
        .unwrap();
    let (job_id, sweep_id) = (job["id"].as_str().unwrap(), sweep["id"].as_str().unwrap());
    let running = |j: &Value| j["status"] == "running" && j["progress"].as_f64() > Some(0.0);
    let seen = server.wait_for(job_id, running, 120).await;
    assert!(running(&seen), "{seen}");
    server.sigkill();
    // The new process takes the sweep at once and the job when its lease has run out (or the
    // other way round, if the lease ran out before it started).
    let server = Server::start(&data, &db, LEASE).await;
    let seen = server.wait_for(sweep_id, running, 300).await;
    assert!(running(&seen), "{seen}");
    server.sigkill();
    let server = Server::start(&data, &db, LEASE).await;
    let done = server
        .wait_for(sweep_id, |j| j["status"] == "successful", 600)
        .await;
    assert_eq!(done["status"], "successful", "{done}");
    let job_done = server
        .wait_for(job_id, |j| j["status"] == "successful", 300)
        .await;
    assert_eq!(job_done["status"], "successful", "{job_done}");
    // Run by the first process and by whichever took it over; one worker each, so the second
    // process ran it to its end before or after its sweep.
    assert_eq!(job_done["attempts"], 2, "{job_done}");
    let job_result = server.get(&format!("/v1/jobs/{job_id}/result")).await;
    let sweep_result = server.get(&format!("/v1/jobs/{sweep_id}/result")).await;
    drop(server);
    assert_eq!(
        without_timing(job_result),
        without_timing(cli_assess(&data, &job_body, "sigkill-job.json"))
    );
    assert_eq!(
        without_timing(sweep_result),
        without_timing(cli_sweep(&data, &sweep_body, "sigkill-sweep.json"))
    );
    let _ = std::fs::remove_file(db);
}

/// A webhook due when its server is SIGKILLed is delivered by the next one: the job ends, the
/// first POST finds no receiver (recorded, retry due in 5 s), the server is killed before any
/// POST is answered, the receiver comes up, and the restarted server on the same store POSTs
/// it, signed, once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_webhook_due_when_the_server_is_killed_is_delivered_after_restart() {
    use common::webhook_receiver::{Receiver, SECRET, signed_by};
    let data = common::data_path();
    let db = temp_path("webhook.sqlite");
    let secret = temp_path("webhook-secret");
    std::fs::write(&secret, format!("{SECRET}\n")).unwrap();
    // Nothing listens here until after the kill.
    let port = free_port();
    let allow = format!("http://127.0.0.1:{port}/hooks");
    let flags = [
        "--webhook-allow",
        allow.as_str(),
        "--webhook-secret-file",
        secret.to_str().unwrap(),
    ];
    let server = Server::start(&data, &db, &flags).await;
    let mut body = hover_route(1.0, 16, 3);
    body["callback_url"] = json!(format!("{allow}/order-7"));
    let job: Value = server
        .post("/v1/assessment-jobs", &body)
        .await
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    let tried = |j: &Value| j["callback"]["attempts"].as_i64() >= Some(1);
    let seen = server.wait_for(&id, tried, LIVENESS_S).await;
    assert!(tried(&seen), "{seen}");
    assert_eq!(seen["status"], "successful");
    assert_eq!(seen["callback"]["status"], "pending", "{seen}");
    let error = seen["callback"]["last_error"].as_str().unwrap();
    assert!(error.contains("cannot connect"), "{error}");
    assert!(seen["callback"]["next_attempt_at"].is_string(), "{seen}");
    server.sigkill();

    let receiver = Receiver::start_on(port, &[204]).await;
    let server = Server::start(&data, &db, &flags).await;
    let delivered = |j: &Value| j["callback"]["status"] == "delivered";
    let done = server.wait_for(&id, delivered, LIVENESS_S).await;
    assert!(delivered(&done), "{done}");
    assert_eq!(done["callback"]["attempts"], 2, "{done}");
    let posts = receiver.received();
    assert_eq!(posts.len(), 1, "{posts:?}");
    assert_eq!(posts[0].target, "/hooks/order-7");
    assert_eq!(posts[0].header("flightrisk-delivery"), id);
    assert!(signed_by(
        SECRET,
        &posts[0].body,
        posts[0].header("flightrisk-signature-256")
    ));
    assert_eq!(posts[0].json()["job"]["status"], "successful");
    assert!(
        server.log().contains("webhook delivered"),
        "{}",
        server.log()
    );
    drop(server);
    let _ = std::fs::remove_file(db);
    let _ = std::fs::remove_file(secret);
}

/// SIGKILL of a server mid site-build takes its solver with it (the solver once ran on as an
/// orphan, beside the next attempt's, in the same case folder). The next server deletes the
/// dead attempt's folder and runs its own attempt in a folder of its own.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_server_leaves_no_solver_running() {
    if !common::openfoam() {
        return;
    }
    let data = common::data_path();
    let db = temp_path("solver.sqlite");
    // The server's temporary folder (its case folders) and sites folder are the test's own.
    let tmp = temp_path("solver-tmp");
    let sites = temp_path("solver-sites");
    for d in [&tmp, &sites] {
        let _ = std::fs::remove_dir_all(d);
        std::fs::create_dir_all(d).unwrap();
    }
    let start = || {
        Server::start_with(&data, db.as_os_str(), &["--lease-s", "2"], |c| {
            c.env("TMPDIR", &tmp).arg("--windfields-dir").arg(&sites);
        })
    };
    let server = start().await;
    let osm = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/sites/helsinki-erottaja.osm"
    ))
    .unwrap();
    let build = json!({"name": "killed", "buildings": {"format": "osm", "content": osm}});
    let job: Value = server.post("/v1/sites", &build).await.json().await.unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    let cases = tmp.join("flightrisk-site-builds").join(&id);
    wait_for_solvers(
        &cases.join("attempt-1"),
        true,
        "no solver for the first attempt",
    )
    .await;
    server.sigkill();
    wait_for_solvers(&cases, false, "a solver outlived its server").await;
    // The next server takes the job over once its lease has run out, in a new folder.
    let server = start().await;
    assert!(
        !cases.join("attempt-1").exists(),
        "the dead attempt's case folder is still there"
    );
    wait_for_solvers(
        &cases.join("attempt-2"),
        true,
        "no solver for the second attempt",
    )
    .await;
    let status = server.get(&format!("/v1/jobs/{id}")).await;
    assert_eq!(status["attempts"], 2, "{status}");
    assert_eq!(server.delete_job(&id).await, 200);
    wait_for_solvers(&cases, false, "the dismissed build's solver").await;
    drop(server);
    let _ = std::fs::remove_dir_all(&tmp);
    let _ = std::fs::remove_dir_all(&sites);
    let _ = std::fs::remove_file(db);
}

/// Two processes on one SQLite file, 240 submissions at once across both: each is accepted
/// (202) or refused with a status to retry (429 or 503, with Retry-After), never a 500 (5 of
/// 480 once got `database is locked`); every accepted job is seen by both and finishes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_processes_share_one_store() {
    let data = common::data_path();
    let db = temp_path("shared.sqlite");
    let extra = ["--max-queued-jobs", "1000"];
    let a = Server::start(&data, &db, &extra).await;
    let b = Server::start(&data, &db, &extra).await;
    let body = hover_route(0.0, 4, 0);
    let mut submissions = Vec::new();
    for i in 0..240 {
        let server = if i % 2 == 0 { &a } else { &b };
        let mut body = body.clone();
        body["routes"][0]["seed"] = json!(i);
        let request = server
            .client
            .post(format!("{}/v1/assessment-jobs", server.base))
            .json(&body);
        submissions.push(tokio::spawn(async move { request.send().await.unwrap() }));
    }
    let mut answers = Vec::new();
    for s in submissions {
        answers.push(s.await.unwrap());
    }
    let mut accepted = Vec::new();
    for resp in answers {
        let status = resp.status().as_u16();
        let retry = resp.headers().contains_key("retry-after");
        let v: Value = resp.json().await.unwrap();
        match status {
            202 => accepted.push(v["id"].as_str().unwrap().to_string()),
            429 | 503 => assert!(retry, "{status} without Retry-After: {v}"),
            _ => panic!("{status}: {v}"),
        }
    }
    eprintln!("{} of 240 submissions accepted", accepted.len());
    assert!(
        accepted.len() >= 200,
        "only {} of 240 accepted",
        accepted.len()
    );
    for id in &accepted {
        let on_a = a.wait_for(id, |j| j["status"] == "successful", 300).await;
        assert_eq!(on_a["status"], "successful", "{on_a}");
        let on_b = b.get(&format!("/v1/jobs/{id}")).await;
        assert_eq!(on_b["status"], "successful", "{on_b}");
    }
    drop((a, b));
    let _ = std::fs::remove_file(db);
}

/// A schema of its own on the test PostgreSQL server (`.ci/with-postgres` sets
/// FLIGHTRISK_TEST_POSTGRES_URL); `None`, saying so, without one, except under CI.
struct PgSchema {
    admin_url: String,
    name: String,
}

impl PgSchema {
    async fn new(test: &str) -> Option<Self> {
        let Ok(admin_url) = std::env::var("FLIGHTRISK_TEST_POSTGRES_URL") else {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "FLIGHTRISK_TEST_POSTGRES_URL is not set: CI runs the tests under .ci/with-postgres"
            );
            eprintln!("{test}: skipped (FLIGHTRISK_TEST_POSTGRES_URL not set)");
            return None;
        };
        let name = format!("{test}_{}", std::process::id());
        execute_once(&admin_url, &format!("CREATE SCHEMA {name}"))
            .await
            .unwrap();
        Some(Self { admin_url, name })
    }

    /// The URL of this schema (through `port` instead of the server's own, if given).
    fn url_via(&self, port: Option<u16>) -> String {
        let mut url = self.admin_url.clone();
        if let Some(port) = port {
            let at = url.rfind(':').unwrap();
            let slash = at + url[at..].find('/').unwrap();
            url.replace_range(at + 1..slash, &port.to_string());
        }
        url_with_schema(&url, &self.name)
    }

    fn url(&self) -> String {
        self.url_via(None)
    }

    async fn store(&self) -> flightrisk::store::JobStore {
        let pool = flightrisk::store::PoolSettings {
            max_size: 2,
            timeout: Duration::from_secs(10),
        };
        let location = flightrisk::store::StoreLocation::Postgres(self.url());
        flightrisk::store::JobStore::open(&location, pool)
            .await
            .unwrap()
    }

    /// `n` replicas on this schema, with 2 s leases.
    async fn replicas(&self, data: &Path, n: usize) -> Vec<Server> {
        let url = self.url();
        let mut replicas = Vec::new();
        for _ in 0..n {
            replicas.push(Server::start_on(data, url.as_ref(), &["--lease-s", "2"]).await);
        }
        replicas
    }

    /// The server's host and port.
    fn server_addr(&self) -> String {
        let after = self.admin_url.rsplit_once('@').unwrap().1;
        after[..after.find('/').unwrap()].to_string()
    }
}

impl Drop for PgSchema {
    fn drop(&mut self) {
        let (url, sql) = (
            self.admin_url.clone(),
            format!("DROP SCHEMA {} CASCADE", self.name),
        );
        let _ = std::thread::spawn(move || {
            tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap()
                .block_on(execute_once(&url, &sql))
        })
        .join();
    }
}

/// Three replicas on one PostgreSQL: a sweep submitted to one is worked on by all three (each
/// chunk records who stored it), the replica holding the job is SIGKILLed once all three have
/// stored chunks, and another takes the job over when its lease runs out. The result equals
/// the CLI's; every chunk was stored once (no "done already" anywhere in the logs).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_replicas_share_a_sweep_and_survive_losing_its_owner() {
    let Some(schema) = PgSchema::new("replica_sweep").await else {
        return;
    };
    let data = common::data_path();
    let mut replicas = schema.replicas(&data, 3).await;
    let store = schema.store().await;
    let body = campus_sweep(160, 60);
    let job: Value = replicas[0]
        .post("/v1/sweeps", &body)
        .await
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    // Wait until each replica has stored a chunk, then kill the job's holder.
    let deadline = Instant::now() + Duration::from_secs(300);
    let owner = loop {
        let done_by = store.chunk_done_by(&id).await.unwrap();
        let workers: std::collections::BTreeSet<_> = done_by.iter().map(|(_, w)| w).collect();
        let holder = store.get(&id).await.unwrap().unwrap().lease_owner;
        if let Some(holder) = holder.filter(|_| workers.len() == 3) {
            break holder;
        }
        assert!(
            Instant::now() < deadline,
            "not all replicas took chunks: {done_by:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let progress = store.chunk_progress(&id).await.unwrap();
    assert!(
        !progress.all_done(),
        "the sweep ended before the kill: {progress:?}"
    );
    let killed = replicas.iter().position(|r| r.is(&owner)).unwrap();
    let killed_log_port = replicas[killed].port;
    replicas.remove(killed).sigkill();
    // Both survivors show the same status, progress and, in the end, the result.
    let done = replicas[0]
        .wait_for(&id, |j| j["status"] == "successful", 300)
        .await;
    assert_eq!(done["status"], "successful", "{done}");
    assert_eq!(done["attempts"], 2, "taken over once: {done}");
    let on_other = replicas[1].get(&format!("/v1/jobs/{id}")).await;
    assert_eq!(on_other["status"], "successful");
    let result = replicas[1].get(&format!("/v1/jobs/{id}/result")).await;
    let done_by = store.chunk_done_by(&id).await.unwrap();
    assert_eq!(done_by.len(), 10, "{done_by:?}");
    let killed_log = std::fs::read_to_string(Server::log_path(killed_log_port)).unwrap();
    let stored_by = |log: &str| log.matches("chunk stored").count();
    let done_by_worker = |is: &dyn Fn(&str) -> bool| done_by.iter().filter(|(_, w)| is(w)).count();
    for r in &replicas {
        let log = r.log();
        assert!(!log.contains("chunk was done already"));
        assert_eq!(
            stored_by(&log),
            done_by_worker(&|w| r.is(w)),
            "each chunk stored once"
        );
    }
    // The killed replica's log may lack its last line: a SIGKILL between a chunk's commit and
    // the log line after it.
    assert!(!killed_log.contains("chunk was done already"));
    let (logged, stored) = (stored_by(&killed_log), done_by_worker(&|w| w == owner));
    assert!(
        logged <= stored && stored <= logged + 1,
        "the killed replica logged {logged} chunks and stored {stored}"
    );
    drop(replicas);
    assert_eq!(
        without_timing(result),
        without_timing(cli_sweep(&data, &body, "replica-sweep.json"))
    );
}

/// Assessment jobs spread over three replicas on one PostgreSQL: progress and cancellation
/// reach across replicas (a DELETE on one stops the job where it runs), one replica is
/// SIGKILLed while it runs a job, and every accepted job finishes with the result the CLI
/// gives for its body.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn assessment_jobs_spread_over_replicas_survive_a_kill() {
    let Some(schema) = PgSchema::new("replica_jobs").await else {
        return;
    };
    let data = common::data_path();
    let mut replicas = schema.replicas(&data, 3).await;
    let store = schema.store().await;
    // A long job, cancelled through a replica that is not running it.
    let long: Value = replicas[0]
        .post("/v1/assessment-jobs", &hover_route(600.0, 400, 99))
        .await
        .json()
        .await
        .unwrap();
    let long_id = long["id"].as_str().unwrap().to_string();
    let running = |j: &Value| j["status"] == "running" && j["progress"].as_f64() > Some(0.0);
    let holder = loop {
        let seen = replicas[0].wait_for(&long_id, running, 120).await;
        assert!(running(&seen), "{seen}");
        if let Some(owner) = store.get(&long_id).await.unwrap().unwrap().lease_owner {
            break replicas.iter().position(|r| r.is(&owner)).unwrap();
        }
    };
    let other = (holder + 1) % 3;
    // The holder writes its progress to the store twice a second; the others read it there.
    let seen_elsewhere = replicas[other]
        .wait_for(&long_id, running, LIVENESS_S)
        .await;
    assert!(
        running(&seen_elsewhere),
        "progress on another replica: {seen_elsewhere}"
    );
    assert_eq!(replicas[other].delete_job(&long_id).await, 200);
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    while !replicas[holder].log().contains("job dismissed") {
        assert!(
            Instant::now() < deadline,
            "the holder did not stop the dismissed job"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // Nine jobs, three to each replica, each long enough (400 runs) to be caught running: with
    // the AVX-512 kernel's intrinsics the test build's inference got several times faster, and
    // jobs of 80 runs ended before their first progress write, so the kill found none held.
    let bodies: Vec<Value> = (0..9).map(|i| hover_route(60.0, 400, i)).collect();
    let mut ids = Vec::new();
    for (i, body) in bodies.iter().enumerate() {
        let job: Value = replicas[i % 3]
            .post("/v1/assessment-jobs", body)
            .await
            .json()
            .await
            .unwrap();
        ids.push(job["id"].as_str().unwrap().to_string());
    }
    // Kill a replica while it holds one of them.
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    let victim = 'found: loop {
        for id in &ids {
            let job = store.get(id).await.unwrap().unwrap();
            if let Some(owner) = job.lease_owner.filter(|_| job.progress > 0.0) {
                break 'found replicas.iter().position(|r| r.is(&owner)).unwrap();
            }
        }
        assert!(Instant::now() < deadline, "no job started");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    replicas.remove(victim).sigkill();
    let mut results = Vec::new();
    for id in &ids {
        let done = replicas[0]
            .wait_for(id, |j| j["status"] == "successful", 300)
            .await;
        assert_eq!(done["status"], "successful", "{done}");
        results.push(replicas[1].get(&format!("/v1/jobs/{id}/result")).await);
    }
    let retried = store
        .list(&Default::default(), 100, 0)
        .await
        .unwrap()
        .0
        .iter()
        .filter(|j| j.attempts > 1)
        .count();
    assert!(retried >= 1, "the killed replica's job was taken over");
    drop(replicas);
    for (i, (body, result)) in bodies.iter().zip(results).enumerate() {
        assert_eq!(
            without_timing(result),
            without_timing(cli_assess(&data, body, &format!("replica-job-{i}.json"))),
            "job {i}"
        );
    }
}

/// A TCP relay to PostgreSQL that the test can cut (every connection dropped, new ones
/// refused) and restore, as a network partition or a database restart would.
struct Relay {
    port: u16,
    up: std::sync::Arc<std::sync::atomic::AtomicBool>,
    conns: std::sync::Arc<std::sync::Mutex<Vec<tokio::task::JoinHandle<()>>>>,
}

impl Relay {
    async fn start(target: String) -> Self {
        use std::sync::atomic::Ordering;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = listener.local_addr().unwrap().port();
        let relay = Self {
            port,
            up: Default::default(),
            conns: Default::default(),
        };
        relay.up.store(true, Ordering::SeqCst);
        let (up, conns) = (relay.up.clone(), relay.conns.clone());
        tokio::spawn(async move {
            loop {
                let Ok((mut client, _)) = listener.accept().await else {
                    return;
                };
                if !up.load(Ordering::SeqCst) {
                    continue; // dropped: the connection is refused
                }
                let target = target.clone();
                let task = tokio::spawn(async move {
                    if let Ok(mut server) = tokio::net::TcpStream::connect(&target).await {
                        let _ = tokio::io::copy_bidirectional(&mut client, &mut server).await;
                    }
                });
                conns.lock().unwrap().push(task);
            }
        });
        relay
    }

    fn cut(&self) {
        self.up.store(false, std::sync::atomic::Ordering::SeqCst);
        for task in self.conns.lock().unwrap().drain(..) {
            task.abort();
        }
    }

    fn restore(&self) {
        self.up.store(true, std::sync::atomic::Ordering::SeqCst);
    }
}

/// /readyz reports the store: 503 while PostgreSQL is unreachable, 200 again once it is back,
/// without a restart; a submission meanwhile gets 503 with Retry-After, not a 500.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readiness_follows_postgres_and_recovers() {
    let Some(schema) = PgSchema::new("readiness").await else {
        return;
    };
    let data = common::data_path();
    let relay = Relay::start(schema.server_addr()).await;
    let url = schema.url_via(Some(relay.port));
    let server = Server::start_on(&data, url.as_ref(), &["--db-timeout-s", "1"]).await;
    let ready = async || {
        server
            .client
            .get(format!("{}/readyz", server.base))
            .send()
            .await
            .unwrap()
            .status()
            .as_u16()
    };
    assert_eq!(ready().await, 200);
    relay.cut();
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    while ready().await != 503 {
        assert!(
            Instant::now() < deadline,
            "still ready with the database gone"
        );
    }
    let refused = server
        .post("/v1/assessment-jobs", &hover_route(1.0, 2, 0))
        .await;
    assert_eq!(refused.status(), 503);
    assert!(refused.headers().contains_key("retry-after"));
    relay.restore();
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    while ready().await != 200 {
        assert!(
            Instant::now() < deadline,
            "not ready again after the database came back"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let job: Value = server
        .post("/v1/assessment-jobs", &hover_route(1.0, 2, 0))
        .await
        .json()
        .await
        .unwrap();
    let done = server
        .wait_for(
            job["id"].as_str().unwrap(),
            |j| j["status"] == "successful",
            60,
        )
        .await;
    assert_eq!(done["status"], "successful", "{done}");
}

/// A job whose outcome is due while PostgreSQL is unreachable: the outcome waits in memory,
/// the write is retried with backoff, and once the store is back the job succeeds on its first
/// attempt, computed once (before: the outcome was dropped and the job computed again, its
/// lost lease counted towards the crash-loop limit).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_outcome_due_during_a_store_outage_is_kept_and_written_once() {
    let Some(schema) = PgSchema::new("outage_outcome").await else {
        return;
    };
    let data = common::data_path();
    let relay = Relay::start(schema.server_addr()).await;
    let url = schema.url_via(Some(relay.port));
    let server = Server::start_on(&data, url.as_ref(), &["--db-timeout-s", "1"]).await;
    let job: Value = server
        .post("/v1/assessment-jobs", &hover_route(20.0, 1500, 3))
        .await
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    let running = server.wait_for(&id, |j| j["status"] == "running", 60).await;
    assert_eq!(running["status"], "running", "{running}");
    relay.cut();
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    while !server.log().contains("job successful") {
        assert!(
            Instant::now() < deadline,
            "the job did not finish computing"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // The outcome's write fails while the store is gone, and is tried again.
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    while server.log().matches("cannot store yet; retrying").count() < 2 {
        assert!(Instant::now() < deadline, "no retries: {}", server.log());
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    relay.restore();
    let done = server
        .wait_for(&id, |j| j["status"] == "successful", 60)
        .await;
    assert_eq!(done["status"], "successful", "{done}");
    assert_eq!(done["attempts"], 1, "{done}");
    assert_eq!(
        server.log().matches("job successful").count(),
        1,
        "computed once"
    );
}

/// A replica cut off from PostgreSQL for longer than its lease while it computes a job: another
/// replica takes the job over and finishes it; the first, on reaching the store again, stops
/// and says it was alive, so the takeover is not a lost attempt (before, every such outage
/// counted towards the crash-loop guard, and three failed the job as a crash).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_cut_off_past_its_lease_loses_no_attempt() {
    let Some(schema) = PgSchema::new("outage_takeover").await else {
        return;
    };
    let data = common::data_path();
    let relay = Relay::start(schema.server_addr()).await;
    let args = ["--db-timeout-s", "1", "--lease-s", "2"];
    let cut_off = Server::start_on(&data, schema.url_via(Some(relay.port)).as_ref(), &args).await;
    let job: Value = cut_off
        .post("/v1/assessment-jobs", &hover_route(60.0, 4000, 5))
        .await
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    let running = cut_off
        .wait_for(&id, |j| j["status"] == "running", 60)
        .await;
    assert_eq!(running["status"], "running", "{running}");
    // The other replica starts once the first holds the job.
    let taker = Server::start_on(&data, schema.url_via(None).as_ref(), &args).await;
    relay.cut();
    let taken = taker.wait_for(&id, |j| j["attempts"] == 2, 60).await;
    assert_eq!(taken["attempts"], 2, "taken over: {taken}");
    assert!(
        !cut_off.log().contains("job successful"),
        "the job must still be computing on the cut-off replica: make it longer"
    );
    relay.restore();
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    while !cut_off.log().contains("not a lost attempt") {
        assert!(
            Instant::now() < deadline,
            "the cut-off replica did not say it lived: {}",
            cut_off.log()
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let done = taker
        .wait_for(&id, |j| j["status"] == "successful", 300)
        .await;
    assert_eq!(done["status"], "successful", "{done}");
    assert!(
        cut_off.log().contains("taken over by another worker")
            && !cut_off.log().contains("job successful"),
        "the cut-off replica stopped: {}",
        cut_off.log()
    );
    // The crash-loop guard's count: nothing lost (a statement that fails otherwise).
    let check = format!(
        "DO $$ BEGIN IF (SELECT lost_attempts FROM {}.jobs WHERE id = '{id}') <> 0 \
         THEN RAISE EXCEPTION 'counted as a lost attempt'; END IF; END $$",
        schema.name
    );
    execute_once(&schema.admin_url, &check).await.unwrap();
}

/// A connection cap the process's open-file limit cannot hold is refused at start-up, naming
/// what it needs and the limit, instead of failing `accept`s under load (512 connections, the
/// default, with `ulimit -n 256`).
#[test]
fn a_connection_cap_beyond_the_open_file_limit_is_refused_at_start_up() {
    let db = temp_path("descriptors.sqlite");
    let out = Command::new("bash")
        .args(["-c", r#"ulimit -n 256 && exec "$0" "$@""#])
        .arg(env!("CARGO_BIN_EXE_flightrisk"))
        .arg("--data-dir")
        .arg(common::data_path())
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--max-connections",
            "512",
            "--db",
        ])
        .arg(&db)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("--max-connections 512 needs 712 file descriptors")
            && stderr.contains("may open 256"),
        "{stderr}"
    );
    let _ = std::fs::remove_file(db);
}

/// The command line reads a request as strictly as the service: a waypoint given as an array
/// is refused naming it, not flown with its fields taken in order.
#[test]
fn the_command_line_refuses_positional_structs_naming_the_field() {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/uniform-wind.json");
    let mut req: Value = serde_json::from_str(&std::fs::read_to_string(example).unwrap()).unwrap();
    req["routes"][0]["waypoints"][1] = json!([0.0, 0.0, null, null, 30.0, 5.0]);
    let file = temp_path("positional.json");
    std::fs::write(&file, req.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_flightrisk"))
        .arg("--data-dir")
        .arg(common::data_path())
        .arg("assess")
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("routes[0].waypoints[1]: an object with named fields is expected here"),
        "{stderr}"
    );
    let _ = std::fs::remove_file(file);
}
