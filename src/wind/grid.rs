use crate::math::Vec3;

/// Invalid grid data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    #[error("grid dimensions {dims:?} must all be >= 1")]
    EmptyDimension { dims: [usize; 3] },
    #[error("grid spacing {spacing:?} must be finite and > 0")]
    BadSpacing { spacing: [f64; 3] },
    #[error("grid holds {actual} vectors, dimensions {dims:?} need {expected}")]
    WrongLength {
        dims: [usize; 3],
        expected: usize,
        actual: usize,
    },
    #[error("vector {index} is not finite")]
    NonFinite { index: usize },
}

/// A regular 3-D grid of wind vectors (ENU m/s) over ENU positions.
///
/// Node `(i, j, k)` sits at `origin + (i dx, j dy, k dz)`; data is stored x-fastest. A grid with
/// one node along z is a horizontal slice and is constant in height. Lookups outside the grid
/// use the nearest edge value (clamped coordinates); callers validate that routes stay inside.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorGrid {
    origin_m: Vec3,
    spacing_m: Vec3,
    dims: [usize; 3],
    data: Vec<[f32; 3]>,
    /// Roughness length z0 of the log-law profile that continues the horizontal wind above the
    /// top layer, m; `None` holds the top layer constant.
    log_law_z0_m: Option<f64>,
}

