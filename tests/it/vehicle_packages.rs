//! Vehicle packages served beside the compiled-in Matrice 100: loaded from the vehicles folder
//! with their own files, refused with the reason when broken, and flown by routes that name
//! them with their own airframe defaults, envelope and energy model.

use crate::common;

use flightrisk::config::ServerConfig;
use flightrisk::energy::EnergyModel;
use flightrisk::site::SiteCatalog;
use flightrisk::vehicle::{Vehicle, VehicleCatalog};
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn repo(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(file)
}

fn temp(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vehicles-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn liu() -> Arc<dyn EnergyModel> {
    flightrisk::energy::load_model(&repo("models/liu.json")).unwrap()
}

/// A package folder `root/name` made of the shipped Matrice 100 files, laid out as
/// `vehicle fit` writes a package (files named relative to the folder), its manifest edited by
/// `edit` first.
fn package_of_the_m100(root: &Path, name: &str, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let dir = root.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    for file in [
        "flight-profile.json",
        "prediction-error.json",
        "s-tcn.json",
        "s-tcn.onnx",
        "liu.json",
        "VALIDATION.md",
    ] {
        std::fs::copy(repo("models").join(file), dir.join(file)).unwrap();
    }
    let mut m: Value =
        serde_json::from_str(&std::fs::read_to_string(repo("vehicles/m100/vehicle.json")).unwrap())
            .unwrap();
    m["name"] = name.into();
    m["title"] = format!("{name} (the Matrice 100's files)").into();
    m["energy_models"]
        .as_array_mut()
        .unwrap()
        .retain(|e| e["name"] != "b-tcn");
    let bare = |v: &mut Value| {
        let s = v
            .as_str()
            .unwrap()
            .trim_start_matches("models/")
            .to_string();
        *v = s.into();
    };
    bare(&mut m["flight_profile"]["file"]);
    bare(&mut m["prediction_error"]);
    bare(&mut m["validation_report"]);
    for e in m["energy_models"].as_array_mut().unwrap() {
        bare(&mut e["manifest"]);
    }
    edit(&mut m);
    std::fs::write(dir.join("vehicle.json"), m.to_string()).unwrap();
    dir
}

#[test]
fn a_package_folder_loads_with_its_own_files_and_a_later_one_on_first_request() {
    let root = temp("load");
    package_of_the_m100(&root, "quad-a", |_| {});
    // The repository's own folder of the compiled-in vehicle is not a package.
    std::fs::create_dir_all(root.join("m100")).unwrap();
    std::fs::copy(
        repo("vehicles/m100/vehicle.json"),
        root.join("m100/vehicle.json"),
    )
    .unwrap();
    let cat = VehicleCatalog::load(&root, liu()).unwrap();
    assert_eq!(cat.names(), ["m100", "quad-a"]);
    let a = cat.get("quad-a").unwrap();
    let m100 = cat.get("m100").unwrap();
    assert_eq!(a.envelope.vehicle, "quad-a (the Matrice 100's files)");
    assert_eq!(a.envelope.payload_kg, m100.envelope.payload_kg);
    assert_eq!(a.envelope.wind_mps, m100.envelope.wind_mps);
    assert_eq!(a.mass_scaling, m100.mass_scaling);
    assert_eq!(a.calibration, m100.calibration);
    assert_eq!(a.spread, m100.spread);
    assert_eq!(a.model.info().name, "s-tcn", "the package's own model");
    assert_eq!(m100.model.info().name, "liu2017", "the process's model");

    assert!(cat.get("quad-b").is_none());
    package_of_the_m100(&root, "quad-b", |_| {});
    assert_eq!(cat.get("quad-b").unwrap().name(), "quad-b");
    package_of_the_m100(&root, "quad-c", |_| {});
    assert_eq!(cat.discover(), 1);
    assert_eq!(cat.discover(), 0, "loaded once");
    assert_eq!(cat.names(), ["m100", "quad-a", "quad-b", "quad-c"]);
    assert_eq!(cat.package_dir("m100"), None, "compiled in");
    assert_eq!(cat.package_dir("../x"), None);
    std::fs::remove_dir_all(&root).unwrap();
}

/// A package that names files outside its folder, lacks one, misnames its folder, has no Liu
/// fit or an envelope that is no envelope is refused with the reason; a process does not start
/// on it.
#[test]
fn a_broken_package_is_refused_with_its_reason() {
    let root = temp("broken");
    let refusal = |name: &str, edit: &dyn Fn(&mut Value)| {
        let dir = package_of_the_m100(&root, name, edit);
        let e = Vehicle::load(&dir).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).unwrap();
        e
    };
    let e = refusal("p1", &|m| {
        m["energy_models"][0]["manifest"] = "../../s-tcn.json".into()
    });
    assert!(e.contains("energy_models[0].manifest"), "{e}");
    let e = refusal("p2", &|m| m["name"] = "p-other".into());
    assert!(e.contains("folder must be named"), "{e}");
    let e = refusal("p3", &|m| {
        m["energy_models"]
            .as_array_mut()
            .unwrap()
            .retain(|e| e["name"] != "liu2017")
    });
    assert!(e.contains("liu2017"), "{e}");
    let e = refusal("p4", &|m| {
        m["envelope"]["total_mass_band_kg"] = json!([3.8, 4.0])
    });
    assert!(e.contains("total_mass_band_kg"), "{e}");
    let e = refusal("p5", &|m| m["prediction_error"] = "missing.json".into());
    assert!(e.contains("missing.json"), "{e}");
    let e = refusal("m100", &|_| {});
    assert!(e.contains("compiled in"), "{e}");
    let dir = package_of_the_m100(&root, "p6", |_| {});
    std::fs::write(dir.join("s-tcn.onnx"), b"not onnx").unwrap();
    let e = VehicleCatalog::load(&root, liu()).unwrap_err().to_string();
    assert!(e.contains("p6"), "{e}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// A 1 km out-and-back at 20 m and `speed_mps`, calm, flown by `vehicle`.
fn route(vehicle: Value, speed_mps: f64) -> Value {
    json!({"routes": [{
        "waypoints": [
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0},
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 20.0},
            {"east_m": 500.0, "north_m": 0.0, "alt_m": 20.0},
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 20.0},
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0}
        ],
        "cruise_airspeed_mps": speed_mps,
        "vehicle": vehicle,
        "decision": {"risk_limit": 0.9},
        "runs": 24, "seed": 5
    }]})
}

