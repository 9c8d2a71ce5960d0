//! Buildings as extruded polygons, inflated by a safety margin: the [`Validity`] of a site.
//!
//! The inflated obstacle of a prism is the closed set of points within `margin_m`
//! horizontally of its footprint (rounded corners) with `-margin_m <= z <= height_m + margin_m`.
//! Segment checks are exact up to floating-point rounding, not sampled: the segment is clipped
//! to the inflated z slab, and the planar distance from the clipped piece to the footprint is
//! compared with the margin. Inflated bounding boxes prefilter the prisms.

use super::geom::{P2, segment_polygon_dist_m};
use super::{Bounds, PlanError, Validity};
use crate::math::Vec3;

/// A building: a simple polygon footprint extruded from the ground (z = 0) to `height_m`.
#[derive(Debug, Clone, PartialEq)]
pub struct Prism {
    /// Footprint vertices (x East, y North), m, in either winding; at least three.
    pub footprint_m: Vec<[f64; 2]>,
    /// Roof height above the ground, m.
    pub height_m: f64,
}

/// Inflated axis-aligned box of one prism, the cheap prefilter.
#[derive(Debug, Clone, Copy)]
struct InflatedBox {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl InflatedBox {
    fn of(prism: &Prism, margin_m: f64) -> Self {
        let mut lo = [f64::INFINITY, f64::INFINITY, -margin_m];
        let mut hi = [
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
            prism.height_m + margin_m,
        ];
        for v in &prism.footprint_m {
            for i in 0..2 {
                lo[i] = lo[i].min(v[i] - margin_m);
                hi[i] = hi[i].max(v[i] + margin_m);
            }
        }
        Self { lo, hi }
    }

    fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.lo[i] && p[i] <= self.hi[i])
    }

    fn overlaps_segment_box(&self, a: &Vec3, b: &Vec3) -> bool {
        (0..3).all(|i| a[i].min(b[i]) <= self.hi[i] && a[i].max(b[i]) >= self.lo[i])
    }
}

/// Buildings inflated by a safety margin inside a planning box.
#[derive(Debug, Clone)]
pub struct PrismWorld {
    prisms: Vec<Prism>,
    boxes: Vec<InflatedBox>,
    margin_m: f64,
    bounds: Bounds,
}

impl PrismWorld {
    /// World of `prisms` inflated by `margin_m` (>= 0), planned inside `bounds`.
    /// `Err` for a malformed prism, margin or box, so the checks never see NaN.
    pub fn new(prisms: Vec<Prism>, margin_m: f64, bounds: Bounds) -> Result<Self, PlanError> {
        if !(margin_m.is_finite() && margin_m >= 0.0) {
            return Err(PlanError::InvalidWorld(format!(
                "margin_m must be finite and >= 0, got {margin_m}"
            )));
        }
        if !bounds.is_well_formed() {
            return Err(PlanError::InvalidBounds);
        }
        for (i, p) in prisms.iter().enumerate() {
            validate_prism(p)
                .map_err(|why| PlanError::InvalidWorld(format!("prism {i}: {why}")))?;
        }
        let boxes = prisms
            .iter()
            .map(|p| InflatedBox::of(p, margin_m))
            .collect();
        Ok(Self {
            prisms,
            boxes,
            margin_m,
            bounds,
        })
    }

    /// The (uninflated) prisms.
    pub fn prisms(&self) -> &[Prism] {
        &self.prisms
    }

    /// Safety margin, m.
    pub fn margin_m(&self) -> f64 {
        self.margin_m
    }

    /// Whether the point lies in prism `k`'s inflated obstacle.
    fn point_hits(&self, k: usize, p: &Vec3) -> bool {
        if !self.boxes[k].contains(p) {
            return false;
        }
        let q = [p.x, p.y];
        segment_polygon_dist_m(q, q, &self.prisms[k].footprint_m, self.margin_m) <= self.margin_m
    }

    /// Whether segment `a`-`b` touches prism `k`'s inflated obstacle (exact).
    fn segment_hits(&self, k: usize, a: &Vec3, b: &Vec3) -> bool {
        let bx = &self.boxes[k];
        if !bx.overlaps_segment_box(a, b) {
            return false;
        }
        let Some((t0, t1)) = clip_to_slab(a.z, b.z, bx.lo[2], bx.hi[2]) else {
            return false;
        };
        let p0 = lerp_xy(a, b, t0);
        let p1 = lerp_xy(a, b, t1);
        let piece_in_box =
            (0..2).all(|i| p0[i].min(p1[i]) <= bx.hi[i] && p0[i].max(p1[i]) >= bx.lo[i]);
        piece_in_box
            && segment_polygon_dist_m(p0, p1, &self.prisms[k].footprint_m, self.margin_m)
                <= self.margin_m
    }
}

