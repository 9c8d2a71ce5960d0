//! Planner tests against an independent reference: the shortest path of a 2-D visibility graph
//! around inflated boxes taller than a thin cruise band (so the 3-D optimum is that 2-D path
//! flown level), and an independent dense clearance check of every returned path.

use std::time::Instant;

use super::*;
use crate::geometry::Prism;
use crate::math::Vec3;

const MARGIN_M: f64 = 2.0;
const CRUISE_Z_M: f64 = 10.0;

/// Axis-aligned box obstacle, m.
#[derive(Debug, Clone, Copy)]
struct BoxObs {
    min: [f64; 2],
    max: [f64; 2],
    height_m: f64,
}

impl BoxObs {
    const fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Self {
            min: [x0, y0],
            max: [x1, y1],
            height_m: 30.0,
        }
    }

    fn prism(&self) -> Prism {
        let ([x0, y0], [x1, y1]) = (self.min, self.max);
        Prism {
            footprint_m: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
            height_m: self.height_m,
        }
    }

    /// Horizontal distance from (x, y) to the box (0 inside), computed by clamping.
    fn horizontal_dist_m(&self, x: f64, y: f64) -> f64 {
        let dx = (self.min[0] - x).max(0.0).max(x - self.max[0]);
        let dy = (self.min[1] - y).max(0.0).max(y - self.max[1]);
        dx.hypot(dy)
    }
}

/// A map: boxes in a planning box, with start and goal.
struct Map {
    boxes: Vec<BoxObs>,
    bounds: Bounds,
    start: Vec3,
    goal: Vec3,
}

impl Map {
    fn world(&self) -> PrismWorld {
        PrismWorld::new(
            self.boxes.iter().map(BoxObs::prism).collect(),
            MARGIN_M,
            self.bounds,
        )
        .unwrap()
    }
}

/// Cruise band 9-11 m over `[0, x_max] x [0, y_max]`.
fn band(x_max: f64, y_max: f64) -> Bounds {
    Bounds::new(
        Vec3::new(0.0, 0.0, CRUISE_Z_M - 1.0),
        Vec3::new(x_max, y_max, CRUISE_Z_M + 1.0),
    )
    .unwrap()
}

fn at_cruise(x: f64, y: f64) -> Vec3 {
    Vec3::new(x, y, CRUISE_Z_M)
}

/// A wall across the map with a 10 m gap; start and goal both north of the gap.
fn wall_with_gap() -> Map {
    Map {
        boxes: vec![
            BoxObs::new(49.0, 0.0, 51.0, 25.0),
            BoxObs::new(49.0, 35.0, 51.0, 60.0),
        ],
        bounds: band(100.0, 60.0),
        start: at_cruise(10.0, 50.0),
        goal: at_cruise(90.0, 50.0),
    }
}

/// Four blocks between start and goal.
fn several_boxes() -> Map {
    Map {
        boxes: vec![
            BoxObs::new(25.0, 20.0, 35.0, 50.0),
            BoxObs::new(50.0, 40.0, 65.0, 75.0),
            BoxObs::new(50.0, 5.0, 60.0, 30.0),
            BoxObs::new(80.0, 25.0, 95.0, 55.0),
        ],
        bounds: band(120.0, 80.0),
        start: at_cruise(5.0, 40.0),
        goal: at_cruise(115.0, 40.0),
    }
}

// ----- independent reference: visibility graph + Dijkstra -----

type P = [f64; 2];

/// Convex polygon (counter-clockwise) circumscribing the box inflated by `m` with rounded
/// corners: `k` tangent edges per corner arc. It contains the true inflated set, so its
/// shortest path is feasible for the planner's world and at most a hair longer than optimal.
fn inflated_polygon(b: &BoxObs, m: f64, k: usize) -> Vec<P> {
    let corners = [
        (b.min[0], b.min[1], 1.0),
        (b.max[0], b.min[1], 1.5),
        (b.max[0], b.max[1], 0.0),
        (b.min[0], b.max[1], 0.5),
    ];
    let step = std::f64::consts::FRAC_PI_2 / k as f64;
    let r = m / (0.5 * step).cos();
    let mut poly = Vec::new();
    for (cx, cy, start_turns) in corners {
        for i in 0..k {
            let a = start_turns * std::f64::consts::PI + (i as f64 + 0.5) * step;
            poly.push([cx + r * a.cos(), cy + r * a.sin()]);
        }
    }
    poly
}

