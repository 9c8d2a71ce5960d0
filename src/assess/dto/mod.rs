//! The JSON schema of an assessment: what `flightrisk assess` reads and prints, and what
//! `POST /v1/assessments` takes and returns. snake_case, SI units in the field names.
//!
//! These are wire types: the domain types they carry (vehicle parameters, energy statistics,
//! histograms) are mirrored here so that the OpenAPI derive stays out of the domain core.

use crate::risk::{EnergySummary, Histogram, Quantiles};
use crate::vehicle::{FlightProfile, VehicleParams};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

pub use crate::json_number::whole_number;

mod runs;
pub use runs::{AdaptiveRunsDto, DEFAULT_FIRST_BATCH, RunsDto};

/// One or more routes assessed together (a fleet is one query).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AssessmentRequest {
    #[schema(min_items = 1)]
    pub routes: Vec<RouteRequest>,
    /// Histogram bins for energy and risk. Default 20.
    #[serde(default = "default_bins", deserialize_with = "whole_number")]
    #[schema(minimum = 1, maximum = 1000)]
    pub histogram_bins: usize,
    /// Where to POST this job's status once it is final (successful, failed or dismissed),
    /// signed with the server's secret (`Flightrisk-Signature-256`); it must lie under one of
    /// the server's `webhook_allow` prefixes (plain `http://`). Jobs only
    /// (`POST /v1/assessment-jobs`): `POST /v1/assessments` answers at once and refuses it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_length = 2048, format = "uri")]
    pub callback_url: Option<String>,
}

fn default_bins() -> usize {
    20
}

/// A route and its conditions. Everything but the route itself (`waypoints` or `mission`) has
/// a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RouteRequest {
    /// Caller's label, echoed back.
    #[serde(default)]
    pub id: Option<String>,
    /// Site whose CFD wind fields to fly in (`GET /v1/sites`); absent: uniform wind.
    #[serde(default)]
    pub site: Option<String>,
    /// The route's waypoints; or give a `mission` instead.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    #[schema(schema_with = schemas::waypoints)]
    pub waypoints: Vec<WaypointDto>,
    /// The route as a mission file (QGroundControl plan, QGC WPL 110 or GeoJSON) instead of
    /// `waypoints`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission: Option<MissionDto>,
    /// Cruise speed, m/s: over the ground with the `dji_waypoint` profile (as a DJI waypoint
    /// mission's speed setting), through the air with `airspeed_hold`. Default 10.
    #[serde(default = "default_airspeed")]
    /// Past the fastest speed the vehicle's flights flew (12 m/s for the Matrice 100) with a
    /// warning and a decision at best `uncertain`; past its band (18 m/s) refused. The bounds
    /// here are the Matrice 100's; a package vehicle's are its envelope's (`GET /v1/vehicles`).
    #[schema(exclusive_minimum = 0.0, maximum = 18.0)]
    pub cruise_airspeed_mps: f64,
    /// How the vehicle flies the route: `dji_waypoint` (default: the Matrice 100 in a DJI
    /// waypoint mission, calibrated on real flights) or `airspeed_hold` (the CVaR paper's
    /// simulator: airspeed held, no turn in place, one descent rate, an ideal anemometer).
    #[serde(default)]
    pub profile: FlightProfileDto,
    /// Vehicle parameters; omitted fields take Matrice 100 defaults.
    #[serde(default)]
    pub vehicle: VehicleDto,
    /// Payload, kg. Default 0. The energy models answer for the total mass, airframe and payload:
    /// the Matrice 100's were trained on 3.71 to 4.21 kg (its airframe with 0 to 0.5 kg); from
    /// 3.21 to 4.71 kg (up to 1.0 kg on the default airframe) the answer carries a warning and
    /// its decision is at best `uncertain`; beyond, it is refused.
    #[serde(default)]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub payload_kg: f64,
    /// Air density, kg/m^3. Default 1.225 (ISA sea level). Outside the 1.164 to 1.254 of the
    /// days the Matrice 100's flights flew, the answer carries a warning and its decision is at
    /// best `uncertain`.
    #[serde(default = "default_density")]
    #[schema(minimum = 0.5, maximum = 1.5)]
    pub air_density_kgpm3: f64,
    #[serde(default)]
    pub battery: BatteryDto,
    #[serde(default)]
    pub wind: WindDto,
    #[serde(default)]
    pub risk: RiskDto,
    /// Monte Carlo runs: a count, or an adaptive count that stops once the CVaR is known
    /// closely enough.
    #[serde(default)]
    #[schema(schema_with = schemas::runs)]
    pub runs: RunsDto,
    /// Seed of all randomness; the same seed gives the same answer. Default 0.
    #[serde(default, deserialize_with = "whole_number")]
    pub seed: u64,
    /// A fleet query: candidate packs (or payloads) for this route, each answered with its own
    /// risk and verdict. Candidates that carry the route's payload share the route's simulated
    /// flights (their energy is the same; only the risk is recomputed); each other payload
    /// flies one Monte Carlo of its own. At most 50.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub candidates: Vec<CandidateDto>,
    /// Ask for a go / no-go verdict on this route.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision: Option<DecisionDto>,
    /// Ask how much margin the route has: the largest payload and the highest mean wind
    /// speed at which it stays `go`. Needs `decision`; each search flies the route's Monte
    /// Carlo several times (`limits` in the response says how often), all within the request's
    /// budget.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<LimitsDto>,
}

/// A mission file as the route. Its positions are WGS84 with heights above home, the take-off
/// point on the ground where the route starts: on a geo-referenced site, home is taken to lie
/// on the site's ground datum; without a site, the route is placed around home. What each
/// format's items become, and what is refused (camera and gimbal items, jumps, conditions,
/// patterns, other frames), is in the README's "Missions" section; a refused item is a 422
/// naming it (`routes[0].mission.items[3]`) and its command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"format": "qgc_wpl", "content": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40.4406\t-79.9959\t250\t1\n1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t30\t1\n2\t0\t3\t16\t0\t0\t0\t0\t40.4436\t-79.9959\t30\t1\n3\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1\n"}))]
#[schema(as = MissionFile)]
pub struct MissionDto {
    pub format: MissionFormatDto,
    /// The file's content as a string; for `qgc_plan` and `geojson` also the JSON itself.
    #[schema(schema_with = schemas::mission_content)]
    #[serde(deserialize_with = "crate::json_budget::mission_content")]
    pub content: serde_json::Value,
    /// What each release in the mission (`DO_GRIPPER` release, `DO_WINCH`,
    /// `NAV_PAYLOAD_PLACE`) drops, kg; default the whole payload carried.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 50.0)]
    pub release_kg: Option<f64>,
}

