//! BIT*: Batch Informed Trees (Gammell, Srinivasa, Barfoot, ICRA 2015).
//!
//! BIT* grows a tree from the start through batches of samples, processing candidate edges
//! best-first by the admissible estimate `g_T(v) + c_hat(v, x) + h_hat(x)`, so the first solution
//! of a batch is found like A* on the implicit random geometric graph and later batches refine it.
//! Once a solution of cost `c_best` exists, new samples come only from the informed ellipsoid
//! and states that cannot improve it are pruned. Collision checks (the expensive part) run only
//! for edges that could still improve the tree, in queue order.
//!
//! Heuristics are Euclidean (`g_hat`, `c_hat`, `h_hat`), admissible for any [`Cost`] of at least
//! the edge length. All randomness comes from one seeded ChaCha8 stream and all ties break on
//! state indices, so the same inputs and seed give the same path (unless the optional wall-clock
//! budget stops the run at a different point).

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::near::NearIndex;
use super::sampling::{InformedSampler, effective_dim, unit_ball_measure};
use super::{Cost, EuclideanCost, PlanError, PlannedPath, Validity};
use crate::math::Vec3;
use std::sync::atomic::{self, AtomicBool};

/// Tuning of [`plan`] / [`plan_with_cost`].
#[derive(Debug, Clone, PartialEq)]
pub struct BitStarParams {
    /// Samples per batch (count, >= 1). Larger batches find a first solution in fewer batches;
    /// smaller ones refine (shrink the informed set) more often.
    pub batch_size: usize,
    /// Maximum number of batches (count). The planner stops after this many and reports the
    /// best path, or [`PlanError::Unreachable`] when none was found.
    pub max_batches: usize,
    /// Optional wall-clock budget, seconds (>= 0). Results are deterministic only when the
    /// budget does not cut the run short.
    pub time_budget_s: Option<f64>,
    /// Seed of the ChaCha8 sample stream.
    pub seed: u64,
    /// Rewire factor (dimensionless, > 0) scaling the connection radius of the random
    /// geometric graph; values > 1 keep BIT* asymptotically optimal.
    pub rewire_factor: f64,
    /// Stop once this many batches in a row shortened the best path by less than 0.1 % in
    /// total (count, >= 1); `None` runs all `max_batches`. Default 10. Late batches of BIT*
    /// refine a path already near its optimum: on the city sweep this cuts planning 6.5-fold
    /// for paths 0.02 % longer on average.
    pub stall_batches: Option<usize>,
}

impl Default for BitStarParams {
    fn default() -> Self {
        Self {
            batch_size: 100,
            max_batches: 50,
            time_budget_s: None,
            seed: 0,
            rewire_factor: 1.1,
            stall_batches: Some(10),
        }
    }
}

impl BitStarParams {
    fn validate(&self) -> Result<(), PlanError> {
        if self.batch_size == 0 {
            return Err(PlanError::InvalidParams("batch_size must be >= 1"));
        }
        if !(self.rewire_factor.is_finite() && self.rewire_factor > 0.0) {
            return Err(PlanError::InvalidParams(
                "rewire_factor must be finite and > 0",
            ));
        }
        if self.stall_batches == Some(0) {
            return Err(PlanError::InvalidParams("stall_batches must be >= 1"));
        }
        if self.time_budget_s.is_some_and(|t| t.is_nan() || t < 0.0) {
            return Err(PlanError::InvalidParams("time_budget_s must be >= 0"));
        }
        Ok(())
    }

    /// The instant the budget runs out; `None` without a budget or when it overflows.
    fn deadline(&self, now: Instant) -> Option<Instant> {
        let budget = Duration::try_from_secs_f64(self.time_budget_s?).ok()?;
        now.checked_add(budget)
    }
}

/// Shortest (Euclidean length) path from `start` to `goal` with BIT*.
pub fn plan<V: Validity + ?Sized>(
    start: &Vec3,
    goal: &Vec3,
    validity: &V,
    params: &BitStarParams,
) -> Result<PlannedPath, PlanError> {
    plan_with_cost(start, goal, validity, &EuclideanCost, params)
}