/// Whether segment `a`-`b` passes through the open interior of the convex CCW polygon
/// (Cyrus-Beck clipping against every edge's inner half-plane).
fn crosses_interior(a: P, b: P, poly: &[P]) -> bool {
    const EPS: f64 = 1e-9;
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    let d = [b[0] - a[0], b[1] - a[1]];
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let n = [q[1] - p[1], p[0] - q[0]]; // outward normal of a CCW edge
        let len = n[0].hypot(n[1]);
        let f0 = (n[0] * (a[0] - p[0]) + n[1] * (a[1] - p[1])) / len; // signed distance at t = 0
        let df = (n[0] * d[0] + n[1] * d[1]) / len;
        // Need f0 + t df < -EPS.
        if df.abs() < 1e-15 {
            if f0 >= -EPS {
                return false;
            }
        } else if df > 0.0 {
            t1 = t1.min((-EPS - f0) / df);
        } else {
            t0 = t0.max((-EPS - f0) / df);
        }
    }
    t1 - t0 > 1e-12
}

fn dist(a: P, b: P) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Shortest collision-free 2-D path length from `s` to `g` around the inflated boxes, inside
/// the planning rectangle: Dijkstra over start, goal and polygon vertices.
fn visibility_shortest_m(map: &Map) -> f64 {
    let polys: Vec<Vec<P>> = map
        .boxes
        .iter()
        .map(|b| inflated_polygon(b, MARGIN_M, 8))
        .collect();
    let (lo, hi) = (map.bounds.min_m, map.bounds.max_m);
    let in_rect = |p: &P| p[0] >= lo.x && p[0] <= hi.x && p[1] >= lo.y && p[1] <= hi.y;
    let mut nodes: Vec<P> = vec![[map.start.x, map.start.y], [map.goal.x, map.goal.y]];
    for poly in &polys {
        nodes.extend(
            poly.iter()
                .filter(|p| in_rect(p) && !polys.iter().any(|q| crosses_interior(**p, **p, q))),
        );
    }
    let visible = |i: usize, j: usize| {
        !polys
            .iter()
            .any(|poly| crosses_interior(nodes[i], nodes[j], poly))
    };
    let n = nodes.len();
    let mut best = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    best[0] = 0.0;
    for _ in 0..n {
        let Some(u) = (0..n)
            .filter(|&i| !done[i])
            .min_by(|&i, &j| best[i].total_cmp(&best[j]))
        else {
            break;
        };
        done[u] = true;
        for v in 0..n {
            if !done[v] && visible(u, v) {
                best[v] = best[v].min(best[u] + dist(nodes[u], nodes[v]));
            }
        }
    }
    best[1]
}

// ----- independent clearance check -----

/// Densely samples the path (1 cm) and returns its smallest clearance to any box that reaches
/// the sample's altitude minus the margin; asserts every sample is inside the bounds.
fn min_clearance_m(path: &[Vec3], map: &Map) -> f64 {
    let mut clearance = f64::INFINITY;
    for seg in path.windows(2) {
        let n = ((seg[1] - seg[0]).norm() / 0.01).ceil().max(1.0) as usize;
        for i in 0..=n {
            let p = seg[0].lerp(&seg[1], i as f64 / n as f64);
            let (lo, hi) = (
                map.bounds.min_m.add_scalar(-1e-9),
                map.bounds.max_m.add_scalar(1e-9),
            );
            assert!(
                Bounds {
                    min_m: lo,
                    max_m: hi
                }
                .contains(&p),
                "sample {p:?} outside the bounds"
            );
            for b in map.boxes.iter().filter(|b| p.z <= b.height_m + MARGIN_M) {
                clearance = clearance.min(b.horizontal_dist_m(p.x, p.y));
            }
        }
    }
    clearance
}

fn assert_path_clear(path: &PlannedPath, map: &Map) {
    assert_eq!(path.waypoints.first(), Some(&map.start));
    assert_eq!(path.waypoints.last(), Some(&map.goal));
    let c = min_clearance_m(&path.waypoints, map);
    assert!(
        c >= MARGIN_M - 1e-6,
        "path comes within {c} m of a building (margin {MARGIN_M} m)"
    );
    assert!((polyline_length_m(&path.waypoints) - path.length_m).abs() < 1e-9);
}

fn params(seed: u64, max_batches: usize) -> BitStarParams {
    BitStarParams {
        seed,
        max_batches,
        ..BitStarParams::default()
    }
}