/// A mission file's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = MissionFormat)]
pub enum MissionFormatDto {
    /// QGroundControl's `.plan` (JSON, mission version 2).
    #[serde(alias = "qgc-plan")]
    QgcPlan,
    /// MAVLink's `QGC WPL 110` text (`.waypoints`), item 0 home.
    #[serde(alias = "qgc-wpl")]
    QgcWpl,
    /// A GeoJSON LineString (or a Feature of one) of `[lon, lat, height]`, heights above the
    /// first position (`properties.altitude_reference`: `take-off`, default, or `amsl`);
    /// optional `properties.speed_mps` and `properties.hover_s` per position.
    Geojson,
}

impl From<MissionFormatDto> for crate::mission::MissionFormat {
    fn from(f: MissionFormatDto) -> Self {
        match f {
            MissionFormatDto::QgcPlan => Self::QgcPlan,
            MissionFormatDto::QgcWpl => Self::QgcWpl,
            MissionFormatDto::Geojson => Self::GeoJson,
        }
    }
}

impl From<crate::mission::MissionFormat> for MissionFormatDto {
    fn from(f: crate::mission::MissionFormat) -> Self {
        match f {
            crate::mission::MissionFormat::QgcPlan => Self::QgcPlan,
            crate::mission::MissionFormat::QgcWpl => Self::QgcWpl,
            crate::mission::MissionFormat::GeoJson => Self::Geojson,
        }
    }
}

impl MissionDto {
    /// The mission's route points.
    pub fn route(&self) -> Result<crate::mission::Mission, crate::mission::MissionError> {
        let source = match &self.content {
            serde_json::Value::String(text) => crate::mission::MissionSource::Text(text),
            json => crate::mission::MissionSource::Json(json),
        };
        crate::mission::parse(self.format.into(), source)
    }
}

/// Which margins to search; at least one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"payload_kg": {"tolerance": 0.05}, "wind_speed_mps": {"max": 15.0}}))]
#[schema(as = Limits)]
pub struct LimitsDto {
    /// The heaviest payload, kg, from the route's own `payload_kg` up to `max` (default: the
    /// heaviest the vehicle can lift, thrust 1.2 x weight, or the energy model's band, a total
    /// of 4.71 kg, whichever is less; a total past the 4.21 kg it was trained on is never `go`).
    /// Default tolerance 0.05 kg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_kg: Option<LimitSearchDto>,
    /// The highest mean inlet wind speed, m/s, with the route's wind direction distribution
    /// and speed spread, from its own mean speed up to `max` (default and at most the vehicle
    /// envelope's band, 14.42 m/s for the Matrice 100; past the strongest wind its flights met,
    /// 9.614 m/s, never `go`). Needs a single wind, not a mixture. Default tolerance 0.25 m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_speed_mps: Option<LimitSearchDto>,
}

/// One margin's search range and precision, in the margin's unit.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = LimitSearch)]
pub struct LimitSearchDto {
    /// Top of the search range: above the route's own value, at most the heaviest payload
    /// the vehicle lifts and its envelope answers for, or the envelope's strongest wind.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    /// Width of the bracket to reach, at least 0.001.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.001, maximum = 50.0)]
    pub tolerance: Option<f64>,
}

/// The margins found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LimitsReport {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_kg: Option<LimitReport>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_speed_mps: Option<LimitReport>,
    /// Wall-clock time of the searches, ms (the route's own Monte Carlo is in `timing`).
    pub wall_ms: f64,
}

/// One margin, in its unit (kg, m/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LimitReport {
    /// Largest value found `go`; null when the route is not `go` as requested. The search
    /// assumes the verdict changes once over the range; with few runs it can change back and
    /// forth near the margin (32 runs of the dispatch example: at 8.75 and again at 9.25 m/s),
    /// and the answer is one of those changes. Enough runs for a narrow CVaR interval make the
    /// change single.
    pub value: Option<f64>,
    /// Last value found `go` and first found not `go` (`uncertain` counts as not `go`); equal
    /// at the top of the range.
    pub bracket: [f64; 2],
    /// The range searched: the route's own value and the top.
    pub range: [f64; 2],
    /// Width of the bracket asked for.
    pub tolerance: f64,
    /// Full Monte Carlos flown for this search (each with the route's runs and seed): both
    /// ends of the bracket are among them.
    pub evaluations: u64,
    /// Scout Monte Carlos that aimed the full ones: each flies the first `scout_runs` runs (the
    /// same random numbers), a quarter of the route's at most, and decides nothing.
    #[serde(default)]
    pub scout_evaluations: u64,
    /// Runs of each scout; 0 when the route has too few runs to scout (less than four chunks
    /// of 32 runs on routes up to 7.5 minutes).
    #[serde(default)]
    pub scout_runs: u64,
    pub end: LimitEndDto,
}

/// How a margin's search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = LimitEnd)]
pub enum LimitEndDto {
    /// The bracket is within the tolerance.
    Found,
    /// Still `go` at the top of the range: the margin lies beyond it.
    GoAtSearchMax,
    /// The route is not `go` as requested: no margin.
    NotGoAsRequested,
}

impl From<super::what_if::SearchEnd> for LimitEndDto {
    fn from(e: super::what_if::SearchEnd) -> Self {
        use super::what_if::SearchEnd;
        match e {
            SearchEnd::Found => Self::Found,
            SearchEnd::GoAtSearchMax => Self::GoAtSearchMax,
            SearchEnd::NotGoAsRequested => Self::NotGoAsRequested,
        }
    }
}

/// What a verdict is judged against: the CVaR may not exceed `risk_limit`, and landing with
/// less than the reserve left counts as landing below it. The reserve is `reserve_kj` or
/// `reserve_share` of the usable battery energy (at most one); default the risk profile's
/// `lambda_kj`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"risk_limit": 0.5, "reserve_share": 0.2}))]
#[schema(as = DecisionRule)]
pub struct DecisionDto {
    /// Largest acceptable CVaR of the risk.
    #[schema(exclusive_minimum = 0.0)]
    pub risk_limit: f64,
    /// Reserve, kJ, below the usable battery energy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0)]
    pub reserve_kj: Option<f64>,
    /// Reserve as a share of the usable battery energy, in (0, 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    pub reserve_share: Option<f64>,
}