/// Cheapest path from `start` to `goal` under `cost` with BIT*. The returned
/// [`PlannedPath::length_m`] is the geometric length of that path.
pub fn plan_with_cost<V: Validity + ?Sized, C: Cost + ?Sized>(
    start: &Vec3,
    goal: &Vec3,
    validity: &V,
    cost: &C,
    params: &BitStarParams,
) -> Result<PlannedPath, PlanError> {
    plan_cancellable(start, goal, validity, cost, params, &AtomicBool::new(false))
}

/// [`plan_with_cost`] that gives up with [`PlanError::Cancelled`] soon after `cancel` turns
/// true (it is read once per search step), so a cancelled sweep does not finish a goal's plan.
pub fn plan_cancellable<V: Validity + ?Sized, C: Cost + ?Sized>(
    start: &Vec3,
    goal: &Vec3,
    validity: &V,
    cost: &C,
    params: &BitStarParams,
    cancel: &AtomicBool,
) -> Result<PlannedPath, PlanError> {
    params.validate()?;
    if !validity.bounds().is_well_formed() {
        return Err(PlanError::InvalidBounds);
    }
    if !validity.point_valid(start) {
        return Err(PlanError::StartInvalid);
    }
    if !validity.point_valid(goal) {
        return Err(PlanError::GoalInvalid);
    }
    let mut search = Search::new(*start, *goal, validity, cost, params);
    search.run(cancel);
    if cancel.load(atomic::Ordering::Relaxed) {
        return Err(PlanError::Cancelled);
    }
    search.result()
}

const START: usize = 0;
const GOAL: usize = 1;
/// Relative slack of the prune test, so states on the current solution survive rounding.
const PRUNE_SLACK: f64 = 1e-9;
/// Sampling attempts per requested sample before a batch settles for fewer samples.
const ATTEMPTS_PER_SAMPLE: usize = 200;

/// A tree vertex or an unconnected sample.
#[derive(Debug, Clone)]
struct State {
    pos: Vec3,
    /// Cost-to-come through the tree (infinite for samples).
    g: f64,
    /// Cost of the edge from the parent.
    edge_cost: f64,
    parent: Option<usize>,
    children: Vec<usize>,
    in_tree: bool,
    /// Waiting in the vertex queue.
    queued: bool,
    /// Batch in which the state became an unconnected sample.
    added_batch: usize,
    /// Last batch in which the vertex was expanded.
    expanded_batch: Option<usize>,
    /// Euclidean lower bounds of cost-to-come and cost-to-go.
    g_hat: f64,
    h_hat: f64,
}

impl State {
    fn sample(pos: Vec3, start: &Vec3, goal: &Vec3, batch: usize) -> Self {
        Self {
            pos,
            g: f64::INFINITY,
            edge_cost: f64::INFINITY,
            parent: None,
            children: Vec::new(),
            in_tree: false,
            queued: false,
            added_batch: batch,
            expanded_batch: None,
            g_hat: (pos - start).norm(),
            h_hat: (goal - pos).norm(),
        }
    }

    /// Turns a vertex cut off by pruning back into an unconnected sample, new in `batch`.
    fn demote_to_sample(&mut self, batch: usize) {
        self.g = f64::INFINITY;
        self.edge_cost = f64::INFINITY;
        self.parent = None;
        self.children.clear();
        self.in_tree = false;
        self.queued = false;
        self.added_batch = batch;
        self.expanded_batch = None;
    }

    fn f_hat(&self) -> f64 {
        self.g_hat + self.h_hat
    }
}

/// Min-heap entry: smallest key first, then smallest tie-breaker, then indices.
#[derive(Debug, Clone, Copy)]
struct Entry {
    key: f64,
    tie: f64,
    from: usize,
    to: usize,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .key
            .total_cmp(&self.key)
            .then_with(|| other.tie.total_cmp(&self.tie))
            .then_with(|| other.from.cmp(&self.from))
            .then_with(|| other.to.cmp(&self.to))
    }
}

