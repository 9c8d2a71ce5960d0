//! End-to-end tests of the Monte Carlo engine on the shipped model and the real hawkins field.

use crate::common;

use flightrisk::assess::dto::{
    AdaptiveRunsDto, AssessmentRequest, NormalDto, RunsDto, WindComponentDto, WindDto,
};
use flightrisk::assess::{AssessContext, assess};
use flightrisk::site::SiteCatalog;
use std::path::Path;

/// The shipped Liu model on the shared data's hawkins site.
fn context(data: &Path) -> AssessContext {
    common::context("liu.json", SiteCatalog::load_data_dir(data).unwrap())
}

/// A context with no site: for tests of uniform wind, which need no shared data.
fn uniform_context() -> AssessContext {
    common::context("liu.json", SiteCatalog::default())
}

fn example(name: &str, runs: u64) -> AssessmentRequest {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples")
            .join(name),
    )
    .unwrap();
    let mut req: AssessmentRequest = serde_json::from_str(&text).unwrap();
    for r in &mut req.routes {
        r.runs = RunsDto::Fixed(runs);
    }
    req
}

fn on_threads<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
        .install(f)
}

/// Same seed, pools of 1 and 2 threads: bit-identical energies and risks.
#[test]
fn same_seed_gives_identical_results_on_one_and_two_threads() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let ctx = context(&data);
    let req = example("hawkins-case1.json", 96);
    let a = on_threads(1, || assess(&req, &ctx, &|_, _| {})).unwrap();
    let b = on_threads(2, || assess(&req, &ctx, &|_, _| {})).unwrap();
    let (ra, rb) = (&a.routes[0], &b.routes[0]);
    assert_eq!(ra.energy_kj, rb.energy_kj);
    assert_eq!(ra.risk, rb.risk);
    assert_eq!(ra.flight_time_s, rb.flight_time_s);
    // A different seed gives a different sample.
    let mut other = req.clone();
    other.routes[0].seed += 1;
    let c = on_threads(2, || assess(&other, &ctx, &|_, _| {})).unwrap();
    assert_ne!(
        ra.energy_kj.as_ref().unwrap().mean,
        c.routes[0].energy_kj.as_ref().unwrap().mean
    );
}

/// The paper's Case 1: energies in a physically sensible band around the paper's 34.86 kJ, no
/// failures in a 3 m/s mean wind, VaR and CVaR consistent with the energy distribution, flight
/// time near the nominal.
#[test]
fn hawkins_case1_is_physically_plausible() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let r = assess(
        &example("hawkins-case1.json", 200),
        &context(&data),
        &|_, _| {},
    )
    .unwrap();
    let r = &r.routes[0];
    assert_eq!(r.failed_runs, 0, "{:?}", r.failures);
    let e = r.energy_kj.as_ref().unwrap();
    assert!((30.0..48.0).contains(&e.mean), "mean energy {} kJ", e.mean);
    assert!(e.std > 0.05 && e.std < 5.0, "std {}", e.std);
    // Risk grows with energy, so the risk's VaR at nu = 0.95 is the risk of an energy near
    // the 95th percentile: between the risks of the 75th and the 99th, and the CVaR lies
    // between the VaR and the risk of the largest energy.
    let k = &r.risk;
    let g = |e_kj: f64| (k.gamma_kj / (k.battery_kj - e_kj).max(k.lambda_kj)).exp() - 1.0;
    assert!(
        g(e.quantiles.p75) <= k.var && k.var <= g(e.quantiles.p99),
        "VaR {} outside [{}, {}]",
        k.var,
        g(e.quantiles.p75),
        g(e.quantiles.p99)
    );
    assert!(k.var <= k.cvar && k.cvar <= g(e.max), "{k:?}");
    let t = r.flight_time_s.as_ref().unwrap();
    assert!((60.0..110.0).contains(&t.mean), "flight time {} s", t.mean);
    assert_eq!(r.wind_field, "hawkins");
}

/// The default integration step is converged: Case 1 (CFD wind, turbulence, corners) flown
/// with the default step and with a quarter of it, run for run on the same random streams,
/// agrees within 0.5 % in mean energy and flight time.
#[test]
fn the_default_step_is_converged_on_case1() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let ctx = context(&data);
    let req = example("hawkins-case1.json", 64);
    let mut valid = flightrisk::assess::validate_request(&req, &ctx).unwrap();
    let v = valid.remove(0);
    let fly = |dt_s: f64| {
        let mut scn = v.scenario.clone();
        scn.sim.dt_s = dt_s;
        let mc = flightrisk::sim::run_monte_carlo(
            &scn,
            v.runs,
            v.seed,
            ctx.model.as_ref(),
            &|_| {},
            &std::sync::atomic::AtomicBool::new(false),
        )
        .unwrap();
        let mean = |x: Vec<f64>| x.iter().sum::<f64>() / x.len() as f64;
        (
            mean(mc.completed_energies_kj()),
            mean(mc.completed_flight_times_s()),
        )
    };
    let default_dt = v.scenario.sim.dt_s;
    let (e, t) = fly(default_dt);
    let (e_fine, t_fine) = fly(default_dt / 4.0);
    assert!(
        (e / e_fine - 1.0).abs() < 0.005,
        "{e} kJ against {e_fine} kJ"
    );
    assert!((t / t_fine - 1.0).abs() < 0.005, "{t} s against {t_fine} s");
}