/// A route's verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DecisionReport {
    /// `go` (the CVaR's whole 95 % interval is at or below the limit), `no_go` (all of it is
    /// above) or `uncertain` (it straddles the limit: more runs would decide).
    pub verdict: VerdictDto,
    pub reason: String,
    pub risk_limit: f64,
    pub reserve_kj: f64,
    /// Share of runs landing with less than the reserve left (failed runs included).
    pub p_below_reserve: f64,
    /// Wilson 95 % interval of `p_below_reserve`.
    pub p_below_reserve_ci95: [f64; 2],
    /// Share of the usable energy left at landing over the runs (a failed run counts as 0).
    pub landing_charge: LandingChargeDto,
}

/// Share of the usable battery energy left at landing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = LandingCharge)]
pub struct LandingChargeDto {
    pub mean: f64,
    pub p05: f64,
}

/// The wire form of [`crate::risk::Verdict`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = Verdict)]
pub enum VerdictDto {
    Go,
    NoGo,
    Uncertain,
}

impl From<crate::risk::Verdict> for VerdictDto {
    fn from(v: crate::risk::Verdict) -> Self {
        match v {
            crate::risk::Verdict::Go => Self::Go,
            crate::risk::Verdict::NoGo => Self::NoGo,
            crate::risk::Verdict::Uncertain => Self::Uncertain,
        }
    }
}

impl DecisionDto {
    /// The rule for a battery of `battery_kj` whose risk reserve is `lambda_kj`; `(field,
    /// reason)` when a value is out of range.
    pub fn rule(
        &self,
        battery_kj: f64,
        lambda_kj: f64,
    ) -> Result<crate::risk::DecisionRule, (&'static str, String)> {
        if !(self.risk_limit.is_finite() && self.risk_limit > 0.0) {
            return Err((
                "decision.risk_limit",
                format!("{} must be a positive number", self.risk_limit),
            ));
        }
        let reserve_kj = match (self.reserve_kj, self.reserve_share) {
            (Some(_), Some(_)) => {
                return Err((
                    "decision",
                    "give reserve_kj or reserve_share, not both".into(),
                ));
            }
            (Some(kj), None) if kj.is_finite() && kj > 0.0 && kj < battery_kj => kj,
            (Some(kj), None) => {
                return Err((
                    "decision.reserve_kj",
                    format!("{kj} kJ must be in (0, {battery_kj}) (the usable battery energy)"),
                ));
            }
            (None, Some(share)) if share.is_finite() && share > 0.0 && share < 1.0 => {
                share * battery_kj
            }
            (None, Some(share)) => {
                return Err((
                    "decision.reserve_share",
                    format!("{share} must be in (0, 1)"),
                ));
            }
            (None, None) => lambda_kj,
        };
        Ok(crate::risk::DecisionRule {
            risk_limit: self.risk_limit,
            reserve_kj,
            battery_kj,
        })
    }
}

/// How the vehicle flies the route (the wire form of [`FlightProfile`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = FlightProfile)]
pub enum FlightProfileDto {
    /// The Matrice 100 in a DJI waypoint mission, calibrated on real flights: ground speed
    /// held, stop and yaw in place at corners, acceleration and braking limits, a descent that
    /// slows near the ground, the anemometer as the energy models saw it.
    #[default]
    #[serde(alias = "dji-waypoint")]
    DjiWaypoint,
    /// The CVaR paper's simulator: airspeed held, no turn in place, one descent rate, an ideal
    /// anemometer.
    #[serde(alias = "airspeed-hold")]
    AirspeedHold,
}

impl From<FlightProfileDto> for FlightProfile {
    fn from(p: FlightProfileDto) -> Self {
        match p {
            FlightProfileDto::DjiWaypoint => FlightProfile::DjiWaypoint,
            FlightProfileDto::AirspeedHold => FlightProfile::AirspeedHold,
        }
    }
}

pub(crate) fn default_airspeed() -> f64 {
    10.0
}
pub(crate) fn default_density() -> f64 {
    crate::math::RHO_SEA_LEVEL_KGPM3
}

/// A waypoint. `alt_m` is the height above the site's ground datum (z = 0 of its frame), or
/// above the take-off point when there is no site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WaypointDto {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub east_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub north_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lat_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lon_deg: Option<f64>,
    pub alt_m: f64,
    /// Hover time at this waypoint, s. Default 0.
    #[serde(default)]
    pub hover_s: f64,
    /// Cruise speed from this waypoint on, m/s, until a later waypoint sets another (a
    /// mission's speed change); before the first, the route's `cruise_airspeed_mps`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    /// Payload from this waypoint on, kg, until a later waypoint sets another (a parcel
    /// dropped or picked up); before the first, the route's `payload_kg`. It holds from the
    /// end of the waypoint's hover (a winch lowers its parcel while hovering), or from the
    /// take-off after a landing here.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub payload_kg: Option<f64>,
    /// Land here and wait this long on the ground with the motors off, s, then take off for the
    /// rest of the route (a delivery's drop-off). The waypoint must be on the ground (`alt_m`
    /// 0), hover 0, and lie between the first and the last waypoint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 86400.0)]
    pub ground_wait_s: Option<f64>,
}

/// A candidate of a fleet query: a pack (its battery) and what it carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = Candidate)]
pub struct CandidateDto {
    pub id: String,
    /// Its battery; a candidate without one gets the default (369.36 kJ usable).
    #[serde(default)]
    pub battery: BatteryDto,
    /// Payload it carries, kg; default the route's `payload_kg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub payload_kg: Option<f64>,
}

/// A candidate's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CandidateReport {
    pub id: String,
    pub payload_kg: f64,
    /// Usable battery energy b, kJ.
    pub battery_kj: f64,
    /// Whether its flights are the route's own (same payload): only the risk was recomputed.
    pub shares_route_flights: bool,
    /// Mean energy of its completed runs, kJ (the route's, when shared).
    pub energy_kj_mean: Option<f64>,
    pub risk_mean: f64,
    pub var: f64,
    pub cvar: f64,
    pub cvar_ci95: [f64; 2],
    /// The verdict, when the route asked for one (`decision`), with this pack's battery.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision: Option<DecisionReport>,
}

