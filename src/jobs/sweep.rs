//! Sweep jobs, run chunk by chunk: the worker that claimed the job works through its chunks,
//! idle workers (of this or another replica) take chunks of running sweeps, and the job's
//! worker assembles the result once every chunk is done (if it vanished, whoever takes the job
//! over when its lease runs out). Finished chunks stay in the store, so a taken-over or
//! restarted sweep redoes only the goals that were not done.

use super::{JobRunner, Lane, Live, POLL_PERIOD, UseCaseError};
use crate::store::{ChunkClaim, JobRecord, JobStatus};
use crate::sweep::{GoalResult, SweepPlan, SweepRequest, assemble, run_goals};
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// Goals per chunk: a few seconds of work at 200 runs per goal on two cores, so a restart
/// loses little and progress moves often.
pub const GOALS_PER_CHUNK: usize = 16;

/// The chunks of a sweep with `goals` goals.
pub fn chunk_ranges(goals: usize) -> Vec<Range<usize>> {
    (0..goals)
        .step_by(GOALS_PER_CHUNK)
        .map(|s| s..(s + GOALS_PER_CHUNK).min(goals))
        .collect()
}

/// Sweeps whose plan this process keeps (the owner and helpers of a sweep load it once, not
/// once per chunk).
pub(super) const PLANS_KEPT: usize = 8;

/// A sweep request with its plan, read back from the store.
pub(super) struct LoadedSweep {
    req: Arc<SweepRequest>,
    plan: Arc<SweepPlan>,
}

impl JobRunner {
    /// The job's request and plan: kept from an earlier chunk, or parsed and planned again
    /// (limits or sites may have changed since the job was accepted) off the async runtime.
    async fn load_sweep(&self, job: &JobRecord) -> Result<Arc<LoadedSweep>, UseCaseError> {
        let kept = |plans: &Vec<(String, Arc<LoadedSweep>)>| {
            plans
                .iter()
                .find(|(id, _)| *id == job.id)
                .map(|(_, s)| s.clone())
        };
        if let Some(hit) = kept(&self.sweep_plans.lock().expect("sweep plans")) {
            return Ok(hit);
        }
        let (request, ctx) = (job.request.clone(), self.engine.ctx.clone());
        let loaded = tokio::task::spawn_blocking(move || {
            let req: SweepRequest =
                serde_json::from_str(&request).map_err(UseCaseError::stored("sweep request"))?;
            let plan = req.plan(&ctx)?;
            Ok::<_, UseCaseError>(Arc::new(LoadedSweep {
                req: Arc::new(req),
                plan: Arc::new(plan),
            }))
        })
        .await
        .map_err(|e| UseCaseError::Task(format!("sweep planning: {e}")))??;
        let mut plans = self.sweep_plans.lock().expect("sweep plans");
        if kept(&plans).is_none() {
            if plans.len() == PLANS_KEPT {
                plans.remove(0);
            }
            plans.push((job.id.clone(), loaded.clone()));
        }
        Ok(loaded)
    }

    /// Runs a sweep job this worker claimed; the result as JSON.
    pub(super) async fn execute_sweep(
        &self,
        job: &JobRecord,
        live: &Live,
    ) -> Result<String, UseCaseError> {
        let started = std::time::Instant::now();
        let sweep = self.load_sweep(job).await?;
        loop {
            if live.cancelled() {
                return Err(UseCaseError::Cancelled);
            }
            match self
                .store
                .claim_chunk(Some(&job.id), &self.owner, self.lease_ms)
                .await?
            {
                Some(claim) => self.run_chunk(&sweep, claim, live).await?,
                None => match self.try_assemble(job, &sweep, started).await? {
                    Assembly::Done(result) => return Ok(result),
                    Assembly::FinishedElsewhere => return Err(UseCaseError::FinishedElsewhere),
                    // Other workers hold the remaining chunks: wait for them, or for their
                    // leases to run out.
                    Assembly::Pending => tokio::time::sleep(POLL_PERIOD).await,
                },
            }
        }
    }

