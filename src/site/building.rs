use crate::math::Vec3;

/// A building: a simple polygon footprint (ENU m, counter-clockwise or clockwise) extruded from
/// the ground to `height_m`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Building {
    /// Footprint vertices `[east_m, north_m]`, not repeating the first at the end.
    pub footprint_m: Vec<[f64; 2]>,
    /// Roof height above ground, m.
    pub height_m: f64,
}

impl Building {
    /// Whether a point is inside the footprint (even-odd rule) and below the roof.
    pub fn contains(&self, p: &Vec3) -> bool {
        p.z <= self.height_m && p.z >= 0.0 && point_in_polygon(p.x, p.y, &self.footprint_m)
    }

    /// Whether the straight segment enters the building: the part of it inside the building's
    /// bounding box is sampled every 0.25 m, which is finer than any wall a route can slip
    /// between at the grids' resolutions. Segments that miss the box cost a few comparisons,
    /// so a long route over a city is checked in microseconds per building, not per metre.
    pub fn intersects_segment(&self, a: &Vec3, b: &Vec3) -> bool {
        let Some((t0, t1)) = self.clip_to_box(a, b) else {
            return false;
        };
        let (p0, p1) = (a + (b - a) * t0, a + (b - a) * t1);
        let n = ((p1 - p0).norm() / 0.25).ceil().max(1.0) as usize;
        (0..=n).any(|i| self.contains(&(p0 + (p1 - p0) * (i as f64 / n as f64))))
    }

    /// The parameter interval `[t0, t1]` of `a + t (b - a)` inside the bounding box of the
    /// footprint from the ground to the roof (slab clipping), or `None` when it misses it.
    fn clip_to_box(&self, a: &Vec3, b: &Vec3) -> Option<(f64, f64)> {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for v in &self.footprint_m {
            for k in 0..2 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        let slabs = [
            (a.x, b.x, lo[0], hi[0]),
            (a.y, b.y, lo[1], hi[1]),
            (a.z, b.z, 0.0, self.height_m),
        ];
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (from, to, min, max) in slabs {
            let d = to - from;
            if d.abs() < 1e-12 {
                if from < min || from > max {
                    return None;
                }
                continue;
            }
            let (ta, tb) = ((min - from) / d, (max - from) / d);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1))
    }
}

fn point_in_polygon(x: f64, y: f64, poly: &[[f64; 2]]) -> bool {
    let mut inside = false;
    let mut j = poly.len().wrapping_sub(1);
    for i in 0..poly.len() {
        let ([xi, yi], [xj, yj]) = (poly[i], poly[j]);
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_building_blocks_segments_through_it_only() {
        let b = Building {
            footprint_m: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]],
            height_m: 20.0,
        };
        assert!(b.contains(&Vec3::new(5.0, 5.0, 10.0)));
        assert!(!b.contains(&Vec3::new(5.0, 5.0, 25.0)));
        assert!(b.intersects_segment(&Vec3::new(-5.0, 5.0, 10.0), &Vec3::new(15.0, 5.0, 10.0)));
        assert!(!b.intersects_segment(&Vec3::new(-5.0, 5.0, 30.0), &Vec3::new(15.0, 5.0, 30.0)));
        assert!(!b.intersects_segment(&Vec3::new(-5.0, 12.0, 10.0), &Vec3::new(15.0, 12.0, 10.0)));
    }

    /// The box clipping answers as a 1 cm sampling of the whole segment does, on an L-shaped
    /// building (whose notch is inside its box) and seeded random segments, vertical ones
    /// included; they may differ only on segments that graze the building for less than the
    /// 0.25 m step.
    #[test]
    fn clipped_sampling_agrees_with_a_fine_sampling_of_the_whole_segment() {
        use rand::{RngExt, SeedableRng};
        let b = Building {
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
        let mut hits = 0;
        for k in 0..1000 {
            let a = point(&mut rng);
            let mut c = point(&mut rng);
            if k % 10 == 0 {
                (c.x, c.y) = (a.x, a.y);
            }
            let (hit, inside) = (b.intersects_segment(&a, &c), inside_m(&a, &c));
            assert!(
                hit == (inside > 0.0) || inside < 0.25,
                "{a} -> {c}: hit {hit}, {inside} m inside"
            );
            hits += hit as usize;
        }
        assert!(hits > 100 && hits < 900, "{hits} of 1000 segments hit");
        // Far away and long: no sample is taken at all.
        assert!(!b.intersects_segment(&Vec3::new(1e5, 0.0, 5.0), &Vec3::new(2e5, 0.0, 5.0)));
    }
}