/// A head wind faster than the vehicle flies cannot be flown into: every run fails, counts at
/// the maximum risk, and nothing is dropped.
#[test]
fn wind_beyond_the_vehicle_fails_runs_at_worst_case_risk() {
    let mut req = example("uniform-wind.json", 8);
    let r0 = &mut req.routes[0];
    // Airspeed held: a wind beyond the airspeed stops progress (a ground-speed hold would fly
    // faster through the air up to its tilt limit instead).
    r0.profile = flightrisk::assess::dto::FlightProfileDto::AirspeedHold;
    r0.cruise_airspeed_mps = 5.0;
    // 14 m/s (within the envelope's band; past it is refused) on an airframe with a draggy
    // body (Cd 3 on 0.25 m^2): drag of about 90 N, beyond what the 35 degree tilt limit can
    // push against (about 27 N), however the controller speeds up through the air.
    r0.vehicle.drag_coefficient = Some(3.0);
    r0.wind.speed_mps = Some(NormalDto {
        mean: 14.0,
        std: 0.0,
    });
    r0.wind.direction_from_deg = Some(NormalDto {
        mean: 270.0,
        std: 0.0,
    });
    let out = assess(&req, &uniform_context(), &|_, _| {}).unwrap();
    let r = &out.routes[0];
    assert_eq!(r.failed_runs, 8);
    assert!(r.energy_kj.is_none());
    assert!((r.risk.mean - r.risk.max_risk).abs() < 1e-12);
    assert!((r.risk.cvar - r.risk.max_risk).abs() < 1e-12);
    assert!(!r.warnings.is_empty());
}

/// More wind means more energy on the same route (tail wind out, head wind back).
#[test]
fn stronger_wind_costs_more_energy() {
    let ctx = uniform_context();
    let energy = |speed: f64| {
        let mut req = example("uniform-wind.json", 32);
        req.routes[0].profile = flightrisk::assess::dto::FlightProfileDto::AirspeedHold;
        req.routes[0].wind.speed_mps = Some(NormalDto {
            mean: speed,
            std: 0.0,
        });
        let out = assess(&req, &ctx, &|_, _| {}).unwrap();
        assert_eq!(out.routes[0].failed_runs, 0, "{speed} m/s");
        out.routes[0].energy_kj.as_ref().unwrap().mean
    };
    let (calm, windy) = (energy(0.0), energy(6.0));
    assert!(windy > calm * 1.1, "calm {calm} kJ, windy {windy} kJ");
    // 9 m/s against a 10 m/s cruise: the minimum ground speed keeps every run going, and the
    // headwind leg shows in the energy.
    let stormy = energy(9.0);
    assert!(stormy > windy * 1.1, "windy {windy} kJ, 9 m/s {stormy} kJ");
}

