//! The seeded, parallel Monte Carlo over runs.
//!
//! Determinism: run `i` draws all its randomness from ChaCha8 stream `i` of the request's seed,
//! and its energy depends on its own flight only, so the result is bit-identical for any thread
//! count and any grouping of runs into chunks.
//!
//! Memory: each run's energy is taken as it flies ([`RunEnergy`]): it holds at most
//! [`super::STREAM_ROWS`] feature rows (an hour of flight, some 740 kB) and the model's
//! receptive field, whatever the flight's length, and the runs of a chunk fly one after
//! another. Chunks hold at most [`CHUNK_FLIGHT_S`] of nominal flight, so that tasks stay of
//! similar length and progress comes often on long routes.

use super::{FactorStrata, FailureKind, RunEnergy, Scenario, simulate_flight_into};
use crate::energy::{EnergyError, EnergyModel};
use crate::wind::InletCondition;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Most runs in one rayon task.
pub const CHUNK_RUNS: usize = 32;

/// Nominal flight time one chunk may hold, s (4 h, some 20 to 90 CPU-seconds; routes up to 7.5
/// minutes keep full chunks).
pub const CHUNK_FLIGHT_S: f64 = 14_400.0;

/// Runs per chunk of a route lasting `nominal_duration_s`: [`CHUNK_RUNS`], fewer for long
/// routes, at least one.
pub fn chunk_runs(nominal_duration_s: f64) -> usize {
    let per_run = nominal_duration_s.max(1.0);
    ((CHUNK_FLIGHT_S / per_run).floor() as usize).clamp(1, CHUNK_RUNS)
}

/// Number of Monte Carlo runs, 1 ..= [`RunCount::MAX`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct RunCount(usize);

/// An absurd run count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("run count {runs} must be between 1 and {max}", max = RunCount::MAX)]
pub struct RunCountError {
    pub runs: u64,
}

impl RunCount {
    /// Hard ceiling of the engine; services apply lower, configurable limits.
    pub const MAX: usize = 1_000_000;

    pub fn new(runs: u64) -> Result<Self, RunCountError> {
        if (1..=Self::MAX as u64).contains(&runs) {
            Ok(Self(runs as usize))
        } else {
            Err(RunCountError { runs })
        }
    }

    pub fn get(self) -> usize {
        self.0
    }
}

/// Per-run result.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    pub inlet: InletCondition,
    /// Flight time, s.
    pub flight_time_s: f64,
    /// Energy of a completed run, kJ; `None` for failed runs.
    pub energy_kj: Option<f64>,
    /// A completed run's energy by segment (the flight's [`super::Segment`]s, in order), kJ;
    /// empty for failed runs. With the waits on the ground ([`ground_wait_energy_kj`]) they add
    /// up to `energy_kj`.
    pub segment_energies_kj: Vec<f64>,
    /// A completed run's airborne energy as the energy model gives it, before the run's
    /// prediction-error factor, kJ: what its risk is integrated over that factor from
    /// ([`Self::energy_strata_kj`]). `None` for failed runs.
    pub model_airborne_kj: Option<f64>,
    pub failure: Option<FailureKind>,
}

impl RunOutcome {
    /// A completed run's energy at each stratum of its prediction-error factor, kJ: the
    /// airborne energy scaled by the stratum's factor, the waits on the ground
    /// (`ground_wait_kj`, [`Scenario::ground_wait_energy_kj`]) as they are. `None` for a failed
    /// run.
    pub fn energy_strata_kj<'a>(
        &self,
        strata: &'a FactorStrata,
        ground_wait_kj: f64,
    ) -> Option<impl Iterator<Item = f64> + 'a> {
        let airborne_kj = self.model_airborne_kj?;
        Some(
            strata
                .factors
                .iter()
                .map(move |k| k * airborne_kj + ground_wait_kj),
        )
    }
}

/// What the battery gives while the vehicle waits on the ground with its motors off (the
/// avionics and the radio link), W: the median of the 263 rows after the motors stopped on the
/// Matrice 100 flight `raw-sample/6.csv` (1.97 W; checked by a test on that file).
pub const MOTORS_OFF_POWER_W: f64 = 2.0;

/// Energy of a wait on the ground of `wait_s`, motors off, kJ.
pub fn ground_wait_energy_kj(wait_s: f64) -> f64 {
    wait_s * MOTORS_OFF_POWER_W / 1000.0
}

/// All runs plus where the time went.
#[derive(Debug, Clone, Default)]
pub struct MonteCarloResult {
    /// In run-index order.
    pub runs: Vec<RunOutcome>,
    /// CPU time in flight simulation, summed over threads.
    pub simulation_cpu: Duration,
    /// CPU time in the energy model, summed over threads.
    pub inference_cpu: Duration,
    /// Wall-clock time of the whole Monte Carlo.
    pub wall: Duration,
}

impl MonteCarloResult {
    /// Appends the runs that follow these (the next index range), adding up the times.
    pub fn append(&mut self, next: MonteCarloResult) {
        self.runs.extend(next.runs);
        self.simulation_cpu += next.simulation_cpu;
        self.inference_cpu += next.inference_cpu;
        self.wall += next.wall;
    }

