//! Parse, don't validate: a route request becomes a [`Scenario`] and risk settings, or a list of
//! field errors naming the JSON path of what was wrong.

use super::adaptive::CvarTarget;
use super::dto::{
    BatteryDto, DEFAULT_FIRST_BATCH, FlightProfileDto, NormalDto, RiskDto, RouteRequest, RunsDto,
    VehicleDto, WaypointDto, WindDto,
};
use super::what_if::{Search, WhatIfPlan};
use super::{AssessContext, Limits};
pub use crate::error::FieldError;
use crate::math::{GeoOrigin, Vec3};
use crate::risk::{RiskLevel, RiskProfile};
use crate::sim::{
    GroundStop, PayloadChange, PredictionError, Route, RouteError, RunCount, Scenario, SimParams,
    TurbulenceSpec, WindSpec, chunk_runs,
};
use crate::vehicle::Vehicle;
use crate::vehicle::envelope::{Culprit, Envelope, Fit};
use crate::wind::{InletDistribution, InletError, InletNormal, MAX_MIXTURE_COMPONENTS};
use std::sync::Arc;

/// A route request turned into what the engine runs.
#[derive(Debug, Clone)]
pub struct ValidRoute {
    pub scenario: Scenario,
    /// The vehicle flying it: its envelope and the energy model its runs go through.
    pub vehicle: Arc<Vehicle>,
    /// The most runs: a fixed count, or an adaptive count's budget.
    pub runs: RunCount,
    /// Stop early once the CVaR is known this closely (adaptive runs).
    pub target: Option<CvarTarget>,
    pub seed: u64,
    pub profile: RiskProfile,
    pub level: RiskLevel,
    /// Margins to search after the route's own assessment.
    pub what_if: Option<WhatIfPlan>,
    /// What validation accepted but the answer should say (a mission's items flown through).
    pub warnings: Vec<String>,
    /// Where a mission's planned path leaves its geofence, in words: the decision is `no_go`.
    pub geofence_breach: Option<String>,
    /// The flight from the route's farthest point to the nearest rally point of its mission.
    pub contingency: Option<Contingency>,
    /// A fleet query's candidates.
    pub candidates: Vec<Candidate>,
    /// Where the route flies outside its energy model's envelope, within the extrapolation
    /// band: each is a warning, and the decision is at best `uncertain`.
    pub extrapolations: Vec<Extrapolation>,
}

/// A value outside the energy model's envelope but within its extrapolation band
/// ([`crate::vehicle::envelope`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Extrapolation {
    /// What it is of, so that a what-if search or a candidate replacing that value replaces
    /// its warning too.
    pub of: Extrapolated,
    /// The warning, naming the field (relative to the route).
    pub warning: String,
}

/// What an [`Extrapolation`] is of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extrapolated {
    /// The total mass with the route's own `payload_kg`.
    RoutePayload,
    /// The route's mean wind.
    Wind,
    /// Anything else (a waypoint's payload, a leg's speed, the air density).
    Route,
}

impl Extrapolation {
    /// The airframe `airframe_kg` carrying the route's payload `kg`, if its total lies in the
    /// band: named after the mass that took it there.
    fn of_load(envelope: &Envelope, airframe_kg: f64, kg: f64) -> Option<Self> {
        match envelope.load(airframe_kg, kg) {
            (Fit::Extrapolated(w), culprit) => Some(Self {
                of: Extrapolated::RoutePayload,
                warning: format!("{}: {w}", load_field(culprit)),
            }),
            _ => None,
        }
    }

    /// A mean wind of `mps`, given in `field`, if it lies in the band.
    fn of_wind(envelope: &Envelope, mps: f64, field: &str) -> Option<Self> {
        match envelope.wind(mps) {
            Fit::Extrapolated(w) => Some(Self::wind(field, &w)),
            _ => None,
        }
    }

    /// The wind's warning `w`, given in `field`.
    fn wind(field: &str, w: &str) -> Self {
        Self {
            of: Extrapolated::Wind,
            warning: format!("{field}: {w}"),
        }
    }
}

/// The route's field a [`Culprit`] names.
fn load_field(culprit: Culprit) -> &'static str {
    match culprit {
        Culprit::Payload => "payload_kg",
        Culprit::Airframe => "vehicle.mass_kg",
    }
}

/// A fleet query's candidate, validated: its risk profile (its battery) and payload.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub id: String,
    pub profile: RiskProfile,
    pub payload_kg: f64,
    /// Its payload's warning where it lies in the envelope's extrapolation band.
    pub extrapolation: Option<String>,
}

/// Most candidates of one fleet query.
pub const MAX_CANDIDATES: usize = 50;

/// The contingency figure dispatchers ask for: the flight from the route's point farthest from
/// home to the nearest rally point (at that point's height, then down), flown with the
/// route's settings.
#[derive(Debug, Clone)]
pub struct Contingency {
    pub route: Route,
    /// Where in the mission the farthest point comes from (`items[3]`).
    pub from: crate::mission::Source,
    /// Index of the rally point in the plan's `rallyPoints.points`, and the point.
    pub rally_index: usize,
    pub rally: crate::mission::geofence::RallyPoint,
    /// Horizontal distance flown, m.
    pub distance_m: f64,
}

impl ValidRoute {
    /// The route with another payload, for a what-if search (whose range validation kept within
    /// what the vehicle lifts): everything else as validated, nothing validated again.
    pub fn with_payload_kg(&self, kg: f64) -> Self {
        let mut v = self.clone();
        v.scenario.payload_kg = kg;
        v.what_if = None;
        v.extrapolations
            .retain(|e| e.of != Extrapolated::RoutePayload);
        v.extrapolations.extend(Extrapolation::of_load(
            &self.vehicle.envelope,
            v.scenario.vehicle.mass_kg,
            kg,
        ));
        v
    }

    /// The route with its single wind's mean inlet speed at `mps` (direction and spread kept),
    /// for a what-if search.
    pub fn with_mean_wind_speed_mps(&self, mps: f64) -> Result<Self, InletError> {
        let mut v = self.clone();
        v.scenario.wind.inlet = self.scenario.wind.inlet.with_speed_mean_mps(mps)?;
        v.what_if = None;
        v.extrapolations.retain(|e| e.of != Extrapolated::Wind);
        v.extrapolations.extend(Extrapolation::of_wind(
            &self.vehicle.envelope,
            mps,
            "wind.speed_mps.mean",
        ));
        Ok(v)
    }

