//! What a flight log must hold to fit a vehicle, whatever its format: a measured battery
//! current, a flight, long enough, without holes in the power record. [`Refusal`] says what a
//! log lacks; each reader (PX4 ULog, the Matrice 100 CSV) checks its own records against it.

use super::data::FlightLog;

/// Airborne time a log needs to tell anything about a vehicle's power, s.
pub const MIN_AIRBORNE_S: f64 = 60.0;
/// A silence in the power record longer than this while airborne is a hole in the energy, s
/// (PX4 logs `battery_status` at 2 to 10 Hz, the Matrice 100 CSVs hold 10 Hz rows).
pub const MAX_POWER_GAP_S: f64 = 2.0;
/// Height a flight must rise above its first sample, m (below: carried about, or on the bench).
pub const MIN_CLIMB_M: f64 = 2.0;

/// Why a log cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("not a readable log: {0}")]
    Unreadable(String),
    #[error("no battery current: {0}")]
    NoBatteryCurrent(String),
    #[error("no flight: {0}")]
    NoFlight(String),
    #[error("too short: {airborne_s:.1} s airborne, at least {MIN_AIRBORNE_S} s needed")]
    TooShort { airborne_s: f64 },
    #[error(
        "clock gap: {record} silent for {gap_s:.2} s at {at_s:.1} s while airborne (at most {MAX_POWER_GAP_S} s)"
    )]
    ClockGap {
        record: &'static str,
        gap_s: f64,
        at_s: f64,
    },
}

/// Checks a Matrice 100 CSV flight (its rows are the airborne record: the data set's logs
/// start at take-off and end at landing).
pub fn check_m100(log: &FlightLog) -> Result<(), Refusal> {
    let f = &log.flight;
    let (Some(first), Some(last)) = (f.time_s.first(), f.time_s.last()) else {
        return Err(Refusal::NoFlight("the file has no rows".into()));
    };
    if !f.power_w.iter().any(|&p| p >= super::MIN_VALID_POWER_W) {
        return Err(Refusal::NoBatteryCurrent(format!(
            "the power (battery voltage x current) is never above {} W",
            super::MIN_VALID_POWER_W
        )));
    }
    let climb_m = log
        .height_m
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    if climb_m < MIN_CLIMB_M {
        return Err(Refusal::NoFlight(format!(
            "the height never rises {MIN_CLIMB_M} m above the first row's (at most {climb_m:.2} m)"
        )));
    }
    let airborne_s = last - first;
    if airborne_s < MIN_AIRBORNE_S {
        return Err(Refusal::TooShort { airborne_s });
    }
    if let Some((gap_s, at_s)) = f
        .time_s
        .windows(2)
        .map(|w| (w[1] - w[0], w[0] - first))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        && gap_s > MAX_POWER_GAP_S
    {
        return Err(Refusal::ClockGap {
            record: "the rows",
            gap_s,
            at_s,
        });
    }
    Ok(())
}