    /// Takes a chunk of any running sweep (an idle worker helping); true if it found one.
    pub(super) async fn help_with_a_chunk(&self) -> Result<bool, UseCaseError> {
        let Some(claim) = self
            .store
            .claim_chunk(None, &self.owner, self.lease_ms)
            .await?
        else {
            return Ok(false);
        };
        let Some(job) = self.store.get(&claim.job_id).await? else {
            return Ok(true);
        };
        let (job_id, chunk) = (claim.job_id.clone(), claim.chunk);
        // Tracked under its own key: shutdown interrupts it; a dismissal reaches it through
        // the lease renewal.
        let key = format!("{job_id}/chunk-{chunk}");
        let live = self.track(&key);
        let outcome = async {
            let sweep = self.load_sweep(&job).await?;
            self.run_chunk(&sweep, claim, &live).await
        }
        .await;
        self.untrack(&key);
        match outcome {
            Ok(()) | Err(UseCaseError::Cancelled | UseCaseError::FinishedElsewhere) => {}
            // The store was busy or unreachable, the sweep is fine: the chunk's lease runs out
            // and a worker takes it again once the store is back.
            Err(UseCaseError::Store(e @ crate::store::StoreError::Busy(_))) => {
                tracing::warn!(job_id = %job_id, chunk, error = %e, "the job store failed under a chunk; left to its lease");
            }
            Err(e) => {
                // Goals are seeded and the plan is the job's: what failed here fails for every
                // worker, so the job fails instead of its chunk going round again.
                tracing::warn!(job_id = %job_id, chunk, error = %e, "sweep chunk failed; failing the job");
                let error = super::stored_failure(&e);
                if let Err(e) = self.store.finish(&job_id, None, Err(error)).await {
                    tracing::error!(error = %e, "cannot record the job's failure");
                }
            }
        }
        Ok(true)
    }

    /// Runs one claimed chunk on the batch pool, renewing its lease, and stores its goals.
    /// Cancelled (dismissal, shutdown, lost lease): the chunk goes back to pending.
    async fn run_chunk(
        &self,
        sweep: &LoadedSweep,
        claim: ChunkClaim,
        live: &Live,
    ) -> Result<(), UseCaseError> {
        let before = self.store.chunk_progress(&claim.job_id).await?;
        let total = before.items.max(1) as f64;
        live.set_progress(before.done_items as f64 / total);
        let (req, plan, range) = (sweep.req.clone(), sweep.plan.clone(), claim.items.clone());
        let (cancel, progress) = (live.cancel.clone(), live.progress.clone());
        let done_before = before.done_items;
        let work = self.engine.run(Lane::Batch, move |ctx| {
            let report = |done: usize| {
                let value = (done_before + done) as f64 / total;
                progress.store(value.to_bits(), Ordering::Relaxed);
            };
            run_goals(&req, &plan, ctx, range, &report, &cancel)
        });
        let outcome = self
            .with_ticks(&claim.job_id, live, work, Some(claim.chunk))
            .await;
        let failure = match outcome {
            Ok(Ok(goals)) => return self.store_chunk(&claim, goals).await,
            Ok(Err(sweep_error)) => sweep_error,
            Err(panic) => UseCaseError::Task(panic),
        };
        self.store
            .release_chunk(&claim.job_id, claim.chunk, &self.owner)
            .await?;
        Err(failure)
    }