/// A wind mixture is a mixture of flights: the mean energy is the weighted mean of the
/// components' (expectation is linear), within Monte Carlo noise; bad components are named.
#[test]
fn a_wind_mixture_weights_its_regimes() {
    let ctx = uniform_context();
    let component = |speed: f64, weight: f64| WindComponentDto {
        weight,
        direction_from_deg: NormalDto {
            mean: 270.0,
            std: 0.0,
        },
        speed_mps: NormalDto {
            mean: speed,
            std: 0.0,
        },
    };
    let run = |wind: WindDto, runs: u64| {
        let mut req = example("uniform-wind.json", runs);
        req.routes[0].profile = flightrisk::assess::dto::FlightProfileDto::AirspeedHold;
        req.routes[0].wind = WindDto {
            turbulence: req.routes[0].wind.turbulence.clone(),
            ..wind
        };
        assess(&req, &ctx, &|_, _| {})
    };
    let mean = |wind: WindDto| {
        run(wind, 400).unwrap().routes[0]
            .energy_kj
            .as_ref()
            .unwrap()
            .mean
    };
    let pure = |speed| WindDto {
        mixture: Some(vec![component(speed, 1.0)]),
        ..Default::default()
    };
    let (calm, windy) = (mean(pure(0.0)), mean(pure(7.0)));
    let mixed = mean(WindDto {
        mixture: Some(vec![component(0.0, 3.0), component(7.0, 1.0)]),
        ..Default::default()
    });
    let expected = 0.75 * calm + 0.25 * windy;
    assert!(windy > calm * 1.1, "calm {calm} kJ, windy {windy} kJ");
    assert!(
        (mixed - expected).abs() < 0.25 * (windy - calm),
        "mixture {mixed} kJ, weighted {expected} kJ (calm {calm}, windy {windy})"
    );
    let field = |wind: WindDto| match run(wind, 10) {
        Err(flightrisk::error::UseCaseError::Invalid(e)) => e[0].field.clone(),
        other => panic!("{:?}", other.map(|_| ())),
    };
    assert_eq!(
        field(WindDto {
            mixture: Some(vec![component(3.0, 1.0), component(3.0, -1.0)]),
            ..Default::default()
        }),
        "routes[0].wind.mixture[1].weight"
    );
    assert_eq!(
        field(WindDto {
            mixture: Some(vec![component(45.0, 1.0)]),
            ..Default::default()
        }),
        "routes[0].wind.mixture[0].speed_mps.mean"
    );
    assert_eq!(
        field(WindDto {
            mixture: Some(vec![component(3.0, 1.0)]),
            speed_mps: Some(NormalDto {
                mean: 1.0,
                std: 0.0
            }),
            ..Default::default()
        }),
        "routes[0].wind.mixture"
    );
}

/// Invalid input yields field errors naming the JSON path, for every bad route at once.
#[test]
fn invalid_requests_name_their_fields() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let ctx = context(&data);
    let mut req = example("hawkins-case1.json", 10);
    let mut second = req.routes[0].clone();
    req.routes[0].waypoints[2].alt_m = -3.0;
    second.risk.nu = Some(1.5);
    req.routes.push(second);
    let mut third = req.routes[1].clone();
    third.risk.nu = None;
    third.waypoints[3].east_m = Some(5000.0);
    req.routes.push(third);
    let mut fourth = req.routes[2].clone();
    fourth.waypoints[3].east_m = Some(35.0);
    fourth.runs = RunsDto::Fixed(0);
    req.routes.push(fourth);
    // One route wrong in three independent places: all three are named.
    let mut fifth = req.routes[3].clone();
    fifth.battery.usable_energy_kj = Some(-1.0);
    fifth.air_density_kgpm3 = f64::NAN;
    req.routes.push(fifth);
    let Err(flightrisk::error::UseCaseError::Invalid(errors)) = assess(&req, &ctx, &|_, _| {})
    else {
        panic!("expected invalid")
    };
    let fields: Vec<&str> = errors.iter().map(|e| e.field.as_str()).collect();
    assert_eq!(
        fields,
        [
            "routes[0].waypoints[2].alt_m",
            "routes[1].risk.nu",
            "routes[2].waypoints[3]",
            "routes[3].runs",
            "routes[4].air_density_kgpm3",
            "routes[4].battery.usable_energy_kj",
            "routes[4].runs"
        ]
    );
    let mut unknown = example("hawkins-case1.json", 10);
    unknown.routes[0].site = Some("atlantis".into());
    let Err(flightrisk::error::UseCaseError::Invalid(errors)) = assess(&unknown, &ctx, &|_, _| {})
    else {
        panic!()
    };
    assert_eq!(errors[0].field, "routes[0].site");
}

/// A WGS84 route without a site is placed relative to its first waypoint: 0.001 deg of latitude
/// north and back is about 2 x 111 m.
#[test]
fn wgs84_route_is_converted_to_local_metres() {
    let mut req = example("uniform-wind.json", 4);
    let wp = |lat: f64, alt: f64| flightrisk::assess::dto::WaypointDto {
        east_m: None,
        north_m: None,
        lat_deg: Some(lat),
        lon_deg: Some(-79.94),
        alt_m: alt,
        hover_s: 0.0,
        speed_mps: None,
        payload_kg: None,
        ground_wait_s: None,
    };
    req.routes[0].waypoints = vec![
        wp(40.44, 0.0),
        wp(40.44, 30.0),
        wp(40.441, 30.0),
        wp(40.44, 30.0),
        wp(40.44, 0.0),
    ];
    let out = assess(&req, &uniform_context(), &|_, _| {}).unwrap();
    let len = out.routes[0].route_length_m;
    assert!(
        (len - (60.0 + 2.0 * 111.04)).abs() < 0.5,
        "route length {len} m"
    );
    // Mixing frames is refused.
    req.routes[0].waypoints[1].east_m = Some(0.0);
    assert!(assess(&req, &uniform_context(), &|_, _| {}).is_err());
}