/// The battery, in one of two forms: the usable energy itself (`usable_energy_kj`), or as
/// operators give it, the pack's capacity with its state of charge at take-off (and optionally
/// the share of the charge that may be used; the landing reserve is the risk profile's
/// `lambda_kj`). Exactly one form; a body without `battery` gets 369.36 kJ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"capacity_wh": 129.96, "state_of_charge": 0.95}))]
#[schema(as = Battery)]
pub struct BatteryDto {
    /// Usable energy b, kJ (369.36 is the paper's Matrice 100 case study).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100000.0)]
    pub usable_energy_kj: Option<f64>,
    /// Rated pack energy, Wh (the Matrice 100's TB48D: 129.96 Wh); needs `state_of_charge`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 27777.0)]
    pub capacity_wh: Option<f64>,
    /// State of charge at take-off, share of `capacity_wh` in (0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub state_of_charge: Option<f64>,
    /// Share of the charge that may be used, (0, 1]. Default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub usable_share: Option<f64>,
}

impl Default for BatteryDto {
    fn default() -> Self {
        Self::energy_kj(369.36)
    }
}

/// kJ per Wh.
const KJ_PER_WH: f64 = 3.6;

impl BatteryDto {
    /// The energy form.
    pub fn energy_kj(usable_energy_kj: f64) -> Self {
        Self {
            usable_energy_kj: Some(usable_energy_kj),
            capacity_wh: None,
            state_of_charge: None,
            usable_share: None,
        }
    }

    /// The usable energy b, kJ, from whichever form was given (its range is the risk
    /// profile's to check); `(field, reason)` when the form is incomplete, mixed or out of
    /// range.
    pub fn usable_kj(&self) -> Result<f64, (&'static str, String)> {
        let share_of = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 && v <= 1.0 {
                Ok(v)
            } else {
                Err((field, format!("{v} must be in (0, 1]")))
            }
        };
        match (
            self.usable_energy_kj,
            self.capacity_wh,
            self.state_of_charge,
        ) {
            (Some(kj), None, None) if self.usable_share.is_none() => Ok(kj),
            (Some(_), _, _) | (None, None, Some(_)) => Err((
                "battery",
                "give either usable_energy_kj or capacity_wh with state_of_charge (and \
                 optionally usable_share), not both"
                    .into(),
            )),
            (None, Some(_), None) => Err((
                "battery.state_of_charge",
                "required with capacity_wh (the share of the pack charged at take-off)".into(),
            )),
            (None, None, None) => Err((
                "battery",
                if self.usable_share.is_some() {
                    "usable_share needs capacity_wh and state_of_charge"
                } else {
                    "give usable_energy_kj, or capacity_wh with state_of_charge"
                }
                .into(),
            )),
            (None, Some(wh), Some(soc)) => {
                if !(wh.is_finite() && wh > 0.0 && wh <= 27_777.0) {
                    return Err((
                        "battery.capacity_wh",
                        format!("{wh} Wh must be in (0, 27777] (at most 100 MJ)"),
                    ));
                }
                let soc = share_of("battery.state_of_charge", soc)?;
                let share = share_of("battery.usable_share", self.usable_share.unwrap_or(1.0))?;
                Ok(wh * KJ_PER_WH * soc * share)
            }
        }
    }
}

/// A normal distribution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NormalDto {
    pub mean: f64,
    #[serde(default)]
    pub std: f64,
}

/// Wind: per-run inlet direction and speed distributions, and turbulence. The inlet is one
/// normal (`direction_from_deg` and `speed_mps`) or a weighted `mixture` of them: a year of wind
/// as its regimes, or a wind rose with one component per bin (the bin's centre as the mean, its
/// width / sqrt(12) as the std). Calm when neither is given.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = Wind)]
pub struct WindDto {
    /// Compass bearing the wind blows FROM, degrees (0 = from North, 90 = from East). Default
    /// N(0, 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = schemas::bearing_normal)]
    pub direction_from_deg: Option<NormalDto>,
    /// Inlet speed at the site's reference height (or the uniform wind speed), m/s, truncated
    /// at zero. Default N(0, 0): calm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = schemas::speed_normal)]
    pub speed_mps: Option<NormalDto>,
    /// Weighted inlet components, instead of `direction_from_deg` and `speed_mps` (1 to 1000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(min_items = 1, max_items = 1000)]
    pub mixture: Option<Vec<WindComponentDto>>,
    #[serde(default)]
    pub turbulence: TurbulenceDto,
}

/// One weighted inlet component of a wind mixture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = WindComponent)]
pub struct WindComponentDto {
    /// Relative weight (> 0; weights are normalised), e.g. the share of the year.
    #[schema(exclusive_minimum = 0.0)]
    pub weight: f64,
    /// Compass bearing the wind blows FROM, degrees.
    #[schema(schema_with = schemas::bearing_normal)]
    pub direction_from_deg: NormalDto,
    /// Inlet speed, m/s, truncated at zero.
    #[schema(schema_with = schemas::speed_normal)]
    pub speed_mps: NormalDto,
}

/// Dryden turbulence (MIL-F-8785C low altitude).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = Turbulence)]
pub struct TurbulenceDto {
    /// Default true.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Wind speed at 20 ft setting the intensity, m/s; default: each run's inlet speed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 40.0)]
    pub w20_mps: Option<f64>,
}

fn yes() -> bool {
    true
}

impl Default for TurbulenceDto {
    fn default() -> Self {
        Self {
            enabled: true,
            w20_mps: None,
        }
    }
}

/// Risk profile `G(e, b) = exp(gamma / max(b - e, lambda)) - 1` and CVaR level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = RiskProfile)]
pub struct RiskDto {
    /// gamma, kJ, at most 600 lambda (the worst-case risk stays finite). Default `lambda ln 2`
    /// (risk 1 at the reserve).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0)]
    pub gamma_kj: Option<f64>,
    /// Reserve lambda, kJ, below the usable battery energy. Default 25 % of it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 100000.0)]
    pub lambda_kj: Option<f64>,
    /// CVaR level nu in (0, 1). Default 0.95.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    pub nu: Option<f64>,
}

impl RiskDto {
    /// The risk profile for a battery of `battery_kj`, defaults applied.
    pub fn profile(
        &self,
        battery_kj: f64,
    ) -> Result<crate::risk::RiskProfile, crate::risk::RiskError> {
        let lambda = self.lambda_kj.unwrap_or(0.25 * battery_kj);
        crate::risk::RiskProfile::new(battery_kj, lambda, self.gamma_kj)
    }
}

