//! The HTTP service end to end: a real server on a loopback port, a real HTTP client, a fresh
//! SQLite file per test. Routes fly in uniform wind unless a test needs the hawkins site.

use crate::common;

use common::LIVENESS_S;

use flightrisk::api;
use flightrisk::assess::AssessContext;
use flightrisk::config::ServerConfig;
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::sync::Arc;
use std::time::{Duration, Instant};

pub(crate) use common::app::App;

/// The shipped model on the shipped sites.
fn context(config: &ServerConfig) -> (AssessContext, Value) {
    common::shipped_context(config, common::shipped_sites())
}

/// A short out-and-back in a uniform wind; `runs` sets the cost.
pub(crate) fn request(runs: u64, seed: u64) -> Value {
    json!({
        "routes": [{
            "id": "test",
            "waypoints": [
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 20.0},
                {"east_m": 200.0, "north_m": 0.0, "alt_m": 20.0, "hover_s": 2.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 20.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0}
            ],
            "wind": {"direction_from_deg": {"mean": 270.0, "std": 20.0},
                     "speed_mps": {"mean": 4.0, "std": 1.0}},
            "runs": runs,
            "seed": seed
        }]
    })
}

/// A request long enough to be caught running (several seconds of Monte Carlo).
/// Work that outlasts any test on any machine (100,000 runs of a 3 km out-and-back): it is
/// cancelled or interrupted, never awaited, so a check on it holds however fast the machine.
pub(crate) fn endless_request() -> Value {
    let mut r = request(100_000, 3);
    r["routes"][0]["waypoints"][2]["east_m"] = json!(1500.0);
    r
}

fn without_timing(mut v: Value) -> Value {
    for r in v["routes"].as_array_mut().unwrap() {
        r.as_object_mut().unwrap().remove("timing");
    }
    v
}

pub(crate) async fn problem(resp: reqwest::Response, status: StatusCode) -> Value {
    assert_eq!(resp.status(), status);
    assert_eq!(
        resp.headers()["content-type"],
        "application/problem+json",
        "problems are RFC 9457"
    );
    let p: Value = resp.json().await.unwrap();
    assert_eq!(p["status"], status.as_u16());
    assert!(p["type"].as_str().unwrap().starts_with("https://"));
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn assessment_happy_path_with_request_ids() {
    let app = App::start(ServerConfig::default(), None).await;
    let resp = app
        .client
        .post(format!("{}/v1/assessments", app.base))
        .header("x-request-id", "dispatch-42")
        .json(&request(64, 1))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    assert_eq!(resp.headers()["x-request-id"], "dispatch-42");
    let body: Value = resp.json().await.unwrap();
    let r = &body["routes"][0];
    assert_eq!(r["runs"], 64);
    assert_eq!(r["model"]["name"], "s-tcn");
    let mean = r["energy_kj"]["mean"].as_f64().unwrap();
    assert!((5.0..100.0).contains(&mean), "{mean} kJ for 600 m");
    let cvar = r["risk"]["cvar"].as_f64().unwrap();
    assert!(cvar >= r["risk"]["var"].as_f64().unwrap());
    // Without an id, the server makes one.
    let resp = app.get("/v1/sites").await;
    assert!(!resp.headers()["x-request-id"].is_empty());
    let models: Value = app.get("/v1/models").await.json().await.unwrap();
    assert_eq!(models[0]["manifest"]["name"], "s-tcn");
    assert!(models[0]["runtime"].as_str().unwrap().len() > 2);
    app.stop().await;
}

/// The catalogue answers conditional GETs: a strong ETag and `no-cache`, 304 with no body to an
/// `If-None-Match` naming it (a list, or weak), 200 to another tag; bodies are gzip or br as
/// asked, each decoding to the identity body, with its own tag; jobs carry no tag.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_catalogue_is_cached_conditionally_and_compressed() {
    use std::io::Read;
    let app = App::start(ServerConfig::default(), None).await;
    let get = |path: &str, headers: &[(&str, &str)]| {
        let mut req = app.client.get(format!("{}{path}", app.base));
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        req.send()
    };
    for path in [
        "/v1/sites",
        "/v1/models",
        "/v1/vehicles",
        "/v1/vehicles/m100",
        "/openapi.json",
    ] {
        let first = get(path, &[]).await.unwrap();
        assert_eq!(first.status(), StatusCode::OK, "{path}");
        assert_eq!(first.headers()["cache-control"], "no-cache", "{path}");
        let tag = first.headers()["etag"].to_str().unwrap().to_string();
        assert!(tag.starts_with('"') && tag.len() == 34, "{path}: {tag}");
        let body = first.bytes().await.unwrap();
        let again = get(path, &[("if-none-match", &tag)]).await.unwrap();
        assert_eq!(again.status(), StatusCode::NOT_MODIFIED, "{path}");
        assert_eq!(again.headers()["etag"], tag.as_str());
        assert!(again.bytes().await.unwrap().is_empty());
        let listed = format!("\"stale\", W/{tag}");
        let weak = get(path, &[("if-none-match", &listed)]).await.unwrap();
        assert_eq!(weak.status(), StatusCode::NOT_MODIFIED, "{path}");
        let other = get(path, &[("if-none-match", "\"stale\"")]).await.unwrap();
        assert_eq!(other.status(), StatusCode::OK, "{path}");
        assert_eq!(other.bytes().await.unwrap(), body, "{path}");

        let gz = get(path, &[("accept-encoding", "gzip")]).await.unwrap();
        assert_eq!(gz.headers()["content-encoding"], "gzip", "{path}");
        let gz_tag = gz.headers()["etag"].to_str().unwrap().to_string();
        assert_ne!(gz_tag, tag, "{path}: an encoding is its own representation");
        let packed = gz.bytes().await.unwrap();
        assert!(packed.len() < body.len(), "{path}");
        let mut plain = Vec::new();
        flate2::read::GzDecoder::new(&packed[..])
            .read_to_end(&mut plain)
            .unwrap();
        assert_eq!(plain, body, "{path}");
        let br = get(path, &[("accept-encoding", "br")]).await.unwrap();
        assert_eq!(br.headers()["content-encoding"], "br", "{path}");
        let packed = br.bytes().await.unwrap();
        let mut plain = Vec::new();
        brotli::Decompressor::new(&packed[..], 4096)
            .read_to_end(&mut plain)
            .unwrap();
        assert_eq!(plain, body, "{path}");
        let gz_again = get(
            path,
            &[("accept-encoding", "gzip"), ("if-none-match", &gz_tag)],
        )
        .await
        .unwrap();
        assert_eq!(gz_again.status(), StatusCode::NOT_MODIFIED, "{path}");
    }
    let jobs = get("/v1/jobs", &[]).await.unwrap();
    assert_eq!(jobs.status(), StatusCode::OK);
    assert!(jobs.headers().get("etag").is_none());
    app.stop().await;
}

