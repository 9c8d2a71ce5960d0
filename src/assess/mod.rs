//! The assessment use case shared by the CLI and the HTTP API: request DTO -> validated
//! scenarios -> Monte Carlo -> energy model -> risk summary -> response DTO.

pub mod adaptive;
pub mod dto;
mod validate;
pub mod what_if;

pub use validate::{
    FieldError, FlightSettings, FlightSettingsDto, ValidRoute, validate_route, validate_settings,
    within_duration,
};

use crate::energy::EnergyModel;
pub use crate::error::UseCaseError;
use crate::risk::{Decision, DecisionRule, RiskLevel, Verdict};
use crate::risk::{
    EnergySummary, Histogram, RiskProfile, RiskSummary, StratifiedRisks, summarise_stratified_risk,
};
use crate::sim::{
    FactorStrata, MonteCarloError, MonteCarloResult, RunOutcome, Scenario, chunk_runs,
    ground_wait_energy_kj, run_monte_carlo_range,
};
use crate::site::SiteCatalog;
use crate::vehicle::VehicleCatalog;
use dto::{
    AdaptiveRunsReport, AssessmentRequest, AssessmentResponse, CandidateReport, ContingencyReport,
    DecisionDto, DecisionReport, LandingChargeDto, LandingReport, LimitEndDto, LimitReport,
    LimitsReport, MeanP05, MeanP95, ModelRef, RiskReport, RouteAssessment, RouteRequest,
    SegmentReport, Timing,
};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Size limits of one request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_routes: usize,
    pub max_waypoints: usize,
    pub max_runs_per_route: usize,
    /// Longest nominal duration of one run, s: what one run may cost in CPU (its memory does
    /// not grow with it: the energy is taken as it flies, `sim::RunEnergy`).
    pub max_run_duration_s: f64,
    /// Lowest height above home of a mission's legs with a horizontal part, m.
    pub min_leg_height_m: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_routes: 100,
            max_waypoints: 1000,
            max_runs_per_route: 100_000,
            max_run_duration_s: 4.0 * 3600.0,
            min_leg_height_m: 3.0,
        }
    }
}

/// Simulated flight time the routes may ask for, their budgets' runs x nominal duration, hours:
/// the most work of a request, whatever its mix of runs and route lengths.
pub fn simulated_flight_hours(routes: &[ValidRoute]) -> f64 {
    flight_hours(routes, ValidRoute::budget_runs)
}

/// Simulated flight time the routes typically take, hours: [`simulated_flight_hours`] with
/// each what-if search at its typical evaluations instead of its most.
pub fn typical_flight_hours(routes: &[ValidRoute]) -> f64 {
    flight_hours(routes, ValidRoute::typical_runs)
}

fn flight_hours(routes: &[ValidRoute], runs: fn(&ValidRoute) -> usize) -> f64 {
    routes
        .iter()
        .map(|v| runs(v) as f64 * v.scenario.nominal_airborne_s())
        .sum::<f64>()
        / 3600.0
}

/// Simulated flight-seconds an assessment flew: every route's runs times their mean flight
/// time, once for the route and once per what-if evaluation (whose flights last about as long),
/// and the scouts' runs.
pub fn flight_seconds_flown(out: &AssessmentResponse) -> f64 {
    out.routes
        .iter()
        .map(|r| {
            let searches = r
                .limits
                .map_or([None, None], |l| [l.payload_kg, l.wind_speed_mps]);
            let evaluations: u64 = searches.iter().flatten().map(|s| s.evaluations).sum();
            let scout_runs: u64 = searches
                .iter()
                .flatten()
                .map(|s| s.scout_evaluations * s.scout_runs)
                .sum();
            let mean_s = r.flight_time_s.as_ref().map_or(0.0, |t| t.mean);
            // A fleet query flies one more Monte Carlo per other payload (about as long), and a
            // contingency flight its own.
            let mut payloads: Vec<f64> = Vec::new();
            for c in r.candidates.iter().filter(|c| !c.shares_route_flights) {
                if !payloads.contains(&c.payload_kg) {
                    payloads.push(c.payload_kg);
                }
            }
            let contingency_s = r
                .contingency
                .as_ref()
                .map_or(0.0, |c| r.runs as f64 * c.flight_time_s_mean.unwrap_or(0.0));
            r.runs as f64 * mean_s * (1 + evaluations + payloads.len() as u64) as f64
                + scout_runs as f64 * mean_s
                + contingency_s
        })
        .sum()
}

