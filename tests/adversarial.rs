//! The service as an attacker or an unlucky operator meets it, with real `flightrisk serve`
//! processes (the binary the README starts): memory under long flights, SIGKILL during a job and
//! a sweep, two processes on one job store. The in-process API tests cover the rest (poison
//! inputs, slow clients, budgets).

mod common;

use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A `flightrisk serve` process on an ephemeral loopback port.
struct Server {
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
    /// Starts a process on `db` and waits until it is ready.
    async fn start(data: &Path, db: &Path, extra: &[&str]) -> Server {
        let port = free_port();
        let log = std::fs::File::create(db.with_extension(format!("{port}.log"))).unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_flightrisk"))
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
            child,
            base: format!("http://127.0.0.1:{port}"),
            client: reqwest::Client::new(),
        };
        let deadline = Instant::now() + Duration::from_secs(120);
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

/// A run keeps its samples until inference, so one run's flight is capped (max_run_hours, 4 by
/// default): a 100 h route is refused before any work (it once took 1.8 GB), and a job of
/// 3.4 h runs stays under 400 MB (measured: 159 MB for 12 runs on 2 threads).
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
