//! The Monte Carlo's variance: the CVaR's 95 % half-width with each run's prediction error
//! integrated over its strata (conditional Monte Carlo, what assessments report) against one
//! draw of it per run (plain Monte Carlo). Both are read from the same runs, so at equal
//! simulation and inference CPU; the integration's own cost is timed beside the Monte Carlo's.
//! Then the honesty of both intervals: over 40 seeds, how often each covers the CVaR of a run
//! 20 times as large.
//!
//! `cargo bench --bench variance` (Case 1 needs ../shared/data or FLIGHTRISK_DATA_DIR; the
//! delivery example flies in uniform wind).

use flightrisk::assess::dto::{AssessmentRequest, RunsDto};
use flightrisk::assess::{
    AssessContext, Limits, RouteOutcome, ValidRoute, run_route, validate_request,
};
use flightrisk::energy::load_model;
use flightrisk::risk::{RiskSummary, summarise_risk, summarise_stratified_risk};
use flightrisk::site::SiteCatalog;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

const SEEDS: std::ops::RangeInclusive<u64> = 1..=40;
const REFERENCE_SCALE: u64 = 20;

/// The route of `req` with `runs` runs and `seed`, validated, without its decision's limits.
fn route(req: &AssessmentRequest, ctx: &AssessContext, runs: u64, seed: u64) -> ValidRoute {
    let mut req = req.clone();
    let r = &mut req.routes[0];
    r.runs = RunsDto::Fixed(runs);
    r.seed = seed;
    r.limits = None;
    validate_request(&req, ctx).unwrap().remove(0)
}

fn fly(v: &ValidRoute) -> RouteOutcome {
    run_route(v, &|_| {}, &AtomicBool::new(false)).unwrap()
}

/// The plain estimator's summary of `outcome`: one draw of the factor per run.
fn plain(v: &ValidRoute, outcome: &RouteOutcome) -> RiskSummary {
    summarise_risk(&outcome.drawn_risks(&v.profile), v.level).unwrap()
}

fn covers(s: &RiskSummary, cvar: f64) -> bool {
    s.interval.cvar_low <= cvar && cvar <= s.interval.cvar_high
}

fn study(label: &str, req: &AssessmentRequest, ctx: &AssessContext) {
    let runs = req.routes[0].runs.max();
    let v = route(req, ctx, runs, req.routes[0].seed);
    let outcome = fly(&v);
    let t = Instant::now();
    let again = summarise_stratified_risk(&outcome.risks, v.level).unwrap();
    let summary_s = t.elapsed().as_secs_f64();
    assert_eq!(again, outcome.risk);
    let (s, p) = (&outcome.risk, plain(&v, &outcome));
    let ratio = p.interval.cvar_halfwidth() / s.interval.cvar_halfwidth();
    println!(
        "{label:28} | {runs} runs, seed {} | CVaR {:.5} +/- {:.5} (strata) vs {:.5} +/- {:.5} (one draw) | {ratio:.2} x narrower = plain Monte Carlo's at {:.0} runs | integration {:.1} ms of the Monte Carlo's {:.0} ms wall",
        v.seed,
        s.cvar,
        s.interval.cvar_halfwidth(),
        p.cvar,
        p.interval.cvar_halfwidth(),
        runs as f64 * ratio * ratio,
        summary_s * 1e3,
        outcome.mc.wall.as_secs_f64() * 1e3,
    );
    let reference = fly(&route(req, ctx, runs * REFERENCE_SCALE, 1_000_003)).risk;
    let (mut strata_hits, mut plain_hits) = (0, 0);
    let mut ratios = Vec::new();
    for seed in SEEDS {
        let v = route(req, ctx, runs, seed);
        let o = fly(&v);
        let p = plain(&v, &o);
        strata_hits += usize::from(covers(&o.risk, reference.cvar));
        plain_hits += usize::from(covers(&p, reference.cvar));
        ratios.push(p.interval.cvar_halfwidth() / o.risk.interval.cvar_halfwidth());
    }
    ratios.sort_by(f64::total_cmp);
    let n = SEEDS.count();
    println!(
        "{label:28} | seeds {SEEDS:?}: half-width ratio median {:.2} (min {:.2}, max {:.2}); the 95 % interval covers the CVaR of {} runs ({:.5} +/- {:.5}) in {strata_hits} of {n} (strata) and {plain_hits} of {n} (one draw)",
        ratios[n / 2],
        ratios[0],
        ratios[n - 1],
        runs * REFERENCE_SCALE,
        reference.cvar,
        reference.interval.cvar_halfwidth(),
    );
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |name: &str| -> AssessmentRequest {
        serde_json::from_str(&std::fs::read_to_string(root.join("examples").join(name)).unwrap())
            .unwrap()
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("machine: {cores} cores");
    let data = std::env::var_os("FLIGHTRISK_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/data"));
    let sites = match SiteCatalog::load_data_dir(&data) {
        Ok(s) => Some(Arc::new(s)),
        Err(e) => {
            println!(
                "Case 1 skipped: no hawkins data under {} ({e})",
                data.display()
            );
            None
        }
    };
    for model in ["liu.json", "s-tcn.json"] {
        let model = load_model(&root.join("models").join(model)).unwrap();
        let name = model.info().name.clone();
        if let Some(sites) = &sites {
            let ctx = AssessContext::new(sites.clone(), model.clone(), Limits::default());
            study(
                &format!("Case 1, {name}"),
                &read("hawkins-case1.json"),
                &ctx,
            );
        }
        let ctx = AssessContext::new(Arc::new(SiteCatalog::default()), model, Limits::default());
        study(
            &format!("delivery example, {name}"),
            &read("delivery-mission.json"),
            &ctx,
        );
    }
}
