//! The one in-process server harness of the API tests: a real server on a loopback port with
//! its own SQLite file, and a real HTTP client for it.

use super::LIVENESS_S;
use flightrisk::api;
use flightrisk::config::ServerConfig;
use flightrisk::site::SiteCatalog;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A running server and a client for it.
pub struct App {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    pub client: reqwest::Client,
    server: api::Server,
    /// Its job database, a SQLite file (restart tests open it again).
    pub db: PathBuf,
    /// Its windfields folder: the checkout's (shipped sites), or an empty one of its own.
    pub windfields: PathBuf,
}

/// A path of its own under the temporary folder for this process, numbered by `tag`.
pub fn temp_path(tag: &str) -> PathBuf {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    std::env::temp_dir().join(format!("flightrisk-it-{}-{tag}-{n}", std::process::id()))
}

impl App {
    /// A server on the shipped sites (and the shared data's hawkins where it is there); `db`
    /// reuses a database (restart tests).
    pub async fn start(config: ServerConfig, db: Option<PathBuf>) -> App {
        let db = db.unwrap_or_else(|| temp_path("jobs").with_extension("sqlite"));
        let windfields = Path::new(env!("CARGO_MANIFEST_DIR")).join("windfields");
        Self::serve(config, db, windfields, super::shipped_sites()).await
    }

    /// A server whose windfields folder is empty and its own (site builds write into it), with
    /// no shared data.
    pub async fn with_empty_windfields(config: ServerConfig, tag: &str) -> App {
        let dir = temp_path(tag);
        let _ = std::fs::remove_dir_all(&dir);
        let windfields = dir.join("windfields");
        std::fs::create_dir_all(&windfields).unwrap();
        let sites = SiteCatalog::load(&dir.join("no-data"), &windfields).unwrap();
        Self::serve(config, dir.join("jobs.sqlite"), windfields, sites).await
    }

    async fn serve(
        config: ServerConfig,
        db: PathBuf,
        windfields: PathBuf,
        sites: SiteCatalog,
    ) -> App {
        let server = super::start_server(config, &db, sites).await;
        App {
            base: format!("http://{}", server.addr),
            client: reqwest::Client::new(),
            server,
            db,
            windfields,
        }
    }

    pub async fn post(&self, path: &str, body: &Value) -> reqwest::Response {
        let url = format!("{}{path}", self.base);
        self.client.post(url).json(body).send().await.unwrap()
    }

    /// Submits an assessment job with an `Idempotency-Key`.
    pub async fn post_job_with_key(&self, body: &Value, key: &str) -> reqwest::Response {
        self.client
            .post(format!("{}/v1/assessment-jobs", self.base))
            .header("idempotency-key", key)
            .json(body)
            .send()
            .await
            .unwrap()
    }

    pub async fn get(&self, path: &str) -> reqwest::Response {
        let url = format!("{}{path}", self.base);
        self.client.get(url).send().await.unwrap()
    }

    pub async fn delete(&self, path: &str) -> reqwest::Response {
        let url = format!("{}{path}", self.base);
        self.client.delete(url).send().await.unwrap()
    }

    /// A job's status document.
    pub async fn status(&self, id: &str) -> Value {
        self.get(&format!("/v1/jobs/{id}"))
            .await
            .json()
            .await
            .unwrap()
    }

    /// Polls a job until `done(its status)` or the deadline.
    pub async fn wait_for(&self, id: &str, done: impl Fn(&str) -> bool, secs: u64) -> Value {
        self.wait_for_job(id, |j| done(j["status"].as_str().unwrap()), secs)
            .await
    }

    /// Polls a job until `done(its status document)` or the deadline.
    pub async fn wait_for_job(&self, id: &str, done: impl Fn(&Value) -> bool, secs: u64) -> Value {
        let deadline = Instant::now() + Duration::from_secs(secs);
        loop {
            let s = self.status(id).await;
            if done(&s) || Instant::now() > deadline {
                return s;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Polls `/metrics` until a line reads `line` (a state, not a time, is what a test waits
    /// for); fails after [`LIVENESS_S`].
    pub async fn wait_for_metric(&self, line: &str) {
        let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
        loop {
            let text = self.get("/metrics").await.text().await.unwrap();
            if text.lines().any(|l| l == line) {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "no `{line}` in /metrics:\n{text}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Stops the server; its database is left for a restart.
    pub async fn stop(self) -> PathBuf {
        self.server.stop().await.unwrap();
        self.db
    }
}
