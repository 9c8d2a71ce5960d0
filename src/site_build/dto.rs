//! Wire types of `POST /v1/sites`: the request (also the stored form of a `site_build` job)
//! and the job's result.

use super::{BuildingsFormat, OwnArea, OwnAreaError, own_area_spec};
use crate::cfd::{OwnSiteOptions, SiteSpec};
use crate::error::FieldError;
use crate::math::GeoOrigin;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Build a site's wind fields from the operator's buildings, with OpenFOAM, as a job. The
/// same as `flightrisk windfield build --buildings FILE --name NAME`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "name": "my-block",
    "buildings": {"format": "geojson", "content": {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"height": "24"}, "geometry": {"type": "Polygon",
         "coordinates": [[[24.9440, 60.1660], [24.9450, 60.1660], [24.9450, 60.1665],
                          [24.9440, 60.1665], [24.9440, 60.1660]]]}}]}},
    "directions": 12, "resolution_m": 5.0
}))]
pub struct SiteBuildRequest {
    /// The new site's name in routes and sweeps: 1 to 40 lower-case letters, digits and `-`;
    /// not a site the server has.
    pub name: String,
    pub buildings: BuildingsDto,
    /// ENU origin of the site; default the buildings' centre, height 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<GeoPointDto>,
    /// Only the buildings in this box; footprints across its edge are cut at it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area: Option<AreaDto>,
    /// Inlet directions, evenly spaced from North, 2 to 36. Default 12.
    #[serde(default = "default_directions")]
    #[schema(minimum = 2, maximum = 36)]
    pub directions: usize,
    /// Wind grid spacing, m, 1 to 50 (the mesh's finest cell at walls). Default 5.
    #[serde(default = "default_resolution")]
    #[schema(minimum = 1, maximum = 50)]
    pub resolution_m: f64,
    /// A seconds-long smoke build (2 directions, a coarse mesh, 10 iterations, no quality
    /// gate): to try the path, not to fly on. Default false.
    #[serde(default)]
    pub tiny: bool,
    /// Where to POST this job's status once it is final (successful, failed or dismissed),
    /// signed with the server's secret (`Flightrisk-Signature-256`); it must lie under one of
    /// the server's `webhook_allow` prefixes (plain `http://`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_length = 2048, format = "uri")]
    pub callback_url: Option<String>,
}

fn default_directions() -> usize {
    12
}

fn default_resolution() -> f64 {
    5.0
}

/// A buildings file. Heights: `height` (m), else `building:levels` x 3 m, else 9 m; the
/// repairs and refusals are in docs/sites.md's "Your own area".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = BuildingsFile)]
pub struct BuildingsDto {
    pub format: BuildingsFormatDto,
    /// The file's text; for `geojson` also the JSON document itself.
    #[schema(schema_with = crate::assess::dto::schemas::buildings_content)]
    #[serde(deserialize_with = "crate::json_budget::buildings_content")]
    pub content: serde_json::Value,
}

/// A buildings file's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = BuildingsFormat)]
pub enum BuildingsFormatDto {
    /// GeoJSON FeatureCollection or Feature of Polygon / MultiPolygon footprints, WGS84.
    Geojson,
    /// OpenStreetMap XML (`.osm`): ways and multipolygon relations tagged `building`.
    Osm,
}

impl From<BuildingsFormatDto> for BuildingsFormat {
    fn from(f: BuildingsFormatDto) -> Self {
        match f {
            BuildingsFormatDto::Geojson => Self::GeoJson,
            BuildingsFormatDto::Osm => Self::Osm,
        }
    }
}

/// A WGS84 point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = GeoPoint)]
pub struct GeoPointDto {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Above the WGS84 ellipsoid, m. Default 0.
    #[serde(default)]
    pub height_m: f64,
}

/// A latitude/longitude box, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = Area)]
pub struct AreaDto {
    pub south_deg: f64,
    pub west_deg: f64,
    pub north_deg: f64,
    pub east_deg: f64,
}

/// A site's quality figures: the worst over its inlet directions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = SiteQuality)]
pub struct QualityDto {
    /// Largest initial residual of any field at the last iteration.
    pub max_residual: f64,
    /// Largest mean |div U| dx / mean |U| of a sampled field (0: solenoidal).
    pub max_relative_divergence: f64,
    /// Largest share of fluid grid nodes the mesh did not reach.
    pub max_unresolved_share: f64,
}

impl From<crate::cfd::QualityFigures> for QualityDto {
    fn from(q: crate::cfd::QualityFigures) -> Self {
        Self {
            max_residual: q.max_residual,
            max_relative_divergence: q.max_relative_divergence,
            max_unresolved_share: q.max_unresolved_share,
        }
    }
}

