//! Deliveries as they are flown: a route that lands on the way, waits, drops its parcel and
//! flies back, assessed on the shipped s-TCN.

use crate::common;

use flightrisk::assess::dto::{AssessmentRequest, RouteAssessment};
use flightrisk::assess::{AssessContext, assess};
use flightrisk::error::UseCaseError;
use flightrisk::site::SiteCatalog;
use serde_json::{Value, json};

fn context() -> AssessContext {
    common::context("s-tcn.json", SiteCatalog::default())
}

const RUNS: u64 = 200;

/// Out 800 m east at 30 m, down onto the drop-off, a minute there, and back: `stop` the drop-off
/// waypoint's extra fields, `payload_kg` carried from the start.
fn out_and_back(payload_kg: f64, stop: Value) -> Value {
    let drop_off = with(json!({"east_m": 800, "north_m": 0, "alt_m": 0}), stop);
    route(
        payload_kg,
        json!([
            {"east_m": 0, "north_m": 0, "alt_m": 0},
            {"east_m": 0, "north_m": 0, "alt_m": 30},
            {"east_m": 800, "north_m": 0, "alt_m": 30},
            drop_off,
            {"east_m": 800, "north_m": 0, "alt_m": 30},
            {"east_m": 0, "north_m": 0, "alt_m": 30},
            {"east_m": 0, "north_m": 0, "alt_m": 0}
        ]),
    )
}

/// The waypoint `w` with the fields of `extra` added.
fn with(mut w: Value, extra: Value) -> Value {
    w.as_object_mut()
        .unwrap()
        .extend(extra.as_object().unwrap().clone());
    w
}

fn route(payload_kg: f64, waypoints: Value) -> Value {
    json!({
        "waypoints": waypoints,
        "payload_kg": payload_kg,
        "wind": {"direction_from_deg": {"mean": 270, "std": 10}, "speed_mps": {"mean": 4, "std": 1}},
        "runs": RUNS,
        "seed": 7
    })
}

fn run(routes: Vec<Value>) -> Vec<RouteAssessment> {
    let req: AssessmentRequest = serde_json::from_value(json!({ "routes": routes })).unwrap();
    assess(&req, &context(), &|_, _| {}).unwrap().routes
}

fn mean_kj(r: &RouteAssessment) -> f64 {
    r.energy_kj.as_ref().unwrap().mean
}

/// Standard error of the mean energy, kJ.
fn se_kj(r: &RouteAssessment) -> f64 {
    r.energy_kj.as_ref().unwrap().std / (r.completed_runs as f64).sqrt()
}