/// Regression: a pass-through waypoint at the top of the final descent, reached downwind at
/// 15 m/s ground speed, used to be flown through at full speed; the overshoot (> 30 m) failed
/// most runs as lost track.
#[test]
fn sharp_corner_into_the_descent_is_a_stop_not_an_overshoot() {
    let req: AssessmentRequest = serde_json::from_value(serde_json::json!({"routes": [{
        "waypoints": [
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0},
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 50.0},
            {"east_m": -300.0, "north_m": 0.0, "alt_m": 50.0, "hover_s": 5.0},
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 50.0},
            {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0}
        ],
        "wind": {"direction_from_deg": {"mean": 270.0, "std": 5.0}, "speed_mps": {"mean": 5.5, "std": 0.3},
                 "turbulence": {"enabled": false}},
        "runs": 40, "seed": 3
    }]}))
    .unwrap();
    let out = assess(&req, &uniform_context(), &|_, _| {}).unwrap();
    assert_eq!(out.routes[0].failed_runs, 0, "{:?}", out.routes[0].failures);
}

/// In still air a dji_waypoint assessment still spreads its energy by the fitted prediction
/// error (a lognormal factor per run: p95 / p05 = exp(2 x 1.645 sigma)); airspeed_hold, with
/// none fitted, spreads by the dynamics noise alone.
#[test]
fn the_fitted_prediction_error_spreads_a_still_air_assessment() {
    let ctx = uniform_context();
    let fitted = flightrisk::sim::PredictionError::fitted(
        flightrisk::vehicle::FlightProfile::DjiWaypoint,
        &ctx.model.info().name,
    )
    .log_sigma;
    assert!(
        fitted > 0.01,
        "no prediction error fitted for the test model"
    );
    let spread = |profile| {
        let mut req = example("uniform-wind.json", 400);
        req.routes[0].profile = profile;
        req.routes[0].wind.speed_mps = Some(NormalDto {
            mean: 0.0,
            std: 0.0,
        });
        let r = &assess(&req, &ctx, &|_, _| {}).unwrap().routes[0];
        let q = &r.energy_kj.as_ref().unwrap().quantiles;
        (
            (q.p95 / q.p05).ln() / (2.0 * 1.645),
            r.model.prediction_error_log_sigma,
        )
    };
    use flightrisk::assess::dto::FlightProfileDto;
    let (dji, dji_sigma) = spread(FlightProfileDto::DjiWaypoint);
    let (hold, hold_sigma) = spread(FlightProfileDto::AirspeedHold);
    assert_eq!((dji_sigma, hold_sigma), (fitted, 0.0));
    assert!(
        (dji - fitted).abs() < 0.25 * fitted,
        "log spread {dji:.4} against the fitted {fitted:.4}"
    );
    assert!(hold < 0.25 * fitted, "airspeed_hold log spread {hold:.4}");
}

/// The uniform-wind example with an adaptive run count.
fn adaptive(target_cvar_halfwidth: f64, min: u64, max: u64) -> AssessmentRequest {
    let mut req = example("uniform-wind.json", 1);
    req.routes[0].runs = RunsDto::Adaptive(AdaptiveRunsDto {
        target_cvar_halfwidth,
        max,
        min: Some(min),
    });
    req
}

/// An adaptive run count stops where its CVaR interval is narrow enough: the same runs and the
/// same answer on 1 and 2 threads, exactly what a fixed count of that many runs gives, within
/// its budget; a target beyond the budget spends the budget and says so.
#[test]
fn adaptive_runs_stop_at_the_target_on_any_thread_count() {
    let ctx = uniform_context();
    // The half-width after a first batch of 64 runs, then a target of a third of it: about
    // nine times the runs, so more than one batch after the first.
    let first = assess(&example("uniform-wind.json", 64), &ctx, &|_, _| {}).unwrap();
    let ci = first.routes[0].risk.cvar_ci95;
    let target = (ci[1] - ci[0]) / 2.0 / 3.0;
    let req = adaptive(target, 64, 5000);
    let a = on_threads(1, || assess(&req, &ctx, &|_, _| {})).unwrap();
    let b = on_threads(2, || assess(&req, &ctx, &|_, _| {})).unwrap();
    let (ra, rb) = (&a.routes[0], &b.routes[0]);
    assert_eq!(
        (ra.runs, &ra.risk, &ra.energy_kj),
        (rb.runs, &rb.risk, &rb.energy_kj)
    );
    let report = ra.adaptive_runs.unwrap();
    assert!(report.target_reached, "{report:?}");
    assert!(report.cvar_halfwidth <= target, "{report:?}");
    assert_eq!(
        report.cvar_halfwidth,
        (ra.risk.cvar_ci95[1] - ra.risk.cvar_ci95[0]) / 2.0
    );
    assert!((64 * 3..=5000).contains(&ra.runs), "{} runs", ra.runs);
    assert!(ra.warnings.is_empty(), "{:?}", ra.warnings);
    // The runs of a fixed count of the same number, bit for bit.
    let fixed = assess(&example("uniform-wind.json", ra.runs), &ctx, &|_, _| {}).unwrap();
    assert_eq!(ra.risk, fixed.routes[0].risk);
    assert_eq!(ra.energy_kj, fixed.routes[0].energy_kj);
    assert!(fixed.routes[0].adaptive_runs.is_none());

    // A target the budget cannot reach: all of the budget, and a warning.
    let short = assess(&adaptive(target / 100.0, 64, 300), &ctx, &|_, _| {}).unwrap();
    let r = &short.routes[0];
    assert_eq!(r.runs, 300);
    assert!(!r.adaptive_runs.unwrap().target_reached);
    assert!(
        r.warnings.iter().any(|w| w.contains("budget of 300 runs")),
        "{:?}",
        r.warnings
    );
}

