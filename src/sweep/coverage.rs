//! A coverage sweep: an out-and-back mission to each goal, its Monte Carlo risk, and a gridded
//! CVaR map with the area coverable under a risk limit.
//!
//! Goals are independent and individually seeded, so any subset can run anywhere, in any
//! order, and [`run_goals`] on ranges followed by [`assemble`] gives exactly what
//! [`run_sweep`] gives in one piece. The job runner relies on that to split sweeps into chunks.

use super::dto::{
    CvarMap, GoalEnergy, GoalResult, GoalStatus, GoalTiming, SweepRequest, SweepResult, SweepTiming,
};
use super::mission::MissionError;
use super::request::SweepPlan;
use crate::assess::{AssessContext, ValidRoute, run_route, within_duration};
use crate::error::UseCaseError;
use crate::math::Vec3;
use crate::sim::Route;
use rayon::prelude::*;
use rstar::RTree;
use rstar::primitives::GeomWithData;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// Runs the goals `range` of the plan on the current rayon pool (goals in parallel);
/// `progress(goals_done_in_range)`. Stops with [`UseCaseError::Cancelled`] soon after `cancel`.
pub fn run_goals(
    req: &SweepRequest,
    plan: &SweepPlan,
    ctx: &AssessContext,
    range: Range<usize>,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &AtomicBool,
) -> Result<Vec<GoalResult>, UseCaseError> {
    let done = AtomicUsize::new(0);
    let range = range.start.min(plan.goals.len())..range.end.min(plan.goals.len());
    range
        .into_par_iter()
        .map(|i| {
            if cancel.load(Ordering::Relaxed) {
                return Err(UseCaseError::Cancelled);
            }
            let out = run_goal(req, plan, ctx, i, cancel)?;
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            Ok(out)
        })
        .collect()
}

fn run_goal(
    req: &SweepRequest,
    plan: &SweepPlan,
    ctx: &AssessContext,
    index: usize,
    cancel: &AtomicBool,
) -> Result<GoalResult, UseCaseError> {
    let goal = plan.goals[index];
    if !plan
        .site
        .contains_horizontally(&Vec3::new(goal[0], goal[1], 0.0))
    {
        return Ok(GoalResult::unassessed(index, goal, GoalStatus::OutsideSite));
    }
    let t = Instant::now();
    let mission = plan.missions.plan(plan.takeoff_m, goal, cancel);
    let planning_s = t.elapsed().as_secs_f64();
    let status = match mission {
        Err(MissionError::TakeoffBlocked) => {
            return Err(UseCaseError::invalid(
                "takeoff",
                MissionError::TakeoffBlocked,
            ));
        }
        Err(MissionError::Invalid(e)) => return Err(UseCaseError::invalid("mission", e)),
        Err(MissionError::Cancelled) => return Err(UseCaseError::Cancelled),
        Err(MissionError::GoalBlocked) => Some(GoalStatus::GoalBlocked),
        Err(MissionError::Unreachable(_)) => Some(GoalStatus::Unreachable),
        Ok(_) => None,
    };
    let mut out = GoalResult::unassessed(index, goal, status.unwrap_or(GoalStatus::Assessed));
    out.timing.planning_s = planning_s;
    let Ok(mission) = mission else {
        return Ok(out);
    };
    out.path = mission
        .waypoints
        .iter()
        .map(|(p, h)| [p.x, p.y, p.z, *h])
        .collect();
    let Some(goal_route) = goal_route(req, plan, ctx, &mission, index) else {
        out.status = GoalStatus::InvalidRoute;
        return Ok(out);
    };
    let outcome = match run_route(&goal_route, &|_| {}, cancel) {
        Ok(o) => o,
        Err(UseCaseError::Cancelled) => return Err(UseCaseError::Cancelled),
        Err(e) => return Err(e),
    };
    out.route_length_m = Some(goal_route.scenario.route.length_m());
    out.energy_kj = outcome.energy_kj(ENERGY_BINS)?.map(|e| GoalEnergy {
        mean: e.mean,
        std: e.std,
        p50: e.quantiles.p50,
        p95: e.quantiles.p95,
    });
    out.mean_risk = Some(outcome.risk.mean);
    out.var = Some(outcome.risk.var);
    out.cvar = Some(outcome.risk.cvar);
    out.runs = outcome.mc.runs.len() as u64;
    out.failed_runs = outcome.failed_runs() as u64;
    out.failures = outcome.failures();
    out.timing.simulation_s = outcome.mc.simulation_cpu.as_secs_f64();
    out.timing.inference_s = outcome.mc.inference_cpu.as_secs_f64();
    Ok(out)
}

