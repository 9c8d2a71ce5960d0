//! Planar geometry of footprint polygons (x East, y North, metres): point in polygon, exact
//! distances between points, segments and polygons, and the checks and measures a buildings
//! import needs (self-crossing rings, convex hull, the edge-aligned bounding rectangle, an
//! interior point), each O(n log n) in the ring's corners.

use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{AABB, RTree};

/// A 2-D point, m.
pub type P2 = [f64; 2];

fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}

fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Signed area of a ring (open or closed: a repeated first corner adds nothing), m^2:
/// positive when its corners run counterclockwise (x East, y North: seen from above).
pub fn signed_area_m2(ring: &[P2]) -> f64 {
    (0..ring.len())
        .map(|i| cross(ring[i], ring[(i + 1) % ring.len()]))
        .sum::<f64>()
        / 2.0
}

/// The ring with its corners counterclockwise (`ccw`) or clockwise: reversed if it runs the
/// other way. A ring without area is left as it is.
pub fn oriented(mut ring: Vec<P2>, ccw: bool) -> Vec<P2> {
    let area = signed_area_m2(&ring);
    if area != 0.0 && (area > 0.0) != ccw {
        ring.reverse();
    }
    ring
}

/// Whether `p` is inside the polygon (even-odd rule; the boundary may go either way, callers
/// add a distance test for it).
pub fn point_in_polygon(p: P2, poly: &[P2]) -> bool {
    let mut inside = false;
    let mut j = poly.len().wrapping_sub(1);
    for (i, &vi) in poly.iter().enumerate() {
        let vj = poly[j];
        if (vi[1] > p[1]) != (vj[1] > p[1]) {
            let x_cross = vj[0] + (p[1] - vj[1]) * (vi[0] - vj[0]) / (vi[1] - vj[1]);
            if p[0] < x_cross {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Distance from `p` to the segment `a`-`b` (a point when `a == b`), m.
pub fn point_segment_dist_m(p: P2, a: P2, b: P2) -> f64 {
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    let t = if len2 > 0.0 {
        (dot(sub(p, a), ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
    let d = sub(p, q);
    dot(d, d).sqrt()
}

/// Whether the segments cross at a single interior point (strict orientation test; touching
/// and collinear cases are left to the endpoint distances in [`segment_segment_dist_m`]).
pub fn segments_cross(a: P2, b: P2, c: P2, d: P2) -> bool {
    let o1 = cross(sub(b, a), sub(c, a));
    let o2 = cross(sub(b, a), sub(d, a));
    let o3 = cross(sub(d, c), sub(a, c));
    let o4 = cross(sub(d, c), sub(b, c));
    o1 * o2 < 0.0 && o3 * o4 < 0.0
}

/// Distance between segments `a`-`b` and `c`-`d`, m: zero when they cross, else the smallest
/// endpoint-to-segment distance (exact for non-crossing segments).
pub fn segment_segment_dist_m(a: P2, b: P2, c: P2, d: P2) -> f64 {
    if segments_cross(a, b, c, d) {
        return 0.0;
    }
    point_segment_dist_m(a, c, d)
        .min(point_segment_dist_m(b, c, d))
        .min(point_segment_dist_m(c, a, b))
        .min(point_segment_dist_m(d, a, b))
}

/// Distance from segment `a`-`b` to the filled polygon, m (zero when it touches or enters it).
/// Stops early once the distance is known to be at most `stop_below_m`.
pub fn segment_polygon_dist_m(a: P2, b: P2, poly: &[P2], stop_below_m: f64) -> f64 {
    if point_in_polygon(a, poly) {
        return 0.0;
    }
    let mut best = f64::INFINITY;
    let mut j = poly.len().wrapping_sub(1);
    for (i, &vi) in poly.iter().enumerate() {
        best = best.min(segment_segment_dist_m(a, b, poly[j], vi));
        if best <= stop_below_m {
            return best;
        }
        j = i;
    }
    best
}

/// The first pair of edges `(i, j)`, `i < j`, in lexicographic order, of the closed ring that
/// cross at a point inside both; neighbours (sharing a corner) are not compared. Edge `i` runs
/// from corner `i` to corner `i + 1`, the last one back to corner 0.
///
/// An R-tree of the edges' boxes proposes the candidate pairs: a ring of n corners costs
/// O(n log n) plus the pairs whose boxes overlap, where every pair would be O(n^2).
pub fn first_self_crossing(ring: &[P2]) -> Option<(usize, usize)> {
    let n = ring.len();
    let edge = |i: usize| (ring[i], ring[(i + 1) % n]);
    let boxes = (0..n)
        .map(|i| {
            let (a, b) = edge(i);
            GeomWithData::new(Rectangle::from_corners(a, b), i)
        })
        .collect();
    let tree = RTree::bulk_load(boxes);
    (0..n).find_map(|i| {
        let (a, b) = edge(i);
        tree.locate_in_envelope_intersecting(&AABB::from_corners(a, b))
            .map(|e| e.data)
            .filter(|&j| j >= i + 2 && !(i == 0 && j == n - 1))
            .filter(|&j| {
                let (c, d) = edge(j);
                segments_cross(a, b, c, d)
            })
            .min()
            .map(|j| (i, j))
    })
}

/// The convex hull of `points`, counterclockwise, without collinear corners (Andrew's monotone
/// chain); one or two points where all coincide or lie on a line.
pub fn convex_hull(points: &[P2]) -> Vec<P2> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let chain = |it: &mut dyn Iterator<Item = P2>| {
        let mut c: Vec<P2> = Vec::new();
        for p in it {
            while c.len() >= 2
                && cross(sub(c[c.len() - 1], c[c.len() - 2]), sub(p, c[c.len() - 2])) <= 0.0
            {
                c.pop();
            }
            c.push(p);
        }
        c.pop(); // the other chain's first point
        c
    };
    let mut hull = chain(&mut pts.iter().copied());
    hull.extend(chain(&mut pts.iter().rev().copied()));
    hull
}

/// The shorter side of the smallest-area rectangle around the ring among those aligned with one
/// of its edges (ties: the first such edge), m; 0 for a ring without an edge.
///
/// A rectangle's sides touch the convex hull, and as the edge directions turn (sorted by
/// angle) the hull corner farthest along each side's normal only moves forward around the hull
/// (rotating calipers): O(n log n) where projecting every corner on every edge is O(n^2).
/// The extents are computed with the same expressions as a projection of every corner would
/// be, so the answer is that one's.
pub fn edge_aligned_rectangle_short_side_m(ring: &[P2]) -> f64 {
    let n = ring.len();
    let dirs: Vec<P2> = (0..n)
        .filter_map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len = dx.hypot(dy);
            (len > 1e-9).then(|| [dx / len, dy / len])
        })
        .collect();
    if dirs.is_empty() {
        return 0.0;
    }
    let hull = convex_hull(ring);
    let mut order: Vec<usize> = (0..dirs.len()).collect();
    order.sort_by(|&a, &b| {
        let angle = |d: P2| d[1].atan2(d[0]);
        angle(dirs[a]).total_cmp(&angle(dirs[b]))
    });
    // The hull corner farthest along `turn(d)` for every direction d.
    let farthest = |turn: fn(P2) -> P2| -> Vec<usize> {
        let h = hull.len();
        let along = |k: usize, d: P2| dot(hull[k], d);
        let first = turn(dirs[order[0]]);
        let mut k = (0..h)
            .max_by(|&a, &b| along(a, first).total_cmp(&along(b, first)))
            .expect("a hull of at least one corner");
        let mut out = vec![0; dirs.len()];
        for &e in &order {
            let d = turn(dirs[e]);
            while along((k + 1) % h, d) > along(k, d) {
                k = (k + 1) % h;
            }
            out[e] = k;
        }
        out
    };
    let u_max = farthest(|d| d);
    let u_min = farthest(|d| [-d[0], -d[1]]);
    let v_max = farthest(|d| [-d[1], d[0]]);
    let v_min = farthest(|d| [d[1], -d[0]]);
    let u = |p: P2, d: P2| p[0] * d[0] + p[1] * d[1];
    let v = |p: P2, d: P2| -p[0] * d[1] + p[1] * d[0];
    (0..dirs.len())
        .map(|e| {
            let d = dirs[e];
            let w = u(hull[u_max[e]], d) - u(hull[u_min[e]], d);
            let depth = v(hull[v_max[e]], d) - v(hull[v_min[e]], d);
            (w * depth, w.min(depth))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(0.0, |(_, side)| side)
}

/// A point inside a simple polygon: its corners' centroid where that lies inside, else the
/// middle of the first span inside along the horizontal line halfway between the two middle
/// corner heights (a line through no corner). O(n log n).
pub fn interior_point(ring: &[P2]) -> P2 {
    let n = ring.len() as f64;
    let centroid = [
        ring.iter().map(|p| p[0]).sum::<f64>() / n,
        ring.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    if point_in_polygon(centroid, ring) {
        return centroid;
    }
    let mut heights: Vec<f64> = ring.iter().map(|p| p[1]).collect();
    heights.sort_by(f64::total_cmp);
    heights.dedup();
    if heights.len() < 2 {
        return centroid;
    }
    let m = heights.len() / 2;
    let y = 0.5 * (heights[m - 1] + heights[m]);
    let mut xs: Vec<f64> = (0..ring.len())
        .filter_map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
            ((a[1] > y) != (b[1] > y)).then(|| a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))
        })
        .collect();
    xs.sort_by(f64::total_cmp);
    match xs.as_slice() {
        [x0, x1, ..] => [0.5 * (x0 + x1), y],
        _ => centroid,
    }
}

/// The part of a polygon inside the axis-aligned box `lo`..`hi` (Sutherland-Hodgman; the box
/// is convex, so one pass per edge is exact); empty when none of it is inside.
pub fn clip_to_box(polygon: &[P2], lo: P2, hi: P2) -> Vec<P2> {
    let mut pts = polygon.to_vec();
    // (axis, bound, keep the side above the bound)
    for (axis, bound, above) in [
        (0, lo[0], true),
        (0, hi[0], false),
        (1, lo[1], true),
        (1, hi[1], false),
    ] {
        let keep = |p: P2| (p[axis] >= bound) == above || p[axis] == bound;
        let mut out = Vec::with_capacity(pts.len() + 2);
        for (i, &p) in pts.iter().enumerate() {
            let q = pts[(i + 1) % pts.len()];
            if keep(p) {
                out.push(p);
            }
            if keep(p) != keep(q) {
                let t = (bound - p[axis]) / (q[axis] - p[axis]);
                out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
        pts = out;
        if pts.is_empty() {
            break;
        }
    }
    pts
}

/// The parts of `polygon` inside `area`, as outer rings (none where they do not meet).
pub fn intersection(polygon: &[P2], area: &[P2]) -> Vec<Vec<P2>> {
    use i_overlay::core::{fill_rule::FillRule, overlay_rule::OverlayRule};
    use i_overlay::float::single::SingleFloatOverlay;
    polygon
        .to_vec()
        .overlay(&area.to_vec(), OverlayRule::Intersect, FillRule::NonZero)
        .into_iter()
        .filter_map(|shape| shape.into_iter().next())
        .filter(|ring| ring.len() >= 3)
        .collect()
}

/// The outer rings of the union of `polygons`: overlapping or touching ones become one, holes
/// of the union dropped.
pub fn union_outers(polygons: &[Vec<P2>]) -> Vec<Vec<P2>> {
    use i_overlay::core::{fill_rule::FillRule, overlay_rule::OverlayRule};
    use i_overlay::float::single::SingleFloatOverlay;
    let none: Vec<Vec<P2>> = Vec::new();
    polygons
        .overlay(&none, OverlayRule::Subject, FillRule::NonZero)
        .into_iter()
        .filter_map(|shape| shape.into_iter().next())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: [P2; 4] = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];

    #[test]
    fn polygons_are_clipped_to_a_box() {
        let square = [[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]];
        assert_eq!(clip_to_box(&square, [-10.0, -10.0], [10.0, 10.0]), square);
        let half = clip_to_box(&square, [0.0, -10.0], [10.0, 10.0]);
        assert!(half.iter().all(|p| p[0] >= 0.0), "{half:?}");
        assert!(
            (signed_area_m2(&half).abs() - 50.0).abs() < 1e-9,
            "{half:?}"
        );
        assert!(clip_to_box(&square, [20.0, 20.0], [30.0, 30.0]).is_empty());
    }

    #[test]
    fn point_in_square() {
        assert!(point_in_polygon([1.0, 1.0], &SQUARE));
        assert!(!point_in_polygon([3.0, 1.0], &SQUARE));
        assert!(!point_in_polygon([1.0, -0.1], &SQUARE));
    }

    #[test]
    fn segment_distances() {
        // Crossing segments.
        assert_eq!(
            segment_segment_dist_m([0.0, 0.0], [2.0, 2.0], [0.0, 2.0], [2.0, 0.0]),
            0.0
        );
        // Parallel, 1 m apart.
        let d = segment_segment_dist_m([0.0, 0.0], [2.0, 0.0], [0.0, 1.0], [2.0, 1.0]);
        assert!((d - 1.0).abs() < 1e-12);
        // Segment passing 0.5 m beside the square's right edge.
        let d = segment_polygon_dist_m([2.5, -1.0], [2.5, 3.0], &SQUARE, 0.0);
        assert!((d - 0.5).abs() < 1e-12);
        // Segment through the square without a vertex inside it.
        assert_eq!(
            segment_polygon_dist_m([-1.0, 1.0], [3.0, 1.0], &SQUARE, 0.0),
            0.0
        );
        // Degenerate (point) segment inside.
        assert_eq!(
            segment_polygon_dist_m([1.0, 1.0], [1.0, 1.0], &SQUARE, 0.0),
            0.0
        );
    }

    /// Random rings: corners at random angles and radii around the origin (simple, star-shaped)
    /// or in random order (crossing), 3 to 60 corners.
    fn random_rings(seed: u64) -> Vec<Vec<P2>> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..400)
            .map(|k| {
                let n = rng.random_range(3..60);
                let mut angles: Vec<f64> = (0..n)
                    .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
                    .collect();
                if k % 2 == 0 {
                    angles.sort_by(f64::total_cmp);
                }
                angles
                    .iter()
                    .map(|&a| {
                        let r = rng.random_range(1.0..30.0);
                        [r * a.cos() + 100.0, r * a.sin() - 50.0]
                    })
                    .collect()
            })
            .collect()
    }

    /// What `first_self_crossing` replaces: every pair of edges, in order.
    fn first_crossing_pairwise(ring: &[P2]) -> Option<(usize, usize)> {
        let n = ring.len();
        (0..n)
            .flat_map(|i| (i + 2..n).map(move |j| (i, j)))
            .filter(|&(i, j)| !(i == 0 && j == n - 1))
            .find(|&(i, j)| segments_cross(ring[i], ring[(i + 1) % n], ring[j], ring[(j + 1) % n]))
    }

    /// What `edge_aligned_rectangle_short_side_m` replaces: every corner on every edge.
    fn short_side_pairwise(ring: &[P2]) -> f64 {
        let n = ring.len();
        (0..n)
            .filter_map(|i| {
                let (a, b) = (ring[i], ring[(i + 1) % n]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let len = dx.hypot(dy);
                (len > 1e-9).then(|| (dx / len, dy / len))
            })
            .map(|(ux, uy)| {
                let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
                for p in ring {
                    let (u, v) = (p[0] * ux + p[1] * uy, -p[0] * uy + p[1] * ux);
                    lo = [lo[0].min(u), lo[1].min(v)];
                    hi = [hi[0].max(u), hi[1].max(v)];
                }
                let (w, d) = (hi[0] - lo[0], hi[1] - lo[1]);
                (w * d, w.min(d))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or(0.0, |(_, side)| side)
    }

    #[test]
    fn self_crossings_match_the_pairwise_scan() {
        let rings = random_rings(1);
        let crossing = rings
            .iter()
            .filter(|r| first_crossing_pairwise(r).is_some())
            .count();
        assert!(
            crossing > 100 && crossing < 300,
            "{crossing} of 400 cross: both kinds tested"
        );
        for ring in &rings {
            assert_eq!(
                first_self_crossing(ring),
                first_crossing_pairwise(ring),
                "{ring:?}"
            );
        }
        // A square's diagonal bow tie crosses at edges 0 and 2.
        let bow = [[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]];
        assert_eq!(first_self_crossing(&bow), Some((0, 2)));
        assert_eq!(first_self_crossing(&SQUARE), None);
    }

    #[test]
    fn the_edge_aligned_rectangle_matches_every_corner_on_every_edge() {
        for ring in random_rings(2) {
            let (got, want) = (
                edge_aligned_rectangle_short_side_m(&ring),
                short_side_pairwise(&ring),
            );
            assert!(
                (got - want).abs() <= 1e-12 * want.max(1.0),
                "{got} vs {want}: {ring:?}"
            );
        }
        assert_eq!(edge_aligned_rectangle_short_side_m(&SQUARE), 2.0);
        // A 10 x 2 rectangle turned by 30 degrees, with a notch: its short side is 2.
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let notched = [[0.0, 0.0], [10.0, 0.0], [10.0, 2.0], [5.0, 1.0], [0.0, 2.0]]
            .map(|[x, y]| [c * x - s * y, s * x + c * y]);
        assert!((edge_aligned_rectangle_short_side_m(&notched) - 2.0).abs() < 1e-9);
        assert_eq!(edge_aligned_rectangle_short_side_m(&[[1.0, 1.0]; 3]), 0.0);
    }

    #[test]
    fn hulls_are_counterclockwise_and_hold_every_point() {
        for ring in random_rings(3) {
            let hull = convex_hull(&ring);
            let h = hull.len();
            for k in 0..h {
                let (a, b) = (hull[k], hull[(k + 1) % h]);
                for &p in &ring {
                    assert!(
                        cross(sub(b, a), sub(p, a)) >= -1e-9,
                        "{p:?} right of hull edge {k}"
                    );
                }
            }
        }
        assert_eq!(convex_hull(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]).len(), 2);
    }

    #[test]
    fn interior_points_are_inside() {
        for ring in random_rings(4)
            .iter()
            .filter(|r| first_crossing_pairwise(r).is_none())
        {
            assert!(point_in_polygon(interior_point(ring), ring), "{ring:?}");
        }
        // A U whose centroid lies in the gap.
        let u = [
            [0.0, 0.0],
            [9.0, 0.0],
            [9.0, 9.0],
            [8.0, 9.0],
            [8.0, 1.0],
            [1.0, 1.0],
            [1.0, 9.0],
            [0.0, 9.0],
        ];
        assert!(!point_in_polygon([4.5, 4.5], &u));
        assert!(point_in_polygon(interior_point(&u), &u));
    }
}