struct Search<'a, V: ?Sized, C: ?Sized> {
    validity: &'a V,
    cost: &'a C,
    params: &'a BitStarParams,
    start: Vec3,
    goal: Vec3,
    sampler: InformedSampler,
    rng: ChaCha8Rng,
    dim: usize,
    states: Vec<State>,
    /// Edge queue; `from` is a vertex, `to` a sample or vertex.
    edges: BinaryHeap<Entry>,
    /// Vertex queue; `from` is the vertex, `to` unused.
    vertices: BinaryHeap<Entry>,
    /// Tree costs dropped (a rewiring), so queued keys are stale: re-key before the next pop.
    stale_keys: bool,
    radius_m: f64,
    /// Radius index over all states of the current batch.
    near: NearIndex,
    batch: usize,
    /// Best path cost when each batch started.
    best_at_batch: Vec<f64>,
    samples_drawn: usize,
    deadline: Option<Instant>,
}

impl<'a, V: Validity + ?Sized, C: Cost + ?Sized> Search<'a, V, C> {
    fn new(
        start: Vec3,
        goal: Vec3,
        validity: &'a V,
        cost: &'a C,
        params: &'a BitStarParams,
    ) -> Self {
        let bounds = validity.bounds();
        let mut root = State::sample(start, &start, &goal, 0);
        root.in_tree = true;
        root.g = 0.0;
        root.edge_cost = 0.0;
        let goal_state = State::sample(goal, &start, &goal, 0);
        Self {
            validity,
            cost,
            params,
            start,
            goal,
            sampler: InformedSampler::new(start, goal, bounds),
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            dim: effective_dim(&bounds),
            states: vec![root, goal_state],
            edges: BinaryHeap::new(),
            vertices: BinaryHeap::new(),
            stale_keys: false,
            radius_m: f64::INFINITY,
            near: NearIndex::default(),
            batch: 0,
            best_at_batch: Vec::new(),
            samples_drawn: 0,
            deadline: params.deadline(Instant::now()),
        }
    }

    fn c_best(&self) -> f64 {
        self.states[GOAL].g
    }

    fn c_min(&self) -> f64 {
        self.states[GOAL].g_hat
    }

    /// No path can beat the current one: it costs the straight-line lower bound.
    fn solved_optimally(&self) -> bool {
        self.c_best() <= self.c_min() * (1.0 + 1e-12)
    }

    /// The last `stall_batches` batches shortened a found path by less than 0.1 %.
    fn stalled(&mut self) -> bool {
        self.best_at_batch.push(self.c_best());
        let Some(k) = self.params.stall_batches else {
            return false;
        };
        let n = self.best_at_batch.len();
        n > k && {
            let (then, now) = (self.best_at_batch[n - 1 - k], self.best_at_batch[n - 1]);
            then.is_finite() && now >= then * (1.0 - 1e-3)
        }
    }

    fn time_up(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }

    fn run(&mut self, cancel: &AtomicBool) {
        self.try_direct_edge();
        while !self.solved_optimally() && !self.time_up() && !cancel.load(atomic::Ordering::Relaxed)
        {
            if self.queues_empty() {
                if self.batch >= self.params.max_batches || self.stalled() {
                    break;
                }
                self.new_batch();
            } else {
                self.step();
            }
        }
    }

    /// Seeds the tree with the straight start-goal edge when it is free: optimal for the
    /// Euclidean cost, and an initial solution (informed set) otherwise.
    fn try_direct_edge(&mut self) {
        let c = self.true_cost(START, GOAL);
        if c.is_finite() {
            self.connect(START, GOAL, c);
        }
    }

