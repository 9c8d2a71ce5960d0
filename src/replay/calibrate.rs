//! Fitting the Matrice 100's flight profile on recorded flights: the anemometer, the drag from
//! the cruise pitch, and the waypoint mission's climb, descent, corner yaw, acceleration and
//! braking. Callers pass only training and validation flights (`FlightSet::for_fitting`).

use super::reconstruct::{angle_diff, interp, moving_median, percentile};
use super::run::ReplayCase;
use super::wind::fit_sensor;
use crate::math::GRAVITY_MPS2;
use crate::vehicle::calibration::{AnemometerModel, DragFit, M100Calibration, WaypointFit};
use crate::vehicle::{VehicleParams, calibration};

/// Why no calibration could be fitted.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("no flight to fit on")]
    NoFlights,
    #[error("too few {what} samples ({count})")]
    TooFew { what: &'static str, count: usize },
}

/// Fits every constant on `cases` (all of which must be fitting flights); `generated_by` is the
/// command recorded in the result.
pub fn calibrate(
    cases: &[&ReplayCase],
    generated_by: &str,
) -> Result<M100Calibration, CalibrationError> {
    if cases.is_empty() {
        return Err(CalibrationError::NoFlights);
    }
    debug_assert!(cases.iter().all(|c| c.set.for_fitting()));
    let routes: Vec<_> = cases.iter().map(|c| &c.route).collect();
    let sensor = fit_sensor(&routes).ok_or(CalibrationError::TooFew {
        what: "leg",
        count: 0,
    })?;
    let wash = percentile(
        &cases
            .iter()
            .flat_map(|c| vertical_readings(c))
            .collect::<Vec<_>>(),
        0.5,
    );
    let anemometer = AnemometerModel {
        gain: sensor.gain(),
        angle_bias_deg: sensor.angle_bias_deg(),
        wash_floor_mps: wash,
    };
    let drag = fit_drag(cases, sensor.gain())?;
    let descent = fit_descent(cases)?;
    let previous = calibration::m100().waypoint;
    let median = |v: Vec<f64>, fallback: f64| {
        if v.is_empty() {
            fallback
        } else {
            percentile(&v, 0.5)
        }
    };
    let (climb, climb_decel) = climb_samples(cases);
    let waypoint = WaypointFit {
        accel_mps2: median(ramp_rates(cases, &drag, true), previous.accel_mps2),
        brake_mps2: median(ramp_rates(cases, &drag, false), previous.brake_mps2),
        corner_yaw_rate_dps: median(yaw_rates(cases), previous.corner_yaw_rate_dps),
        climb_mps: median(climb, previous.climb_mps),
        climb_stop_decel_mps2: median(climb_decel, previous.climb_stop_decel_mps2),
        descent_fast_mps: descent.fast_mps,
        descent_fast_above_m: descent.fast_above_m,
        descent_slow_mps: descent.slow_mps,
        descent_slow_below_m: descent.slow_below_m,
    };
    let mut fitted_on: Vec<u32> = cases.iter().map(|c| c.sheet.flight).collect();
    fitted_on.sort_unstable();
    Ok(M100Calibration {
        generated_by: generated_by.to_string(),
        fitted_on_flights: fitted_on,
        drag,
        waypoint,
        anemometer,
    })
}

/// Rows with `from < t < to` of a strictly increasing time axis.
fn rows_between(t: &[f64], from: f64, to: f64) -> std::ops::Range<usize> {
    let a = t.partition_point(|&x| x <= from);
    a..t.partition_point(|&x| x < to).max(a)
}

/// Smoothed anemometer readings of the climb and the descent (more than 3 s from any leg).
fn vertical_readings(c: &ReplayCase) -> Vec<f64> {
    let (Some(first), Some(last)) = (c.route.legs.first(), c.route.legs.last()) else {
        return Vec::new();
    };
    let f = &c.log.flight;
    let r: Vec<f64> = f.rows.iter().map(|r| r.airspeed_mps as f64).collect();
    let smooth = moving_median(&r, 9);
    f.time_s
        .iter()
        .zip(smooth)
        .filter(|(t, _)| **t < first.t_start_s - 3.0 || **t > last.t_end_s + 3.0)
        .map(|(_, s)| s)
        .collect()
}

