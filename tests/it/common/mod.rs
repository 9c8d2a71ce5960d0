//! Shared test helpers: where the shared data lives, skipping when it is absent, and the
//! in-process server every API test starts ([`app::App`]).
// Each test module uses a part of it.
#![allow(dead_code)]

pub mod app;
pub mod still_air;
pub mod webhook_receiver;

use flightrisk::api;
use flightrisk::assess::AssessContext;
use flightrisk::config::ServerConfig;
use flightrisk::site::SiteCatalog;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The bound on a wait for a state that small work reaches (a job claimed, a slot freed, a
/// solver gone): long enough for a debug build on one loaded core, so that only a hang fails
/// it. Tests bound waits, never assert how fast something was.
pub const LIVENESS_S: u64 = 300;

/// The shipped model `models/<model>` (`s-tcn.json`, `liu.json`, ...) on `sites`, with the
/// default limits: the context every engine-level test runs on.
pub fn context(model: &str, sites: SiteCatalog) -> AssessContext {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(model);
    AssessContext::new(
        Arc::new(sites),
        flightrisk::energy::load_model(&manifest).unwrap(),
        flightrisk::assess::Limits::default(),
    )
}

/// The shipped s-TCN with `sites`, under `config`'s limits, and the model's manifest: the
/// context every in-process server test runs on.
pub fn shipped_context(config: &ServerConfig, sites: SiteCatalog) -> (AssessContext, Value) {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/s-tcn.json");
    let ctx = AssessContext::new(
        Arc::new(sites),
        flightrisk::energy::load_model(&manifest).unwrap(),
        config.limits(),
    );
    let m = serde_json::from_str(&std::fs::read_to_string(manifest).unwrap()).unwrap();
    (ctx, m)
}

/// The shipped sites (`windfields/`) and, where it is there, the shared data's hawkins.
pub fn shipped_sites() -> SiteCatalog {
    let windfields = Path::new(env!("CARGO_MANIFEST_DIR")).join("windfields");
    SiteCatalog::load(&data_path(), &windfields).unwrap()
}

/// A real server on an ephemeral loopback port with two threads, `sites` and its jobs in the
/// SQLite file `db`.
pub async fn start_server(config: ServerConfig, db: &Path, sites: SiteCatalog) -> api::Server {
    let config = ServerConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        db: flightrisk::store::StoreLocation::Sqlite(db.to_path_buf()),
        threads: Some(2),
        ..config
    };
    let (ctx, manifest) = shipped_context(&config, sites);
    api::start(config, ctx, manifest).await.unwrap()
}

/// Where the shared data folder is, present or not: for tests that use it when it is there and
/// need only the shipped sites and models otherwise.
pub fn data_path() -> PathBuf {
    std::env::var_os("FLIGHTRISK_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

/// The shared data folder: `FLIGHTRISK_DATA_DIR`, else `../shared/data` beside the checkout.
/// Returns `None` (and says so) when it is missing outside CI; with `CI=true` a missing folder
/// fails the test.
pub fn data_dir() -> Option<PathBuf> {
    let dir = data_path();
    if dir.join("m100-energy").is_dir() && dir.join("windfields/hawkins").is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "shared data missing at {} (required with CI=true)",
            dir.display()
        );
    }
    eprintln!(
        "SKIPPED: shared data not found at {}; set FLIGHTRISK_DATA_DIR",
        dir.display()
    );
    None
}

/// The OpenFOAM processes (by name) whose working directory lies under `dir`.
pub fn solvers_under(dir: &Path) -> Vec<(u32, String)> {
    let names = ["blockMesh", "snappyHexMesh", "checkMesh", "simpleFoam"];
    flightrisk::cfd::process::processes_under(dir)
        .into_iter()
        .filter(|(_, comm)| names.contains(&comm.as_str()))
        .collect()
}

/// Waits until OpenFOAM processes work under `dir` (`running`) or none do; fails after
/// [`LIVENESS_S`].
pub async fn wait_for_solvers(dir: &Path, running: bool, what: &str) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(LIVENESS_S);
    while solvers_under(dir).is_empty() == running {
        assert!(
            std::time::Instant::now() < deadline,
            "{what}: {:?}",
            solvers_under(dir)
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
}

/// Whether OpenFOAM is here; says it skipped otherwise, and fails under `CI=true`.
pub fn openfoam() -> bool {
    if flightrisk::cfd::openfoam::available() {
        return true;
    }
    assert!(
        std::env::var("CI").map_or(true, |v| v != "true"),
        "OpenFOAM missing (required with CI=true): apt-get install openfoam"
    );
    eprintln!("SKIPPED: OpenFOAM is not installed (apt-get install openfoam)");
    false
}