fn validate_prism(p: &Prism) -> Result<(), &'static str> {
    if p.footprint_m.len() < 3 {
        return Err("footprint needs at least three vertices");
    }
    if !p.footprint_m.iter().flatten().all(|c| c.is_finite()) {
        return Err("footprint coordinates must be finite");
    }
    if !(p.height_m.is_finite() && p.height_m >= 0.0) {
        return Err("height_m must be finite and >= 0");
    }
    Ok(())
}

/// Parameter interval `[t0, t1]` within `[0, 1]` where `z(t) = za + t (zb - za)` lies in
/// `[lo, hi]`, padded by a hair so rounding cannot shave the contact off.
fn clip_to_slab(za: f64, zb: f64, lo: f64, hi: f64) -> Option<(f64, f64)> {
    const PAD: f64 = 1e-12;
    let dz = zb - za;
    if dz == 0.0 {
        return (za >= lo && za <= hi).then_some((0.0, 1.0));
    }
    let (ta, tb) = ((lo - za) / dz, (hi - za) / dz);
    let t0 = (ta.min(tb) - PAD).max(0.0);
    let t1 = (ta.max(tb) + PAD).min(1.0);
    (t0 <= t1).then_some((t0, t1))
}

fn lerp_xy(a: &Vec3, b: &Vec3, t: f64) -> P2 {
    [a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)]
}

impl Validity for PrismWorld {
    fn bounds(&self) -> Bounds {
        self.bounds
    }

    fn point_valid(&self, p: &Vec3) -> bool {
        self.bounds.contains(p) && !(0..self.prisms.len()).any(|k| self.point_hits(k, p))
    }