/// The dispatch example (a decision block) with fewer runs and the given margins asked.
fn with_limits(runs: u64, limits: serde_json::Value) -> AssessmentRequest {
    let mut req = example("dispatch-decision.json", runs);
    req.routes[0].limits = Some(serde_json::from_value(limits).unwrap());
    req
}

/// The verdict of `req` (limits dropped) with `set` putting `x` into its route.
fn go_at(
    req: &AssessmentRequest,
    ctx: &AssessContext,
    x: f64,
    set: &impl Fn(&mut flightrisk::assess::dto::RouteRequest, f64),
) -> bool {
    let mut at = req.clone();
    at.routes[0].limits = None;
    set(&mut at.routes[0], x);
    let out = assess(&at, ctx, &|_, _| {}).unwrap();
    out.routes[0].decision.as_ref().unwrap().verdict == flightrisk::assess::dto::VerdictDto::Go
}

/// Where the verdict changes from `go` to not `go` on a grid over `range` at `step`: the last
/// `go` value before each change, `set` putting a value into the request.
fn changes_on_grid(
    req: &AssessmentRequest,
    ctx: &AssessContext,
    range: [f64; 2],
    step: f64,
    set: impl Fn(&mut flightrisk::assess::dto::RouteRequest, f64),
) -> Vec<f64> {
    let grid: Vec<f64> = (0..)
        .map(|k| range[0] + k as f64 * step)
        .take_while(|x| *x <= range[1])
        .collect();
    let verdicts: Vec<bool> = grid.iter().map(|&x| go_at(req, ctx, x, &set)).collect();
    assert!(verdicts[0], "not go as requested");
    (1..grid.len())
        .filter(|&k| verdicts[k - 1] && !verdicts[k])
        .map(|k| grid[k - 1])
        .collect()
}

