//! One simulated flight: the vehicle flies the route in one realisation of the wind.

use super::Scenario;
use super::TurbulenceSpec;
use crate::energy::FlightSample;
use crate::math::Vec3;
use crate::vehicle::{AttitudeTrig, Dynamics, Guidance, GuidanceState, VehicleState};
use crate::wind::{DrydenTurbulence, InletCondition, SteadyWind, UniformWind, WindField};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Grids up to this many nodes are blended once per run: a run makes some 2000 to 5000 wind
/// lookups, each of which would otherwise sample two grids.
const PREMIX_MAX_NODES: usize = 4096;

/// Why a run could not follow its route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// The route was not finished in time (typically wind beyond the vehicle's limits).
    Timeout,
    /// The vehicle was blown farther from its leg than allowed.
    LostTrack,
    /// The state became non-finite.
    Diverged,
}

impl FailureKind {
    /// The snake_case name used in responses.
    pub fn as_str(self) -> &'static str {
        match self {
            FailureKind::Timeout => "timeout",
            FailureKind::LostTrack => "lost_track",
            FailureKind::Diverged => "diverged",
        }
    }
}

/// Result of one flight.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightOutcome {
    pub inlet: InletCondition,
    /// Samples at the scenario's sample period, every sortie's one after the other (kept for
    /// failed runs too, up to the failure).
    pub samples: Vec<FlightSample>,
    /// The stretches of `samples` flown with one payload within one sortie, in order: what
    /// the energy model sees and the per-segment energies report. A failed run's list ends
    /// with the segment it failed in.
    pub segments: Vec<Segment>,
    pub failure: Option<FailureKind>,
    /// Time from the first take-off until completion or failure, waits on the ground
    /// included, s.
    pub flight_time_s: f64,
}

/// Where a planned segment ([`crate::sim::PlannedSegment`], same index) lies in a flight's
/// samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Its samples; consecutive segments of one sortie share their boundary sample, so
    /// trapezoid energies over segments add up to the sortie's.
    pub samples: std::ops::Range<usize>,
    /// Where its sortie's samples start (the energy model reads a sortie from its start).
    pub sortie_start: usize,
    pub payload_kg: f64,
}

/// What a flight's samples go to as it is flown: [`FlightOutcome`] keeps them all; the Monte
/// Carlo takes each run's energy from them as they come ([`crate::sim::RunEnergy`]).
pub trait FlightRecorder {
    /// A sortie starts at rest; its first segment, at `payload_kg`, starts with the next sample.
    fn start_sortie(&mut self, payload_kg: f64);
    /// The next sample, with the sines and cosines of its attitude.
    fn sample(&mut self, s: &FlightSample, trig: &AttitudeTrig);
    /// A segment at `payload_kg` starts at the last sample, which the one before shares.
    fn change_payload(&mut self, payload_kg: f64);
}

/// How a flight ended, whatever recorded its samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightEnd {
    pub inlet: InletCondition,
    pub failure: Option<FailureKind>,
    /// Time from the first take-off until completion or failure, waits on the ground
    /// included, s.
    pub flight_time_s: f64,
}

impl FlightRecorder for FlightOutcome {
    fn start_sortie(&mut self, payload_kg: f64) {
        let at = self.samples.len();
        self.segments.push(Segment {
            samples: at..at,
            sortie_start: at,
            payload_kg,
        });
    }

    fn sample(&mut self, s: &FlightSample, _trig: &AttitudeTrig) {
        self.samples.push(*s);
        let at = self.samples.len();
        self.segments
            .last_mut()
            .expect("a sortie started")
            .samples
            .end = at;
    }

    fn change_payload(&mut self, payload_kg: f64) {
        let at = self.samples.len();
        let sortie_start = self.segments.last().expect("a sortie started").sortie_start;
        self.segments.push(Segment {
            samples: at - 1..at,
            sortie_start,
            payload_kg,
        });
    }
}

/// Flies the scenario once with randomness from `rng`: inlet, turbulence and dynamics noise.
pub fn simulate_flight<R: Rng + ?Sized>(scn: &Scenario, rng: &mut R) -> FlightOutcome {
    let mut out = FlightOutcome {
        inlet: InletCondition {
            direction_from_deg: 0.0,
            speed_mps: 0.0,
        },
        samples: Vec::with_capacity(
            (scn.nominal_airborne_s() / scn.sim.sample_period_s) as usize + 64,
        ),
        segments: Vec::new(),
        failure: None,
        flight_time_s: 0.0,
    };
    let end = simulate_flight_into(scn, rng, &mut out);
    out.inlet = end.inlet;
    out.failure = end.failure;
    out.flight_time_s = end.flight_time_s;
    out
}

