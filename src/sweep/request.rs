//! What a sweep asks, and its validation into a [`SweepPlan`]: every check runs before the
//! first goal is flown, so a job never fails half-way on a bad field.

use super::dto::{GoalLayout, PointDto, SweepRequest};
use super::mission::MissionPlanner;
use crate::assess::{
    AssessContext, FieldError, FlightSettings, FlightSettingsDto, validate_settings,
};
use crate::error::UseCaseError;
use crate::math::{GeoOrigin, Vec3};
use crate::sim::{Route, RouteError};
use crate::site::Site;
use rand::{RngExt, SeedableRng};
use std::sync::Arc;

/// Most goals in one sweep.
pub const MAX_GOALS: usize = 10_000;
/// Smallest sweep radius, m: a disc smaller than the vehicle holds no distinct goals.
pub const MIN_RADIUS_M: f64 = 1.0;
/// Most map cells across the disc's radius.
const MAX_CELLS_PER_RADIUS: f64 = 200.0;

/// Distance from `takeoff_m` to the farthest corner of the site's horizontal bounds, m: a
/// larger disc adds only goals outside the site.
fn site_reach_m(site: &Site, takeoff_m: [f64; 2]) -> f64 {
    let (lo, hi) = site.bounds_m();
    [lo.x, hi.x]
        .into_iter()
        .flat_map(|x| [lo.y, hi.y].map(|y| (x - takeoff_m[0]).hypot(y - takeoff_m[1])))
        .fold(0.0, f64::max)
}

/// A validated sweep: its site, goals and map geometry.
#[derive(Debug, Clone)]
pub struct SweepPlan {
    pub site: Arc<Site>,
    /// Take-off, ENU m.
    pub takeoff_m: [f64; 2],
    /// Goals, ENU m, in a fixed order: goal `i` is always the same point.
    pub goals: Vec<[f64; 2]>,
    pub cell_m: f64,
    /// Vehicle, wind, battery, risk and runs, validated once; every goal's round trip is flown
    /// with them.
    pub settings: FlightSettings,
    /// The mission spec on the site's buildings, validated and built once; every goal's round
    /// trip is planned by it.
    pub missions: MissionPlanner,
}

impl SweepPlan {
    /// The risk an unassessed goal counts as: the profile's maximum.
    pub fn max_risk(&self) -> f64 {
        self.settings.risk_profile().max_risk()
    }
}