/// A delivery that drops its parcel at the landing costs more than flying empty and less than
/// carrying the parcel back; its segments and its wait add up to its energy; and it costs what
/// its two sorties cost flown as routes of their own with the same seed, within their
/// intervals.
#[test]
fn a_drop_off_costs_between_empty_and_full_and_its_sorties_add_up() {
    let wait = 60.0;
    let out = run(vec![
        out_and_back(0.5, json!({"ground_wait_s": wait, "payload_kg": 0.0})),
        out_and_back(0.5, json!({"ground_wait_s": wait})),
        out_and_back(0.0, json!({"ground_wait_s": wait})),
        route(
            0.5,
            json!([
                {"east_m": 0, "north_m": 0, "alt_m": 0},
                {"east_m": 0, "north_m": 0, "alt_m": 30},
                {"east_m": 800, "north_m": 0, "alt_m": 30},
                {"east_m": 800, "north_m": 0, "alt_m": 0}
            ]),
        ),
        route(
            0.0,
            json!([
                {"east_m": 800, "north_m": 0, "alt_m": 0},
                {"east_m": 800, "north_m": 0, "alt_m": 30},
                {"east_m": 0, "north_m": 0, "alt_m": 30},
                {"east_m": 0, "north_m": 0, "alt_m": 0}
            ]),
        ),
    ]);
    let [drop, full, empty, there, back] = &out[..] else {
        panic!("five routes")
    };
    for r in &out {
        assert_eq!(r.failed_runs, 0, "{:?}", r.failures);
    }
    // Strictly between, by more than four standard errors on either side.
    let apart = |a: &RouteAssessment, b: &RouteAssessment| {
        (mean_kj(b) - mean_kj(a)) / se_kj(a).hypot(se_kj(b))
    };
    assert!(
        apart(empty, drop) > 4.0,
        "{} {}",
        mean_kj(empty),
        mean_kj(drop)
    );
    assert!(
        apart(drop, full) > 4.0,
        "{} {}",
        mean_kj(drop),
        mean_kj(full)
    );
    // Two sorties, one payload each: the parcel out, nothing back.
    let wait_kj = wait * flightrisk::sim::MOTORS_OFF_POWER_W / 1000.0;
    let payloads: Vec<(u64, u64, u64, f64)> = drop
        .segments
        .iter()
        .map(|s| (s.sortie, s.from_waypoint, s.to_waypoint, s.payload_kg))
        .collect();
    assert_eq!(payloads, vec![(0, 0, 3, 0.5), (1, 3, 6, 0.0)]);
    for r in [drop, full, empty] {
        let sum: f64 = r.segments.iter().map(|s| s.energy_kj.mean).sum::<f64>() + wait_kj;
        assert!(
            (sum / mean_kj(r) - 1.0).abs() < 1e-12,
            "{sum} {}",
            mean_kj(r)
        );
    }
    // The battery at the drop-off: what the first sortie used, taken from the usable energy.
    let landing = &drop.landings[..];
    assert_eq!(landing.len(), 1);
    assert_eq!((landing[0].waypoint, landing[0].ground_wait_s), (3, wait));
    assert_eq!(landing[0].ground_wait_energy_kj, wait_kj);
    let used = drop.segments[0].energy_kj.mean;
    assert!((landing[0].energy_used_kj.mean - used).abs() < 1e-9);
    assert!(
        (landing[0].battery_left_kj.mean - (drop.risk.battery_kj - used)).abs() < 1e-9,
        "{:?}",
        landing[0]
    );
    assert!(landing[0].battery_left_kj.p05 < landing[0].battery_left_kj.mean);
    // Its sorties flown alone (same seed: run i draws the same wind and noise).
    let alone = mean_kj(there) + mean_kj(back) + wait_kj;
    let within = 3.0 * se_kj(there).hypot(se_kj(back)).hypot(se_kj(drop));
    assert!(
        (alone - mean_kj(drop)).abs() < within,
        "alone {alone} kJ, together {} kJ (3 se {within})",
        mean_kj(drop)
    );
    // A route without landings or payload changes reports no segments.
    assert!(there.segments.is_empty() && there.landings.is_empty());
}

/// A parcel lowered mid-air (a payload change without a landing) splits the sortie: the
/// flight is one, its segments two, and the energy lies between carrying it all the way and
/// never carrying it.
#[test]
fn a_parcel_lowered_in_a_hover_changes_the_payload_mid_air() {
    let winch = |payload_kg: f64, stop: Value| {
        let w = with(
            json!({"east_m": 800, "north_m": 0, "alt_m": 30, "hover_s": 20}),
            stop,
        );
        route(
            payload_kg,
            json!([
                {"east_m": 0, "north_m": 0, "alt_m": 0},
                {"east_m": 0, "north_m": 0, "alt_m": 30},
                w,
                {"east_m": 0, "north_m": 0, "alt_m": 30},
                {"east_m": 0, "north_m": 0, "alt_m": 0}
            ]),
        )
    };
    let out = run(vec![
        winch(0.5, json!({"payload_kg": 0.0})),
        winch(0.5, json!({})),
        winch(0.0, json!({})),
    ]);
    let [drop, full, empty] = &out[..] else {
        panic!("three routes")
    };
    let segments: Vec<(u64, u64, u64, f64)> = drop
        .segments
        .iter()
        .map(|s| (s.sortie, s.from_waypoint, s.to_waypoint, s.payload_kg))
        .collect();
    assert_eq!(segments, vec![(0, 0, 2, 0.5), (0, 2, 4, 0.0)]);
    assert!(drop.landings.is_empty() && full.segments.is_empty());
    assert!(mean_kj(empty) < mean_kj(drop) && mean_kj(drop) < mean_kj(full));
    let sum: f64 = drop.segments.iter().map(|s| s.energy_kj.mean).sum();
    assert!((sum / mean_kj(drop) - 1.0).abs() < 1e-12);
}

