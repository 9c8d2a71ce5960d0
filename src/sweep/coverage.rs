//! A coverage sweep: goals in a disc around the take-off point, an out-and-back mission to each,
//! its Monte Carlo risk, and a gridded CVaR map with the area coverable under a risk limit.

use super::mission::{MissionError, MissionSpec, plan_out_and_back, prisms_of};
use crate::assess::dto::{
    AssessmentRequest, BatteryDto, RiskDto, RouteRequest, VehicleDto, WaypointDto, WindDto,
};
use crate::assess::{AssessContext, AssessError, assess};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What a sweep asks. Everything but `site`, `takeoff` and `radius_m` has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// Site with buildings and CFD wind fields.
    pub site: String,
    /// Take-off point, ENU m on the site: `[east_m, north_m]`.
    pub takeoff_m: [f64; 2],
    /// Goals lie within this distance of the take-off point, m.
    pub radius_m: f64,
    /// Goals drawn uniformly in the disc (seeded by `seed`). Default 50.
    #[serde(default = "default_goals")]
    pub goals: usize,
    #[serde(default)]
    pub mission: MissionSpec,
    /// Cruise airspeed, m/s. Default 10.
    #[serde(default = "crate::assess::dto::default_airspeed")]
    pub cruise_airspeed_mps: f64,
    #[serde(default)]
    pub vehicle: VehicleDto,
    #[serde(default)]
    pub payload_kg: f64,
    #[serde(default = "crate::assess::dto::default_density")]
    pub air_density_kgpm3: f64,
    #[serde(default)]
    pub battery: BatteryDto,
    #[serde(default)]
    pub wind: WindDto,
    #[serde(default)]
    pub risk: RiskDto,
    /// Monte Carlo runs per goal. Default 200.
    #[serde(default = "default_runs")]
    pub runs_per_goal: u64,
    /// Seed of the goal draw and of every goal's runs. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// A goal is covered when its CVaR is at most this. Default 0.5.
    #[serde(default = "default_limit")]
    pub risk_limit: f64,
    /// Cell of the gridded CVaR map, m. Default radius / 25.
    #[serde(default)]
    pub map_cell_m: Option<f64>,
}

fn default_goals() -> usize {
    50
}
fn default_runs() -> u64 {
    200
}
fn default_limit() -> f64 {
    0.5
}

/// One goal's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalResult {
    pub east_m: f64,
    pub north_m: f64,
    /// `assessed`, or why not: `outside_site`, `goal_blocked`, `unreachable`, `invalid_route`.
    pub status: String,
    /// Round-trip waypoints `[east_m, north_m, alt_m, hover_s]`.
    pub path: Vec<[f64; 4]>,
    pub route_length_m: Option<f64>,
    pub mean_energy_kj: Option<f64>,
    pub cvar: Option<f64>,
    pub failed_runs: u64,
}

/// CVaR on a grid over the disc: each cell takes the CVaR of its nearest assessed goal
/// (unreachable goals count as risk `max_risk`); cells outside the disc are null.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CvarMap {
    /// South-west corner of cell (0, 0), ENU m.
    pub origin_m: [f64; 2],
    pub cell_m: f64,
    pub nx: usize,
    pub ny: usize,
    /// Row-major, x fastest.
    pub cvar: Vec<Option<f64>>,
}

/// Where the time went, s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepTiming {
    pub wall_s: f64,
    pub planning_s: f64,
    pub simulation_cpu_s: f64,
    pub inference_cpu_s: f64,
}

/// The sweep's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepResult {
    pub site: String,
    pub takeoff_m: [f64; 2],
    pub radius_m: f64,
    pub risk_limit: f64,
    pub goals: Vec<GoalResult>,
    pub map: CvarMap,
    /// Area of the disc whose map CVaR is within the limit, km^2.
    pub coverage_km2: f64,
    /// Share of goals within the limit.
    pub covered_goal_fraction: f64,
    pub timing: SweepTiming,
}

