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
use std::sync::atomic::{AtomicBool, Ordering};

/// Progress callback: `(done_runs, total_runs)`, called from rayon threads.
pub type Progress = Arc<dyn Fn(usize, usize) + Send + Sync>;

/// Shared model, sites and the rayon pools.
#[derive(Clone)]
pub struct Engine {
    pub ctx: Arc<AssessContext>,
    interactive: Arc<rayon::ThreadPool>,
    batch: Arc<rayon::ThreadPool>,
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
        })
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
        self.run(lane, move |ctx| {
            assess_validated(&req, &routes, ctx, &*progress, &cancel)
        })
        .await
        .unwrap_or_else(|e| Err(UseCaseError::Task(e)))
    }
}