/// A landing or payload that cannot be flown is refused naming the waypoint's field.
#[test]
fn landings_and_payloads_that_cannot_be_flown_name_their_field() {
    let wp =
        |alt: f64, extra: Value| with(json!({"east_m": 100, "north_m": 0, "alt_m": alt}), extra);
    let cases = [
        (
            wp(30.0, json!({"ground_wait_s": 10})),
            "routes[0].waypoints[2].alt_m",
            "on the ground",
        ),
        (
            wp(0.0, json!({"ground_wait_s": 10, "hover_s": 5})),
            "routes[0].waypoints[2].hover_s",
            "time on the ground is its wait",
        ),
        (
            wp(0.0, json!({"ground_wait_s": -1})),
            "routes[0].waypoints[2].ground_wait_s",
            "-1 s",
        ),
        (
            wp(30.0, json!({"payload_kg": -0.5})),
            "routes[0].waypoints[2].payload_kg",
            "[0, 50]",
        ),
        (
            wp(30.0, json!({"payload_kg": 30})),
            "routes[0].waypoints[2].payload_kg",
            "beyond what the DJI Matrice 100 energy model answers for",
        ),
    ];
    for (bad, field, says) in cases {
        let r = route(
            0.0,
            json!([
                {"east_m": 0, "north_m": 0, "alt_m": 0},
                {"east_m": 0, "north_m": 0, "alt_m": 30},
                bad,
                {"east_m": 100, "north_m": 0, "alt_m": 30},
                {"east_m": 0, "north_m": 0, "alt_m": 0}
            ]),
        );
        let req: AssessmentRequest = serde_json::from_value(json!({ "routes": [r] })).unwrap();
        let Err(UseCaseError::Invalid(errors)) = assess(&req, &context(), &|_, _| {}) else {
            panic!("{bad} was accepted");
        };
        assert_eq!(errors[0].field, field, "{bad}: {errors:?}");
        assert!(errors[0].detail.contains(says), "{bad}: {errors:?}");
    }
    // A landing at the route's first or last waypoint is not a stop on the way.
    let r = route(
        0.0,
        json!([
            {"east_m": 0, "north_m": 0, "alt_m": 0, "ground_wait_s": 5},
            {"east_m": 0, "north_m": 0, "alt_m": 30}
        ]),
    );
    let req: AssessmentRequest = serde_json::from_value(json!({ "routes": [r] })).unwrap();
    let Err(UseCaseError::Invalid(errors)) = assess(&req, &context(), &|_, _| {}) else {
        panic!("a landing at the start was accepted");
    };
    assert_eq!(errors[0].field, "routes[0].waypoints[0].ground_wait_s");
    // A payload picked up on the way that the airframe cannot lift names the vehicle's thrust
    // and the waypoint (1 kg is within the energy model's band; 50 N lifts the airframe alone).
    let mut r = out_and_back(0.0, json!({"ground_wait_s": 30, "payload_kg": 1.0}));
    r["vehicle"] = json!({"max_thrust_n": 50.0});
    let req: AssessmentRequest = serde_json::from_value(json!({ "routes": [r] })).unwrap();
    let Err(UseCaseError::Invalid(errors)) = assess(&req, &context(), &|_, _| {}) else {
        panic!("an unliftable pick-up was accepted");
    };
    assert_eq!(
        errors[0].field, "routes[0].vehicle.max_thrust_n",
        "{errors:?}"
    );
    assert!(
        errors[0]
            .detail
            .contains("with the 1 kg payload of waypoints[3].payload_kg"),
        "{errors:?}"
    );
}