/// Least squares `m g tan(-pitch) = c u + Cd (1/2 rho A u^2)` over the legs' plateaus, u the
/// anemometer's plateau reading corrected by the sensor gain (non-negative coefficients).
fn fit_drag(cases: &[&ReplayCase], gain: f64) -> Result<DragFit, CalibrationError> {
    let area = VehicleParams::default().drag_area_m2;
    let mass = VehicleParams::default().mass_kg;
    let mut rows: Vec<(f64, f64, f64)> = Vec::new();
    for c in cases {
        let f = &c.log.flight;
        let rho = f.density_kgpm3;
        for leg in &c.route.legs {
            let w = 0.2 * (leg.t_end_s - leg.t_start_s);
            let idx = rows_between(&f.time_s, leg.t_start_s + w, leg.t_end_s - w);
            if idx.len() < 5 {
                continue;
            }
            let pitch = f.rows[idx.clone()]
                .iter()
                .map(|r| r.aoa_rad as f64)
                .sum::<f64>()
                / idx.len() as f64;
            let [x, y] = leg.plateau_air_body_mps;
            let u = x.hypot(y) / gain;
            let force = (mass + f.payload_kg) * GRAVITY_MPS2 * (-pitch).tan();
            rows.push((u, 0.5 * rho * area * u * u, force));
        }
    }
    if rows.len() < 10 {
        return Err(CalibrationError::TooFew {
            what: "cruise leg",
            count: rows.len(),
        });
    }
    let (s11, s12, s22, s1y, s2y) = rows.iter().fold((0.0, 0.0, 0.0, 0.0, 0.0), |a, r| {
        (
            a.0 + r.0 * r.0,
            a.1 + r.0 * r.1,
            a.2 + r.1 * r.1,
            a.3 + r.0 * r.2,
            a.4 + r.1 * r.2,
        )
    });
    let det = s11 * s22 - s12 * s12;
    let (mut lin, mut cd) = ((s1y * s22 - s2y * s12) / det, (s2y * s11 - s1y * s12) / det);
    if cd < 0.0 {
        (lin, cd) = (s1y / s11, 0.0);
    } else if lin < 0.0 {
        (lin, cd) = (0.0, s2y / s22);
    }
    Ok(DragFit {
        linear_kgps: lin,
        drag_coefficient: cd,
        drag_area_m2: area,
    })
}

struct DescentFit {
    fast_mps: f64,
    fast_above_m: f64,
    slow_mps: f64,
    slow_below_m: f64,
}

