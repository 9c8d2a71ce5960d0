//! A route as GeoJSON (RFC 7946): a LineString, a Feature holding one, or a FeatureCollection
//! of exactly one such Feature. Positions are `[lon, lat, height]` and need the height; the
//! first is the take-off point. Heights are above it (`"altitude_reference": "take-off"`, the
//! default) or above mean sea level (`"amsl"`: the first position, on the ground, is
//! subtracted). Optional Feature properties, per position in arrays as long as the
//! coordinates (`null` for none): `hover_s`, and `speed_mps` (from that position on; a single
//! number sets it for the whole route).

use super::{MissionError, MissionSource, MissionWaypoint, Source};
use crate::json_budget;
use geojson::{GeoJson, GeometryValue, JsonObject};
use serde::Deserialize;
use serde_json::Value;

pub fn parse(source: MissionSource<'_>) -> Result<Vec<MissionWaypoint>, MissionError> {
    let g = match source {
        MissionSource::Text(t) => json_budget::parse_str(t, json_budget::MAX_MISSION_VALUES)
            .and_then(GeoJson::deserialize)
            .map_err(geojson::Error::from),
        MissionSource::Json(v) => GeoJson::deserialize(v).map_err(geojson::Error::from),
    }
    .map_err(|e| MissionError::whole(json_budget::refusal("not GeoJSON", &e)))?;
    let (geometry, properties) = match g {
        GeoJson::Geometry(g) => (Some(g), None),
        GeoJson::Feature(f) => (f.geometry, f.properties),
        GeoJson::FeatureCollection(c) => match <[_; 1]>::try_from(c.features) {
            Ok([f]) => (f.geometry, f.properties),
            Err(fs) => {
                return Err(MissionError::whole(format!(
                    "a FeatureCollection of {} features; a route is one LineString feature",
                    fs.len()
                )));
            }
        },
    };
    let coordinates = match geometry.map(|g| g.value) {
        Some(GeometryValue::LineString { coordinates }) => coordinates,
        Some(other) => {
            return Err(MissionError {
                at: "geometry".into(),
                detail: format!("a {}; a route is a LineString", other.type_name()),
            });
        }
        None => {
            return Err(MissionError {
                at: "geometry".into(),
                detail: "missing; a route is a LineString".into(),
            });
        }
    };
    let props = properties.unwrap_or_default();
    let n = coordinates.len();
    let hover = per_position(&props, "hover_s", n)?;
    let speed = per_position(&props, "speed_mps", n)?;
    let amsl = altitude_is_amsl(&props)?;
    let mut ground_m = None;
    coordinates
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let at = || format!("coordinates[{k}]");
            let &[lon_deg, lat_deg, height_m] = p.as_slice() else {
                return Err(MissionError {
                    at: at(),
                    detail: format!(
                        "has {} values; a route's positions are [longitude, latitude, height]",
                        p.len()
                    ),
                });
            };
            if !crate::math::is_wgs84(lat_deg, lon_deg) {
                return Err(MissionError {
                    at: at(),
                    detail: format!("[{lon_deg}, {lat_deg}] is not WGS84 [longitude, latitude]"),
                });
            }
            let base = if amsl {
                *ground_m.get_or_insert(height_m)
            } else {
                0.0
            };
            Ok(MissionWaypoint {
                lat_deg,
                lon_deg,
                alt_m: height_m - base,
                hover_s: hover[k].unwrap_or(0.0),
                speed_mps: speed[k],
                ground_wait_s: None,
                release: false,
                from: Source::Coordinate(k),
            })
        })
        .collect()
}

/// Whether heights are AMSL (`altitude_reference`).
fn altitude_is_amsl(props: &JsonObject) -> Result<bool, MissionError> {
    match props.get("altitude_reference") {
        None => Ok(false),
        Some(Value::String(s)) if s == "take-off" => Ok(false),
        Some(Value::String(s)) if s == "amsl" => Ok(true),
        Some(other) => Err(MissionError {
            at: "properties.altitude_reference".into(),
            detail: format!("{other} is not \"take-off\" or \"amsl\""),
        }),
    }
}

/// Property `name` per position: absent, one number for all, or an array of numbers (or
/// nulls) as long as the coordinates.
fn per_position(
    props: &JsonObject,
    name: &str,
    n: usize,
) -> Result<Vec<Option<f64>>, MissionError> {
    let at = format!("properties.{name}");
    let bad = |detail: String| MissionError {
        at: at.clone(),
        detail,
    };
    match props.get(name) {
        None | Some(Value::Null) => Ok(vec![None; n]),
        Some(Value::Number(x)) => Ok(vec![x.as_f64(); n]),
        Some(Value::Array(values)) if values.len() == n => values
            .iter()
            .map(|v| match v {
                Value::Null => Ok(None),
                Value::Number(x) => Ok(x.as_f64()),
                other => Err(bad(format!("{other} is not a number or null"))),
            })
            .collect(),
        Some(Value::Array(values)) => Err(bad(format!(
            "has {} values for {n} positions",
            values.len()
        ))),
        Some(other) => Err(bad(format!(
            "{other} is not a number or an array of numbers"
        ))),
    }
}