/// PX4's package delivery plan, assessed with a 0.5 kg parcel: two sorties, the parcel out and
/// nothing back (or what a `release_kg` of 0.2 leaves), and the battery at the drop-off.
#[test]
fn px4s_delivery_plan_is_assessed_as_two_sorties() {
    let content = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/missions/px4-triangle-gripper-package-delivery.plan"),
    )
    .unwrap();
    let mission = |release: Option<f64>| {
        let mut m = json!({"format": "qgc_plan", "content": content});
        if let Some(kg) = release {
            m["release_kg"] = json!(kg);
        }
        json!({"mission": m, "payload_kg": 0.5, "runs": 16, "seed": 3})
    };
    let out = run(vec![mission(None), mission(Some(0.2))]);
    for (r, back_kg) in out.iter().zip([0.0, 0.3]) {
        let p: Vec<(u64, f64)> = r
            .segments
            .iter()
            .map(|s| (s.sortie, s.payload_kg))
            .collect();
        assert_eq!(p, vec![(0, 0.5), (1, back_kg)], "{:?}", r.segments);
        assert_eq!(r.landings.len(), 1);
        assert_eq!(r.landings[0].waypoint, 4);
    }
    assert!(mean_kj(&out[0]) < mean_kj(&out[1]));
}

/// The ground power while waiting with the motors off is what the Matrice 100 drew after its
/// motors stopped on the raw flight 6: the median of the rows after the last one above 50 W,
/// less the first ten (the motors spinning down).
#[test]
fn the_motors_off_power_is_the_one_measured_after_landing() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let text = std::fs::read_to_string(data.join("m100-energy/raw-sample/6.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (v, i) = (col("battery_voltage"), col("battery_current"));
    let power: Vec<f64> = lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            f[v] * f[i]
        })
        .collect();
    let last_motor = power.iter().rposition(|p| *p > 50.0).unwrap();
    let mut after = power[last_motor + 10..].to_vec();
    assert!(after.len() > 100, "{} rows after landing", after.len());
    after.sort_by(f64::total_cmp);
    let median = after[after.len() / 2];
    assert!(
        (median - flightrisk::sim::MOTORS_OFF_POWER_W).abs() < 0.1,
        "median {median} W after landing"
    );
}