/// The registry lists the Matrice 100 with its envelope and figures; an unknown vehicle is a
/// 404 there and a 422 naming `vehicle.name` in a route.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_vehicle_registry_lists_the_m100_and_routes_name_it() {
    let app = App::start(ServerConfig::default(), None).await;
    let list: Value = app.get("/v1/vehicles").await.json().await.unwrap();
    assert_eq!(list.as_array().unwrap().len(), 1, "{list}");
    let m100: Value = app.get("/v1/vehicles/m100").await.json().await.unwrap();
    assert_eq!(m100, list[0]);
    assert_eq!(m100["title"], "DJI Matrice 100");
    assert_eq!(m100["airframe"]["mass_kg"], 3.71);
    assert_eq!(m100["envelope"]["payload_kg"], json!([0.0, 0.5]));
    assert_eq!(m100["envelope"]["commanded_speed_mps"], json!([4.0, 12.0]));
    assert_eq!(m100["energy_models"][0]["name"], "s-tcn");
    assert!(
        m100["energy_models"][0]["metrics"]["test"]["mape_percent"]
            .as_f64()
            .unwrap()
            < 10.0
    );
    let missing = app.get("/v1/vehicles/m200").await;
    assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    assert_eq!(
        missing.headers()["content-type"],
        "application/problem+json"
    );

    let mut named = request(16, 1);
    named["routes"][0]["vehicle"] = json!({"name": "m100"});
    let ok = app.post("/v1/assessments", &named).await;
    assert_eq!(ok.status(), StatusCode::OK);
    named["routes"][0]["vehicle"] = json!({"name": "m200"});
    let resp = app.post("/v1/assessments", &named).await;
    assert_eq!(resp.status(), StatusCode::UNPROCESSABLE_ENTITY);
    let problem: Value = resp.json().await.unwrap();
    let fields: Vec<&str> = problem["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["field"].as_str().unwrap())
        .collect();
    assert_eq!(fields, ["routes[0].vehicle.name"], "{problem}");
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_kind_of_bad_input_gets_a_problem_naming_the_field() {
    let config = ServerConfig {
        sync_max_runs: 1000,
        sync_max_flight_hours: 5.0,
        job_max_flight_hours: 1000.0,
        max_runs_per_route: 5000,
        max_body_bytes: 64 * 1024,
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let with = |path: &str, v: Value| {
        let mut r = request(10, 1);
        let mut cur = &mut r;
        let parts: Vec<&str> = path.split('.').collect();
        for p in &parts[..parts.len() - 1] {
            cur = match p.parse::<usize>() {
                Ok(i) => &mut cur[i],
                Err(_) => &mut cur[*p],
            };
        }
        cur[parts[parts.len() - 1]] = v;
        r
    };
    let cases: Vec<(Value, StatusCode, &str)> = vec![
        (
            json!({"routes": []}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes",
        ),
        (
            with("routes.0.runs", json!(0)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].runs",
        ),
        (
            with("routes.0.runs", json!(6000)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].runs",
        ),
        (
            with("routes.0.runs", json!(-1)),
            StatusCode::BAD_REQUEST,
            "routes[0].runs",
        ),
        (
            with("routes.0.runs", json!("many")),
            StatusCode::BAD_REQUEST,
            "routes[0].runs",
        ),
        // An absurd number is named in %g form (1e300), not in 301 digits.
        (
            with("routes.0.cruise_airspeed_mps", json!(1e300)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].cruise_airspeed_mps",
        ),
        // An empty key is named in brackets, not left as a trailing dot.
        (
            with("routes.0.", json!(1)),
            StatusCode::BAD_REQUEST,
            "routes[0][\"\"]",
        ),
        (
            with(
                "routes.0.runs",
                json!({"target_cvar_halfwidth": 0.01, "max": 6000}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].runs.max",
        ),
        (
            with(
                "routes.0.runs",
                json!({"target_cvar_halfwidth": -0.01, "max": 500}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].runs.target_cvar_halfwidth",
        ),
        (
            with(
                "routes.0.runs",
                json!({"target_cvar_halfwidth": 0.01, "max": 500, "min": 600}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].runs.min",
        ),
        (
            with("routes.0.runs", json!({"target_cvar_halfwidth": 0.01})),
            StatusCode::BAD_REQUEST,
            "routes[0].runs",
        ),
        (
            with("routes.0.battery", json!({"usable_energy_kj": -5.0})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].battery.usable_energy_kj",
        ),
        (
            with(
                "routes.0.battery",
                json!({"usable_energy_kj": 300.0, "capacity_wh": 100.0, "state_of_charge": 0.9}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].battery",
        ),
        (
            with("routes.0.battery", json!({})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].battery",
        ),
        (
            with("routes.0.battery", json!({"capacity_wh": 100.0})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].battery.state_of_charge",
        ),
        (
            with(
                "routes.0.battery",
                json!({"capacity_wh": 100.0, "state_of_charge": 1.5}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].battery.state_of_charge",
        ),
        (
            with(
                "routes.0.battery",
                json!({"capacity_wh": 1e9, "state_of_charge": 0.5}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].battery.capacity_wh",
        ),
        (
            with(
                "routes.0.battery",
                json!({"capacity_wh": 100.0, "state_of_charge": 0.5, "usable_share": 0.0}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].battery.usable_share",
        ),
        (
            with(
                "routes.0.waypoints",
                json!([{"east_m": 0.0, "north_m": 0.0, "alt_m": 5.0}]),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].waypoints",
        ),
        (
            with("routes.0.waypoints.1.alt_m", json!(1e308 * 10.0)),
            StatusCode::BAD_REQUEST,
            "routes[0].waypoints[1].alt_m",
        ),
        (
            with("routes.0.risk", json!({"nu": 1.5})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].risk.nu",
        ),
        (
            with("routes.0.site", json!("atlantis")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].site",
        ),
        (
            with("routes.0.rnus", json!(5)),
            StatusCode::BAD_REQUEST,
            "routes[0]",
        ),
        (
            with("routes.0.cruise_airspeed_mps", json!(0.0)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].cruise_airspeed_mps",
        ),
        // Found by fuzzing: accepted, then every risk was infinite and the answer a 500.
        (
            with("routes.0.risk", json!({"gamma_kj": 1e6})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].risk.gamma_kj",
        ),
        // Accepted and meaningless: a reserve above the battery, a battery of 1e308 kJ.
        (
            with("routes.0.risk", json!({"lambda_kj": 1000.0})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].risk.lambda_kj",
        ),
        (
            with("routes.0.battery", json!({"usable_energy_kj": 1e308})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].battery.usable_energy_kj",
        ),
        (
            with(
                "routes.0.wind.direction_from_deg",
                json!({"mean": 1e308, "std": 10.0}),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
            "routes[0].wind",
        ),
    ];
    for (body, status, field) in cases {
        let p = problem(app.post("/v1/assessments", &body).await, status).await;
        let fields: Vec<&str> = p["errors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["field"].as_str().unwrap())
            .collect();
        assert!(
            fields.iter().any(|f| f.starts_with(field)),
            "{body}: expected a field starting with {field}, got {p}"
        );
        let text = p.to_string();
        assert!(
            !["u64", "f64", "usize", "Dto", "struct "]
                .iter()
                .any(|rust| text.contains(rust)),
            "{body}: the answer names Rust types: {p}"
        );
        let longest_number = text
            .split(|c: char| !c.is_ascii_digit())
            .map(str::len)
            .max()
            .unwrap_or(0);
        assert!(
            longest_number <= 21,
            "{body}: a number written out in full: {p}"
        );
    }
    // One run longer than max_run_hours (4 h of hovers): refused, naming the waypoints, on
    // both endpoints.
    let mut long_run = request(10, 1);
    for w in long_run["routes"][0]["waypoints"].as_array_mut().unwrap() {
        w["hover_s"] = json!(3600.0);
    }
    for path in ["/v1/assessments", "/v1/assessment-jobs"] {
        let p = problem(
            app.post(path, &long_run).await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        assert_eq!(p["errors"][0]["field"], "routes[0].waypoints", "{p}");
    }
    // A job has a budget too (runs x route duration): 5000 runs of a 0.4 h route is 2000 h
    // against the 1000 h configured here.
    let mut big_job = request(5000, 1);
    big_job["routes"][0]["waypoints"][2]["hover_s"] = json!(1400.0);
    let p = problem(
        app.post("/v1/assessment-jobs", &big_job).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "routes", "{p}");
    // OpenAPI's integer is any number without a fraction: 10.0 runs are 10 runs.
    let mut float_runs = request(10, 1);
    float_runs["routes"][0]["runs"] = json!(10.0);
    float_runs["routes"][0]["seed"] = json!(1.0);
    let resp = app.post("/v1/assessments", &float_runs).await;
    assert_eq!(resp.status(), StatusCode::OK);
    let body: Value = resp.json().await.unwrap();
    assert_eq!(body["routes"][0]["runs"], 10);
    let mut half_run = request(10, 1);
    half_run["routes"][0]["runs"] = json!(10.5);
    let p = problem(
        app.post("/v1/assessments", &half_run).await,
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "routes[0].runs", "{p}");
    // Larger than the synchronous budget: pointed to the job endpoint.
    let p = problem(
        app.post("/v1/assessments", &request(2000, 1)).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("/v1/assessment-jobs")
    );
    // A mission with an item the route cannot say (a jump): the item and its command.
    let mut gimbal = request(10, 1);
    gimbal["routes"][0]
        .as_object_mut()
        .unwrap()
        .remove("waypoints");
    gimbal["routes"][0]["mission"] = json!({"format": "qgc_wpl", "content":
        include_str!("../data/missions/ardupilot-nav-delay.txt").replacen("\t93\t", "\t177\t", 1)});
    let p = problem(
        app.post("/v1/assessments", &gimbal).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(
        p["errors"][0]["field"]
            .as_str()
            .unwrap()
            .starts_with("routes[0].mission.items["),
        "{p}"
    );
    assert!(
        p["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("DO_JUMP"),
        "{p}"
    );
    // What-if limits: each bad form names its field.
    let with_limits = |decision: Value, limits: Value, wind: Option<Value>| {
        let mut r = request(10, 1);
        r["routes"][0]["decision"] = decision;
        r["routes"][0]["limits"] = limits;
        if let Some(w) = wind {
            r["routes"][0]["wind"] = w;
        }
        r
    };
    let rule = json!({"risk_limit": 0.5});
    let mixture = json!({"mixture": [
        {"weight": 1.0, "direction_from_deg": {"mean": 270.0}, "speed_mps": {"mean": 4.0}}]});
    for (body, field) in [
        (
            with_limits(Value::Null, json!({"payload_kg": {}}), None),
            "routes[0].limits",
        ),
        (
            with_limits(rule.clone(), json!({}), None),
            "routes[0].limits",
        ),
        (
            with_limits(rule.clone(), json!({"payload_kg": {"max": 10.0}}), None),
            "routes[0].limits.payload_kg.max",
        ),
        (
            with_limits(rule.clone(), json!({"wind_speed_mps": {"max": 3.0}}), None),
            "routes[0].limits.wind_speed_mps.max",
        ),
        (
            with_limits(
                rule.clone(),
                json!({"wind_speed_mps": {"tolerance": 0.0}}),
                None,
            ),
            "routes[0].limits.wind_speed_mps.tolerance",
        ),
        (
            with_limits(rule.clone(), json!({"wind_speed_mps": {}}), Some(mixture)),
            "routes[0].limits.wind_speed_mps",
        ),
    ] {
        let p = problem(
            app.post("/v1/assessments", &body).await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        assert_eq!(p["errors"][0]["field"], field, "{p}");
    }
    // The searches count in the budget: 100 runs, and at most 8 + 9 evaluations of them
    // (bisection's steps over the payload's 1 kg range, the energy model's band, and over the
    // wind's, and 2 secant steps each).
    let mut searches = with_limits(rule, json!({"payload_kg": {}, "wind_speed_mps": {}}), None);
    searches["routes"][0]["runs"] = json!(100);
    let p = problem(
        app.post("/v1/assessments", &searches).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("1800 runs"), "{p}");
    // An adaptive count is budgeted at its maximum, however early it would stop.
    let mut adaptive = request(10, 1);
    adaptive["routes"][0]["runs"] = json!({"target_cvar_halfwidth": 10.0, "max": 2000, "min": 10});
    let p = problem(
        app.post("/v1/assessments", &adaptive).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("2000 runs"), "{p}");
    // Syntax error, wrong media type, oversized body, unknown path, wrong method.
    let resp = app
        .client
        .post(format!("{}/v1/assessments", app.base))
        .header("content-type", "application/json")
        .body("{\"routes\": [")
        .send()
        .await
        .unwrap();
    problem(resp, StatusCode::BAD_REQUEST).await;
    // Strict JSON: trailing data and positional (array) bodies are refused.
    let valid = serde_json::to_string(&request(10, 1)).unwrap();
    let routes = serde_json::to_string(&request(10, 1)["routes"]).unwrap();
    for body in [
        format!("{valid}garbage"),
        format!("{valid} {{}}"),
        format!("[{routes}]"),
    ] {
        let resp = app
            .client
            .post(format!("{}/v1/assessments", app.base))
            .header("content-type", "application/json")
            .body(body.clone())
            .send()
            .await
            .unwrap();
        problem(resp, StatusCode::BAD_REQUEST).await;
    }
    // Nested structs as arrays, which serde's derive reads field by field in declaration order
    // (a waypoint as [east, north, lat, lon, alt, hover], a decision as [risk_limit]), are
    // refused naming the field, not flown.
    let mut positional = request(10, 1);
    positional["routes"][0]["waypoints"][1] = json!([0.0, 0.0, null, null, 30.0, 5.0]);
    let p = problem(
        app.post("/v1/assessments", &positional).await,
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "routes[0].waypoints[1]", "{p}");
    assert!(
        p["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("not an array"),
        "{p}"
    );
    let mut positional = request(10, 1);
    positional["routes"][0]["decision"] = json!([0.5]);
    let p = problem(
        app.post("/v1/assessments", &positional).await,
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "routes[0].decision", "{p}");
    let resp = app
        .client
        .post(format!("{}/v1/assessments", app.base))
        .header("content-type", "text/plain")
        .body("{}")
        .send()
        .await
        .unwrap();
    problem(resp, StatusCode::UNSUPPORTED_MEDIA_TYPE).await;
    let mut big = request(10, 1);
    big["routes"][0]["id"] = json!("x".repeat(100 * 1024));
    problem(
        app.post("/v1/assessments", &big).await,
        StatusCode::PAYLOAD_TOO_LARGE,
    )
    .await;
    problem(app.get("/v1/nothing").await, StatusCode::NOT_FOUND).await;
    // A job path that does not decode is a problem too (it was axum's text/plain).
    problem(app.get("/v1/jobs/%ff").await, StatusCode::NOT_FOUND).await;
    problem(
        app.delete("/v1/sites").await,
        StatusCode::METHOD_NOT_ALLOWED,
    )
    .await;
    problem(app.get("/v1/jobs/unknown").await, StatusCode::NOT_FOUND).await;
    problem(
        app.get("/v1/jobs?limit=0").await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_keys_guard_everything_but_probes_and_docs() {
    let config = ServerConfig {
        api_keys: vec!["s3cret".into()],
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let resp = app.get("/v1/sites").await;
    assert_eq!(resp.headers()["www-authenticate"], "Bearer");
    problem(resp, StatusCode::UNAUTHORIZED).await;
    let wrong = app
        .client
        .get(format!("{}/v1/sites", app.base))
        .bearer_auth("s3cre")
        .send()
        .await
        .unwrap();
    problem(wrong, StatusCode::UNAUTHORIZED).await;
    let right = app
        .client
        .get(format!("{}/v1/sites", app.base))
        .bearer_auth("s3cret")
        .send()
        .await
        .unwrap();
    assert_eq!(right.status(), StatusCode::OK);
    // The scheme is case-insensitive (RFC 9110).
    let lower = app
        .client
        .get(format!("{}/v1/sites", app.base))
        .header("authorization", "bearer s3cret")
        .send()
        .await
        .unwrap();
    assert_eq!(lower.status(), StatusCode::OK);
    problem(
        app.post("/v1/assessments", &request(10, 1)).await,
        StatusCode::UNAUTHORIZED,
    )
    .await;
    problem(app.get("/metrics").await, StatusCode::UNAUTHORIZED).await;
    for open in ["/healthz", "/readyz", "/openapi.json", "/docs/"] {
        assert_eq!(app.get(open).await.status(), StatusCode::OK, "{open}");
    }
    app.stop().await;
}

/// Each key sees its tenant's jobs alone: another tenant's job is a 404 to read, to fetch the
/// result of and to dismiss (and stays as it was), and is not in its listing; an equal
/// Idempotency-Key from two tenants makes two jobs. A key without a tenant is a tenant of its
/// own; an admin key lists and reads every job.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_sees_its_tenants_jobs_alone() {
    let config = ServerConfig {
        api_keys: vec![
            "key-a1 acme".into(),
            "key-a2 acme".into(),
            "key-b bolt".into(),
            "key-lone".into(),
            "key-root ops admin".into(),
        ],
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let call = |method: reqwest::Method, path: &str, key: &str| {
        app.client
            .request(method, format!("{}{path}", app.base))
            .bearer_auth(key)
    };
    let submit = async |key: &str, idempotency: &str| {
        let resp = call(reqwest::Method::POST, "/v1/assessment-jobs", key)
            .header("idempotency-key", idempotency)
            .json(&request(16, 3))
            .send()
            .await
            .unwrap();
        assert_eq!(resp.status(), StatusCode::ACCEPTED, "{key}");
        resp.json::<Value>().await.unwrap()["id"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let acme = submit("key-a1", "same").await;
    let bolt = submit("key-b", "same").await;
    assert_ne!(acme, bolt, "one key from two tenants is two jobs");
    let lone = submit("key-lone", "other").await;
    let ids = async |key: &str| -> Vec<String> {
        let list: Value = call(reqwest::Method::GET, "/v1/jobs?limit=100", key)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        assert_eq!(
            list["total"],
            list["jobs"].as_array().unwrap().len(),
            "{list}"
        );
        list["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j["id"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(ids("key-a1").await, [acme.as_str()]);
    assert_eq!(
        ids("key-a2").await,
        [acme.as_str()],
        "a tenant's keys share its jobs"
    );
    assert_eq!(ids("key-b").await, [bolt.as_str()]);
    assert_eq!(ids("key-lone").await, [lone.as_str()]);
    let mut all = ids("key-root").await;
    all.sort();
    let mut want = vec![acme.clone(), bolt.clone(), lone.clone()];
    want.sort();
    assert_eq!(all, want, "the admin key lists every job");

    for path in [
        format!("/v1/jobs/{acme}"),
        format!("/v1/jobs/{acme}/result"),
    ] {
        let resp = call(reqwest::Method::GET, &path, "key-b")
            .send()
            .await
            .unwrap();
        let p = problem(resp, StatusCode::NOT_FOUND).await;
        assert_eq!(
            p["detail"],
            format!("no job '{acme}'"),
            "as if it did not exist: {p}"
        );
    }
    let resp = call(
        reqwest::Method::DELETE,
        &format!("/v1/jobs/{acme}"),
        "key-lone",
    )
    .send()
    .await
    .unwrap();
    problem(resp, StatusCode::NOT_FOUND).await;
    let own: Value = call(reqwest::Method::GET, &format!("/v1/jobs/{acme}"), "key-a2")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_ne!(
        own["status"], "dismissed",
        "another tenant's DELETE left it: {own}"
    );
    let admin = call(
        reqwest::Method::GET,
        &format!("/v1/jobs/{bolt}"),
        "key-root",
    )
    .send()
    .await
    .unwrap();
    assert_eq!(admin.status(), StatusCode::OK);
    let dismissed: Value = call(
        reqwest::Method::DELETE,
        &format!("/v1/jobs/{bolt}"),
        "key-b",
    )
    .send()
    .await
    .unwrap()
    .json()
    .await
    .unwrap();
    assert_eq!(dismissed["status"], "dismissed");
    // The catalogue is every tenant's: only an admin key deletes from it.
    let resp = call(reqwest::Method::DELETE, "/v1/vehicles/nope", "key-a1")
        .send()
        .await
        .unwrap();
    problem(resp, StatusCode::FORBIDDEN).await;
    let resp = call(reqwest::Method::DELETE, "/v1/vehicles/nope", "key-root")
        .send()
        .await
        .unwrap();
    problem(resp, StatusCode::NOT_FOUND).await;
    app.stop().await;
}

/// A synchronous request whose estimate (its budget of simulated flight at the cost measured on
/// this server) would not finish in time is refused before any work, pointing to the jobs; the
/// same body as a job is accepted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_that_cannot_finish_in_time_is_sent_to_the_jobs() {
    // A timeout no computing fits: every estimate exceeds it.
    let config = ServerConfig {
        request_timeout_s: 1e-9,
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let p = problem(
        app.post("/v1/assessments", &request(10, 1)).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    let detail = p["detail"].as_str().unwrap();
    assert!(
        detail.contains("per simulated flight-second, measured here")
            && detail.contains("/v1/assessment-jobs"),
        "{p}"
    );
    let job = app.post("/v1/assessment-jobs", &request(10, 1)).await;
    assert_eq!(job.status(), StatusCode::ACCEPTED);
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn saturation_answers_429_with_retry_after() {
    // Budgets and a timeout the endless request fits: it is admitted, and holds its slot.
    let config = ServerConfig {
        max_concurrent_sync: 1,
        sync_max_runs: 1_000_000,
        sync_max_flight_hours: 1e9,
        request_timeout_s: 1e9,
        max_queued_jobs: 1,
        ..Default::default()
    };
    let app = Arc::new(App::start(config, None).await);
    // Synchronous: a request that holds the one slot for as long as its client waits.
    let holder = {
        let app = app.clone();
        tokio::spawn(async move { app.post("/v1/assessments", &endless_request()).await })
    };
    app.wait_for_metric("flightrisk_sync_assessments_in_flight 1")
        .await;
    for _ in 0..3 {
        let resp = app.post("/v1/assessments", &request(10, 1)).await;
        assert_eq!(resp.headers()["retry-after"], "1");
        problem(resp, StatusCode::TOO_MANY_REQUESTS).await;
    }
    // A client that goes away frees its slot: the next request is answered.
    holder.abort();
    app.wait_for_metric("flightrisk_sync_assessments_in_flight 0")
        .await;
    assert_eq!(
        app.post("/v1/assessments", &request(10, 1)).await.status(),
        StatusCode::OK
    );
    // Jobs: one runs, one waits, the third finds the queue full.
    let first: Value = app
        .post("/v1/assessment-jobs", &endless_request())
        .await
        .json()
        .await
        .unwrap();
    let first_id = first["id"].as_str().unwrap();
    assert_eq!(
        app.wait_for(first_id, |s| s != "accepted", LIVENESS_S)
            .await["status"],
        "running"
    );
    let second = app.post("/v1/assessment-jobs", &request(10, 1)).await;
    assert_eq!(second.status(), StatusCode::ACCEPTED);
    let third = app.post("/v1/assessment-jobs", &request(10, 1)).await;
    assert!(third.headers().contains_key("retry-after"));
    problem(third, StatusCode::TOO_MANY_REQUESTS).await;
    app.wait_for_metric("flightrisk_job_queue_depth{kind=\"assessment\"} 1")
        .await;
    let metrics = app.get("/metrics").await.text().await.unwrap();
    assert!(metrics.contains("flightrisk_http_requests_total"));
    let second: Value = second.json().await.unwrap();
    for id in [&first["id"], &second["id"]] {
        app.delete(&format!("/v1/jobs/{}", id.as_str().unwrap()))
            .await;
    }
    Arc::try_unwrap(app).ok().unwrap().stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_lifecycle_idempotency_cancel_and_paging() {
    let app = App::start(ServerConfig::default(), None).await;
    let body = request(96, 5);
    let resp = app.post_job_with_key(&body, "order-1").await;
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    let location = resp.headers()["location"].to_str().unwrap().to_string();
    let job: Value = resp.json().await.unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(location, format!("/v1/jobs/{id}"));
    // A retry with the same key and body is the same job; another body is refused.
    let retry = app.post_job_with_key(&body, "order-1").await;
    assert_eq!(retry.status(), StatusCode::OK);
    assert_eq!(retry.json::<Value>().await.unwrap()["id"], id.as_str());
    let other = app.post_job_with_key(&request(97, 5), "order-1").await;
    problem(other, StatusCode::UNPROCESSABLE_ENTITY).await;
    let done = app.wait_for(&id, |s| s == "successful", LIVENESS_S).await;
    assert_eq!(done["status"], "successful", "{done}");
    assert_eq!(done["progress"], 1.0);
    for t in ["created_at", "started_at", "finished_at"] {
        let ts = done[t].as_str().unwrap();
        assert!(
            ts.ends_with('Z') && humantime::parse_rfc3339(ts).is_ok(),
            "{t}: {ts}"
        );
    }
    // The job's result is exactly what the synchronous endpoint answers (seeded runs).
    let from_job: Value = app
        .get(&format!("/v1/jobs/{id}/result"))
        .await
        .json()
        .await
        .unwrap();
    let direct: Value = app
        .post("/v1/assessments", &body)
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(without_timing(from_job), without_timing(direct));
    let finished_at = done["finished_at"].clone();
    // Cancel a running job.
    let long: Value = app
        .post("/v1/assessment-jobs", &endless_request())
        .await
        .json()
        .await
        .unwrap();
    let long_id = long["id"].as_str().unwrap().to_string();
    let running = app.wait_for(&long_id, |s| s == "running", LIVENESS_S).await;
    assert_eq!(running["status"], "running");
    let cancelled = app.delete(&format!("/v1/jobs/{long_id}")).await;
    assert_eq!(cancelled.status(), StatusCode::OK);
    assert_eq!(
        cancelled.json::<Value>().await.unwrap()["status"],
        "dismissed"
    );
    problem(
        app.get(&format!("/v1/jobs/{long_id}/result")).await,
        StatusCode::CONFLICT,
    )
    .await;
    // The worker is free again: a new job completes.
    let next: Value = app
        .post("/v1/assessment-jobs", &request(32, 1))
        .await
        .json()
        .await
        .unwrap();
    let next_done = app
        .wait_for(
            next["id"].as_str().unwrap(),
            |s| s == "successful",
            LIVENESS_S,
        )
        .await;
    assert_eq!(next_done["status"], "successful");
    // Paging, newest first.
    let page: Value = app.get("/v1/jobs?limit=2").await.json().await.unwrap();
    assert_eq!(page["total"], 3);
    assert_eq!(page["jobs"].as_array().unwrap().len(), 2);
    assert_eq!(page["jobs"][0]["id"], next["id"]);
    assert_eq!(page["next"], "/v1/jobs?limit=2&offset=2");
    // Filters: the dismissed job alone; the successful ones, with the filter kept in `next`.
    let dismissed: Value = app
        .get("/v1/jobs?status=dismissed")
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(dismissed["total"], 1);
    assert_eq!(dismissed["jobs"][0]["id"], long_id.as_str());
    let done: Value = app
        .get("/v1/jobs?kind=assessment&status=successful&limit=1")
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(done["total"], 2);
    assert_eq!(
        done["next"],
        "/v1/jobs?limit=1&offset=1&kind=assessment&status=successful"
    );
    let sweeps: Value = app.get("/v1/jobs?kind=sweep").await.json().await.unwrap();
    assert_eq!(sweeps["total"], 0);
    problem(
        app.get("/v1/jobs?kind=teleport").await,
        StatusCode::BAD_REQUEST,
    )
    .await;
    // Dismissing a finished job drops its result (OGC API - Processes); again, the same.
    let dismissed = app.delete(&format!("/v1/jobs/{id}")).await;
    assert_eq!(dismissed.status(), StatusCode::OK);
    let dismissed: Value = dismissed.json().await.unwrap();
    assert_eq!(dismissed["status"], "dismissed");
    assert_eq!(dismissed["finished_at"], finished_at);
    problem(
        app.get(&format!("/v1/jobs/{id}/result")).await,
        StatusCode::CONFLICT,
    )
    .await;
    let again: Value = app
        .delete(&format!("/v1/jobs/{id}"))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(again, dismissed);
    // Job durations and outcomes are metrics.
    let metrics = app.get("/metrics").await.text().await.unwrap();
    for series in [
        "flightrisk_job_outcomes_total{kind=\"assessment\",outcome=\"successful\"}",
        "flightrisk_job_seconds_count{kind=\"assessment\",outcome=\"successful\"}",
        "flightrisk_job_attempt_count{kind=\"assessment\"}",
    ] {
        assert!(metrics.contains(series), "{series} missing from /metrics");
    }
    // Every family has its HELP text (promtool requires it), and job durations have buckets
    // for hour-long jobs.
    let families: Vec<&str> = metrics
        .lines()
        .filter_map(|l| l.strip_prefix("# TYPE "))
        .filter_map(|l| l.split(' ').next())
        .collect();
    assert!(families.len() >= 5, "{metrics}");
    for family in families {
        assert!(
            metrics.contains(&format!("# HELP {family} ")),
            "{family} has no HELP"
        );
    }
    assert!(
        metrics.contains(
            "flightrisk_job_seconds_bucket{kind=\"assessment\",outcome=\"successful\",le=\"3600\"}"
        ),
        "{metrics}"
    );
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_survive_shutdown_and_crash() {
    // Graceful shutdown mid-run: the job goes back to the queue and the next process runs it.
    let app = App::start(ServerConfig::default(), None).await;
    let job: Value = app
        .post("/v1/assessment-jobs", &endless_request())
        .await
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(
        app.wait_for(&id, |s| s == "running", LIVENESS_S).await["status"],
        "running"
    );
    // The stop interrupts the job even when it lands between the job's claim and its
    // registration (such a job once ran to its end first; this one would not end).
    let db = tokio::time::timeout(Duration::from_secs(LIVENESS_S), app.stop())
        .await
        .expect("the stop waited for the running job");
    let app = App::start(ServerConfig::default(), Some(db)).await;
    let resumed = app
        .wait_for_job(
            &id,
            |j| j["status"] == "running" && j["progress"].as_f64() > Some(0.0),
            LIVENESS_S,
        )
        .await;
    assert_eq!(resumed["status"], "running", "{resumed}");
    assert_eq!(resumed["attempts"], 2, "{resumed}");
    assert_eq!(
        app.delete(&format!("/v1/jobs/{id}")).await.status(),
        StatusCode::OK
    );
    let db = app.stop().await;
    // A crash leaves a job marked running under a lease nobody renews; once it runs out, the
    // next start takes the job over and finishes it.
    {
        let mut store = flightrisk::store::SqliteStore::open(&db).unwrap();
        let request = serde_json::to_string(&request(32, 9)).unwrap();
        store
            .insert(&flightrisk::store::NewJob {
                id: "crashed".into(),
                kind: flightrisk::store::JobKind::Assessment,
                request,
                idempotency_key: None,
                tenant: None,
                max_waiting: 10,
                chunks: Vec::new(),
                callback_url: None,
                payload_version: flightrisk::store::PAYLOAD_VERSION,
            })
            .unwrap();
        store
            .claim_next("vanished", -1, flightrisk::store::KindFilter::Any)
            .unwrap()
            .unwrap();
    }
    let app = App::start(ServerConfig::default(), Some(db)).await;
    let done = app
        .wait_for("crashed", |s| s == "successful", LIVENESS_S)
        .await;
    assert_eq!(done["status"], "successful", "{done}");
    let db = app.stop().await;
    let _ = std::fs::remove_file(db);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hawkins_case_study_through_http() {
    if common::data_dir().is_none() {
        return;
    }
    let app = App::start(ServerConfig::default(), None).await;
    let mut body: Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/hawkins-case1.json"
        ))
        .unwrap(),
    )
    .unwrap();
    body["routes"][0]["runs"] = json!(100);
    let out: Value = app
        .post("/v1/assessments", &body)
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(out["routes"][0]["wind_field"], "hawkins");
    let sites: Value = app.get("/v1/sites").await.json().await.unwrap();
    let hawkins = sites
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "hawkins")
        .unwrap();
    assert_eq!(
        hawkins["inlet_directions_from_deg"]
            .as_array()
            .unwrap()
            .len(),
        36
    );
    app.stop().await;
}

/// A campus sweep: goals around the take-off point, `goals` x `runs` Monte Carlo.
fn sweep_request(goals: u64, runs: u64) -> Value {
    json!({
        "site": "campus", "takeoff": {"east_m": -60.0, "north_m": -80.0}, "radius_m": 100.0,
        "goals": goals, "mission": {"cruise_alt_m": 25.0, "band_m": 3.0},
        "wind": {"direction_from_deg": {"mean": 270.0, "std": 20.0}, "speed_mps": {"mean": 4.0, "std": 1.5}},
        "battery": {"usable_energy_kj": 120.0}, "runs_per_goal": runs, "risk_limit": 0.5, "seed": 1
    })
}

/// Path and values of the first place two JSON documents differ (large bodies stay readable).
fn first_difference(a: &Value, b: &Value, at: &str) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<_> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                first_difference(
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                    &format!("{at}.{k}"),
                )
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| first_difference(p, q, &format!("{at}[{i}]"))),
        _ if a == b => None,
        _ => Some(format!("{at}: {a} != {b}")),
    }
}

/// A sweep result with every wall-clock measurement taken out.
fn sweep_without_timing(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("timing");
    for g in v["goals"].as_array_mut().unwrap() {
        g.as_object_mut().unwrap().remove("timing");
    }
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sweep_jobs_answer_json_geojson_and_png() {
    // Two workers: one owns the sweep, the other takes its chunks; either may finish it.
    let config = ServerConfig {
        sweep_max_runs: 100_000,
        job_workers: 2,
        ..Default::default()
    };
    let app = App::start(config.clone(), None).await;
    let body = sweep_request(70, 20);
    let resp = app.post("/v1/sweeps", &body).await;
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    let job: Value = resp.json().await.unwrap();
    assert_eq!(job["kind"], "sweep");
    let id = job["id"].as_str().unwrap().to_string();
    let done = app.wait_for(&id, |s| s == "successful", LIVENESS_S).await;
    assert_eq!(done["status"], "successful", "{done}");
    let result = format!("/v1/jobs/{id}/result");
    let json: Value = app.get(&result).await.json().await.unwrap();
    assert_eq!(json["goals"].as_array().unwrap().len(), 70);
    // The job's answer is the one-piece sweep's (chunks, workers and order do not matter).
    let (ctx, _) = context(&config);
    let req: flightrisk::sweep::SweepRequest = serde_json::from_value(body.clone()).unwrap();
    let direct = flightrisk::sweep::run_sweep(&req, &ctx, &|_, _| {}).unwrap();
    let diff = first_difference(
        &sweep_without_timing(json.clone()),
        &sweep_without_timing(serde_json::to_value(&direct).unwrap()),
        "",
    );
    assert_eq!(diff, None);
    let geo = app.get(&format!("{result}?format=geojson")).await;
    assert_eq!(geo.headers()["content-type"], "application/geo+json");
    let vary = geo.headers()["vary"].to_str().unwrap().to_lowercase();
    assert!(
        vary.contains("accept"),
        "a negotiated result varies on Accept: {vary}"
    );
    let geo: Value = geo.json().await.unwrap();
    assert_eq!(geo["type"], "FeatureCollection");
    assert!(
        geo["features"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f["properties"]["kind"] == "coverage_contour")
    );
    let png = app
        .client
        .get(format!("{}{result}", app.base))
        .header("accept", "image/png")
        .send()
        .await
        .unwrap();
    assert_eq!(png.headers()["content-type"], "image/png");
    assert_eq!(&png.bytes().await.unwrap()[1..4], b"PNG");
    problem(
        app.get(&format!("{result}?format=svg")).await,
        StatusCode::BAD_REQUEST,
    )
    .await;
    // The map's own operations give the same bytes, each one type.
    let map = result.replace("/result", "/map");
    let geo_op = app.get(&format!("{map}.geojson")).await;
    assert_eq!(geo_op.headers()["content-type"], "application/geo+json");
    assert_eq!(geo_op.json::<Value>().await.unwrap(), geo);
    let png_op = app.get(&format!("{map}.png")).await;
    assert_eq!(png_op.headers()["content-type"], "image/png");
    assert_eq!(&png_op.bytes().await.unwrap()[1..4], b"PNG");
    // Assessment results are JSON only.
    let a: Value = app
        .post("/v1/assessment-jobs", &request(16, 1))
        .await
        .json()
        .await
        .unwrap();
    let a_id = a["id"].as_str().unwrap();
    app.wait_for(a_id, |s| s == "successful", LIVENESS_S).await;
    problem(
        app.get(&format!("/v1/jobs/{a_id}/result?format=png")).await,
        StatusCode::NOT_ACCEPTABLE,
    )
    .await;
    problem(
        app.get(&format!("/v1/jobs/{a_id}/map.png")).await,
        StatusCode::NOT_ACCEPTABLE,
    )
    .await;
    // Every result names its kind first.
    let body = app
        .get(&format!("/v1/jobs/{a_id}/result"))
        .await
        .text()
        .await
        .unwrap();
    assert!(
        body.starts_with(r#"{"kind":"assessment","#),
        "{}",
        &body[..80]
    );
    // Bad sweeps are refused before they become jobs, naming the field.
    let mut bad = sweep_request(20, 20);
    bad["radius_m"] = json!(f64::MAX);
    bad["takeoff"] = json!({"east_m": -60.0});
    let p = problem(
        app.post("/v1/sweeps", &bad).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "takeoff", "{p}");
    // The poison sweep (a finite radius of 9e307 m once grew its map without bound and
    // crash-looped the server) is refused, naming the radius.
    // So is the smallest positive radius, whose grid of goals once had no bound (schemathesis
    // found it at the schema's minimum; the process was OOM-killed).
    for radius in [9.5e307, 5e-324] {
        let mut poison = sweep_request(20, 20);
        poison["radius_m"] = json!(radius);
        poison["goal_layout"] = json!("grid");
        let p = problem(
            app.post("/v1/sweeps", &poison).await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        assert_eq!(p["errors"][0]["field"], "radius_m", "{p}");
    }
    let p = problem(
        app.post("/v1/sweeps", &sweep_request(2000, 100)).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "runs_per_goal", "{p}");
    // A running sweep can be cancelled; its remaining chunks are never handed out.
    let big: Value = app
        .post("/v1/sweeps", &sweep_request(400, 200))
        .await
        .json()
        .await
        .unwrap();
    let big_id = big["id"].as_str().unwrap().to_string();
    app.wait_for(&big_id, |s| s == "running", LIVENESS_S).await;
    let cancelled = app.delete(&format!("/v1/jobs/{big_id}")).await;
    assert_eq!(
        cancelled.json::<Value>().await.unwrap()["status"],
        "dismissed"
    );
    let after = app.wait_for(&big_id, |_| true, 0).await;
    assert_eq!(after["status"], "dismissed");
    // What a helper (here the test, as another replica's worker would) asks for is refused.
    let mut helper = flightrisk::store::SqliteStore::open(&app.db).unwrap();
    let claim = helper.claim_chunk(Some(&big_id), "helper", 60_000).unwrap();
    assert!(claim.is_none(), "a dismissed sweep's chunk was handed out");
    drop(helper);
    let db = app.stop().await;
    let store = flightrisk::store::SqliteStore::open(&db).unwrap();
    let p = store.chunk_progress(&big_id).unwrap();
    assert!(p.done_chunks < p.chunks, "{p:?}");
    drop(store);
    let _ = std::fs::remove_file(db);
}

/// Shutdown mid-sweep keeps the finished chunks; the next process runs only the rest. Goal
/// timings are wall-clock measurements, so a goal that was redone would differ from its stored
/// chunk.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sweep_resumes_after_restart_without_redoing_finished_goals() {
    let app = App::start(ServerConfig::default(), None).await;
    let job: Value = app
        .post("/v1/sweeps", &sweep_request(160, 100))
        .await
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    loop {
        let s = app.wait_for(&id, |_| true, 0).await;
        if s["progress"].as_f64().unwrap() >= 0.2 || Instant::now() > deadline {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let db = app.stop().await;
    let (progress, stored) = {
        let store = flightrisk::store::SqliteStore::open(&db).unwrap();
        let p = store.chunk_progress(&id).unwrap();
        let chunks: Vec<Value> = store
            .chunk_results(&id)
            .unwrap()
            .iter()
            .map(|c| serde_json::from_str(c).unwrap())
            .collect();
        (p, chunks)
    };
    assert!(
        progress.done_chunks >= 1 && progress.done_chunks < progress.chunks,
        "stopped between chunks: {progress:?}"
    );
    let app = App::start(ServerConfig::default(), Some(db)).await;
    let done = app.wait_for(&id, |s| s == "successful", LIVENESS_S).await;
    assert_eq!(done["status"], "successful", "{done}");
    assert_eq!(done["attempts"], 2);
    let result: Value = app
        .get(&format!("/v1/jobs/{id}/result"))
        .await
        .json()
        .await
        .unwrap();
    let goals = result["goals"].as_array().unwrap();
    assert_eq!(goals.len(), 160);
    for chunk in &stored {
        for g in chunk.as_array().unwrap() {
            let i = g["index"].as_u64().unwrap() as usize;
            assert_eq!(&goals[i], g, "goal {i} was recomputed");
        }
    }
    let db = app.stop().await;
    let _ = std::fs::remove_file(db);
}

/// The contract's version follows its changes against the last released contract
/// (`openapi/released/flightrisk-VERSION.json`, the highest version there): the same content
/// keeps the version, any change raises it, and a change that breaks clients
/// (`api::contract::breaking_changes`) raises the major.
#[test]
fn the_contract_version_follows_its_changes() {
    use flightrisk::api::contract::{breaking_changes, semver};
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/released");
    let (released_version, released) = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let path = e.unwrap().path();
            let name = path.file_name()?.to_str()?;
            let version = semver(name.strip_prefix("flightrisk-")?.strip_suffix(".json")?)?;
            Some((version, path))
        })
        .max()
        .expect("a released contract");
    let released: Value =
        serde_json::from_str(&std::fs::read_to_string(released).unwrap()).unwrap();
    let current = api::openapi::document();
    let version = semver(current["info"]["version"].as_str().unwrap()).expect("a semver");
    let without_version = |d: &Value| {
        let mut d = d.clone();
        d["info"]["version"] = Value::Null;
        d
    };
    if without_version(&current) == without_version(&released) {
        assert!(
            version >= released_version,
            "{version:?} is below the released {released_version:?}"
        );
        return;
    }
    assert!(
        version > released_version,
        "the contract changed since the released {released_version:?}: raise info.version in src/api/openapi.rs"
    );
    let breaking = breaking_changes(&released, &current);
    assert!(
        breaking.is_empty() || version.0 > released_version.0,
        "these changes break clients of {released_version:?}, so the major must rise: {breaking:#?}"
    );
}

/// The committed contract is the one the code generates (`flightrisk openapi`).
#[test]
fn committed_openapi_matches_the_code() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/flightrisk.json");
    let committed = std::fs::read_to_string(path).unwrap();
    let generated = api::openapi::openapi_json();
    assert!(
        committed == generated,
        "openapi/flightrisk.json is stale: run `cargo run --bin flightrisk -- openapi > openapi/flightrisk.json`"
    );
    let doc: Value = serde_json::from_str(generated).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    // Relative: the docs page's "Try it out" calls the origin it was served from, behind any
    // proxy, host or port.
    assert_eq!(doc["servers"][0]["url"], "/");
    assert_eq!(doc["servers"].as_array().unwrap().len(), 1);
    for p in [
        "/v1/assessments",
        "/v1/assessment-jobs",
        "/v1/sweeps",
        "/v1/jobs/{id}",
        "/v1/sites",
        "/metrics",
    ] {
        assert!(doc["paths"].get(p).is_some(), "{p} missing");
    }
}

/// A sweep failed by a helper (here: the test, holding one chunk under a long lease as a
/// helper would, then failing the job) stops its owner: the owner no longer waits for the
/// chunk for `job_retention_s`, so the single job worker is free for the next job.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sweep_failed_by_a_helper_frees_its_owner() {
    let app = App::start(ServerConfig::default(), None).await;
    let job: Value = app
        .post("/v1/sweeps", &sweep_request(48, 300))
        .await
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(
        app.wait_for(&id, |s| s == "running", LIVENESS_S).await["status"],
        "running"
    );
    let mut helper = flightrisk::store::SqliteStore::open(&app.db).unwrap();
    let claim = helper.claim_chunk(Some(&id), "helper", 3_600_000).unwrap();
    assert!(
        claim.is_some(),
        "the owner took every chunk before the helper could"
    );
    // The owner finishes the other chunks and waits for the helper's.
    let deadline = Instant::now() + Duration::from_secs(LIVENESS_S);
    loop {
        let p = helper.chunk_progress(&id).unwrap();
        if p.done_chunks + 1 == p.chunks || Instant::now() > deadline {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(helper.finish(&id, None, Err("a helper failed")).unwrap());
    drop(helper);
    let next: Value = app
        .post("/v1/assessment-jobs", &request(32, 2))
        .await
        .json()
        .await
        .unwrap();
    let next_id = next["id"].as_str().unwrap();
    let done = app
        .wait_for(next_id, |s| s == "successful", LIVENESS_S)
        .await;
    assert_eq!(done["status"], "successful", "{done}");
    assert_eq!(app.wait_for(&id, |_| true, 0).await["status"], "failed");
    app.stop().await;
}

/// Headers, then one byte of a 100-byte body, then nothing (a raw socket, as a slow or hostile
/// client would).
fn stalled_request(app: &App) -> std::net::TcpStream {
    use std::io::Write;
    let addr = app.base.trim_start_matches("http://");
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.write_all(
        b"POST /v1/assessments HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{",
    )
    .unwrap();
    s
}

/// A body that does not arrive within body_timeout_s is answered 408 (it used to hold the
/// connection and its handler indefinitely).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_body_times_out_with_408() {
    let config = ServerConfig {
        body_timeout_s: 1.0,
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let mut s = stalled_request(&app);
    let head = tokio::task::spawn_blocking(move || {
        use std::io::Read;
        s.set_read_timeout(Some(Duration::from_secs(LIVENESS_S)))
            .unwrap();
        let mut head = [0u8; 12];
        s.read_exact(&mut head).map(|()| head)
    })
    .await
    .unwrap()
    .expect("no answer");
    assert_eq!(&head, b"HTTP/1.1 408");
    app.stop().await;
}

/// A shutdown abandons connections still open after shutdown_deadline_s (a client that sent
/// headers and one byte kept a SIGTERMed process alive for more than 90 s).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_does_not_wait_past_its_deadline() {
    let config = ServerConfig {
        body_timeout_s: 600.0,
        shutdown_deadline_s: 1.0,
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let _stalled = stalled_request(&app);
    // The stalled request and this scrape.
    app.wait_for_metric("flightrisk_http_requests_in_flight 2")
        .await;
    // Well under the 600 s the body may take, however slow the machine.
    tokio::time::timeout(Duration::from_secs(LIVENESS_S), app.stop())
        .await
        .expect("the shutdown waited for the stalled client");
}

/// Reads a raw socket until the server closes it and returns the text; fails if it stays open
/// for [`LIVENESS_S`](common::LIVENESS_S).
fn read_until_closed(s: std::net::TcpStream) -> String {
    read_until_closed_since(s, Instant::now()).0
}

/// [`read_until_closed`], with the time from `started` to the close.
fn read_until_closed_since(mut s: std::net::TcpStream, started: Instant) -> (String, Duration) {
    use std::io::Read;
    s.set_read_timeout(Some(Duration::from_secs(LIVENESS_S)))
        .unwrap();
    let mut got = Vec::new();
    let closed = s.read_to_end(&mut got);
    let text = String::from_utf8_lossy(&got).into_owned();
    assert!(closed.is_ok(), "still open after {LIVENESS_S} s: {text}");
    (text, started.elapsed())
}

/// A client that connects and sends nothing, or sends half a request head, is closed after
/// header_read_timeout_s; so is a kept-alive connection left idle after its response (before:
/// they stayed open as long as the client liked).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silent_trickling_and_idle_connections_are_closed() {
    use std::io::Write;
    let config = ServerConfig {
        header_read_timeout_s: 1.0,
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let addr = app.base.trim_start_matches("http://").to_string();
    let started = Instant::now();
    let silent = std::net::TcpStream::connect(&addr).unwrap();
    let mut trickling = std::net::TcpStream::connect(&addr).unwrap();
    trickling
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        .unwrap();
    let mut idle = std::net::TcpStream::connect(&addr).unwrap();
    idle.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        .unwrap();
    let results = tokio::task::spawn_blocking(move || {
        [silent, trickling, idle].map(|s| read_until_closed_since(s, started))
    })
    .await
    .unwrap();
    // Closed (not left open), and not before the timeout.
    for (i, (text, took)) in results.iter().enumerate() {
        assert!(
            *took >= Duration::from_millis(900),
            "connection {i}: {took:?}"
        );
        if i == 2 {
            assert!(text.starts_with("HTTP/1.1 200"), "{text}");
        }
    }
    app.stop().await;
}

/// One deadline covers a whole request head from the accept: a head trickled from its first
/// byte (the request line over 90 % of header_read_timeout_s, then its headers over another
/// 80 %) is closed unanswered, where a deadline for the request line and a fresh one for the
/// headers answered it (a 30 s timeout closed such a head after 52 s). A client slowed by a
/// loaded machine only sends its head later, so the order holds on any machine.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_head_trickled_from_its_first_byte_gets_one_deadline() {
    use std::io::{Read, Write};
    let timeout_s = 3.0;
    let config = ServerConfig {
        header_read_timeout_s: timeout_s,
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let addr = app.base.trim_start_matches("http://").to_string();
    let got = tokio::task::spawn_blocking(move || {
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        let line = b"GET /healthz HTTP/1.1\r\n";
        let headers = [
            "Host: x\r\n",
            "X-Trickle: 1\r\n",
            "X-Trickle: 2\r\n",
            "\r\n",
        ];
        let byte_gap = Duration::from_secs_f64(0.9 * timeout_s / line.len() as f64);
        let header_gap = Duration::from_secs_f64(0.8 * timeout_s / headers.len() as f64);
        let sent = line
            .chunks(1)
            .map(|b| (b, byte_gap))
            .chain(headers.iter().map(|h| (h.as_bytes(), header_gap)))
            .all(|(bytes, gap)| {
                std::thread::sleep(gap);
                s.write_all(bytes).is_ok()
            });
        s.set_read_timeout(Some(Duration::from_secs(LIVENESS_S)))
            .unwrap();
        let mut got = Vec::new();
        let read = s.read_to_end(&mut got);
        let reset = read
            .as_ref()
            .is_err_and(|e| e.kind() == std::io::ErrorKind::ConnectionReset);
        assert!(read.is_ok() || reset, "still open: {read:?}");
        (sent, String::from_utf8_lossy(&got).into_owned())
    })
    .await
    .unwrap();
    assert!(
        !got.1.contains("HTTP/1.1 200"),
        "answered (head sent in full: {}): {}",
        got.0,
        got.1
    );
    app.stop().await;
}

/// Past max_connections a new connection is answered 503 problem+json with Retry-After and
/// closed, while the connections already open keep being served (before: 300 idle
/// connections at a 256-descriptor limit left /healthz unanswerable). Health probes still get
/// their answer on one of the probe slots past the cap, until those are taken too.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_past_the_cap_get_503_and_open_ones_are_served() {
    use std::io::Write;
    let config = ServerConfig {
        max_connections: 4,
        ..Default::default()
    };
    let app = App::start(config, None).await;
    let addr = app.base.trim_start_matches("http://").to_string();
    let send = |request: &'static [u8]| {
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        s.write_all(request).unwrap();
        tokio::task::spawn_blocking(move || read_until_closed(s))
    };
    // The kernel queues connections for accept in the order they were made: the held four
    // are accepted first.
    let mut held: Vec<_> = (0..4)
        .map(|_| std::net::TcpStream::connect(&addr).unwrap())
        .collect();
    let text = send(b"GET /v1/models HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .unwrap();
    assert!(text.starts_with("HTTP/1.1 503"), "{text}");
    assert!(
        text.contains("content-type: application/problem+json"),
        "{text}"
    );
    assert!(text.contains("retry-after: 1"), "{text}");
    assert!(text.contains("too-many-connections"), "{text}");
    // A liveness probe past the cap is answered, and its connection closed after it.
    let text = send(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .unwrap();
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    // With every probe slot taken by silent clients, a probe gets the cap's 503 at once.
    let silent: Vec<_> = (0..flightrisk::api::listener::PROBE_SLOTS)
        .map(|_| std::net::TcpStream::connect(&addr).unwrap())
        .collect();
    let text = send(b"GET /readyz HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .unwrap();
    assert!(text.starts_with("HTTP/1.1 503"), "{text}");
    // A held connection is still answered.
    let mut first = held.remove(0);
    first
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .unwrap();
    let text = tokio::task::spawn_blocking(move || read_until_closed(first))
        .await
        .unwrap();
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    drop((held, silent));
    app.stop().await;
}

/// A URI past max_uri_bytes is a 414 with a problem+json body, on a connection's first request
/// (read before hyper, whose own 414 has no body) and on a kept-alive one's later request.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_long_uri_is_a_414_problem() {
    use std::io::Write;
    let app = App::start(ServerConfig::default(), None).await;
    let addr = app.base.trim_start_matches("http://").to_string();
    let long = format!("/v1/jobs/{}", "a".repeat(100_000));
    let mut first = std::net::TcpStream::connect(&addr).unwrap();
    first
        .write_all(format!("GET {long} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes())
        .unwrap();
    let text = tokio::task::spawn_blocking(move || read_until_closed(first))
        .await
        .unwrap();
    assert!(text.starts_with("HTTP/1.1 414"), "{text:.200}");
    assert!(text.contains("application/problem+json"), "{text}");
    assert!(text.contains("\"status\":414"), "{text}");
    // The second request on a kept-alive connection, 9000 bytes: past 8192, within hyper's
    // own limit, so the router's check answers.
    let mut kept = std::net::TcpStream::connect(&addr).unwrap();
    let second = format!("/v1/jobs/{}", "b".repeat(9_000));
    kept.write_all(
        format!("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\nGET {second} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            .as_bytes(),
    )
    .unwrap();
    let text = tokio::task::spawn_blocking(move || read_until_closed(kept))
        .await
        .unwrap();
    assert!(text.starts_with("HTTP/1.1 200"), "{text:.200}");
    let answer = &text[text
        .find("HTTP/1.1 414")
        .expect("no 414 for the second request")..];
    assert!(answer.contains("application/problem+json"), "{answer}");
    app.stop().await;
}

/// Every numeric bound the OpenAPI document gives a request field is one the validation keeps:
/// a route with that field at its bound (just inside an exclusive one) is not refused for that
/// field. The reverse, a value past a bound refused, is schemathesis' negative_data_rejection
/// in CI.
#[test]
fn the_documented_ranges_are_what_validation_accepts() {
    let doc = api::openapi::document();
    let mut bounds = Vec::new();
    let request = &doc["components"]["schemas"]["AssessmentRequest"];
    collect_bounds(&doc, request, "", &mut bounds);
    let fields: Vec<&str> = bounds.iter().map(|b| b.0.as_str()).collect();
    for expected in [
        "/routes/0/payload_kg",
        "/routes/0/waypoints/0/hover_s",
        "/routes/0/wind/speed_mps/mean",
        "/routes/0/vehicle/mass_kg",
        "/routes/0/risk/nu",
    ] {
        assert!(
            fields.contains(&expected),
            "{expected} has no bound: {fields:?}"
        );
    }
    let (ctx, _) = context(&ServerConfig::default());
    let base: Value =
        serde_json::from_str(include_str!("../../examples/uniform-wind.json")).unwrap();
    for (pointer, value) in &bounds {
        let mut req = base.clone();
        req["routes"][0]["runs"] = json!(10);
        if pointer.ends_with("lambda_kj") {
            // The reserve lies below the battery: give it the largest one.
            req["routes"][0]["battery"]["usable_energy_kj"] = json!(100_000.0);
        }
        if pointer.contains("/decision/") || pointer.contains("/limits/") {
            // A decision needs its limit.
            req["routes"][0]["decision"] = json!({"risk_limit": 0.5});
        }
        if pointer.contains("/battery/") && !pointer.ends_with("usable_energy_kj") {
            // The capacity form, complete, instead of the example's energy.
            req["routes"][0]["battery"] = json!({"capacity_wh": 100.0, "state_of_charge": 0.9});
        }
        if pointer.ends_with("vehicle/mass_kg") {
            // The airframe's bounds are the envelope's totals: without the example's payload.
            req["routes"][0]["payload_kg"] = json!(0.0);
        }
        if pointer.ends_with("max_thrust_n") {
            // The thrust lifts 1.2 x the weight: give it the lightest vehicle, no payload.
            req["routes"][0]["vehicle"]["mass_kg"] = json!(1e-12);
            req["routes"][0]["payload_kg"] = json!(0.0);
        }
        let mut pointer = pointer.clone();
        if pointer.ends_with("/ground_wait_s") {
            // A landing on the way: an interior waypoint on the ground.
            req["routes"][0]["waypoints"] = json!([
                {"east_m": 0, "north_m": 0, "alt_m": 0},
                {"east_m": 0, "north_m": 0, "alt_m": 30},
                {"east_m": 100, "north_m": 0, "alt_m": 0},
                {"east_m": 100, "north_m": 0, "alt_m": 30},
                {"east_m": 0, "north_m": 0, "alt_m": 0}
            ]);
            pointer = pointer.replace("/waypoints/0/", "/waypoints/2/");
        }
        if pointer.contains("/candidates/") {
            // One candidate, its battery in the capacity form, complete.
            req["routes"][0]["candidates"] = json!([{"id": "c",
                "battery": {"capacity_wh": 100.0, "state_of_charge": 0.9}}]);
        }
        if pointer.contains("/mission/") {
            // A mission instead of the waypoints.
            req["routes"][0]
                .as_object_mut()
                .unwrap()
                .remove("waypoints");
            req["routes"][0]["mission"] = json!({"format": "qgc_wpl", "content":
                "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40\t-80\t300\t1\n1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t20\t1\n2\t0\t3\t21\t0\t0\t0\t0\t40.001\t-80\t0\t1\n"});
        }
        let pointer = &pointer;
        set_pointer(&mut req, pointer, json!(value));
        let field = pointer
            .replacen("/routes/0/", "routes[0].", 1)
            .trim_start_matches('/')
            .replace("/0/", "[0].")
            .replace('/', ".");
        let parsed: flightrisk::assess::dto::AssessmentRequest =
            serde_json::from_value(req).unwrap_or_else(|e| panic!("{pointer} = {value}: {e}"));
        if let Err(flightrisk::error::UseCaseError::Invalid(errors)) =
            flightrisk::assess::validate_request(&parsed, &ctx)
        {
            assert!(
                !errors.iter().any(|e| e.field == field),
                "{pointer} = {value} is within the documented range but refused: {errors:?}"
            );
        }
    }
}

/// (JSON pointer, value at the bound) for every bounded number under `schema`; arrays are
/// entered at item 0, one-of forms at the first (local waypoints), absent mixtures skipped.
fn collect_bounds(doc: &Value, schema: &Value, at: &str, out: &mut Vec<(String, f64)>) {
    if let Some(r) = schema["$ref"].as_str() {
        let name = r.rsplit('/').next().unwrap();
        return collect_bounds(doc, &doc["components"]["schemas"][name], at, out);
    }
    if let Some(first) = schema["oneOf"].as_array().and_then(|o| {
        o.iter()
            .find(|s| s["type"] != "null" && s != &&json!({"type": "null"}))
    }) {
        return collect_bounds(doc, first, at, out);
    }
    if let Some(props) = schema["properties"].as_object() {
        for (name, s) in props {
            if name == "mixture" {
                continue;
            }
            collect_bounds(doc, s, &format!("{at}/{name}"), out);
        }
    }
    if schema.get("items").is_some() {
        collect_bounds(doc, &schema["items"], &format!("{at}/0"), out);
    }
    let inward = |v: f64, up: bool| {
        let step = v.abs().max(1.0) * 1e-9;
        if up { v + step } else { v - step }
    };
    for (key, value) in [
        ("minimum", schema["minimum"].as_f64()),
        ("maximum", schema["maximum"].as_f64()),
        (
            "exclusiveMinimum",
            schema["exclusiveMinimum"].as_f64().map(|v| inward(v, true)),
        ),
        (
            "exclusiveMaximum",
            schema["exclusiveMaximum"]
                .as_f64()
                .map(|v| inward(v, false)),
        ),
    ] {
        if let Some(v) = value {
            // Counts are set as whole numbers.
            let v = if schema["type"] == "integer" && key.starts_with("exclusive") {
                v.round()
            } else {
                v
            };
            out.push((at.to_string(), v));
        }
    }
}

fn set_pointer(root: &mut Value, pointer: &str, value: Value) {
    let mut at = root;
    let parts: Vec<&str> = pointer.trim_start_matches('/').split('/').collect();
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        at = match at {
            Value::Array(items) => &mut items[part.parse::<usize>().unwrap()],
            Value::Object(map) => map.entry(part.to_string()).or_insert(json!({})),
            other => panic!("{pointer}: {other} is not a container"),
        };
        if last {
            *at = value;
            return;
        }
    }
}

/// Every operation of the document is served by the router (not the fallback's 404 or 405),
/// and the router serves no /v1 operation the document lacks: both come from `api::routes()`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_documented_operation_is_routed() {
    let app = App::start(ServerConfig::default(), None).await;
    let doc = api::openapi::document();
    let mut operations = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        let url = format!(
            "{}{}",
            app.base,
            path.replace("{id}", "no-such-job")
                .replace("{name}", "no-such-site")
        );
        for method in item.as_object().unwrap().keys() {
            let m = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
            let mut req = app.client.request(m, &url);
            if method == "post" {
                req = req.json(&json!({}));
            }
            let resp = req.send().await.unwrap();
            let status = resp.status();
            let body = resp.text().await.unwrap();
            assert_ne!(status, StatusCode::METHOD_NOT_ALLOWED, "{method} {path}");
            assert!(
                !body.contains("no such endpoint"),
                "{method} {path}: {body}"
            );
            operations += 1;
        }
    }
    assert_eq!(operations, 21);
    let unknown = app.get("/v1/no-such-resource").await;
    assert_eq!(unknown.status(), StatusCode::NOT_FOUND);
    app.stop().await;
}

/// The battery as operators give it (capacity and state of charge) is the same assessment as
/// the usable energy it amounts to: 100 Wh at 90 % is 324 kJ.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_battery_by_capacity_and_charge_equals_its_energy() {
    let app = App::start(ServerConfig::default(), None).await;
    let mut by_energy = request(64, 4);
    by_energy["routes"][0]["battery"] = json!({"usable_energy_kj": 324.0});
    let mut by_charge = request(64, 4);
    by_charge["routes"][0]["battery"] = json!({"capacity_wh": 100.0, "state_of_charge": 0.9});
    let a: Value = app
        .post("/v1/assessments", &by_energy)
        .await
        .json()
        .await
        .unwrap();
    let b: Value = app
        .post("/v1/assessments", &by_charge)
        .await
        .json()
        .await
        .unwrap();
    let risk = |v: &Value| v["routes"][0]["risk"].clone();
    assert!(
        (risk(&b)["battery_kj"].as_f64().unwrap() - 324.0).abs() < 1e-9,
        "{b}"
    );
    assert_eq!(risk(&a)["cvar"], risk(&b)["cvar"]);
    assert_eq!(
        without_timing(a)["routes"][0]["energy_kj"],
        without_timing(b)["routes"][0]["energy_kj"]
    );
    app.stop().await;
}

/// A route with a `decision` block gets a verdict: go well below the limit, no_go with a
/// battery too small, uncertain with the limit inside the CVaR's interval; the landing
/// statistics are shares of the battery; bad rules are 422s naming the field.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_decision_block_gets_a_verdict() {
    let app = App::start(ServerConfig::default(), None).await;
    let assess = async |battery_kj: f64, decision: Value| -> Value {
        let mut body = request(200, 7);
        body["routes"][0]["battery"] = json!({"usable_energy_kj": battery_kj});
        body["routes"][0]["decision"] = decision;
        let out: Value = app
            .post("/v1/assessments", &body)
            .await
            .json()
            .await
            .unwrap();
        out["routes"][0].clone()
    };
    let go = assess(369.36, json!({"risk_limit": 0.5, "reserve_share": 0.2})).await;
    let d = &go["decision"];
    assert_eq!(d["verdict"], "go", "{go}");
    assert!((d["reserve_kj"].as_f64().unwrap() - 0.2 * 369.36).abs() < 1e-9);
    assert_eq!(d["p_below_reserve"], 0.0);
    let upper = d["p_below_reserve_ci95"][1].as_f64().unwrap();
    assert!(
        upper > 0.0 && upper < 0.03,
        "Wilson upper bound of 0 of 200: {upper}"
    );
    let (mean, p05) = (
        d["landing_charge"]["mean"].as_f64().unwrap(),
        d["landing_charge"]["p05"].as_f64().unwrap(),
    );
    let energy = go["energy_kj"]["mean"].as_f64().unwrap();
    assert!(
        (mean - (1.0 - energy / 369.36)).abs() < 1e-9,
        "{mean} vs {energy} kJ used"
    );
    assert!(p05 <= mean && p05 > 0.8, "{p05}");
    let small = assess(40.0, json!({"risk_limit": 0.5, "reserve_kj": 5.0})).await;
    assert_eq!(small["decision"]["verdict"], "no_go", "{small}");
    let cvar = go["risk"]["cvar"].as_f64().unwrap();
    let on_the_line = assess(369.36, json!({"risk_limit": cvar})).await;
    let d = &on_the_line["decision"];
    assert_eq!(d["verdict"], "uncertain", "{on_the_line}");
    assert!(d["reason"].as_str().unwrap().contains("straddles"));
    assert_eq!(
        d["reserve_kj"], go["risk"]["lambda_kj"],
        "the default reserve is lambda"
    );
    for (decision, field) in [
        (
            json!({"risk_limit": 0.5, "reserve_share": 1.5}),
            "routes[0].decision.reserve_share",
        ),
        (
            json!({"risk_limit": 0.5, "reserve_kj": 400.0}),
            "routes[0].decision.reserve_kj",
        ),
        (json!({"risk_limit": -1.0}), "routes[0].decision.risk_limit"),
        (
            json!({"risk_limit": 0.5, "reserve_kj": 10.0, "reserve_share": 0.1}),
            "routes[0].decision",
        ),
    ] {
        let mut body = request(10, 1);
        body["routes"][0]["decision"] = decision.clone();
        let p = problem(
            app.post("/v1/assessments", &body).await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        assert_eq!(p["errors"][0]["field"], field, "{decision}: {p}");
    }
    app.stop().await;
}

/// The dispatcher's example (`examples/dispatch-decision.json`: the uniform-wind leg with a
/// TB48D pack at 90 % charge, 90 % usable, and a decision block) answers with a verdict.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dispatch_example_gets_a_verdict() {
    let app = App::start(ServerConfig::default(), None).await;
    let body: Value =
        serde_json::from_str(include_str!("../../examples/dispatch-decision.json")).unwrap();
    let out: Value = app
        .post("/v1/assessments", &body)
        .await
        .json()
        .await
        .unwrap();
    let route = &out["routes"][0];
    let battery_kj = route["risk"]["battery_kj"].as_f64().unwrap();
    assert!(
        (battery_kj - 129.96 * 3.6 * 0.81).abs() < 1e-9,
        "{battery_kj}"
    );
    let d = &route["decision"];
    // CVaR about 0.35 against a limit of 0.5 (docs/api.md): far from it, whatever the
    // runtime's rounding.
    assert_eq!(d["verdict"], "go", "{d}");
    assert!((d["reserve_kj"].as_f64().unwrap() - 0.25 * battery_kj).abs() < 1e-9);
    app.stop().await;
}

/// The dispatcher's mission example (`examples/delivery-mission.json`: `examples/delivery.plan`
/// inline, a decision and both margins) is answered synchronously: go, with both margins found:
/// the payload at its own 0.5 kg, the heaviest the energy model was trained on (past it a
/// verdict is at best uncertain), the wind inside its range (docs/api.md: about 6 m/s).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_delivery_mission_example_gets_a_verdict_and_its_margins() {
    let body: Value =
        serde_json::from_str(include_str!("../../examples/delivery-mission.json")).unwrap();
    let plan: Value = serde_json::from_str(include_str!("../../examples/delivery.plan")).unwrap();
    assert_eq!(
        body["routes"][0]["mission"]["content"], plan,
        "the request carries the plan file"
    );
    // Several Monte Carlos of 300 runs: seconds in a release build, more in a debug build on a
    // busy machine (and more again in its estimate, which counts every evaluation the budget
    // allows); this checks the answer, not the latency.
    let config = ServerConfig {
        request_timeout_s: 1e6,
        ..ServerConfig::default()
    };
    let app = App::start(config, None).await;
    let resp = app.post("/v1/assessments", &body).await;
    assert_eq!(resp.status(), StatusCode::OK);
    let out: Value = resp.json().await.unwrap();
    let route = &out["routes"][0];
    assert_eq!(route["decision"]["verdict"], "go", "{}", route["decision"]);
    // At the envelope's edge already: nothing is flown for the payload.
    let payload = &route["limits"]["payload_kg"];
    assert_eq!(payload["value"], 0.5, "{payload}");
    assert_eq!(payload["end"], "found", "{payload}");
    assert_eq!(
        payload["range"],
        json!([0.5, 1.0]),
        "up to the envelope's band: {payload}"
    );
    assert_eq!(payload["evaluations"], 0, "{payload}");
    assert_eq!(payload["scout_evaluations"], 0, "{payload}");
    let wind = &route["limits"]["wind_speed_mps"];
    assert_eq!(wind["end"], "found", "{wind}");
    let v = wind["value"].as_f64().unwrap();
    assert!(v > 5.0 && v < 15.0, "{wind}");
    // Bisection flies 7 for this range; scouts of 64 of the 300 runs aim the full evaluations,
    // and the secant closes in sooner.
    assert!(wind["evaluations"].as_u64().unwrap() < 7, "{wind}");
    assert_eq!(wind["scout_runs"], 64, "{wind}");
    assert!(wind["scout_evaluations"].as_u64().unwrap() > 0, "{wind}");
    app.stop().await;
}

/// A job failed by the crash-loop guard (its worker vanished under it three times: here three
/// claims whose leases ran out at once, as a killed replica's would) is counted with every
/// other terminal job: `flightrisk_job_outcomes_total` has it as `failed_crash_loop`, and the
/// job says why it failed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_failed_by_the_crash_loop_guard_is_counted() {
    use flightrisk::store::{Insert, JobKind, JobStore, MAX_LOST_ATTEMPTS, NewJob};
    let db = common::app::temp_path("crash-loop").with_extension("sqlite");
    let store = JobStore::open_sqlite(&db).unwrap();
    let inserted = store
        .insert(NewJob {
            id: "crashloop".into(),
            kind: JobKind::Assessment,
            request: "{}".into(),
            idempotency_key: None,
            tenant: None,
            max_waiting: 10,
            chunks: Vec::new(),
            callback_url: None,
            payload_version: flightrisk::store::PAYLOAD_VERSION,
        })
        .await
        .unwrap();
    assert!(matches!(inserted, Insert::Created(_)), "{inserted:?}");
    for _ in 0..MAX_LOST_ATTEMPTS {
        assert!(store.claim_next("vanished", -1000).await.unwrap().is_some());
    }
    drop(store);
    let app = App::start(ServerConfig::default(), Some(db)).await;
    app.wait_for_metric(
        "flightrisk_job_outcomes_total{kind=\"assessment\",outcome=\"failed_crash_loop\"} 1",
    )
    .await;
    let job: Value = app.get("/v1/jobs/crashloop").await.json().await.unwrap();
    assert_eq!(job["status"], "failed", "{job}");
    let why = job["error"]["detail"].as_str().unwrap();
    assert!(why.contains("stopped unexpectedly"), "{job}");
    app.stop().await;
}

/// A fleet query works as a job: the job's result carries each candidate's answer (a candidate
/// with another payload flying its own runs), the same as the synchronous endpoint's (seeded
/// runs).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fleet_query_runs_as_a_job() {
    let app = App::start(ServerConfig::default(), None).await;
    let mut body = request(32, 4);
    body["routes"][0]["decision"] = json!({"risk_limit": 0.5});
    body["routes"][0]["candidates"] = json!([
        {"id": "big", "battery": {"usable_energy_kj": 400.0}},
        {"id": "small", "battery": {"usable_energy_kj": 30.0}},
        {"id": "heavier", "battery": {"usable_energy_kj": 400.0}, "payload_kg": 0.5}
    ]);
    let job = app.post("/v1/assessment-jobs", &body).await;
    assert_eq!(job.status(), StatusCode::ACCEPTED);
    let id = job.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let done = app.wait_for(&id, |s| s == "successful", LIVENESS_S).await;
    assert_eq!(done["status"], "successful", "{done}");
    assert_eq!(done["progress"], 1.0);
    let from_job: Value = app
        .get(&format!("/v1/jobs/{id}/result"))
        .await
        .json()
        .await
        .unwrap();
    let c = &from_job["routes"][0]["candidates"];
    let ids: Vec<&str> = c
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["big", "small", "heavier"]);
    assert_eq!(c[0]["decision"]["verdict"], "go", "{c}");
    assert_eq!(c[1]["decision"]["verdict"], "no_go", "{c}");
    assert_eq!(c[2]["shares_route_flights"], false);
    let direct: Value = app
        .post("/v1/assessments", &body)
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(
        from_job["routes"][0]["candidates"],
        direct["routes"][0]["candidates"]
    );
    app.stop().await;
}

/// A mission file inside the body is read only up to its budget: past it, the request's own
/// parse stops and the answer is a 422 naming the field where reading stopped (a refused
/// file, not a malformed body), inline JSON and text alike.
#[tokio::test]
async fn a_mission_past_its_reading_budget_is_a_422_naming_the_field() {
    let app = App::start(ServerConfig::default(), None).await;
    let values = flightrisk::json_budget::MAX_MISSION_VALUES;
    let with_mission = |mission: Value| {
        let mut r = request(10, 1);
        let route = r["routes"][0].as_object_mut().unwrap();
        route.remove("waypoints");
        route.insert("mission".into(), mission);
        r
    };
    let inline = with_mission(json!({"format": "qgc_plan", "content": vec![0; values]}));
    let lines = format!(
        "QGC WPL 110\n{}",
        "0\t1\t0\t16\t0\t0\t0\t0\t40\t-80\t300\t1\n".repeat(10_001)
    );
    let text = with_mission(json!({"format": "qgc_wpl", "content": lines}));
    for (body, field, detail) in [
        (
            inline,
            "routes[0].mission.content[",
            format!("more than {values} JSON values"),
        ),
        (
            text,
            "routes[0].mission",
            "more than 10000 items".to_string(),
        ),
    ] {
        let p = problem(
            app.post("/v1/assessments", &body).await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        let error = &p["errors"][0];
        assert!(error["field"].as_str().unwrap().starts_with(field), "{p}");
        assert!(error["detail"].as_str().unwrap().contains(&detail), "{p}");
    }
}
