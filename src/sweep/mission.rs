//! The out-and-back delivery mission to one goal: take off vertically, cruise around the
//! site's buildings (BIT* in a cruise band, then shortcut), hover at the goal, fly the same path
//! back, land where it took off. Operators return to base, so the risk is of the round trip.

use super::dto::MissionSpec;
use crate::math::Vec3;
use crate::plan::{
    Bounds, EuclideanCost, PlanError, PrismWorld, Validity, plan_cancellable, shortcut,
};
use crate::site::Site;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

impl MissionSpec {
    /// The planner's samples for `goals` goals, at most [`MAX_PLANNER_SAMPLES_PER_SWEEP`]: the
    /// planning work of a sweep, bounded before it is accepted.
    pub fn validate_sweep_planning(&self, goals: usize) -> Result<(), (&'static str, String)> {
        let samples = goals as u128 * (self.planner.batch_size * self.planner.max_batches) as u128;
        if samples > MAX_PLANNER_SAMPLES_PER_SWEEP as u128 {
            return Err((
                "planner",
                format!(
                    "{goals} goals x {} samples = {samples} planner samples; a sweep may plan at most {MAX_PLANNER_SAMPLES_PER_SWEEP}",
                    self.planner.batch_size * self.planner.max_batches
                ),
            ));
        }
        Ok(())
    }

    /// The field (relative to the mission) at fault and why, for settings that are out of range
    /// or would make planning unbounded.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let range = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !(self.cruise_alt_m.is_finite()
            && self.cruise_alt_m > 0.0
            && self.cruise_alt_m <= 1000.0)
        {
            return Err(("cruise_alt_m", "must be in (0, 1000]".into()));
        }
        if !(self.band_m.is_finite() && self.band_m >= 0.0 && self.band_m < self.cruise_alt_m) {
            return Err(("band_m", "must be >= 0 and below cruise_alt_m".into()));
        }
        if !range(self.margin_m, 0.0, 100.0) {
            return Err(("margin_m", "must be in [0, 100]".into()));
        }
        if !range(self.hover_at_goal_s, 0.0, 3600.0) {
            return Err(("hover_at_goal_s", "must be in [0, 3600]".into()));
        }
        let p = &self.planner;
        if !(1..=10_000).contains(&p.batch_size) {
            return Err(("planner.batch_size", "must be in [1, 10000]".into()));
        }
        if !(1..=1000).contains(&p.max_batches) {
            return Err(("planner.max_batches", "must be in [1, 1000]".into()));
        }
        if p.batch_size * p.max_batches > MAX_PLANNER_SAMPLES_PER_GOAL {
            return Err((
                "planner",
                format!(
                    "batch_size x max_batches = {} samples per goal; at most {MAX_PLANNER_SAMPLES_PER_GOAL}",
                    p.batch_size * p.max_batches
                ),
            ));
        }
        if p.time_budget_s.is_some_and(|t| !range(t, 0.0, 60.0)) {
            return Err(("planner.time_budget_s", "must be in [0, 60]".into()));
        }
        if p.stall_batches.is_some_and(|k| !(1..=1000).contains(&k)) {
            return Err(("planner.stall_batches", "must be in [1, 1000]".into()));
        }
        if !range(p.rewire_factor, 1e-3, 100.0) {
            return Err(("planner.rewire_factor", "must be in [0.001, 100]".into()));
        }
        Ok(())
    }
}

/// Most BIT* samples for one goal (batch size x batches; the default is 100 x 50 = 5000).
pub const MAX_PLANNER_SAMPLES_PER_GOAL: usize = 100_000;

/// Most BIT* samples of one sweep over all its goals (10000 goals at the default 5000).
pub const MAX_PLANNER_SAMPLES_PER_SWEEP: usize = 50_000_000;

/// A planned round trip, ENU m.
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    /// Waypoints and the hover at each, s: take-off on the ground, climb, cruise, goal (hover),
    /// cruise back, land.
    pub waypoints: Vec<(Vec3, f64)>,
    /// Horizontal-and-vertical length of the outbound half, m.
    pub outbound_m: f64,
}

