//! A small coverage sweep on the shipped campus site, end to end: missions around the buildings,
//! Monte Carlo per goal, the CVaR map and the coverable area.

use flightrisk::assess::{AssessContext, Limits};
use flightrisk::site::SiteCatalog;
use flightrisk::sweep::{SweepRequest, run_sweep};
use std::path::Path;
use std::sync::Arc;

#[test]
fn campus_sweep_assesses_reachable_goals_and_maps_them() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let ctx = AssessContext {
        sites: Arc::new(
            SiteCatalog::load(&root.join("no-data"), &root.join("windfields")).unwrap(),
        ),
        model: flightrisk::energy::load_model(&root.join("models/liu.json")).unwrap(),
        limits: Limits::default(),
    };
    let req: SweepRequest = serde_json::from_value(serde_json::json!({
        "site": "campus", "takeoff_m": [-140.0, -115.0], "radius_m": 120.0, "goals": 6,
        "mission": {"cruise_alt_m": 45.0, "band_m": 3.0},
        "wind": {"direction_from_deg": {"mean": 270.0, "std": 10.0}, "speed_mps": {"mean": 2.0, "std": 0.5}},
        "runs_per_goal": 20, "seed": 4, "risk_limit": 0.5, "map_cell_m": 10.0
    }))
    .unwrap();
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let out = run_sweep(&req, &ctx, &|_, _| {
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(out.goals.len(), 6);
    assert_eq!(calls.into_inner(), 6, "progress once per goal");
    let site = ctx.sites.get("campus").unwrap();
    for g in &out.goals {
        if g.status == "assessed" {
            let e = g.mean_energy_kj.unwrap();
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
                ["outside_site", "goal_blocked", "unreachable"].contains(&g.status.as_str()),
                "{}",
                g.status
            );
        }
    }
    assert!(out.goals.iter().any(|g| g.status == "assessed"));
    let inside = out.map.cvar.iter().flatten().count() as f64 * 100.0 / 1e6;
    assert!(out.coverage_km2 <= inside + 1e-12);
    assert!(
        (inside - std::f64::consts::PI * 0.12 * 0.12).abs() < 0.005,
        "{inside} km^2 of map"
    );
}
