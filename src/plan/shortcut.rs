//! Greedy path shortcutting: sampling-based paths zig-zag between samples; straight segments
//! between far-apart waypoints remove most of that without another search.

use super::{PlannedPath, Validity};

/// From each kept waypoint, jumps to the farthest later waypoint reachable by a valid straight
/// segment. Deterministic, never longer than the input (triangle inequality), and keeps the
/// start and goal. A segment of the input that is itself invalid is kept as it is rather than
/// failing. Costs O(n^2) segment checks for n waypoints in the worst case.
pub fn shortcut<V: Validity + ?Sized>(path: &PlannedPath, validity: &V) -> PlannedPath {
    let w = &path.waypoints;
    if w.len() <= 2 {
        return path.clone();
    }
    let mut kept = vec![w[0]];
    let mut i = 0;
    while i + 1 < w.len() {
        let next = (i + 2..w.len())
            .rev()
            .find(|&j| validity.segment_valid(&w[i], &w[j]))
            .unwrap_or(i + 1);
        kept.push(w[next]);
        i = next;
    }
    PlannedPath::from_waypoints(kept, path.batches, path.samples)
}
