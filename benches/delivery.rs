//! docs/api.md's flagship dispatcher example end to end (`examples/delivery-mission.json`: a
//! QGroundControl delivery plan, 300 runs, a go / no-go decision and both what-if limits) on the
//! s-TCN, beside the route's own assessment in the same run: what the limits cost in
//! assessments of the route, and how many Monte Carlos each search flew against what bisection
//! flies for the same range and tolerance.
//!
//! `cargo bench --bench delivery` (uniform wind: no shared data needed).

use flightrisk::assess::{AssessContext, Limits, assess, dto::AssessmentRequest};
use flightrisk::energy::load_model;
use flightrisk::site::SiteCatalog;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// Median wall time of `reps` assessments of `req` (after one warm-up), s, and the last answer.
fn median_wall(
    req: &AssessmentRequest,
    ctx: &AssessContext,
    reps: usize,
) -> (f64, flightrisk::assess::dto::AssessmentResponse) {
    let _ = assess(req, ctx, &|_, _| {}).unwrap();
    let mut walls = Vec::new();
    let mut last = None;
    for _ in 0..reps {
        let t = Instant::now();
        last = Some(assess(req, ctx, &|_, _| {}).unwrap());
        walls.push(t.elapsed().as_secs_f64());
    }
    walls.sort_by(f64::total_cmp);
    (walls[reps / 2], last.unwrap())
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let ctx = AssessContext::new(
        Arc::new(SiteCatalog::default()),
        load_model(&root.join("models/s-tcn.json")).unwrap(),
        Limits::default(),
    );
    let full: AssessmentRequest = serde_json::from_str(
        &std::fs::read_to_string(root.join("examples/delivery-mission.json")).unwrap(),
    )
    .unwrap();
    let mut route_only = full.clone();
    for r in &mut route_only.routes {
        r.limits = None;
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("machine: {cores} cores; examples/delivery-mission.json on the s-TCN");
    let (route_s, route) = median_wall(&route_only, &ctx, 5);
    let (full_s, answer) = median_wall(&full, &ctx, 5);
    let r = &route.routes[0];
    let flight_s = r.flight_time_s.as_ref().map_or(0.0, |t| t.mean);
    println!(
        "route alone (decision, no limits) | {} runs of a {:.0} s flight | wall median {route_s:.3} s",
        r.runs, flight_s
    );
    let limits = answer.routes[0].limits.unwrap();
    let valid = flightrisk::assess::validate_request(&full, &ctx).unwrap();
    let plan = valid[0].what_if.unwrap();
    let searches = [
        ("payload_kg", limits.payload_kg, plan.payload_kg),
        ("wind_speed_mps", limits.wind_speed_mps, plan.wind_speed_mps),
    ];
    let (mut flown, mut bisection, mut scouted) = (0, 0, 0.0);
    for (name, found, search) in searches {
        let (Some(found), Some(search)) = (found, search) else {
            continue;
        };
        flown += found.evaluations;
        bisection += search.bisection_evaluations() as u64;
        scouted += found.scout_evaluations as f64 * found.scout_runs as f64 / r.runs as f64;
        println!(
            "  {name:15} {:?} at {:?} | {} Monte Carlos and {} scouts of {} runs (bisection: {})",
            found.end,
            found.value,
            found.evaluations,
            found.scout_evaluations,
            found.scout_runs,
            search.bisection_evaluations()
        );
    }
    println!(
        "route + decision + both limits | wall median {full_s:.3} s = {:.2} x the route alone; the limits {:.2} x ({flown} Monte Carlos and scouts worth {scouted:.2} of them; bisection {bisection})",
        full_s / route_s,
        (full_s - route_s) / route_s
    );
    // What a synchronous request is admitted by: the typical runs against the half timeout,
    // the budget's against the whole.
    let worth = |runs: usize| runs as f64 / r.runs as f64;
    println!(
        "admission estimate | typical {:.2} Monte Carlos' worth of runs (the route's included), budget {:.2}",
        worth(valid[0].typical_runs()),
        worth(valid[0].budget_runs())
    );
    // One seed is one draw of the margins' noise: the searches' cost over a few more.
    let seeds = 12..=15;
    let ratios: Vec<(f64, f64)> = seeds
        .clone()
        .map(|seed| {
            let with_seed = |r: &AssessmentRequest| {
                let mut r = r.clone();
                r.routes[0].seed = seed;
                r
            };
            let (route_s, _) = median_wall(&with_seed(&route_only), &ctx, 1);
            let (full_s, answer) = median_wall(&with_seed(&full), &ctx, 1);
            let limits = answer.routes[0].limits.unwrap();
            let searches = [limits.payload_kg, limits.wind_speed_mps];
            let equivalents: f64 = searches
                .iter()
                .flatten()
                .map(|l| {
                    l.evaluations as f64
                        + l.scout_evaluations as f64 * l.scout_runs as f64 / r.runs as f64
                })
                .sum();
            (full_s / route_s, equivalents)
        })
        .collect();
    let show = |f: fn(&(f64, f64)) -> f64| {
        let values: Vec<String> = ratios.iter().map(|r| format!("{:.2}", f(r))).collect();
        let mean = ratios.iter().map(f).sum::<f64>() / ratios.len() as f64;
        format!("{} (mean {mean:.2})", values.join(", "))
    };
    println!(
        "seeds {seeds:?}: route + both limits {} x the route alone; the limits flew {} Monte Carlos' worth of runs",
        show(|r| r.0),
        show(|r| r.1)
    );
}