/// Histogram bins of a goal's energy summary (only its moments and quantiles are kept).
const ENERGY_BINS: usize = 20;

/// The planned round trip as a route flown with the sweep's settings, or `None` (logged) when
/// it is not one the engine flies: outside the site's wind field, or over the run-time cap.
fn goal_route(
    req: &SweepRequest,
    plan: &SweepPlan,
    ctx: &AssessContext,
    mission: &super::mission::Mission,
    index: usize,
) -> Option<ValidRoute> {
    let (points, hovers): (Vec<Vec3>, Vec<f64>) = mission.waypoints.iter().copied().unzip();
    let route = Route::new(points, hovers, req.cruise_airspeed_mps)
        .and_then(|r| r.check_site(&plan.site).map(|()| r))
        .map_err(|e| tracing::warn!(goal = index, error = %e, "sweep goal's route is invalid"))
        .ok()?;
    let valid = plan.settings.with_route(route, req.goal_seed(index));
    within_duration(valid, "", &ctx.limits)
        .map_err(|e| tracing::warn!(goal = index, errors = ?e, "sweep goal's route is too long"))
        .ok()
}

/// The sweep's answer from all its goals' results (any order); `wall_s` is reported as is.
pub fn assemble(
    req: &SweepRequest,
    plan: &SweepPlan,
    mut goals: Vec<GoalResult>,
    wall_s: f64,
) -> SweepResult {
    goals.sort_by_key(|g| g.index);
    let map = cvar_map(
        plan.takeoff_m,
        req.radius_m,
        plan.cell_m,
        &goals,
        plan.max_risk(),
        &|c| plan.site.contains_horizontally(&Vec3::new(c[0], c[1], 0.0)),
    );
    let covered_cells = map
        .cvar
        .iter()
        .flatten()
        .filter(|&&c| c <= req.risk_limit)
        .count();
    let covered_goals = goals.iter().filter(|g| g.within(req.risk_limit)).count();
    let sum = |f: fn(&GoalTiming) -> f64| goals.iter().map(|g| f(&g.timing)).sum::<f64>();
    let timing = SweepTiming {
        wall_s,
        planning_cpu_s: sum(|t| t.planning_s),
        simulation_cpu_s: sum(|t| t.simulation_s),
        inference_cpu_s: sum(|t| t.inference_s),
    };
    let takeoff_wgs84 = plan.site.geo_origin.as_ref().map(|o| {
        let (lat, lon, _) = o.to_geodetic(&Vec3::new(plan.takeoff_m[0], plan.takeoff_m[1], 0.0));
        [lat, lon]
    });
    SweepResult {
        kind: Default::default(),
        site: req.site.clone(),
        warnings: plan.settings.extrapolation_warnings(),
        takeoff_m: plan.takeoff_m,
        takeoff_wgs84,
        radius_m: req.radius_m,
        risk_limit: req.risk_limit,
        max_risk: plan.max_risk(),
        coverage_km2: covered_cells as f64 * plan.cell_m * plan.cell_m / 1e6,
        covered_goal_fraction: covered_goals as f64 / goals.len().max(1) as f64,
        goals,
        map,
        timing,
    }
}

