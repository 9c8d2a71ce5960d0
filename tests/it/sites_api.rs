//! Sites built through the API: `POST /v1/sites` as a durable job on a real server, the built
//! site serving assessments without a restart, its details and wind map, the limits, and a
//! cancel that kills the running OpenFOAM solver. The builds need OpenFOAM (Debian's
//! `openfoam`): without it the build tests say they skipped, and fail under `CI=true`.

use crate::common;

use common::app::App;
use common::{LIVENESS_S, openfoam, wait_for_solvers};
use flightrisk::config::ServerConfig;
use flightrisk::site::SiteCatalog;
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::path::Path;
use std::time::{Duration, Instant};

fn helsinki_build(name: &str, tiny: bool) -> Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let osm = std::fs::read_to_string(root.join("examples/sites/helsinki-erottaja.osm")).unwrap();
    json!({"name": name, "buildings": {"format": "osm", "content": osm}, "tiny": tiny})
}

async fn problem(resp: reqwest::Response, status: StatusCode) -> Value {
    assert_eq!(resp.status(), status);
    assert_eq!(
        resp.headers()["content-type"].to_str().unwrap(),
        "application/problem+json"
    );
    resp.json().await.unwrap()
}

fn error_fields(p: &Value) -> Vec<String> {
    p["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["field"].as_str().unwrap().to_string())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_site_built_through_the_api_serves_assessments_without_restart() {
    if !openfoam() {
        return;
    }
    let app = App::with_empty_windfields(ServerConfig::default(), "build").await;
    let resp = app
        .post("/v1/sites", &helsinki_build("erottaja-tiny", true))
        .await;
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    let location = resp.headers()["location"].to_str().unwrap().to_string();
    let job: Value = resp.json().await.unwrap();
    assert_eq!(job["kind"], "site_build");
    assert_eq!(
        location,
        format!("/v1/jobs/{}", job["id"].as_str().unwrap())
    );
    let id = job["id"].as_str().unwrap();
    let done = app
        .wait_for_job(
            id,
            |s| s["status"] != "accepted" && s["status"] != "running",
            300,
        )
        .await;
    assert_eq!(done["status"], "successful", "{done}");
    let result: Value = app
        .get(&format!("/v1/jobs/{id}/result"))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(result["site"], "erottaja-tiny");
    assert_eq!(result["inlet_directions_from_deg"], json!([0.0, 180.0]));
    assert!(result["cells"].as_u64().unwrap() > 1000, "{result}");
    assert_eq!(result["import"]["read"], 46);
    assert_eq!(
        result["quality_gate_applied"], false,
        "tiny builds are exempt"
    );
    assert_eq!(result["links"]["site"], "/v1/sites/erottaja-tiny");

    // Listed and assessable at once, no restart.
    let sites: Value = app.get("/v1/sites").await.json().await.unwrap();
    assert!(
        sites
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["name"] == "erottaja-tiny")
    );
    let route = json!({"routes": [{"site": "erottaja-tiny", "runs": 20, "seed": 3, "waypoints": [
        {"lat_deg": 60.16384, "lon_deg": 24.94344, "alt_m": 0},
        {"lat_deg": 60.16384, "lon_deg": 24.94344, "alt_m": 40},
        {"lat_deg": 60.16654, "lon_deg": 24.9503, "alt_m": 40, "hover_s": 5},
        {"lat_deg": 60.16654, "lon_deg": 24.9503, "alt_m": 0}],
        "wind": {"direction_from_deg": {"mean": 200, "std": 10}, "speed_mps": {"mean": 5, "std": 1}}}]});
    let resp = app.post("/v1/assessments", &route).await;
    assert_eq!(resp.status(), StatusCode::OK);
    let assessed: Value = resp.json().await.unwrap();
    let r = &assessed["routes"][0];
    assert_eq!(
        (r["wind_field"].as_str(), r["completed_runs"].as_u64()),
        (Some("erottaja-tiny"), Some(20))
    );
    assert!(r["energy_kj"]["mean"].as_f64().unwrap() > 10.0, "{r}");

    // Its details: the manifest with the import report, convergence per direction, quality.
    let detail: Value = app
        .get("/v1/sites/erottaja-tiny")
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(detail["site"]["name"], "erottaja-tiny");
    assert_eq!(detail["manifest"]["provenance"]["import"]["read"], 46);
    let convergence = detail["convergence"].as_array().unwrap();
    assert_eq!(convergence.len(), 2);
    for c in convergence {
        assert_eq!(c["iterations"], 10, "{c}");
        assert!(c["final_residuals"]["p"].as_f64().unwrap() > 0.0, "{c}");
        assert!(c["cells"].as_u64().unwrap() > 1000);
    }
    assert!(detail["quality"]["max_residual"].as_f64().unwrap() > 0.0);
    // Its wind map.
    let map = app
        .get("/v1/sites/erottaja-tiny/wind-map?direction_from_deg=180&height_m=20")
        .await;
    assert_eq!(map.status(), StatusCode::OK);
    assert_eq!(map.headers()["content-type"], "image/png");
    let png = map.bytes().await.unwrap();
    assert!(
        png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000,
        "{} bytes",
        png.len()
    );
    let p = problem(
        app.get("/v1/sites/erottaja-tiny/wind-map?direction_from_deg=400")
            .await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(error_fields(&p), ["direction_from_deg"]);
    problem(app.get("/v1/sites/nowhere").await, StatusCode::NOT_FOUND).await;
    problem(
        app.get("/v1/sites/nowhere/wind-map").await,
        StatusCode::NOT_FOUND,
    )
    .await;

    // The name is taken now.
    let p = problem(
        app.post("/v1/sites", &helsinki_build("erottaja-tiny", true))
            .await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(error_fields(&p), ["name"]);

    // It persists: the folder is in the windfields folder, complete, with no build left over.
    let folder = app.windfields.join("erottaja-tiny");
    assert!(folder.join("site.json").is_file());
    let leftovers: Vec<_> = std::fs::read_dir(&app.windfields)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "erottaja-tiny")
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let reloaded = SiteCatalog::load(Path::new("no-data"), &app.windfields).unwrap();
    assert_eq!(reloaded.names(), ["erottaja-tiny"]);
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn site_build_limits_and_bad_requests_are_422s_naming_the_field() {
    let config = ServerConfig {
        max_site_cells: 100_000,
        ..ServerConfig::default()
    };
    let app = App::with_empty_windfields(config, "limits").await;
    // The full build of the extract meshes about 260,000 cells per direction.
    let p = problem(
        app.post("/v1/sites", &helsinki_build("erottaja", false))
            .await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(error_fields(&p), ["resolution_m"]);
    let detail = p["errors"][0]["detail"].as_str().unwrap();
    assert!(
        detail.contains("100000") && detail.contains("cells"),
        "{detail}"
    );
    let mut bad = helsinki_build("Erottaja!", false);
    bad["resolution_m"] = json!(0.1);
    let p = problem(
        app.post("/v1/sites", &bad).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(
        error_fields(&p),
        ["name"],
        "the name is checked before the buildings are read"
    );
    let mut bad = helsinki_build("erottaja", false);
    bad["resolution_m"] = json!(0.1);
    let p = problem(
        app.post("/v1/sites", &bad).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(error_fields(&p), ["resolution_m"]);
    let p = problem(
        app.post(
            "/v1/sites",
            &json!({"name": "x", "buildings": {"format": "osm", "content": "<osm></osm>"}}),
        )
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(error_fields(&p), ["buildings.content"]);
    assert!(
        p["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("no buildings"),
        "{p}"
    );
    // A footprint beyond the corner limit is refused by count, naming the feature.
    let corners = flightrisk::site::footprints::MAX_RING_CORNERS + 1;
    let ring: Vec<[f64; 2]> = (0..=corners)
        .map(|k| {
            let a = std::f64::consts::TAU * (k % corners) as f64 / corners as f64;
            [24.94 + 0.001 * a.cos(), 60.16 + 0.001 * a.sin()]
        })
        .collect();
    let traced = json!({"type": "FeatureCollection", "features": [{"type": "Feature",
        "properties": {}, "geometry": {"type": "Polygon", "coordinates": [ring]}}]});
    let p = problem(
        app.post(
            "/v1/sites",
            &json!({"name": "x", "buildings": {"format": "geojson", "content": traced}}),
        )
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(error_fields(&p), ["buildings.content"]);
    let detail = p["errors"][0]["detail"].as_str().unwrap();
    assert!(
        detail.contains("feature 0") && detail.contains(&format!("{corners} corners")),
        "{detail}"
    );
    let p = problem(
        app.post(
            "/v1/sites",
            &json!({"name": "x", "buildings": {"format": "shp", "content": ""}}),
        )
        .await,
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert!(
        p["detail"].as_str().unwrap().contains("shp") || p["errors"].to_string().contains("format"),
        "{p}"
    );
    app.stop().await;

    // A server that builds no sites says so, after checking the request.
    let off = ServerConfig {
        max_concurrent_site_builds: 0,
        ..ServerConfig::default()
    };
    let app = App::with_empty_windfields(off, "off").await;
    problem(
        app.post("/v1/sites", &helsinki_build("erottaja", true))
            .await,
        StatusCode::SERVICE_UNAVAILABLE,
    )
    .await;
    app.stop().await;
}

/// Two full builds with room for one: the second waits, an assessment job still runs, and
/// cancelling kills the first one's solver at once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn builds_wait_for_their_slot_and_a_cancel_kills_the_solver() {
    if !openfoam() {
        return;
    }
    let app = App::with_empty_windfields(ServerConfig::default(), "cancel").await;
    let first: Value = app
        .post("/v1/sites", &helsinki_build("first", false))
        .await
        .json()
        .await
        .unwrap();
    assert!(first["id"].is_string(), "{first}");
    let second: Value = app
        .post("/v1/sites", &helsinki_build("second", false))
        .await
        .json()
        .await
        .unwrap();
    let (a, b) = (
        first["id"].as_str().unwrap(),
        second["id"].as_str().unwrap(),
    );
    let work = std::env::temp_dir().join("flightrisk-site-builds").join(a);
    // Running, with a solver process in its case folder.
    wait_for_solvers(&work, true, "no OpenFOAM process for the first build").await;
    assert_eq!(app.status(a).await["status"], "running");
    // One build slot: the second waits, while the general worker still runs other jobs.
    let job: Value = app
        .post("/v1/assessment-jobs", &json!({"routes": [{"runs": 20, "waypoints": [
            {"east_m": 0, "north_m": 0, "alt_m": 0}, {"east_m": 0, "north_m": 0, "alt_m": 30},
            {"east_m": 300, "north_m": 0, "alt_m": 30}, {"east_m": 300, "north_m": 0, "alt_m": 0}]}]}))
        .await
        .json()
        .await
        .unwrap();
    assert!(job["id"].is_string(), "{job}");
    let assessed = app
        .wait_for_job(
            job["id"].as_str().unwrap(),
            |s| s["status"] == "successful",
            LIVENESS_S,
        )
        .await;
    assert_eq!(
        assessed["status"], "successful",
        "an assessment job waits for no site build"
    );
    assert_eq!(app.status(b).await["status"], "accepted");
    // Cancel: the solver is gone within a second or two, the job dismissed, nothing written.
    let resp = app
        .client
        .delete(format!("{}/v1/jobs/{a}", app.base))
        .send()
        .await
        .unwrap();
    assert!(resp.status().is_success(), "{}", resp.status());
    wait_for_solvers(&work, false, "solver still running").await;
    assert_eq!(app.status(a).await["status"], "dismissed");
    // The second takes the slot; cancel it too once its solver runs.
    let work_b = std::env::temp_dir().join("flightrisk-site-builds").join(b);
    wait_for_solvers(&work_b, true, "the second build did not start").await;
    app.client
        .delete(format!("{}/v1/jobs/{b}", app.base))
        .send()
        .await
        .unwrap();
    wait_for_solvers(&work_b, false, "second solver still running").await;
    // The build threads clean up after the kill.
    let clean_by = Instant::now() + Duration::from_secs(LIVENESS_S);
    while work.exists() || work_b.exists() {
        assert!(Instant::now() < clean_by, "case folders left behind");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let left: Vec<_> = std::fs::read_dir(&app.windfields).unwrap().collect();
    assert!(left.is_empty(), "no site folder, no staging folder");
    app.stop().await;
}
