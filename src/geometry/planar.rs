//! Planar tests on footprint polygons (x East, y North, metres): point in polygon and exact
//! distances between points, segments and polygons.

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
fn segments_cross(a: P2, b: P2, c: P2, d: P2) -> bool {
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

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: [P2; 4] = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];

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
}