/// Result for all routes, in request order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AssessmentResponse {
    /// What this result is: the job's kind (`JobResult` is told apart by it).
    #[serde(default)]
    #[schema(required = true)]
    pub kind: crate::result_kind::AssessmentKind,
    pub routes: Vec<RouteAssessment>,
}

/// Result for one route.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RouteAssessment {
    pub id: Option<String>,
    /// What the steady wind came from: a site name, or "uniform".
    pub wind_field: String,
    pub model: ModelRef,
    pub seed: u64,
    /// Runs flown (for an adaptive count, where it stopped).
    pub runs: u64,
    /// How an adaptive run count ended; absent for a fixed count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adaptive_runs: Option<AdaptiveRunsReport>,
    pub completed_runs: u64,
    /// Runs that could not follow the route; they count as the worst case in the risk.
    pub failed_runs: u64,
    /// Failed runs by reason.
    pub failures: BTreeMap<String, u64>,
    /// Energy of completed runs, kJ; absent when every run failed.
    pub energy_kj: Option<DistributionDto>,
    /// Flight time of completed runs, s.
    pub flight_time_s: Option<DistributionDto>,
    pub risk: RiskReport,
    /// The verdict, when the route asked for one (`decision`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision: Option<DecisionReport>,
    /// The margins, when the route asked for them (`limits`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<LimitsReport>,
    /// Route length, m.
    pub route_length_m: f64,
    /// The route's energy by segment, for a route that lands on the way or changes its
    /// payload (absent otherwise): a segment is flown with one payload from a take-off, the
    /// start or a payload change to the next landing, change or the end. Over the completed
    /// runs; the segments' energies and the waits on the ground add up to `energy_kj`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<SegmentReport>,
    /// The battery at each landing on the way (waypoints with `ground_wait_s`), over the
    /// completed runs.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub landings: Vec<LandingReport>,
    /// For a `.plan` with rally points: the energy from the route's point farthest from home
    /// to the nearest rally point (at that point's height, then down), flown with the route's
    /// settings and seed: the contingency figure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contingency: Option<ContingencyReport>,
    /// The fleet query's answers, one per candidate in request order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub candidates: Vec<CandidateReport>,
    pub warnings: Vec<String>,
    pub timing: Timing,
}

/// The flight to the nearest rally point from the route's farthest point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ContingencyReport {
    /// Where in the mission the farthest point comes from (`items[3]`).
    pub from: String,
    /// The rally point: its index in `rallyPoints.points`, position and height (as the plan
    /// gives it).
    pub rally_index: u64,
    pub rally_lat_deg: f64,
    pub rally_lon_deg: f64,
    pub rally_alt_m: f64,
    /// Horizontal distance to it, m.
    pub distance_m: f64,
    /// Its energy over the completed runs, kJ; absent when every run failed.
    pub energy_kj: Option<MeanP95>,
    /// Its mean flight time over the completed runs, s.
    pub flight_time_s_mean: Option<f64>,
    pub completed_runs: u64,
}

/// One segment of a route: its waypoints, payload and energy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SegmentReport {
    /// Which flight between landings it belongs to, 0 first.
    pub sortie: u64,
    pub from_waypoint: u64,
    pub to_waypoint: u64,
    pub payload_kg: f64,
    /// Mean and 95th percentile of its energy, kJ.
    pub energy_kj: MeanP95,
}

/// The battery at a landing on the way, before the wait on the ground.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LandingReport {
    pub waypoint: u64,
    /// Energy used from the start to this landing, kJ.
    pub energy_used_kj: MeanP95,
    /// Usable battery energy left on touching down, kJ: its mean and its 5th percentile (the
    /// low side a dispatcher plans with).
    pub battery_left_kj: MeanP05,
    /// The wait here with the motors off, s, and what it costs, kJ.
    pub ground_wait_s: f64,
    pub ground_wait_energy_kj: f64,
}

/// Mean and 95th percentile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MeanP95 {
    pub mean: f64,
    pub p95: f64,
}

/// Mean and 5th percentile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MeanP05 {
    pub mean: f64,
    pub p05: f64,
}

/// How an adaptive run count ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AdaptiveRunsReport {
    /// The half-width asked for (risk units).
    pub target_cvar_halfwidth: f64,
    /// The half-width reached: half of `risk.cvar_ci95`'s width.
    pub cvar_halfwidth: f64,
    /// Whether it is at most the target; if not, the budget ran out first.
    pub target_reached: bool,
    /// Runs of the first batch.
    pub min: u64,
    /// The budget.
    pub max: u64,
}

/// Energy model used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ModelRef {
    pub name: String,
    pub version: String,
    /// What executed it (`native-avx512`, `tract`, ...); absent for analytical models.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub runtime: String,
    /// Log standard deviation of the lognormal factor (mean 1) that scales each run's energy:
    /// how far the real flights scatter from this model and flight profile beyond what the
    /// simulated wind draws, fitted on the training and validation flights
    /// (`models/prediction-error.json`). 0 where none was fitted (the airspeed_hold profile).
    #[serde(default)]
    pub prediction_error_log_sigma: f64,
}

/// Risk statistics over all runs (failed runs at `max_risk`). Where the model has a
/// prediction error (`model.prediction_error_log_sigma` above 0), each completed run's risk is
/// integrated over that error's distribution (32 strata) instead of read at one draw of it:
/// `mean`, `var` and `cvar` are those of the mixture, and their intervals count the runs as the
/// independent units. The histogram shows one draw per run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RiskReport {
    pub nu: f64,
    pub mean: f64,
    pub var: f64,
    pub cvar: f64,
    /// 95 % confidence interval of `var` from the runs. With one draw per run: distribution-
    /// free, between the order statistics whose ranks are `N nu -/+ 1.96 sqrt(N nu (1 - nu))`;
    /// with strata: the mixture's quantiles at `nu -/+ 1.96 s / sqrt(N)`, `s` the spread over
    /// runs of each run's share of mass at or below `var`.
    pub var_ci95: [f64; 2],
    /// Standard error of `cvar` (asymptotic: the standard deviation over the runs of each
    /// run's mean of `VaR + (risk - VaR)+ / (1 - nu)` over its strata, divided by `sqrt(N)`).
    pub cvar_se: f64,
    /// 95 % confidence interval of `cvar`, `cvar -/+ 1.96 cvar_se` (its coverage, measured on
    /// known distributions: 93.5 % with 2000 runs of one draw, 93.9 and 94.5 % with 1000 runs
    /// of strata).
    pub cvar_ci95: [f64; 2],
    /// Risk at or below the reserve, `exp(gamma / lambda) - 1`.
    pub max_risk: f64,
    pub gamma_kj: f64,
    pub lambda_kj: f64,
    pub battery_kj: f64,
    /// Expected number of runs in the tail, N (1 - nu).
    pub tail_samples: f64,
    pub histogram: HistogramDto,
}

