//! A small coverage sweep on the shipped campus site, end to end: missions around the buildings,
//! Monte Carlo per goal, the CVaR map and the coverable area.

use flightrisk::assess::AssessContext;
use flightrisk::error::UseCaseError;
use flightrisk::site::SiteCatalog;
use flightrisk::sweep::{
    GoalStatus, SweepRequest, assemble, contour_polygons, run_goals, run_sweep, sweep_geojson,
    sweep_png,
};
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// The shipped sites without the shared data's, and the Liu model.
fn ctx() -> AssessContext {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sites = SiteCatalog::load(&root.join("no-data"), &root.join("windfields")).unwrap();
    crate::common::context("liu.json", sites)
}

fn request(extra: serde_json::Value) -> SweepRequest {
    let mut req = serde_json::json!({
        "site": "campus", "takeoff": {"east_m": -140.0, "north_m": -115.0}, "radius_m": 120.0, "goals": 6,
        "mission": {"cruise_alt_m": 45.0, "band_m": 3.0},
        "wind": {"direction_from_deg": {"mean": 270.0, "std": 10.0}, "speed_mps": {"mean": 2.0, "std": 0.5}},
        "runs_per_goal": 20, "seed": 4, "risk_limit": 0.5, "map_cell_m": 10.0
    });
    for (k, v) in extra.as_object().unwrap() {
        req[k] = v.clone();
    }
    serde_json::from_value(req).unwrap()
}

fn invalid_fields(req: &SweepRequest, ctx: &AssessContext) -> Vec<String> {
    match req.plan(ctx) {
        Err(UseCaseError::Invalid(e)) => e.into_iter().map(|e| e.field).collect(),
        other => panic!(
            "expected a field error, got {:?}",
            other.map(|p| p.goals.len())
        ),
    }
}