/// What an assessment needs besides the request: loaded once, shared.
#[derive(Clone)]
pub struct AssessContext {
    pub sites: Arc<SiteCatalog>,
    /// The process's energy model: the compiled-in Matrice 100's (a package vehicle flies
    /// with its own).
    pub model: Arc<dyn EnergyModel>,
    pub vehicles: Arc<VehicleCatalog>,
    pub limits: Limits,
}

impl AssessContext {
    /// The compiled-in vehicles alone, the Matrice 100 flying with `model`.
    pub fn new(sites: Arc<SiteCatalog>, model: Arc<dyn EnergyModel>, limits: Limits) -> Self {
        Self {
            vehicles: Arc::new(VehicleCatalog::builtin(model.clone())),
            sites,
            model,
            limits,
        }
    }
}

/// Validates every route of the request, collecting all errors.
pub fn validate_request(
    req: &AssessmentRequest,
    ctx: &AssessContext,
) -> Result<Vec<ValidRoute>, UseCaseError> {
    let mut errors = Vec::new();
    if req.routes.is_empty() {
        errors.push(FieldError {
            field: "routes".into(),
            detail: "at least one route is needed".into(),
        });
    }
    if req.routes.len() > ctx.limits.max_routes {
        // Refuse before validating an unbounded number of routes.
        return Err(UseCaseError::Invalid(vec![FieldError {
            field: "routes".into(),
            detail: format!(
                "{} routes; at most {} per request",
                req.routes.len(),
                ctx.limits.max_routes
            ),
        }]));
    }
    if !(1..=1000).contains(&req.histogram_bins) {
        errors.push(FieldError {
            field: "histogram_bins".into(),
            detail: format!("{} must be in [1, 1000]", req.histogram_bins),
        });
    }
    let mut valid = Vec::new();
    for (i, r) in req.routes.iter().enumerate() {
        match validate_route(r, i, ctx) {
            Ok(v) => valid.push(v),
            Err(e) => errors.extend(e),
        }
    }
    if errors.is_empty() {
        Ok(valid)
    } else {
        Err(UseCaseError::Invalid(errors))
    }
}

