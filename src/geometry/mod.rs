//! Buildings as geometry: a footprint polygon extruded from the ground ([`Prism`]), and exact
//! tests of points and straight segments against it, optionally inflated by a margin. One
//! implementation serves route validation (margin 0: does a leg enter a building?), the
//! planner (a safety margin) and the CFD mesh writer. Depends on [`crate::math`] only.
//!
//! The inflated obstacle of a prism is the closed set of points within `margin_m`
//! horizontally of its footprint (rounded corners) with `-margin_m <= z <= height_m +
//! margin_m`. Segment tests are exact up to floating-point rounding, not sampled: the segment
//! is clipped to the inflated z slab, and the planar distance from the clipped piece to the
//! footprint is compared with the margin. With margin 0 the obstacle is the closed prism, so a
//! leg that touches a wall or a roof edge counts as entering it.

pub mod planar;

use crate::math::Vec3;
use planar::{P2, segment_polygon_dist_m};

/// A building: a simple polygon footprint extruded from the ground (z = 0) to `height_m`.
#[derive(Debug, Clone, PartialEq)]
pub struct Prism {
    /// Footprint vertices `[east_m, north_m]` in either winding, not repeating the first at
    /// the end; at least three.
    pub footprint_m: Vec<[f64; 2]>,
    /// Roof height above the ground, m.
    pub height_m: f64,
}

/// An axis-aligned box, m: the cheap prefilter of the exact tests.
#[derive(Debug, Clone, Copy)]
pub struct Aabb {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl Aabb {
    fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.lo[i] && p[i] <= self.hi[i])
    }

    fn overlaps_segment_box(&self, a: &Vec3, b: &Vec3) -> bool {
        (0..3).all(|i| a[i].min(b[i]) <= self.hi[i] && a[i].max(b[i]) >= self.lo[i])
    }
}

