//! BIT* path planning in 3-D around extruded-polygon buildings.
//!
//! * [`bitstar`]: Batch Informed Trees (Gammell, Srinivasa, Barfoot 2015), seeded and
//!   deterministic, with an injectable [`Validity`] checker and edge [`Cost`].
//! * [`shortcut()`]: greedy post-processing that drops waypoints a straight segment can skip.
//! * [`world`]: [`PrismWorld`], a validity checker for buildings (footprint polygons extruded from
//!   the ground) inflated by a safety margin, inside an axis-aligned planning box.
//!
//! Positions are ENU metres ([`crate::math`]). A thin z range in [`Bounds`] (a cruise band)
//! gives 2.5-D planning; a zero-thickness z range gives exact 2-D planning.
//!
//! This module is pure domain code: it depends on [`crate::math`] and [`crate::geometry`]
//! (buildings are [`Prism`](crate::geometry::Prism)s, the same type the sites hold).

pub mod bitstar;
mod near;
mod sampling;
mod shortcut;
pub mod world;

#[cfg(test)]
mod tests;

pub use bitstar::{BitStarParams, plan, plan_cancellable, plan_with_cost};
pub use shortcut::shortcut;
pub use world::PrismWorld;

use crate::math::Vec3;

/// Whether states and straight segments are collision-free. Injected so callers can plug in
/// their own obstacle representation; [`PrismWorld`] is the building implementation.
pub trait Validity {
    /// The axis-aligned box the planner samples in. Points outside it must be invalid.
    fn bounds(&self) -> Bounds;
    /// Whether the point is free (inside the bounds and clear of obstacles).
    fn point_valid(&self, p: &Vec3) -> bool;
    /// Whether every point of the straight segment `a`-`b` is free. Must never report a
    /// colliding segment as valid (exact or conservative).
    fn segment_valid(&self, a: &Vec3, b: &Vec3) -> bool;
}

/// Cost of a straight edge, injected so callers can weight edges (e.g. by energy).
pub trait Cost {
    /// Cost of flying straight from `a` to `b`. Must be at least the Euclidean length
    /// `|b - a|`: the planner's heuristics and informed sampling assume it, and values below it
    /// (or NaN) are clamped to it (NaN: treated as an impassable edge).
    fn edge_cost(&self, a: &Vec3, b: &Vec3) -> f64;
}

/// Edge cost = straight-line length, metres: the planner then minimises path length.
#[derive(Debug, Clone, Copy, Default)]
pub struct EuclideanCost;

impl Cost for EuclideanCost {
    fn edge_cost(&self, a: &Vec3, b: &Vec3) -> f64 {
        (b - a).norm()
    }
}

/// Axis-aligned planning box, ENU metres (closed: points on the faces are inside).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Lower corner (min x, y, z), m.
    pub min_m: Vec3,
    /// Upper corner (max x, y, z), m.
    pub max_m: Vec3,
}

impl Bounds {
    /// Box from its two corners; `Err` unless finite with `min_m <= max_m` on every axis.
    pub fn new(min_m: Vec3, max_m: Vec3) -> Result<Self, PlanError> {
        let b = Self { min_m, max_m };
        if b.is_well_formed() {
            Ok(b)
        } else {
            Err(PlanError::InvalidBounds)
        }
    }

    /// Finite corners with `min_m <= max_m` on every axis (a flat axis is allowed: 2-D mode).
    pub fn is_well_formed(&self) -> bool {
        (0..3).all(|i| {
            let (lo, hi) = (self.min_m[i], self.max_m[i]);
            lo.is_finite() && hi.is_finite() && lo <= hi
        })
    }

    /// Whether `p` lies in the closed box (false for NaN coordinates).
    pub fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.min_m[i] && p[i] <= self.max_m[i])
    }

    /// Edge lengths of the box, m.
    pub fn extent_m(&self) -> Vec3 {
        self.max_m - self.min_m
    }
}

/// A collision-free polyline from start to goal.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPath {
    /// Waypoints, ENU m, first = start, last = goal.
    pub waypoints: Vec<Vec3>,
    /// Polyline length, m.
    pub length_m: f64,
    /// Sample batches the planner ran.
    pub batches: usize,
    /// Samples the planner drew in total (accepted, collision-free samples).
    pub samples: usize,
}

impl PlannedPath {
    /// Path over `waypoints` with its length computed; counters as given.
    pub fn from_waypoints(waypoints: Vec<Vec3>, batches: usize, samples: usize) -> Self {
        let length_m = polyline_length_m(&waypoints);
        Self {
            waypoints,
            length_m,
            batches,
            samples,
        }
    }
}

/// Sum of segment lengths of a polyline, m.
pub fn polyline_length_m(waypoints: &[Vec3]) -> f64 {
    waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Why no path came back.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The start is outside the bounds, inside an (inflated) obstacle, or not finite.
    #[error("start position is not valid (outside the bounds or inside an inflated obstacle)")]
    StartInvalid,
    /// The goal is outside the bounds, inside an (inflated) obstacle, or not finite.
    #[error("goal position is not valid (outside the bounds or inside an inflated obstacle)")]
    GoalInvalid,
    /// No path was found within the batch or time budget.
    #[error("no path found after {batches} batches")]
    Unreachable {
        /// Batches run before giving up.
        batches: usize,
    },
    /// The caller cancelled the search.
    #[error("planning was cancelled")]
    Cancelled,
    /// The planning box is not finite or has `min > max` on some axis.
    #[error("planning bounds are not finite or have min > max")]
    InvalidBounds,
    /// A planner parameter is out of range.
    #[error("invalid planner parameter: {0}")]
    InvalidParams(&'static str),
    /// An obstacle or the margin is malformed.
    #[error("invalid world: {0}")]
    InvalidWorld(String),
}