/// Where the time went, ms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Timing {
    pub wall_ms: f64,
    /// Flight simulation, CPU time summed over threads.
    pub simulation_cpu_ms: f64,
    /// Energy model, CPU time summed over threads.
    pub inference_cpu_ms: f64,
}

/// The vehicle: which one (`GET /v1/vehicles` lists them), and overrides of its airframe's
/// parameters (the wire form of [`VehicleParams`]; the same fields and units). A field left
/// out is the named vehicle's own (`GET /v1/vehicles/{name}`, its `airframe`); the defaults
/// below are the Matrice 100's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = Vehicle)]
pub struct VehicleDto {
    /// The vehicle's name in the registry. Default `m100`, the DJI Matrice 100.
    #[schema(example = "m100", min_length = 1, max_length = 64)]
    #[serde(default = "default_vehicle_name")]
    pub name: String,
    /// Mass with battery, without payload, kg. Default 3.71 (Matrice 100). The energy models
    /// answer for the total with the payload (as `payload_kg` says): a heavier airframe is the
    /// fitted one carrying the difference, and outside the trained totals the power is scaled
    /// by the Liu model's physics, with a warning; beyond the vehicle's
    /// `envelope.total_mass_band_kg` with the payload refused. The bounds here are the
    /// Matrice 100's; a package vehicle's are its envelope's (`GET /v1/vehicles`).
    #[schema(minimum = 3.21, maximum = 4.71)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_kg: Option<f64>,
    /// Maximum tilt of the thrust vector from vertical, degrees. Default 35.
    #[schema(exclusive_minimum = 5.0, exclusive_maximum = 80.0)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_tilt_deg: Option<f64>,
    /// Linear (rotor) drag on the air-relative velocity, N per m/s. Default: the Matrice 100
    /// fit of `models/flight-profile.json`.
    #[schema(minimum = 0.0, maximum = 10.0)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag_linear_kgps: Option<f64>,
    /// Quadratic (airframe) drag coefficient on the air-relative velocity. Default: the same fit.
    #[schema(minimum = 0.0, maximum = 5.0)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag_coefficient: Option<f64>,
    /// Reference area for drag, m^2. Default 0.25.
    #[schema(minimum = 0.0, maximum = 10.0)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drag_area_m2: Option<f64>,
    /// Time constant of roll and pitch following their commands, s. Default 0.2.
    #[schema(exclusive_minimum = 0.0, maximum = 5.0)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attitude_time_constant_s: Option<f64>,
    /// Maximum yaw rate, deg/s. Default 90.
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_yaw_rate_dps: Option<f64>,
    /// Maximum total thrust, N, at least 1.2 x the weight with payload. Default 72.8.
    #[schema(exclusive_minimum = 0.0)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_thrust_n: Option<f64>,
    /// Standard deviation of the dynamics noise on each acceleration axis, m/s^2. Default 0.1.
    #[schema(minimum = 0.0, maximum = 10.0)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_noise_std_mps2: Option<f64>,
}

fn default_vehicle_name() -> String {
    crate::vehicle::registry::DEFAULT_VEHICLE.into()
}

impl Default for VehicleDto {
    /// The Matrice 100 as it is.
    fn default() -> Self {
        Self {
            name: default_vehicle_name(),
            mass_kg: None,
            max_tilt_deg: None,
            drag_linear_kgps: None,
            drag_coefficient: None,
            drag_area_m2: None,
            attitude_time_constant_s: None,
            max_yaw_rate_dps: None,
            max_thrust_n: None,
            accel_noise_std_mps2: None,
        }
    }
}

impl VehicleDto {
    /// The named vehicle `name` with every parameter given: what `GET /v1/vehicles` shows.
    pub fn full(name: &str, p: VehicleParams) -> Self {
        Self {
            name: name.into(),
            mass_kg: Some(p.mass_kg),
            max_tilt_deg: Some(p.max_tilt_deg),
            drag_linear_kgps: Some(p.drag_linear_kgps),
            drag_coefficient: Some(p.drag_coefficient),
            drag_area_m2: Some(p.drag_area_m2),
            attitude_time_constant_s: Some(p.attitude_time_constant_s),
            max_yaw_rate_dps: Some(p.max_yaw_rate_dps),
            max_thrust_n: Some(p.max_thrust_n),
            accel_noise_std_mps2: Some(p.accel_noise_std_mps2),
        }
    }

    /// The vehicle's airframe `base` with the fields given here instead.
    pub fn over(&self, base: VehicleParams) -> VehicleParams {
        VehicleParams {
            mass_kg: self.mass_kg.unwrap_or(base.mass_kg),
            max_tilt_deg: self.max_tilt_deg.unwrap_or(base.max_tilt_deg),
            drag_linear_kgps: self.drag_linear_kgps.unwrap_or(base.drag_linear_kgps),
            drag_coefficient: self.drag_coefficient.unwrap_or(base.drag_coefficient),
            drag_area_m2: self.drag_area_m2.unwrap_or(base.drag_area_m2),
            attitude_time_constant_s: self
                .attitude_time_constant_s
                .unwrap_or(base.attitude_time_constant_s),
            max_yaw_rate_dps: self.max_yaw_rate_dps.unwrap_or(base.max_yaw_rate_dps),
            max_thrust_n: self.max_thrust_n.unwrap_or(base.max_thrust_n),
            accel_noise_std_mps2: self
                .accel_noise_std_mps2
                .unwrap_or(base.accel_noise_std_mps2),
        }
    }
}

/// Distribution of a per-run quantity over the completed runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = Distribution)]
pub struct DistributionDto {
    pub mean: f64,
    /// Sample standard deviation (N - 1 denominator; 0 for one sample).
    pub std: f64,
    pub min: f64,
    pub max: f64,
    pub quantiles: QuantilesDto,
    pub histogram: HistogramDto,
}