impl SweepRequest {
    /// Checks every field and places the goals.
    pub fn plan(&self, ctx: &AssessContext) -> Result<SweepPlan, UseCaseError> {
        let site = ctx.sites.get(&self.site).ok_or_else(|| {
            UseCaseError::invalid("site", format!("unknown site '{}'", self.site))
        })?;
        let takeoff_m = resolve_point(&self.takeoff, site.geo_origin.as_ref(), "takeoff")?;
        let max_radius_m = site_reach_m(&site, takeoff_m);
        if !(self.radius_m.is_finite()
            && self.radius_m >= MIN_RADIUS_M
            && self.radius_m <= max_radius_m)
        {
            return Err(UseCaseError::invalid(
                "radius_m",
                format!(
                    "must be at least {MIN_RADIUS_M} m and at most {max_radius_m:.0} m: the farthest corner of \
site '{}' from the take-off point (every goal beyond it is outside the site)",
                    self.site
                ),
            ));
        }
        if !(1..=MAX_GOALS).contains(&self.goals) {
            return Err(UseCaseError::invalid(
                "goals",
                format!("must be in [1, {MAX_GOALS}]"),
            ));
        }
        if !(self.risk_limit.is_finite() && self.risk_limit >= 0.0) {
            return Err(UseCaseError::invalid("risk_limit", "must be a number >= 0"));
        }
        let cell_m = self.map_cell_m.unwrap_or(self.radius_m / 25.0);
        if !(cell_m.is_finite()
            && cell_m > 0.0
            && self.radius_m / cell_m <= MAX_CELLS_PER_RADIUS
            && super::coverage::map_side_cells(self.radius_m, cell_m).is_some())
        {
            return Err(UseCaseError::invalid(
                "map_cell_m",
                format!("must be positive, at most {MAX_CELLS_PER_RADIUS} cells per radius"),
            ));
        }
        self.mission
            .validate()
            .and_then(|()| self.mission.validate_sweep_planning(self.goals))
            .map_err(|(f, d)| UseCaseError::invalid(&format!("mission.{f}"), d))?;
        let missions = MissionPlanner::new(site.clone(), &self.mission)
            .map_err(|e| UseCaseError::invalid("mission", e))?;
        let mut settings = validate_settings(self.flight_settings(), "", Some(site.clone()), ctx)
            .map_err(|errors| {
            let field = |e: FieldError| match e.field.as_str() {
                "runs" => FieldError {
                    field: "runs_per_goal".into(),
                    detail: e.detail,
                },
                _ => e,
            };
            UseCaseError::Invalid(errors.into_iter().map(field).collect())
        })?;
        settings
            .cruise_speed_in_envelope(self.cruise_airspeed_mps)
            .map_err(|why| UseCaseError::invalid("cruise_airspeed_mps", why))?;
        check_takeoff_column(
            &site,
            takeoff_m,
            self.mission.cruise_alt_m,
            self.cruise_airspeed_mps,
        )?;
        let goals = match self.goal_layout {
            GoalLayout::Uniform => sample_goals(takeoff_m, self.radius_m, self.goals, self.seed),
            GoalLayout::Grid => grid_goals(takeoff_m, self.radius_m, self.goals),
        };
        if goals.is_empty() {
            return Err(UseCaseError::invalid(
                "goals",
                "a grid this coarse has no goal in the disc but the take-off point; ask for more",
            ));
        }
        Ok(SweepPlan {
            site,
            takeoff_m,
            goals,
            cell_m,
            settings,
            missions,
        })
    }

    /// The fields a sweep shares with a route request.
    fn flight_settings(&self) -> FlightSettingsDto<'_> {
        FlightSettingsDto {
            profile: self.profile,
            vehicle: &self.vehicle,
            payload_kg: self.payload_kg,
            air_density_kgpm3: self.air_density_kgpm3,
            battery: &self.battery,
            wind: &self.wind,
            risk: &self.risk,
            runs: crate::assess::dto::RunsDto::Fixed(self.runs_per_goal),
        }
    }

    /// Seed of goal `goal`'s runs.
    pub fn goal_seed(&self, goal: usize) -> u64 {
        self.seed.wrapping_add(goal as u64)
    }
}

/// The vertical climb above the take-off point to the cruise altitude lies in the site's wind
/// field and clear of its buildings.
fn check_takeoff_column(
    site: &Site,
    takeoff_m: [f64; 2],
    cruise_alt_m: f64,
    cruise_airspeed_mps: f64,
) -> Result<(), UseCaseError> {
    let [e, n] = takeoff_m;
    let column = vec![
        Vec3::new(e, n, 0.0),
        Vec3::new(e, n, cruise_alt_m),
        Vec3::new(e, n, 0.0),
    ];
    Route::new(column, vec![0.0; 3], cruise_airspeed_mps)
        .and_then(|r| r.check_site(site))
        .map_err(|e| match e {
            RouteError::BadAirspeed { .. } => UseCaseError::invalid("cruise_airspeed_mps", e),
            e => UseCaseError::invalid("takeoff", e),
        })
}

/// ENU metres of a point given locally or in WGS84.
pub fn resolve_point(
    p: &PointDto,
    origin: Option<&GeoOrigin>,
    field: &str,
) -> Result<[f64; 2], UseCaseError> {
    match (p.east_m, p.north_m, p.lat_deg, p.lon_deg) {
        (Some(e), Some(n), None, None) if e.is_finite() && n.is_finite() => Ok([e, n]),
        (Some(_), Some(_), None, None) => Err(UseCaseError::invalid(
            field,
            "east_m and north_m must be finite",
        )),
        (None, None, Some(lat), Some(lon)) => {
            if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
                return Err(UseCaseError::invalid(
                    &format!("{field}.lat_deg"),
                    "must be in [-90, 90]",
                ));
            }
            if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
                return Err(UseCaseError::invalid(
                    &format!("{field}.lon_deg"),
                    "must be in [-180, 180]",
                ));
            }
            let o = origin.ok_or_else(|| {
                UseCaseError::invalid(
                    field,
                    "this site has no geo reference; give east_m and north_m",
                )
            })?;
            let enu: Vec3 = o.to_enu(lat, lon, o.height_m);
            Ok([enu.x, enu.y])
        }
        _ => Err(UseCaseError::invalid(
            field,
            "give either east_m and north_m, or lat_deg and lon_deg",
        )),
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

