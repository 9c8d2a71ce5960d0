//! The Monte Carlo engine seen from async code: work goes to a rayon pool and the caller awaits
//! a oneshot, so no tokio worker ever computes or blocks.
//!
//! Two pools of the same size: one for synchronous requests, one for jobs. In one shared pool a
//! long job's queued chunks would sit ahead of a dispatcher's one-second request for the job's
//! whole duration; with two, the OS shares the cores between them and requests keep their
//! latency while a job runs.

use crate::assess::dto::{AssessmentRequest, AssessmentResponse};
use crate::assess::{AssessContext, UseCaseError, ValidRoute, assess_validated};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Progress callback: `(done_runs, total_runs)`, called from rayon threads.
pub type Progress = Arc<dyn Fn(usize, usize) + Send + Sync>;

/// Shared model, sites and the rayon pools.
#[derive(Clone)]
pub struct Engine {
    pub ctx: Arc<AssessContext>,
    interactive: Arc<rayon::ThreadPool>,
    batch: Arc<rayon::ThreadPool>,
    /// What a simulated flight-second costs the synchronous lane here.
    pub flight_cost: Arc<FlightCost>,
}

/// What a simulated flight-second costs this server's synchronous lane, in wall seconds: a
/// moving average over the recent synchronous assessments (so it follows the machine and its
/// load), seeded by [`Engine::calibrate`]. What a synchronous request is estimated by before it
/// is admitted.
#[derive(Debug, Default)]
pub struct FlightCost {
    /// f64 bits; 0 until measured.
    wall_s_per_flight_s: AtomicU64,
}

impl FlightCost {
    /// Weight of the newest measurement in the moving average.
    const WEIGHT: f64 = 0.25;

    /// Wall seconds per simulated flight-second; 0 before the first measurement.
    pub fn get(&self) -> f64 {
        f64::from_bits(self.wall_s_per_flight_s.load(Ordering::Relaxed))
    }

    /// Least simulated flight an assessment must have flown to be taken in, s: below it the
    /// request's fixed cost (parsing, validation, set-up; about 10 ms) swamps the flying, and a
    /// burst of tiny requests (a fuzzer's, a dashboard's) would make every flight-second look
    /// thousands of times dearer than it is. The start-up calibration flies about 3800 s.
    const MIN_FLIGHT_S: f64 = 600.0;

    /// Takes in one assessment that flew `flight_s` simulated seconds in `wall_s`.
    pub fn observe(&self, wall_s: f64, flight_s: f64) {
        if !(flight_s >= Self::MIN_FLIGHT_S && wall_s.is_finite() && wall_s >= 0.0) {
            return;
        }
        let seen = wall_s / flight_s;
        let _ =
            self.wall_s_per_flight_s
                .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |bits| {
                    let old = f64::from_bits(bits);
                    let new = if old > 0.0 {
                        old + Self::WEIGHT * (seen - old)
                    } else {
                        seen
                    };
                    Some(new.to_bits())
                });
    }
}

/// Which pool a computation runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lane {
    /// Synchronous requests.
    Interactive,
    /// Background jobs.
    Batch,
}

