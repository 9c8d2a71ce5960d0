//! Scalar type, vector aliases, and THE frame convention of the crate.
//!
//! # Frames
//! * **World frame: local ENU.** `x` = East, `y` = North, `z` = Up, metres, origin at the site's
//!   datum (the ground level at the site origin). Every position, velocity and wind vector in the
//!   domain core is ENU unless its name says otherwise.
//! * **Body frame: FLU.** `x` forward (nose), `y` left, `z` up (thrust direction). Attitude is
//!   `R = Rz(yaw) * Ry(pitch) * Rx(roll)`, mapping body to world. With this convention a positive
//!   pitch tilts the thrust vector forward (nose down), and yaw is counter-clockwise from East.
//! * **Compass bearings** (wind "from" directions in requests) are degrees clockwise from North;
//!   [`bearing_to_enu_unit`] converts them.
//!
//! Times are seconds, masses kilograms, powers watts, energies joules unless a name ends in `_kj`.

use nalgebra::{Matrix3, Vector3};

/// Vector in R^3; frame given by the variable name or docs (ENU by default).
pub type Vec3 = Vector3<f64>;
/// 3x3 rotation or covariance matrix.
pub type Mat3 = Matrix3<f64>;

/// Standard gravity, m/s^2.
pub const GRAVITY_MPS2: f64 = 9.80665;
/// ISA sea-level air density, kg/m^3.
pub const RHO_SEA_LEVEL_KGPM3: f64 = 1.225;
/// Feet per metre conversion used by MIL-F-8785C formulas.
pub const M_PER_FT: f64 = 0.3048;

/// Unit vector in ENU pointing *towards* a compass bearing (degrees clockwise from North).
pub fn bearing_to_enu_unit(bearing_deg: f64) -> Vec3 {
    let b = bearing_deg.to_radians();
    Vec3::new(b.sin(), b.cos(), 0.0)
}

/// Length of the horizontal vector (x, y). Plain `sqrt(x^2 + y^2)`: libm's `hypot` guards
/// against overflow we cannot reach and costs several times more in the inner loop.
#[inline]
pub fn horizontal_norm(x: f64, y: f64) -> f64 {
    (x * x + y * y).sqrt()
}

/// Wraps an angle in degrees to `[0, 360)`.
pub fn wrap_deg_360(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    if w >= 360.0 { 0.0 } else { w }
}

/// `sin_cos` of an angle that mostly repeats between calls (a held heading): recomputed only
/// when the angle changes, so the result is exactly `angle.sin_cos()`.
#[derive(Debug, Clone, Copy)]
pub struct SinCosCache {
    angle: f64,
    sin_cos: (f64, f64),
}

impl Default for SinCosCache {
    fn default() -> Self {
        Self {
            angle: f64::NAN,
            sin_cos: (0.0, 1.0),
        }
    }
}

impl SinCosCache {
    pub fn of(&mut self, angle: f64) -> (f64, f64) {
        if angle != self.angle {
            self.angle = angle;
            self.sin_cos = angle.sin_cos();
        }
        self.sin_cos
    }
}

