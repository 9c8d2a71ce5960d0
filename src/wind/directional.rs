use super::{InletCondition, VectorGrid, WindField};
use crate::math::{Vec3, wrap_deg_360};

/// Invalid set of per-direction fields.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DirectionalFieldError {
    #[error("need at least 2 inlet directions to interpolate between, got {count}")]
    TooFewDirections { count: usize },
    #[error("{directions} directions but {grids} grids")]
    CountMismatch { directions: usize, grids: usize },
    #[error(
        "inlet directions must be strictly increasing within [0, 360): {at_deg} after {prev_deg}"
    )]
    NotSorted { prev_deg: f64, at_deg: f64 },
    #[error("grid {index} has dimensions {dims:?}, the first has {first:?}")]
    ShapeMismatch {
        index: usize,
        dims: [usize; 3],
        first: [usize; 3],
    },
    #[error("reference inlet speed {speed_mps} m/s must be finite and > 0")]
    BadReferenceSpeed { speed_mps: f64 },
}

/// CFD wind fields of one site, one grid per inlet direction, all at one reference inlet speed.
///
/// The wind for an arbitrary inlet is the linear blend of the two neighbouring direction fields
/// (wrapping at 360 degrees), scaled by `inlet speed / reference speed` (valid for the
/// Reynolds-independent RANS solutions these fields are).
#[derive(Debug, Clone)]
pub struct DirectionalField {
    directions_from_deg: Vec<f64>,
    grids: Vec<VectorGrid>,
    reference_speed_mps: f64,
}

impl DirectionalField {
    /// Validates count, order and shapes. `directions_from_deg` are compass "from" bearings.
    pub fn new(
        directions_from_deg: Vec<f64>,
        grids: Vec<VectorGrid>,
        reference_speed_mps: f64,
    ) -> Result<Self, DirectionalFieldError> {
        if directions_from_deg.len() < 2 {
            return Err(DirectionalFieldError::TooFewDirections {
                count: directions_from_deg.len(),
            });
        }
        if directions_from_deg.len() != grids.len() {
            return Err(DirectionalFieldError::CountMismatch {
                directions: directions_from_deg.len(),
                grids: grids.len(),
            });
        }
        let mut prev = -f64::MIN_POSITIVE;
        for &d in &directions_from_deg {
            if !(d > prev && (0.0..360.0).contains(&d)) {
                return Err(DirectionalFieldError::NotSorted {
                    prev_deg: prev,
                    at_deg: d,
                });
            }
            prev = d;
        }
        let first = grids[0].dims();
        if let Some((index, g)) = grids.iter().enumerate().find(|(_, g)| g.dims() != first) {
            return Err(DirectionalFieldError::ShapeMismatch {
                index,
                dims: g.dims(),
                first,
            });
        }
        if !(reference_speed_mps.is_finite() && reference_speed_mps > 0.0) {
            return Err(DirectionalFieldError::BadReferenceSpeed {
                speed_mps: reference_speed_mps,
            });
        }
        Ok(Self {
            directions_from_deg,
            grids,
            reference_speed_mps,
        })
    }

    /// Inlet "from" bearings, ascending, degrees.
    pub fn directions_from_deg(&self) -> &[f64] {
        &self.directions_from_deg
    }

    /// Inlet speed the fields were computed for, m/s.
    pub fn reference_speed_mps(&self) -> f64 {
        self.reference_speed_mps
    }

    /// The per-direction grids, in the order of [`Self::directions_from_deg`].
    pub fn grids(&self) -> &[VectorGrid] {
        &self.grids
    }

    /// Horizontal extent shared by all grids: (min corner, max corner), ENU m.
    pub fn bounds_m(&self) -> (Vec3, Vec3) {
        (self.grids[0].min_corner_m(), self.grids[0].max_corner_m())
    }

    /// The field realised for one inlet condition.
    pub fn at_inlet(&self, inlet: InletCondition) -> BlendedField<'_> {
        let d = wrap_deg_360(inlet.direction_from_deg);
        let n = self.directions_from_deg.len();
        // Index of the last direction <= d, wrapping below the first one.
        let upper = self.directions_from_deg.partition_point(|&x| x <= d);
        let (i0, i1) = if upper == 0 || upper == n {
            (n - 1, 0)
        } else {
            (upper - 1, upper)
        };
        let d0 = self.directions_from_deg[i0];
        let span = wrap_deg_360(self.directions_from_deg[i1] - d0);
        let weight_b = if span > 0.0 {
            wrap_deg_360(d - d0) / span
        } else {
            0.0
        };
        BlendedField {
            a: &self.grids[i0],
            b: &self.grids[i1],
            weight_b,
            scale: inlet.speed_mps / self.reference_speed_mps,
        }
    }
}