    /// Exact: the box is convex, so in-bounds endpoints keep the whole segment inside.
    fn segment_valid(&self, a: &Vec3, b: &Vec3) -> bool {
        self.bounds.contains(a)
            && self.bounds.contains(b)
            && !(0..self.prisms.len()).any(|k| self.segment_hits(k, a, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A 10 m x 10 m, 20 m tall block at the origin, 2 m margin, in a 60 m box.
    fn block_world() -> PrismWorld {
        let block = Prism {
            footprint_m: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]],
            height_m: 20.0,
        };
        let bounds =
            Bounds::new(Vec3::new(-30.0, -30.0, 0.0), Vec3::new(30.0, 30.0, 40.0)).unwrap();
        PrismWorld::new(vec![block], 2.0, bounds).unwrap()
    }

    #[test]
    fn margin_is_respected_beside_walls_and_corners() {
        let w = block_world();
        assert!(!w.point_valid(&Vec3::new(5.0, 5.0, 5.0)), "inside");
        assert!(
            !w.point_valid(&Vec3::new(11.9, 5.0, 5.0)),
            "1.9 m from the east wall"
        );
        assert!(
            w.point_valid(&Vec3::new(12.1, 5.0, 5.0)),
            "2.1 m from the east wall"
        );
        assert!(!w.point_valid(&Vec3::new(5.0, -1.9, 5.0)), "1.9 m south");
        // Corners are rounded: 1.5 m off both walls is 2.12 m from the corner.
        assert!(w.point_valid(&Vec3::new(11.5, 11.5, 5.0)));
        assert!(!w.point_valid(&Vec3::new(11.3, 11.3, 5.0)));
    }

    #[test]
    fn points_above_roof_plus_margin_are_valid() {
        let w = block_world();
        assert!(w.point_valid(&Vec3::new(5.0, 5.0, 22.1)));
        assert!(!w.point_valid(&Vec3::new(5.0, 5.0, 21.9)));
        assert!(
            !w.point_valid(&Vec3::new(11.0, 5.0, 21.9)),
            "beside the roof edge, within margin"
        );
        assert!(w.point_valid(&Vec3::new(11.0, 5.0, 22.1)));
    }

    #[test]
    fn points_outside_bounds_are_invalid() {
        let w = block_world();
        assert!(!w.point_valid(&Vec3::new(31.0, 0.0, 5.0)));
        assert!(!w.point_valid(&Vec3::new(-20.0, 0.0, -0.1)));
        assert!(!w.point_valid(&Vec3::new(f64::NAN, 0.0, 5.0)));
        assert!(!w.segment_valid(&Vec3::new(-20.0, -20.0, 5.0), &Vec3::new(-20.0, -31.0, 5.0)));
    }

    #[test]
    fn segment_through_prism_is_invalid() {
        let w = block_world();
        let (a, b) = (Vec3::new(-5.0, 5.0, 5.0), Vec3::new(15.0, 5.0, 5.0));
        assert!(w.point_valid(&a) && w.point_valid(&b));
        assert!(!w.segment_valid(&a, &b));
        // Diagonal through, and a descent that clips the inflated roof edge.
        assert!(!w.segment_valid(&Vec3::new(-5.0, -5.0, 10.0), &Vec3::new(15.0, 15.0, 12.0)));
        assert!(!w.segment_valid(&Vec3::new(-3.0, 5.0, 21.0), &Vec3::new(13.0, 5.0, 25.0)));
    }

    #[test]
    fn segment_beside_within_margin_is_invalid() {
        let w = block_world();
        assert!(!w.segment_valid(&Vec3::new(11.5, -5.0, 5.0), &Vec3::new(11.5, 15.0, 5.0)));
        assert!(w.segment_valid(&Vec3::new(12.5, -5.0, 5.0), &Vec3::new(12.5, 15.0, 5.0)));
        // Vertical segment 1 m from the wall, and a vertical one clear of it.
        assert!(!w.segment_valid(&Vec3::new(11.0, 5.0, 30.0), &Vec3::new(11.0, 5.0, 1.0)));
        assert!(w.segment_valid(&Vec3::new(13.0, 5.0, 30.0), &Vec3::new(13.0, 5.0, 1.0)));
        // Over the roof with clearance.
        assert!(w.segment_valid(&Vec3::new(-5.0, 5.0, 23.0), &Vec3::new(15.0, 5.0, 23.0)));
    }

    #[test]
    fn concave_footprint_notch_is_free() {
        // U shape opening north; the notch is 8 m wide, so with a 2 m margin 4 m stay free.
        let u = Prism {
            footprint_m: vec![
                [0.0, 0.0],
                [20.0, 0.0],
                [20.0, 20.0],
                [14.0, 20.0],
                [14.0, 5.0],
                [6.0, 5.0],
                [6.0, 20.0],
                [0.0, 20.0],
            ],
            height_m: 10.0,
        };
        let bounds =
            Bounds::new(Vec3::new(-10.0, -10.0, 0.0), Vec3::new(30.0, 40.0, 30.0)).unwrap();
        let w = PrismWorld::new(vec![u], 2.0, bounds).unwrap();
        assert!(w.point_valid(&Vec3::new(10.0, 10.0, 5.0)));
        assert!(w.segment_valid(&Vec3::new(10.0, 8.0, 5.0), &Vec3::new(10.0, 35.0, 5.0)));
        assert!(!w.segment_valid(&Vec3::new(7.5, 8.0, 5.0), &Vec3::new(7.5, 35.0, 5.0)));
    }

    #[test]
    fn malformed_worlds_are_rejected() {
        let b = Bounds::new(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)).unwrap();
        let tri = Prism {
            footprint_m: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
            height_m: 1.0,
        };
        assert!(PrismWorld::new(vec![tri.clone()], -1.0, b).is_err());
        assert!(PrismWorld::new(vec![tri.clone()], f64::NAN, b).is_err());
        let line = Prism {
            footprint_m: vec![[0.0, 0.0], [1.0, 0.0]],
            height_m: 1.0,
        };
        assert!(PrismWorld::new(vec![line], 1.0, b).is_err());
        let nan = Prism {
            height_m: f64::NAN,
            ..tri
        };
        assert!(PrismWorld::new(vec![nan], 1.0, b).is_err());
        assert!(Bounds::new(Vec3::new(1.0, 0.0, 0.0), Vec3::zeros()).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]
        /// Conservative: a segment with any invalid point on it (dense check) is never valid.
        #[test]
        fn segment_check_never_misses_a_dense_collision(
            ax in -25.0..25.0f64, ay in -25.0..25.0f64, az in 0.0..35.0f64,
            bx in -25.0..25.0f64, by in -25.0..25.0f64, bz in 0.0..35.0f64,
        ) {
            let w = block_world();
            let (a, b) = (Vec3::new(ax, ay, az), Vec3::new(bx, by, bz));
            let dense_hit = (0..=2000).any(|i| !w.point_valid(&a.lerp(&b, f64::from(i) / 2000.0)));
            if dense_hit {
                prop_assert!(!w.segment_valid(&a, &b));
            }
        }
    }
}
