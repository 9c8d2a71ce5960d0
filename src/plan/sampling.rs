//! Informed sampling: uniform in the planning box intersected with the prolate hyperspheroid
//! (ellipsoid) of states that could lie on a path cheaper than the current best.
//!
//! With foci at start and goal, transverse diameter `c_best` and conjugate diameter
//! `sqrt(c_best^2 - c_min^2)`, the ellipsoid holds every point `x` with
//! `|x - start| + |goal - x| < c_best` (Gammell et al., Informed RRT*, 2014). Whichever of the
//! box and the ellipsoid is smaller is sampled directly and the other one by rejection, so the
//! acceptance rate stays reasonable for both long detours and thin cruise bands.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::Bounds;
use crate::math::{Mat3, Vec3};

/// Draws samples from `bounds` ∩ {f_hat < c_best}.
#[derive(Debug, Clone)]
pub(crate) struct InformedSampler {
    start: Vec3,
    goal: Vec3,
    c_min: f64,
    centre: Vec3,
    /// Columns: the start-goal axis and two perpendicular unit vectors (ellipsoid frame).
    rotation: Mat3,
    bounds: Bounds,
}

impl InformedSampler {
    pub(crate) fn new(start: Vec3, goal: Vec3, bounds: Bounds) -> Self {
        let axis = goal - start;
        let c_min = axis.norm();
        let a1 = if c_min > 0.0 { axis / c_min } else { Vec3::x() };
        let rotation = Mat3::from_columns(&orthonormal_frame(&a1));
        Self {
            start,
            goal,
            c_min,
            centre: (start + goal) * 0.5,
            rotation,
            bounds,
        }
    }

    /// Heuristic cost of the best path through `x` (admissible for costs >= length), m.
    pub(crate) fn f_hat(&self, x: &Vec3) -> f64 {
        (x - self.start).norm() + (self.goal - x).norm()
    }

    /// One attempt at a sample; `None` when rejected (outside the box or the informed set).
    pub(crate) fn try_sample(&self, rng: &mut ChaCha8Rng, c_best: f64) -> Option<Vec3> {
        let direct_ellipsoid =
            c_best.is_finite() && self.ellipsoid_volume_m3(c_best) < self.box_volume_m3();
        let x = if direct_ellipsoid {
            self.sample_ellipsoid(rng, c_best)?
        } else {
            sample_box(rng, &self.bounds)
        };
        (self.bounds.contains(&x) && (!c_best.is_finite() || self.f_hat(&x) < c_best)).then_some(x)
    }

    fn sample_ellipsoid(&self, rng: &mut ChaCha8Rng, c_best: f64) -> Option<Vec3> {
        let (r1, r2) = self.semi_axes_m(c_best);
        let u = sample_unit_ball(rng)?;
        Some(self.centre + self.rotation * Vec3::new(r1 * u.x, r2 * u.y, r2 * u.z))
    }

    /// Transverse and conjugate semi-axes of the informed ellipsoid, m.
    fn semi_axes_m(&self, c_best: f64) -> (f64, f64) {
        let conj2 = (c_best * c_best - self.c_min * self.c_min).max(0.0);
        (0.5 * c_best, 0.5 * conj2.sqrt())
    }

    fn ellipsoid_volume_m3(&self, c_best: f64) -> f64 {
        let (r1, r2) = self.semi_axes_m(c_best);
        4.0 / 3.0 * std::f64::consts::PI * r1 * r2 * r2
    }

    fn box_volume_m3(&self) -> f64 {
        let e = self.bounds.extent_m();
        e.x * e.y * e.z
    }

