//! The PX4 log reader on real logs written by others (`tests/data/ulog`): every pyulog sample
//! is refused with its reason, and a real quadrotor flight gives its airborne energy.

use flightrisk::train::ulog::{Refusal, read_power_log};
use std::path::PathBuf;

fn log(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/ulog")
        .join(name)
}

/// Each of pyulog's sample logs, and why it cannot fit a vehicle: two have no battery topic,
/// two are simulations whose current reads -1 (not measured), one is a 1.15 s hop.
#[test]
fn every_pyulog_sample_is_refused_with_its_reason() {
    let refusal = |name: &str| read_power_log(&log(name)).expect_err(name);
    for name in ["sample.ulg", "sample_appended_multiple.ulg"] {
        let r = refusal(name);
        assert!(
            matches!(&r, Refusal::NoBatteryCurrent(why) if why.contains("no battery_status")),
            "{name}: {r}"
        );
    }
    for name in [
        "sample_logging_tagged_and_default_params.ulg",
        "sample_px4_events.ulg",
    ] {
        let r = refusal(name);
        assert!(
            matches!(&r, Refusal::NoBatteryCurrent(why) if why.contains("never above 0.1 A")),
            "{name}: {r}"
        );
    }
    // Take-off detected at 22.68 s, landing at 23.83 s (the log's own messages).
    match refusal("sample_log_small.ulg") {
        Refusal::TooShort { airborne_s } => {
            assert!((airborne_s - 1.15).abs() < 0.05, "{airborne_s}")
        }
        r => panic!("sample_log_small.ulg: {r}"),
    }
}

/// A real flight: airborne time and energy as pyulog gives them (85.57 s, 44.22 kJ: the
/// battery's voltage x current, each sample held to the next, over the time
/// `vehicle_land_detected` says it was airborne).
#[test]
fn a_real_quadrotor_flight_gives_its_airborne_energy() {
    let p = read_power_log(&log("quadrotor_local.ulg")).unwrap();
    assert!((p.airborne_s - 85.57).abs() < 0.01, "{p:?}");
    assert!((p.airborne_energy_kj - 44.219).abs() < 0.01, "{p:?}");
    assert_eq!(p.packs, 1);
    assert!(p.complete);
    assert!((400.0..700.0).contains(&p.mean_power_w()), "{p:?}");
}

/// A file that is not a ULog is refused as unreadable, not a crash.
#[test]
fn a_file_that_is_not_a_ulog_is_refused() {
    let r = read_power_log(&log("README.md")).expect_err("a README is no log");
    assert!(matches!(r, Refusal::Unreadable(_)), "{r}");
}