/// Sets the flag when dropped: a request future dropped on timeout or disconnect stops its
/// Monte Carlo instead of leaving it to run for nobody.
pub struct CancelOnDrop(pub Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl Engine {
    /// An engine with pools of `threads` each (all cores when `None`).
    pub fn new(
        ctx: AssessContext,
        threads: Option<usize>,
    ) -> Result<Self, rayon::ThreadPoolBuildError> {
        let pool = |name: &'static str| {
            let mut builder =
                rayon::ThreadPoolBuilder::new().thread_name(move |i| format!("{name}-{i}"));
            if let Some(n) = threads {
                builder = builder.num_threads(n);
            }
            builder.build().map(Arc::new)
        };
        Ok(Self {
            ctx: Arc::new(ctx),
            interactive: pool("mc")?,
            batch: pool("job")?,
            flight_cost: Arc::default(),
        })
    }

    /// Seeds [`Self::flight_cost`] with one small assessment on the synchronous lane (64 runs of
    /// a 200 m out-and-back in a uniform wind, enough to fill the pool: 16 measured 35 % dearer
    /// per flight-second here): what the first request is estimated by.
    pub async fn calibrate(&self) -> Result<(), UseCaseError> {
        let req: AssessmentRequest = serde_json::from_value(serde_json::json!({"routes": [{
            "waypoints": [
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 20.0},
                {"east_m": 200.0, "north_m": 0.0, "alt_m": 20.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 20.0},
                {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0}
            ],
            "wind": {"direction_from_deg": {"mean": 270.0, "std": 20.0},
                     "speed_mps": {"mean": 4.0, "std": 1.0}},
            "runs": 64, "seed": 1
        }]}))
        .map_err(UseCaseError::stored("calibration request"))?;
        let routes = crate::assess::validate_request(&req, &self.ctx)?;
        let started = std::time::Instant::now();
        let out = self
            .assess(
                Lane::Interactive,
                Arc::new(req),
                routes,
                Arc::new(|_, _| {}),
                Arc::new(AtomicBool::new(false)),
            )
            .await?;
        let wall_s = started.elapsed().as_secs_f64();
        self.flight_cost
            .observe(wall_s, crate::assess::flight_seconds_flown(&out));
        tracing::info!(
            us_per_flight_s = self.flight_cost.get() * 1e6,
            "synchronous lane calibrated"
        );
        Ok(())
    }

    /// Threads per pool.
    pub fn threads(&self) -> usize {
        self.interactive.current_num_threads()
    }

    /// Runs `work` on the lane's pool and awaits it; a panic comes back as an error message
    /// instead of unwinding into the caller.
    pub async fn run<T, F>(&self, lane: Lane, work: F) -> Result<T, String>
    where
        T: Send + 'static,
        F: FnOnce(&AssessContext) -> T + Send + 'static,
    {
        let pool = match lane {
            Lane::Interactive => &self.interactive,
            Lane::Batch => &self.batch,
        };
        let (tx, rx) = tokio::sync::oneshot::channel();
        let ctx = self.ctx.clone();
        let span = tracing::Span::current();
        pool.spawn(move || {
            let _entered = span.enter();
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&ctx)))
                .map_err(|_| "the engine panicked".to_string());
            let _ = tx.send(out);
        });
        rx.await
            .unwrap_or_else(|_| Err("engine task vanished".to_string()))
    }

    /// Runs `req`, validated by the caller into `routes`, on the lane's pool.
    pub async fn assess(
        &self,
        lane: Lane,
        req: Arc<AssessmentRequest>,
        routes: Vec<ValidRoute>,
        progress: Progress,
        cancel: Arc<AtomicBool>,
    ) -> Result<AssessmentResponse, UseCaseError> {
        self.run(lane, move |_| {
            assess_validated(&req, &routes, &*progress, &cancel)
        })
        .await
        .unwrap_or_else(|e| Err(UseCaseError::Task(e)))
    }
}

#[cfg(test)]
mod tests {
    use super::FlightCost;

    /// A moving average over assessments big enough to measure flying: tiny ones, all fixed
    /// cost, leave it as it is.
    #[test]
    fn the_flight_cost_follows_real_assessments_and_ignores_tiny_ones() {
        let cost = FlightCost::default();
        cost.observe(1.0, 10_000.0);
        assert_eq!(cost.get(), 1e-4);
        // 10 ms for half a simulated second: 20 ms per flight-second, were it taken in.
        for _ in 0..100 {
            cost.observe(0.01, 0.5);
        }
        assert_eq!(cost.get(), 1e-4);
        cost.observe(3.0, 10_000.0);
        assert!((cost.get() - (1e-4 + 0.25 * (3e-4 - 1e-4))).abs() < 1e-15);
    }
}
