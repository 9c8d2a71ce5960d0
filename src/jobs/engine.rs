//! The Monte Carlo engine seen from async code: work goes to a dedicated rayon pool and the
//! caller awaits a oneshot, so no tokio worker ever computes or blocks.

use crate::assess::dto::{AssessmentRequest, AssessmentResponse};
use crate::assess::{AssessContext, AssessError, assess_cancellable};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Progress callback: `(done_runs, total_runs)`, called from rayon threads.
pub type Progress = Arc<dyn Fn(usize, usize) + Send + Sync>;

/// Shared model, sites and the rayon pool.
#[derive(Clone)]
pub struct Engine {
    pub ctx: Arc<AssessContext>,
    pool: Arc<rayon::ThreadPool>,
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
    /// An engine on a pool of `threads` (all cores when `None`).
    pub fn new(
        ctx: AssessContext,
        threads: Option<usize>,
    ) -> Result<Self, rayon::ThreadPoolBuildError> {
        let mut builder = rayon::ThreadPoolBuilder::new().thread_name(|i| format!("mc-{i}"));
        if let Some(n) = threads {
            builder = builder.num_threads(n);
        }
        Ok(Self {
            ctx: Arc::new(ctx),
            pool: Arc::new(builder.build()?),
        })
    }

    /// Threads in the pool.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Runs `req` on the pool; a panic in the engine comes back as [`AssessError::Engine`].
    pub async fn assess(
        &self,
        req: Arc<AssessmentRequest>,
        progress: Progress,
        cancel: Arc<AtomicBool>,
    ) -> Result<AssessmentResponse, AssessError> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let ctx = self.ctx.clone();
        let span = tracing::Span::current();
        self.pool.spawn(move || {
            let _entered = span.enter();
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                assess_cancellable(&req, &ctx, &*progress, &cancel)
            }))
            .unwrap_or_else(|_| Err(AssessError::Engine("the engine panicked".into())));
            let _ = tx.send(out);
        });
        rx.await
            .unwrap_or_else(|_| Err(AssessError::Engine("engine task vanished".into())))
    }
}