    /// Energies of the completed runs in run order, kJ.
    pub fn completed_energies_kj(&self) -> Vec<f64> {
        self.runs.iter().filter_map(|r| r.energy_kj).collect()
    }

    /// Flight times of the completed runs in run order, s.
    pub fn completed_flight_times_s(&self) -> Vec<f64> {
        self.runs
            .iter()
            .filter(|r| r.failure.is_none())
            .map(|r| r.flight_time_s)
            .collect()
    }
}

/// The RNG of run `run` of a request seeded with `seed`.
pub fn run_rng(seed: u64, run: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(run);
    rng
}

/// Why a Monte Carlo stopped without a result.
#[derive(Debug, thiserror::Error)]
pub enum MonteCarloError {
    #[error(transparent)]
    Energy(#[from] EnergyError),
    /// The caller set the cancel flag; no chunk starts after that.
    #[error("cancelled")]
    Cancelled,
}

/// Runs the Monte Carlo on the current rayon pool. `progress` is called with the number of runs
/// finished so far (from worker threads); setting `cancel` stops it within one chunk per thread.
pub fn run_monte_carlo(
    scn: &Scenario,
    runs: RunCount,
    seed: u64,
    model: &dyn EnergyModel,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &AtomicBool,
) -> Result<MonteCarloResult, MonteCarloError> {
    run_monte_carlo_range(scn, 0..runs.get(), seed, model, progress, cancel)
}

/// Runs `range` of a Monte Carlo's run indices: what [`run_monte_carlo`] of `range.end` runs
/// gives for them, bit for bit (chunks are cut at multiples of [`chunk_runs`] from index 0).
/// `progress` counts the runs of this range.
pub fn run_monte_carlo_range(
    scn: &Scenario,
    range: std::ops::Range<usize>,
    seed: u64,
    model: &dyn EnergyModel,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &AtomicBool,
) -> Result<MonteCarloResult, MonteCarloError> {
    let start = Instant::now();
    let size = chunk_runs(scn.nominal_airborne_s());
    let done = std::sync::atomic::AtomicUsize::new(0);
    let (first, end) = (range.start, range.end.max(range.start));
    let chunks: Vec<ChunkResult> = (first / size..end.div_ceil(size))
        .into_par_iter()
        .map(|c| {
            if cancel.load(Ordering::Relaxed) {
                return Err(MonteCarloError::Cancelled);
            }
            let range = (c * size).max(first)..((c + 1) * size).min(end);
            let len = range.len();
            let r = run_chunk(scn, range, seed, model)?;
            progress(done.fetch_add(len, Ordering::Relaxed) + len);
            Ok(r)
        })
        .collect::<Result<_, _>>()?;
    let mut result = MonteCarloResult::default();
    result.runs.reserve(end - first);
    for c in chunks {
        result.runs.extend(c.runs);
        result.simulation_cpu += c.simulation;
        result.inference_cpu += c.inference;
    }
    result.wall = start.elapsed();
    Ok(result)
}

struct ChunkResult {
    runs: Vec<RunOutcome>,
    simulation: Duration,
    inference: Duration,
}

fn run_chunk(
    scn: &Scenario,
    range: std::ops::Range<usize>,
    seed: u64,
    model: &dyn EnergyModel,
) -> Result<ChunkResult, EnergyError> {
    let t0 = Instant::now();
    let mut stream = model.stream();
    let mut inference = Duration::ZERO;
    let ground_kj = scn.ground_wait_energy_kj();
    let runs = range
        .map(|i| {
            let mut rng = run_rng(seed, i as u64);
            let mut energy = RunEnergy::new(scn, &model.info().name, stream.as_mut());
            let end = simulate_flight_into(scn, &mut rng, &mut energy);
            // The prediction error is drawn after the flight, from the run's own stream.
            let k = scn.prediction_error.factor(&mut rng);
            let model_kj = match end.failure {
                None => energy.finish()?,
                Some(_) if energy.failed() => return Err(energy.finish().unwrap_err()),
                Some(_) => Vec::new(),
            };
            inference += energy.inference();
            let completed = end.failure.is_none();
            let segment_energies_kj: Vec<f64> = model_kj.iter().map(|e| e * k).collect();
            Ok(RunOutcome {
                inlet: end.inlet,
                flight_time_s: end.flight_time_s,
                energy_kj: completed.then(|| segment_energies_kj.iter().sum::<f64>() + ground_kj),
                segment_energies_kj,
                model_airborne_kj: completed.then(|| model_kj.iter().sum()),
                failure: end.failure,
            })
        })
        .collect::<Result<Vec<_>, EnergyError>>()?;
    Ok(ChunkResult {
        runs,
        simulation: t0.elapsed().saturating_sub(inference),
        inference,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chunk holds at most 4 h of nominal flight: Case 1 (95 s) keeps 32 runs, a 1 h route
    /// gets 4, a 4 h route 1, and nothing gets 0.
    #[test]
    fn chunks_hold_a_bounded_flight_time() {
        assert_eq!(chunk_runs(95.0), CHUNK_RUNS);
        assert_eq!(chunk_runs(3600.0), 4);
        assert_eq!(chunk_runs(4.0 * 3600.0), 1);
        assert_eq!(chunk_runs(100.0 * 3600.0), 1);
        assert_eq!(chunk_runs(0.0), CHUNK_RUNS);
    }
}