/// Validates and runs a request on the current rayon pool. `progress(done_runs, total_runs)`.
pub fn assess(
    req: &AssessmentRequest,
    ctx: &AssessContext,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<AssessmentResponse, UseCaseError> {
    assess_cancellable(req, ctx, progress, &AtomicBool::new(false))
}

/// [`assess`] that stops with [`UseCaseError::Cancelled`] soon after `cancel` is set.
pub fn assess_cancellable(
    req: &AssessmentRequest,
    ctx: &AssessContext,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Result<AssessmentResponse, UseCaseError> {
    let routes = validate_request(req, ctx)?;
    assess_validated(req, &routes, progress, cancel)
}

/// One route's Monte Carlo in domain terms: what an assessment's response and a sweep goal's
/// result are both built from.
#[derive(Debug, Clone)]
pub struct RouteOutcome {
    pub mc: MonteCarloResult,
    /// Risk of every run at each stratum of its prediction error, failed runs at the
    /// profile's maximum ([`crate::sim::PredictionError::strata`]).
    pub risks: StratifiedRisks,
    /// Mean, VaR and CVaR of `risks` at the route's level.
    pub risk: RiskSummary,
}

impl RouteOutcome {
    /// The outcome of the first `runs` runs alone, summarised at `level`.
    pub fn prefix(&self, runs: usize, level: RiskLevel) -> Result<Self, UseCaseError> {
        let risks = self.risks.prefix(runs);
        Ok(Self {
            mc: MonteCarloResult {
                runs: self.mc.runs[..runs].to_vec(),
                ..MonteCarloResult::default()
            },
            risk: summarise_stratified_risk(&risks, level)?,
            risks,
        })
    }

    /// Each run's risk at its drawn energy (failed runs at the maximum): one value per run,
    /// what the risk histogram counts.
    pub fn drawn_risks(&self, profile: &RiskProfile) -> Vec<f64> {
        self.mc
            .runs
            .iter()
            .map(|r| r.energy_kj.map_or(profile.max_risk(), |e| profile.risk(e)))
            .collect()
    }

    /// Failed runs by reason.
    pub fn failures(&self) -> BTreeMap<String, u64> {
        let mut failures = BTreeMap::new();
        for f in self.mc.runs.iter().filter_map(|r| r.failure) {
            *failures.entry(f.as_str().to_string()).or_insert(0u64) += 1;
        }
        failures
    }

    /// Runs that could not follow the route.
    pub fn failed_runs(&self) -> usize {
        self.mc
            .runs
            .iter()
            .filter(|r| r.energy_kj.is_none())
            .count()
    }

    /// Energy of the completed runs, kJ, with a histogram of `bins`; `None` when every run
    /// failed.
    pub fn energy_kj(&self, bins: usize) -> Result<Option<EnergySummary>, UseCaseError> {
        summary_of(&self.mc.completed_energies_kj(), bins)
    }

    /// Flight time of the completed runs, s.
    pub fn flight_time_s(&self, bins: usize) -> Result<Option<EnergySummary>, UseCaseError> {
        summary_of(&self.mc.completed_flight_times_s(), bins)
    }
}

fn summary_of(samples: &[f64], bins: usize) -> Result<Option<EnergySummary>, UseCaseError> {
    if samples.is_empty() {
        return Ok(None);
    }
    Ok(Some(EnergySummary::new(samples, bins)?))
}

/// Flies one validated route's Monte Carlo and turns its energies into risk: the seam between
/// the engine and its use cases (assessments, sweep goals). With a CVaR target, batches of runs
/// until it is met or the budget is spent ([`adaptive`]). `progress(done_runs)`.
pub fn run_route(
    v: &ValidRoute,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &AtomicBool,
) -> Result<RouteOutcome, UseCaseError> {
    let chunk = chunk_runs(v.scenario.nominal_airborne_s());
    let mut end = v.target.as_ref().map_or(v.runs.get(), |t| {
        adaptive::first_batch_end(t, v.runs, chunk)
    });
    let mut mc = MonteCarloResult::default();
    let strata = v.scenario.prediction_error.strata();
    let mut risks = StratifiedRisks::new(strata.weights.clone());
    loop {
        let done = mc.runs.len();
        let batch = run_monte_carlo_range(
            &v.scenario,
            done..end,
            v.seed,
            v.vehicle.model.as_ref(),
            &|d| progress(done + d),
            cancel,
        )
        .map_err(|e| match e {
            MonteCarloError::Cancelled => UseCaseError::Cancelled,
            MonteCarloError::Energy(e) => UseCaseError::Energy(e),
        })?;
        add_run_risks(&mut risks, &v.scenario, &strata, &v.profile, &batch.runs);
        mc.append(batch);
        let risk = summarise_stratified_risk(&risks, v.level)?;
        let next = v.target.as_ref().and_then(|t| {
            adaptive::next_batch_end(end, risk.interval.cvar_halfwidth(), t, v.runs, chunk)
        });
        match next {
            Some(e) => end = e,
            None => return Ok(RouteOutcome { mc, risks, risk }),
        }
    }
}

/// Adds `runs`' risks under `profile` to `risks`: each completed run's risk at every stratum
/// of its prediction-error factor (`strata`, the scenario's), integrated over it rather than
/// read at the run's one draw; a failed run's at the profile's maximum.
fn add_run_risks(
    risks: &mut StratifiedRisks,
    scn: &Scenario,
    strata: &FactorStrata,
    profile: &RiskProfile,
    runs: &[RunOutcome],
) {
    let ground_kj = scn.ground_wait_energy_kj();
    for r in runs {
        match r.energy_strata_kj(strata, ground_kj) {
            Some(energies) => risks.push_run(energies.map(|e| profile.risk(e))),
            None => risks.push_certain(profile.max_risk()),
        }
    }
}

/// [`add_run_risks`] of every run of `mc`, flown on `scn`.
fn run_risks(scn: &Scenario, profile: &RiskProfile, mc: &MonteCarloResult) -> StratifiedRisks {
    let strata = scn.prediction_error.strata();
    let mut risks = StratifiedRisks::new(strata.weights.clone());
    add_run_risks(&mut risks, scn, &strata, profile, &mc.runs);
    risks
}

/// Runs routes [`validate_request`] already turned into scenarios (`routes[i]` from
/// `req.routes[i]`), for callers that validate first to check budgets.
pub fn assess_validated(
    req: &AssessmentRequest,
    routes: &[ValidRoute],
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Result<AssessmentResponse, UseCaseError> {
    let total: usize = routes.iter().map(ValidRoute::budget_runs).sum();
    let mut done_before = 0;
    let mut out = Vec::with_capacity(routes.len());
    for (v, r) in routes.iter().zip(&req.routes) {
        let outcome = run_route(v, &|d| progress(done_before + d, total), cancel)?;
        let decision = r
            .decision
            .as_ref()
            .map(|d| decision_of(d, v, &outcome))
            .transpose()?;
        let limits = match (&v.what_if, &decision) {
            // A route that leaves its geofence is no_go at any payload or wind.
            (Some(_), Some(_)) if v.geofence_breach.is_some() => None,
            (Some(_), Some((rule, _))) => {
                let after = done_before + v.runs.get();
                Some(what_if_report(
                    v,
                    rule,
                    &outcome,
                    &|d| progress(after + d, total),
                    cancel,
                )?)
            }
            _ => None,
        };
        // After the route and its margins: the contingency flight, then the candidates'.
        let candidates_runs = v.candidate_payloads().len() * v.runs.get();
        let candidates_at = done_before + v.budget_runs() - candidates_runs;
        let contingency = match &v.contingency {
            Some(c) => {
                let after = candidates_at - v.runs.get();
                Some(contingency_report(
                    v,
                    c,
                    &|d| progress(after + d, total),
                    cancel,
                )?)
            }
            None => None,
        };
        done_before += v.budget_runs();
        let made = decision.map(|(rule, made)| decision_report(&rule, made));
        let mut report = route_assessment(r, v, &outcome, made, limits, req.histogram_bins)?;
        report.contingency = contingency;
        report.candidates = candidate_reports(
            v,
            r.decision.as_ref(),
            &outcome,
            &|d| progress(candidates_at + d, total),
            cancel,
        )?;
        out.push(report);
    }
    Ok(AssessmentResponse {
        kind: Default::default(),
        routes: out,
    })
}

/// The rule a route's decision block gives (checked by validation) and its verdict on
/// `outcome`.
fn decision_of(
    d: &DecisionDto,
    v: &ValidRoute,
    outcome: &RouteOutcome,
) -> Result<(DecisionRule, Decision), UseCaseError> {
    let rule = d
        .rule(v.profile.battery_kj(), v.profile.lambda_kj())
        .map_err(|(field, detail)| UseCaseError::invalid(field, detail))?;
    let made = with_geofence(v, verdict_on(&rule, outcome));
    let notes: Vec<&str> = v
        .extrapolations
        .iter()
        .map(|e| e.warning.as_str())
        .collect();
    Ok((rule, within_envelope(&notes, made)))
}

/// `made`, at best `uncertain` where the flight lies outside its energy model's envelope
/// (`notes`, its warnings): a `go` may rest only on what the model was fitted on.
fn within_envelope(notes: &[&str], mut made: Decision) -> Decision {
    if made.verdict == Verdict::Go && !notes.is_empty() {
        made.verdict = Verdict::Uncertain;
        made.reason = format!(
            "{}; uncertain all the same: {}",
            made.reason,
            notes.join("; ")
        );
    }
    made
}

/// `made`, overruled to `no_go` where the route's planned path leaves its geofence.
fn with_geofence(v: &ValidRoute, mut made: Decision) -> Decision {
    if let Some(breach) = &v.geofence_breach {
        made.verdict = Verdict::NoGo;
        made.reason = format!("{breach}; besides, {}", made.reason);
    }
    made
}

/// `rule`'s verdict on a route's runs.
fn verdict_on(rule: &DecisionRule, outcome: &RouteOutcome) -> Decision {
    let energies: Vec<Option<f64>> = outcome.mc.runs.iter().map(|r| r.energy_kj).collect();
    let i = &outcome.risk.interval;
    crate::risk::decide(
        rule,
        &energies,
        outcome.risk.cvar,
        (i.cvar_low, i.cvar_high),
    )
}

fn decision_report(rule: &DecisionRule, made: Decision) -> DecisionReport {
    DecisionReport {
        verdict: made.verdict.into(),
        reason: made.reason,
        risk_limit: rule.risk_limit,
        reserve_kj: rule.reserve_kj,
        p_below_reserve: made.p_below_reserve,
        p_below_reserve_ci95: [made.p_below_reserve_ci95.0, made.p_below_reserve_ci95.1],
        landing_charge: LandingChargeDto {
            mean: made.landing_share_mean,
            p05: made.landing_share_p05,
        },
    }
}

/// The what-if search's view of an evaluation: `rule`'s verdict on the runs, and its margin:
/// the risk limit less the CVaR's upper 95 % bound (what decides `go`), both as the energies
/// whose risk they are (about linear in payload and wind, where the risk is exponential), kJ.
/// `go` only inside the energy model's envelope, as with the route's own decision.
fn probe_of(rule: &DecisionRule, v: &ValidRoute, outcome: &RouteOutcome) -> what_if::Probe {
    let profile = &v.profile;
    what_if::Probe {
        go: verdict_on(rule, outcome).verdict == Verdict::Go && v.extrapolations.is_empty(),
        margin: profile.energy_at_risk_kj(rule.risk_limit)
            - profile.energy_at_risk_kj(outcome.risk.interval.cvar_high),
    }
}

/// Searches the margins of `plan` for the validated route `v`, whose own evaluation is
/// `outcome`: each evaluation flies `v` with its payload or wind changed, nothing validated
/// again. `progress(done_runs)` counts each evaluation's whole budget.
fn what_if_report(
    v: &ValidRoute,
    rule: &DecisionRule,
    outcome: &RouteOutcome,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &AtomicBool,
) -> Result<LimitsReport, UseCaseError> {
    let started = std::time::Instant::now();
    let plan = v.what_if.unwrap_or_default();
    let as_requested = probe_of(rule, v, outcome);
    // Scouts fly the first runs of each evaluation; the request's own scout is the prefix of
    // its outcome (an adaptive route may have stopped before it).
    let scouting = v
        .scout_runs()
        .filter(|n| n.get() <= outcome.mc.runs.len())
        .map(|n| Ok::<_, UseCaseError>((n, probe_of(rule, v, &outcome.prefix(n.get(), v.level)?))))
        .transpose()?;
    let mut flown = 0;
    let mut search = |s: &what_if::Search, at: &dyn Fn(f64) -> Result<ValidRoute, UseCaseError>| {
        let found =
            what_if::find_limit(s, as_requested, scouting.map(|(_, p)| p), |x, fidelity| {
                let varied = match (fidelity, scouting) {
                    (what_if::Fidelity::Scout, Some((runs, _))) => at(x)?.with_runs(runs),
                    _ => at(x)?,
                };
                let before = flown;
                let outcome = run_route(&varied, &|d| progress(before + d), cancel)?;
                flown += varied.runs.get();
                Ok::<_, UseCaseError>(probe_of(rule, &varied, &outcome))
            })?;
        Ok::<_, UseCaseError>(LimitReport {
            value: found.value,
            bracket: [found.bracket.0, found.bracket.1],
            range: [s.from, s.to],
            tolerance: s.tolerance,
            evaluations: found.evaluations as u64,
            scout_evaluations: found.scouts as u64,
            scout_runs: scouting.map_or(0, |(n, _)| n.get() as u64),
            end: found.end.into(),
        })
    };
    // Past what the energy model was trained on (the total mass, the mean wind) every verdict
    // is at best uncertain: a search flies only up to that edge, and a route already at it
    // flies nothing.
    let mut within_edge =
        |s: &what_if::Search, edge: f64, at: &dyn Fn(f64) -> Result<ValidRoute, UseCaseError>| {
            if s.to <= edge {
                return search(s, at);
            }
            if s.from >= edge {
                return Ok(LimitReport {
                    value: as_requested.go.then_some(s.from),
                    bracket: [s.from, (s.from + 0.5 * s.tolerance).min(s.to)],
                    range: [s.from, s.to],
                    tolerance: s.tolerance,
                    evaluations: 0,
                    scout_evaluations: 0,
                    scout_runs: 0,
                    end: if as_requested.go {
                        LimitEndDto::Found
                    } else {
                        LimitEndDto::NotGoAsRequested
                    },
                });
            }
            let within = what_if::Search { to: edge, ..*s };
            let mut found = search(&within, at)?;
            found.range = [s.from, s.to];
            if found.end == LimitEndDto::GoAtSearchMax {
                // `go` at the edge, not `go` past it (half a tolerance past it, say).
                found.end = LimitEndDto::Found;
                found.bracket = [edge, (edge + 0.5 * s.tolerance).min(s.to)];
            }
            Ok(found)
        };
    let envelope = &v.vehicle.envelope;
    let payload_kg = plan
        .payload_kg
        .map(|s| {
            let edge_kg = envelope.heaviest_trained_payload_kg(v.scenario.vehicle.mass_kg);
            within_edge(&s, edge_kg, &|kg| Ok(v.with_payload_kg(kg)))
        })
        .transpose()?;
    let wind_speed_mps = plan
        .wind_speed_mps
        .map(|s| {
            within_edge(&s, envelope.wind_mps.0, &|mps| {
                v.with_mean_wind_speed_mps(mps)
                    .map_err(|e| UseCaseError::invalid("limits.wind_speed_mps", e.to_string()))
            })
        })
        .transpose()?;
    Ok(LimitsReport {
        payload_kg,
        wind_speed_mps,
        wall_ms: started.elapsed().as_secs_f64() * 1e3,
    })
}

/// One route's response.
fn route_assessment(
    r: &RouteRequest,
    v: &ValidRoute,
    outcome: &RouteOutcome,
    decision: Option<DecisionReport>,
    limits: Option<LimitsReport>,
    bins: usize,
) -> Result<RouteAssessment, UseCaseError> {
    let mc = &outcome.mc;
    let summary = &outcome.risk;
    let mut warnings: Vec<String> = v.warnings.clone();
    warnings.extend(v.extrapolations.iter().map(|e| e.warning.clone()));
    warnings.extend(summary.warning.iter().cloned());
    let failed = outcome.failed_runs();
    if failed > 0 {
        warnings.push(format!(
            "{failed} of {} runs could not follow the route and count as the worst case",
            mc.runs.len()
        ));
    }
    let adaptive_runs = v.target.map(|t| {
        let reached = summary.interval.cvar_halfwidth();
        AdaptiveRunsReport {
            target_cvar_halfwidth: t.halfwidth,
            cvar_halfwidth: reached,
            target_reached: adaptive::reached(reached, &t),
            min: t.first_batch.get() as u64,
            max: v.runs.get() as u64,
        }
    });
    if let Some(a) = adaptive_runs.filter(|a| !a.target_reached) {
        warnings.push(format!(
            "the budget of {} runs ran out with the CVaR's 95 % half-width at {:.4}, above the target {}",
            a.max, a.cvar_halfwidth, a.target_cvar_halfwidth
        ));
    }
    let info = v.vehicle.model.info();
    Ok(RouteAssessment {
        id: r.id.clone(),
        decision,
        limits,
        wind_field: v
            .scenario
            .wind
            .site
            .as_ref()
            .map_or_else(|| "uniform".to_string(), |s| s.name.clone()),
        model: ModelRef {
            name: info.name.clone(),
            version: info.version.clone(),
            runtime: info.runtime.clone(),
            prediction_error_log_sigma: v.scenario.prediction_error.log_sigma,
        },
        seed: v.seed,
        runs: mc.runs.len() as u64,
        adaptive_runs,
        completed_runs: (mc.runs.len() - failed) as u64,
        failed_runs: failed as u64,
        failures: outcome.failures(),
        energy_kj: outcome.energy_kj(bins)?.as_ref().map(Into::into),
        flight_time_s: outcome.flight_time_s(bins)?.as_ref().map(Into::into),
        risk: RiskReport {
            nu: summary.nu,
            mean: summary.mean,
            var: summary.var,
            cvar: summary.cvar,
            var_ci95: [summary.interval.var_low, summary.interval.var_high],
            cvar_se: summary.interval.cvar_se,
            cvar_ci95: [summary.interval.cvar_low, summary.interval.cvar_high],
            max_risk: v.profile.max_risk(),
            gamma_kj: v.profile.gamma_kj(),
            lambda_kj: v.profile.lambda_kj(),
            battery_kj: v.profile.battery_kj(),
            tail_samples: summary.tail_samples,
            histogram: (&Histogram::new(&outcome.drawn_risks(&v.profile), bins)).into(),
        },
        route_length_m: v.scenario.route.length_m(),
        segments: segment_reports(v, &outcome.mc),
        landings: landing_reports(v, &outcome.mc),
        contingency: None,
        candidates: Vec::new(),
        warnings,
        timing: Timing {
            wall_ms: mc.wall.as_secs_f64() * 1e3,
            simulation_cpu_ms: mc.simulation_cpu.as_secs_f64() * 1e3,
            inference_cpu_ms: mc.inference_cpu.as_secs_f64() * 1e3,
        },
    })
}

/// The route's segments with their energies over the completed runs; empty for a route of one
/// segment.
fn segment_reports(v: &ValidRoute, mc: &MonteCarloResult) -> Vec<SegmentReport> {
    let plan = v.scenario.route.segments(v.scenario.payload_kg);
    if plan.len() < 2 {
        return Vec::new();
    }
    let completed: Vec<&[f64]> = mc
        .runs
        .iter()
        .filter(|r| r.energy_kj.is_some())
        .map(|r| &r.segment_energies_kj[..])
        .collect();
    if completed.is_empty() {
        return Vec::new();
    }
    plan.iter()
        .enumerate()
        .map(|(i, s)| SegmentReport {
            sortie: s.sortie as u64,
            from_waypoint: s.from_waypoint as u64,
            to_waypoint: s.to_waypoint as u64,
            payload_kg: s.payload_kg,
            energy_kj: mean_p95(completed.iter().map(|e| e[i]).collect()),
        })
        .collect()
}

/// The battery at each landing on the way, over the completed runs.
fn landing_reports(v: &ValidRoute, mc: &MonteCarloResult) -> Vec<LandingReport> {
    let route = &v.scenario.route;
    let plan = route.segments(v.scenario.payload_kg);
    let battery_kj = v.profile.battery_kj();
    let completed: Vec<&RunOutcome> = mc.runs.iter().filter(|r| r.energy_kj.is_some()).collect();
    if completed.is_empty() {
        return Vec::new();
    }
    let mut waited_kj = 0.0;
    route
        .ground_stops()
        .iter()
        .enumerate()
        .map(|(k, stop)| {
            // Energy up to landing k: the segments of sorties 0..=k and the waits before it.
            let upto = plan.iter().take_while(|s| s.sortie <= k).count();
            let used: Vec<f64> = completed
                .iter()
                .map(|r| r.segment_energies_kj[..upto].iter().sum::<f64>() + waited_kj)
                .collect();
            let wait_kj = ground_wait_energy_kj(stop.wait_s);
            waited_kj += wait_kj;
            let left: Vec<f64> = used.iter().map(|e| battery_kj - e).collect();
            LandingReport {
                waypoint: stop.waypoint as u64,
                energy_used_kj: mean_p95(used),
                battery_left_kj: MeanP05 {
                    mean: mean(&left),
                    p05: quantile(left, 0.05),
                },
                ground_wait_s: stop.wait_s,
                ground_wait_energy_kj: wait_kj,
            }
        })
        .collect()
}

fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        f64::NAN
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// The `p` quantile (NaN for no samples).
fn quantile(mut x: Vec<f64>, p: f64) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.sort_by(f64::total_cmp);
    crate::risk::quantile_sorted(&x, p)
}

fn mean_p95(x: Vec<f64>) -> MeanP95 {
    MeanP95 {
        mean: mean(&x),
        p95: quantile(x, 0.95),
    }
}

/// Flies the contingency flight with the route's settings, seed and run count.
fn contingency_report(
    v: &ValidRoute,
    c: &validate::Contingency,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &AtomicBool,
) -> Result<ContingencyReport, UseCaseError> {
    let mut flight = v.with_runs(v.runs);
    flight.scenario.route = c.route.clone();
    flight.scenario.payload_kg = v.scenario.route.heaviest_payload_kg(v.scenario.payload_kg);
    flight.contingency = None;
    let outcome = run_route(&flight, progress, cancel)?;
    let energies = outcome.mc.completed_energies_kj();
    let times = outcome.mc.completed_flight_times_s();
    Ok(ContingencyReport {
        flight_time_s_mean: (!times.is_empty()).then(|| mean(&times)),
        from: c.from.to_string(),
        rally_index: c.rally_index as u64,
        rally_lat_deg: c.rally.lat_deg,
        rally_lon_deg: c.rally.lon_deg,
        rally_alt_m: c.rally.alt_m,
        distance_m: c.distance_m,
        completed_runs: energies.len() as u64,
        energy_kj: (!energies.is_empty()).then(|| mean_p95(energies)),
    })
}

/// A fleet query's answers: each candidate's risk (and verdict) over the route's own runs
/// where it carries the route's payload, or over one Monte Carlo per other payload (same seed
/// and runs), shared by the candidates carrying it.
fn candidate_reports(
    v: &ValidRoute,
    decision: Option<&DecisionDto>,
    outcome: &RouteOutcome,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &AtomicBool,
) -> Result<Vec<CandidateReport>, UseCaseError> {
    let mut flown: Vec<(f64, MonteCarloResult)> = Vec::new();
    for (k, payload_kg) in v.candidate_payloads().into_iter().enumerate() {
        let mut other = v.with_payload_kg(payload_kg);
        other.contingency = None;
        other.candidates = Vec::new();
        let done = k * v.runs.get();
        let o = run_route(&other, &|d| progress(done + d), cancel)?;
        flown.push((payload_kg, o.mc));
    }
    v.candidates
        .iter()
        .map(|c| {
            let shared = c.payload_kg == v.scenario.payload_kg;
            let mc = if shared {
                &outcome.mc
            } else {
                &flown
                    .iter()
                    .find(|(p, _)| *p == c.payload_kg)
                    .expect("flown above")
                    .1
            };
            let energies: Vec<Option<f64>> = mc.runs.iter().map(|r| r.energy_kj).collect();
            let risks = run_risks(&v.scenario, &c.profile, mc);
            let summary = summarise_stratified_risk(&risks, v.level)?;
            let i = &summary.interval;
            let decision = match decision {
                Some(d) => {
                    let rule = d
                        .rule(c.profile.battery_kj(), c.profile.lambda_kj())
                        .map_err(|(field, detail)| UseCaseError::invalid(field, detail))?;
                    let made = with_geofence(
                        v,
                        crate::risk::decide(
                            &rule,
                            &energies,
                            summary.cvar,
                            (i.cvar_low, i.cvar_high),
                        ),
                    );
                    // The route's notes but its payload's, which the candidate's own replaces.
                    let notes: Vec<&str> = v
                        .extrapolations
                        .iter()
                        .filter(|e| e.of != validate::Extrapolated::RoutePayload)
                        .map(|e| e.warning.as_str())
                        .chain(c.extrapolation.as_deref())
                        .collect();
                    let made = within_envelope(&notes, made);
                    Some(decision_report(&rule, made))
                }
                None => None,
            };
            let completed = mc.completed_energies_kj();
            Ok(CandidateReport {
                id: c.id.clone(),
                payload_kg: c.payload_kg,
                battery_kj: c.profile.battery_kj(),
                shares_route_flights: shared,
                energy_kj_mean: (!completed.is_empty()).then(|| mean(&completed)),
                risk_mean: summary.mean,
                var: summary.var,
                cvar: summary.cvar,
                cvar_ci95: [i.cvar_low, i.cvar_high],
                decision,
            })
        })
        .collect()
}