/// Two neighbouring direction fields blended and scaled for one inlet condition.
#[derive(Debug, Clone)]
pub struct BlendedField<'a> {
    a: &'a VectorGrid,
    b: &'a VectorGrid,
    weight_b: f64,
    scale: f64,
}

impl BlendedField<'_> {
    /// Weight of the second (clockwise) neighbour, in [0, 1).
    pub fn weight_b(&self) -> f64 {
        self.weight_b
    }

    /// Nodes of one grid: what [`Self::premixed`] costs to build.
    pub fn nodes(&self) -> usize {
        self.a.len()
    }

    /// The blend and scale applied once to every node: one grid lookup per call instead of
    /// two. Blending and interpolating are both linear, so lookups agree up to f32 rounding.
    pub fn premixed(&self) -> VectorGrid {
        VectorGrid::weighted_sum(
            self.a,
            (1.0 - self.weight_b) * self.scale,
            self.b,
            self.weight_b * self.scale,
        )
    }
}

impl WindField for BlendedField<'_> {
    #[inline]
    fn velocity_at(&self, p: &Vec3) -> Vec3 {
        let va = self.a.sample(p);
        if self.weight_b == 0.0 {
            return va * self.scale;
        }
        let vb = self.b.sample(p);
        (va * (1.0 - self.weight_b) + vb * self.weight_b) * self.scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn premixed_grid_matches_the_blend() {
        let a = VectorGrid::new(
            Vec3::zeros(),
            Vec3::repeat(10.0),
            [3, 2, 2],
            (0..12).map(|i| [i as f32, 1.0, -0.5]).collect(),
        )
        .unwrap();
        let b = VectorGrid::new(
            Vec3::zeros(),
            Vec3::repeat(10.0),
            [3, 2, 2],
            (0..12).map(|i| [2.0, -(i as f32), 0.25]).collect(),
        )
        .unwrap();
        let f = DirectionalField::new(vec![0.0, 90.0], vec![a, b], 10.0).unwrap();
        let blend = f.at_inlet(InletCondition {
            direction_from_deg: 30.0,
            speed_mps: 7.0,
        });
        let pre = blend.premixed();
        for p in [
            Vec3::new(3.0, 4.0, 5.0),
            Vec3::new(17.0, 1.0, 9.0),
            Vec3::new(25.0, -3.0, 40.0),
        ] {
            assert_abs_diff_eq!(pre.sample(&p), blend.velocity_at(&p), epsilon = 1e-5);
        }
    }

    fn constant(v: [f32; 3]) -> VectorGrid {
        VectorGrid::new(Vec3::zeros(), Vec3::repeat(10.0), [2, 2, 1], vec![v; 4]).unwrap()
    }

    fn field() -> DirectionalField {
        DirectionalField::new(
            vec![0.0, 90.0, 180.0, 270.0],
            vec![
                constant([0.0, -10.0, 0.0]),
                constant([-10.0, 0.0, 0.0]),
                constant([0.0, 10.0, 0.0]),
                constant([10.0, 0.0, 0.0]),
            ],
            10.0,
        )
        .unwrap()
    }

    #[test]
    fn blends_neighbours_and_scales_by_speed() {
        let f = field();
        let w = f.at_inlet(InletCondition {
            direction_from_deg: 45.0,
            speed_mps: 5.0,
        });
        assert_abs_diff_eq!(
            w.velocity_at(&Vec3::zeros()),
            Vec3::new(-2.5, -2.5, 0.0),
            epsilon = 1e-9
        );
    }

    #[test]
    fn wraps_across_north() {
        let f = field();
        let w = f.at_inlet(InletCondition {
            direction_from_deg: -45.0,
            speed_mps: 10.0,
        });
        assert_abs_diff_eq!(w.weight_b(), 0.5, epsilon = 1e-12);
        assert_abs_diff_eq!(
            w.velocity_at(&Vec3::zeros()),
            Vec3::new(5.0, -5.0, 0.0),
            epsilon = 1e-9
        );
        let w = f.at_inlet(InletCondition {
            direction_from_deg: 360.0,
            speed_mps: 10.0,
        });
        assert_abs_diff_eq!(
            w.velocity_at(&Vec3::zeros()),
            Vec3::new(0.0, -10.0, 0.0),
            epsilon = 1e-9
        );
    }

    #[test]
    fn rejects_unsorted_directions() {
        let g = constant([0.0; 3]);
        let r = DirectionalField::new(vec![90.0, 10.0], vec![g.clone(), g], 10.0);
        assert!(matches!(r, Err(DirectionalFieldError::NotSorted { .. })));
    }
}
