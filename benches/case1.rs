//! Case 1 end to end (the paper's hawkins route, 1000 runs) with every shipped energy model:
//! wall time, runs/s, the split between simulation and inference, and the inference rate in
//! GFLOP/s beside the machine's f32 matrix-multiply rate measured in the same run.
//!
//! `cargo bench --bench case1` (needs ../shared/data or FLIGHTRISK_DATA_DIR); with
//! `--features tract`, each TCN through tract too.

use flightrisk::assess::{AssessContext, Limits, assess, dto::AssessmentRequest};
use flightrisk::energy::tcn::{OnnxEnergyModel, Runtime};
use flightrisk::energy::{EnergyModel, load_model};
use flightrisk::site::SiteCatalog;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

mod common;
use common::matmul_gflops;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = std::env::var_os("FLIGHTRISK_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/data"));
    let sites = Arc::new(SiteCatalog::load_data_dir(&data).unwrap());
    let req: AssessmentRequest = serde_json::from_str(
        &std::fs::read_to_string(root.join("examples/hawkins-case1.json")).unwrap(),
    )
    .unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let peak = matmul_gflops();
    println!("machine: {cores} cores; f32 matmul 512^3 (1 thread): {peak:.1} GFLOP/s");
    // Each TCN with the runtime the service uses and, with `--features tract`, through tract as
    // the baseline.
    let runs: &[(&str, Option<Runtime>)] = &[
        ("liu.json", None),
        ("s-tcn.json", None),
        #[cfg(feature = "tract")]
        ("s-tcn.json", Some(Runtime::Tract)),
        ("b-tcn.json", None),
        #[cfg(feature = "tract")]
        ("b-tcn.json", Some(Runtime::Tract)),
    ];
    for &(manifest, runtime) in runs {
        let path = root.join("models").join(manifest);
        if !path.exists() {
            println!("{manifest}: not present, skipped");
            continue;
        }
        let model: Arc<dyn EnergyModel> = match runtime {
            None => load_model(&path).unwrap(),
            Some(rt) => Arc::new(OnnxEnergyModel::load_with(&path, rt).unwrap().0),
        };
        let label = match model.info().runtime.as_str() {
            "" => model.info().name.clone(),
            rt => format!("{} ({rt})", model.info().name),
        };
        let flops_per_step = model.info().flops_per_step;
        let ctx = AssessContext::new(sites.clone(), model, Limits::default());
        for threads in [1, cores] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let _ = pool.install(|| assess(&req, &ctx, &|_, _| {})).unwrap(); // warm-up (plans, caches)
            let mut walls = Vec::new();
            let mut last = None;
            for _ in 0..5 {
                let t = Instant::now();
                let out = pool.install(|| assess(&req, &ctx, &|_, _| {})).unwrap();
                walls.push(t.elapsed().as_secs_f64());
                last = Some(out);
            }
            walls.sort_by(f64::total_cmp);
            let r = &last.unwrap().routes[0];
            let wall = walls[walls.len() / 2];
            let (sim, inf) = (r.timing.simulation_cpu_ms, r.timing.inference_cpu_ms);
            let steps =
                r.flight_time_s.as_ref().map_or(0.0, |t| t.mean) / 0.1 * r.completed_runs as f64;
            let gflops = flops_per_step.map(|f| f * steps / (inf / 1e3) / 1e9);
            println!(
                "{label:22} | {threads} thread(s) | {} runs | wall median {:.3} s (min {:.3}) | {:.0} runs/s | simulation {:.0} % / inference {:.0} % of CPU | {}",
                r.runs,
                wall,
                walls[0],
                r.runs as f64 / wall,
                100.0 * sim / (sim + inf),
                100.0 * inf / (sim + inf),
                gflops.map_or("-".to_string(), |g| format!(
                    "inference {g:.1} GFLOP/s per core = {:.0} % of matmul peak",
                    100.0 * g / peak
                )),
            );
        }
    }
}