/// [`simulate_flight`] with the samples given to `recorder` as they are taken.
pub fn simulate_flight_into<R: Rng + ?Sized>(
    scn: &Scenario,
    rng: &mut R,
    recorder: &mut impl FlightRecorder,
) -> FlightEnd {
    let inlet = scn.wind.inlet.sample(rng);
    let steady = match &scn.wind.site {
        Some(site) => {
            let blend = site.field.at_inlet(inlet);
            if blend.nodes() <= PREMIX_MAX_NODES {
                SteadyWind::Premixed(blend.premixed())
            } else {
                SteadyWind::Gridded(blend)
            }
        }
        None => SteadyWind::Uniform(UniformWind::from_bearing(
            inlet.direction_from_deg,
            inlet.speed_mps,
        )),
    };
    let w20 = match scn.wind.turbulence {
        TurbulenceSpec::Off => 0.0,
        TurbulenceSpec::Dryden { w20_mps } => w20_mps.unwrap_or(inlet.speed_mps),
    };
    let mut turbulence = DrydenTurbulence::new(w20, rng);
    let mut end = FlightEnd {
        inlet,
        failure: None,
        flight_time_s: 0.0,
    };
    let stops = scn.route.ground_stops();
    let plan = scn.route.segments(scn.payload_kg);
    for (k, waypoints) in scn.route.sorties().into_iter().enumerate() {
        let segments: Vec<_> = plan.iter().filter(|s| s.sortie == k).copied().collect();
        let mut sortie = Sortie {
            scn,
            steady: &steady,
            turbulence: &mut turbulence,
            t0_s: end.flight_time_s,
        };
        let (failure, airborne_s) = sortie.fly(waypoints, &segments, rng, recorder);
        end.flight_time_s += airborne_s;
        end.failure = failure;
        if failure.is_some() {
            break;
        }
        if let Some(stop) = stops.get(k) {
            end.flight_time_s += stop.wait_s;
        }
    }
    end
}

/// One sortie's flight in one realisation of the wind.
struct Sortie<'a, 'w> {
    scn: &'a Scenario,
    steady: &'a SteadyWind<'w>,
    turbulence: &'a mut DrydenTurbulence,
    /// Flight time before the sortie, s.
    t0_s: f64,
}

impl Sortie<'_, '_> {
    /// Flies the sortie (its `waypoints` of the route, its planned `segments`) from rest at its
    /// first point, giving its samples to `recorder`; its failure, if any, and its time, s.
    fn fly<R: Rng + ?Sized>(
        &mut self,
        waypoints: std::ops::RangeInclusive<usize>,
        segments: &[crate::sim::PlannedSegment],
        rng: &mut R,
        recorder: &mut impl FlightRecorder,
    ) -> (Option<FailureKind>, f64) {
        let scn = self.scn;
        let (steady, turbulence) = (self.steady, &mut *self.turbulence);
        let sim = &scn.sim;
        let substeps = ((sim.sample_period_s / sim.dt_s).round() as usize).max(1);
        let dt = sim.sample_period_s / substeps as f64;
        let rho = scn.density_kgpm3;
        let route = &scn.route;
        let first = *waypoints.start();
        let legs = first..*waypoints.end();
        let mut guidance = Guidance::new(
            &route.points_m()[waypoints.clone()],
            &route.hover_s()[waypoints.clone()],
            &route.leg_speeds_mps()[legs.clone()],
            scn.controller,
            &scn.vehicle,
        );
        let mut mass = scn.vehicle.mass_kg + segments[0].payload_kg;
        let mut state = VehicleState::at_rest(
            route.points_m()[first],
            guidance.initial_yaw_rad(),
            mass * crate::math::GRAVITY_MPS2,
        );
        let mut trig = state.attitude.trig();
        let mut dynamics = Dynamics::new(&scn.vehicle, mass, rho, dt);
        let nominal_s = scn.sortie_nominal_duration_s(waypoints.clone());
        let timeout_s = sim.timeout_factor * nominal_s + sim.timeout_margin_s;
        let noise_std = scn.vehicle.accel_noise_std_mps2;
        recorder.start_sortie(segments[0].payload_kg);
        let mut next = segments[1..].iter().peekable();
        let mut t = 0.0;
        let failure = loop {
            let w_steady = steady.velocity_at(&state.p_m);
            let airspeed = (state.v_mps - w_steady).norm();
            let gust = turbulence.step(sim.sample_period_s, state.p_m.z, airspeed, &w_steady, rng);
            let sample = FlightSample {
                t_s: self.t0_s + t,
                p_m: state.p_m,
                v_mps: state.v_mps,
                v_air_mps: state.v_mps - (w_steady + gust),
                attitude: state.attitude,
            };
            recorder.sample(&sample, &trig);
            let leg = match guidance.state() {
                GuidanceState::Done => break None,
                GuidanceState::Leg(i) => first + i,
                GuidanceState::Hover { waypoint, .. } => first + waypoint.saturating_sub(1),
            };
            // A payload set at a waypoint passed holds from here (one segment per change, even
            // where a step passed several).
            while let Some(s) = next.next_if(|s| s.from_waypoint <= leg) {
                mass = scn.vehicle.mass_kg + s.payload_kg;
                dynamics.set_total_mass_kg(mass);
                recorder.change_payload(s.payload_kg);
            }
            let noise =
                Vec3::from_fn(|_, _| noise_std * Distribution::<f64>::sample(&StandardNormal, rng));
            for k in 0..substeps {
                let w_est = if k == 0 {
                    w_steady
                } else {
                    steady.velocity_at(&state.p_m)
                };
                let cmd = guidance.command(t, &state, &w_est, &scn.vehicle, mass, rho);
                state = dynamics.step(&state, &cmd, &(w_est + gust), &noise);
                t += dt;
            }
            trig = dynamics.trig();
            if !(state
                .p_m
                .iter()
                .chain(state.v_mps.iter())
                .all(|c| c.is_finite()))
            {
                break Some(super::FailureKind::Diverged);
            }
            if guidance.track_error_m(&state.p_m) > sim.max_track_error_m {
                break Some(super::FailureKind::LostTrack);
            }
            if t > timeout_s {
                break Some(super::FailureKind::Timeout);
            }
        };
        (failure, t)
    }
}
