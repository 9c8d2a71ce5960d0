//! The MAVLink waypoint text format, `QGC WPL 110`: a header line, then one item per line
//! (`seq current frame command p1 p2 p3 p4 lat lon alt autocontinue`, tab or space
//! separated). Item 0 is home (its altitude AMSL), as ArduPilot and Mission Planner write it.
//! Lines starting with `#` are comments, as ArduPilot, pymavlink and MAVSDK read them.

use super::mavlink::{Autopilot, Home, MissionItem, route_of_items};
use super::{MAX_ITEMS, Mission, MissionError};

const HEADER: &str = "QGC WPL 110";

pub fn parse(text: &str) -> Result<Mission, MissionError> {
    let mut lines = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'));
    match lines.next() {
        Some(HEADER) => {}
        Some(other) => {
            return Err(MissionError::whole(format!(
                "the first line is '{}', not '{HEADER}'",
                crate::plain_words::short_quote(other)
            )));
        }
        None => {
            return Err(MissionError::whole(format!(
                "the file is empty; a mission starts with the line '{HEADER}'"
            )));
        }
    }
    // Counted before any item is read: memory stays bounded by the limit, not the file.
    let lines: Vec<&str> = lines.take(MAX_ITEMS + 1).collect();
    if lines.len() > MAX_ITEMS {
        return Err(MissionError::whole(format!(
            "more than {MAX_ITEMS} items; {}",
            crate::json_budget::NOT_READ
        )));
    }
    let items = lines
        .iter()
        .enumerate()
        .map(|(index, line)| item(index, line))
        .collect::<Result<Vec<_>, _>>()?;
    let Some((home, rest)) = items.split_first() else {
        return Err(MissionError::whole("no items: item 0 (home) is needed"));
    };
    let [.., lat_deg, lon_deg, amsl_m] = home.params;
    if !(lat_deg.is_finite() && lon_deg.is_finite()) || (lat_deg == 0.0 && lon_deg == 0.0) {
        return Err(MissionError {
            at: "items[0]".into(),
            detail: "home (item 0) needs its latitude and longitude".into(),
        });
    }
    let home = Home {
        lat_deg,
        lon_deg,
        amsl_m,
    };
    route_of_items(rest, home, None, Autopilot::ArduPilot)
}

/// Line `index` (after the header) as a mission item; its sequence number must be `index`.
fn item(index: usize, line: &str) -> Result<MissionItem, MissionError> {
    let at = || format!("items[{index}]");
    let fields: Vec<&str> = line.split_whitespace().collect();
    if fields.len() != 12 {
        return Err(MissionError {
            at: at(),
            detail: format!(
                "has {} fields; a QGC WPL 110 line has 12 (seq current frame command p1..p7 autocontinue)",
                fields.len()
            ),
        });
    }
    let number = |k: usize, what: &str| {
        fields[k].parse::<f64>().map_err(|_| MissionError {
            at: at(),
            detail: format!("{what} '{}' is not a number", fields[k]),
        })
    };
    let whole = |k: usize, what: &str| {
        fields[k].parse::<u32>().map_err(|_| MissionError {
            at: at(),
            detail: format!("{what} '{}' is not a whole number", fields[k]),
        })
    };
    let seq = whole(0, "sequence number")?;
    if seq as usize != index {
        return Err(MissionError {
            at: at(),
            detail: format!("sequence number {seq} out of order (expected {index})"),
        });
    }
    let frame = whole(2, "frame")?;
    let command = u16::try_from(whole(3, "command")?).map_err(|_| MissionError {
        at: at(),
        detail: format!(
            "command {} is not a MAVLink command (at most 65535)",
            fields[3]
        ),
    })?;
    let mut params = [0.0; 7];
    for (k, p) in params.iter_mut().enumerate() {
        *p = number(4 + k, &format!("param{}", k + 1))?;
    }
    Ok(MissionItem {
        index,
        command,
        frame: u8::try_from(frame).map_err(|_| MissionError {
            at: at(),
            detail: format!("frame {frame} is not a MAVLink frame"),
        })?,
        params,
    })
}