    /// Stores a finished chunk's goals. A write that waits out a store outage renews the
    /// chunk's lease before each retry, so nobody takes the chunk over and computes it again
    /// meanwhile. (Not through [`Self::with_ticks`]: a renewal that lands just after the write
    /// finds the chunk done, and would cancel the work, the sweep's owner's whole job.)
    async fn store_chunk(
        &self,
        claim: &ChunkClaim,
        goals: Vec<GoalResult>,
    ) -> Result<(), UseCaseError> {
        let runs: u64 = goals.iter().map(|g| g.runs).sum();
        let json = serde_json::to_string(&goals).map_err(UseCaseError::stored("chunk"))?;
        let retrying = std::sync::atomic::AtomicBool::new(false);
        let stored = self
            .until_stored("a sweep chunk", || {
                let retry = retrying.swap(true, Ordering::Relaxed);
                let json = json.clone();
                async move {
                    if retry {
                        // Its answer does not matter: a chunk taken over meanwhile is still
                        // stored by whoever finishes it first.
                        let _ = self
                            .store
                            .renew_chunk(&claim.job_id, claim.chunk, &self.owner, self.lease_ms)
                            .await;
                    }
                    self.store
                        .complete_chunk(&claim.job_id, claim.chunk, &self.owner, json)
                        .await
                }
            })
            .await?;
        if !stored {
            // Its lease ran out while it ran and another worker finished it first.
            tracing::warn!(job_id = %claim.job_id, chunk = claim.chunk, "chunk was done already; result dropped");
            return Ok(());
        }
        tracing::info!(job_id = %claim.job_id, chunk = claim.chunk, "chunk stored");
        metrics::counter!("flightrisk_mc_runs_total").increment(runs);
        metrics::counter!("flightrisk_sweep_goals_total").increment(claim.items.len() as u64);
        Ok(())
    }

    /// The result JSON once every chunk is done.
    async fn try_assemble(
        &self,
        job: &JobRecord,
        sweep: &LoadedSweep,
        started: std::time::Instant,
    ) -> Result<Assembly, UseCaseError> {
        // Dismissed, failed by a helper, or finished by a worker that took the job over:
        // nothing to wait for or assemble.
        let status = self.store.get(&job.id).await?.map(|j| j.status);
        if status != Some(JobStatus::Running) {
            return Ok(Assembly::FinishedElsewhere);
        }
        let progress = self.store.chunk_progress(&job.id).await?;
        if !progress.all_done() {
            return Ok(Assembly::Pending);
        }
        let chunks = self.store.chunk_results(&job.id).await?;
        let (req, plan) = (sweep.req.clone(), sweep.plan.clone());
        let wall_s = started.elapsed().as_secs_f64();
        // Parsing, the map (cells x goals) and serialising take a while for big sweeps: off the
        // async runtime.
        self.engine
            .run(Lane::Batch, move |_| {
                let mut goals: Vec<GoalResult> = Vec::with_capacity(progress.items);
                for c in chunks {
                    let part: Vec<GoalResult> =
                        serde_json::from_str(&c).map_err(UseCaseError::stored("chunk"))?;
                    goals.extend(part);
                }
                if goals.len() != plan.goals.len() {
                    return Err(UseCaseError::Inconsistent(format!(
                        "{} goal results for {} goals",
                        goals.len(),
                        plan.goals.len()
                    )));
                }
                let result = assemble(&req, &plan, goals, wall_s);
                serde_json::to_string(&result)
                    .map(Assembly::Done)
                    .map_err(UseCaseError::stored("sweep result"))
            })
            .await
            .map_err(UseCaseError::Task)?
    }
}

/// Where a sweep's chunks stand when nobody can claim one.
enum Assembly {
    /// Some chunks are still with other workers.
    Pending,
    /// All done: the result JSON.
    Done(String),
    /// The job is no longer running: another worker assembled and finished it, failed it, or
    /// it was dismissed.
    FinishedElsewhere,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_every_goal_once() {
        assert!(chunk_ranges(0).is_empty());
        let c = chunk_ranges(2 * GOALS_PER_CHUNK + 3);
        assert_eq!(c.len(), 3);
        assert_eq!(c[0], 0..GOALS_PER_CHUNK);
        assert_eq!(c[2], 2 * GOALS_PER_CHUNK..2 * GOALS_PER_CHUNK + 3);
    }
}