/// BIT* + shortcut on `map`: clear, and within 1.5 % of the visibility-graph optimum (the
/// seeded runs reach 0.4 to 1.1 %).
fn check_against_reference(name: &str, map: &Map, seed: u64) {
    let world = map.world();
    let reference_m = visibility_shortest_m(map);
    let t = Instant::now();
    let raw = plan(&map.start, &map.goal, &world, &params(seed, 80)).unwrap();
    let path = shortcut(&raw, &world);
    let elapsed = t.elapsed();
    eprintln!(
        "{name}: reference {reference_m:.3} m, BIT* {:.3} m, shortcut {:.3} m ({:+.2} %), {} waypoints, {} batches, {} samples, {elapsed:?}",
        raw.length_m,
        path.length_m,
        100.0 * (path.length_m / reference_m - 1.0),
        path.waypoints.len(),
        path.batches,
        path.samples
    );
    assert_path_clear(&raw, map);
    assert_path_clear(&path, map);
    assert!(
        path.length_m <= raw.length_m + 1e-9,
        "shortcut lengthened the path"
    );
    assert!(
        path.length_m <= 1.015 * reference_m,
        "{name}: {} m vs optimum {reference_m} m",
        path.length_m
    );
    // The reference is optimal up to its polygonal corners, so nothing valid is much shorter.
    assert!(
        path.length_m >= 0.995 * reference_m,
        "{name}: {} m beats optimum {reference_m} m",
        path.length_m
    );
}

#[test]
fn reference_is_sane() {
    // Straight line when nothing is in the way.
    let open = Map {
        boxes: vec![],
        bounds: band(100.0, 60.0),
        start: at_cruise(10.0, 50.0),
        goal: at_cruise(90.0, 50.0),
    };
    assert!((visibility_shortest_m(&open) - 80.0).abs() < 1e-9);
    // The wall detour is longer than the straight line and shorter than a hand-built detour
    // through the inflated square corners (47, 33) and (53, 33).
    let r = visibility_shortest_m(&wall_with_gap());
    let square = dist([10.0, 50.0], [47.0, 33.0]) + 6.0 + dist([53.0, 33.0], [90.0, 50.0]);
    assert!(
        r > 80.0 && r < square,
        "reference {r} m, square-corner detour {square} m"
    );
}

#[test]
fn wall_with_gap_matches_visibility_optimum() {
    check_against_reference("wall_with_gap", &wall_with_gap(), 1);
}

#[test]
fn several_boxes_match_visibility_optimum() {
    check_against_reference("several_boxes", &several_boxes(), 2);
}

#[test]
fn flat_bounds_plan_in_exact_2d() {
    let mut map = wall_with_gap();
    map.bounds = Bounds::new(
        Vec3::new(0.0, 0.0, CRUISE_Z_M),
        Vec3::new(100.0, 60.0, CRUISE_Z_M),
    )
    .unwrap();
    check_against_reference("wall_with_gap_2d", &map, 3);
}

#[test]
fn empty_world_gives_straight_line() {
    let bounds = Bounds::new(Vec3::new(-50.0, -50.0, 0.0), Vec3::new(50.0, 50.0, 40.0)).unwrap();
    let world = PrismWorld::new(vec![], MARGIN_M, bounds).unwrap();
    let (s, g) = (Vec3::new(-40.0, -30.0, 5.0), Vec3::new(45.0, 35.0, 38.0));
    let path = shortcut(
        &plan(&s, &g, &world, &BitStarParams::default()).unwrap(),
        &world,
    );
    let straight_m = (g - s).norm();
    assert!((path.length_m - straight_m).abs() <= 1e-6 * straight_m);
    assert_eq!(path.waypoints, vec![s, g]);
}

#[test]
fn flies_over_a_low_building_in_3d() {
    // Going over the slab (to 17 m) is far shorter than around it, and the box allows it.
    let map = slab_map();
    let slab = map.boxes[0];
    let world = map.world();
    let path = shortcut(
        &plan(&map.start, &map.goal, &world, &params(5, 30)).unwrap(),
        &world,
    );
    assert_path_clear(&path, &map);
    let top = path
        .waypoints
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        top >= slab.height_m + MARGIN_M,
        "expected a climb over the slab, top {top} m"
    );
    // The inflated slab has square roof edges at x = 43 and 57, z = 17 (the margin is a
    // vertical cylinder), so the optimum is the x-z polyline over them, at y = 0.
    let optimum_m = 2.0 * dist([10.0, 10.0], [43.0, 17.0]) + 14.0;
    eprintln!(
        "flies_over: {:.3} m vs optimum over the roof {optimum_m:.3} m ({:+.2} %)",
        path.length_m,
        100.0 * (path.length_m / optimum_m - 1.0)
    );
    assert!(
        path.length_m <= 1.015 * optimum_m,
        "{} m vs {optimum_m} m",
        path.length_m
    );
    assert!(
        path.length_m >= optimum_m - 1e-6,
        "{} m beats {optimum_m} m",
        path.length_m
    );
}