    fn result(&self) -> Result<PlannedPath, PlanError> {
        if !self.states[GOAL].in_tree {
            return Err(PlanError::Unreachable {
                batches: self.batch,
            });
        }
        let mut waypoints = vec![self.goal];
        let mut at = GOAL;
        while let Some(p) = self.states[at].parent {
            waypoints.push(self.states[p].pos);
            at = p;
            if waypoints.len() > self.states.len() {
                return Err(PlanError::Unreachable {
                    batches: self.batch,
                });
            }
        }
        waypoints.reverse();
        Ok(PlannedPath::from_waypoints(
            waypoints,
            self.batch,
            self.samples_drawn,
        ))
    }

    /// Edge cost if the segment is free (clamped to at least its length), else infinity.
    fn true_cost(&self, from: usize, to: usize) -> f64 {
        let (a, b) = (&self.states[from].pos, &self.states[to].pos);
        if !self.validity.segment_valid(a, b) {
            return f64::INFINITY;
        }
        let c = self.cost.edge_cost(a, b);
        if c.is_nan() {
            f64::INFINITY
        } else {
            c.max((b - a).norm())
        }
    }

    fn dist_m(&self, i: usize, j: usize) -> f64 {
        (self.states[i].pos - self.states[j].pos).norm()
    }

    // ----- batches -----

    fn new_batch(&mut self) {
        if self.c_best().is_finite() {
            self.prune();
        }
        self.batch += 1;
        self.add_samples();
        self.radius_m = self.connection_radius_m();
        let origin = self.validity.bounds().min_m;
        self.near = NearIndex::build(
            self.states.iter().map(|s| &s.pos).enumerate(),
            origin,
            self.radius_m,
        );
        self.edges.clear();
        self.stale_keys = false;
        for v in 0..self.states.len() {
            self.states[v].queued = self.states[v].in_tree;
        }
        self.rebuild_vertex_queue();
    }

    fn add_samples(&mut self) {
        let c_best = self.c_best();
        let wanted = self.params.batch_size;
        let mut added = 0;
        for _ in 0..wanted.saturating_mul(ATTEMPTS_PER_SAMPLE) {
            if added == wanted {
                break;
            }
            let Some(x) = self.sampler.try_sample(&mut self.rng, c_best) else {
                continue;
            };
            if self.validity.point_valid(&x) {
                self.states
                    .push(State::sample(x, &self.start, &self.goal, self.batch));
                added += 1;
            }
        }
        self.samples_drawn += added;
    }

    /// Radius of the random geometric graph (Karaman & Frazzoli's RRT* bound, in the informed
    /// measure), so each state sees O(log q) neighbours.
    fn connection_radius_m(&self) -> f64 {
        let q = self.states.len().max(2) as f64;
        let n = self.dim.max(1) as f64;
        let measure = self.sampler.measure(self.c_best(), self.dim);
        let gamma = 2.0
            * (1.0 + 1.0 / n).powf(1.0 / n)
            * (measure / unit_ball_measure(self.dim)).powf(1.0 / n);
        self.params.rewire_factor * gamma * (q.ln() / q).powf(1.0 / n)
    }

    /// Drops samples that cannot improve `c_best`, and vertices that cannot either (their
    /// still-promising descendants return to the sample set); then compacts the arrays.
    fn prune(&mut self) {
        let c = self.c_best();
        let keep_vertex_below = c * (1.0 + PRUNE_SLACK);
        let on_solution = self.solution_mask();
        let mut keep_in_tree = vec![false; self.states.len()];
        let mut stack = vec![START];
        while let Some(v) = stack.pop() {
            if v == START || on_solution[v] || self.states[v].f_hat() <= keep_vertex_below {
                keep_in_tree[v] = true;
                stack.extend(self.states[v].children.iter().copied());
            }
        }
        let next_batch = self.batch + 1;
        let mut keep = vec![false; self.states.len()];
        for (i, s) in self.states.iter_mut().enumerate() {
            keep[i] = if keep_in_tree[i] {
                true
            } else {
                if s.in_tree {
                    s.demote_to_sample(next_batch);
                }
                i == GOAL || s.f_hat() < c
            };
        }
        self.compact(&keep);
    }