/// Why a goal has no mission.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error("take-off point is not clear for a vertical climb to the cruise altitude")]
    TakeoffBlocked,
    #[error("the goal is inside or too close to a building, or outside the site")]
    GoalBlocked,
    #[error("no path to the goal around the buildings ({0})")]
    Unreachable(PlanError),
    #[error("invalid mission settings: {0}")]
    Invalid(String),
    #[error("planning was cancelled")]
    Cancelled,
}

/// A site's buildings as the planner's world, for one validated mission spec: built once per
/// sweep (the spec checked, the buildings inflated by its margin) and asked for every goal's
/// round trip.
#[derive(Debug, Clone)]
pub struct MissionPlanner {
    site: Arc<Site>,
    spec: MissionSpec,
    world: PrismWorld,
}

impl MissionPlanner {
    /// The planner of `spec` on `site`; [`MissionError::Invalid`] for a spec out of its ranges.
    pub fn new(site: Arc<Site>, spec: &MissionSpec) -> Result<Self, MissionError> {
        spec.validate()
            .map_err(|(field, detail)| MissionError::Invalid(format!("{field}: {detail}")))?;
        let (lo, hi) = site.bounds_m();
        let bounds = Bounds::new(
            Vec3::new(lo.x, lo.y, spec.cruise_alt_m - spec.band_m),
            Vec3::new(hi.x, hi.y, spec.cruise_alt_m + spec.band_m),
        )
        .map_err(|e| MissionError::Invalid(e.to_string()))?;
        let world = PrismWorld::new(site.buildings.clone(), spec.margin_m, bounds)
            .map_err(|e| MissionError::Invalid(e.to_string()))?;
        Ok(Self {
            site,
            spec: spec.clone(),
            world,
        })
    }