/// Four walls, taller than the band, around the goal.
fn enclosed_goal() -> Map {
    let ring = vec![
        BoxObs::new(60.0, 20.0, 80.0, 22.0),
        BoxObs::new(60.0, 38.0, 80.0, 40.0),
        BoxObs::new(60.0, 20.0, 62.0, 40.0),
        BoxObs::new(78.0, 20.0, 80.0, 40.0),
    ];
    Map {
        boxes: ring,
        bounds: band(100.0, 60.0),
        start: at_cruise(10.0, 30.0),
        goal: at_cruise(70.0, 30.0),
    }
}

#[test]
fn enclosed_goal_is_unreachable_within_budget() {
    let map = enclosed_goal();
    let world = map.world();
    assert!(
        world.point_valid(&map.goal),
        "the goal itself is free, just enclosed"
    );
    let got = plan(&map.start, &map.goal, &world, &params(0, 8));
    assert_eq!(got, Err(PlanError::Unreachable { batches: 8 }));
}

/// A cancel flag stops the search inside a goal's plan: an enclosed goal at the largest budget
/// a sweep allows (100000 samples) would search every batch; cancelled 50 ms in, it returns
/// [`PlanError::Cancelled`] (how soon is a matter for the benches, not a test).
#[test]
fn a_cancelled_search_stops_within_its_batch() {
    use std::sync::atomic::{AtomicBool, Ordering};
    let map = enclosed_goal();
    let world = map.world();
    let big = BitStarParams {
        batch_size: 10_000,
        max_batches: 10,
        stall_batches: None,
        ..BitStarParams::default()
    };
    let cancel = AtomicBool::new(false);
    let got = std::thread::scope(|s| {
        s.spawn(|| {
            std::thread::sleep(std::time::Duration::from_millis(50));
            cancel.store(true, Ordering::Relaxed);
        });
        plan_cancellable(&map.start, &map.goal, &world, &EuclideanCost, &big, &cancel)
    });
    // Uncancelled, this search takes about 50 s on the developers' machine (1000 times the
    // 50 ms before the flag is set), so a Cancelled here is the flag seen mid-search.
    assert_eq!(got, Err(PlanError::Cancelled));
    cancel.store(true, Ordering::Relaxed);
    let again = plan_cancellable(&map.start, &map.goal, &world, &EuclideanCost, &big, &cancel);
    assert_eq!(again, Err(PlanError::Cancelled));
}

#[test]
fn start_or_goal_inside_obstacle_is_rejected() {
    let map = wall_with_gap();
    let world = map.world();
    let in_wall = at_cruise(50.0, 10.0);
    let in_margin = at_cruise(52.5, 10.0);
    let p = BitStarParams::default();
    assert_eq!(
        plan(&map.start, &in_wall, &world, &p),
        Err(PlanError::GoalInvalid)
    );
    assert_eq!(
        plan(&map.start, &in_margin, &world, &p),
        Err(PlanError::GoalInvalid)
    );
    assert_eq!(
        plan(&in_wall, &map.goal, &world, &p),
        Err(PlanError::StartInvalid)
    );
    assert_eq!(
        plan(&map.start, &at_cruise(10.0, 70.0), &world, &p),
        Err(PlanError::GoalInvalid),
        "outside bounds"
    );
    assert_eq!(
        plan(&Vec3::new(f64::NAN, 0.0, 10.0), &map.goal, &world, &p),
        Err(PlanError::StartInvalid)
    );
}

#[test]
fn same_seed_same_path_other_seeds_valid() {
    let map = several_boxes();
    let world = map.world();
    let a = plan(&map.start, &map.goal, &world, &params(42, 10)).unwrap();
    let b = plan(&map.start, &map.goal, &world, &params(42, 10)).unwrap();
    assert_eq!(a, b, "same seed must give the identical path");
    let mut lengths = vec![a.length_m];
    for seed in [7, 8, 9] {
        let p = plan(&map.start, &map.goal, &world, &params(seed, 10)).unwrap();
        assert_path_clear(&p, &map);
        assert_path_clear(&shortcut(&p, &world), &map);
        lengths.push(p.length_m);
    }
    assert!(
        lengths.iter().any(|&l| l != a.length_m),
        "different seeds should sample differently"
    );
}