/// Descent rate against height after the last leg (its first 3 s, the push-over, left out):
/// the piecewise-linear rate(h) of least squares over a grid of knee heights.
fn fit_descent(cases: &[&ReplayCase]) -> Result<DescentFit, CalibrationError> {
    let mut samples: Vec<(f64, f64)> = Vec::new();
    for c in cases {
        let Some(last) = c.route.legs.last() else {
            continue;
        };
        let (t, h) = (&c.log.flight.time_s, &c.log.height_m);
        let mut at = last.t_end_s + 3.0;
        while at + 1.0 < t[t.len() - 1] {
            let rate = (interp(t, h, at - 0.5) - interp(t, h, at + 0.5)) / 1.0;
            if rate > 0.2 {
                samples.push((interp(t, h, at), rate));
            }
            at += 0.5;
        }
    }
    if samples.len() < 50 {
        return Err(CalibrationError::TooFew {
            what: "descent",
            count: samples.len(),
        });
    }
    let mut best: Option<(f64, DescentFit)> = None;
    for lo in (5..=40).map(f64::from) {
        for hi in ((lo as i32 + 2)..=70).map(f64::from) {
            // rate = slow (1 - w) + fast w, linear in (slow, fast).
            let w = |h: f64| ((h - lo) / (hi - lo)).clamp(0.0, 1.0);
            let (mut a, mut b, mut d, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for &(h, r) in &samples {
                let (p, q) = (1.0 - w(h), w(h));
                a += p * p;
                b += p * q;
                d += q * q;
                y1 += p * r;
                y2 += q * r;
            }
            let det = a * d - b * b;
            if det.abs() < 1e-9 {
                continue;
            }
            let (slow, fast) = ((y1 * d - y2 * b) / det, (y2 * a - y1 * b) / det);
            let sse: f64 = samples
                .iter()
                .map(|&(h, r)| (r - slow * (1.0 - w(h)) - fast * w(h)).powi(2))
                .sum();
            if best.as_ref().is_none_or(|(e, _)| sse < *e) {
                best = Some((
                    sse,
                    DescentFit {
                        fast_mps: fast,
                        fast_above_m: hi,
                        slow_mps: slow,
                        slow_below_m: lo,
                    },
                ));
            }
        }
    }
    Ok(best.expect("the grid is not empty").1)
}

/// Climb rates below the top (more than 5 m under it) and the decelerations `v^2 / 2d` over
/// the last 0.5 to 4 m of the climb.
fn climb_samples(cases: &[&ReplayCase]) -> (Vec<f64>, Vec<f64>) {
    let (mut rates, mut decels) = (Vec::new(), Vec::new());
    for c in cases {
        let Some(first) = c.route.legs.first() else {
            continue;
        };
        let (t, h) = (&c.log.flight.time_s, &c.log.height_m);
        let top = interp(t, h, first.t_start_s);
        let mut at = t[0] + 0.5;
        while at + 0.5 < first.t_start_s {
            let rate = interp(t, h, at + 0.5) - interp(t, h, at - 0.5);
            let d = top - interp(t, h, at);
            if d > 5.0 {
                rates.push(rate);
            } else if (0.5..4.0).contains(&d) && rate > 0.2 {
                decels.push(rate * rate / (2.0 * d));
            }
            at += 0.5;
        }
    }
    (rates, decels)
}

/// Yaw rates of the turns in place between legs: 80 % of the heading change over the time
/// from 10 % to 90 % of it, deg/s.
fn yaw_rates(cases: &[&ReplayCase]) -> Vec<f64> {
    let mut out = Vec::new();
    for c in cases {
        let f = &c.log.flight;
        for w in c.route.legs.windows(2) {
            let delta = angle_diff(w[1].heading_rad, w[0].heading_rad);
            if delta.abs() < 0.5 {
                continue;
            }
            let rows = rows_between(&f.time_s, w[0].t_end_s, w[1].t_start_s);
            let progress = |i: usize| angle_diff(f.theta_rad[i], w[0].heading_rad) / delta;
            let t10 = rows.clone().find(|&i| progress(i) > 0.1);
            let t90 = rows.clone().find(|&i| progress(i) > 0.9);
            if let (Some(a), Some(b)) = (t10, t90) {
                let dt = f.time_s[b] - f.time_s[a];
                if dt > 0.2 {
                    out.push(0.8 * delta.abs().to_degrees() / dt);
                }
            }
        }
    }
    out
}

/// Along-track acceleration (`start`) or braking of each leg from the attitude in the middle
/// of the ramp (the half-speed crossing +- 1 s): `a = g tan(|pitch|) -+ F_drag(v/2) / m`, m/s^2.
/// The pitch answers at once where the anemometer's reading of a ramp lags behind it.
fn ramp_rates(cases: &[&ReplayCase], drag: &DragFit, start: bool) -> Vec<f64> {
    let mut out = Vec::new();
    let mass = VehicleParams::default().mass_kg;
    for c in cases {
        let f = &c.log.flight;
        let m = mass + f.payload_kg;
        let u = 0.5 * c.sheet.speed_mps;
        let drag_n = (drag.linear_kgps
            + 0.5 * f.density_kgpm3 * drag.drag_coefficient * drag.drag_area_m2 * u)
            * u;
        for leg in &c.route.legs {
            let at = if start { leg.t_start_s } else { leg.t_end_s };
            let pitch: Vec<f64> = rows_between(&f.time_s, at - 1.0, at + 1.0)
                .map(|i| f.rows[i].aoa_rad as f64)
                .collect();
            if pitch.len() < 4 {
                continue;
            }
            let p = pitch.iter().sum::<f64>() / pitch.len() as f64;
            let a = if start {
                GRAVITY_MPS2 * (-p).tan() - drag_n / m
            } else {
                GRAVITY_MPS2 * p.tan() + drag_n / m
            };
            if a > 0.0 {
                out.push(a);
            }
        }
    }
    out
}
