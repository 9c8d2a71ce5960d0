//! What an assessment is asked: the routes, their vehicle, payload, battery, wind, risk
//! profile, decision rule and what-if limits, each field with its default.

use crate::vehicle::{FlightProfile, VehicleParams};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{RunsDto, schemas, whole_number};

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
/// patterns, other frames), is in docs/api.md's "Missions" section; a refused item is a 422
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
