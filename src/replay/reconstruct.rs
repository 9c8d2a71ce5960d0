//! A real flight's route, recovered from its own rows: the processed data has no position, only
//! the anemometer, the heading and the height, so the route is rebuilt from what a DJI waypoint
//! mission does: climb vertically, fly straight legs nose-first at the commanded *ground* speed,
//! stop and yaw at each corner, descend vertically.
//!
//! A leg is a run of rows whose (smoothed) anemometer reading is above the level halfway between
//! the hover reading and the cruise reading. Its direction is the nose heading on the leg; its
//! length is the commanded ground speed times the time between the half-level crossings, which
//! is exact for acceleration and braking ramps that are linear in time whatever their rates.

use crate::train::data::FlightLog;

/// Rows of the moving median that smooths the anemometer (about 1 s at the data's 8 Hz).
const SMOOTH_ROWS: usize = 9;
/// A leg lasts at least this long between its half-level crossings, s.
const MIN_LEG_S: f64 = 2.0;
/// Heading change that separates two legs, rad (20 degrees).
const MIN_CORNER_RAD: f64 = 0.35;
/// Rows climbing or descending faster than this are not on a leg, m/s.
const MAX_LEG_CLIMB_MPS: f64 = 1.0;
/// Heading spread on a leg above which the leg is unreliable, rad (8 degrees).
const MAX_LEG_HEADING_STD_RAD: f64 = 0.14;

/// One straight leg of a recovered route.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LegEstimate {
    /// Nose heading on the leg, counter-clockwise from North, rad (the data's `theta`).
    pub heading_rad: f64,
    /// Circular standard deviation of the heading on the leg's plateau, rad.
    pub heading_std_rad: f64,
    /// Length, m: commanded ground speed x (`t_end_s` - `t_start_s`).
    pub length_m: f64,
    /// Half-level crossings, s (the data's time axis).
    pub t_start_s: f64,
    pub t_end_s: f64,
    /// Height above take-off at the end of the leg, m.
    pub end_height_m: f64,
    /// Median anemometer reading on the plateau (middle 60 % of the leg), m/s.
    pub plateau_reading_mps: f64,
    /// Mean anemometer components on the plateau, body nose and left, m/s.
    pub plateau_air_body_mps: [f64; 2],
}

impl LegEstimate {
    /// Unit direction of travel (nose-first), ENU.
    pub fn direction_en(&self) -> [f64; 2] {
        [-self.heading_rad.sin(), self.heading_rad.cos()]
    }
}

/// A flight's recovered route.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReconstructedRoute {
    pub flight: u32,
    /// Commanded ground speed, m/s (flight sheet).
    pub speed_mps: f64,
    /// Waypoints, ENU m from the take-off point: first and last at the heights where the
    /// processed rows start and end, the climb top, then one per leg end.
    pub waypoints_m: Vec<[f64; 3]>,
    pub legs: Vec<LegEstimate>,
    /// Anemometer reading in hover (15th percentile of the smoothed reading), m/s.
    pub hover_reading_mps: f64,
    /// Why the reconstruction should not be trusted; empty when it is reliable.
    pub problems: Vec<String>,
}

impl ReconstructedRoute {
    /// Horizontal length of the legs, m.
    pub fn horizontal_length_m(&self) -> f64 {
        self.legs.iter().map(|l| l.length_m).sum()
    }

    /// Horizontal distance between the first leg's start and the last leg's end, m.
    pub fn closure_m(&self) -> f64 {
        let n = self.waypoints_m.len();
        if n < 4 {
            return 0.0;
        }
        let (a, b) = (self.waypoints_m[1], self.waypoints_m[n - 2]);
        (a[0] - b[0]).hypot(a[1] - b[1])
    }
}