    /// The candidates' payloads other than the route's, each once, in request order: the
    /// Monte Carlos a fleet query flies besides the route's.
    pub fn candidate_payloads(&self) -> Vec<f64> {
        let mut out: Vec<f64> = Vec::new();
        for c in &self.candidates {
            if c.payload_kg != self.scenario.payload_kg && !out.contains(&c.payload_kg) {
                out.push(c.payload_kg);
            }
        }
        out
    }

    /// The runs a what-if scout flies: the largest whole number of chunks within a quarter of
    /// the route's runs (a prefix of chunks is bit for bit the full evaluation's first runs),
    /// `None` when not even one chunk fits: a scout would then save too little to pay for
    /// itself.
    pub fn scout_runs(&self) -> Option<RunCount> {
        let chunk = chunk_runs(self.scenario.nominal_airborne_s());
        let runs = self.runs.get() / 4 / chunk * chunk;
        RunCount::new(runs as u64).ok()
    }

    /// The route flown with `runs` runs and no adaptive target (a what-if scout).
    pub fn with_runs(&self, runs: RunCount) -> Self {
        let mut v = self.clone();
        v.runs = runs;
        v.target = None;
        v.what_if = None;
        v
    }

    /// Most runs the route flies: its run budget times its Monte Carlos (its own and every
    /// what-if evaluation), and the scouts' runs. What budgets are checked against.
    pub fn budget_runs(&self) -> usize {
        self.runs_with(WhatIfPlan::max_evaluations)
    }

    /// The runs the route typically flies: [`Self::budget_runs`] with each what-if search at
    /// its [`Search::typical_evaluations`]. What a synchronous request's expected time is
    /// estimated from.
    pub fn typical_runs(&self) -> usize {
        let scouted = self.scout_runs().is_some();
        self.runs_with(|plan| plan.typical_evaluations(scouted))
    }

    /// The route's runs with `evaluations` full what-if Monte Carlos.
    fn runs_with(&self, evaluations: impl Fn(&WhatIfPlan) -> usize) -> usize {
        // A contingency flight is one more Monte Carlo of the route's runs, and so is each
        // candidate payload other than the route's.
        let contingency = (usize::from(self.contingency.is_some())
            + self.candidate_payloads().len())
            * self.runs.get();
        let Some(plan) = self.what_if else {
            return self.runs.get() + contingency;
        };
        let scouts = self.scout_runs().map_or(0, |n| n.get() * plan.max_scouts());
        self.runs
            .get()
            .saturating_mul(1 + evaluations(&plan))
            .saturating_add(scouts)
            .saturating_add(contingency)
    }
}

fn err(prefix: &str, field: &str, detail: impl ToString) -> FieldError {
    FieldError {
        field: if prefix.is_empty() {
            field.to_string()
        } else {
            format!("{prefix}.{field}")
        },
        detail: detail.to_string(),
    }
}

/// What a flight is flown with besides its route: the fields a route request and a sweep
/// request share, borrowed from either.
#[derive(Debug, Clone, Copy)]
pub struct FlightSettingsDto<'a> {
    pub profile: FlightProfileDto,
    pub vehicle: &'a VehicleDto,
    pub payload_kg: f64,
    pub air_density_kgpm3: f64,
    pub battery: &'a BatteryDto,
    pub wind: &'a WindDto,
    pub risk: &'a RiskDto,
    pub runs: RunsDto,
}

impl<'a> FlightSettingsDto<'a> {
    /// The settings of a route request.
    pub fn of_route(r: &'a RouteRequest) -> Self {
        Self {
            profile: r.profile,
            vehicle: &r.vehicle,
            payload_kg: r.payload_kg,
            air_density_kgpm3: r.air_density_kgpm3,
            battery: &r.battery,
            wind: &r.wind,
            risk: &r.risk,
            runs: r.runs,
        }
    }
}

/// Validated flight settings: a [`ValidRoute`] but for its route and seed. A sweep validates
/// them once and flies every goal's planned route with them.
#[derive(Debug, Clone)]
pub struct FlightSettings {
    vehicle: Arc<Vehicle>,
    airframe: crate::vehicle::VehicleParams,
    profile: crate::vehicle::FlightProfile,
    payload_kg: f64,
    density_kgpm3: f64,
    wind: WindSpec,
    prediction_error: PredictionError,
    sim: SimParams,
    runs: RunCount,
    target: Option<CvarTarget>,
    risk: RiskProfile,
    level: RiskLevel,
    extrapolations: Vec<Extrapolation>,
}

impl FlightSettings {
    /// The route to fly with these settings, seeded.
    pub fn with_route(&self, route: Route, seed: u64) -> ValidRoute {
        ValidRoute {
            scenario: Scenario {
                route,
                vehicle: self.airframe,
                controller: self
                    .profile
                    .controller_with(&self.vehicle.calibration.waypoint),
                anemometer: self
                    .profile
                    .anemometer_with(self.vehicle.calibration.anemometer),
                payload_kg: self.payload_kg,
                mass_scaling: self.vehicle.mass_scaling,
                density_kgpm3: self.density_kgpm3,
                wind: self.wind.clone(),
                prediction_error: self.prediction_error,
                sim: self.sim,
            },
            vehicle: self.vehicle.clone(),
            runs: self.runs,
            target: self.target,
            seed,
            profile: self.risk,
            level: self.level,
            what_if: None,
            warnings: Vec::new(),
            geofence_breach: None,
            contingency: None,
            candidates: Vec::new(),
            extrapolations: self.extrapolations.clone(),
        }
    }

    /// A cruise speed `mps` (every leg's, as a sweep flies) against the energy model's
    /// envelope: within its band a warning on these settings, beyond it why it is refused.
    pub fn cruise_speed_in_envelope(&mut self, mps: f64) -> Result<(), String> {
        match self.vehicle.envelope.speed(mps) {
            Fit::Inside => Ok(()),
            Fit::Extrapolated(w) => {
                self.extrapolations.push(Extrapolation {
                    of: Extrapolated::Route,
                    warning: format!("cruise_airspeed_mps: {w}"),
                });
                Ok(())
            }
            Fit::Beyond(why) => Err(why),
        }
    }