/// Quantiles by linear interpolation between order statistics (NumPy's default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = Quantiles)]
pub struct QuantilesDto {
    pub p05: f64,
    pub p25: f64,
    pub p50: f64,
    pub p75: f64,
    pub p95: f64,
    pub p99: f64,
}

/// Equal-width histogram: `counts[i]` samples in `[edges[i], edges[i + 1])` (the last bin
/// closed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = Histogram)]
pub struct HistogramDto {
    pub edges: Vec<f64>,
    pub counts: Vec<u64>,
}

impl From<&Histogram> for HistogramDto {
    fn from(h: &Histogram) -> Self {
        Self {
            edges: h.edges.clone(),
            counts: h.counts.clone(),
        }
    }
}

impl From<&EnergySummary> for DistributionDto {
    fn from(e: &EnergySummary) -> Self {
        let q: &Quantiles = &e.quantiles;
        Self {
            mean: e.mean,
            std: e.std,
            min: e.min,
            max: e.max,
            quantiles: QuantilesDto {
                p05: q.p05,
                p25: q.p25,
                p50: q.p50,
                p75: q.p75,
                p95: q.p95,
                p99: q.p99,
            },
            histogram: (&e.histogram).into(),
        }
    }
}

/// Schemas written by hand where the derive cannot say what validation accepts: the ranges of
/// the normals, which differ by what they describe, and the two forms of a waypoint. A test
/// (`tests/it/api.rs`) checks every bound of the request schema against the validation.
pub(crate) mod schemas {
    use utoipa::openapi::schema::{
        AdditionalProperties, ArrayBuilder, KnownFormat, ObjectBuilder, OneOfBuilder, Schema,
        SchemaFormat, Type,
    };
    use utoipa::openapi::{Ref, RefOr};

    /// The forms the `oneOf`s below offer, each a named component (registered by
    /// `api::openapi`), so that generated clients name their classes after what they are
    /// instead of numbering anonymous ones (`...Type0`, `...Type1`).
    pub fn forms() -> Vec<(&'static str, RefOr<Schema>)> {
        vec![
            ("LocalWaypoint", local_waypoint().into()),
            ("GeoWaypoint", geo_waypoint().into()),
            (
                "LocalTakeoff",
                point(
                    "A take-off point in the site's local ENU frame, m.",
                    local_horizontal(),
                )
                .into(),
            ),
            (
                "GeoTakeoff",
                point("A WGS84 take-off point.", geo_horizontal()).into(),
            ),
            ("AdaptiveRuns", adaptive_runs().into()),
            (
                "JsonDocument",
                <JsonDocument as utoipa::PartialSchema>::schema(),
            ),
        ]
    }

    fn form(name: &str) -> Ref {
        Ref::from_schema_name(name)
    }

    /// A JSON document as a file or a manifest holds it: the one schema every free-form object
    /// of the contract refers to (`#[schema(value_type = JsonDocument)]`), open to any key, so
    /// that generated clients type it as a map instead of an empty object.
    pub struct JsonDocument;

    impl utoipa::PartialSchema for JsonDocument {
        fn schema() -> RefOr<Schema> {
            Schema::from(
                ObjectBuilder::new()
                    .schema_type(Type::Object)
                    .description(Some("A JSON document, as the file holds it."))
                    .additional_properties(Some(AdditionalProperties::FreeForm(true))),
            )
            .into()
        }
    }