#[test]
fn invalid_params_are_errors_not_panics() {
    let map = wall_with_gap();
    let world = map.world();
    let bad = [
        BitStarParams {
            batch_size: 0,
            ..BitStarParams::default()
        },
        BitStarParams {
            rewire_factor: f64::NAN,
            ..BitStarParams::default()
        },
        BitStarParams {
            rewire_factor: 0.0,
            ..BitStarParams::default()
        },
        BitStarParams {
            time_budget_s: Some(-1.0),
            ..BitStarParams::default()
        },
    ];
    for p in bad {
        assert!(
            matches!(
                plan(&map.start, &map.goal, &world, &p),
                Err(PlanError::InvalidParams(_))
            ),
            "{p:?}"
        );
    }
    // A huge budget does not overflow; zero batches only tries the direct edge.
    let huge = BitStarParams {
        time_budget_s: Some(1e300),
        max_batches: 2,
        ..BitStarParams::default()
    };
    let got = plan(&map.start, &map.goal, &world, &huge);
    assert!(
        matches!(got, Ok(_) | Err(PlanError::Unreachable { .. })),
        "{got:?}"
    );
    let zero = BitStarParams {
        max_batches: 0,
        ..BitStarParams::default()
    };
    assert_eq!(
        plan(&map.start, &map.goal, &world, &zero),
        Err(PlanError::Unreachable { batches: 0 })
    );
}

#[test]
fn time_budget_stops_the_search() {
    let map = several_boxes();
    let world = map.world();
    let p = BitStarParams {
        time_budget_s: Some(0.0),
        max_batches: 10_000,
        ..BitStarParams::default()
    };
    // A spent budget stops the search before its first batch.
    let got = plan(&map.start, &map.goal, &world, &p);
    assert!(
        matches!(got, Err(PlanError::Unreachable { batches: 0 })),
        "{got:?}"
    );
}

/// The 3-D slab map: a 60 m long, 15 m tall slab between start and goal.
fn slab_map() -> Map {
    Map {
        boxes: vec![BoxObs {
            min: [45.0, -30.0],
            max: [55.0, 30.0],
            height_m: 15.0,
        }],
        bounds: Bounds::new(Vec3::new(0.0, -40.0, 0.0), Vec3::new(100.0, 40.0, 40.0)).unwrap(),
        start: Vec3::new(10.0, 0.0, 10.0),
        goal: Vec3::new(90.0, 0.0, 10.0),
    }
}

/// A block that leaves a short route north of it and a long one south of it.
fn two_routes() -> Map {
    Map {
        boxes: vec![BoxObs::new(40.0, 10.0, 60.0, 38.0)],
        bounds: band(100.0, 60.0),
        start: at_cruise(10.0, 30.0),
        goal: at_cruise(90.0, 30.0),
    }
}

#[test]
fn custom_cost_changes_the_route() {
    /// Triples the cost of edges that reach north of y = 36 m: the northern route (about
    /// 84 m) then costs more than the southern one (about 95 m).
    struct NorthPenalty;
    impl Cost for NorthPenalty {
        fn edge_cost(&self, a: &Vec3, b: &Vec3) -> f64 {
            let w = if a.y.max(b.y) > 36.0 { 3.0 } else { 1.0 };
            w * (b - a).norm()
        }
    }
    let map = two_routes();
    let world = map.world();
    let short = shortcut(
        &plan(&map.start, &map.goal, &world, &params(4, 20)).unwrap(),
        &world,
    );
    let north_m = short
        .waypoints
        .iter()
        .map(|p| p.y)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        north_m > 38.0 + MARGIN_M - 0.5,
        "length-optimal route goes north, max y {north_m} m"
    );
    let cheap =
        plan_with_cost(&map.start, &map.goal, &world, &NorthPenalty, &params(4, 20)).unwrap();
    assert_path_clear(&cheap, &map);
    let (lo_m, hi_m) = cheap
        .waypoints
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    assert!(
        hi_m <= 36.0 && lo_m < 10.0 - MARGIN_M + 0.5,
        "cost-optimal route goes south, y in [{lo_m}, {hi_m}] m"
    );
    eprintln!(
        "two_routes: length-optimal {:.3} m north, penalised-cost route {:.3} m south",
        short.length_m, cheap.length_m
    );
}

#[test]
fn shortcut_never_lengthens_and_keeps_endpoints() {
    let map = several_boxes();
    let world = map.world();
    let raw = plan(&map.start, &map.goal, &world, &params(11, 3)).unwrap();
    let cut = shortcut(&raw, &world);
    assert!(cut.length_m <= raw.length_m + 1e-9);
    assert!(cut.waypoints.len() <= raw.waypoints.len());
    assert_eq!((cut.batches, cut.samples), (raw.batches, raw.samples));
    assert_eq!(
        shortcut(&cut, &world),
        cut,
        "shortcutting is idempotent on its own output"
    );
    assert_path_clear(&cut, &map);
}