    /// The settings' warnings where they lie outside the energy model's envelope.
    pub fn extrapolation_warnings(&self) -> Vec<String> {
        self.extrapolations
            .iter()
            .map(|e| e.warning.clone())
            .collect()
    }

    /// The risk profile (for what an unassessed goal counts as).
    pub fn risk_profile(&self) -> &RiskProfile {
        &self.risk
    }
}

/// Validates flight settings, reporting every independent field error; `at` prefixes the
/// fields (`routes[0]`, or empty for a sweep), `site` is the wind's site. The vehicle is
/// looked up first: its envelope bounds the rest.
pub fn validate_settings(
    f: FlightSettingsDto<'_>,
    at: &str,
    site: Option<std::sync::Arc<crate::site::Site>>,
    ctx: &AssessContext,
) -> Result<FlightSettings, Vec<FieldError>> {
    let vehicle = named_vehicle(f.vehicle, at, ctx).map_err(|e| vec![e])?;
    let envelope = &vehicle.envelope;
    let model = vehicle.model.info();
    let limits = &ctx.limits;
    let airframe = vehicle_params(f.vehicle, f.payload_kg, at, &vehicle);
    let density = if f.air_density_kgpm3.is_finite() && (0.5..=1.5).contains(&f.air_density_kgpm3) {
        Ok(f.air_density_kgpm3)
    } else {
        Err(err(
            at,
            "air_density_kgpm3",
            format!("{} kg/m^3 must be in [0.5, 1.5]", f.air_density_kgpm3),
        ))
    };
    // The inlet, and its strongest mean wind against the envelope: refused beyond the band,
    // a warning within it.
    let inlet = inlet_distribution(f.wind)
        .and_then(|inlet| match strongest_wind(f.wind) {
            Some((field, mps)) => match envelope.wind(mps) {
                Fit::Beyond(why) => Err((field, why)),
                Fit::Extrapolated(w) => Ok((inlet, Some(Extrapolation::wind(&field, &w)))),
                Fit::Inside => Ok((inlet, None)),
            },
            None => Ok((inlet, None)),
        })
        .map_err(|(field, e)| err(at, &field, e));
    let turbulence = match (f.wind.turbulence.enabled, f.wind.turbulence.w20_mps) {
        (false, _) => Ok(TurbulenceSpec::Off),
        (true, Some(w)) if !(w.is_finite() && (0.0..=40.0).contains(&w)) => Err(err(
            at,
            "wind.turbulence.w20_mps",
            format!("{w} m/s must be in [0, 40]"),
        )),
        (true, w20_mps) => Ok(TurbulenceSpec::Dryden { w20_mps }),
    };
    let profile = f
        .battery
        .usable_kj()
        .map_err(|(field, detail)| err(at, field, detail))
        .and_then(|battery_kj| {
            f.risk.profile(battery_kj).map_err(|e| match e {
                crate::risk::RiskError::InvalidBattery { .. } => {
                    let field = if f.battery.usable_energy_kj.is_some() {
                        "battery.usable_energy_kj"
                    } else {
                        "battery.capacity_wh"
                    };
                    err(at, field, &e)
                }
                crate::risk::RiskError::InvalidReserve { .. } => err(at, "risk.lambda_kj", &e),
                _ => err(at, "risk.gamma_kj", &e),
            })
        });
    let level = RiskLevel::new(f.risk.nu.unwrap_or(0.95)).map_err(|e| err(at, "risk.nu", &e));
    let runs = run_plan(&f.runs, limits).map_err(|(field, detail)| err(at, &field, detail));
    let flight_profile = crate::vehicle::FlightProfile::from(f.profile);
    match (airframe, density, inlet, turbulence, profile, level, runs) {
        (
            Ok((airframe, mut extrapolations)),
            Ok(density_kgpm3),
            Ok((inlet, wind_extrapolation)),
            Ok(turbulence),
            Ok(risk),
            Ok(level),
            Ok((runs, target)),
        ) => Ok(FlightSettings {
            extrapolations: {
                extrapolations.extend(wind_extrapolation);
                if let Fit::Extrapolated(w) = envelope.density(density_kgpm3) {
                    extrapolations.push(Extrapolation {
                        of: Extrapolated::Route,
                        warning: format!("air_density_kgpm3: {w}"),
                    });
                }
                extrapolations
            },
            airframe,
            profile: flight_profile,
            payload_kg: f.payload_kg,
            density_kgpm3,
            wind: WindSpec {
                site,
                inlet,
                turbulence,
            },
            prediction_error: PredictionError::of_fit(&vehicle.spread, flight_profile, &model.name),
            sim: SimParams {
                sample_period_s: model.sample_period_s,
                ..SimParams::default()
            },
            runs,
            target,
            risk,
            level,
            vehicle: vehicle.clone(),
        }),
        (airframe, density, inlet, turbulence, profile, level, runs) => Err([
            airframe.err(),
            density.err(),
            inlet.err(),
            turbulence.err(),
            profile.err(),
            level.err(),
            runs.err(),
        ]
        .into_iter()
        .flatten()
        .collect()),
    }
}

/// The run budget and, for an adaptive count, its target; on error the field (relative to the
/// route) and why.
fn run_plan(
    runs: &RunsDto,
    limits: &Limits,
) -> Result<(RunCount, Option<CvarTarget>), (String, String)> {
    let count = |n: u64, field: &str| {
        RunCount::new(n)
            .ok()
            .filter(|c| c.get() <= limits.max_runs_per_route)
            .ok_or_else(|| {
                (
                    field.to_string(),
                    format!(
                        "{n} runs; between 1 and {} are accepted",
                        limits.max_runs_per_route
                    ),
                )
            })
    };
    match runs {
        RunsDto::Fixed(n) => Ok((count(*n, "runs")?, None)),
        RunsDto::Adaptive(a) => {
            let budget = count(a.max, "runs.max")?;
            let h = a.target_cvar_halfwidth;
            if !(h.is_finite() && h > 0.0) {
                return Err((
                    "runs.target_cvar_halfwidth".into(),
                    format!("{h} must be a positive number (risk units)"),
                ));
            }
            let first = a.min.unwrap_or(DEFAULT_FIRST_BATCH.min(a.max));
            let first_batch = RunCount::new(first)
                .ok()
                .filter(|c| c <= &budget)
                .ok_or_else(|| {
                    (
                        "runs.min".to_string(),
                        format!("{first} runs must be between 1 and max ({})", a.max),
                    )
                })?;
            Ok((
                budget,
                Some(CvarTarget {
                    halfwidth: h,
                    first_batch,
                }),
            ))
        }
    }
}

