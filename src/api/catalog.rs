//! `GET /v1/sites` and `GET /v1/models`: what the service can assess with.

use super::AppState;
use super::problem::shared::Unauthorized;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A site with CFD wind fields.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "name": "campus", "description": "synthetic campus, OpenFOAM simpleFoam k-epsilon",
    "frame": "ENU", "geo_origin": {"lat_deg": 40.4433, "lon_deg": -79.9436, "alt_m": 280.0},
    "bounds_min_m": [-150.0, -125.0, 0.0], "bounds_max_m": [150.0, 125.0, 60.0],
    "inlet_directions_from_deg": [0.0, 30.0, 60.0, 90.0], "reference_speed_mps": 10.0,
    "buildings": [{"footprint_m": [[-20.0, -10.0], [20.0, -10.0], [20.0, 10.0], [-20.0, 10.0]],
                   "height_m": 25.0}]
}))]
pub struct SiteDto {
    pub name: String,
    pub description: String,
    /// Always `ENU`: x East, y North, z Up, metres, origin at the site's ground datum.
    pub frame: String,
    /// WGS84 origin of the frame, when the site is geo-referenced.
    pub geo_origin: Option<GeoOriginDto>,
    /// Extent of the wind grid, ENU m: [x, y, z] minimum and maximum.
    pub bounds_min_m: [f64; 3],
    pub bounds_max_m: [f64; 3],
    /// Inlet directions with a CFD solution, compass bearing the wind comes from, degrees.
    pub inlet_directions_from_deg: Vec<f64>,
    /// Inlet speed the fields were computed for, m/s (fields scale linearly with it).
    pub reference_speed_mps: f64,
    pub buildings: Vec<BuildingDto>,
}

/// WGS84 reference point.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct GeoOriginDto {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// A building: footprint polygon (ENU m, [east, north]) extruded from the ground.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct BuildingDto {
    pub footprint_m: Vec<[f64; 2]>,
    pub height_m: f64,
}

/// An energy model the service runs.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "name": "s-tcn", "version": "1", "runtime": "native-avx512", "sample_period_s": 0.1,
    "manifest": {"name": "s-tcn", "onnx_file": "s-tcn.onnx", "parameters": 5225,
                 "metrics": {"test": {"mape": 7.56, "re": 2.6}}}
}))]
pub struct ModelDto {
    pub name: String,
    pub version: String,
    /// What executes it (`native-avx512`, `tract`, ...); empty for analytical models.
    pub runtime: String,
    /// Period of the feature rows, s.
    pub sample_period_s: f64,
    /// The model's manifest (`models/<name>.json`): contract, provenance and metrics.
    #[schema(value_type = Object)]
    pub manifest: serde_json::Value,
}

/// Sites available for `route.site`.
#[utoipa::path(
    get,
    path = "/v1/sites",
    tag = "catalog",
    responses(
        (status = 200, body = Vec<SiteDto>),
        Unauthorized,
    ),
    security(("bearer" = []), ())
)]
pub async fn list_sites(State(state): State<AppState>) -> axum::Json<Vec<SiteDto>> {
    let sites = &state.engine.ctx.sites;
    axum::Json(
        sites
            .names()
            .iter()
            .filter_map(|n| sites.get(n))
            .map(|s| {
                let (lo, hi) = s.bounds_m();
                SiteDto {
                    name: s.name.clone(),
                    description: s.description.clone(),
                    frame: "ENU".into(),
                    geo_origin: s.geo_origin.map(|g| GeoOriginDto {
                        lat_deg: g.lat_deg,
                        lon_deg: g.lon_deg,
                        alt_m: g.height_m,
                    }),
                    bounds_min_m: [lo.x, lo.y, lo.z],
                    bounds_max_m: [hi.x, hi.y, hi.z],
                    inlet_directions_from_deg: s.field.directions_from_deg().to_vec(),
                    reference_speed_mps: s.field.reference_speed_mps(),
                    buildings: s
                        .buildings
                        .iter()
                        .map(|b| BuildingDto {
                            footprint_m: b.footprint_m.clone(),
                            height_m: b.height_m,
                        })
                        .collect(),
                }
            })
            .collect(),
    )
}

/// The energy model in use.
#[utoipa::path(
    get,
    path = "/v1/models",
    tag = "catalog",
    responses(
        (status = 200, body = Vec<ModelDto>),
        Unauthorized,
    ),
    security(("bearer" = []), ())
)]
pub async fn list_models(State(state): State<AppState>) -> axum::Json<Vec<ModelDto>> {
    let info = state.engine.ctx.model.info();
    axum::Json(vec![ModelDto {
        name: info.name.clone(),
        version: info.version.clone(),
        runtime: info.runtime.clone(),
        sample_period_s: info.sample_period_s,
        manifest: (*state.model_manifest).clone(),
    }])
}