/// The whole sweep on the current rayon pool; `progress(done_goals, total_goals)`.
pub fn run_sweep(
    req: &SweepRequest,
    ctx: &AssessContext,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SweepResult, UseCaseError> {
    let started = Instant::now();
    let plan = req.plan(ctx)?;
    let total = plan.goals.len();
    let goals = run_goals(
        req,
        &plan,
        ctx,
        0..total,
        &|done| progress(done, total),
        &AtomicBool::new(false),
    )?;
    Ok(assemble(req, &plan, goals, started.elapsed().as_secs_f64()))
}

/// Most cells along one side of a sweep's map.
pub const MAX_MAP_SIDE_CELLS: usize = 1000;

/// Cells along one side of the square map around a disc of `radius_m`, `None` when that is not
/// a number of cells or more than [`MAX_MAP_SIDE_CELLS`] (checked before any allocation).
pub fn map_side_cells(radius_m: f64, cell_m: f64) -> Option<usize> {
    let n = (2.0 * radius_m / cell_m).ceil();
    (n.is_finite() && n >= 1.0 && n <= MAX_MAP_SIDE_CELLS as f64).then_some(n as usize)
}

/// Nearest-goal CVaR on cells of the disc; cells whose centre lies outside the site's wind
/// field (`in_field` false) have no data (`None`), like those outside the disc.
fn cvar_map(
    centre: [f64; 2],
    radius_m: f64,
    cell_m: f64,
    goals: &[GoalResult],
    max_risk: f64,
    in_field: &dyn Fn([f64; 2]) -> bool,
) -> CvarMap {
    let n = map_side_cells(radius_m, cell_m).unwrap_or(0);
    let mut map = CvarMap {
        origin_m: [centre[0] - radius_m, centre[1] - radius_m],
        cell_m,
        nx: n,
        ny: n,
        cvar: Vec::with_capacity(n * n),
    };
    // A goal inside a building says nothing of the ground around it, nor does one outside
    // the wind field (its cells have no data); unreachable goals do: nothing there can be
    // flown.
    let informative: Vec<GeomWithData<[f64; 2], Option<f64>>> = goals
        .iter()
        .filter(|g| !matches!(g.status, GoalStatus::GoalBlocked | GoalStatus::OutsideSite))
        .map(|g| GeomWithData::new([g.east_m, g.north_m], g.cvar))
        .collect();
    // An R*-tree: the nearest goal of each cell in log time, for maps of 10^5 cells and 10^4
    // goals.
    let tree = RTree::bulk_load(informative);
    for j in 0..n {
        for i in 0..n {
            let c = map.cell_centre(i, j);
            if (c[0] - centre[0]).hypot(c[1] - centre[1]) > radius_m || !in_field(c) {
                map.cvar.push(None);
                continue;
            }
            let nearest = tree.nearest_neighbor(&c).and_then(|g| g.data);
            map.cvar.push(Some(nearest.unwrap_or(max_risk)));
        }
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The poison sweep: 2 R overflowed to infinity and `as usize` saturated.
    #[test]
    fn map_sizes_are_checked_before_allocating() {
        assert_eq!(map_side_cells(100.0, 8.0), Some(25));
        assert_eq!(map_side_cells(9.5e307, 9.5e307 / 25.0), None);
        assert_eq!(map_side_cells(1e4, 1.0), None);
        assert_eq!(map_side_cells(100.0, f64::NAN), None);
    }

    #[test]
    fn map_takes_the_nearest_goal_skipping_blocked_ones_and_unassessed_count_as_max_risk() {
        let goal = |e: f64, cvar: Option<f64>| GoalResult {
            cvar,
            ..GoalResult::unassessed(0, [e, 0.0], GoalStatus::Assessed)
        };
        let blocked = GoalResult::unassessed(2, [0.0, 9.0], GoalStatus::GoalBlocked);
        let m = cvar_map(
            [0.0, 0.0],
            10.0,
            1.0,
            &[goal(-5.0, Some(0.2)), goal(5.0, None), blocked],
            1.0,
            &|_| true,
        );
        assert_eq!((m.nx, m.ny), (20, 20));
        let at = |i: usize, j: usize| m.cvar[i + 20 * j];
        assert_eq!(at(2, 10), Some(0.2));
        assert_eq!(at(17, 10), Some(1.0));
        assert_eq!(at(0, 0), None, "corner outside the disc");
        // Next to the goal inside a building the cell takes the nearest other goal.
        assert_eq!(at(9, 18), Some(0.2));
        assert_eq!(at(11, 18), Some(1.0));
    }

    /// Cells outside the site's wind field have no data, not the maximum risk, and goals out
    /// there lend their cells nothing.
    #[test]
    fn cells_outside_the_wind_field_have_no_data() {
        let goal = |e: f64, cvar: Option<f64>, status| GoalResult {
            cvar,
            ..GoalResult::unassessed(0, [e, 0.0], status)
        };
        let m = cvar_map(
            [0.0, 0.0],
            10.0,
            1.0,
            &[
                goal(-5.0, Some(0.2), GoalStatus::Assessed),
                goal(8.0, None, GoalStatus::OutsideSite),
            ],
            1.0,
            &|c| c[0] < 3.0,
        );
        let at = |i: usize, j: usize| m.cvar[i + 20 * j];
        assert_eq!(
            at(12, 10),
            Some(0.2),
            "inside the field, nearest informative goal"
        );
        assert_eq!(at(13, 10), None, "east of x = 3: no data");
        assert_eq!(
            at(18, 10),
            None,
            "around the goal outside the field: no data"
        );
    }
}