/// Recovers the route of `log` flown at the commanded ground speed `speed_mps`.
pub fn reconstruct(log: &FlightLog, speed_mps: f64) -> ReconstructedRoute {
    let f = &log.flight;
    let t = &f.time_s;
    let reading: Vec<f64> = f.rows.iter().map(|r| r.airspeed_mps as f64).collect();
    let smooth = moving_median(&reading, SMOOTH_ROWS);
    let hover = percentile(&smooth, 0.15);
    let climb = climb_rate(t, &log.height_m);
    let level: Vec<bool> = climb.iter().map(|c| c.abs() < MAX_LEG_CLIMB_MPS).collect();
    let threshold = 0.5 * (hover + speed_mps);
    let runs: Vec<(usize, usize, usize, usize)> = heading_segments(t, &level, &f.theta_rad)
        .into_iter()
        .filter_map(|(a, b)| {
            let first = (a..b).find(|&i| smooth[i] > threshold)?;
            let last = (a..b).rev().find(|&i| smooth[i] > threshold)?;
            (t[last] - t[first] >= MIN_LEG_S).then_some((a, first, last + 1, b))
        })
        .collect();
    let mut problems = Vec::new();
    let mut legs = Vec::new();
    for (seg_a, a, b, seg_b) in runs {
        if let Some(leg) = leg_from_run(log, &smooth, hover, speed_mps, (seg_a, seg_b), a, b) {
            if leg.heading_std_rad > MAX_LEG_HEADING_STD_RAD {
                problems.push(format!(
                    "leg {} heading spreads {:.0} deg",
                    legs.len(),
                    leg.heading_std_rad.to_degrees()
                ));
            }
            legs.push(leg);
        }
    }
    if legs.is_empty() {
        problems.push("no leg found".into());
    }
    // A level stretch that is neither at the first leg's heading nor split by a corner is a
    // leg interrupted by a climb or wobble; a split in two counts as a problem below.
    for w in legs.windows(2) {
        if angle_diff(w[0].heading_rad, w[1].heading_rad).abs() < MIN_CORNER_RAD {
            problems.push(format!(
                "two legs at one heading ({:.0} deg) at {:.0} s",
                w[1].heading_rad.to_degrees(),
                w[1].t_start_s
            ));
        }
    }
    let h = &log.height_m;
    let mut waypoints = vec![[0.0, 0.0, h[0]]];
    if let Some(first) = legs.first() {
        waypoints.push([0.0, 0.0, interp(t, h, first.t_start_s)]);
    }
    let (mut e, mut n) = (0.0, 0.0);
    for leg in &legs {
        let d = leg.direction_en();
        e += leg.length_m * d[0];
        n += leg.length_m * d[1];
        waypoints.push([e, n, leg.end_height_m]);
    }
    waypoints.push([e, n, *h.last().unwrap_or(&0.0)]);
    ReconstructedRoute {
        flight: f.id,
        speed_mps,
        waypoints_m: waypoints,
        legs,
        hover_reading_mps: hover,
        problems,
    }
}

/// Vertical speed from the height, central differences over about a second, m/s.
fn climb_rate(t: &[f64], h: &[f64]) -> Vec<f64> {
    let k = SMOOTH_ROWS / 2;
    (0..t.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(k), (i + k).min(t.len() - 1));
            if t[b] > t[a] {
                (h[b] - h[a]) / (t[b] - t[a])
            } else {
                0.0
            }
        })
        .collect()
}

/// Row ranges `[a, b)` of level flight at one heading (within [`MIN_CORNER_RAD`] of where the
/// range started) that last at least [`MIN_LEG_S`]. Corners (a yaw), climbs and descents
/// separate them; a mid-leg speed dip does not.
fn heading_segments(t: &[f64], level: &[bool], theta: &[f64]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    let mut i = 0;
    while i < t.len() {
        if !level[i] {
            i += 1;
            continue;
        }
        let a = i;
        while i < t.len() && level[i] && angle_diff(theta[i], theta[a]).abs() < MIN_CORNER_RAD {
            i += 1;
        }
        if t[i - 1] - t[a] < MIN_LEG_S {
            continue;
        }
        // A leg interrupted by a climb or a short heading wobble, not by a turn, is one leg.
        match out.last_mut() {
            Some(last)
                if (last.1..a)
                    .all(|j| angle_diff(theta[j], theta[last.0]).abs() < MIN_CORNER_RAD)
                    && angle_diff(theta[a], theta[last.0]).abs() < MIN_CORNER_RAD =>
            {
                last.1 = i
            }
            _ => out.push((a, i)),
        }
    }
    out
}

