//! Loader of the processed Matrice 100 flights (one CSV per flight; columns documented in the
//! data set's README): Rodrigues et al., "In-flight positional and energy use data set of a DJI
//! Matrice 100 quadcopter for small package delivery", Scientific Data 8, 155 (2021),
//! doi:10.1038/s41597-021-00930-x, data doi:10.1184/R1/12683453 (CC BY 4.0).

use crate::energy::FeatureRow;
use std::path::{Path, PathBuf};

/// One flight's rows as the data set gives them (irregular sampling).
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    pub id: u32,
    pub time_s: Vec<f64>,
    pub rows: Vec<FeatureRow>,
    pub power_w: Vec<f64>,
    /// Heading `theta`, rad (for cutting sections at yaw changes).
    pub theta_rad: Vec<f64>,
    pub density_kgpm3: f64,
    pub payload_kg: f64,
}

/// Failure to read the data.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("cannot read {path}: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

#[derive(serde::Deserialize)]
struct CsvRow {
    time: f64,
    airspeed: f64,
    vertspd: f64,
    psi: f64,
    aoa: f64,
    theta: f64,
    diffalt: f64,
    density: f64,
    payload: f64,
    power: f64,
    airspeed_x: f64,
    airspeed_y: f64,
}

/// Every column of one processed flight, for replaying it (the energy models need only
/// [`Flight`]). Units as in the data set's README; angles in radians.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightLog {
    pub flight: Flight,
    /// Altitude above the flight's first altitude, m (`diffalt`).
    pub height_m: Vec<f64>,
    /// Minus the anemometer's airflow angle, rad (`psi`).
    pub psi_rad: Vec<f64>,
}

/// Reads `flights/<id>.csv` under the data folder.
pub fn load_flight(dir: &Path, id: u32) -> Result<Flight, DataError> {
    load_log(dir, id).map(|l| l.flight)
}

/// Reads `flights/<id>.csv` with every column.
pub fn load_log(dir: &Path, id: u32) -> Result<FlightLog, DataError> {
    let path = dir.join("flights").join(format!("{id}.csv"));
    let read = |e: &dyn std::fmt::Display| DataError::Read {
        path: path.clone(),
        reason: e.to_string(),
    };
    let mut rdr = csv::Reader::from_path(&path).map_err(|e| read(&e))?;
    let mut f = Flight {
        id,
        time_s: vec![],
        rows: vec![],
        power_w: vec![],
        theta_rad: vec![],
        density_kgpm3: 0.0,
        payload_kg: 0.0,
    };
    let (mut height_m, mut psi_rad) = (vec![], vec![]);
    for rec in rdr.deserialize::<CsvRow>() {
        let r = rec.map_err(|e| read(&e))?;
        f.time_s.push(r.time);
        f.rows.push(FeatureRow {
            airspeed_mps: r.airspeed as f32,
            airspeed_x_mps: r.airspeed_x as f32,
            airspeed_y_mps: r.airspeed_y as f32,
            vertspd_mps: r.vertspd as f32,
            aoa_rad: r.aoa as f32,
        });
        f.power_w.push(r.power);
        f.theta_rad.push(r.theta);
        f.density_kgpm3 = r.density;
        f.payload_kg = r.payload;
        height_m.push(r.diffalt);
        psi_rad.push(r.psi);
    }
    if f.rows.is_empty() {
        return Err(DataError::Invalid {
            path,
            reason: "no rows".into(),
        });
    }
    if f.time_s
        .windows(2)
        .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(DataError::Invalid {
            path,
            reason: "time is not strictly increasing".into(),
        });
    }
    Ok(FlightLog {
        flight: f,
        height_m,
        psi_rad,
    })
}

/// One row of `flight-sheet.csv`: what was commanded.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetEntry {
    pub flight: u32,
    /// Route number as the sheet gives it (`"5"` for the triangle; text for tests).
    pub route: String,
    /// Commanded altitude, m.
    pub altitude_m: f64,
    /// Commanded (ground) speed, m/s.
    pub speed_mps: f64,
    /// Payload, kg.
    pub payload_kg: f64,
}

/// Reads `flight-sheet.csv` (by column position: its header carries units and odd characters);
/// rows without a flight number, speed or altitude are skipped.
pub fn load_sheet(dir: &Path) -> Result<Vec<SheetEntry>, DataError> {
    Ok(sheet_rows(dir)?
        .into_iter()
        .filter_map(|r| {
            let num = |i: usize| r.get(i).and_then(|s| s.trim().parse::<f64>().ok());
            let (flight, altitude_m, speed_mps) = (num(0)?, num(5)?, num(6)?);
            Some(SheetEntry {
                flight: flight as u32,
                route: r.get(1).unwrap_or("").trim().to_string(),
                altitude_m,
                speed_mps,
                payload_kg: num(7).unwrap_or(0.0) / 1000.0,
            })
        })
        .collect())
}

/// Every flight the sheet has a row for, commanded altitude and speed one number or not
/// (a test flight at `25-50-100-25` m has a row, but no [`SheetEntry`]).
pub fn sheet_flights(dir: &Path) -> Result<Vec<u32>, DataError> {
    Ok(sheet_rows(dir)?
        .iter()
        .filter_map(|r| r.get(0)?.trim().parse().ok())
        .collect())
}

fn sheet_rows(dir: &Path) -> Result<Vec<csv::StringRecord>, DataError> {
    let path = dir.join("flight-sheet.csv");
    let read = |e: &dyn std::fmt::Display| DataError::Read {
        path: path.clone(),
        reason: e.to_string(),
    };
    csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(&path)
        .map_err(|e| read(&e))?
        .records()
        .map(|r| r.map_err(|e| read(&e)))
        .collect()
}

/// Ids of all flights present under the data folder, ascending.
pub fn flight_ids(dir: &Path) -> Result<Vec<u32>, DataError> {
    let flights = dir.join("flights");
    let entries = std::fs::read_dir(&flights).map_err(|e| DataError::Read {
        path: flights.clone(),
        reason: e.to_string(),
    })?;
    let mut ids: Vec<u32> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| e.path().file_stem()?.to_str()?.parse().ok())
        .collect();
    ids.sort_unstable();
    Ok(ids)
}