/// Wraps an angle in radians to `(-pi, pi]`.
pub fn wrap_pi(rad: f64) -> f64 {
    if rad > -std::f64::consts::PI && rad <= std::f64::consts::PI {
        return rad; // most calls: already wrapped, and exact
    }
    let two_pi = std::f64::consts::TAU;
    let mut w = rad.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// Rotation about the world z axis (yaw, counter-clockwise from East).
pub fn rot_z(yaw_rad: f64) -> Mat3 {
    let (s, c) = yaw_rad.sin_cos();
    Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Whether `lat_deg`, `lon_deg` are WGS84 degrees (finite, within [-90, 90] and [-180, 180]).
pub fn is_wgs84(lat_deg: f64, lon_deg: f64) -> bool {
    (-90.0..=90.0).contains(&lat_deg) && (-180.0..=180.0).contains(&lon_deg)
}

/// WGS84 geodetic reference point of a local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct GeoOrigin {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Ellipsoidal height of the ENU origin, metres.
    pub height_m: f64,
}

/// Standard normal CDF, `P(Z <= x)`; accurate in both tails (through `erfc`).
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// Standard normal survival function, `P(Z > x)`: [`normal_cdf`]`(-x)`, kept apart so the
/// upper tail is computed without cancellation.
pub fn normal_sf(x: f64) -> f64 {
    normal_cdf(-x)
}

/// Standard normal quantile: the `x` with `normal_cdf(x) = p`, to the last bits of `f64`
/// (bisection on the CDF, or on the survival function above the median, which keeps the upper
/// tail's precision); -inf at 0 and +inf at 1.
pub fn normal_quantile(p: f64) -> f64 {
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    if p > 0.5 {
        return -normal_quantile_lower(1.0 - p);
    }
    normal_quantile_lower(p)
}

/// [`normal_quantile`] for `p` in (0, 0.5]: bisection on [-40, 0], where the CDF is monotone.
fn normal_quantile_lower(p: f64) -> f64 {
    let (mut lo, mut hi) = (-40.0_f64, 0.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if normal_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

const WGS84_A_M: f64 = 6_378_137.0;
const WGS84_F: f64 = 1.0 / 298.257_223_563;

pub(crate) fn geodetic_to_ecef(lat_deg: f64, lon_deg: f64, h_m: f64) -> Vec3 {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let (slat, clat) = lat_deg.to_radians().sin_cos();
    let (slon, clon) = lon_deg.to_radians().sin_cos();
    let n = WGS84_A_M / (1.0 - e2 * slat * slat).sqrt();
    Vec3::new(
        (n + h_m) * clat * clon,
        (n + h_m) * clat * slon,
        (n * (1.0 - e2) + h_m) * slat,
    )
}

pub(crate) fn ecef_to_geodetic(p: &Vec3) -> (f64, f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let lon = p.y.atan2(p.x);
    let r = horizontal_norm(p.x, p.y);
    // Fixed-point iteration on latitude; converges to sub-millimetre in a few steps near the
    // surface.
    let mut lat = p.z.atan2(r * (1.0 - e2));
    let mut h = 0.0;
    for _ in 0..6 {
        let s = lat.sin();
        let n = WGS84_A_M / (1.0 - e2 * s * s).sqrt();
        h = r / lat.cos() - n;
        lat = p.z.atan2(r * (1.0 - e2 * n / (n + h)));
    }
    (lat.to_degrees(), lon.to_degrees(), h)
}

impl GeoOrigin {
    /// Geodetic position (lat deg, lon deg, ellipsoidal height m) of a local ENU point: the
    /// inverse of [`Self::to_enu`].
    pub fn to_geodetic(&self, enu: &Vec3) -> (f64, f64, f64) {
        let (slat, clat) = self.lat_deg.to_radians().sin_cos();
        let (slon, clon) = self.lon_deg.to_radians().sin_cos();
        let d = Vec3::new(
            -slon * enu.x - slat * clon * enu.y + clat * clon * enu.z,
            clon * enu.x - slat * slon * enu.y + clat * slon * enu.z,
            clat * enu.y + slat * enu.z,
        );
        ecef_to_geodetic(&(geodetic_to_ecef(self.lat_deg, self.lon_deg, self.height_m) + d))
    }

    /// Local ENU position of a geodetic point (exact ECEF rotation, no flat-earth approximation).
    pub fn to_enu(&self, lat_deg: f64, lon_deg: f64, height_m: f64) -> Vec3 {
        let d = geodetic_to_ecef(lat_deg, lon_deg, height_m)
            - geodetic_to_ecef(self.lat_deg, self.lon_deg, self.height_m);
        let (slat, clat) = self.lat_deg.to_radians().sin_cos();
        let (slon, clon) = self.lon_deg.to_radians().sin_cos();
        Vec3::new(
            -slon * d.x + clon * d.y,
            -slat * clon * d.x - slat * slon * d.y + clat * d.z,
            clat * clon * d.x + clat * slon * d.y + slat * d.z,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One point against GeographicLib 2.1.2 (Debian's geographiclib-tools), an independent
    /// implementation of the same WGS84 local-cartesian frame:
    /// `echo "40.4435 -79.9445 320" | CartConvert -l 40.4406 -79.9959 300 -p 9`
    /// prints `4360.934159898 323.310140247 18.503107100` (east, north, up m), 4.4 km away.
    #[test]
    fn enu_agrees_with_geographiclib() {
        let o = GeoOrigin {
            lat_deg: 40.4406,
            lon_deg: -79.9959,
            height_m: 300.0,
        };
        let p = o.to_enu(40.4435, -79.9445, 320.0);
        let reference = Vec3::new(4360.934159898, 323.310140247, 18.503107100);
        assert!((p - reference).norm() < 1e-6, "{p:?} vs {reference:?}");
        let (lat, lon, h) = o.to_geodetic(&reference);
        assert!(
            (lat - 40.4435).abs() < 1e-11 && (lon + 79.9445).abs() < 1e-11,
            "{lat} {lon}"
        );
        assert!((h - 320.0).abs() < 1e-6, "{h}");
    }

    #[test]
    fn the_sin_cos_cache_answers_as_sin_cos() {
        let mut c = SinCosCache::default();
        for a in [0.0, 0.0, 1.2, 1.2, -3.0, 0.0] {
            assert_eq!(c.of(a), f64::sin_cos(a));
        }
    }
    use approx::assert_abs_diff_eq;

    #[test]
    fn the_normal_distribution_has_its_tabled_values() {
        assert_abs_diff_eq!(normal_cdf(0.0), 0.5, epsilon = 1e-15);
        assert_abs_diff_eq!(normal_cdf(1.959_963_984_540_054), 0.975, epsilon = 1e-15);
        assert_abs_diff_eq!(normal_sf(5.0), 2.866_515_718_791_939e-7, epsilon = 1e-19);
        assert_abs_diff_eq!(
            normal_quantile(0.975),
            1.959_963_984_540_054,
            epsilon = 1e-12
        );
        assert_abs_diff_eq!(
            normal_quantile(0.05),
            -1.644_853_626_951_472_7,
            epsilon = 1e-12
        );
        assert_abs_diff_eq!(
            normal_quantile(1.0 - 1e-9),
            5.997_807_015_007_686,
            epsilon = 1e-7
        );
        assert_eq!(normal_quantile(0.0), f64::NEG_INFINITY);
        assert_eq!(normal_quantile(1.0), f64::INFINITY);
        for p in [1e-300, 1e-12, 0.01, 0.3, 0.5] {
            let x = normal_quantile(p);
            assert!((normal_cdf(x) / p - 1.0).abs() < 1e-12, "{p}: {x}");
        }
        for p in [1e-12, 0.01, 0.3] {
            // 1 - p as the float it is.
            let tail = 1.0 - (1.0 - p);
            let upper = normal_quantile(1.0 - p);
            assert!(
                (normal_sf(upper) / tail - 1.0).abs() < 1e-12,
                "1 - {p}: {upper}"
            );
        }
    }

    #[test]
    fn bearing_east_points_along_positive_x() {
        assert_abs_diff_eq!(bearing_to_enu_unit(90.0), Vec3::x(), epsilon = 1e-12);
        assert_abs_diff_eq!(bearing_to_enu_unit(0.0), Vec3::y(), epsilon = 1e-12);
    }

    #[test]
    fn positive_yaw_turns_east_towards_north() {
        let v = rot_z(std::f64::consts::FRAC_PI_2) * Vec3::x();
        assert_abs_diff_eq!(v, Vec3::y(), epsilon = 1e-12);
    }

    #[test]
    fn enu_of_point_north_and_east_of_origin() {
        let o = GeoOrigin {
            lat_deg: 40.44,
            lon_deg: -79.94,
            height_m: 300.0,
        };
        let north = o.to_enu(40.44 + 0.001, -79.94, 300.0);
        // One millidegree of latitude is about 111 m.
        assert_abs_diff_eq!(north.y, 111.0, epsilon = 0.5);
        assert_abs_diff_eq!(north.x, 0.0, epsilon = 1e-6);
        let east = o.to_enu(40.44, -79.94 + 0.001, 310.0);
        assert!(east.x > 84.0 && east.x < 86.0, "east {}", east.x);
        assert_abs_diff_eq!(east.z, 10.0, epsilon = 0.01);
    }

    #[test]
    fn geodetic_round_trip() {
        let o = GeoOrigin {
            lat_deg: 40.44,
            lon_deg: -79.94,
            height_m: 300.0,
        };
        let p = Vec3::new(812.5, -1430.0, 57.0);
        let (lat, lon, h) = o.to_geodetic(&p);
        assert_abs_diff_eq!(o.to_enu(lat, lon, h), p, epsilon = 1e-6);
    }

    #[test]
    fn wraps() {
        assert_abs_diff_eq!(wrap_deg_360(-2.5), 357.5, epsilon = 1e-12);
        assert_abs_diff_eq!(
            wrap_pi(3.0 * std::f64::consts::PI),
            std::f64::consts::PI,
            epsilon = 1e-12
        );
    }
}
