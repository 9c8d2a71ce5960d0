//! PX4 flight logs (ULog, read with PX4's `px4-ulog` crate): the electrical power of a flight,
//! or why the log cannot give one. The first step of fitting a vehicle from its own logs: a log
//! is used only where it holds a measured battery current, a flight, long enough, without
//! holes in the power record.
//!
//! Topics read: `battery_status` (`voltage_v`, `current_a`; every instance that measures a
//! current: a vehicle may carry several packs) and `vehicle_land_detected` (`landed`, each value
//! holding until the next). PX4 writes `current_a = -1` where no current is measured, as
//! simulation (SITL) logs do.

use super::log_checks::{MAX_POWER_GAP_S, MIN_AIRBORNE_S, Refusal};
use px4_ulog::full_parser::{MultiId, SomeVec};
use std::collections::HashMap;
use std::path::Path;

/// A current above this is measured, A (below it: PX4's -1 "not measured", or noise on the
/// bench).
const MIN_CURRENT_A: f64 = 0.1;
/// What a usable log holds.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerLog {
    /// Time airborne, s.
    pub airborne_s: f64,
    /// Electrical energy drawn while airborne, every measuring pack summed, kJ.
    pub airborne_energy_kj: f64,
    /// Packs that measure a current.
    pub packs: usize,
    /// Whether the file ended cleanly (a truncated log keeps what it held).
    pub complete: bool,
}

impl PowerLog {
    /// Mean electrical power while airborne, W.
    pub fn mean_power_w(&self) -> f64 {
        1e3 * self.airborne_energy_kj / self.airborne_s
    }
}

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
    let packs: Vec<Pack> = batteries.iter().filter_map(|t| Pack::of(t)).collect();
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
    let airborne_s: f64 = airborne.iter().map(|(a, b)| b - a).sum();
    if airborne_s == 0.0 {
        return Err(Refusal::NoFlight(
            "vehicle_land_detected.landed holds throughout".into(),
        ));
    }
    if airborne_s < MIN_AIRBORNE_S {
        return Err(Refusal::TooShort { airborne_s });
    }
    for pack in &packs {
        if let Some((gap_s, at_s)) = pack.largest_gap_within(&airborne)
            && gap_s > MAX_POWER_GAP_S
        {
            return Err(Refusal::ClockGap {
                record: "battery_status",
                gap_s,
                at_s,
            });
        }
    }
    let airborne_energy_kj = packs.iter().map(|p| p.energy_within_kj(&airborne)).sum();
    Ok(PowerLog {
        airborne_s,
        airborne_energy_kj,
        packs: packs.len(),
        complete: !parsed.completeness.is_incomplete(),
    })
}

/// One pack's power samples: time s, power W.
struct Pack {
    t_s: Vec<f64>,
    power_w: Vec<f64>,
}

impl Pack {
    /// The pack of a `battery_status` instance, if it measures a current.
    fn of(t: &Topic) -> Option<Self> {
        let (ts, v, i) = (
            timestamps_s(t)?,
            floats(t.get("voltage_v")?)?,
            floats(t.get("current_a")?)?,
        );
        if !i.iter().any(|&a| a > MIN_CURRENT_A) {
            return None;
        }
        let power_w = v.iter().zip(&i).map(|(v, i)| v * i.max(0.0)).collect();
        Some(Self { t_s: ts, power_w })
    }

    /// The largest interval between samples that overlaps an airborne interval, and where it
    /// starts, s (counting the silence from the take-off to the first sample, and from the
    /// last to the landing).
    fn largest_gap_within(&self, airborne: &[(f64, f64)]) -> Option<(f64, f64)> {
        airborne
            .iter()
            .flat_map(|&(a, b)| {
                let inside: Vec<f64> = self
                    .t_s
                    .iter()
                    .copied()
                    .filter(|t| (a..=b).contains(t))
                    .collect();
                let edges = std::iter::once(a).chain(inside).chain(std::iter::once(b));
                edges
                    .collect::<Vec<_>>()
                    .windows(2)
                    .map(|w| (w[1] - w[0], w[0]))
                    .collect::<Vec<_>>()
            })
            .max_by(|x, y| x.0.total_cmp(&y.0))
    }

    /// Energy over the airborne intervals, kJ: each sample's power holds until the next.
    fn energy_within_kj(&self, airborne: &[(f64, f64)]) -> f64 {
        let mut j = 0.0;
        for k in 0..self.t_s.len().saturating_sub(1) {
            let (t0, t1) = (self.t_s[k], self.t_s[k + 1]);
            let overlap: f64 = airborne
                .iter()
                .map(|&(a, b)| (t1.min(b) - t0.max(a)).max(0.0))
                .sum();
            j += self.power_w[k] * overlap;
        }
        j / 1e3
    }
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

    /// Landed, airborne from 1 s to 4 s, landed: one interval. The battery's samples at 0, 2,
    /// 2.5 and 5 s leave the flight's longest silence from the last sample inside it (2.5 s) to
    /// the landing: 1.5 s. The energy holds each sample's power over the airborne part of its
    /// interval.
    #[test]
    fn airborne_time_gaps_and_energy_hold_each_sample() {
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
        let airborne = airborne_intervals_s(&land);
        assert_eq!(airborne, vec![(1.0, 4.0)]);
        let pack = Pack {
            t_s: vec![0.0, 2.0, 2.5, 5.0],
            power_w: vec![100.0, 200.0, 300.0, 400.0],
        };
        assert_eq!(pack.largest_gap_within(&airborne), Some((1.5, 2.5)));
        // 100 W over 1-2 s, 200 W over 2-2.5 s, 300 W over 2.5-4 s.
        let j = 100.0 + 200.0 * 0.5 + 300.0 * 1.5;
        assert!((pack.energy_within_kj(&airborne) - j / 1e3).abs() < 1e-12);
    }
}