impl Prism {
    /// Why the prism cannot be tested (too few vertices, a NaN), if it cannot.
    pub fn validate(&self) -> Result<(), &'static str> {
        if self.footprint_m.len() < 3 {
            return Err("footprint needs at least three vertices");
        }
        if !self.footprint_m.iter().flatten().all(|c| c.is_finite()) {
            return Err("footprint coordinates must be finite");
        }
        if !(self.height_m.is_finite() && self.height_m >= 0.0) {
            return Err("height_m must be finite and >= 0");
        }
        Ok(())
    }

    /// The box around the prism inflated by `margin_m`.
    pub fn inflated_box(&self, margin_m: f64) -> Aabb {
        let mut lo = [f64::INFINITY, f64::INFINITY, -margin_m];
        let mut hi = [
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
            self.height_m + margin_m,
        ];
        for v in &self.footprint_m {
            for i in 0..2 {
                lo[i] = lo[i].min(v[i] - margin_m);
                hi[i] = hi[i].max(v[i] + margin_m);
            }
        }
        Aabb { lo, hi }
    }

    /// Whether `p` lies in the prism inflated by `margin_m`; `bx` is its
    /// [`Prism::inflated_box`] for that margin (callers testing often keep it).
    pub fn point_within(&self, p: &Vec3, margin_m: f64, bx: &Aabb) -> bool {
        if !bx.contains(p) {
            return false;
        }
        let q = [p.x, p.y];
        segment_polygon_dist_m(q, q, &self.footprint_m, margin_m) <= margin_m
    }

    /// Whether the segment `a`-`b` touches the prism inflated by `margin_m` (exact); `bx` as
    /// in [`Prism::point_within`].
    pub fn segment_within(&self, a: &Vec3, b: &Vec3, margin_m: f64, bx: &Aabb) -> bool {
        if !bx.overlaps_segment_box(a, b) {
            return false;
        }
        let Some((t0, t1)) = clip_to_slab(a.z, b.z, bx.lo[2], bx.hi[2]) else {
            return false;
        };
        let (p0, p1) = (lerp_xy(a, b, t0), lerp_xy(a, b, t1));
        let piece_in_box =
            (0..2).all(|i| p0[i].min(p1[i]) <= bx.hi[i] && p0[i].max(p1[i]) >= bx.lo[i]);
        piece_in_box && segment_polygon_dist_m(p0, p1, &self.footprint_m, margin_m) <= margin_m
    }

    /// Whether a point is inside the prism or on its surface.
    pub fn contains(&self, p: &Vec3) -> bool {
        self.point_within(p, 0.0, &self.inflated_box(0.0))
    }

    /// Whether the straight segment enters or touches the prism (exact).
    pub fn intersects_segment(&self, a: &Vec3, b: &Vec3) -> bool {
        self.segment_within(a, b, 0.0, &self.inflated_box(0.0))
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_building_blocks_segments_through_it_only() {
        let b = Prism {
            footprint_m: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]],
            height_m: 20.0,
        };
        assert!(b.contains(&Vec3::new(5.0, 5.0, 10.0)));
        assert!(!b.contains(&Vec3::new(5.0, 5.0, 25.0)));
        assert!(!b.contains(&Vec3::new(5.0, 5.0, -0.1)), "below the ground");
        assert!(b.contains(&Vec3::new(10.0, 5.0, 20.0)), "on the roof edge");
        assert!(b.intersects_segment(&Vec3::new(-5.0, 5.0, 10.0), &Vec3::new(15.0, 5.0, 10.0)));
        assert!(!b.intersects_segment(&Vec3::new(-5.0, 5.0, 30.0), &Vec3::new(15.0, 5.0, 30.0)));
        assert!(!b.intersects_segment(&Vec3::new(-5.0, 12.0, 10.0), &Vec3::new(15.0, 12.0, 10.0)));
        // Grazing a wall 1 mm away misses; along the wall touches.
        assert!(!b.intersects_segment(
            &Vec3::new(-5.0, 10.001, 10.0),
            &Vec3::new(15.0, 10.001, 10.0)
        ));
        assert!(b.intersects_segment(&Vec3::new(-5.0, 10.0, 10.0), &Vec3::new(15.0, 10.0, 10.0)));
    }

    /// The exact test never misses what a 1 cm sampling of the segment finds inside the
    /// building, on an L-shaped building (whose notch is inside its box) and seeded random
    /// segments, vertical ones included; it may add only segments that graze the surface
    /// between two samples.
    #[test]
    fn the_exact_test_agrees_with_a_fine_sampling() {
        use rand::{RngExt, SeedableRng};
        let b = Prism {
            footprint_m: vec![
                [0.0, 0.0],
                [20.0, 0.0],
                [20.0, 8.0],
                [8.0, 8.0],
                [8.0, 20.0],
                [0.0, 20.0],
            ],
            height_m: 15.0,
        };
        // Length of the segment inside the building, m, from 1 cm samples.
        let inside_m = |a: &Vec3, c: &Vec3| {
            let n = ((c - a).norm() / 0.01).ceil().max(1.0) as usize;
            let inside = (0..=n)
                .filter(|&i| b.contains(&(a + (c - a) * (i as f64 / n as f64))))
                .count();
            inside as f64 * (c - a).norm() / n as f64
        };
        // Through the notch: inside the box, outside the footprint.
        let (a, c) = (Vec3::new(12.0, 25.0, 5.0), Vec3::new(25.0, 12.0, 5.0));
        assert!(!b.intersects_segment(&a, &c) && inside_m(&a, &c) == 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let point = |rng: &mut rand_chacha::ChaCha8Rng| {
            Vec3::new(
                rng.random::<f64>() * 40.0 - 10.0,
                rng.random::<f64>() * 40.0 - 10.0,
                rng.random::<f64>() * 25.0,
            )
        };
        let (mut hits, mut grazes) = (0, 0);
        for k in 0..1000 {
            let a = point(&mut rng);
            let mut c = point(&mut rng);
            if k % 10 == 0 {
                (c.x, c.y) = (a.x, a.y);
            }
            let (hit, inside) = (b.intersects_segment(&a, &c), inside_m(&a, &c));
            assert!(hit || inside == 0.0, "{a} -> {c}: missed {inside} m inside");
            hits += hit as usize;
            grazes += (hit && inside == 0.0) as usize;
        }
        assert!(hits > 100 && hits < 900, "{hits} of 1000 segments hit");
        assert!(grazes <= 5, "{grazes} hits with no sample inside");
        // Far away and long: the box prefilter answers.
        assert!(!b.intersects_segment(&Vec3::new(1e5, 0.0, 5.0), &Vec3::new(2e5, 0.0, 5.0)));
    }

    #[test]
    fn malformed_prisms_say_why() {
        let tri = Prism {
            footprint_m: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
            height_m: 1.0,
        };
        assert_eq!(tri.validate(), Ok(()));
        let line = Prism {
            footprint_m: vec![[0.0, 0.0], [1.0, 0.0]],
            ..tri.clone()
        };
        assert!(line.validate().unwrap_err().contains("three vertices"));
        let nan = Prism {
            height_m: f64::NAN,
            ..tri
        };
        assert!(nan.validate().unwrap_err().contains("height_m"));
    }
}
