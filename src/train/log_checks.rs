//! What a flight log must hold to fit a vehicle, whatever its format: a measured battery
//! current, a flight, long enough, without holes in the power record. [`Refusal`] says what a
//! log lacks; each reader (PX4 ULog, the Matrice 100 CSV) checks its own records against it.

use super::data::FlightLog;
use super::split::Split;

/// Airborne time a log needs to tell anything about a vehicle's power, s.
pub const MIN_AIRBORNE_S: f64 = 60.0;
/// A silence in the power record longer than this while airborne is a hole in the energy, s
/// (PX4 logs `battery_status` at 2 to 10 Hz, the Matrice 100 CSVs hold 10 Hz rows).
pub const MAX_POWER_GAP_S: f64 = 2.0;
/// Height a flight must rise above its first sample, m (below: carried about, or on the bench).
pub const MIN_CLIMB_M: f64 = 2.0;

/// A current above this is measured, A (below it: PX4's -1 "not measured", a sensor wired
/// backwards, or noise on the bench).
pub const MIN_CURRENT_A: f64 = 0.1;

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

/// One pack's power samples: time s, power W.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerRecord {
    t_s: Vec<f64>,
    power_w: Vec<f64>,
}

impl PowerRecord {
    /// Voltage x current at each time, if the current is ever measured (above
    /// [`MIN_CURRENT_A`]); a negative current (charging, or noise) counts as none.
    pub fn measured(t_s: Vec<f64>, volt: &[f64], amp: &[f64]) -> Option<Self> {
        if t_s.len() != volt.len()
            || t_s.len() != amp.len()
            || !amp.iter().any(|&a| a > MIN_CURRENT_A)
        {
            return None;
        }
        let power_w = volt.iter().zip(amp).map(|(v, i)| v * i.max(0.0)).collect();
        Some(Self { t_s, power_w })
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

/// The checks every format shares once its readers have the packs that measure a current and
/// the airborne intervals (s): a flight, long enough, no silence in any pack's `record` longer
/// than [`MAX_POWER_GAP_S`] while airborne; then the airborne energy.
pub fn airborne_power(
    packs: &[PowerRecord],
    airborne: &[(f64, f64)],
    record: &'static str,
    complete: bool,
) -> Result<PowerLog, Refusal> {
    let airborne_s: f64 = airborne.iter().map(|(a, b)| b - a).sum();
    if airborne_s == 0.0 {
        return Err(Refusal::NoFlight(
            "the log never says the vehicle left the ground".into(),
        ));
    }
    if airborne_s < MIN_AIRBORNE_S {
        return Err(Refusal::TooShort { airborne_s });
    }
    for pack in packs {
        if let Some((gap_s, at_s)) = pack.largest_gap_within(airborne)
            && gap_s > MAX_POWER_GAP_S
        {
            return Err(Refusal::ClockGap {
                record,
                gap_s,
                at_s,
            });
        }
    }
    Ok(PowerLog {
        airborne_s,
        airborne_energy_kj: packs.iter().map(|p| p.energy_within_kj(airborne)).sum(),
        packs: packs.len(),
        complete,
    })
}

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

/// Every flight of the split that passes the checks, and the refused ones with their reason.
pub fn usable_split(
    logs_dir: &std::path::Path,
    split: &Split,
) -> anyhow::Result<(Split, Vec<(String, Refusal)>)> {
    let mut refused = Vec::new();
    let mut keep = |ids: &[u32]| -> Vec<u32> {
        ids.iter()
            .copied()
            .filter(|&id| {
                let file = format!("flights/{id}.csv");
                // Files are named as in the logs folder: the fit's report goes where the
                // folder does not (a package served, an upload's job).
                let verdict = super::data::load_log(logs_dir, id)
                    .map_err(|e| {
                        let shown = e.to_string();
                        let prefix = format!("{}/", logs_dir.display());
                        Refusal::Unreadable(shown.replace(&prefix, ""))
                    })
                    .and_then(|log| check_m100(&log));
                match verdict {
                    Ok(()) => true,
                    Err(why) => {
                        refused.push((file, why));
                        false
                    }
                }
            })
            .collect()
    };
    let usable = Split {
        train: keep(&split.train),
        validation: keep(&split.validation),
        test: keep(&split.test),
        random: keep(&split.random),
        seed: split.seed,
    };
    anyhow::ensure!(
        !usable.train.is_empty() && !usable.validation.is_empty() && !usable.test.is_empty(),
        "too few usable flights: {} train, {} validation, {} test (each set needs one)",
        usable.train.len(),
        usable.validation.len(),
        usable.test.len()
    );
    Ok((usable, refused))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Airborne from 1 s to 4 s; the battery's samples at 0, 2, 2.5 and 5 s leave the flight's
    /// longest silence from the last sample inside it (2.5 s) to the landing: 1.5 s. The energy
    /// holds each sample's power over the airborne part of its interval.
    #[test]
    fn gaps_and_energy_hold_each_sample() {
        let airborne = [(1.0, 4.0)];
        let pack = PowerRecord {
            t_s: vec![0.0, 2.0, 2.5, 5.0],
            power_w: vec![100.0, 200.0, 300.0, 400.0],
        };
        assert_eq!(pack.largest_gap_within(&airborne), Some((1.5, 2.5)));
        // 100 W over 1-2 s, 200 W over 2-2.5 s, 300 W over 2.5-4 s.
        let j = 100.0 + 200.0 * 0.5 + 300.0 * 1.5;
        assert!((pack.energy_within_kj(&airborne) - j / 1e3).abs() < 1e-12);
    }

    /// A pack that never draws more than the threshold, or only negative current (a sensor
    /// wired backwards), measures nothing.
    #[test]
    fn a_pack_without_a_measured_current_is_none() {
        let t = vec![0.0, 1.0];
        assert!(PowerRecord::measured(t.clone(), &[16.0, 16.0], &[0.05, 0.0]).is_none());
        assert!(PowerRecord::measured(t.clone(), &[17.4, 17.4], &[-11.2, -11.3]).is_none());
        let p = PowerRecord::measured(t, &[16.0, 15.0], &[10.0, -1.0]).unwrap();
        assert_eq!(p.power_w, vec![160.0, 0.0]);
    }
}
