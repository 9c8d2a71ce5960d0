//! `POST /v1/assessments` under load on loopback: latency p50/p99 and throughput for 100 and 1000
//! runs per route at 1 and 4 concurrent clients, beside the engine alone (`assess` on a pool of
//! the same size, no HTTP) measured in the same run, so the service's overhead shows as a ratio.
//!
//! `cargo bench --bench service` (Case 1 on hawkins when ../shared/data is there, else the
//! uniform-wind example).

use flightrisk::assess::{AssessContext, assess, dto::AssessmentRequest};
use flightrisk::config::ServerConfig;
use flightrisk::site::SiteCatalog;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    flightrisk::risk::quantile_sorted(sorted, p)
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = std::env::var_os("FLIGHTRISK_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/data"));
    let sites = Arc::new(SiteCatalog::load_data_dir(&data).unwrap());
    let example = if sites.get("hawkins").is_some() {
        "examples/hawkins-case1.json"
    } else {
        "examples/uniform-wind.json"
    };
    let base: AssessmentRequest =
        serde_json::from_str(&std::fs::read_to_string(root.join(example)).unwrap()).unwrap();
    let model_path = root.join("models/s-tcn.json");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let db = std::env::temp_dir().join(format!("flightrisk-bench-{}.sqlite", std::process::id()));
    let config = ServerConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        db: flightrisk::store::StoreLocation::Sqlite(db.clone()),
        max_concurrent_sync: 64,
        ..Default::default()
    };
    let ctx = AssessContext::new(
        sites,
        flightrisk::energy::load_model(&model_path).unwrap(),
        config.limits(),
    );
    let manifest = serde_json::from_str(&std::fs::read_to_string(&model_path).unwrap()).unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let server = rt
        .block_on(flightrisk::api::start(
            config.clone(),
            ctx.clone(),
            manifest,
        ))
        .unwrap();
    let url = format!("http://{}/v1/assessments", server.addr);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cores)
        .build()
        .unwrap();
    println!(
        "{example} with s-TCN, {cores} cores; server on {}",
        server.addr
    );
    for runs in [100u64, 1000] {
        let mut req = base.clone();
        for r in &mut req.routes {
            r.runs = flightrisk::assess::dto::RunsDto::Fixed(runs);
        }
        let body = serde_json::to_vec(&req).unwrap();
        // The engine alone, the baseline.
        let _ = pool.install(|| assess(&req, &ctx, &|_, _| {})).unwrap();
        let reps = if runs <= 100 { 40 } else { 10 };
        let mut engine: Vec<f64> = (0..reps)
            .map(|_| {
                let t = Instant::now();
                let _ = pool.install(|| assess(&req, &ctx, &|_, _| {})).unwrap();
                t.elapsed().as_secs_f64()
            })
            .collect();
        engine.sort_by(f64::total_cmp);
        let engine_p50 = percentile(&engine, 0.5);
        println!(
            "runs {runs:4} | engine alone       | p50 {:7.1} ms | p99 {:7.1} ms | {:6.2} req/s",
            engine_p50 * 1e3,
            percentile(&engine, 0.99) * 1e3,
            1.0 / engine_p50
        );
        for clients in [1usize, 4] {
            let total = reps * clients;
            let (lat, wall) = rt.block_on(load(&url, &body, clients, total));
            let p50 = percentile(&lat, 0.5);
            let throughput = total as f64 / wall;
            // One client: extra latency per request. Several: lost throughput (the engine
            // already uses every core for one request, so clients share them).
            let overhead = if clients == 1 {
                format!(
                    "latency overhead {:+.1} %",
                    100.0 * (p50 / engine_p50 - 1.0)
                )
            } else {
                format!(
                    "throughput overhead {:+.1} %",
                    100.0 * (engine_p50 * throughput).recip() - 100.0
                )
            };
            println!(
                "runs {runs:4} | HTTP, {clients} client(s)  | p50 {:7.1} ms | p99 {:7.1} ms | {throughput:6.2} req/s | {overhead}",
                p50 * 1e3,
                percentile(&lat, 0.99) * 1e3,
            );
        }
    }
    rt.block_on(server.stop()).unwrap();
    let _ = std::fs::remove_file(&db);
}

/// `total` requests from `clients` concurrent clients; sorted latencies (s) and wall time (s).
async fn load(url: &str, body: &[u8], clients: usize, total: usize) -> (Vec<f64>, f64) {
    let client = reqwest::Client::new();
    // Warm-up: connections and plans.
    let _ = client
        .post(url)
        .header("content-type", "application/json")
        .body(body.to_vec())
        .send()
        .await
        .unwrap();
    let next = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let started = Instant::now();
    let tasks: Vec<_> = (0..clients)
        .map(|_| {
            let (client, url, body, next) =
                (client.clone(), url.to_string(), body.to_vec(), next.clone());
            tokio::spawn(async move {
                let mut lat = Vec::new();
                while next.fetch_add(1, std::sync::atomic::Ordering::Relaxed) < total {
                    let t = Instant::now();
                    let resp = client
                        .post(&url)
                        .header("content-type", "application/json")
                        .body(body.clone())
                        .send()
                        .await
                        .unwrap();
                    assert!(resp.status().is_success(), "{}", resp.status());
                    let _ = resp.bytes().await.unwrap();
                    lat.push(t.elapsed().as_secs_f64());
                }
                lat
            })
        })
        .collect();
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.unwrap());
    }
    let wall = started.elapsed().as_secs_f64();
    all.sort_by(f64::total_cmp);
    (all, wall)
}
