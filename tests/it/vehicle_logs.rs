//! The PX4 log reader on real logs written by others (`tests/data/ulog`): every pyulog sample
//! is refused with its reason, and a real quadrotor flight gives its airborne energy.

use flightrisk::train::log_checks::Refusal;
use flightrisk::train::ulog::read_power_log;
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

/// The Matrice 100 CSVs pass the same checks: flight 278 (a random-route flight) has a 5.28 s
/// hole in its rows and is refused; a real training flight passes, and cut to 30 s, without
/// its power, or without its climb it is refused for that reason.
#[test]
fn matrice_100_flights_are_checked_like_any_log() {
    use flightrisk::train::data::load_log;
    use flightrisk::train::log_checks::check_m100;
    let Some(dir) = crate::common::data_dir() else {
        return;
    };
    let dir = dir.join("m100-energy");
    match check_m100(&load_log(&dir, 278).unwrap()) {
        Err(Refusal::ClockGap { gap_s, at_s, .. }) => {
            assert!(
                (gap_s - 5.28).abs() < 0.01 && (at_s - 88.5).abs() < 0.1,
                "{gap_s} {at_s}"
            )
        }
        r => panic!("flight 278: {r:?}"),
    }
    let log = load_log(&dir, 8).unwrap();
    check_m100(&log).unwrap();
    let mut short = log.clone();
    let keep = short
        .flight
        .time_s
        .iter()
        .take_while(|t| **t - log.flight.time_s[0] < 30.0)
        .count();
    short.flight.time_s.truncate(keep);
    short.flight.power_w.truncate(keep);
    short.height_m.truncate(keep);
    assert!(
        matches!(check_m100(&short), Err(Refusal::TooShort { airborne_s }) if airborne_s < 30.0)
    );
    let mut unpowered = log.clone();
    unpowered.flight.power_w.iter_mut().for_each(|p| *p = 0.0);
    assert!(matches!(
        check_m100(&unpowered),
        Err(Refusal::NoBatteryCurrent(_))
    ));
    let mut grounded = log.clone();
    grounded.height_m.iter_mut().for_each(|h| *h = h.min(0.5));
    assert!(matches!(check_m100(&grounded), Err(Refusal::NoFlight(_))));
}

fn dataflash(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/dataflash")
        .join(name)
}

/// Real ArduPilot logs (`tests/data/dataflash`), each refused with its own reason: a current
/// sensor wired backwards, a vehicle on the ground, a log begun in the air.
#[test]
fn ardupilot_logs_are_read_and_refused_with_their_reason() {
    use flightrisk::train::dataflash;
    let refusal = |name: &str| dataflash::read_power_log(&dataflash(name)).expect_err(name);
    for name in ["ardusub-small.BIN", "copter-on-ground-80k.bin"] {
        let r = refusal(name);
        assert!(
            matches!(&r, Refusal::NoBatteryCurrent(why) if why.contains("BAT.Curr is never above 0.1 A")),
            "{name}: {r}"
        );
    }
    let r = refusal("copter-mid-flight.bin");
    assert!(
        matches!(&r, Refusal::NoFlight(why) if why.contains("NOT_LANDED")),
        "copter-mid-flight.bin: {r}"
    );
    // A ULog is not a DataFlash log: unreadable, not a crash.
    let r = dataflash::read_power_log(&log("quadrotor_local.ulg")).expect_err("a ULog");
    assert!(matches!(r, Refusal::Unreadable(_)), "{r}");
}
