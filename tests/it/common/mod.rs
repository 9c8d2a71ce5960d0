//! Shared test helpers: where the shared data lives, and skipping when it is absent.
// Each test module uses a part of it.
#![allow(dead_code)]

pub mod still_air;

use std::path::{Path, PathBuf};

/// The bound on a wait for a state that small work reaches (a job claimed, a slot freed, a
/// solver gone): long enough for a debug build on one loaded core, so that only a hang fails
/// it. Tests bound waits, never assert how fast something was.
pub const LIVENESS_S: u64 = 300;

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
