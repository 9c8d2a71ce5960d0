//! The JSON schema of a sweep: what `POST /v1/sweeps` and `flightrisk sweep` take and return.
//! Wire types only (serde shapes, OpenAPI derives); [`super::request`] validates them into a
//! plan and [`super::coverage`] fills the result.

use crate::assess::dto::{BatteryDto, FlightProfileDto, RiskDto, VehicleDto, WindDto};
use crate::plan::BitStarParams;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// A coverage sweep. Everything but `site`, `takeoff` and `radius_m` has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "site": "campus", "takeoff": {"east_m": -60.0, "north_m": -80.0}, "radius_m": 100.0,
    "goals": 20, "mission": {"cruise_alt_m": 25.0, "band_m": 3.0},
    "wind": {"direction_from_deg": {"mean": 270.0, "std": 20.0}, "speed_mps": {"mean": 4.0, "std": 1.5}},
    "battery": {"usable_energy_kj": 120.0}, "runs_per_goal": 100, "risk_limit": 0.5, "seed": 1
}))]
pub struct SweepRequest {
    /// Site with buildings and CFD wind fields.
    pub site: String,
    /// Take-off point on the ground.
    #[schema(schema_with = crate::assess::dto::schemas::takeoff_point)]
    pub takeoff: PointDto,
    /// Goals lie within this distance of the take-off point, m; at most the distance to the
    /// site's farthest corner.
    #[schema(minimum = 1.0)]
    pub radius_m: f64,
    /// Number of goals, 1..=10000. Default 50.
    #[serde(
        default = "default_goals",
        deserialize_with = "crate::json_number::whole_number"
    )]
    #[schema(minimum = 1, maximum = 10000)]
    pub goals: usize,
    /// How goals are placed in the disc. Default `uniform`.
    #[serde(default)]
    pub goal_layout: GoalLayout,
    #[serde(default)]
    pub mission: MissionSpec,
    /// Cruise speed, m/s (over the ground with `dji_waypoint`, through the air with
    /// `airspeed_hold`). Default 10.
    #[serde(default = "crate::assess::dto::default_airspeed")]
    /// Past the fastest speed the vehicle's flights flew (12 m/s for the Matrice 100) with a
    /// warning and a decision at best `uncertain`; past its band (18 m/s) refused. The bounds
    /// here are the Matrice 100's; a package vehicle's are its envelope's (`GET /v1/vehicles`).
    #[schema(exclusive_minimum = 0.0, maximum = 18.0)]
    pub cruise_airspeed_mps: f64,
    /// How the vehicle flies each goal's route. Default `dji_waypoint`.
    #[serde(default)]
    pub profile: FlightProfileDto,
    #[serde(default)]
    pub vehicle: VehicleDto,
    /// Payload, kg. Default 0. With the airframe, a total mass past the 3.71 to 4.21 kg the
    /// Matrice 100's energy models were trained on gets a warning, up to 4.71 kg (a 1.0 kg
    /// payload on the default airframe); more is refused.
    #[serde(default)]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub payload_kg: f64,
    /// Air density, kg/m^3. Default 1.225. Outside the 1.164 to 1.254 of the days the Matrice
    /// 100's flights flew, the result carries a warning.
    #[serde(default = "crate::assess::dto::default_density")]
    #[schema(minimum = 0.5, maximum = 1.5)]
    pub air_density_kgpm3: f64,
    #[serde(default)]
    pub battery: BatteryDto,
    /// Inlet direction and speed distributions (e.g. a year of wind as a mixture).
    #[serde(default)]
    pub wind: WindDto,
    #[serde(default)]
    pub risk: RiskDto,
    /// Monte Carlo runs per goal. Default 200.
    #[serde(
        default = "default_runs",
        deserialize_with = "crate::json_number::whole_number"
    )]
    #[schema(minimum = 1)]
    pub runs_per_goal: u64,
    /// Seed of the goal draw and of every goal's runs. Default 0.
    #[serde(default, deserialize_with = "crate::json_number::whole_number")]
    pub seed: u64,
    /// A goal is covered when its CVaR is at most this. Default 0.5.
    #[serde(default = "default_limit")]
    #[schema(minimum = 0.0)]
    pub risk_limit: f64,
    /// Cell of the gridded CVaR map, m, at least radius / 200. Default radius / 25.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0)]
    pub map_cell_m: Option<f64>,
    /// Where to POST this job's status once it is final (successful, failed or dismissed),
    /// signed with the server's secret (`Flightrisk-Signature-256`); it must lie under one of
    /// the server's `webhook_allow` prefixes (plain `http://`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_length = 2048, format = "uri")]
    pub callback_url: Option<String>,
}