/// Validates route `index` of a request, reporting every independent field error (a route's
/// geometry is one check: later waypoint checks need the earlier ones).
pub fn validate_route(
    r: &RouteRequest,
    index: usize,
    ctx: &AssessContext,
) -> Result<ValidRoute, Vec<FieldError>> {
    let at = format!("routes[{index}]");
    let limits = &ctx.limits;
    let geometry = route_geometry(r, &at, &ctx.sites, limits);
    let site = geometry.as_ref().ok().and_then(|g| g.site.clone());
    let settings = validate_settings(FlightSettingsDto::of_route(r), &at, site, ctx);
    // The decision's ranges depend on the battery: checked once the settings are valid.
    let decision = match (&settings, &r.decision) {
        (Ok(s), Some(d)) => d
            .rule(s.risk.battery_kj(), s.risk.lambda_kj())
            .map(|_| ())
            .map_err(|(field, detail)| err(&at, field, detail)),
        _ => Ok(()),
    };
    let what_if = match &settings {
        Ok(s) => what_if_plan(r, s).map_err(|(field, detail)| err(&at, &field, detail)),
        Err(_) => Ok(None),
    };
    match (geometry, settings, decision, what_if) {
        (Ok(geometry), Ok(settings), Ok(()), Ok(what_if)) => {
            if let (Some(b), None) = (&geometry.breach, &r.decision) {
                // No verdict to give: the breach is the answer.
                return Err(vec![err(&at, &format!("mission.{}", b.zone), b)]);
            }
            let mut v = settings.with_route(geometry.route, r.seed);
            v.what_if = what_if;
            v.warnings = geometry.warnings;
            v.geofence_breach = geometry.breach.map(|b| b.to_string());
            v.contingency = geometry.contingency;
            v.candidates = candidates(r, &at, &v)?;
            waypoint_payloads_in_envelope(&mut v, &at)?;
            leg_speeds_in_envelope(&mut v, r, &at)?;
            liftable(&v, &at)?;
            within_duration(v, &at, limits)
        }
        (geometry, settings, decision, what_if) => {
            let mut errors: Vec<FieldError> = geometry.err().into_iter().collect();
            errors.extend(settings.err().into_iter().flatten());
            errors.extend(decision.err());
            errors.extend(what_if.err());
            Err(errors)
        }
    }
}

/// Finest bracket a margin's search may ask for (kg or m/s): far beyond what the Monte Carlo
/// resolves, and it keeps a search to a few dozen evaluations.
const MIN_TOLERANCE: f64 = 1e-3;

/// Top of a wind-speed search without a `max`, m/s.
const DEFAULT_WIND_SEARCH_MAX_MPS: f64 = 20.0;

/// The margins a route asks for, checked against its settings; on error the field (relative
/// to the route) and why.
fn what_if_plan(
    r: &RouteRequest,
    settings: &FlightSettings,
) -> Result<Option<WhatIfPlan>, (String, String)> {
    let Some(limits) = &r.limits else {
        return Ok(None);
    };
    if r.decision.is_none() {
        return Err((
            "limits".into(),
            "needs a decision block: its risk_limit says what go means".into(),
        ));
    }
    if limits.payload_kg.is_none() && limits.wind_speed_mps.is_none() {
        return Err((
            "limits".into(),
            "ask for payload_kg, wind_speed_mps or both".into(),
        ));
    }
    // Within what the energy model answers for, as well as what the airframe lifts.
    let envelope = &settings.vehicle.envelope;
    let heaviest = settings
        .airframe
        .max_payload_kg()
        .min(envelope.heaviest_answered_payload_kg(settings.airframe.mass_kg));
    let payload_kg = limits
        .payload_kg
        .map(|p| {
            search(
                "limits.payload_kg",
                r.payload_kg,
                p,
                heaviest,
                heaviest,
                0.05,
                "kg",
            )
        })
        .transpose()?;
    let wind_speed_mps = limits
        .wind_speed_mps
        .map(|w| {
            if r.wind.mixture.is_some() {
                return Err((
                    "limits.wind_speed_mps".to_string(),
                    "needs a single wind (direction_from_deg and speed_mps), not a mixture"
                        .to_string(),
                ));
            }
            let from = r.wind.speed_mps.map_or(0.0, |s| s.mean);
            // Within what the energy model answers for.
            let band_mps = envelope.wind_mps.1;
            search(
                "limits.wind_speed_mps",
                from,
                w,
                DEFAULT_WIND_SEARCH_MAX_MPS.min(band_mps),
                band_mps,
                0.25,
                "m/s",
            )
        })
        .transpose()?;
    Ok(Some(WhatIfPlan {
        payload_kg,
        wind_speed_mps,
    }))
}

/// One margin's search from `from` up to its `max` (default `default_max`, at most `ceiling`).
fn search(
    at: &str,
    from: f64,
    s: super::dto::LimitSearchDto,
    default_max: f64,
    ceiling: f64,
    default_tolerance: f64,
    unit: &str,
) -> Result<Search, (String, String)> {
    let to = s.max.unwrap_or(default_max);
    if !(to.is_finite() && to > from && to <= ceiling) {
        let why = if s.max.is_some() {
            format!("{to} {unit} must lie above the route's own {from} and at most {ceiling}")
        } else {
            format!("the route's own {from} {unit} is already at the default top {to}; give a max")
        };
        return Err((format!("{at}.max"), why));
    }
    let tolerance = s.tolerance.unwrap_or(default_tolerance);
    if !(tolerance.is_finite() && tolerance >= MIN_TOLERANCE) {
        return Err((
            format!("{at}.tolerance"),
            format!("{tolerance} {unit} must be at least {MIN_TOLERANCE}"),
        ));
    }
    Ok(Search {
        from,
        to,
        tolerance,
    })
}

