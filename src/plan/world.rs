//! Buildings inflated by a safety margin: the [`Validity`] of a site. The tests themselves are
//! [`crate::geometry`]'s (exact, not sampled); this adds the planning box and keeps each
//! prism's inflated box as a prefilter.

use super::{Bounds, PlanError, Validity};
use crate::geometry::{Aabb, Prism};
use crate::math::Vec3;

/// Buildings inflated by a safety margin inside a planning box.
#[derive(Debug, Clone)]
pub struct PrismWorld {
    prisms: Vec<Prism>,
    boxes: Vec<Aabb>,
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
            p.validate()
                .map_err(|why| PlanError::InvalidWorld(format!("prism {i}: {why}")))?;
        }
        let boxes = prisms.iter().map(|p| p.inflated_box(margin_m)).collect();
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
        self.prisms[k].point_within(p, self.margin_m, &self.boxes[k])
    }

    /// Whether segment `a`-`b` touches prism `k`'s inflated obstacle (exact).
    fn segment_hits(&self, k: usize, a: &Vec3, b: &Vec3) -> bool {
        self.prisms[k].segment_within(a, b, self.margin_m, &self.boxes[k])
    }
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