/// A point on the site: local ENU metres, or WGS84 on a geo-referenced site.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PointDto {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub east_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub north_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lat_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lon_deg: Option<f64>,
}

/// Goal placement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum GoalLayout {
    /// Drawn uniformly over the disc's area (seeded).
    #[default]
    Uniform,
    /// A square lattice centred on the take-off point, spaced so that about `goals` points fall
    /// in the disc.
    Grid,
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

/// How missions are planned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct MissionSpec {
    /// Cruise altitude above the ground datum, m. Default 40.
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub cruise_alt_m: f64,
    /// Half-height of the band around the cruise altitude the planner may use, m. Default 5
    /// (0 plans at exactly the cruise altitude); below
    /// `cruise_alt_m`.
    #[schema(minimum = 0.0)]
    pub band_m: f64,
    /// Clearance kept from every building, m. Default 5.
    #[schema(minimum = 0.0, maximum = 100.0)]
    pub margin_m: f64,
    /// Hover at the goal, s. Default 10 (a delivery drop).
    #[schema(minimum = 0.0, maximum = 3600.0)]
    pub hover_at_goal_s: f64,
    pub planner: PlannerDto,
}

impl Default for MissionSpec {
    fn default() -> Self {
        Self {
            cruise_alt_m: 40.0,
            band_m: 5.0,
            margin_m: 5.0,
            hover_at_goal_s: 10.0,
            planner: PlannerDto::default(),
        }
    }
}

// The wire form of `crate::plan::BitStarParams`, which stays free of serde and OpenAPI.
/// BIT* tuning of each goal's path planning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(as = BitStarParams)]
pub struct PlannerDto {
    /// Samples per batch (count, >= 1). Larger batches find a first solution in fewer batches;
    /// smaller ones refine (shrink the informed set) more often.
    #[serde(deserialize_with = "crate::json_number::whole_number")]
    #[schema(minimum = 1, maximum = 10000)]
    pub batch_size: usize,
    /// Maximum number of batches (count). The planner stops after this many and reports the
    /// best path, or `unreachable` when none was found.
    #[serde(deserialize_with = "crate::json_number::whole_number")]
    #[schema(minimum = 1, maximum = 1000)]
    pub max_batches: usize,
    /// Optional wall-clock budget, seconds (>= 0). Results are deterministic only when the
    /// budget does not cut the run short.
    #[schema(minimum = 0.0, maximum = 60.0)]
    pub time_budget_s: Option<f64>,
    /// Seed of the ChaCha8 sample stream.
    #[serde(deserialize_with = "crate::json_number::whole_number")]
    pub seed: u64,
    /// Rewire factor (dimensionless, > 0) scaling the connection radius of the random
    /// geometric graph; values > 1 keep BIT* asymptotically optimal.
    #[schema(minimum = 0.001, maximum = 100.0)]
    pub rewire_factor: f64,
    /// Stop once this many batches in a row shortened the best path by less than 0.1 % in
    /// total (count, >= 1); `None` runs all `max_batches`. Default 10. Late batches of BIT*
    /// refine a path already near its optimum: on the city sweep this cuts planning 6.5-fold
    /// for paths 0.02 % longer on average.
    #[serde(
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::json_number::optional_whole_number"
    )]
    #[schema(minimum = 1, maximum = 1000)]
    pub stall_batches: Option<usize>,
}

impl Default for PlannerDto {
    fn default() -> Self {
        (&BitStarParams::default()).into()
    }
}

impl From<&BitStarParams> for PlannerDto {
    fn from(p: &BitStarParams) -> Self {
        Self {
            batch_size: p.batch_size,
            max_batches: p.max_batches,
            time_budget_s: p.time_budget_s,
            seed: p.seed,
            rewire_factor: p.rewire_factor,
            stall_batches: p.stall_batches,
        }
    }
}

impl From<&PlannerDto> for BitStarParams {
    fn from(p: &PlannerDto) -> Self {
        Self {
            batch_size: p.batch_size,
            max_batches: p.max_batches,
            time_budget_s: p.time_budget_s,
            seed: p.seed,
            rewire_factor: p.rewire_factor,
            stall_batches: p.stall_batches,
        }
    }
}
/// What became of a goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum GoalStatus {
    /// Planned and assessed.
    Assessed,
    /// Outside the site's wind-field footprint.
    OutsideSite,
    /// Inside or too close to a building for a vertical landing.
    GoalBlocked,
    /// The planner found no path around the buildings within its budget.
    Unreachable,
    /// The planned round trip failed route validation (reported in the log).
    InvalidRoute,
}