    impl utoipa::ToSchema for JsonDocument {
        fn name() -> std::borrow::Cow<'static, str> {
            "JsonDocument".into()
        }
    }

    fn number(description: &str, min: f64, max: f64) -> ObjectBuilder {
        ObjectBuilder::new()
            .schema_type(Type::Number)
            .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double)))
            .description(Some(description))
            .minimum(Some(min))
            .maximum(Some(max))
    }

    fn closed(object: ObjectBuilder) -> ObjectBuilder {
        object
            .schema_type(Type::Object)
            .additional_properties(Some(AdditionalProperties::FreeForm(false)))
    }

    fn normal(description: &str, mean: ObjectBuilder, std: ObjectBuilder) -> Schema {
        closed(ObjectBuilder::new())
            .description(Some(description))
            .property("mean", mean)
            .required("mean")
            .property("std", std.default(Some(0.0.into())))
            .into()
    }

    /// A normal distribution of a compass bearing the wind blows from, degrees.
    pub fn bearing_normal() -> Schema {
        normal(
            "A normal distribution of the compass bearing the wind blows FROM, degrees (0 = from North, 90 = from East).",
            number("Mean bearing, degrees.", -360.0, 360.0),
            number(
                "Standard deviation, degrees (beyond 360 the direction is uniform anyway). Default 0.",
                0.0,
                360.0,
            ),
        )
    }

    /// A normal distribution of an inlet speed, m/s.
    pub fn speed_normal() -> Schema {
        let wind = crate::vehicle::envelope::m100().wind_mps;
        normal(
            "A normal distribution of the inlet speed, m/s, truncated at zero.",
            number(
                &format!(
                    "Mean speed, m/s. Up to the strongest mean wind the vehicle's flights met ({} m/s for the Matrice 100) as it stands; above it, up to its band ({} m/s), with a warning and a decision at best `uncertain`; beyond, refused. The maximum here is the Matrice 100's; a package vehicle's is its envelope's (GET /v1/vehicles).",
                    wind.0, wind.1
                ),
                0.0,
                wind.1,
            ),
            number(
                "Standard deviation, m/s. Default 0.",
                0.0,
                crate::wind::InletNormal::MAX_SPEED_MPS,
            ),
        )
    }

    fn waypoint(description: &str, horizontal: [(&str, ObjectBuilder); 2]) -> Schema {
        let mut w = closed(ObjectBuilder::new()).description(Some(description));
        for (name, schema) in horizontal {
            w = w.property(name, schema).required(name);
        }
        w.property(
            "alt_m",
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .description(Some(
                    "Height above the site's ground datum (z = 0 of its frame), or above the take-off point without a site, m.",
                ))
                .minimum(Some(0.0)),
        )
        .required("alt_m")
        .property(
            "hover_s",
            number("Hover time at this waypoint, s. Default 0.", 0.0, 3600.0)
                .default(Some(0.0.into())),
        )
        .property(
            "speed_mps",
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .description(Some(
                    "Cruise speed from this waypoint on, m/s, until a later waypoint sets another (a mission's speed change); before the first, the route's `cruise_airspeed_mps`. Checked against the vehicle's envelope as that is (the maximum here is the Matrice 100's).",
                ))
                .exclusive_minimum(Some(0.0))
                .maximum(Some(18.0)),
        )
        .into()
    }

    fn point(description: &str, horizontal: [(&str, ObjectBuilder); 2]) -> Schema {
        let mut p = closed(ObjectBuilder::new()).description(Some(description));
        for (name, schema) in horizontal {
            p = p.property(name, schema).required(name);
        }
        p.into()
    }

    /// A take-off point on the ground: local or WGS84.
    pub fn takeoff_point() -> Schema {
        OneOfBuilder::new()
            .description(Some("Take-off point on the ground: local ENU metres, or WGS84 on a geo-referenced site."))
            .item(form("LocalTakeoff"))
            .item(form("GeoTakeoff"))
            .into()
    }

    fn local_horizontal() -> [(&'static str, ObjectBuilder); 2] {
        let metres = |d: &str| {
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .description(Some(d))
        };
        [
            ("east_m", metres("East of the site's origin, m.")),
            ("north_m", metres("North of the site's origin, m.")),
        ]
    }

    fn geo_horizontal() -> [(&'static str, ObjectBuilder); 2] {
        [
            ("lat_deg", number("Latitude, degrees.", -90.0, 90.0)),
            ("lon_deg", number("Longitude, degrees.", -180.0, 180.0)),
        ]
    }

    fn count(description: &str) -> ObjectBuilder {
        ObjectBuilder::new()
            .schema_type(Type::Integer)
            .description(Some(description))
            .minimum(Some(1))
            .maximum(Some(100_000))
    }

    /// A mission file's content: text, or JSON.
    pub fn mission_content() -> Schema {
        text_or_json(
            "The mission file's content: its text as a string (every format), or the JSON document itself (`qgc_plan`, `geojson`).",
        )
    }

    /// A buildings file's content (`POST /v1/sites`).
    pub fn buildings_content() -> Schema {
        text_or_json(
            "The buildings file's content: its text as a string (both formats), or the GeoJSON document itself.",
        )
    }

    fn text_or_json(description: &str) -> Schema {
        OneOfBuilder::new()
            .description(Some(description))
            .item(ObjectBuilder::new().schema_type(Type::String))
            .item(form("JsonDocument"))
            .into()
    }

    fn adaptive_runs() -> Schema {
        closed(ObjectBuilder::new())
            .description(Some(
                "Batches of runs in index order until the half-width of the CVaR's 95 % interval is at most `target_cvar_halfwidth`, or `max` runs are spent. Seeded: the same answer for any thread count, and the runs a fixed count of the same number would fly.",
            ))
            .property(
                "target_cvar_halfwidth",
                ObjectBuilder::new()
                    .schema_type(Type::Number)
                    .description(Some(
                        "Half-width of the CVaR's 95 % interval to reach (risk units, as `risk.cvar_ci95`).",
                    ))
                    .exclusive_minimum(Some(0.0))
                    .examples([serde_json::json!(0.005)]),
            )
            .required("target_cvar_halfwidth")
            .property(
                "max",
                count("Budget: the most runs. The server's run limits apply to it.")
                    .examples([serde_json::json!(20000)]),
            )
            .required("max")
            .property(
                "min",
                count("Runs of the first batch, before the interval is first looked at; at most `max`. Default 1000 (or `max` if smaller).")
                    .default(Some(super::DEFAULT_FIRST_BATCH.into())),
            )
            .into()
    }

    /// A fixed run count, or an adaptive one.
    pub fn runs() -> Schema {
        OneOfBuilder::new()
            .description(Some(
                "Monte Carlo runs: a whole number, or an adaptive count. Default 1000; at most the server's `max_runs_per_route` (default 100000, the maximum given here; a deployment may raise it to 1000000).",
            ))
            .item(count("A fixed number of runs.").default(Some(1000.into())))
            .item(form("AdaptiveRuns"))
            .into()
    }

    fn local_waypoint() -> Schema {
        waypoint(
            "A waypoint in the site's local ENU frame (east, north, up), m.",
            local_horizontal(),
        )
    }

    fn geo_waypoint() -> Schema {
        waypoint(
            "A WGS84 waypoint (on a geo-referenced site, or placed relative to the first waypoint without a site).",
            geo_horizontal(),
        )
    }

    /// The waypoints of a route: at least two, each local (`east_m`, `north_m` in the site's
    /// ENU frame) or WGS84 (`lat_deg`, `lon_deg`); one route uses one form.
    pub fn waypoints() -> Schema {
        ArrayBuilder::new()
            .description(Some(
                "Waypoints, either all local (`east_m`, `north_m`) or all WGS84 (`lat_deg`, `lon_deg`); at most the server's `max_waypoints` (default 1000).",
            ))
            .items(
                OneOfBuilder::new()
                    .item(form("LocalWaypoint"))
                    .item(form("GeoWaypoint")),
            )
            .min_items(Some(2))
            .max_items(Some(1000))
            .into()
    }
}

#[cfg(test)]
mod tests {
    use super::BatteryDto;

    /// The Matrice 100's TB48D pack (129.96 Wh) at 95 % charge with 80 % usable: 129.96 x 3.6
    /// x 0.95 x 0.8 kJ; the energy form passes through.
    #[test]
    fn battery_forms_give_the_usable_energy() {
        let pack = BatteryDto {
            usable_energy_kj: None,
            capacity_wh: Some(129.96),
            state_of_charge: Some(0.95),
            usable_share: Some(0.8),
        };
        let kj = pack.usable_kj().unwrap();
        assert!((kj - 355.570_56).abs() < 1e-9, "{kj}");
        let full = BatteryDto {
            usable_share: None,
            state_of_charge: Some(1.0),
            ..pack.clone()
        };
        assert!((full.usable_kj().unwrap() - 467.856).abs() < 1e-9);
        assert_eq!(BatteryDto::energy_kj(120.0).usable_kj(), Ok(120.0));
        assert_eq!(BatteryDto::default().usable_kj(), Ok(369.36));
        let mixed = BatteryDto {
            usable_energy_kj: Some(100.0),
            ..pack
        };
        assert_eq!(mixed.usable_kj().unwrap_err().0, "battery");
    }
}