/// A fleet query's candidates, each checked: its battery (with the route's risk settings), its
/// decision's reserve against it, its payload against the vehicle.
fn candidates(
    r: &RouteRequest,
    at: &str,
    v: &ValidRoute,
) -> Result<Vec<Candidate>, Vec<FieldError>> {
    if r.candidates.len() > MAX_CANDIDATES {
        return Err(vec![err(
            at,
            "candidates",
            format!(
                "{} candidates; at most {MAX_CANDIDATES} are accepted",
                r.candidates.len()
            ),
        )]);
    }
    let mut out = Vec::with_capacity(r.candidates.len());
    let mut errors = Vec::new();
    for (i, c) in r.candidates.iter().enumerate() {
        let here = format!("{at}.candidates[{i}]");
        let payload_kg = c.payload_kg.unwrap_or(v.scenario.payload_kg);
        let checked = c
            .battery
            .usable_kj()
            .map_err(|(field, detail)| err(&here, field, detail))
            .and_then(|kj| r.risk.profile(kj).map_err(|e| err(&here, "battery", e)))
            .and_then(|profile| match &r.decision {
                Some(d) => d
                    .rule(profile.battery_kj(), profile.lambda_kj())
                    .map(|_| profile)
                    .map_err(|(field, detail)| err(&here, field, detail)),
                None => Ok(profile),
            })
            .and_then(|profile| {
                if !(payload_kg.is_finite() && (0.0..=50.0).contains(&payload_kg)) {
                    return Err(err(
                        &here,
                        "payload_kg",
                        format!("{payload_kg} kg must be in [0, 50]"),
                    ));
                }
                let airframe_kg = v.scenario.vehicle.mass_kg;
                if let (Fit::Beyond(why), _) = v.vehicle.envelope.load(airframe_kg, payload_kg) {
                    return Err(err(&here, "payload_kg", why));
                }
                // Named as the route's own payload is: the vehicle's limit, saying who asks.
                v.scenario
                    .vehicle
                    .validate(payload_kg)
                    .map(|()| profile)
                    .map_err(|e| {
                        err(
                            at,
                            &format!("vehicle.{}", e.field),
                            format!("with the {payload_kg} kg payload of candidates[{i}]: {e}"),
                        )
                    })
            });
        match checked {
            Ok(profile) => out.push(Candidate {
                id: c.id.clone(),
                profile,
                payload_kg,
                extrapolation: Extrapolation::of_load(
                    &v.vehicle.envelope,
                    v.scenario.vehicle.mass_kg,
                    payload_kg,
                )
                .map(|e| e.warning),
            }),
            Err(e) => errors.push(e),
        }
    }
    if errors.is_empty() {
        Ok(out)
    } else {
        Err(errors)
    }
}

/// Refuses a route whose vehicle cannot lift a payload set at a waypoint (the route's own
/// `payload_kg` is checked with the vehicle, and named the same way: the vehicle's field).
fn liftable(v: &ValidRoute, at: &str) -> Result<(), Vec<FieldError>> {
    let s = &v.scenario;
    let Some(heaviest) = s
        .route
        .payload_changes()
        .iter()
        .filter(|c| c.payload_kg > s.payload_kg)
        .max_by(|a, b| a.payload_kg.total_cmp(&b.payload_kg))
    else {
        return Ok(());
    };
    // Named as the route's own payload is: the vehicle's limit, with the waypoint that asks.
    s.vehicle.validate(heaviest.payload_kg).map_err(|e| {
        vec![err(
            at,
            &format!("vehicle.{}", e.field),
            format!(
                "with the {} kg payload of waypoints[{}].payload_kg: {e}",
                heaviest.payload_kg, heaviest.waypoint
            ),
        )]
    })
}

/// Refuses a route whose one run would last longer than the limit (its samples are kept until
/// inference, so this bounds a run's memory).
pub fn within_duration(
    v: ValidRoute,
    at: &str,
    limits: &Limits,
) -> Result<ValidRoute, Vec<FieldError>> {
    let s = v.scenario.nominal_airborne_s();
    if s <= limits.max_run_duration_s {
        Ok(v)
    } else {
        Err(vec![err(
            at,
            "waypoints",
            format!(
                "one flight of this route is in the air for {:.1} h at its commanded speeds and hovers; at most {:.1} h are accepted",
                s / 3600.0,
                limits.max_run_duration_s / 3600.0
            ),
        )])
    }
}

/// A route's geometry, validated: the route, its site, and warnings for the answer.
struct RouteGeometry {
    route: Route,
    site: Option<std::sync::Arc<crate::site::Site>>,
    warnings: Vec<String>,
    breach: Option<crate::mission::geofence::Breach>,
    contingency: Option<Contingency>,
}

/// The route in the site's frame, checked against the site's bounds and buildings.
fn route_geometry(
    r: &RouteRequest,
    at: &str,
    sites: &crate::site::SiteCatalog,
    limits: &Limits,
) -> Result<RouteGeometry, FieldError> {
    let site = match &r.site {
        Some(name) => Some(sites.get(name).ok_or_else(|| {
            err(
                at,
                "site",
                format!("unknown site '{name}'; known: {:?}", sites.names()),
            )
        })?),
        None => None,
    };
    let (waypoints, sources, mut warnings, breach, rally) =
        match (&r.mission, r.waypoints.is_empty()) {
            (None, _) => (
                std::borrow::Cow::Borrowed(&r.waypoints[..]),
                None,
                Vec::new(),
                None,
                Vec::new(),
            ),
            (Some(m), true) => {
                let m = mission_waypoints(m, r.payload_kg, at)?;
                (
                    std::borrow::Cow::Owned(m.waypoints),
                    Some(m.sources),
                    m.notes,
                    m.breach,
                    m.rally_points,
                )
            }
            (Some(_), false) => {
                return Err(err(at, "mission", "give waypoints or a mission, not both"));
            }
        };
    // A mission's errors name the item a route point came from, not the point.
    let located = |e: FieldError| match &sources {
        Some(s) => in_mission(e, at, s),
        None => e,
    };
    if let Some(s) = &sources {
        // A mission counts its items, not the points its take-offs and landings add.
        let items = s
            .iter()
            .filter_map(|s| s.index())
            .max()
            .map_or(0, |i| i + 1);
        if items > limits.max_waypoints {
            return Err(err(
                at,
                "mission",
                format!(
                    "{items} items; at most {} are accepted",
                    limits.max_waypoints
                ),
            ));
        }
    } else if waypoints.len() > limits.max_waypoints {
        return Err(err(
            at,
            "waypoints",
            format!(
                "{} waypoints; at most {} are accepted",
                waypoints.len(),
                limits.max_waypoints
            ),
        ));
    }
    let origin = site.as_ref().and_then(|s| s.geo_origin);
    let points = waypoints_to_enu(&waypoints, origin, site.is_some(), at).map_err(located)?;
    if sources.is_some() {
        low_leg(&points, limits.min_leg_height_m, at).map_err(located)?;
    }
    let hover: Vec<f64> = waypoints.iter().map(|w| w.hover_s).collect();
    let route = if waypoints.iter().all(|w| w.speed_mps.is_none()) {
        Route::new(points, hover, r.cruise_airspeed_mps)
    } else {
        Route::with_leg_speeds(points, hover, leg_speeds(&waypoints, r.cruise_airspeed_mps))
    }
    .and_then(|route| route.with_stops(ground_stops(&waypoints), payload_changes(&waypoints)))
    .map_err(|e| located(route_error(at, e)))?;
    if let Some(s) = &site {
        route
            .check_site(s)
            .map_err(|e| located(route_error(at, e)))?;
    }
    let contingency = match (&sources, rally.is_empty()) {
        (Some(sources), false) => {
            let c = contingency(
                &waypoints,
                sources,
                &rally,
                &route,
                origin,
                site.as_deref(),
                r,
            );
            if c.is_none() {
                warnings.push(
                    "mission.rallyPoints: no contingency figure: the flight from the route's farthest point to its nearest rally point cannot be flown here (off the site, or through a building)".into(),
                );
            }
            c
        }
        _ => None,
    };
    Ok(RouteGeometry {
        route,
        site,
        warnings,
        breach,
        contingency,
    })
}