/// Energy of a goal's completed runs, kJ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GoalEnergy {
    pub mean: f64,
    pub std: f64,
    pub p50: f64,
    pub p95: f64,
}

/// Where one goal's time went, CPU s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
pub struct GoalTiming {
    pub planning_s: f64,
    pub simulation_s: f64,
    pub inference_s: f64,
}

/// One goal's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GoalResult {
    /// Index in the sweep's goal order.
    pub index: usize,
    pub east_m: f64,
    pub north_m: f64,
    pub status: GoalStatus,
    /// Round-trip waypoints `[east_m, north_m, alt_m, hover_s]`; empty unless planned.
    pub path: Vec<[f64; 4]>,
    /// Round-trip length, m.
    pub route_length_m: Option<f64>,
    pub energy_kj: Option<GoalEnergy>,
    /// Risk statistics over all runs (failed runs at the profile's maximum).
    pub mean_risk: Option<f64>,
    pub var: Option<f64>,
    pub cvar: Option<f64>,
    pub runs: u64,
    pub failed_runs: u64,
    /// Failed runs by reason (e.g. `timeout` in headwinds above the cruise airspeed).
    pub failures: BTreeMap<String, u64>,
    pub timing: GoalTiming,
}

impl GoalResult {
    /// Whether the goal was assessed with a CVaR within `risk_limit` (counts as covered).
    pub fn within(&self, risk_limit: f64) -> bool {
        self.cvar.is_some_and(|c| c <= risk_limit)
    }

    pub(super) fn unassessed(index: usize, goal: [f64; 2], status: GoalStatus) -> Self {
        Self {
            index,
            east_m: goal[0],
            north_m: goal[1],
            status,
            path: Vec::new(),
            route_length_m: None,
            energy_kj: None,
            mean_risk: None,
            var: None,
            cvar: None,
            runs: 0,
            failed_runs: 0,
            failures: BTreeMap::new(),
            timing: GoalTiming::default(),
        }
    }
}

/// CVaR on a grid over the disc: each cell takes the CVaR of its nearest goal, leaving out goals
/// inside buildings (unreachable goals and goals outside the site count as the risk profile's
/// maximum); cells outside the disc are null.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CvarMap {
    /// South-west corner of cell (0, 0), ENU m.
    pub origin_m: [f64; 2],
    pub cell_m: f64,
    pub nx: usize,
    pub ny: usize,
    /// Row-major from the south, x (east) fastest; null where there is no data: outside the
    /// disc, or outside the site's wind field.
    pub cvar: Vec<Option<f64>>,
}

impl CvarMap {
    /// Centre of cell `(i, j)`, ENU m.
    pub fn cell_centre(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin_m[0] + (i as f64 + 0.5) * self.cell_m,
            self.origin_m[1] + (j as f64 + 0.5) * self.cell_m,
        ]
    }
}

/// Where the time went, s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SweepTiming {
    /// Wall time of the last attempt (a job resumed after a restart counts from then).
    pub wall_s: f64,
    /// CPU time summed over goals and threads.
    pub planning_cpu_s: f64,
    pub simulation_cpu_s: f64,
    pub inference_cpu_s: f64,
}

/// The sweep's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SweepResult {
    /// What this result is: the job's kind (`JobResult` is told apart by it).
    #[serde(default)]
    #[schema(required = true)]
    pub kind: crate::result_kind::SweepKind,
    pub site: String,
    /// What the answer should carry besides its figures: settings outside the energy model's
    /// envelope (its extrapolation band).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// Take-off, ENU m.
    pub takeoff_m: [f64; 2],
    /// Take-off `[lat_deg, lon_deg]` on a geo-referenced site.
    pub takeoff_wgs84: Option<[f64; 2]>,
    pub radius_m: f64,
    pub risk_limit: f64,
    /// Risk of goals that were not assessed, and of failed runs.
    pub max_risk: f64,
    pub goals: Vec<GoalResult>,
    pub map: CvarMap,
    /// Area of the disc whose map CVaR is within the limit, km^2.
    pub coverage_km2: f64,
    /// Share of goals within the limit.
    pub covered_goal_fraction: f64,
    pub timing: SweepTiming,
}