/// A sweep that cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{field}: {detail}")]
    Invalid { field: String, detail: String },
    #[error("engine failure: {0}")]
    Engine(String),
}

fn invalid(field: &str, detail: impl ToString) -> SweepError {
    SweepError::Invalid {
        field: field.into(),
        detail: detail.to_string(),
    }
}

/// Goals uniform in the disc (area-uniform: radius ~ R sqrt(u)).
pub fn sample_goals(centre: [f64; 2], radius_m: f64, count: usize, seed: u64) -> Vec<[f64; 2]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_90a1);
    (0..count)
        .map(|_| {
            let r = radius_m * rng.random::<f64>().sqrt();
            let a = rng.random::<f64>() * std::f64::consts::TAU;
            [centre[0] + r * a.cos(), centre[1] + r * a.sin()]
        })
        .collect()
}

/// Runs the sweep on the current rayon pool; `progress(done_goals, total_goals)`.
pub fn run_sweep(
    req: &SweepRequest,
    ctx: &AssessContext,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SweepResult, SweepError> {
    let started = Instant::now();
    let site = ctx
        .sites
        .get(&req.site)
        .ok_or_else(|| invalid("site", format!("unknown site '{}'", req.site)))?;
    if !(req.radius_m.is_finite() && req.radius_m > 0.0) {
        return Err(invalid("radius_m", "must be a positive number"));
    }
    if !(1..=10_000).contains(&req.goals) {
        return Err(invalid("goals", "must be in [1, 10000]"));
    }
    if !req.takeoff_m.iter().all(|v| v.is_finite()) {
        return Err(invalid("takeoff_m", "must be finite"));
    }
    // Every check before the first goal is flown.
    let max_risk = risk_ceiling(req)?;
    let cell = req.map_cell_m.unwrap_or(req.radius_m / 25.0);
    if !(cell.is_finite() && cell > 0.0 && req.radius_m / cell <= 1000.0) {
        return Err(invalid(
            "map_cell_m",
            "must be positive, at most 1000 cells per radius",
        ));
    }
    let prisms = prisms_of(&site);
    let goals = sample_goals(req.takeoff_m, req.radius_m, req.goals, req.seed);
    let (mut planning_s, mut sim_s, mut inf_s) = (0.0, 0.0, 0.0);
    let mut results = Vec::with_capacity(goals.len());
    for (i, goal) in goals.iter().enumerate() {
        let t = Instant::now();
        let mission = plan_out_and_back(&site, &prisms, req.takeoff_m, *goal, &req.mission);
        planning_s += t.elapsed().as_secs_f64();
        let mut out = GoalResult {
            east_m: goal[0],
            north_m: goal[1],
            status: String::new(),
            path: Vec::new(),
            route_length_m: None,
            mean_energy_kj: None,
            cvar: None,
            failed_runs: 0,
        };
        if !site.contains_horizontally(&crate::math::Vec3::new(goal[0], goal[1], 0.0)) {
            out.status = "outside_site".into();
            results.push(out);
            progress(i + 1, goals.len());
            continue;
        }
        match mission {
            Err(MissionError::TakeoffBlocked) => {
                return Err(invalid("takeoff_m", MissionError::TakeoffBlocked));
            }
            Err(MissionError::Invalid(e)) => return Err(invalid("mission", e)),
            Err(MissionError::GoalBlocked) => out.status = "goal_blocked".into(),
            Err(MissionError::Unreachable(_)) => out.status = "unreachable".into(),
            Ok(m) => {
                out.path = m
                    .waypoints
                    .iter()
                    .map(|(p, h)| [p.x, p.y, p.z, *h])
                    .collect();
                let route = route_request(req, &out.path, i);
                match assess(&route, ctx, &|_, _| {}) {
                    Ok(r) => {
                        let r = &r.routes[0];
                        out.status = "assessed".into();
                        out.route_length_m = Some(r.route_length_m);
                        out.mean_energy_kj = r.energy_kj.as_ref().map(|e| e.mean);
                        out.cvar = Some(r.risk.cvar);
                        out.failed_runs = r.failed_runs;
                        sim_s += r.timing.simulation_cpu_ms / 1e3;
                        inf_s += r.timing.inference_cpu_ms / 1e3;
                    }
                    Err(AssessError::Invalid(e)) => {
                        out.status = "invalid_route".into();
                        tracing::warn!(goal = i, errors = ?e, "sweep goal's route is invalid");
                    }
                    Err(e) => return Err(SweepError::Engine(e.to_string())),
                }
            }
        }
        results.push(out);
        progress(i + 1, goals.len());
    }
    let map = cvar_map(req.takeoff_m, req.radius_m, cell, &results, max_risk);
    let covered_cells = map
        .cvar
        .iter()
        .flatten()
        .filter(|&&c| c <= req.risk_limit)
        .count();
    let covered_goals = results
        .iter()
        .filter(|g| g.cvar.is_some_and(|c| c <= req.risk_limit))
        .count();
    Ok(SweepResult {
        site: req.site.clone(),
        takeoff_m: req.takeoff_m,
        radius_m: req.radius_m,
        risk_limit: req.risk_limit,
        coverage_km2: covered_cells as f64 * cell * cell / 1e6,
        covered_goal_fraction: covered_goals as f64 / results.len() as f64,
        goals: results,
        map,
        timing: SweepTiming {
            wall_s: started.elapsed().as_secs_f64(),
            planning_s,
            simulation_cpu_s: sim_s,
            inference_cpu_s: inf_s,
        },
    })
}

/// The risk an unreachable goal counts as: the profile's maximum, `exp(gamma / lambda) - 1`.
fn risk_ceiling(req: &SweepRequest) -> Result<f64, SweepError> {
    req.risk
        .profile(req.battery.usable_energy_kj)
        .map(|p| p.max_risk())
        .map_err(|e| invalid("risk", e))
}

fn route_request(req: &SweepRequest, path: &[[f64; 4]], goal: usize) -> AssessmentRequest {
    AssessmentRequest {
        routes: vec![RouteRequest {
            id: Some(format!("goal-{goal}")),
            site: Some(req.site.clone()),
            waypoints: path
                .iter()
                .map(|p| WaypointDto {
                    east_m: Some(p[0]),
                    north_m: Some(p[1]),
                    lat_deg: None,
                    lon_deg: None,
                    alt_m: p[2],
                    hover_s: p[3],
                })
                .collect(),
            cruise_airspeed_mps: req.cruise_airspeed_mps,
            vehicle: req.vehicle,
            payload_kg: req.payload_kg,
            air_density_kgpm3: req.air_density_kgpm3,
            battery: req.battery.clone(),
            wind: req.wind.clone(),
            risk: req.risk.clone(),
            runs: req.runs_per_goal,
            seed: req.seed.wrapping_add(goal as u64),
        }],
        histogram_bins: 20,
    }
}

/// Nearest-goal CVaR on cells of the disc.
fn cvar_map(
    centre: [f64; 2],
    radius_m: f64,
    cell_m: f64,
    goals: &[GoalResult],
    max_risk: f64,
) -> CvarMap {
    let n = (2.0 * radius_m / cell_m).ceil() as usize;
    let origin = [centre[0] - radius_m, centre[1] - radius_m];
    let mut cvar = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let c = [
                origin[0] + (i as f64 + 0.5) * cell_m,
                origin[1] + (j as f64 + 0.5) * cell_m,
            ];
            if (c[0] - centre[0]).hypot(c[1] - centre[1]) > radius_m {
                cvar.push(None);
                continue;
            }
            let nearest = goals.iter().min_by(|a, b| {
                let da = (a.east_m - c[0]).hypot(a.north_m - c[1]);
                let db = (b.east_m - c[0]).hypot(b.north_m - c[1]);
                da.total_cmp(&db)
            });
            cvar.push(nearest.map(|g| g.cvar.unwrap_or(max_risk)));
        }
    }
    CvarMap {
        origin_m: origin,
        cell_m,
        nx: n,
        ny: n,
        cvar,
    }
}

