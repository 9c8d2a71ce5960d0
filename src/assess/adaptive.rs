//! Adaptive run counts: batches of runs until the CVaR's 95 % interval is narrow enough.
//!
//! Batches follow run-index order and end at multiples of the Monte Carlo's chunk size (or at
//! the budget), so the runs flown are exactly those of a fixed count of the same number and
//! the stopping point depends only on them: the same seed gives the same answer, and the same
//! number of runs, on any thread count.

use crate::sim::RunCount;

/// Stop once the CVaR's 95 % half-width is at most `halfwidth`; look first after `first_batch`
/// runs. The budget is the route's run count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CvarTarget {
    /// Risk units.
    pub halfwidth: f64,
    pub first_batch: RunCount,
}

/// Most a batch may multiply the runs so far: the standard error of a small sample is itself
/// noisy, so a projection from it is not trusted further than this.
const MAX_GROWTH: f64 = 4.0;

/// Projected runs are padded by this factor so that the next look usually ends it.
const PROJECTION_MARGIN: f64 = 1.1;

/// End of the first batch: `first_batch` rounded up to whole chunks, within `budget`.
pub fn first_batch_end(target: &CvarTarget, budget: RunCount, chunk: usize) -> usize {
    round_up(target.first_batch.get(), chunk).min(budget.get())
}

/// End of the next batch after `done` runs whose CVaR half-width is `halfwidth`, or `None`
/// when the target is reached or the budget spent. The half-width falls as `1/sqrt(N)`, so the
/// projection is `N (halfwidth / target)^2`, padded, at least one more chunk, at most
/// four times `N` (`MAX_GROWTH`), rounded up to whole chunks.
pub fn next_batch_end(
    done: usize,
    halfwidth: f64,
    target: &CvarTarget,
    budget: RunCount,
    chunk: usize,
) -> Option<usize> {
    if reached(halfwidth, target) || done >= budget.get() {
        return None;
    }
    let n = done as f64;
    let projected = n * (halfwidth / target.halfwidth).powi(2) * PROJECTION_MARGIN;
    let wanted = projected.min(n * MAX_GROWTH).ceil() as usize;
    Some(round_up(wanted.max(done + 1), chunk).min(budget.get()))
}

/// Whether `halfwidth` meets the target (a NaN never does).
pub fn reached(halfwidth: f64, target: &CvarTarget) -> bool {
    halfwidth <= target.halfwidth
}

fn round_up(n: usize, chunk: usize) -> usize {
    n.div_ceil(chunk.max(1)) * chunk.max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(halfwidth: f64, first: usize) -> CvarTarget {
        CvarTarget {
            halfwidth,
            first_batch: RunCount::new(first as u64).unwrap(),
        }
    }

    fn budget(n: usize) -> RunCount {
        RunCount::new(n as u64).unwrap()
    }

    #[test]
    fn the_first_batch_is_whole_chunks_within_the_budget() {
        assert_eq!(
            first_batch_end(&target(0.01, 1000), budget(20_000), 32),
            1024
        );
        assert_eq!(first_batch_end(&target(0.01, 1000), budget(500), 32), 500);
        assert_eq!(first_batch_end(&target(0.01, 1), budget(500), 4), 4);
    }

    #[test]
    fn batches_grow_as_the_interval_asks_and_stop_at_target_or_budget() {
        let t = target(0.01, 1000);
        // Twice too wide: about four times the runs (padded), in whole chunks.
        assert_eq!(
            next_batch_end(1024, 0.02, &t, budget(100_000), 32),
            Some(4096)
        );
        // A little too wide: a tenth more (the padding), in whole chunks.
        assert_eq!(
            next_batch_end(1024, 0.0101, &t, budget(100_000), 32),
            Some(1152)
        );
        assert_eq!(
            next_batch_end(1024, 0.0100001, &t, budget(100_000), 32),
            Some(1152)
        );
        // A small sample still grows by at least one chunk.
        assert_eq!(
            next_batch_end(4, 0.0100001, &t, budget(100_000), 32),
            Some(32)
        );
        // Far too wide: at most four times.
        assert_eq!(
            next_batch_end(1024, 1.0, &t, budget(100_000), 32),
            Some(4096)
        );
        // Reached, or spent.
        assert_eq!(next_batch_end(1024, 0.01, &t, budget(100_000), 32), None);
        assert_eq!(next_batch_end(1024, 0.0, &t, budget(100_000), 32), None);
        assert_eq!(next_batch_end(3000, 0.5, &t, budget(3000), 32), None);
        // The budget caps a batch.
        assert_eq!(next_batch_end(1024, 0.02, &t, budget(2000), 32), Some(2000));
        // A NaN half-width is not reached: more runs, within the budget.
        assert!(!reached(f64::NAN, &t));
        assert_eq!(
            next_batch_end(1024, f64::NAN, &t, budget(2000), 32),
            Some(2000)
        );
    }
}