    /// Marks the states on the current start-goal path.
    fn solution_mask(&self) -> Vec<bool> {
        let mut mask = vec![false; self.states.len()];
        let mut at = Some(GOAL).filter(|&g| self.states[g].in_tree);
        while let Some(v) = at {
            if mask[v] {
                break;
            }
            mask[v] = true;
            at = self.states[v].parent;
        }
        mask
    }

    /// Removes states not in `keep`, renumbering parents and rebuilding children lists from
    /// them. Start and goal are always kept, so they stay at indices 0 and 1.
    fn compact(&mut self, keep: &[bool]) {
        let mut new_index = vec![usize::MAX; self.states.len()];
        let mut next = 0;
        for (i, &k) in keep.iter().enumerate() {
            if k {
                new_index[i] = next;
                next += 1;
            }
        }
        let old = std::mem::take(&mut self.states);
        self.states = old
            .into_iter()
            .zip(keep)
            .filter(|(_, k)| **k)
            .map(|(mut s, _)| {
                s.parent = s.parent.map(|p| new_index[p]);
                s.children.clear();
                s
            })
            .collect();
        for v in 0..self.states.len() {
            if let Some(p) = self.states[v].parent {
                self.states[p].children.push(v);
            }
        }
    }

    // ----- queues -----

    fn queues_empty(&mut self) -> bool {
        self.best_vertex_key().is_infinite() && self.edges.is_empty()
    }

    /// Key of the best still-queued vertex (skipping expanded ones), or infinity.
    fn best_vertex_key(&mut self) -> f64 {
        while let Some(top) = self.vertices.peek() {
            if self.states[top.from].queued {
                return top.key;
            }
            self.vertices.pop();
        }
        f64::INFINITY
    }

    fn best_edge_key(&self) -> f64 {
        self.edges.peek().map_or(f64::INFINITY, |e| e.key)
    }

    fn vertex_entry(&self, v: usize) -> Entry {
        let s = &self.states[v];
        Entry {
            key: s.g + s.h_hat,
            tie: s.g,
            from: v,
            to: v,
        }
    }

    /// Queue entry for edge `from`-`to`, keyed by the estimated solution cost through it.
    fn edge_entry(&self, from: usize, to: usize) -> Entry {
        let g_c = self.states[from].g + self.dist_m(from, to);
        Entry {
            key: g_c + self.states[to].h_hat,
            tie: g_c,
            from,
            to,
        }
    }

    fn rebuild_vertex_queue(&mut self) {
        let entries: Vec<Entry> = (0..self.states.len())
            .filter(|&v| self.states[v].queued)
            .map(|v| self.vertex_entry(v))
            .collect();
        self.vertices = entries.into();
    }

    /// Re-keys both queues after tree costs dropped, dropping edges that can no longer help.
    fn rekey_queues(&mut self) {
        let c_best = self.c_best();
        let old = std::mem::take(&mut self.edges);
        let fresh: Vec<Entry> = old
            .into_iter()
            .map(|e| self.edge_entry(e.from, e.to))
            .filter(|e| e.key < c_best && e.tie < self.states[e.to].g)
            .collect();
        self.edges = fresh.into();
        self.rebuild_vertex_queue();
        self.stale_keys = false;
    }

    fn clear_queues(&mut self) {
        self.edges.clear();
        self.vertices.clear();
        for s in &mut self.states {
            s.queued = false;
        }
    }

    // ----- search -----

    /// One BIT* step: expand the best vertex if it could beat the best edge, else process
    /// the best edge; ends the batch once nothing queued can beat the current solution.
    fn step(&mut self) {
        if self.stale_keys {
            self.rekey_queues();
        }
        let (kv, ke) = (self.best_vertex_key(), self.best_edge_key());
        if kv.min(ke) >= self.c_best() {
            self.clear_queues();
        } else if kv <= ke {
            self.expand_best_vertex();
        } else if let Some(e) = self.edges.pop() {
            self.process_edge(e.from, e.to);
        }
    }

