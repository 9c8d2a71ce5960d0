//! Behaviours of the flight profiles, each against the calibrated constant it comes from: the
//! turn in place at a corner, the descent rate by height, ground speed held in head and tail
//! winds (dji_waypoint) against airspeed held (airspeed_hold).

use crate::common::still_air;

use flightrisk::sim::{FlightOutcome, SimParams, simulate_flight};
use flightrisk::vehicle::{FlightProfile, VehicleParams, calibration};
use rand::SeedableRng;

fn fly(
    points: &[[f64; 3]],
    speed: f64,
    profile: FlightProfile,
    wind_from_deg: f64,
    wind_mps: f64,
) -> FlightOutcome {
    let vehicle = VehicleParams {
        accel_noise_std_mps2: 0.0,
        ..VehicleParams::default()
    };
    let scn = still_air::scenario(
        points,
        speed,
        profile,
        vehicle,
        (wind_from_deg, wind_mps),
        SimParams::default(),
    );
    let out = simulate_flight(&scn, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
    assert_eq!(out.failure, None);
    out
}

/// Time during which the vehicle's heading changes while it stays within `r` m of `p`.
fn yaw_time_near(out: &FlightOutcome, p: [f64; 2], r: f64) -> f64 {
    out.samples
        .windows(2)
        .filter(|w| {
            let s = &w[0];
            (s.p_m.x - p[0]).hypot(s.p_m.y - p[1]) < r
                && (w[1].attitude.yaw_rad - s.attitude.yaw_rad).abs() > 1e-4
        })
        .map(|w| w[1].t_s - w[0].t_s)
        .sum()
}

#[test]
fn dji_waypoint_stops_and_turns_in_place_at_a_corner_at_the_calibrated_rate() {
    // East 100 m, then north 100 m: a 90 degree corner at (100, 0).
    let pts = [[0.0, 0.0, 30.0], [100.0, 0.0, 30.0], [100.0, 100.0, 30.0]];
    let out = fly(&pts, 8.0, FlightProfile::DjiWaypoint, 0.0, 0.0);
    let rate = calibration::m100().waypoint.corner_yaw_rate_dps;
    let t = yaw_time_near(&out, [100.0, 0.0], 1.5);
    let expected = 90.0 / rate;
    assert!(
        (t - expected).abs() < 0.3 + 0.15 * expected,
        "turned in place for {t:.2} s, expected about {expected:.2} s"
    );
    // It leaves the corner facing the next leg (north: yaw 90 degrees).
    let leaving = out
        .samples
        .iter()
        .find(|s| s.p_m.y > 1.5)
        .expect("flies the second leg");
    assert!((leaving.attitude.yaw_rad.to_degrees() - 90.0).abs() < 5.0);
}

#[test]
fn dji_waypoint_descends_fast_up_high_and_slowly_near_the_ground() {
    let pts = [[0.0, 0.0, 80.0], [0.0, 0.0, 5.0]];
    let out = fly(&pts, 8.0, FlightProfile::DjiWaypoint, 0.0, 0.0);
    let w = calibration::m100().waypoint;
    let rate_at = |h: f64| {
        let s = out
            .samples
            .iter()
            .min_by(|a, b| (a.p_m.z - h).abs().total_cmp(&(b.p_m.z - h).abs()))
            .unwrap();
        -s.v_mps.z
    };
    let high = rate_at(w.descent_fast_above_m + 10.0);
    let low = rate_at(w.descent_slow_below_m - 3.0);
    assert!(
        (high - w.descent_fast_mps).abs() < 0.15,
        "{high} m/s up high"
    );
    assert!(
        (low - w.descent_slow_mps).abs() < 0.15,
        "{low} m/s near the ground"
    );
    // airspeed_hold: one rate at every height.
    let out = fly(&pts, 8.0, FlightProfile::AirspeedHold, 0.0, 0.0);
    let mid = out.samples.iter().find(|s| s.p_m.z < 12.0).unwrap();
    assert!((-mid.v_mps.z - 2.5).abs() < 0.15);
}

/// Ground speed of the middle of a 300 m leg east.
fn cruise_ground_speed(profile: FlightProfile, wind_from_deg: f64) -> f64 {
    let pts = [[0.0, 0.0, 30.0], [300.0, 0.0, 30.0]];
    let out = fly(&pts, 8.0, profile, wind_from_deg, 4.0);
    let s = out
        .samples
        .iter()
        .min_by(|a, b| (a.p_m.x - 150.0).abs().total_cmp(&(b.p_m.x - 150.0).abs()))
        .unwrap();
    s.v_mps.x
}

#[test]
fn dji_waypoint_holds_ground_speed_in_head_and_tail_wind_airspeed_hold_holds_airspeed() {
    // Wind from the east is a headwind on a leg east; from the west a tailwind.
    for from in [90.0, 270.0] {
        let v = cruise_ground_speed(FlightProfile::DjiWaypoint, from);
        assert!(
            (v - 8.0).abs() < 0.2,
            "dji_waypoint, wind from {from}: {v} m/s"
        );
    }
    let head = cruise_ground_speed(FlightProfile::AirspeedHold, 90.0);
    let tail = cruise_ground_speed(FlightProfile::AirspeedHold, 270.0);
    assert!(
        (head - 4.0).abs() < 0.3 && (tail - 12.0).abs() < 0.3,
        "{head} {tail}"
    );
}