/// Over HTTP: the list and the detail show the packages; a route naming one flies its airframe
/// defaults (a heavier airframe: the same answer as the Matrice 100 told that mass), is checked
/// against its envelope (a narrower speed band: a warning and `uncertain`, then 422 where the
/// Matrice 100 flies), and goes through its own default model (Liu, on a server whose model is
/// the s-TCN).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn routes_naming_a_package_fly_its_defaults_envelope_and_model() {
    let root = temp("served");
    package_of_the_m100(&root, "heavy-slow", |m| {
        m["airframe"]["mass_kg"] = json!(3.9);
        m["envelope"]["commanded_speed_mps"] = json!([4.0, 8.0]);
        m["envelope"]["commanded_speed_band_mps"] = json!(10.0);
    });
    package_of_the_m100(&root, "liu-first", |m| {
        m["energy_models"].as_array_mut().unwrap().reverse();
    });
    let config = ServerConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        db: flightrisk::store::StoreLocation::Sqlite(root.join("jobs.sqlite")),
        threads: Some(2),
        ..Default::default()
    };
    let (mut ctx, manifest) = common::shipped_context(&config, SiteCatalog::default());
    ctx.vehicles = Arc::new(VehicleCatalog::load(&root, ctx.model.clone()).unwrap());
    let server = flightrisk::api::start(config, ctx, manifest).await.unwrap();
    let base = format!("http://{}", server.addr);
    let client = reqwest::Client::new();
    let get = |path: &str| client.get(format!("{base}{path}")).send();
    let assess = |body: Value| {
        client
            .post(format!("{base}/v1/assessments"))
            .json(&body)
            .send()
    };

    let list: Value = get("/v1/vehicles").await.unwrap().json().await.unwrap();
    let names: Vec<&str> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["m100", "heavy-slow", "liu-first"]);
    let heavy: Value = get("/v1/vehicles/heavy-slow")
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(heavy["airframe"]["mass_kg"], 3.9);
    assert_eq!(heavy["envelope"]["commanded_speed_band_mps"], 10.0);
    assert_eq!(heavy["energy_models"][0]["manifest"], "s-tcn.json");

    let answer = |resp: reqwest::Response| async move {
        assert_eq!(resp.status(), StatusCode::OK);
        let body: Value = resp.json().await.unwrap();
        body["routes"][0].clone()
    };
    let own = answer(
        assess(route(json!({"name": "heavy-slow"}), 8.0))
            .await
            .unwrap(),
    )
    .await;
    let told = answer(
        assess(route(json!({"name": "m100", "mass_kg": 3.9}), 8.0))
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(own["energy_kj"], told["energy_kj"], "its airframe's mass");
    assert_eq!(own["model"]["name"], "s-tcn");
    assert_eq!(own["decision"]["verdict"], "go", "{own}");
    assert!(
        !own["warnings"].to_string().contains("extrapolation"),
        "inside its envelope: {own}"
    );

    let past = answer(
        assess(route(json!({"name": "heavy-slow"}), 9.0))
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(past["decision"]["verdict"], "uncertain", "{past}");
    let warnings = past["warnings"].to_string();
    assert!(warnings.contains("cruise_airspeed_mps"), "{warnings}");
    assert!(
        warnings.contains("heavy-slow"),
        "names the vehicle: {warnings}"
    );

    let resp = assess(route(json!({"name": "heavy-slow"}), 11.0))
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::UNPROCESSABLE_ENTITY);
    let problem: Value = resp.json().await.unwrap();
    assert_eq!(
        problem["errors"][0]["field"], "routes[0].cruise_airspeed_mps",
        "{problem}"
    );
    let m100 = answer(assess(route(json!({"name": "m100"}), 11.0)).await.unwrap()).await;
    assert_eq!(
        m100["decision"]["verdict"], "go",
        "inside the Matrice 100's"
    );

    let liu = answer(
        assess(route(json!({"name": "liu-first"}), 8.0))
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(liu["model"]["name"], "liu2017");
    assert_ne!(liu["energy_kj"], told["energy_kj"]);
    server.stop().await.unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

/// A gzip-compressed tar archive of `files` (path, bytes), as `tar czf` writes one.
fn tar_gz(files: &[(String, Vec<u8>)]) -> Vec<u8> {
    let gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let mut b = tar::Builder::new(gz);
    for (path, bytes) in files {
        let mut h = tar::Header::new_gnu();
        h.set_size(bytes.len() as u64);
        h.set_mode(0o644);
        b.append_data(&mut h, path, bytes.as_slice()).unwrap();
    }
    b.into_inner().unwrap().finish().unwrap()
}

/// The flight sheet and the first `n` route-5 flights of the shared data, in a folder.
fn flights_archive(data: &Path, n: usize) -> Vec<u8> {
    let m100 = data.join("m100-energy");
    let sheet = std::fs::read_to_string(m100.join("flight-sheet.csv")).unwrap();
    let ids: Vec<String> = sheet
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut cols = l.split(',');
            let (id, route) = (cols.next()?, cols.next()?);
            (route == "5" && m100.join(format!("flights/{id}.csv")).is_file())
                .then(|| id.to_string())
        })
        .take(n)
        .collect();
    let mut files = vec![("fleet/flight-sheet.csv".to_string(), sheet.into_bytes())];
    for id in ids {
        let bytes = std::fs::read(m100.join(format!("flights/{id}.csv"))).unwrap();
        files.push((format!("fleet/flights/{id}.csv"), bytes));
    }
    tar_gz(&files)
}