/// The heaviest payload and the highest mean wind at which the route stays `go`, by the
/// what-if search, agree with brute-force scans of their ranges at the tolerance's step (the
/// same seed, so the same runs). Both ends of each answer's bracket are evaluated again as
/// requests of their own: `go` at the answer, not `go` at most a tolerance above it. Each
/// verdict changes once on its scan, and the answer lies within the tolerance of that change.
/// With only 32 runs (a tail of 1.6 runs) and one draw of the prediction error per run, the
/// wind's verdict changed back and forth near its margin; with the error integrated over its
/// strata the CVaR's interval is narrow enough that it no longer does.
#[test]
fn the_margins_agree_with_a_brute_force_scan() {
    let ctx = uniform_context();
    let req = with_limits(
        32,
        serde_json::json!({"payload_kg": {"tolerance": 0.05}, "wind_speed_mps": {"tolerance": 0.25}}),
    );
    let out = assess(&req, &ctx, &|_, _| {}).unwrap();
    let limits = out.routes[0].limits.unwrap();
    let payload = limits.payload_kg.unwrap();
    let wind = limits.wind_speed_mps.unwrap();
    assert_eq!(payload.range[0], 0.25);
    // The default top is the envelope's band: the strongest mean wind answered at all.
    assert_eq!(wind.range, [5.0, 14.42]);
    let set_payload = |r: &mut flightrisk::assess::dto::RouteRequest, kg: f64| r.payload_kg = kg;
    let set_wind = |r: &mut flightrisk::assess::dto::RouteRequest, mps: f64| {
        r.wind.speed_mps.as_mut().unwrap().mean = mps
    };
    let payload_changes =
        changes_on_grid(&req, &ctx, payload.range, payload.tolerance, set_payload);
    assert_eq!(payload_changes.len(), 1, "{payload_changes:?}");
    let wind_changes = changes_on_grid(&req, &ctx, wind.range, wind.tolerance, set_wind);
    assert_eq!(wind_changes.len(), 1, "{wind_changes:?}");
    let bracketed =
        |found: &flightrisk::assess::dto::LimitReport,
         set: &dyn Fn(&mut flightrisk::assess::dto::RouteRequest, f64)| {
            assert_eq!(
                found.end,
                flightrisk::assess::dto::LimitEndDto::Found,
                "{found:?}"
            );
            let [lo, hi] = found.bracket;
            assert!(hi - lo <= found.tolerance, "{found:?}");
            assert_eq!(found.value, Some(lo));
            assert!(
                go_at(&req, &ctx, lo, &set),
                "not go at the answer: {found:?}"
            );
            assert!(
                !go_at(&req, &ctx, hi, &set),
                "go above the answer: {found:?}"
            );
            eprintln!("search {lo:.3} in {} evaluations", found.evaluations);
            lo
        };
    let value = bracketed(&payload, &set_payload);
    assert!(
        (value - payload_changes[0]).abs() < payload.tolerance,
        "search {value}, scan's change {payload_changes:?} (step {})",
        payload.tolerance
    );
    let value = bracketed(&wind, &set_wind);
    assert!(
        (value - wind_changes[0]).abs() < wind.tolerance,
        "search {value}, scan's change {wind_changes:?} (step {})",
        wind.tolerance
    );
    // What a synchronous request is admitted by counts these searches' full evaluations at
    // their typical number (32 runs fly no scouts): not fewer than they flew here, and well
    // below the budget the request is checked against.
    let valid = &flightrisk::assess::validate_request(&req, &ctx).unwrap()[0];
    let plan = valid.what_if.unwrap();
    assert!(valid.scout_runs().is_none());
    let flown = (payload.evaluations + wind.evaluations) as usize;
    assert!(
        flown <= plan.typical_evaluations(false)
            && plan.typical_evaluations(false) < plan.max_evaluations() / 2,
        "flew {flown}, typical {}, most {}",
        plan.typical_evaluations(false),
        plan.max_evaluations()
    );
    assert_eq!(
        valid.typical_runs(),
        32 * (1 + plan.typical_evaluations(false))
    );
    // The search is reproducible: the same request, the same margins.
    let again = assess(&req, &ctx, &|_, _| {}).unwrap();
    let repeated = again.routes[0].limits.unwrap();
    assert_eq!(
        (repeated.payload_kg, repeated.wind_speed_mps),
        (Some(payload), Some(wind))
    );
}

/// A what-if evaluation flies the validated route with its payload or wind changed: the same
/// runs, bit for bit, as validating a request that asks for that payload or wind.
#[test]
fn a_what_if_evaluation_is_the_request_it_stands_for() {
    let ctx = uniform_context();
    let req = example("dispatch-decision.json", 16);
    let valid = flightrisk::assess::validate_request(&req, &ctx).unwrap();
    let fly = |v: &flightrisk::assess::ValidRoute| {
        let cancel = std::sync::atomic::AtomicBool::new(false);
        flightrisk::assess::run_route(v, &|_| {}, &cancel)
            .unwrap()
            .risks
    };
    let revalidated = |edit: &dyn Fn(&mut flightrisk::assess::dto::RouteRequest)| {
        let mut r = req.clone();
        edit(&mut r.routes[0]);
        flightrisk::assess::validate_request(&r, &ctx)
            .unwrap()
            .remove(0)
    };
    let heavier = revalidated(&|r| r.payload_kg = 0.9);
    assert_eq!(fly(&valid[0].with_payload_kg(0.9)), fly(&heavier));
    let windier = revalidated(&|r| r.wind.speed_mps.as_mut().unwrap().mean = 11.5);
    assert_eq!(
        fly(&valid[0].with_mean_wind_speed_mps(11.5).unwrap()),
        fly(&windier)
    );
    assert_ne!(fly(&heavier), fly(&valid[0]), "the payload changed nothing");
}

