//! Replay of real flights: the route reconstruction on a synthetic flight of known geometry, and
//! a handful of held-out test flights replayed with the shipped profile and model, whose energy
//! bias must stay within +-3 %.

use crate::common;

use flightrisk::energy::FeatureRow;
use flightrisk::replay::run::{FlightSet, ReplayConstants, Setting, WindMode, load_case, replay};
use flightrisk::replay::validate::{calibrated_sensor, reliable};
use flightrisk::replay::wind::estimate_wind;
use flightrisk::replay::{ReconstructedRoute, reconstruct};
use flightrisk::sim::{RunCount, SimParams, simulate_flight};
use flightrisk::train::data::{Flight, FlightLog, load_sheet};
use flightrisk::vehicle::{FlightProfile, VehicleParams};
use rand::SeedableRng;

/// A flight simulated with the dji_waypoint profile and its anemometer, written as the data
/// set's columns (heading = yaw - 90 degrees: counter-clockwise from North), rows from 7 m up.
fn synthetic_log(points: &[[f64; 3]], speed: f64) -> FlightLog {
    let scn = common::still_air::scenario(
        points,
        speed,
        FlightProfile::DjiWaypoint,
        VehicleParams::default(),
        (0.0, 0.0),
        SimParams {
            sample_period_s: 0.1,
            ..SimParams::default()
        },
    );
    let out = simulate_flight(&scn, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
    assert_eq!(out.failure, None);
    let samples: Vec<_> = out.samples.iter().filter(|s| s.p_m.z > 7.0).collect();
    let reader = scn.anemometer.reader();
    let rows: Vec<FeatureRow> = samples
        .iter()
        .map(|s| FeatureRow::from_sample(s, &reader))
        .collect();
    FlightLog {
        flight: Flight {
            id: 0,
            time_s: samples.iter().map(|s| s.t_s).collect(),
            rows,
            power_w: vec![400.0; samples.len()],
            theta_rad: samples
                .iter()
                .map(|s| {
                    flightrisk::math::wrap_pi(s.attitude.yaw_rad - std::f64::consts::FRAC_PI_2)
                })
                .collect(),
            density_kgpm3: 1.2,
            payload_kg: 0.0,
        },
        height_m: samples.iter().map(|s| s.p_m.z).collect(),
        psi_rad: vec![0.0; samples.len()],
    }
}

fn assert_recovered(route: &ReconstructedRoute, corners: &[[f64; 2]]) {
    assert_eq!(route.legs.len(), corners.len() - 1, "{route:?}");
    for (k, c) in corners.iter().enumerate().skip(1) {
        let p = route.waypoints_m[k + 1];
        let err = (p[0] - c[0]).hypot(p[1] - c[1]);
        assert!(err < 2.0, "corner {k} off by {err:.2} m: {p:?} vs {c:?}");
    }
}

#[test]
fn a_synthetic_triangle_of_known_geometry_is_recovered_within_2_m() {
    // Route 5's triangle, climb to 50 m, back over the take-off point, descent to 7 m.
    let c = [[0.0, 0.0], [128.2, 57.7], [31.0, -112.3], [0.0, 0.0]];
    for speed in [4.0, 8.0, 12.0] {
        let mut pts = vec![[0.0, 0.0, 5.0]];
        pts.extend(c.iter().map(|p| [p[0], p[1], 50.0]));
        pts.push([0.0, 0.0, 6.0]);
        let log = synthetic_log(&pts, speed);
        let route = reconstruct(&log, speed);
        assert!(route.problems.is_empty(), "{:?}", route.problems);
        assert_recovered(&route, &c);
    }
}

#[test]
fn held_out_test_flights_replay_within_3_percent_energy_bias() {
    let Some(dir) = common::data_dir() else {
        return;
    };
    let dir = dir.join("m100-energy");
    let split: flightrisk::train::split::Split =
        serde_json::from_str(&std::fs::read_to_string("models/split.json").unwrap()).unwrap();
    let sheet = load_sheet(&dir).unwrap();
    let model = flightrisk::energy::load_model(std::path::Path::new("models/s-tcn.json")).unwrap();
    let sensor = calibrated_sensor();
    let constants = ReplayConstants::committed();
    let mut errors = Vec::new();
    // The first eight reliable triangle flights of the test set: 4 to 12 m/s, 25 to 100 m.
    for id in &split.test {
        let Some(entry) = sheet.iter().find(|e| e.flight == *id && e.route == "5") else {
            continue;
        };
        let case = load_case(&dir, entry.clone(), FlightSet::Test).unwrap();
        if !reliable(&case) {
            continue;
        }
        let wind = estimate_wind(&case.route, &sensor);
        let setting = Setting {
            profile: FlightProfile::DjiWaypoint,
            wind: WindMode::Estimated,
            runs: RunCount::new(4).unwrap(),
            prediction_error: false,
            ideal_anemometer: false,
        };
        let r = replay(&case, setting, wind.as_ref(), model.as_ref(), &constants, 7).unwrap();
        errors.push(r.energy_error());
        if errors.len() == 8 {
            break;
        }
    }
    assert_eq!(errors.len(), 8);
    let bias = errors.iter().sum::<f64>() / errors.len() as f64;
    assert!(
        bias.abs() < 0.03,
        "energy bias {:+.2} % over {:?}",
        100.0 * bias,
        errors
    );
}