/// A square lattice through the centre, spacing `sqrt(pi R^2 / count)`, clipped to the disc
/// (the centre itself left out: a goal at the take-off point is no flight). Row by row from
/// the south-west.
pub fn grid_goals(centre: [f64; 2], radius_m: f64, count: usize) -> Vec<[f64; 2]> {
    // Cells of the disc's area / count; the count across the radius does not depend on the
    // radius, so a tiny radius cannot underflow the spacing to 0 and the loop to unbounded.
    let per_radius = (count as f64 / std::f64::consts::PI).sqrt();
    let spacing = radius_m / per_radius;
    let k = per_radius.floor() as i64;
    let mut goals = Vec::new();
    for j in -k..=k {
        for i in -k..=k {
            let (dx, dy) = (i as f64 * spacing, j as f64 * spacing);
            if (i, j) != (0, 0) && dx.hypot(dy) <= radius_m {
                goals.push([centre[0] + dx, centre[1] + dy]);
            }
        }
    }
    goals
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
    fn grid_goals_of_a_tiny_disc_are_bounded() {
        // 5e-324 m once made the spacing 0 and the grid unbounded (the process was OOM-killed).
        for r in [5e-324, 1e-200, 1.0] {
            let g = grid_goals([0.0, 0.0], r, 20);
            assert!(g.len() <= 40, "{r}: {} goals", g.len());
        }
    }

    #[test]
    fn grid_goals_fill_the_disc_with_about_the_asked_count() {
        for n in [20, 100, 1000] {
            let g = grid_goals([5.0, 5.0], 200.0, n);
            assert!(g.iter().all(|p| (p[0] - 5.0).hypot(p[1] - 5.0) <= 200.0));
            assert!(!g.contains(&[5.0, 5.0]), "no goal at the take-off point");
            let ratio = g.len() as f64 / n as f64;
            assert!((0.8..1.2).contains(&ratio), "{n}: {} goals", g.len());
        }
    }

    #[test]
    fn points_are_local_or_wgs84_never_both() {
        let o = GeoOrigin {
            lat_deg: 40.0,
            lon_deg: -80.0,
            height_m: 0.0,
        };
        let local = PointDto {
            east_m: Some(3.0),
            north_m: Some(4.0),
            ..Default::default()
        };
        assert_eq!(resolve_point(&local, None, "takeoff").unwrap(), [3.0, 4.0]);
        let (lat, lon, _) = o.to_geodetic(&Vec3::new(120.0, -50.0, 0.0));
        let geo = PointDto {
            lat_deg: Some(lat),
            lon_deg: Some(lon),
            ..Default::default()
        };
        let p = resolve_point(&geo, Some(&o), "takeoff").unwrap();
        assert!(
            (p[0] - 120.0).abs() < 1e-3 && (p[1] + 50.0).abs() < 1e-3,
            "{p:?}"
        );
        let field = |r: Result<[f64; 2], UseCaseError>| match r {
            Err(UseCaseError::Invalid(e)) => e[0].field.clone(),
            other => panic!("{other:?}"),
        };
        assert_eq!(field(resolve_point(&geo, None, "takeoff")), "takeoff");
        let both = PointDto {
            east_m: Some(1.0),
            ..geo
        };
        assert_eq!(field(resolve_point(&both, Some(&o), "takeoff")), "takeoff");
        let bad = PointDto {
            lat_deg: Some(f64::NAN),
            ..geo
        };
        assert_eq!(
            field(resolve_point(&bad, Some(&o), "takeoff")),
            "takeoff.lat_deg"
        );
    }
}