/// `POST /v1/vehicles` checks everything before a fit becomes a job, each refusal a problem
/// naming what is wrong: the name, the media type, the size, the archive, its flights; a
/// fittable upload is then refused by a server that cannot fit (built without `--features
/// train`: 501), and its unpacked flights do not stay. `DELETE /v1/vehicles/{name}` removes a
/// package (and another replica sharing the folder forgets it), never a compiled-in vehicle.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uploads_are_checked_at_the_edge_and_packages_deleted() {
    let root = temp("upload");
    package_of_the_m100(&root, "heavy", |_| {});
    let config = ServerConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        db: flightrisk::store::StoreLocation::Sqlite(root.join("jobs.sqlite")),
        threads: Some(2),
        // Small, so that the oversized body below is only a little over: a client still
        // writing megabytes when the 413 comes meets a closed connection instead.
        max_vehicle_upload_bytes: 1 << 20,
        // A training build would fit; this test is about the edge.
        max_concurrent_vehicle_fits: 0,
        ..Default::default()
    };
    let (mut ctx, manifest) = common::shipped_context(&config, SiteCatalog::default());
    ctx.vehicles = Arc::new(VehicleCatalog::load(&root, ctx.model.clone()).unwrap());
    let replica = VehicleCatalog::load(&root, ctx.model.clone()).unwrap();
    let server = flightrisk::api::start(config, ctx, manifest).await.unwrap();
    let base = format!("http://{}", server.addr);
    let client = reqwest::Client::new();
    let post = |query: &str, media: &str, body: Vec<u8>| {
        client
            .post(format!("{base}/v1/vehicles{query}"))
            .header("content-type", media)
            .body(body)
            .send()
    };
    let problem = |resp: reqwest::Response, status: StatusCode| async move {
        assert_eq!(resp.status(), status);
        assert_eq!(resp.headers()["content-type"], "application/problem+json");
        resp.json::<Value>().await.unwrap()
    };
    let tiny = tar_gz(&[("flight-sheet.csv".into(), b"Flight #\n".to_vec())]);
    let gz = "application/gzip";

    let p = problem(
        post("?name=Quad!", gz, tiny.clone()).await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "name", "{p}");
    let detail = |p: &Value| p["errors"][0]["detail"].as_str().unwrap().to_string();
    let p = problem(
        post("?name=m100", gz, tiny.clone()).await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(detail(&p).contains("compiled in"), "{p}");
    let p = problem(
        post("?name=heavy", gz, tiny.clone()).await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(detail(&p).contains("exists"), "{p}");
    let p = problem(
        post("", gz, tiny.clone()).await.unwrap(),
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "name", "{p}");
    let p = problem(
        post("?name=quad&title=%07", gz, tiny.clone())
            .await
            .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "title", "{p}");
    let p = problem(
        post("?name=quad", "application/json", tiny.clone())
            .await
            .unwrap(),
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
    )
    .await;
    assert!(
        p["detail"].as_str().unwrap().contains("application/x-tar"),
        "{p}"
    );
    problem(
        post("?name=quad", gz, vec![7; (1 << 20) + (32 << 10)])
            .await
            .unwrap(),
        StatusCode::PAYLOAD_TOO_LARGE,
    )
    .await;
    let p = problem(
        post("?name=quad", "application/x-tar", b"not a tar".repeat(100))
            .await
            .unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "body", "{p}");
    let p = problem(
        post("?name=quad", gz, tiny).await.unwrap(),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(
        p["errors"][0]["detail"], "no flights (flights/<id>.csv)",
        "{p}"
    );

    if let Some(data) = common::data_dir() {
        let resp = post(
            "?name=quad&title=My%20quad",
            "application/gzip; charset=binary",
            flights_archive(&data, 5),
        )
        .await
        .unwrap();
        let (status, why) = if cfg!(feature = "train") {
            (
                StatusCode::SERVICE_UNAVAILABLE,
                "max_concurrent_vehicle_fits",
            )
        } else {
            (StatusCode::NOT_IMPLEMENTED, "--features train")
        };
        let p = problem(resp, status).await;
        assert!(p["detail"].as_str().unwrap().contains(why), "{p}");
        let left: Vec<_> = std::fs::read_dir(root.join(".uploads")).unwrap().collect();
        assert!(left.is_empty(), "the refused upload stayed: {left:?}");
    }

    let delete = |name: &str| client.delete(format!("{base}/v1/vehicles/{name}")).send();
    problem(delete("m100").await.unwrap(), StatusCode::CONFLICT).await;
    problem(delete("nope").await.unwrap(), StatusCode::NOT_FOUND).await;
    assert!(replica.get("heavy").is_some());
    assert_eq!(
        delete("heavy").await.unwrap().status(),
        StatusCode::NO_CONTENT
    );
    problem(
        client
            .get(format!("{base}/v1/vehicles/heavy"))
            .send()
            .await
            .unwrap(),
        StatusCode::NOT_FOUND,
    )
    .await;
    problem(delete("heavy").await.unwrap(), StatusCode::NOT_FOUND).await;
    assert!(!root.join("heavy").exists());
    assert!(
        replica.get("heavy").is_none(),
        "the other replica forgets it"
    );
    assert_eq!(replica.names(), ["m100"]);
    server.stop().await.unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

/// A fitted package moves in with one rename and is served at once; a second of the same name
/// is refused, the first untouched.
#[test]
fn a_fitted_package_is_installed_once() {
    use flightrisk::vehicle_upload::{InstallError, install, staging_dir};
    let root = temp("install");
    let catalog = VehicleCatalog::load(&root, liu()).unwrap();
    let staging = staging_dir(&catalog, "quad").unwrap();
    assert!(
        staging
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(".fitting-quad-")
    );
    package_of_the_m100(
        staging.parent().unwrap(),
        staging.file_name().unwrap().to_str().unwrap(),
        |m| {
            m["name"] = json!("quad");
        },
    );
    let v = install(&staging, &catalog, "quad").unwrap();
    assert_eq!(v.dir.as_deref(), Some(root.join("quad").as_path()));
    assert!(!staging.exists() && catalog.get("quad").is_some());
    package_of_the_m100(
        staging.parent().unwrap(),
        staging.file_name().unwrap().to_str().unwrap(),
        |m| {
            m["name"] = json!("quad");
            m["title"] = json!("the second");
        },
    );
    assert!(
        matches!(install(&staging, &catalog, "quad"), Err(InstallError::Exists(n)) if n == "quad")
    );
    assert_ne!(catalog.get("quad").unwrap().manifest.title, "the second");
    std::fs::remove_dir_all(&root).unwrap();
}