/// Refuses the first leg with a horizontal part (over 1 m) flown below `min_m` above home at
/// either end: a mission's legs along the ground (an altitude left at 0) are an error in the
/// file, not a flight. Take-offs and landings are vertical legs.
fn low_leg(points: &[Vec3], min_m: f64, at: &str) -> Result<(), FieldError> {
    for (i, w) in points.windows(2).enumerate() {
        let horizontal_m = crate::math::horizontal_norm(w[1].x - w[0].x, w[1].y - w[0].y);
        let low_m = w[0].z.min(w[1].z);
        if horizontal_m > 1.0 && low_m < min_m {
            return Err(err(
                at,
                &format!("waypoints[{}].alt_m", i + 1),
                format!(
                    "the leg to it flies {horizontal_m:.0} m across at {low_m:.1} m above home; a mission's legs fly at least {min_m} m high (the server's min_leg_height_m), except take-offs and landings, which are vertical"
                ),
            ));
        }
    }
    Ok(())
}

/// The flight from the route point farthest from home (horizontally) to the nearest rally
/// point, at that point's height and then down; `None` where it cannot be flown (off the
/// site, through a building).
fn contingency(
    waypoints: &[WaypointDto],
    sources: &[crate::mission::Source],
    rally: &[crate::mission::geofence::RallyPoint],
    route: &Route,
    origin: Option<GeoOrigin>,
    site: Option<&crate::site::Site>,
    r: &RouteRequest,
) -> Option<Contingency> {
    let points = route.points_m();
    let home = points[0];
    let flat = |a: &Vec3, b: &Vec3| crate::math::horizontal_norm(a.x - b.x, a.y - b.y);
    // The first of equally far points (a return's climb in place ties with where it began).
    let (far, from) = points
        .iter()
        .zip(sources)
        .rev()
        .max_by(|a, b| flat(a.0, &home).total_cmp(&flat(b.0, &home)))?;
    // The rally points in the route's frame: converted beside home, as the route was.
    let mut dtos = vec![waypoints[0].clone()];
    dtos.extend(rally.iter().map(|p| WaypointDto {
        lat_deg: Some(p.lat_deg),
        lon_deg: Some(p.lon_deg),
        alt_m: 0.0,
        ..waypoints[0].clone()
    }));
    let enu = waypoints_to_enu(&dtos, origin, site.is_some(), "").ok()?;
    let (rally_index, at) = enu[1..]
        .iter()
        .enumerate()
        .min_by(|a, b| flat(a.1, far).total_cmp(&flat(b.1, far)))?;
    let above = Vec3::new(at.x, at.y, far.z);
    let route = Route::new(
        vec![*far, above, Vec3::new(at.x, at.y, 0.0)],
        vec![0.0; 3],
        r.cruise_airspeed_mps,
    )
    .ok()?;
    if let Some(s) = site {
        route.check_site(s).ok()?;
    }
    Some(Contingency {
        route,
        from: *from,
        rally_index,
        rally: rally[rally_index],
        distance_m: flat(far, at),
    })
}

/// A mission as a route's waypoints.
struct MissionRoute {
    waypoints: Vec<WaypointDto>,
    /// Where in the file each waypoint came from.
    sources: Vec<crate::mission::Source>,
    /// Its items flown through, as warnings.
    notes: Vec<String>,
    /// Where its planned path first leaves its geofence.
    breach: Option<crate::mission::geofence::Breach>,
    rally_points: Vec<crate::mission::geofence::RallyPoint>,
}

/// A mission's route as waypoints, with where in the file each came from; `payload_kg` is
/// carried from the start, and each release drops the mission's `release_kg` of it, or all.
fn mission_waypoints(
    m: &super::dto::MissionDto,
    payload_kg: f64,
    at: &str,
) -> Result<MissionRoute, FieldError> {
    if let Some(kg) = m
        .release_kg
        .filter(|kg| !(kg.is_finite() && *kg > 0.0 && *kg <= 50.0))
    {
        return Err(err(
            at,
            "mission.release_kg",
            format!("{kg} kg must be in (0, 50]"),
        ));
    }
    let mut carried_kg = payload_kg;
    let mission = m.route().map_err(|e| {
        let field = if e.at.is_empty() {
            "mission".to_string()
        } else {
            format!("mission.{}", e.at)
        };
        err(at, &field, e.detail)
    })?;
    let points = &mission.waypoints;
    let waypoints = points
        .iter()
        .map(|p| WaypointDto {
            east_m: None,
            north_m: None,
            lat_deg: Some(p.lat_deg),
            lon_deg: Some(p.lon_deg),
            alt_m: p.alt_m,
            hover_s: p.hover_s,
            speed_mps: p.speed_mps,
            payload_kg: p.release.then(|| {
                carried_kg = m.release_kg.map_or(0.0, |kg| (carried_kg - kg).max(0.0));
                carried_kg
            }),
            ground_wait_s: p.ground_wait_s,
        })
        .collect();
    let notes = mission
        .notes
        .iter()
        .map(|n| format!("mission.{n}"))
        .collect();
    Ok(MissionRoute {
        waypoints,
        sources: points.iter().map(|p| p.from).collect(),
        notes,
        breach: mission.geofence.first_breach(points),
        rally_points: mission.rally_points.clone(),
    })
}