/// Scouts fly the first runs of an evaluation: a scout of the dispatch example at 128 runs
/// (32 runs, a quarter) is, bit for bit, the first 32 runs of the full evaluation. The limits
/// it aims still rest on full verdicts: each answer's bracket ends, assessed again as requests
/// of their own, are `go` at the answer and not `go` above it.
#[test]
fn scouts_are_the_first_runs_and_decide_nothing() {
    let ctx = uniform_context();
    let req = with_limits(
        128,
        serde_json::json!({"payload_kg": {"tolerance": 0.05}, "wind_speed_mps": {"tolerance": 0.25}}),
    );
    let valid = flightrisk::assess::validate_request(&req, &ctx).unwrap();
    let scout = valid[0]
        .scout_runs()
        .expect("128 runs of a short route are scouted");
    assert_eq!(scout.get(), 32);
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let fly = |v: &flightrisk::assess::ValidRoute| {
        flightrisk::assess::run_route(v, &|_| {}, &cancel).unwrap()
    };
    let heavier = valid[0].with_payload_kg(1.3);
    let full = fly(&heavier);
    let scouted = fly(&heavier.with_runs(scout));
    assert_eq!(scouted.risks, full.risks.prefix(32));
    assert_eq!(scouted.mc.runs, full.mc.runs[..32]);
    let limits = assess(&req, &ctx, &|_, _| {}).unwrap().routes[0]
        .limits
        .unwrap();
    type Set = fn(&mut flightrisk::assess::dto::RouteRequest, f64);
    let set_payload: Set = |r, kg| r.payload_kg = kg;
    let set_wind: Set = |r, mps| r.wind.speed_mps.as_mut().unwrap().mean = mps;
    let searches = [
        (limits.payload_kg.unwrap(), set_payload),
        (limits.wind_speed_mps.unwrap(), set_wind),
    ];
    for (found, set) in searches {
        assert_eq!(
            (found.scout_runs, found.end),
            (32, flightrisk::assess::dto::LimitEndDto::Found)
        );
        assert!(found.scout_evaluations > 0, "{found:?}");
        let [lo, hi] = found.bracket;
        assert!(hi - lo <= found.tolerance, "{found:?}");
        assert!(
            go_at(&req, &ctx, lo, &set),
            "not go at the answer: {found:?}"
        );
        assert!(
            !go_at(&req, &ctx, hi, &set),
            "go above the answer: {found:?}"
        );
    }
}

/// A waypoint's `speed_mps` sets the cruise speed from it on: the out-and-back flown at 10 m/s
/// out and 5 m/s back takes the time between all-10 and all-5, and about the mean of the two
/// (each leg is half the distance); a bad speed names its waypoint.
#[test]
fn a_speed_change_at_a_waypoint_holds_from_it_on() {
    let ctx = uniform_context();
    let time = |out: Option<f64>, back: Option<f64>, cruise: f64| {
        let mut req = example("uniform-wind.json", 4);
        let r = &mut req.routes[0];
        r.wind = WindDto::default();
        r.cruise_airspeed_mps = cruise;
        r.waypoints[1].speed_mps = out;
        r.waypoints[2].speed_mps = back;
        let out = assess(&req, &ctx, &|_, _| {}).unwrap();
        out.routes[0].flight_time_s.as_ref().unwrap().mean
    };
    let fast = time(None, None, 10.0);
    let slow = time(None, None, 5.0);
    let mixed = time(Some(10.0), Some(5.0), 7.0);
    assert!(fast < mixed && mixed < slow, "{fast} {mixed} {slow} s");
    assert!(
        (mixed - 0.5 * (fast + slow)).abs() < 0.02 * mixed,
        "{fast} {mixed} {slow} s"
    );
    let mut bad = example("uniform-wind.json", 4);
    bad.routes[0].waypoints[2].speed_mps = Some(45.0);
    let Err(flightrisk::error::UseCaseError::Invalid(errors)) = assess(&bad, &ctx, &|_, _| {})
    else {
        panic!("a 45 m/s leg was accepted");
    };
    assert_eq!(
        errors[0].field, "routes[0].waypoints[2].speed_mps",
        "{errors:?}"
    );
}