/// What a finished `site_build` job made.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SiteBuildResult {
    /// What this result is: the job's kind (`JobResult` is told apart by it).
    #[serde(default)]
    #[schema(required = true)]
    pub kind: crate::result_kind::SiteBuildKind,
    /// The site's name, usable in routes and sweeps now.
    pub site: String,
    pub inlet_directions_from_deg: Vec<f64>,
    /// Cells of the largest direction's mesh, and the estimate the request was admitted on.
    pub cells: usize,
    pub estimated_cells: usize,
    pub quality: QualityDto,
    /// Whether the build was held to the quality gate (not for `tiny` builds).
    pub quality_gate_applied: bool,
    /// What importing the buildings repaired: counts, and heights refused by building.
    #[schema(value_type = crate::assess::dto::schemas::JsonDocument)]
    pub import: serde_json::Value,
    /// Wall time of the build, s.
    pub wall_time_s: f64,
    pub links: SiteLinks,
}

/// Where a site's details and wind map are.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct SiteLinks {
    pub site: String,
    pub wind_map: String,
}

impl SiteLinks {
    pub fn of(name: &str) -> Self {
        Self {
            site: format!("/v1/sites/{name}"),
            wind_map: format!("/v1/sites/{name}/wind-map"),
        }
    }
}

/// A site name: 1 to 40 lower-case letters, digits and '-'.
pub fn check_site_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 40
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "'{name}': a site name is 1 to 40 lower-case letters, digits and '-'"
        ))
    }
}

impl SiteBuildRequest {
    /// The build's spec, every invalid field named. Reads and repairs the buildings (cheap
    /// next to the build, but not free for a big extract: call it off the async runtime).
    pub fn spec(&self) -> Result<SiteSpec, Vec<FieldError>> {
        let mut errors = Vec::new();
        let mut bad = |field: &str, detail: String| {
            errors.push(FieldError {
                field: field.into(),
                detail,
            })
        };
        if let Err(e) = check_site_name(&self.name) {
            bad("name", e);
        }
        let origin = self.origin.map(|o| GeoOrigin {
            lat_deg: o.lat_deg,
            lon_deg: o.lon_deg,
            height_m: o.height_m,
        });
        if let Some(o) = self.origin {
            if !crate::math::is_wgs84(o.lat_deg, o.lon_deg) {
                bad(
                    "origin",
                    format!(
                        "({}, {}) is not a WGS84 latitude and longitude",
                        o.lat_deg, o.lon_deg
                    ),
                );
            }
            if !(o.height_m.is_finite() && o.height_m.abs() <= 10_000.0) {
                bad(
                    "origin.height_m",
                    format!("{} m must be within 10 km of the ellipsoid", o.height_m),
                );
            }
        }
        let area = self
            .area
            .map(|a| [a.south_deg, a.west_deg, a.north_deg, a.east_deg]);
        if let Some([s, w, n, e]) = area
            && !(crate::math::is_wgs84(s, w) && crate::math::is_wgs84(n, e) && s < n && w < e)
        {
            bad(
                "area",
                "needs -90 <= south_deg < north_deg <= 90 and -180 <= west_deg < east_deg <= 180"
                    .into(),
            );
        }
        let text = match (&self.buildings.content, self.buildings.format) {
            (serde_json::Value::String(t), _) => Some(t.clone()),
            (json @ serde_json::Value::Object(_), BuildingsFormatDto::Geojson) => {
                Some(json.to_string())
            }
            (_, BuildingsFormatDto::Osm) => {
                bad(
                    "buildings.content",
                    "an OpenStreetMap extract is XML: give it as a string".into(),
                );
                None
            }
            _ => {
                bad(
                    "buildings.content",
                    "the file's text as a string, or a GeoJSON object".into(),
                );
                None
            }
        };
        if !errors.is_empty() {
            return Err(errors);
        }
        let text = text.unwrap_or_default();
        let own = OwnArea {
            buildings: &text,
            format: self.buildings.format.into(),
            source: "the request",
            origin,
            area,
        };
        let options = OwnSiteOptions {
            name: self.name.clone(),
            directions: self.directions,
            resolution_m: self.resolution_m,
            tiny: self.tiny,
        };
        own_area_spec(&own, &options).map_err(|e| {
            let field = match e {
                OwnAreaError::Resolution(_) => "resolution_m",
                OwnAreaError::Directions(_) => "directions",
                OwnAreaError::Buildings(_) => "buildings.content",
            };
            vec![FieldError {
                field: field.into(),
                detail: e.to_string(),
            }]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(json: serde_json::Value) -> SiteBuildRequest {
        serde_json::from_value(json).unwrap()
    }

    fn fields(r: &SiteBuildRequest) -> Vec<String> {
        r.spec().unwrap_err().into_iter().map(|e| e.field).collect()
    }

    const SQUARE: &str = r#"{"type": "FeatureCollection", "features": [{"type": "Feature",
        "properties": {"height": "24"}, "geometry": {"type": "Polygon", "coordinates":
        [[[24.9440, 60.1660], [24.9450, 60.1660], [24.9450, 60.1665], [24.9440, 60.1665],
          [24.9440, 60.1660]]]}}]}"#;