/// `e`, found at route point `i` of a mission (`{at}.waypoints[i]...`), moved to the item
/// the point came from (`{at}.mission.items[k]`); other errors say they concern the mission.
fn in_mission(e: FieldError, at: &str, sources: &[crate::mission::Source]) -> FieldError {
    let rest = e.field.strip_prefix(at).unwrap_or(&e.field);
    let point = rest
        .strip_prefix(".waypoints[")
        .and_then(|r| r.split_once(']'))
        .and_then(|(i, _)| i.parse::<usize>().ok());
    match point.and_then(|i| Some((i, sources.get(i)?))) {
        Some((i, source)) => FieldError {
            field: format!("{at}.mission.{source}"),
            detail: format!(
                "the mission's route point {i} (from {source}): {}",
                e.detail
            ),
        },
        None => FieldError {
            field: format!("{at}.mission"),
            detail: e.detail,
        },
    }
}

/// The landings on the way: waypoints with a `ground_wait_s`.
fn ground_stops(ws: &[WaypointDto]) -> Vec<GroundStop> {
    ws.iter()
        .enumerate()
        .filter_map(|(waypoint, w)| {
            Some(GroundStop {
                waypoint,
                wait_s: w.ground_wait_s?,
            })
        })
        .collect()
}

/// The payload changes: waypoints with a `payload_kg`.
fn payload_changes(ws: &[WaypointDto]) -> Vec<PayloadChange> {
    ws.iter()
        .enumerate()
        .filter_map(|(waypoint, w)| {
            Some(PayloadChange {
                waypoint,
                payload_kg: w.payload_kg?,
            })
        })
        .collect()
}

/// Cruise speed of each leg: a waypoint's `speed_mps` holds from it on, `cruise_mps` before
/// the first.
fn leg_speeds(ws: &[WaypointDto], cruise_mps: f64) -> Vec<f64> {
    let mut speed = cruise_mps;
    ws[..ws.len().saturating_sub(1)]
        .iter()
        .map(|w| {
            speed = w.speed_mps.unwrap_or(speed);
            speed
        })
        .collect()
}

/// The vehicle a route names, from the process's catalogue.
fn named_vehicle(
    v: &VehicleDto,
    at: &str,
    ctx: &AssessContext,
) -> Result<Arc<Vehicle>, FieldError> {
    ctx.vehicles.get(&v.name).ok_or_else(|| {
        err(
            at,
            "vehicle.name",
            format!(
                "no vehicle '{}': the service has figures for {} (GET /v1/vehicles)",
                v.name.chars().take(64).collect::<String>().escape_debug(),
                ctx.vehicles.names().join(", ")
            ),
        )
    })
}

/// The vehicle's airframe with the route's overrides and its payload, checked: their total
/// mass against the vehicle's envelope first (beyond its band refused naming the mass that
/// took it there; within it, the warning), then what the airframe can lift.
fn vehicle_params(
    v: &VehicleDto,
    payload_kg: f64,
    at: &str,
    named: &Vehicle,
) -> Result<(crate::vehicle::VehicleParams, Vec<Extrapolation>), FieldError> {
    if !(payload_kg.is_finite() && (0.0..=50.0).contains(&payload_kg)) {
        return Err(err(
            at,
            "payload_kg",
            format!("{payload_kg} kg must be in [0, 50]"),
        ));
    }
    let vehicle = v.over(named.manifest.airframe);
    let mut extrapolations = Vec::new();
    match named.envelope.load(vehicle.mass_kg, payload_kg) {
        (Fit::Inside, _) => {}
        (Fit::Extrapolated(w), culprit) => extrapolations.push(Extrapolation {
            of: Extrapolated::RoutePayload,
            warning: format!("{}: {w}", load_field(culprit)),
        }),
        (Fit::Beyond(why), culprit) => return Err(err(at, load_field(culprit), why)),
    }
    vehicle
        .validate(payload_kg)
        .map_err(|e| err(at, &format!("vehicle.{}", e.field), &e))?;
    Ok((vehicle, extrapolations))
}

/// The payloads set at waypoints against the energy model's envelope: beyond its band refused
/// naming the waypoint, within it a warning on the route.
fn waypoint_payloads_in_envelope(v: &mut ValidRoute, at: &str) -> Result<(), Vec<FieldError>> {
    let mut errors = Vec::new();
    for c in v.scenario.route.payload_changes() {
        let field = format!("waypoints[{}].payload_kg", c.waypoint);
        match v
            .vehicle
            .envelope
            .load(v.scenario.vehicle.mass_kg, c.payload_kg)
        {
            (Fit::Inside, _) => {}
            (Fit::Extrapolated(w), _) => v.extrapolations.push(Extrapolation {
                of: Extrapolated::Route,
                warning: format!("{field}: {w}"),
            }),
            (Fit::Beyond(why), _) => errors.push(err(at, &field, why)),
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors)
    }
}

/// The fastest commanded leg against the energy model's envelope: beyond its band refused,
/// within it a warning, each naming the field that set the speed (the waypoint's `speed_mps`
/// it holds from, the route's `cruise_airspeed_mps`, or the mission).
fn leg_speeds_in_envelope(
    v: &mut ValidRoute,
    r: &RouteRequest,
    at: &str,
) -> Result<(), Vec<FieldError>> {
    let speeds = v.scenario.route.leg_speeds_mps();
    let Some((leg, &fastest)) = speeds
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)))
    else {
        return Ok(());
    };
    let field = if r.mission.is_some() {
        "mission".to_string()
    } else {
        r.waypoints
            .iter()
            .take(leg + 1)
            .rposition(|w| w.speed_mps.is_some())
            .map_or("cruise_airspeed_mps".to_string(), |j| {
                format!("waypoints[{j}].speed_mps")
            })
    };
    match v.vehicle.envelope.speed(fastest) {
        Fit::Inside => Ok(()),
        Fit::Extrapolated(w) => {
            v.extrapolations.push(Extrapolation {
                of: Extrapolated::Route,
                warning: format!("{field}: {w}"),
            });
            Ok(())
        }
        Fit::Beyond(why) => Err(vec![err(at, &field, why)]),
    }
}

