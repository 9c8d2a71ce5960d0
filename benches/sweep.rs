//! A coverage sweep at the scale: 1000 goals on the `city` site, 200 runs per goal,
//! with the s-TCN, on every core. Prints goals/s, the split between planning, simulation and
//! inference, and, as the baseline measured in the same run, the same sweep with the Liu
//! analytical model (no network inference), so the network's share of the cost is a ratio.
//!
//! `cargo bench --bench sweep` (the request is `examples/city-sweep.json`; FLIGHTRISK_BENCH_GOALS
//! scales the goal count, default 1000).

use flightrisk::assess::{AssessContext, Limits};
use flightrisk::energy::load_model;
use flightrisk::site::SiteCatalog;
use flightrisk::sweep::{SweepRequest, SweepResult, run_sweep};
use std::path::Path;
use std::sync::Arc;

/// The 10-minute budget of the issue for 1000 goals on two cores, s.
const TARGET_S: f64 = 600.0;

/// `examples/city-sweep.json` (a year of wind as a mixture: prevailing westerlies, weaker
/// easterlies, calm spells) with `goals` goals.
fn request(root: &Path, goals: usize) -> SweepRequest {
    let text = std::fs::read_to_string(root.join("examples/city-sweep.json")).unwrap();
    let mut req: SweepRequest = serde_json::from_str(&text).unwrap();
    req.goals = goals;
    req
}

fn run(ctx: &AssessContext, req: &SweepRequest, threads: usize) -> SweepResult {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| run_sweep(req, ctx, &|_, _| {})).unwrap()
}

fn report(label: &str, r: &SweepResult, threads: usize) {
    let t = &r.timing;
    let n = r.goals.len() as f64;
    let mut by_status = std::collections::BTreeMap::new();
    for g in &r.goals {
        *by_status.entry(format!("{:?}", g.status)).or_insert(0) += 1;
    }
    let runs: u64 = r.goals.iter().map(|g| g.runs).sum();
    let failed: u64 = r.goals.iter().map(|g| g.failed_runs).sum();
    let cpu = t.planning_cpu_s + t.simulation_cpu_s + t.inference_cpu_s;
    println!(
        "{label}: {} goals ({by_status:?}; {runs} runs, {failed} failed) in {:.1} s = {:.2} goals/s; \
         CPU split: planning {:.1} % ({:.1} s), simulation {:.1} % ({:.1} s), inference {:.1} % ({:.1} s); \
         CPU use {:.0} % of {threads} cores; coverage {:.3} km^2 within CVaR {}",
        r.goals.len(),
        t.wall_s,
        n / t.wall_s,
        100.0 * t.planning_cpu_s / cpu,
        t.planning_cpu_s,
        100.0 * t.simulation_cpu_s / cpu,
        t.simulation_cpu_s,
        100.0 * t.inference_cpu_s / cpu,
        t.inference_cpu_s,
        100.0 * cpu / (t.wall_s * threads as f64),
        r.coverage_km2,
        r.risk_limit,
    );
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let goals: usize = std::env::var("FLIGHTRISK_BENCH_GOALS")
        .ok()
        .and_then(|g| g.parse().ok())
        .unwrap_or(1000);
    let sites =
        Arc::new(SiteCatalog::load(&root.join("no-data"), &root.join("windfields")).unwrap());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("machine: {threads} cores; sweep: city, {goals} goals x 200 runs, radius 700 m");
    let req = request(root, goals);
    let mut walls = Vec::new();
    for manifest in ["liu.json", "s-tcn.json"] {
        let ctx = AssessContext::new(
            sites.clone(),
            load_model(&root.join("models").join(manifest)).unwrap(),
            Limits::default(),
        );
        let r = run(&ctx, &req, threads);
        report(&ctx.model.info().name, &r, threads);
        walls.push(r.timing.wall_s);
    }
    let (liu, tcn) = (walls[0], walls[1]);
    let per_1000 = tcn * 1000.0 / goals as f64;
    println!(
        "s-TCN / Liu wall time: {:.2}x; s-TCN at 1000 goals: {per_1000:.0} s = {:.0} % of the {TARGET_S:.0} s target",
        tcn / liu,
        100.0 * per_1000 / TARGET_S
    );
}