/// A fleet query: five packs on one delivery share its simulated flights (the energy is the
/// same, the risk is recomputed with each battery), so a pack equal to the route's own answers
/// exactly the route's risk, a bigger pack less, a smaller one more; a candidate with another
/// payload flies a Monte Carlo of its own, the same as that payload's route with the seed.
#[test]
fn a_fleet_query_shares_the_flights_and_answers_each_pack() {
    let pack = |id: &str, soc: f64| json!({"id": id, "battery": {"capacity_wh": 129.96, "state_of_charge": soc}});
    let mut delivery = out_and_back(0.5, json!({"ground_wait_s": 30, "payload_kg": 0.0}));
    delivery["battery"] = json!({"capacity_wh": 129.96, "state_of_charge": 0.8});
    delivery["decision"] = json!({"risk_limit": 0.5, "reserve_share": 0.25});
    delivery["candidates"] = json!([
        pack("same", 0.8),
        pack("full", 1.0),
        pack("half", 0.5),
        pack("low", 0.3),
        pack("nearly-empty", 0.12),
        {"id": "heavier", "battery": {"capacity_wh": 129.96, "state_of_charge": 0.8}, "payload_kg": 0.75}
    ]);
    let mut heavier = delivery.clone();
    heavier["payload_kg"] = json!(0.75);
    heavier.as_object_mut().unwrap().remove("candidates");
    let out = run(vec![delivery, heavier]);
    let (r, h) = (&out[0], &out[1]);
    let c = &r.candidates;
    assert_eq!(c.len(), 6);
    let ids: Vec<&str> = c.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(
        ids,
        ["same", "full", "half", "low", "nearly-empty", "heavier"]
    );
    for k in &c[..5] {
        assert!(k.shares_route_flights, "{}", k.id);
        assert!((k.energy_kj_mean.unwrap() / mean_kj(r) - 1.0).abs() < 1e-12);
    }
    // The route's own pack: the route's risk, bit for bit.
    assert_eq!((c[0].cvar, c[0].cvar_ci95), (r.risk.cvar, r.risk.cvar_ci95));
    assert_eq!(c[0].decision, r.decision);
    // More charge, less risk.
    assert!(c[1].cvar < c[0].cvar && c[0].cvar < c[2].cvar && c[2].cvar < c[3].cvar);
    let verdict = |k: &flightrisk::assess::dto::CandidateReport| {
        serde_json::to_value(k.decision.as_ref().unwrap().verdict).unwrap()
    };
    assert_eq!(verdict(&c[1]), json!("go"));
    assert_eq!(verdict(&c[4]), json!("no_go"), "{:?}", c[4]);
    // What the request flew, for the server's cost per flight-second: the route's runs and the
    // heavier candidate's, about as long.
    let flown =
        flightrisk::assess::flight_seconds_flown(&flightrisk::assess::dto::AssessmentResponse {
            kind: Default::default(),
            routes: vec![r.clone()],
        });
    let route_s = RUNS as f64 * r.flight_time_s.as_ref().unwrap().mean;
    assert!((flown / (2.0 * route_s) - 1.0).abs() < 1e-12, "{flown} s");
    // Another payload: its own Monte Carlo, the same runs as that route's.
    assert!(!c[5].shares_route_flights);
    assert!((c[5].energy_kj_mean.unwrap() / mean_kj(h) - 1.0).abs() < 1e-12);
    assert_eq!(c[5].cvar, h.risk.cvar);
    // Bad candidates name their field.
    let mut bad = out_and_back(0.5, json!({"ground_wait_s": 30}));
    bad["candidates"] = json!([
        {"id": "a", "battery": {"capacity_wh": -1, "state_of_charge": 0.5}},
        {"id": "b", "payload_kg": 60}
    ]);
    let req: AssessmentRequest = serde_json::from_value(json!({ "routes": [bad] })).unwrap();
    let Err(UseCaseError::Invalid(errors)) = assess(&req, &context(), &|_, _| {}) else {
        panic!("bad candidates were accepted");
    };
    let fields: Vec<&str> = errors.iter().map(|e| e.field.as_str()).collect();
    assert_eq!(
        fields,
        [
            "routes[0].candidates[0].battery.capacity_wh",
            "routes[0].candidates[1].payload_kg"
        ],
        "{errors:?}"
    );
}

/// docs/api.md's dispatcher path: `examples/fleet-dispatch.json` (the drop-off plan, five
/// packs) answers two sorties, the battery at the drop-off, and a verdict per pack ordered by
/// charge. Fewer runs than docs/api.md's 300; the shape and the ordering do not depend on them.
#[test]
fn the_fleet_dispatch_example_answers_per_pack() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fleet-dispatch.json"),
    )
    .unwrap();
    let mut req: AssessmentRequest = serde_json::from_str(&text).unwrap();
    req.routes[0].runs = flightrisk::assess::dto::RunsDto::Fixed(64);
    let out = assess(&req, &context(), &|_, _| {}).unwrap();
    let r = &out.routes[0];
    assert_eq!(r.failed_runs, 0, "{:?}", r.failures);
    let seg: Vec<(u64, f64)> = r
        .segments
        .iter()
        .map(|s| (s.sortie, s.payload_kg))
        .collect();
    assert_eq!(seg, vec![(0, 0.5), (1, 0.0)]);
    assert_eq!(r.landings.len(), 1);
    assert_eq!(r.landings[0].ground_wait_s, 30.0);
    let c = &r.candidates;
    assert_eq!(c.len(), 5);
    assert!(c.iter().all(|c| c.shares_route_flights));
    // Less charge, no less risk (packs past the reserve all sit at the maximum risk,
    // exp(ln 2) - 1 for each: 1 give or take a rounding).
    for w in c.windows(2) {
        assert!(
            w[0].battery_kj > w[1].battery_kj && w[0].cvar <= w[1].cvar + 1e-12,
            "{w:?}"
        );
    }
    let verdict = |k: &flightrisk::assess::dto::CandidateReport| {
        serde_json::to_value(k.decision.as_ref().unwrap().verdict).unwrap()
    };
    assert_eq!(verdict(&c[4]), json!("no_go"));
}
