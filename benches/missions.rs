//! Realistic missions end to end, every shipped energy model: Case 1 (95 s), the delivery
//! example's route (its decision, no limits; about 400 s), a 15-minute 4 km out-and-back with a
//! 0.5 kg parcel, and a 30-minute survey (12 lines of 1 km). Per mission and model: seconds per
//! 1000 runs on all cores, CPU microseconds per simulated flight-second, the CPU split between
//! simulation and inference, and the inference rate against the machine's f32 matmul rate
//! measured in the same run.
//!
//! `cargo bench --bench missions` (Case 1 needs ../shared/data or FLIGHTRISK_DATA_DIR; the
//! others fly in uniform wind).

use flightrisk::assess::dto::{AssessmentRequest, RunsDto};
use flightrisk::assess::{AssessContext, Limits, assess};
use flightrisk::energy::{EnergyModel, load_model};
use flightrisk::site::SiteCatalog;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

mod common;

/// Runs per measurement: long missions are costly, and the figures are per run anyway.
const RUNS: u64 = 200;

/// A west wind of 5 +/- 1.5 m/s with turbulence, as in the delivery example.
fn west_wind() -> serde_json::Value {
    json!({"direction_from_deg": {"mean": 270, "std": 15}, "speed_mps": {"mean": 5, "std": 1.5}})
}

fn waypoint(east_m: f64, north_m: f64, alt_m: f64) -> serde_json::Value {
    json!({"east_m": east_m, "north_m": north_m, "alt_m": alt_m})
}

/// 4 km east at 40 m and 10 m/s with a parcel and back, with dual packs (two TB48D, 936 kJ).
fn out_and_back() -> AssessmentRequest {
    let path = [
        waypoint(0.0, 0.0, 0.0),
        waypoint(0.0, 0.0, 40.0),
        waypoint(4000.0, 0.0, 40.0),
        waypoint(0.0, 0.0, 40.0),
        waypoint(0.0, 0.0, 0.0),
    ];
    request("15-minute out-and-back", &path, 10.0, 0.5, 936.0)
}

/// A lawnmower over 1 km x 660 m at 30 m and 8 m/s: 12 lines 60 m apart, a 1.8 MJ pack (a hypothetical
/// survey battery: the figures here are costs, not verdicts).
fn survey() -> AssessmentRequest {
    let mut path = vec![waypoint(0.0, 0.0, 0.0), waypoint(0.0, 0.0, 30.0)];
    for line in 0..12 {
        let north_m = 60.0 * line as f64;
        let (from, to) = if line % 2 == 0 {
            (0.0, 1000.0)
        } else {
            (1000.0, 0.0)
        };
        path.push(waypoint(from, north_m, 30.0));
        path.push(waypoint(to, north_m, 30.0));
    }
    path.push(waypoint(0.0, 0.0, 30.0));
    path.push(waypoint(0.0, 0.0, 0.0));
    request("30-minute survey", &path, 8.0, 0.0, 1800.0)
}

fn request(
    id: &str,
    waypoints: &[serde_json::Value],
    cruise_airspeed_mps: f64,
    payload_kg: f64,
    battery_kj: f64,
) -> AssessmentRequest {
    serde_json::from_value(json!({"routes": [{
        "id": id,
        "waypoints": waypoints,
        "cruise_airspeed_mps": cruise_airspeed_mps,
        "payload_kg": payload_kg,
        "battery": {"usable_energy_kj": battery_kj},
        "wind": west_wind(),
        "runs": RUNS,
        "seed": 5
    }]}))
    .unwrap()
}

fn example(root: &Path, name: &str) -> AssessmentRequest {
    let mut req: AssessmentRequest =
        serde_json::from_str(&std::fs::read_to_string(root.join("examples").join(name)).unwrap())
            .unwrap();
    for r in &mut req.routes {
        r.limits = None;
        r.runs = RunsDto::Fixed(RUNS);
    }
    req
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = std::env::var_os("FLIGHTRISK_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/data"));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // Measured again at the end: a shared machine's neighbours come and go, and the share of
    // the matmul rate is taken against the better of the two.
    let before = common::matmul_gflops();
    let sites = Arc::new(SiteCatalog::load_data_dir(&data).unwrap_or_default());
    let mut missions = vec![
        (
            "delivery example (route)",
            example(root, "delivery-mission.json"),
        ),
        ("15-min 4 km out-and-back", out_and_back()),
        ("30-min survey", survey()),
    ];
    if sites.get("hawkins").is_some() {
        missions.insert(0, ("Case 1", example(root, "hawkins-case1.json")));
    } else {
        println!("Case 1 skipped: no hawkins data under {}", data.display());
    }
    let mut rows = Vec::new();
    for manifest in ["liu.json", "s-tcn.json", "b-tcn.json"] {
        let model: Arc<dyn EnergyModel> = load_model(&root.join("models").join(manifest)).unwrap();
        let name = match model.info().runtime.as_str() {
            "" => model.info().name.clone(),
            rt => format!("{} ({rt})", model.info().name),
        };
        let flops_per_step = model.info().flops_per_step;
        let ctx = AssessContext::new(sites.clone(), model, Limits::default());
        for (label, req) in &missions {
            let _ = assess(req, &ctx, &|_, _| {}).unwrap(); // warm-up
            let mut walls = Vec::new();
            let mut last = None;
            for _ in 0..3 {
                let t = Instant::now();
                last = Some(assess(req, &ctx, &|_, _| {}).unwrap());
                walls.push(t.elapsed().as_secs_f64());
            }
            walls.sort_by(f64::total_cmp);
            let wall = walls[1];
            let r = &last.unwrap().routes[0];
            let flight_s = r.flight_time_s.as_ref().map_or(0.0, |t| t.mean);
            let (sim_ms, inf_ms) = (r.timing.simulation_cpu_ms, r.timing.inference_cpu_ms);
            let flown_s = flight_s * r.completed_runs as f64;
            let steps = flown_s / 0.1;
            let gflops = flops_per_step.map(|f| f * steps / (inf_ms / 1e3) / 1e9);
            let line = format!(
                "{label:26} | {name:28} | {:.0} s flight | {:.3} s per 1000 runs | {:.2} us CPU per flight-second (simulation {:.2}, inference {:.2}) | simulation {:.0} % / inference {:.0} %",
                flight_s,
                wall * 1000.0 / r.runs as f64,
                (sim_ms + inf_ms) * 1e3 / flown_s,
                sim_ms * 1e3 / flown_s,
                inf_ms * 1e3 / flown_s,
                100.0 * sim_ms / (sim_ms + inf_ms),
                100.0 * inf_ms / (sim_ms + inf_ms),
            );
            rows.push((line, gflops));
        }
    }
    let after = common::matmul_gflops();
    let peak = before.max(after);
    println!(
        "machine: {cores} cores; f32 matmul 512^3 (1 thread): {before:.1} GFLOP/s before, {after:.1} after; {RUNS} runs per mission"
    );
    for (line, gflops) in rows {
        let rate = gflops.map_or(String::new(), |g| {
            format!(
                " | inference {g:.1} GFLOP/s per core = {:.0} % of matmul",
                100.0 * g / peak
            )
        });
        println!("{line}{rate}");
    }
}
