//! What an assessment answers: per route the energy and risk figures, the decision, the
//! what-if limits, the contingencies and candidates, the model and the timing.

use crate::risk::{EnergySummary, Histogram, Quantiles};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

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

impl From<crate::assess::what_if::SearchEnd> for LimitEndDto {
    fn from(e: crate::assess::what_if::SearchEnd) -> Self {
        use crate::assess::what_if::SearchEnd;
        match e {
            SearchEnd::Found => Self::Found,
            SearchEnd::GoAtSearchMax => Self::GoAtSearchMax,
            SearchEnd::NotGoAsRequested => Self::NotGoAsRequested,
        }
    }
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
