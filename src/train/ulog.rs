//! PX4 flight logs (ULog, read with PX4's `px4-ulog` crate): the electrical power of a flight,
//! or why the log cannot give one. The first step of fitting a vehicle from its own logs: a log
//! is used only where it holds a measured battery current, a flight, long enough, without
//! holes in the power record.
//!
//! Topics read: `battery_status` (`voltage_v`, `current_a`; every instance that measures a
//! current: a vehicle may carry several packs) and `vehicle_land_detected` (`landed`, each value
//! holding until the next). PX4 writes `current_a = -1` where no current is measured, as
//! simulation (SITL) logs do.

use super::log_checks::{MIN_CURRENT_A, PowerLog, PowerRecord, Refusal, airborne_power};
use px4_ulog::full_parser::{MultiId, SomeVec};
use std::collections::HashMap;
use std::path::Path;

type Topic = HashMap<String, SomeVec>;

/// Reads the ULog at `path`: its airborne power, or why it has none.
pub fn read_power_log(path: &Path) -> Result<PowerLog, Refusal> {
    let text = path
        .to_str()
        .ok_or_else(|| Refusal::Unreadable("the path is not UTF-8".into()))?;
    let parsed = px4_ulog::full_parser::read_file(text)
        .map_err(|e| Refusal::Unreadable(format!("ULog: {e}")))?;
    let instances = |name: &str| -> Vec<&Topic> {
        let mut v: Vec<(&MultiId, &Topic)> = parsed
            .messages
            .get(name)
            .map(|m| m.iter().collect())
            .unwrap_or_default();
        v.sort_by_key(|(id, _)| id.value());
        v.into_iter().map(|(_, t)| t).collect()
    };
    let batteries = instances("battery_status");
    if batteries.is_empty() {
        return Err(Refusal::NoBatteryCurrent(
            "the log has no battery_status topic".into(),
        ));
    }
    let packs: Vec<PowerRecord> = batteries.iter().filter_map(|t| pack(t)).collect();
    if packs.is_empty() {
        return Err(Refusal::NoBatteryCurrent(format!(
            "battery_status.current_a is never above {MIN_CURRENT_A} A (-1 means not measured, as in simulation logs)"
        )));
    }
    let land = instances("vehicle_land_detected");
    let Some(land) = land.first() else {
        return Err(Refusal::NoFlight(
            "the log has no vehicle_land_detected topic to tell flight from ground".into(),
        ));
    };
    let airborne = airborne_intervals_s(land);
    airborne_power(
        &packs,
        &airborne,
        "battery_status",
        !parsed.completeness.is_incomplete(),
    )
}

/// The power record of a `battery_status` instance, if it measures a current.
fn pack(t: &Topic) -> Option<PowerRecord> {
    PowerRecord::measured(
        timestamps_s(t)?,
        &floats(t.get("voltage_v")?)?,
        &floats(t.get("current_a")?)?,
    )
}

/// The intervals with `landed` false, s: each sample holds until the next (the last until the
/// topic's last sample).
fn airborne_intervals_s(land: &Topic) -> Vec<(f64, f64)> {
    let landed: Vec<bool> = match land.get("landed") {
        Some(SomeVec::Bool(b)) => b.clone(),
        Some(SomeVec::UInt8(u)) => u.iter().map(|&x| x != 0).collect(),
        _ => return Vec::new(),
    };
    let Some(ts) = timestamps_s(land) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (k, w) in ts.windows(2).enumerate() {
        if !landed[k] {
            match out.last_mut() {
                Some((_, end)) if *end == w[0] => *end = w[1],
                _ => out.push((w[0], w[1])),
            }
        }
    }
    out
}

fn timestamps_s(t: &Topic) -> Option<Vec<f64>> {
    match t.get("timestamp")? {
        SomeVec::UInt64(us) => Some(us.iter().map(|&u| u as f64 / 1e6).collect()),
        _ => None,
    }
}

fn floats(v: &SomeVec) -> Option<Vec<f64>> {
    match v {
        SomeVec::Float(x) => Some(x.iter().map(|&a| a as f64).collect()),
        SomeVec::Double(x) => Some(x.clone()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Landed, airborne from 1 s to 4 s, landed: one interval, each sample holding until the
    /// next.
    #[test]
    fn airborne_intervals_hold_each_landed_sample() {
        let land: Topic = [
            (
                "timestamp".to_string(),
                SomeVec::UInt64(vec![0, 1_000_000, 4_000_000, 6_000_000]),
            ),
            (
                "landed".to_string(),
                SomeVec::Bool(vec![true, false, true, true]),
            ),
        ]
        .into_iter()
        .collect();
        assert_eq!(airborne_intervals_s(&land), vec![(1.0, 4.0)]);
    }
}
