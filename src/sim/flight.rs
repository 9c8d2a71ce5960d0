//! One simulated flight: the vehicle flies the route in one realisation of the wind.

use super::Scenario;
use super::TurbulenceSpec;
use crate::energy::FlightSample;
use crate::math::Vec3;
use crate::vehicle::{Dynamics, Guidance, GuidanceState, VehicleState};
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
    /// Samples at the scenario's sample period (kept for failed runs too, up to the failure).
    pub samples: Vec<FlightSample>,
    pub failure: Option<FailureKind>,
    /// Flight time until completion or failure, s.
    pub flight_time_s: f64,
}

/// Flies the scenario once with randomness from `rng`: inlet, turbulence and dynamics noise.
pub fn simulate_flight<R: Rng + ?Sized>(scn: &Scenario, rng: &mut R) -> FlightOutcome {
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
    fly(scn, &steady, &mut turbulence, inlet, rng)
}

fn fly<R: Rng + ?Sized>(
    scn: &Scenario,
    steady: &SteadyWind<'_>,
    turbulence: &mut DrydenTurbulence,
    inlet: InletCondition,
    rng: &mut R,
) -> FlightOutcome {
    let sim = &scn.sim;
    let substeps = ((sim.sample_period_s / sim.dt_s).round() as usize).max(1);
    let dt = sim.sample_period_s / substeps as f64;
    let mass = scn.total_mass_kg();
    let rho = scn.density_kgpm3;
    let route = &scn.route;
    let mut guidance = Guidance::new(
        route.points_m(),
        route.hover_s(),
        route.leg_speeds_mps(),
        scn.controller,
        &scn.vehicle,
    );
    let mut state = VehicleState::at_rest(
        route.points_m()[0],
        guidance.initial_yaw_rad(),
        mass * crate::math::GRAVITY_MPS2,
    );
    let mut dynamics = Dynamics::new(&scn.vehicle, mass, rho, dt);
    let nominal_s = scn.nominal_duration_s();
    let timeout_s = sim.timeout_factor * nominal_s + sim.timeout_margin_s;
    let mut samples = Vec::with_capacity((nominal_s / sim.sample_period_s) as usize + 64);
    let noise_std = scn.vehicle.accel_noise_std_mps2;
    let mut t = 0.0;
    let failure = loop {
        let w_steady = steady.velocity_at(&state.p_m);
        let airspeed = (state.v_mps - w_steady).norm();
        let gust = turbulence.step(sim.sample_period_s, state.p_m.z, airspeed, &w_steady, rng);
        samples.push(FlightSample {
            t_s: t,
            p_m: state.p_m,
            v_mps: state.v_mps,
            v_air_mps: state.v_mps - (w_steady + gust),
            attitude: state.attitude,
        });
        if guidance.state() == GuidanceState::Done {
            break None;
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
    FlightOutcome {
        inlet,
        samples,
        failure,
        flight_time_s: t,
    }
}
