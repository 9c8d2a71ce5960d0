//! The training-data readers on the real files: the raw release format yields the processed
//! columns with the physical meanings the simulator reproduces.

use crate::common;

use flightrisk::train::{data, raw, resample};

#[test]
fn raw_sample_derives_processed_features_with_the_documented_signs() {
    let Some(dir) = common::data_dir() else {
        return;
    };
    let f = raw::load_raw_flight(&dir.join("m100-energy/raw-sample/6.csv"), 6, 1.2, 0.0).unwrap();
    // Rows above 7 m: 980 of the file's rows (the processed release keeps the same ones).
    assert_eq!(f.rows.len(), 980);
    assert!(
        (f.time_s[0] - 7.21).abs() < 1e-9,
        "first kept row at {}",
        f.time_s[0]
    );
    // Reference rows computed independently with NumPy/SciPy (`Rotation.from_quat(q).as_euler('xyz')`)
    // from the same file: (row, time s, aoa rad, airspeed_x m/s, airspeed_y m/s, power W).
    let reference = [
        (
            0,
            7.21,
            0.044987053142607314,
            -2.656950941798534,
            1.9571947726691281,
            468.0241770407302,
        ),
        (
            250,
            44.7,
            -0.050372006173647454,
            4.474340122880305,
            -3.3675331322302138,
            439.04378515786084,
        ),
        (
            600,
            97.09,
            -0.08646939172967616,
            5.723379279025717,
            -2.3838891046579356,
            439.53884464847215,
        ),
        (
            979,
            154.0,
            0.04946908788203069,
            -2.3405787753143357,
            -0.530746129813233,
            375.35910523897473,
        ),
    ];
    for (i, t, aoa, ax, ay, p) in reference {
        let r = &f.rows[i];
        assert!((f.time_s[i] - t).abs() < 1e-9);
        assert!(
            (r.aoa_rad as f64 - aoa).abs() < 1e-6,
            "aoa row {i}: {} vs {aoa}",
            r.aoa_rad
        );
        assert!(
            (r.airspeed_x_mps as f64 - ax).abs() < 1e-5,
            "airspeed_x row {i}"
        );
        assert!(
            (r.airspeed_y_mps as f64 - ay).abs() < 1e-5,
            "airspeed_y row {i}"
        );
        assert!((f.power_w[i] - p).abs() < 1e-6, "power row {i}");
    }
    // Cruise rows: the nose is pitched down (aoa < 0), the sign the simulator reproduces.
    let cruise: Vec<_> = f.rows.iter().filter(|r| r.airspeed_x_mps > 4.0).collect();
    let mean_aoa = cruise.iter().map(|r| r.aoa_rad as f64).sum::<f64>() / cruise.len() as f64;
    assert!(mean_aoa < -0.02, "mean aoa in cruise {mean_aoa}");
    // Components recombine to the anemometer's magnitude.
    for r in &f.rows {
        assert!((r.airspeed_x_mps.hypot(r.airspeed_y_mps) - r.airspeed_mps).abs() < 1e-4);
    }
}

#[test]
fn processed_flight_resamples_to_the_model_period() {
    let Some(dir) = common::data_dir() else {
        return;
    };
    let f = data::load_flight(&dir.join("m100-energy"), 10).unwrap();
    let r = resample::resample(&f, 0.1);
    let span = f.time_s[f.time_s.len() - 1] - f.time_s[0];
    assert_eq!(r.rows.len(), (span / 0.1).floor() as usize + 1);
    // Energy is preserved by linear resampling to well under a per cent.
    let e = |t: &[f64], p: &[f64]| {
        t.windows(2)
            .zip(p.windows(2))
            .map(|(t, p)| 0.5 * (p[0] + p[1]) * (t[1] - t[0]))
            .sum::<f64>()
    };
    let (a, b) = (e(&f.time_s, &f.power_w), e(&r.time_s, &r.power_w));
    assert!((a - b).abs() / a < 0.005, "{a} J vs {b} J");
}

/// The committed `vehicles/m100/vehicle.json` is what `flightrisk vehicle manifest` writes from
/// the data and models/: its envelope is the training and validation flights', not typed in.
#[test]
fn the_committed_m100_manifest_is_what_the_command_writes() {
    let Some(dir) = common::data_dir() else {
        return;
    };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let split: flightrisk::train::split::Split =
        serde_json::from_str(&std::fs::read_to_string(root.join("models/split.json")).unwrap())
            .unwrap();
    let written = flightrisk::train::vehicle_manifest::m100(
        &dir.join("m100-energy"),
        &split,
        "models/split.json",
        &root.join("models"),
    )
    .unwrap();
    assert_eq!(
        &written,
        flightrisk::vehicle::registry::m100(),
        "vehicles/m100/vehicle.json is stale: run `flightrisk vehicle manifest`"
    );
    let e = &written.envelope;
    assert_eq!(e.flights, 141);
    assert_eq!(e.commanded_speed_mps, [4.0, 12.0]);
    assert_eq!(e.commanded_altitude_m, [25.0, 100.0]);
    assert!(
        e.wind_speed_mps[1] > 5.0 && e.wind_speed_mps[1] < 15.0,
        "{e:?}"
    );
    assert!(e.flight_duration_s[1] < 300.0, "{e:?}");
}
