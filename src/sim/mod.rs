//! Monte Carlo forward simulation: a validated scenario, one simulated flight per run, seeded
//! and parallel, then the energy model over every completed run.

mod flight;
mod monte_carlo;
mod prediction_error;
mod route;
mod run_energy;
mod scenario;

pub use flight::{
    FailureKind, FlightEnd, FlightOutcome, FlightRecorder, Segment, simulate_flight,
    simulate_flight_into,
};
pub use monte_carlo::{
    CHUNK_FLIGHT_S, CHUNK_RUNS, MOTORS_OFF_POWER_W, MonteCarloError, MonteCarloResult, RunCount,
    RunCountError, RunOutcome, chunk_runs, ground_wait_energy_kj, run_monte_carlo,
    run_monte_carlo_range, run_rng,
};
pub use prediction_error::{
    FACTOR_STRATA, FactorStrata, ModelSpread, PREDICTION_ERROR_FILE, PredictionError,
    PredictionErrorFit, committed as committed_prediction_error,
};
pub use route::{GroundStop, MAX_GROUND_WAIT_S, PayloadChange, PlannedSegment, Route, RouteError};
pub use run_energy::{RunEnergy, STREAM_ROWS};
pub use scenario::{Scenario, SimParams, TurbulenceSpec, WindSpec};
