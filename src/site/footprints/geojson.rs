//! Building footprints from GeoJSON (RFC 7946) Polygons and MultiPolygons.

use super::{FootprintError, RawBuilding, refuse, ring_of};
use crate::json_budget;
use crate::plain_words::for_people;

/// Building footprints from a GeoJSON FeatureCollection (or one Feature) of Polygons and
/// MultiPolygons (one building per polygon), heights from `height`, `height_m` or
/// `building:levels` properties.
pub fn read_geojson(text: &str) -> Result<Vec<RawBuilding>, FootprintError> {
    let value = json_budget::parse_str(text, json_budget::MAX_BUILDINGS_VALUES)
        .map_err(|e| refuse("", json_budget::refusal("not JSON", &e)))?;
    if let Some(crs) = value.get("crs") {
        let name = crs["properties"]["name"].as_str().unwrap_or("");
        if !(name.contains("CRS84") || name.ends_with("4326")) {
            return Err(refuse(
                "crs",
                format!(
                    "'{name}' is not WGS84; reproject to EPSG:4326 (RFC 7946 has no crs member)"
                ),
            ));
        }
    }
    let features: Vec<geojson::Feature> = match serde_json::from_value::<geojson::GeoJson>(value)
        .map_err(|e| refuse("", format!("not GeoJSON: {}", for_people(&e.to_string()))))?
    {
        geojson::GeoJson::FeatureCollection(c) => c.features,
        geojson::GeoJson::Feature(f) => vec![f],
        geojson::GeoJson::Geometry(_) => {
            return Err(refuse(
                "",
                "a bare geometry has no heights; give Features with height properties",
            ));
        }
    };
    let mut out = Vec::new();
    for (i, f) in features.iter().enumerate() {
        let id = format!("feature {i}");
        let props = f.properties.clone().unwrap_or_default();
        let text_of = |k: &str| match props.get(k) {
            Some(serde_json::Value::String(s)) => Some(s.clone()),
            Some(serde_json::Value::Number(n)) => Some(n.to_string()),
            _ => None,
        };
        let height = text_of("height").or_else(|| text_of("height_m"));
        let levels = text_of("building:levels");
        let polygons = match f.geometry.as_ref().map(|g| &g.value) {
            Some(geojson::GeometryValue::Polygon { coordinates }) => vec![coordinates.clone()],
            Some(geojson::GeometryValue::MultiPolygon { coordinates }) => coordinates.clone(),
            Some(other) => {
                return Err(refuse(
                    id,
                    format!(
                        "a {}; a footprint is a Polygon or MultiPolygon",
                        other.type_name()
                    ),
                ));
            }
            None => return Err(refuse(id, "no geometry")),
        };
        for (k, rings) in polygons.into_iter().enumerate() {
            let id = if k == 0 {
                id.clone()
            } else {
                format!("{id} polygon {k}")
            };
            let Some(outer) = rings.first() else {
                return Err(refuse(id, "a polygon without rings"));
            };
            let points = outer
                .iter()
                .map(|p| match p.as_slice() {
                    [lon, lat, ..] => Ok((*lon, *lat)),
                    _ => Err(refuse(&id, "a position needs longitude and latitude")),
                })
                .collect::<Result<Vec<_>, _>>()?;
            let (outer, unclosed) = ring_of(&id, points)?;
            out.push(RawBuilding {
                id,
                outer,
                holes: rings.len() - 1,
                unclosed,
                height: height.clone(),
                levels: levels.clone(),
            });
        }
    }
    Ok(out)
}