    /// Lebesgue measure of the region samples come from, in the planning dimension `dim`
    /// (flat axes of the box dropped), for the connection radius.
    pub(crate) fn measure(&self, c_best: f64, dim: usize) -> f64 {
        let e = self.bounds.extent_m();
        let flat_tol = flat_tolerance_m(&self.bounds);
        let box_measure: f64 = (0..3).map(|i| e[i]).filter(|&l| l > flat_tol).product();
        if !c_best.is_finite() {
            return box_measure;
        }
        let (r1, r2) = self.semi_axes_m(c_best);
        let exponent = i32::try_from(dim.saturating_sub(1)).unwrap_or(2);
        let informed = unit_ball_measure(dim) * r1 * r2.powi(exponent);
        box_measure.min(informed)
    }
}

/// Planning dimension: the number of box axes that are not flat (0 to 3).
pub(crate) fn effective_dim(bounds: &Bounds) -> usize {
    let e = bounds.extent_m();
    let tol = flat_tolerance_m(bounds);
    (0..3).filter(|&i| e[i] > tol).count()
}

/// Extent below which an axis counts as flat (2-D planning), m.
fn flat_tolerance_m(bounds: &Bounds) -> f64 {
    1e-9 * bounds.extent_m().amax()
}

/// Volume of the unit ball in `dim` dimensions.
pub(crate) fn unit_ball_measure(dim: usize) -> f64 {
    match dim {
        0 => 1.0,
        1 => 2.0,
        2 => std::f64::consts::PI,
        _ => 4.0 / 3.0 * std::f64::consts::PI,
    }
}

/// Two unit vectors completing `a1` to a right-handed orthonormal frame.
fn orthonormal_frame(a1: &Vec3) -> [Vec3; 3] {
    let helper = if a1.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let a2 = a1.cross(&helper).normalize();
    let a3 = a1.cross(&a2);
    [*a1, a2, a3]
}

/// Uniform in the box; lerp, not `random_range`, so flat axes (2-D mode) cannot panic.
fn sample_box(rng: &mut ChaCha8Rng, b: &Bounds) -> Vec3 {
    Vec3::from_fn(|i, _| {
        let u: f64 = rng.random();
        b.min_m[i] + u * (b.max_m[i] - b.min_m[i])
    })
}

/// Uniform in the unit ball by cube rejection (accepts 52 %); `None` after 64 misses.
fn sample_unit_ball(rng: &mut ChaCha8Rng) -> Option<Vec3> {
    (0..64).find_map(|_| {
        let v = Vec3::from_fn(|_, _| 2.0 * rng.random::<f64>() - 1.0);
        (v.norm_squared() <= 1.0).then_some(v)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn informed_samples_lie_in_box_and_ellipsoid() {
        let b = Bounds::new(Vec3::new(0.0, 0.0, 0.0), Vec3::new(100.0, 100.0, 20.0)).unwrap();
        let (s, g) = (Vec3::new(10.0, 10.0, 5.0), Vec3::new(90.0, 80.0, 15.0));
        let sampler = InformedSampler::new(s, g, b);
        let c_best = 1.1 * (g - s).norm();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let got: Vec<Vec3> = (0..2000)
            .filter_map(|_| sampler.try_sample(&mut rng, c_best))
            .collect();
        assert!(got.len() > 500, "acceptance too low: {}", got.len());
        assert!(
            got.iter()
                .all(|x| b.contains(x) && sampler.f_hat(x) < c_best)
        );
        // The ellipsoid is filled, not just its centre: some samples come near its boundary.
        assert!(got.iter().any(|x| sampler.f_hat(x) > 0.99 * c_best));
    }

    #[test]
    fn flat_box_is_two_dimensional() {
        let b = Bounds::new(Vec3::new(0.0, 0.0, 10.0), Vec3::new(50.0, 50.0, 10.0)).unwrap();
        assert_eq!(effective_dim(&b), 2);
        let sampler =
            InformedSampler::new(Vec3::new(1.0, 1.0, 10.0), Vec3::new(40.0, 40.0, 10.0), b);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let got: Vec<Vec3> = (0..200)
            .filter_map(|_| sampler.try_sample(&mut rng, 60.0))
            .collect();
        assert!(!got.is_empty());
        assert!(got.iter().all(|x| x.z == 10.0));
    }
}