fn route_error(at: &str, e: RouteError) -> FieldError {
    let field = match &e {
        RouteError::TooFewWaypoints { .. } | RouteError::TooLong { .. } => "waypoints".to_string(),
        RouteError::NonFinite { index } | RouteError::OutsideSite { index, .. } => {
            format!("waypoints[{index}]")
        }
        RouteError::BelowGround { index, .. } => format!("waypoints[{index}].alt_m"),
        RouteError::BadHover { index, .. } => format!("waypoints[{index}].hover_s"),
        RouteError::BadLegSpeed { index, .. } => format!("waypoints[{index}].speed_mps"),
        RouteError::BadAirspeed { .. } => "cruise_airspeed_mps".to_string(),
        RouteError::ThroughBuilding { index, .. } => format!("waypoints[{}]", index + 1),
        RouteError::LandingInTheAir { index, .. } => format!("waypoints[{index}].alt_m"),
        RouteError::HoverOnTheGround { index, .. } => format!("waypoints[{index}].hover_s"),
        RouteError::LandingAtAnEnd { index } | RouteError::BadGroundWait { index, .. } => {
            format!("waypoints[{index}].ground_wait_s")
        }
        RouteError::BadPayload { index, .. } => format!("waypoints[{index}].payload_kg"),
    };
    err(at, &field, &e)
}

/// The strongest mean inlet speed of a wind (its own, or its mixture's strongest component's)
/// and the field giving it (relative to the route); `None` for a calm wind.
fn strongest_wind(w: &WindDto) -> Option<(String, f64)> {
    match &w.mixture {
        Some(parts) => parts
            .iter()
            .enumerate()
            .map(|(i, p)| {
                (
                    format!("wind.mixture[{i}].speed_mps.mean"),
                    p.speed_mps.mean,
                )
            })
            .reduce(|a, b| if b.1 > a.1 { b } else { a }),
        None => w
            .speed_mps
            .map(|s| ("wind.speed_mps.mean".to_string(), s.mean)),
    }
}

/// The inlet distribution of a wind DTO; on error the field (relative to the route) and why.
fn inlet_distribution(w: &WindDto) -> Result<InletDistribution, (String, String)> {
    let normal = |d: NormalDto, s: NormalDto, at: &str| {
        if s.mean > 40.0 {
            return Err((
                format!("{at}speed_mps.mean"),
                "above 40 m/s no multirotor flies; at most 40 is accepted".to_string(),
            ));
        }
        InletNormal::new(d.mean, d.std, s.mean, s.std).map_err(|e| match e {
            InletError::BadDirection { .. } => (format!("{at}direction_from_deg"), e.to_string()),
            _ => (format!("{at}speed_mps"), e.to_string()),
        })
    };
    let calm = NormalDto {
        mean: 0.0,
        std: 0.0,
    };
    match (&w.mixture, w.direction_from_deg, w.speed_mps) {
        (None, d, s) => {
            let c = normal(d.unwrap_or(calm), s.unwrap_or(calm), "wind.")?;
            InletDistribution::mixture(&[(1.0, c)]).map_err(|e| ("wind".into(), e.to_string()))
        }
        (Some(parts), None, None) => {
            if parts.is_empty() || parts.len() > MAX_MIXTURE_COMPONENTS {
                return Err((
                    "wind.mixture".into(),
                    format!("1 to {MAX_MIXTURE_COMPONENTS} components are needed"),
                ));
            }
            let comps = parts
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let at = format!("wind.mixture[{i}].");
                    if !(p.weight.is_finite() && p.weight > 0.0) {
                        return Err((format!("{at}weight"), "must be finite and > 0".into()));
                    }
                    Ok((p.weight, normal(p.direction_from_deg, p.speed_mps, &at)?))
                })
                .collect::<Result<Vec<_>, _>>()?;
            InletDistribution::mixture(&comps).map_err(|e| ("wind.mixture".into(), e.to_string()))
        }
        (Some(_), _, _) => Err((
            "wind.mixture".into(),
            "give either a mixture or direction_from_deg and speed_mps, not both".into(),
        )),
    }
}

/// Local ENU positions of the waypoints. WGS84 waypoints need the site's geo reference, or,
/// without a site, are placed relative to the first waypoint.
fn waypoints_to_enu(
    ws: &[WaypointDto],
    origin: Option<GeoOrigin>,
    has_site: bool,
    at: &str,
) -> Result<Vec<Vec3>, FieldError> {
    let first_geo = ws.first().and_then(|w| {
        Some(GeoOrigin {
            lat_deg: w.lat_deg?,
            lon_deg: w.lon_deg?,
            height_m: 0.0,
        })
    });
    ws.iter()
        .enumerate()
        .map(|(i, w)| {
            let here = |f: &str| format!("waypoints[{i}]{f}");
            match (w.east_m, w.north_m, w.lat_deg, w.lon_deg) {
                (Some(e), Some(n), None, None) => Ok(Vec3::new(e, n, w.alt_m)),
                (None, None, Some(lat), Some(lon)) => {
                    if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
                        return Err(err(
                            at,
                            &here(".lat_deg"),
                            format!("{lat} must be in [-90, 90]"),
                        ));
                    }
                    if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
                        return Err(err(
                            at,
                            &here(".lon_deg"),
                            format!("{lon} must be in [-180, 180]"),
                        ));
                    }
                    let o = match (origin, has_site) {
                        (Some(o), _) => o,
                        (None, true) => {
                            return Err(err(
                                at,
                                &here(""),
                                "this site has no geo reference; give east_m/north_m",
                            ));
                        }
                        (None, false) => first_geo.ok_or_else(|| {
                            err(at, "waypoints[0]", "mixes local and WGS84 coordinates")
                        })?,
                    };
                    let mut p = o.to_enu(lat, lon, o.height_m);
                    p.z = w.alt_m;
                    Ok(p)
                }
                _ => Err(err(
                    at,
                    &here(""),
                    "give either east_m and north_m, or lat_deg and lon_deg",
                )),
            }
        })
        .collect()
}
