//! ArduPilot flight logs (DataFlash `.bin`, read with the `ardupilot-binlog` crate): the
//! electrical power of a flight, or why the log cannot give one, by the same checks as PX4's
//! ([`super::log_checks`]).
//!
//! Messages read: `BAT` (`Volt`, `Curr`; one pack per `Inst` or `Instance` where the log has
//! several) or, in logs before ArduPilot 3.6, `CURR` (`Volt`, `Curr`); and `EV`, ArduPilot's
//! log events (`AP_Logger` `LogEvent`): the vehicle is airborne from `NOT_LANDED` (28) until
//! `LAND_COMPLETE` (18) or `DISARMED` (11), the last flight to the log's end. A log that starts
//! in the air has no `NOT_LANDED`: it is refused, since nothing in it tells that start from
//! a vehicle on the ground (ArduCopter also logs `LAND_COMPLETE` at boot).

use super::log_checks::{PowerLog, PowerRecord, Refusal, airborne_power};
use std::collections::BTreeMap;
use std::path::Path;

/// `LogEvent` ids (stable across ArduPilot versions: never reused).
const EV_DISARMED: i64 = 11;
const EV_LAND_COMPLETE: i64 = 18;
const EV_NOT_LANDED: i64 = 28;

/// One pack's battery records as read.
#[derive(Default)]
struct Samples {
    t_s: Vec<f64>,
    volt: Vec<f64>,
    amp: Vec<f64>,
}

/// What the reader keeps of a log.
#[derive(Default)]
struct Records {
    /// By pack instance.
    packs: BTreeMap<i64, Samples>,
    /// The battery message's name (`BAT` or `CURR`).
    battery: Option<&'static str>,
    /// (time s, event id) of the landing events.
    events: Vec<(f64, i64)>,
    first_s: Option<f64>,
    last_s: f64,
}

/// Reads the DataFlash log at `path`: its airborne power, or why it has none.
pub fn read_power_log(path: &Path) -> Result<PowerLog, Refusal> {
    let file = ardupilot_binlog::File::open(path)
        .map_err(|e| Refusal::Unreadable(format!("DataFlash: {e}")))?;
    let entries = file
        .entries()
        .map_err(|e| Refusal::Unreadable(format!("DataFlash: {e}")))?;
    let mut r = Records::default();
    let mut complete = true;
    let mut messages = 0usize;
    for entry in entries {
        let Ok(e) = entry else {
            // A log cut short (a card pulled, a crash) keeps what it held.
            complete = false;
            break;
        };
        messages += 1;
        r.add(&e);
    }
    if messages == 0 || r.first_s.is_none() {
        return Err(Refusal::Unreadable(
            "DataFlash: no timestamped message (not an ArduPilot .bin log?)".into(),
        ));
    }
    let Some(record) = r.battery else {
        return Err(Refusal::NoBatteryCurrent(
            "the log has no BAT or CURR message".into(),
        ));
    };
    let packs: Vec<PowerRecord> = std::mem::take(&mut r.packs)
        .into_values()
        .filter_map(|p| PowerRecord::measured(p.t_s, &p.volt, &p.amp))
        .collect();
    if packs.is_empty() {
        return Err(Refusal::NoBatteryCurrent(format!(
            "{record}.Curr is never above {} A",
            super::log_checks::MIN_CURRENT_A
        )));
    }
    if !r.events.iter().any(|&(_, id)| id == EV_NOT_LANDED) {
        return Err(Refusal::NoFlight(
            "the log has no take-off (EV NOT_LANDED): on the ground, or begun in the air".into(),
        ));
    }
    airborne_power(&packs, &r.airborne_intervals_s(), record, complete)
}

impl Records {
    fn add(&mut self, e: &ardupilot_binlog::Entry) {
        let Some(us) = e.timestamp_usec else {
            return;
        };
        let t = us as f64 / 1e6;
        self.first_s.get_or_insert(t);
        self.last_s = self.last_s.max(t);
        match e.name.as_str() {
            name @ ("BAT" | "CURR") => {
                let name = if name == "BAT" { "BAT" } else { "CURR" };
                // A log has one of the two; BAT wins where a transition log has both.
                if self.battery == Some("BAT") && name == "CURR" {
                    return;
                }
                self.battery = Some(name);
                let (Some(v), Some(i)) = (e.get_f64("Volt"), e.get_f64("Curr")) else {
                    return;
                };
                let inst = e.get_i64("Inst").or(e.get_i64("Instance")).unwrap_or(0);
                let p = self.packs.entry(inst).or_default();
                p.t_s.push(t);
                p.volt.push(v);
                p.amp.push(i);
            }
            "EV" => {
                if let Some(id @ (EV_DISARMED | EV_LAND_COMPLETE | EV_NOT_LANDED)) = e.get_i64("Id")
                {
                    self.events.push((t, id));
                }
            }
            _ => {}
        }
    }

    /// Airborne from each `NOT_LANDED` to the next landing; the last flight, if never landed,
    /// to the log's end.
    fn airborne_intervals_s(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        let mut since: Option<f64> = None;
        for &(t, id) in &self.events {
            match (id, since) {
                (EV_NOT_LANDED, None) => since = Some(t),
                (EV_LAND_COMPLETE | EV_DISARMED, Some(a)) => {
                    out.push((a, t));
                    since = None;
                }
                _ => {}
            }
        }
        if let Some(a) = since {
            out.push((a, self.last_s));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn records(events: &[(f64, i64)]) -> Records {
        Records {
            events: events.to_vec(),
            first_s: Some(10.0),
            last_s: 100.0,
            ..Records::default()
        }
    }

    /// A flight from take-off to landing; a log that ends in the air; two flights; landings
    /// without a take-off (at boot, or a log begun in the air) give no flight.
    #[test]
    fn landing_events_give_the_airborne_intervals() {
        let ev = |e: &[(f64, i64)]| records(e).airborne_intervals_s();
        assert_eq!(
            ev(&[(20.0, 28), (80.0, 18), (81.0, 11)]),
            vec![(20.0, 80.0)]
        );
        assert_eq!(ev(&[(30.0, 28)]), vec![(30.0, 100.0)]);
        assert_eq!(
            ev(&[(30.0, 28), (40.0, 18), (60.0, 28)]),
            vec![(30.0, 40.0), (60.0, 100.0)]
        );
        assert!(ev(&[(12.0, 18), (50.0, 11)]).is_empty());
    }
}