fn leg_from_run(
    log: &FlightLog,
    smooth: &[f64],
    hover: f64,
    speed_mps: f64,
    (seg_a, seg_b): (usize, usize),
    a: usize,
    b: usize,
) -> Option<LegEstimate> {
    let f = &log.flight;
    let t = &f.time_s;
    let (ma, mb) = (a + (b - a) / 5, b - (b - a) / 5);
    if mb <= ma {
        return None;
    }
    let plateau = percentile(&smooth[ma..mb], 0.5);
    // Half speed, not half reading: the reading adds the rotor wash in quadrature, so the
    // speed it implies is sqrt(r^2 - hover^2).
    let speed: Vec<f64> = smooth[seg_a..seg_b]
        .iter()
        .map(|r| (r * r - hover * hover).max(0.0).sqrt())
        .collect();
    let half = 0.5 * (plateau * plateau - hover * hover).max(0.0).sqrt();
    let t_start = crossing_before(&t[seg_a..seg_b], &speed, a - seg_a, half);
    let t_end = crossing_after(&t[seg_a..seg_b], &speed, b - 1 - seg_a, half);
    let (heading, heading_std) = circular_mean_std(&f.theta_rad[ma..mb]);
    let m = (mb - ma) as f64;
    let air_x = f.rows[ma..mb]
        .iter()
        .map(|r| r.airspeed_x_mps as f64)
        .sum::<f64>()
        / m;
    let air_y = f.rows[ma..mb]
        .iter()
        .map(|r| r.airspeed_y_mps as f64)
        .sum::<f64>()
        / m;
    Some(LegEstimate {
        heading_rad: heading,
        heading_std_rad: heading_std,
        length_m: speed_mps * (t_end - t_start),
        t_start_s: t_start,
        t_end_s: t_end,
        end_height_m: interp(t, &log.height_m, t_end),
        plateau_reading_mps: plateau,
        plateau_air_body_mps: [air_x, air_y],
    })
}

/// Time at which `y` rises through `level` at or before row `i` (interpolated).
fn crossing_before(t: &[f64], y: &[f64], mut i: usize, level: f64) -> f64 {
    while i > 0 && y[i - 1] >= level {
        i -= 1;
    }
    if i == 0 || y[i] < level {
        return t[i];
    }
    let (y0, y1) = (y[i - 1], y[i]);
    t[i - 1] + (level - y0) / (y1 - y0) * (t[i] - t[i - 1])
}

/// Time at which `y` falls through `level` at or after row `i` (interpolated).
fn crossing_after(t: &[f64], y: &[f64], mut i: usize, level: f64) -> f64 {
    while i + 1 < y.len() && y[i + 1] >= level {
        i += 1;
    }
    if i + 1 == y.len() || y[i] < level {
        return t[i];
    }
    let (y0, y1) = (y[i], y[i + 1]);
    t[i] + (y0 - level) / (y0 - y1) * (t[i + 1] - t[i])
}

/// Linear interpolation of `y(t)` at `at`, clamped to the ends.
pub(crate) fn interp(t: &[f64], y: &[f64], at: f64) -> f64 {
    let j = t.partition_point(|&x| x < at);
    if j == 0 {
        return y[0];
    }
    if j >= t.len() {
        return y[y.len() - 1];
    }
    let w = (at - t[j - 1]) / (t[j] - t[j - 1]);
    y[j - 1] + w * (y[j] - y[j - 1])
}

/// Centred moving median over `width` rows (shrinking at the ends).
pub(crate) fn moving_median(y: &[f64], width: usize) -> Vec<f64> {
    let h = width / 2;
    (0..y.len())
        .map(|i| percentile(&y[i.saturating_sub(h)..(i + h + 1).min(y.len())], 0.5))
        .collect()
}

/// The `q` quantile (nearest rank) of `y`; 0 for an empty slice.
pub(crate) fn percentile(y: &[f64], q: f64) -> f64 {
    if y.is_empty() {
        return 0.0;
    }
    let mut v = y.to_vec();
    v.sort_by(f64::total_cmp);
    v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
}

/// `a - b` wrapped to (-pi, pi].
pub(crate) fn angle_diff(a: f64, b: f64) -> f64 {
    crate::math::wrap_pi(a - b)
}

/// Circular mean and circular standard deviation `sqrt(-2 ln R)` of angles, rad.
pub(crate) fn circular_mean_std(a: &[f64]) -> (f64, f64) {
    let (s, c) = a
        .iter()
        .fold((0.0, 0.0), |(s, c), x| (s + x.sin(), c + x.cos()));
    let n = a.len().max(1) as f64;
    let r = (s.hypot(c) / n).clamp(1e-12, 1.0);
    (s.atan2(c), (-2.0 * r.ln()).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circular_statistics_wrap_around_pi() {
        let (m, s) = circular_mean_std(&[3.1, -3.1]);
        assert!((m.abs() - std::f64::consts::PI).abs() < 1e-9);
        assert!(s < 0.1);
        assert!((angle_diff(-3.1, 3.1) - (2.0 * std::f64::consts::PI - 6.2)).abs() < 1e-12);
    }

    #[test]
    fn crossings_interpolate_between_rows() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [0.0, 2.0, 4.0, 2.0, 0.0];
        assert!((crossing_before(&t, &y, 2, 1.0) - 0.5).abs() < 1e-12);
        assert!((crossing_after(&t, &y, 2, 1.0) - 3.5).abs() < 1e-12);
        assert!((interp(&t, &y, 2.5) - 3.0).abs() < 1e-12);
    }
}