impl VectorGrid {
    /// Validates dimensions, spacing, length and finiteness.
    pub fn new(
        origin_m: Vec3,
        spacing_m: Vec3,
        dims: [usize; 3],
        data: Vec<[f32; 3]>,
    ) -> Result<Self, GridError> {
        if dims.contains(&0) {
            return Err(GridError::EmptyDimension { dims });
        }
        if spacing_m.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(GridError::BadSpacing {
                spacing: [spacing_m.x, spacing_m.y, spacing_m.z],
            });
        }
        let expected = dims[0] * dims[1] * dims[2];
        if data.len() != expected {
            return Err(GridError::WrongLength {
                dims,
                expected,
                actual: data.len(),
            });
        }
        if let Some(index) = data.iter().position(|v| v.iter().any(|c| !c.is_finite())) {
            return Err(GridError::NonFinite { index });
        }
        Ok(Self {
            origin_m,
            spacing_m,
            dims,
            data,
            log_law_z0_m: None,
        })
    }

    /// Above the top layer, scales the horizontal wind by `ln(z / z0) / ln(z_top / z0)` (the
    /// neutral atmospheric surface layer) instead of holding it; vertical wind is held. Only for
    /// 3-D grids whose top is above `z0`.
    pub fn with_log_law_above(mut self, z0_m: f64) -> Self {
        let top = self.max_corner_m().z;
        if self.dims[2] > 1 && z0_m > 0.0 && top > z0_m {
            self.log_law_z0_m = Some(z0_m);
        }
        self
    }

    /// `wa a + wb b` node by node; `b` must have `a`'s geometry (as within a
    /// [`super::DirectionalField`]).
    pub fn weighted_sum(a: &VectorGrid, wa: f64, b: &VectorGrid, wb: f64) -> VectorGrid {
        debug_assert_eq!(a.dims, b.dims);
        let data = a
            .data
            .iter()
            .zip(&b.data)
            .map(|(x, y)| std::array::from_fn(|c| (wa * x[c] as f64 + wb * y[c] as f64) as f32))
            .collect();
        VectorGrid {
            data,
            ..a.clone_geometry()
        }
    }

    fn clone_geometry(&self) -> VectorGrid {
        VectorGrid {
            origin_m: self.origin_m,
            spacing_m: self.spacing_m,
            dims: self.dims,
            data: Vec::new(),
            log_law_z0_m: self.log_law_z0_m,
        }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Lower corner of the grid, ENU m.
    pub fn min_corner_m(&self) -> Vec3 {
        self.origin_m
    }

    /// Upper corner of the grid, ENU m.
    pub fn max_corner_m(&self) -> Vec3 {
        let d = Vec3::new(
            (self.dims[0] - 1) as f64,
            (self.dims[1] - 1) as f64,
            (self.dims[2] - 1) as f64,
        );
        self.origin_m + self.spacing_m.component_mul(&d)
    }

    /// Node spacing along x, y, z, m.
    pub fn spacing_m(&self) -> Vec3 {
        self.spacing_m
    }

    /// Node counts along x, y, z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Vector at node (i, j, k).
    pub fn node(&self, i: usize, j: usize, k: usize) -> Vec3 {
        let v = self.data[i + self.dims[0] * (j + self.dims[1] * k)];
        Vec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
    }

    /// Cell index and fraction along one axis, clamped to the grid.
    #[inline]
    fn axis(&self, a: usize, x: f64) -> (usize, f64) {
        let n = self.dims[a];
        if n == 1 {
            return (0, 0.0);
        }
        let t = ((x - self.origin_m[a]) / self.spacing_m[a]).clamp(0.0, (n - 1) as f64);
        let i = (t as usize).min(n - 2);
        (i, t - i as f64)
    }

    /// Trilinear interpolation at `p_m` (ENU m); nearest edge outside.
    #[inline]
    pub fn sample(&self, p_m: &Vec3) -> Vec3 {
        let (i, fx) = self.axis(0, p_m.x);
        let (j, fy) = self.axis(1, p_m.y);
        let [nx, ny, nz] = self.dims;
        if nz == 1 && nx > 1 && ny > 1 {
            return self.sample_slice(i + nx * j, fx, fy);
        }
        let (k, fz) = self.axis(2, p_m.z);
        let v = self.sample_3d(i, j, k, fx, fy, fz);
        match self.log_law_z0_m {
            Some(z0) => {
                let top = self.origin_m.z + (nz - 1) as f64 * self.spacing_m.z;
                if p_m.z > top {
                    let f = (p_m.z / z0).ln() / (top / z0).ln();
                    Vec3::new(v.x * f, v.y * f, v.z)
                } else {
                    v
                }
            }
            None => v,
        }
    }

    #[inline]
    fn sample_3d(&self, i: usize, j: usize, k: usize, fx: f64, fy: f64, fz: f64) -> Vec3 {
        let [nx, ny, nz] = self.dims;
        let sx = usize::from(nx > 1);
        let sy = if ny > 1 { nx } else { 0 };
        let sz = if nz > 1 { nx * ny } else { 0 };
        let base = i + nx * (j + ny * k);
        let mut acc = [0.0f64; 3];
        for (dz, wz) in [(0, 1.0 - fz), (sz, fz)] {
            for (dy, wy) in [(0, 1.0 - fy), (sy, fy)] {
                for (dx, wx) in [(0, 1.0 - fx), (sx, fx)] {
                    let w = wx * wy * wz;
                    let v = &self.data[base + dx + dy + dz];
                    acc[0] += w * v[0] as f64;
                    acc[1] += w * v[1] as f64;
                    acc[2] += w * v[2] as f64;
                }
            }
        }
        Vec3::new(acc[0], acc[1], acc[2])
    }

    /// Bilinear interpolation in a horizontal slice from node `base` (the common 2-D case).
    #[inline]
    fn sample_slice(&self, base: usize, fx: f64, fy: f64) -> Vec3 {
        let nx = self.dims[0];
        let (a, b, c, d) = (
            &self.data[base],
            &self.data[base + 1],
            &self.data[base + nx],
            &self.data[base + nx + 1],
        );
        let (w00, w10, w01, w11) = (
            (1.0 - fx) * (1.0 - fy),
            fx * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * fy,
        );
        let mix = |q: usize| {
            w00 * a[q] as f64 + w10 * b[q] as f64 + w01 * c[q] as f64 + w11 * d[q] as f64
        };
        Vec3::new(mix(0), mix(1), mix(2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    /// A linear field is reproduced exactly by trilinear interpolation.
    #[test]
    fn reproduces_linear_field() {
        let dims = [4, 3, 2];
        let f =
            |x: f64, y: f64, z: f64| [(1.0 + 2.0 * x) as f32, (3.0 - y) as f32, (0.5 * z) as f32];
        let mut data = Vec::new();
        for k in 0..2 {
            for j in 0..3 {
                for i in 0..4 {
                    data.push(f(10.0 * i as f64, 5.0 * j as f64, 2.0 * k as f64));
                }
            }
        }
        let g = VectorGrid::new(Vec3::zeros(), Vec3::new(10.0, 5.0, 2.0), dims, data).unwrap();
        let p = Vec3::new(13.0, 7.5, 0.7);
        let e = f(p.x, p.y, p.z);
        assert_abs_diff_eq!(
            g.sample(&p),
            Vec3::new(e[0] as f64, e[1] as f64, e[2] as f64),
            epsilon = 1e-5
        );
        // Outside: nearest edge.
        let out = g.sample(&Vec3::new(-50.0, 100.0, 0.0));
        assert_abs_diff_eq!(out, Vec3::new(1.0, 3.0 - 10.0, 0.0), epsilon = 1e-5);
    }

    #[test]
    fn slice_is_constant_in_height() {
        let g = VectorGrid::new(
            Vec3::zeros(),
            Vec3::repeat(1.0),
            [2, 2, 1],
            vec![[1.0, 2.0, 0.0]; 4],
        )
        .unwrap();
        assert_abs_diff_eq!(
            g.sample(&Vec3::new(0.5, 0.5, 80.0)),
            Vec3::new(1.0, 2.0, 0.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn rejects_bad_grids() {
        let z = Vec3::zeros();
        assert!(matches!(
            VectorGrid::new(z, Vec3::repeat(1.0), [0, 1, 1], vec![]),
            Err(GridError::EmptyDimension { .. })
        ));
        assert!(matches!(
            VectorGrid::new(z, Vec3::new(1.0, -1.0, 1.0), [1, 1, 1], vec![[0.0; 3]]),
            Err(GridError::BadSpacing { .. })
        ));
        assert!(matches!(
            VectorGrid::new(z, Vec3::repeat(1.0), [2, 1, 1], vec![[0.0; 3]]),
            Err(GridError::WrongLength { .. })
        ));
        assert!(matches!(
            VectorGrid::new(z, Vec3::repeat(1.0), [1, 1, 1], vec![[f32::NAN, 0.0, 0.0]]),
            Err(GridError::NonFinite { index: 0 })
        ));
    }
}