    #[test]
    fn a_request_becomes_a_spec_with_its_defaults() {
        let geojson: serde_json::Value = serde_json::from_str(SQUARE).unwrap();
        for content in [geojson.clone(), serde_json::Value::String(SQUARE.into())] {
            let r = request(serde_json::json!({
                "name": "my-block", "buildings": {"format": "geojson", "content": content}
            }));
            assert_eq!((r.directions, r.resolution_m, r.tiny), (12, 5.0, false));
            let spec = r.spec().unwrap();
            assert_eq!(spec.name, "my-block");
            assert_eq!(spec.buildings.len(), 1);
            assert_eq!(spec.buildings[0].height_m, 24.0);
            assert!(spec.quality_gate);
        }
    }

    /// Two sheds 22 km apart at 1 m: a grid of billions of nodes, which the estimate sizes
    /// without allocating it (a server refuses it by the estimate, not by running out of
    /// memory).
    #[test]
    fn a_huge_area_is_estimated_without_building_its_grid() {
        let shed = |lon: f64| {
            serde_json::json!({"type": "Feature", "properties": {"height": "6"}, "geometry": {
                "type": "Polygon", "coordinates": [[[lon, 60.0], [lon + 0.0002, 60.0],
                [lon + 0.0002, 60.0001], [lon, 60.0001], [lon, 60.0]]]}})
        };
        let r = request(serde_json::json!({
            "name": "far", "resolution_m": 1.0,
            "buildings": {"format": "geojson", "content": {"type": "FeatureCollection",
                "features": [shed(24.0), shed(24.4)]}}
        }));
        let spec = r.spec().unwrap();
        let nodes: usize = spec.grid.size.iter().product();
        assert!(nodes > 1_000_000_000, "{nodes}");
        let cells = crate::cfd::estimated_cells(&spec);
        assert!(cells > 10_000_000_000, "{cells}");
    }

    #[test]
    fn every_bad_field_is_named() {
        let base = serde_json::json!({
            "name": "my-block", "buildings": {"format": "geojson", "content": SQUARE}
        });
        let with = |patch: serde_json::Value| {
            let mut v = base.clone();
            for (k, x) in patch.as_object().unwrap() {
                v[k] = x.clone();
            }
            request(v)
        };
        assert_eq!(
            fields(&with(serde_json::json!({"name": "My Block"}))),
            ["name"]
        );
        assert_eq!(
            fields(&with(
                serde_json::json!({"origin": {"lat_deg": 91.0, "lon_deg": 0.0}})
            )),
            ["origin"]
        );
        assert_eq!(
            fields(&with(
                serde_json::json!({"area": {"south_deg": 60.2, "west_deg": 24.9,
                "north_deg": 60.1, "east_deg": 25.0}})
            )),
            ["area"]
        );
        assert_eq!(
            fields(&with(serde_json::json!({"directions": 40}))),
            ["directions"]
        );
        assert_eq!(
            fields(&with(serde_json::json!({"resolution_m": 0.2}))),
            ["resolution_m"]
        );
        assert_eq!(
            fields(&with(
                serde_json::json!({"buildings": {"format": "osm", "content": {"a": 1}}})
            )),
            ["buildings.content"]
        );
        assert_eq!(
            fields(&with(
                serde_json::json!({"buildings": {"format": "geojson", "content": 7}})
            )),
            ["buildings.content"]
        );
        // A refused building names the field and the building.
        let bow_tie = r#"{"type": "Feature", "properties": {}, "geometry": {"type": "Polygon",
            "coordinates": [[[24.944, 60.166], [24.945, 60.1665], [24.945, 60.166],
                             [24.944, 60.1665], [24.944, 60.166]]]}}"#;
        let e = with(serde_json::json!({"buildings": {"format": "geojson", "content": bow_tie}}))
            .spec()
            .unwrap_err();
        assert_eq!(e[0].field, "buildings.content");
        assert!(
            e[0].detail.contains("feature 0") && e[0].detail.contains("crosses itself"),
            "{}",
            e[0].detail
        );
        // Two bad fields at once: both.
        let mut two = with(serde_json::json!({"name": ""}));
        two.area = Some(AreaDto {
            south_deg: f64::NAN,
            west_deg: 0.0,
            north_deg: 1.0,
            east_deg: 1.0,
        });
        assert_eq!(fields(&two), ["name", "area"]);
        assert!(check_site_name("helsinki-erottaja").is_ok());
        assert!(check_site_name("../etc").is_err() && check_site_name(&"a".repeat(41)).is_err());
    }
}