/// The integrator table: the energy models answer in total mass, so an airframe far
/// from the Matrice 100's 3.71 kg (2, 6, 10 kg) is refused naming `vehicle.mass_kg` (it used to
/// come out cheaper the heavier it was); a 3.9 kg airframe with the route's 0.25 kg is the
/// fitted one carrying 0.44 kg and is answered as it stands, one past the trained totals with a warning and a decision no
/// better than `uncertain`. A payload of 1.0 kg (twice the heaviest trained) is answered so
/// too, 5 kg is refused, and the payload margin is never `go` past the trained total.
#[test]
fn the_vehicle_envelope_refuses_warns_and_caps_the_verdict() {
    use flightrisk::error::UseCaseError;
    let ctx = uniform_context();
    let with = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut req = serde_json::to_value(example("uniform-wind.json", 32)).unwrap();
        // A generous limit: inside the envelope this route is a clear `go`.
        req["routes"][0]["decision"] = serde_json::json!({"risk_limit": 0.99});
        edit(&mut req["routes"][0]);
        let req: AssessmentRequest = serde_json::from_value(req).unwrap();
        assess(&req, &ctx, &|_, _| {})
    };
    let refused = |edit: &dyn Fn(&mut serde_json::Value)| match with(edit) {
        Err(UseCaseError::Invalid(errors)) => errors[0].clone(),
        other => panic!(
            "accepted: {:?}",
            other.map(|o| o.routes[0].warnings.clone())
        ),
    };
    for kg in [2.0, 6.0, 10.0] {
        let e = refused(&|r| r["vehicle"] = serde_json::json!({"mass_kg": kg}));
        assert_eq!(e.field, "routes[0].vehicle.mass_kg", "{e:?}");
        assert!(e.detail.contains("from 3.21 to 4.71 kg"), "{e:?}");
    }
    let e = refused(&|r| r["payload_kg"] = serde_json::json!(5.0));
    assert_eq!(e.field, "routes[0].payload_kg", "{e:?}");
    assert!(
        e.detail.contains("trained on 3.71 to 4.21 kg in total"),
        "{e:?}"
    );

    let verdict = |r: &flightrisk::assess::dto::RouteAssessment| {
        serde_json::to_value(r.decision.as_ref().unwrap().verdict).unwrap()
    };
    let enveloped = |w: &String| w.starts_with("payload_kg") || w.starts_with("vehicle.mass_kg");
    for edit in [
        &(|_: &mut serde_json::Value| {}) as &dyn Fn(&mut serde_json::Value),
        &|r: &mut serde_json::Value| r["vehicle"] = serde_json::json!({"mass_kg": 3.9}),
    ] {
        let inside = with(edit).unwrap();
        assert_eq!(verdict(&inside.routes[0]), "go");
        assert!(
            !inside.routes[0].warnings.iter().any(enveloped),
            "{:?}",
            inside.routes[0].warnings
        );
    }
    for (edit, field) in [
        (
            &(|r: &mut serde_json::Value| r["payload_kg"] = serde_json::json!(1.0))
                as &dyn Fn(&mut serde_json::Value),
            "payload_kg",
        ),
        (
            &|r: &mut serde_json::Value| r["vehicle"] = serde_json::json!({"mass_kg": 4.4}),
            "vehicle.mass_kg",
        ),
        (
            &|r: &mut serde_json::Value| r["air_density_kgpm3"] = serde_json::json!(1.0),
            "air_density_kgpm3",
        ),
    ] {
        let out = with(edit).unwrap();
        let r = &out.routes[0];
        assert_eq!(verdict(r), "uncertain", "{:?}", r.decision);
        assert!(
            r.warnings
                .iter()
                .any(|w| w.starts_with(&format!("{field}: "))),
            "{field}: {:?}",
            r.warnings
        );
        let reason = &r.decision.as_ref().unwrap().reason;
        assert!(reason.contains("uncertain all the same"), "{reason}");
    }
    // The payload margin stops at the trained 0.5 kg however clear the route is.
    let out = with(&|r| {
        r["limits"] = serde_json::json!({"payload_kg": {"tolerance": 0.05}});
    })
    .unwrap();
    let m = out.routes[0]
        .limits
        .as_ref()
        .unwrap()
        .payload_kg
        .as_ref()
        .unwrap();
    let value = m.value.expect("go as requested");
    assert!(value <= 0.5 && value > 0.4, "{m:?}");
    assert_eq!(m.range[1], 1.0, "searched up to the band: {m:?}");
}

/// Energy rises with the airframe's mass at a fixed route, wind and seed, on both sides of the
/// trained totals (3.71 to 4.21 kg) and across them: the models answer in total mass.
#[test]
fn energy_rises_with_the_airframes_mass() {
    let ctx = uniform_context();
    let energy_kj = |mass_kg: f64| {
        let mut req = serde_json::to_value(example("uniform-wind.json", 32)).unwrap();
        req["routes"][0]["vehicle"] = serde_json::json!({"mass_kg": mass_kg});
        req["routes"][0]["payload_kg"] = serde_json::json!(0.0);
        let req: AssessmentRequest = serde_json::from_value(req).unwrap();
        let out = assess(&req, &ctx, &|_, _| {}).unwrap();
        out.routes[0].energy_kj.as_ref().unwrap().mean
    };
    let masses = [3.25, 3.5, 3.71, 3.85, 4.0, 4.21, 4.4, 4.7];
    let energies: Vec<f64> = masses.iter().map(|&m| energy_kj(m)).collect();
    for (m, e) in masses.windows(2).zip(energies.windows(2)) {
        assert!(
            e[1] > e[0],
            "{} kg: {} kJ, {} kg: {} kJ",
            m[0],
            e[0],
            m[1],
            e[1]
        );
    }
    // About as steep as the trained payloads make it: 0.5 kg more is 10 to 25 % more energy.
    let ratio = energies[5] / energies[2];
    assert!((1.10..1.25).contains(&ratio), "{energies:?}");
}