    /// Plans the round trip from `takeoff` to `goal` (ENU, ground level).
    pub fn plan(
        &self,
        takeoff: [f64; 2],
        goal: [f64; 2],
        cancel: &AtomicBool,
    ) -> Result<Mission, MissionError> {
        let (site, spec, world) = (&*self.site, &self.spec, &self.world);
        let at_alt = |p: [f64; 2]| Vec3::new(p[0], p[1], spec.cruise_alt_m);
        let ground = |p: [f64; 2]| Vec3::new(p[0], p[1], 0.0);
        // The climb and the landing are vertical: clear of buildings from the ground up.
        let clear_column = |p: [f64; 2]| {
            site.first_building_hit(&ground(p), &at_alt(p)).is_none()
                && world.point_valid(&at_alt(p))
        };
        if !clear_column(takeoff) {
            return Err(MissionError::TakeoffBlocked);
        }
        if !clear_column(goal) {
            return Err(MissionError::GoalBlocked);
        }
        let (start, end) = (at_alt(takeoff), at_alt(goal));
        let path = plan_cancellable(
            &start,
            &end,
            world,
            &EuclideanCost,
            &(&spec.planner).into(),
            cancel,
        )
        .map_err(|e| match e {
            PlanError::GoalInvalid => MissionError::GoalBlocked,
            PlanError::StartInvalid => MissionError::TakeoffBlocked,
            PlanError::Cancelled => MissionError::Cancelled,
            other => MissionError::Unreachable(other),
        })?;
        let path = shortcut(&path, world);
        let mut waypoints = vec![(ground(takeoff), 0.0)];
        let n = path.waypoints.len();
        for (i, p) in path.waypoints.iter().enumerate() {
            let hover = if i + 1 == n {
                spec.hover_at_goal_s
            } else {
                0.0
            };
            waypoints.push((*p, hover));
        }
        waypoints.extend(path.waypoints.iter().rev().skip(1).map(|p| (*p, 0.0)));
        waypoints.push((ground(takeoff), 0.0));
        Ok(Mission {
            waypoints,
            outbound_m: spec.cruise_alt_m + path.length_m,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Prism;
    use crate::wind::{DirectionalField, VectorGrid};

    /// The round trip from `takeoff` to `goal` on `site`, planned as a sweep plans it.
    fn plan_out_and_back(
        site: &Site,
        takeoff: [f64; 2],
        goal: [f64; 2],
        spec: &MissionSpec,
        cancel: &AtomicBool,
    ) -> Result<Mission, MissionError> {
        MissionPlanner::new(Arc::new(site.clone()), spec)?.plan(takeoff, goal, cancel)
    }

    fn site_with_wall() -> Site {
        let grid = |v: f32| {
            VectorGrid::new(
                Vec3::new(-100.0, -100.0, 0.0),
                Vec3::repeat(50.0),
                [5, 5, 2],
                vec![[v, 0.0, 0.0]; 50],
            )
            .unwrap()
        };
        Site {
            name: "t".into(),
            description: "test".into(),
            field: Arc::new(
                DirectionalField::new(vec![0.0, 180.0], vec![grid(1.0), grid(2.0)], 10.0).unwrap(),
            ),
            geo_origin: None,
            buildings: vec![
                // A 60 m tall wall across the middle with the goal behind it.
                Prism {
                    footprint_m: vec![[-10.0, -80.0], [10.0, -80.0], [10.0, 80.0], [-10.0, 80.0]],
                    height_m: 60.0,
                },
                Prism {
                    footprint_m: vec![[60.0, 60.0], [80.0, 60.0], [80.0, 80.0], [60.0, 80.0]],
                    height_m: 20.0,
                },
            ],
        }
    }

    #[test]
    fn round_trip_goes_around_the_wall_and_back() {
        let site = site_with_wall();
        let m = plan_out_and_back(
            &site,
            [-60.0, 0.0],
            [60.0, 0.0],
            &MissionSpec::default(),
            &AtomicBool::new(false),
        )
        .unwrap();
        let pts: Vec<Vec3> = m.waypoints.iter().map(|w| w.0).collect();
        assert_eq!(pts.first(), pts.last(), "lands where it took off");
        assert_eq!(pts[0].z, 0.0);
        // Independent check: no segment enters a building.
        for w in pts.windows(2) {
            assert!(
                site.first_building_hit(&w[0], &w[1]).is_none(),
                "{:?} -> {:?}",
                w[0],
                w[1]
            );
        }
        // The goal hover sits at the goal, and the detour is longer than the straight 120 m.
        let goal = m.waypoints.iter().find(|w| w.1 > 0.0).unwrap();
        assert!((goal.0.x - 60.0).abs() < 1e-9 && goal.0.y.abs() < 1e-9);
        assert!(m.outbound_m > 40.0 + 120.0 + 20.0, "{}", m.outbound_m);
        assert!(
            m.outbound_m < 40.0 + 2.0 * ((70.0f64).hypot(90.0)) + 1.0,
            "{}",
            m.outbound_m
        );
    }

    #[test]
    fn blocked_goals_and_take_offs_are_reported() {
        let site = site_with_wall();
        let spec = MissionSpec::default();
        assert_eq!(
            plan_out_and_back(
                &site,
                [-60.0, 0.0],
                [0.0, 0.0],
                &spec,
                &AtomicBool::new(false)
            ),
            Err(MissionError::GoalBlocked)
        );
        // A low building is fine to fly over but not to take off from.
        assert_eq!(
            plan_out_and_back(
                &site,
                [70.0, 70.0],
                [-60.0, 0.0],
                &spec,
                &AtomicBool::new(false)
            ),
            Err(MissionError::TakeoffBlocked)
        );
        let bad = MissionSpec {
            cruise_alt_m: f64::NAN,
            ..spec
        };
        assert!(matches!(
            plan_out_and_back(
                &site,
                [-60.0, 0.0],
                [60.0, 0.0],
                &bad,
                &AtomicBool::new(false)
            ),
            Err(MissionError::Invalid(_))
        ));
    }

    /// Planning is bounded before a sweep is accepted: per goal (10000 x 1000 samples were
    /// accepted) and over the sweep's goals.
    #[test]
    fn planning_work_is_bounded() {
        let mut spec = MissionSpec::default();
        assert!(spec.validate().is_ok());
        assert!(spec.validate_sweep_planning(10_000).is_ok());
        spec.planner.batch_size = 10_000;
        spec.planner.max_batches = 1000;
        assert_eq!(spec.validate().unwrap_err().0, "planner");
        spec.planner.batch_size = 1000;
        spec.planner.max_batches = 100;
        assert!(spec.validate().is_ok());
        assert_eq!(spec.validate_sweep_planning(1000).unwrap_err().0, "planner");
    }
}