#[test]
fn campus_sweep_assesses_reachable_goals_and_maps_them() {
    let ctx = ctx();
    let req = request(serde_json::json!({}));
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let out = run_sweep(&req, &ctx, &|_, _| {
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(out.goals.len(), 6);
    assert_eq!(calls.into_inner(), 6, "progress once per goal");
    let site = ctx.sites.get("campus").unwrap();
    for g in &out.goals {
        if g.status == GoalStatus::Assessed {
            let e = g.energy_kj.as_ref().unwrap().mean;
            assert!(e > 5.0 && e < 200.0, "{e} kJ");
            let pts: Vec<_> = g
                .path
                .iter()
                .map(|p| flightrisk::math::Vec3::new(p[0], p[1], p[2]))
                .collect();
            assert_eq!(pts.first(), pts.last());
            for w in pts.windows(2) {
                assert!(site.first_building_hit(&w[0], &w[1]).is_none());
            }
        } else {
            assert!(
                [
                    GoalStatus::OutsideSite,
                    GoalStatus::GoalBlocked,
                    GoalStatus::Unreachable
                ]
                .contains(&g.status),
                "{:?}",
                g.status
            );
        }
    }
    assert!(out.goals.iter().any(|g| g.status == GoalStatus::Assessed));
    let inside = out.map.cvar.iter().flatten().count() as f64 * 100.0 / 1e6;
    assert!(out.coverage_km2 <= inside + 1e-12);
    // The disc's cells: with data where their centre lies in the site's wind field, none
    // (no data) where it does not.
    let m = &out.map;
    let mut disc_cells = 0;
    for j in 0..m.ny {
        for i in 0..m.nx {
            let c = m.cell_centre(i, j);
            if (c[0] - out.takeoff_m[0]).hypot(c[1] - out.takeoff_m[1]) > out.radius_m {
                continue;
            }
            disc_cells += 1;
            let in_field =
                site.contains_horizontally(&flightrisk::math::Vec3::new(c[0], c[1], 0.0));
            assert_eq!(
                m.cvar[i + m.nx * j].is_some(),
                in_field,
                "cell {i}, {j} at {c:?}"
            );
        }
    }
    let disc = disc_cells as f64 * 100.0 / 1e6;
    assert!(
        (disc - std::f64::consts::PI * 0.12 * 0.12).abs() < 0.005,
        "{disc} km^2 of disc"
    );
    assert!(
        inside < disc,
        "part of the disc lies outside the campus field"
    );
}

/// Chunks of goals run separately (in any order) and assembled give the one-piece answer: what
/// lets a job split a sweep across workers and resume it after a restart.
#[test]
fn chunks_assembled_in_any_order_equal_the_whole_sweep() {
    let ctx = ctx();
    let req = request(serde_json::json!({"goals": 5, "runs_per_goal": 10}));
    let whole = run_sweep(&req, &ctx, &|_, _| {}).unwrap();
    let plan = req.plan(&ctx).unwrap();
    let no = AtomicBool::new(false);
    let mut goals = run_goals(&req, &plan, &ctx, 3..5, &|_| {}, &no).unwrap();
    goals.extend(run_goals(&req, &plan, &ctx, 0..3, &|_| {}, &no).unwrap());
    let chunked = assemble(&req, &plan, goals, whole.timing.wall_s);
    let strip = |mut r: flightrisk::sweep::SweepResult| {
        r.timing = whole.timing.clone();
        for g in &mut r.goals {
            g.timing = Default::default();
        }
        r
    };
    assert_eq!(strip(chunked), strip(whole.clone()));
    let cancelled = AtomicBool::new(true);
    assert!(matches!(
        run_goals(&req, &plan, &ctx, 0..5, &|_| {}, &cancelled),
        Err(UseCaseError::Cancelled)
    ));
}

#[test]
fn bad_sweeps_name_the_field_before_any_goal_is_flown() {
    let ctx = ctx();
    let cases = [
        (serde_json::json!({"radius_m": -1.0}), "radius_m"),
        (serde_json::json!({"goals": 0}), "goals"),
        (serde_json::json!({"site": "atlantis"}), "site"),
        (serde_json::json!({"runs_per_goal": 0}), "runs_per_goal"),
        (
            serde_json::json!({"battery": {"usable_energy_kj": -5.0}}),
            "battery.usable_energy_kj",
        ),
        (
            serde_json::json!({"mission": {"planner": {"batch_size": 100000000}}}),
            "mission.planner.batch_size",
        ),
        (serde_json::json!({"map_cell_m": 0.001}), "map_cell_m"),
        // Take-off outside the site, then inside a building (the campus' first footprint).
        (
            serde_json::json!({"takeoff": {"east_m": 1e6, "north_m": 0.0}}),
            "takeoff",
        ),
        (
            serde_json::json!({"takeoff": {"lat_deg": 40.0, "east_m": 3.0}}),
            "takeoff",
        ),
    ];
    for (extra, field) in cases {
        let fields = invalid_fields(&request(extra.clone()), &ctx);
        assert!(fields.iter().any(|f| f == field), "{extra}: {fields:?}");
    }
    let site = ctx.sites.get("campus").unwrap();
    let b = &site.buildings[0].footprint_m;
    let (e, n) = (
        b.iter().map(|p| p[0]).sum::<f64>() / b.len() as f64,
        b.iter().map(|p| p[1]).sum::<f64>() / b.len() as f64,
    );
    let fields = invalid_fields(
        &request(serde_json::json!({"takeoff": {"east_m": e, "north_m": n}})),
        &ctx,
    );
    assert_eq!(fields, ["takeoff"]);
}

#[test]
fn geojson_and_png_carry_the_map() {
    let ctx = ctx();
    let req = request(serde_json::json!({"goals": 8, "runs_per_goal": 10, "risk_limit": 0.9}));
    let out = run_sweep(&req, &ctx, &|_, _| {}).unwrap();
    let site = ctx.sites.get("campus").unwrap();
    let png = sweep_png(&out, &site).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(png.len() > 10_000, "{} bytes", png.len());
    let origin = site.geo_origin.expect("campus is geo-referenced");
    let gj = sweep_geojson(&out, &origin);
    let features = gj["features"].as_array().unwrap();
    assert_eq!(
        features
            .iter()
            .filter(|f| f["properties"]["kind"] == "goal")
            .count(),
        out.goals.len()
    );
    let contour = features
        .iter()
        .find(|f| f["properties"]["kind"] == "coverage_contour")
        .unwrap();
    let polys = contour_polygons(&out.map, out.risk_limit);
    assert_eq!(
        contour["geometry"]["coordinates"].as_array().unwrap().len(),
        polys.len()
    );
    // WGS84 near the site's origin; the contour's area close to the covered cells' area.
    let lonlat = &features[0]["geometry"]["coordinates"];
    assert!((lonlat[1].as_f64().unwrap() - origin.lat_deg).abs() < 0.01);
    let area = contour["properties"]["contour_area_km2"].as_f64().unwrap();
    assert!(
        (area - out.coverage_km2).abs() <= 0.2 * out.coverage_km2 + 1e-3,
        "{area} vs {}",
        out.coverage_km2
    );
}

/// The shipped examples stay valid sweeps (the city one is the benchmark's request).
#[test]
fn example_sweeps_plan() {
    let ctx = ctx();
    for (name, goals) in [("campus-sweep.json", 20), ("city-sweep.json", 1000)] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples")
            .join(name);
        let req: SweepRequest =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let plan = req.plan(&ctx).unwrap();
        assert_eq!(plan.goals.len(), goals, "{name}");
    }
}

/// A sweep's settings meet the vehicle envelope as a route's do: a payload past the trained
/// 0.5 kg is answered with the warning in the result, one beyond the 1.0 kg band and an
/// airframe far from the Matrice 100's mass are refused naming the field.
#[test]
fn a_sweep_outside_the_vehicle_envelope_warns_or_is_refused() {
    let ctx = ctx();
    let out = run_sweep(
        &request(serde_json::json!({"payload_kg": 0.8, "goals": 2, "runs_per_goal": 8})),
        &ctx,
        &|_, _| {},
    )
    .unwrap();
    assert_eq!(out.warnings.len(), 1, "{:?}", out.warnings);
    assert!(
        out.warnings[0].starts_with("payload_kg: a total mass of 4.51 kg (3.71 kg airframe, 0.8 kg payload) is 0.30 kg above"),
        "{:?}",
        out.warnings
    );
    let inside = run_sweep(
        &request(serde_json::json!({"goals": 2, "runs_per_goal": 8})),
        &ctx,
        &|_, _| {},
    )
    .unwrap();
    assert!(inside.warnings.is_empty(), "{:?}", inside.warnings);
    assert_eq!(
        invalid_fields(&request(serde_json::json!({"payload_kg": 2.0})), &ctx),
        ["payload_kg"]
    );
    assert_eq!(
        invalid_fields(
            &request(serde_json::json!({"vehicle": {"mass_kg": 6.0}})),
            &ctx
        ),
        ["vehicle.mass_kg"]
    );
}