/// The sweep as an RFC 7946 FeatureCollection in WGS84: one Point per goal (status, CVaR, mean
/// energy, covered) and one MultiPolygon of the map cells within the risk limit. Needs the
/// site's geo origin.
pub fn sweep_geojson(result: &SweepResult, origin: &crate::math::GeoOrigin) -> serde_json::Value {
    let lonlat = |e: f64, n: f64| {
        let (lat, lon, _) = origin.to_geodetic(&crate::math::Vec3::new(e, n, 0.0));
        [lon, lat]
    };
    let mut features: Vec<serde_json::Value> = result
        .goals
        .iter()
        .map(|g| {
            serde_json::json!({
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": lonlat(g.east_m, g.north_m)},
                "properties": {
                    "status": g.status, "cvar": g.cvar, "mean_energy_kj": g.mean_energy_kj,
                    "covered": g.cvar.is_some_and(|c| c <= result.risk_limit),
                },
            })
        })
        .collect();
    let m = &result.map;
    let cells: Vec<serde_json::Value> = (0..m.nx * m.ny)
        .filter(|&k| m.cvar[k].is_some_and(|c| c <= result.risk_limit))
        .map(|k| {
            let (x0, y0) = (
                m.origin_m[0] + (k % m.nx) as f64 * m.cell_m,
                m.origin_m[1] + (k / m.nx) as f64 * m.cell_m,
            );
            let (x1, y1) = (x0 + m.cell_m, y0 + m.cell_m);
            serde_json::json!([[
                lonlat(x0, y0),
                lonlat(x1, y0),
                lonlat(x1, y1),
                lonlat(x0, y1),
                lonlat(x0, y0)
            ]])
        })
        .collect();
    features.push(serde_json::json!({
        "type": "Feature",
        "geometry": {"type": "MultiPolygon", "coordinates": cells},
        "properties": {"kind": "covered_area", "risk_limit": result.risk_limit, "area_km2": result.coverage_km2},
    }));
    serde_json::json!({"type": "FeatureCollection", "features": features})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goals_are_uniform_in_the_disc_and_seeded() {
        let g = sample_goals([10.0, -5.0], 100.0, 4000, 3);
        assert!(g.iter().all(|p| (p[0] - 10.0).hypot(p[1] + 5.0) <= 100.0));
        // Area-uniform: a quarter of the goals within half the radius.
        let inner = g
            .iter()
            .filter(|p| (p[0] - 10.0).hypot(p[1] + 5.0) <= 50.0)
            .count();
        assert!((inner as f64 / 4000.0 - 0.25).abs() < 0.03, "{inner}");
        assert_eq!(g, sample_goals([10.0, -5.0], 100.0, 4000, 3));
    }

    #[test]
    fn map_takes_the_nearest_goal_and_unreachable_counts_as_max_risk() {
        let goal = |e: f64, cvar: Option<f64>| GoalResult {
            east_m: e,
            north_m: 0.0,
            status: String::new(),
            path: vec![],
            route_length_m: None,
            mean_energy_kj: None,
            cvar,
            failed_runs: 0,
        };
        let m = cvar_map(
            [0.0, 0.0],
            10.0,
            1.0,
            &[goal(-5.0, Some(0.2)), goal(5.0, None)],
            1.0,
        );
        assert_eq!((m.nx, m.ny), (20, 20));
        let at = |i: usize, j: usize| m.cvar[i + 20 * j];
        assert_eq!(at(2, 10), Some(0.2));
        assert_eq!(at(17, 10), Some(1.0));
        assert_eq!(at(0, 0), None, "corner outside the disc");
    }
}