    fn expand_best_vertex(&mut self) {
        let Some(top) = self.vertices.pop() else {
            return;
        };
        let v = top.from;
        self.states[v].queued = false;
        let previous = self.states[v].expanded_batch.replace(self.batch);
        let near = self.near.candidates(&self.states[v].pos);
        self.queue_sample_edges(v, &near, previous);
        if previous.is_none() {
            self.queue_rewire_edges(v, &near);
        }
    }

    /// Edges to samples within the radius that could improve the solution; a vertex expanded
    /// before only looks at samples added since, as older ones were queued then.
    fn queue_sample_edges(&mut self, v: usize, near: &[usize], previous: Option<usize>) {
        let c_best = self.c_best();
        let vs = &self.states[v];
        let found: Vec<Entry> = near
            .iter()
            .copied()
            .filter(|&x| {
                let s = &self.states[x];
                !s.in_tree && previous.is_none_or(|b| s.added_batch > b)
            })
            .filter(|&x| {
                let d = self.dist_m(v, x);
                d <= self.radius_m && vs.g_hat + d + self.states[x].h_hat < c_best
            })
            .map(|x| self.edge_entry(v, x))
            .collect();
        self.edges.extend(found);
    }

    /// Edges to nearby vertices that the new vertex `v` might reach more cheaply (rewiring).
    fn queue_rewire_edges(&mut self, v: usize, near: &[usize]) {
        let c_best = self.c_best();
        let vs = &self.states[v];
        let found: Vec<Entry> = near
            .iter()
            .copied()
            .filter(|&w| {
                w != v
                    && self.states[w].in_tree
                    && self.states[w].parent != Some(v)
                    && vs.parent != Some(w)
            })
            .filter(|&w| {
                let d = self.dist_m(v, w);
                let ws = &self.states[w];
                d <= self.radius_m && vs.g_hat + d + ws.h_hat < c_best && vs.g_hat + d < ws.g
            })
            .map(|w| self.edge_entry(v, w))
            .collect();
        self.edges.extend(found);
    }

    /// Collision-checks edge `v`-`x` if it could still improve the tree, then adds or rewires.
    fn process_edge(&mut self, v: usize, x: usize) {
        let c_hat = self.dist_m(v, x);
        let (gv, gx) = (self.states[v].g, self.states[x].g);
        if gv + c_hat >= gx {
            return;
        }
        let c = self.true_cost(v, x);
        if !c.is_finite()
            || self.states[v].g_hat + c + self.states[x].h_hat >= self.c_best()
            || gv + c >= gx
        {
            return;
        }
        self.connect(v, x, c);
    }

    /// Makes `v` the parent of `x` through an edge of cost `c`.
    fn connect(&mut self, v: usize, x: usize, c: f64) {
        if let Some(old) = self.states[x].parent {
            self.states[old].children.retain(|&k| k != x);
        }
        let was_vertex = self.states[x].in_tree;
        let s = &mut self.states[x];
        s.parent = Some(v);
        s.edge_cost = c;
        s.in_tree = true;
        self.states[v].children.push(x);
        if was_vertex {
            self.propagate_cost(x);
            self.stale_keys = true;
        } else {
            self.states[x].g = self.states[v].g + c;
            self.states[x].queued = true;
            let e = self.vertex_entry(x);
            self.vertices.push(e);
        }
    }

    /// Recomputes cost-to-come below `root` after its parent changed.
    fn propagate_cost(&mut self, root: usize) {
        let mut stack = vec![root];
        while let Some(v) = stack.pop() {
            let Some(p) = self.states[v].parent else {
                continue;
            };
            self.states[v].g = self.states[p].g + self.states[v].edge_cost;
            stack.extend(self.states[v].children.iter().copied());
        }
    }
}
