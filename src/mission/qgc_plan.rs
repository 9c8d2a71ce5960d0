//! QGroundControl `.plan` files: JSON with `mission.items` (MAVLink items as `SimpleItem`s,
//! patterns as `ComplexItem`s), `mission.plannedHomePosition` `[lat, lon, AMSL m]` and the
//! multirotor cruise speed `mission.hoverSpeed`, its `geoFence` and `rallyPoints`. Format:
//! QGroundControl's "Plan File Format" (file version 1, mission version 2).

use super::mavlink::{Autopilot, Home, MissionItem, route_of_items};
use super::{Mission, MissionError, MissionSource};
use crate::json_budget;
use crate::plain_words::for_people;
use serde::Deserialize;
use serde_json::Value;

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct PlanFile {
    file_type: String,
    mission: PlanMission,
    #[serde(default)]
    geo_fence: Option<Value>,
    #[serde(default)]
    rally_points: Option<Value>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct PlanMission {
    version: u32,
    items: Vec<Value>,
    planned_home_position: Vec<Option<f64>>,
    #[serde(default)]
    hover_speed: Option<f64>,
    #[serde(default)]
    vehicle_type: Option<u32>,
    #[serde(default)]
    firmware_type: Option<u32>,
}

/// MAV_TYPE values of multirotors (quad, coaxial, hexa, octo, tri, dodeca, deca).
const MULTIROTORS: [u32; 7] = [2, 3, 13, 14, 15, 29, 44];

pub fn parse(source: MissionSource<'_>) -> Result<Mission, MissionError> {
    let plan: PlanFile = match source {
        MissionSource::Text(t) => json_budget::parse_str(t, json_budget::MAX_MISSION_VALUES)
            .and_then(PlanFile::deserialize),
        MissionSource::Json(v) => PlanFile::deserialize(v),
    }
    .map_err(|e| MissionError::whole(json_budget::refusal("not a QGroundControl plan", &e)))?;
    if plan.file_type != "Plan" {
        return Err(MissionError::whole(format!(
            "fileType is '{}', not 'Plan'",
            plan.file_type
        )));
    }
    let m = plan.mission;
    if m.version != 2 {
        return Err(MissionError::whole(format!(
            "mission version {} is not supported (QGroundControl writes 2)",
            m.version
        )));
    }
    if let Some(t) = m.vehicle_type.filter(|t| !MULTIROTORS.contains(t)) {
        return Err(MissionError::whole(format!(
            "vehicleType {t} is not a multirotor; this service assesses multirotors"
        )));
    }
    let home = match m.planned_home_position[..] {
        [Some(lat_deg), Some(lon_deg), _] if lat_deg == 0.0 && lon_deg == 0.0 => {
            return Err(MissionError {
                at: "plannedHomePosition".into(),
                detail: "is latitude 0, longitude 0 (null island): the plan has no home; set it in the ground station".into(),
            });
        }
        [Some(lat_deg), Some(lon_deg), amsl] => Home {
            lat_deg,
            lon_deg,
            amsl_m: amsl.unwrap_or(0.0),
        },
        _ => {
            return Err(MissionError {
                at: "plannedHomePosition".into(),
                detail: "needs [latitude, longitude, AMSL altitude]".into(),
            });
        }
    };
    let mut items = Vec::with_capacity(m.items.len());
    for (index, v) in m.items.iter().enumerate() {
        match v["type"].as_str() {
            Some("ComplexItem") => {
                for inner in expanded_items(index, v)? {
                    items.push(simple_item(index, inner)?);
                }
            }
            _ => items.push(simple_item(index, v)?),
        }
    }
    let geofence = super::geofence::Geofence::from_plan(plan.geo_fence.as_ref())?;
    let rally_points = super::geofence::rally_points(plan.rally_points.as_ref())?;
    Ok(Mission {
        geofence,
        rally_points,
        ..route_of_items(
            &items,
            home,
            m.hover_speed.filter(|v| *v > 0.0),
            Autopilot::of_firmware_type(m.firmware_type),
        )?
    })
}

/// The simple items a `ComplexItem` (survey, corridor scan, structure scan) carries as QGC
/// wrote them: `TransectStyleComplexItem.Items` (surveys and corridor scans) or `Items`
/// (structure scans). The ground station generated them; a pattern without them is refused by
/// name (generating transects is the ground station's work).
fn expanded_items(index: usize, v: &Value) -> Result<&[Value], MissionError> {
    let kind = v["complexItemType"].as_str().unwrap_or("unknown");
    let items = v["TransectStyleComplexItem"]["Items"]
        .as_array()
        .or_else(|| v["Items"].as_array());
    match items {
        Some(items) if !items.is_empty() => Ok(items),
        _ => Err(MissionError {
            at: format!("items[{index}]"),
            detail: format!(
                "complex item '{kind}' carries no expanded items (TransectStyleComplexItem.Items): patterns are not generated here; save the plan from QGroundControl, which writes them, or give them as simple items"
            ),
        }),
    }
}

/// A `SimpleItem` as a MAVLink item (also the items inside a complex item, which name it).
fn simple_item(index: usize, v: &Value) -> Result<MissionItem, MissionError> {
    let at = || format!("items[{index}]");
    match v["type"].as_str() {
        Some("SimpleItem") => {}
        other => {
            return Err(MissionError {
                at: at(),
                detail: format!("item type {other:?} is neither SimpleItem nor ComplexItem"),
            });
        }
    }
    #[derive(Deserialize)]
    struct Simple {
        command: u16,
        frame: u8,
        params: Vec<Option<f64>>,
    }
    let s = Simple::deserialize(v).map_err(|e| MissionError {
        at: at(),
        detail: format!("not a mission item: {}", for_people(&e.to_string())),
    })?;
    if s.params.len() != 7 {
        return Err(MissionError {
            at: at(),
            detail: format!("has {} params; MAVLink items have 7", s.params.len()),
        });
    }
    let mut params = [f64::NAN; 7];
    for (p, v) in params.iter_mut().zip(&s.params) {
        *p = v.unwrap_or(f64::NAN);
    }
    Ok(MissionItem {
        index,
        command: s.command,
        frame: s.frame,
        params,
    })
}
