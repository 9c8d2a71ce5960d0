//! `/v1/sites`: the sites the service assesses in, their details and wind maps, and new sites
//! built from an operator's buildings as durable jobs.

use super::AppState;
use super::extract::ApiJson;
use super::jobs::{JobStatusDto, PngImage, enqueue};
use super::problem::shared::{JsonBodyProblems, Unauthorized};
use super::problem::{ApiError, Problem};
use crate::error::FieldError;
use crate::site::Site;
use crate::site_build::SiteBuildRequest;
use crate::site_build::dto::{QualityDto, SiteLinks};
use crate::store::JobKind;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;
use utoipa::{IntoParams, ToSchema};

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
#[schema(as = Site)]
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
#[schema(as = GeoOrigin)]
pub struct GeoOriginDto {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// A building: footprint polygon (ENU m, [east, north]) extruded from the ground.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = Building)]
pub struct BuildingDto {
    pub footprint_m: Vec<[f64; 2]>,
    pub height_m: f64,
}

/// A site's details: its summary, the manifest of its folder, and how well its CFD converged.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = SiteDetail)]
pub struct SiteDetailDto {
    pub site: SiteDto,
    /// The folder's `site.json`: grid, field files, and provenance (what produced the fields,
    /// the command, the mesh, the buildings import, per-direction convergence). Absent for a
    /// site without a folder (the data directory's hawkins map).
    #[schema(value_type = Option<crate::assess::dto::schemas::JsonDocument>)]
    pub manifest: Option<serde_json::Value>,
    /// The worst figures over the inlet directions, for sites this service's CFD built
    /// (recorded at the build, or computed from the manifest's per-direction reports).
    pub quality: Option<QualityDto>,
    /// Per inlet direction, for sites this service's CFD built.
    pub convergence: Vec<DirectionConvergenceDto>,
    pub links: SiteLinks,
}

/// How one inlet direction's solution converged.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(as = DirectionConvergence)]
pub struct DirectionConvergenceDto {
    pub direction_from_deg: f64,
    pub cells: usize,
    pub iterations: usize,
    /// Whether simpleFoam met its residual targets (1e-4) before the iteration cap.
    pub converged: bool,
    /// Initial residual of each field at the last iteration.
    pub final_residuals: BTreeMap<String, f64>,
    /// Mean |div U| dx / mean |U| of the sampled field (0: solenoidal); null if not computed.
    pub relative_divergence: Option<f64>,
    /// Fluid grid nodes the mesh did not reach (set to calm).
    pub unresolved_nodes: usize,
}

fn site_dto(s: &Site) -> SiteDto {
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
}

/// Sites available for `route.site`.
#[utoipa::path(
    get,
    path = "/v1/sites",
    tag = "catalog",
    responses(
        (status = 200, body = Vec<SiteDto>, headers(("ETag" = String, description = "Strong tag of the bytes sent (each content encoding its own): send it back as If-None-Match"), ("Cache-Control" = String, description = "no-cache: keep the copy, revalidate it"))),
        (status = 304, description = "Not modified: the If-None-Match tag names the current representation; no body"),
        Unauthorized,
    ),
    security(("bearer" = []), ())
)]
pub async fn list_sites(
    State(state): State<AppState>,
) -> Result<axum::Json<Vec<SiteDto>>, ApiError> {
    let sites = state.engine.ctx.sites.clone();
    // Sites another replica built into a shared windfields folder are listed too.
    let listed = tokio::task::spawn_blocking(move || {
        sites.discover();
        sites
            .names()
            .iter()
            .filter_map(|n| sites.get(n))
            .map(|s| site_dto(&s))
            .collect()
    })
    .await
    .map_err(|e| ApiError::Internal(format!("site listing: {e}")))?;
    Ok(axum::Json(listed))
}

fn site_name(name: Result<Path<String>, PathRejection>) -> Result<String, ApiError> {
    name.map(|Path(n)| n).map_err(|e| ApiError::MalformedBody {
        field: "name".into(),
        detail: e.body_text(),
    })
}

/// The site of that name, loaded (from another replica's build on a shared folder too).
async fn find(state: &AppState, name: String) -> Result<Arc<Site>, ApiError> {
    let sites = state.engine.ctx.sites.clone();
    tokio::task::spawn_blocking(move || {
        sites
            .get(&name)
            .ok_or_else(|| ApiError::NotFound(format!("no site '{name}'")))
    })
    .await
    .map_err(|e| ApiError::Internal(format!("site lookup: {e}")))?
}

/// A site's details, manifest and convergence figures.
#[utoipa::path(
    get,
    path = "/v1/sites/{name}",
    tag = "catalog",
    params(("name" = String, Path, description = "Site name")),
    responses(
        (status = 200, body = SiteDetailDto, headers(("ETag" = String, description = "Strong tag of the bytes sent (each content encoding its own): send it back as If-None-Match"), ("Cache-Control" = String, description = "no-cache: keep the copy, revalidate it"))),
        (status = 304, description = "Not modified: the If-None-Match tag names the current representation; no body"),
        Unauthorized,
        (status = 404, body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_site(
    State(state): State<AppState>,
    name: Result<Path<String>, PathRejection>,
) -> Result<axum::Json<SiteDetailDto>, ApiError> {
    let site = find(&state, site_name(name)?).await?;
    let dir = state.engine.ctx.sites.dir_of(&site.name);
    let (manifest, quality) = match dir {
        Some(dir) => tokio::task::spawn_blocking(move || {
            let text = std::fs::read_to_string(dir.join("site.json"))?;
            let manifest: serde_json::Value =
                serde_json::from_str(&text).map_err(std::io::Error::other)?;
            let quality = serde_json::from_value(manifest.clone())
                .ok()
                .and_then(|m| crate::cfd::QualityFigures::of_site(&dir, &m))
                .map(QualityDto::from);
            Ok::<_, std::io::Error>((Some(manifest), quality))
        })
        .await
        .map_err(|e| ApiError::Internal(format!("manifest read: {e}")))?
        .map_err(|e| ApiError::Internal(format!("site.json of '{}': {e}", site.name)))?,
        None => (None, None),
    };
    let provenance = manifest.as_ref().map(|m| &m["provenance"]);
    let convergence = provenance
        .and_then(|p| p["directions"].as_array())
        .map(|d| d.iter().filter_map(convergence_of).collect())
        .unwrap_or_default();
    Ok(axum::Json(SiteDetailDto {
        site: site_dto(&site),
        manifest,
        quality,
        convergence,
        links: SiteLinks::of(&site.name),
    }))
}

/// One direction's figures from a manifest's `provenance.directions` entry.
fn convergence_of(d: &serde_json::Value) -> Option<DirectionConvergenceDto> {
    let case = &d["case"];
    Some(DirectionConvergenceDto {
        direction_from_deg: d["direction_from_deg"].as_f64()?,
        cells: case["cells"].as_u64()? as usize,
        iterations: case["iterations"].as_u64()? as usize,
        converged: case["converged"].as_bool()?,
        final_residuals: serde_json::from_value(case["final_residuals"].clone()).ok()?,
        relative_divergence: d["relative_divergence"].as_f64(),
        unresolved_nodes: d["unresolved_nodes"].as_u64()? as usize,
    })
}

/// What `GET /v1/sites/{name}/wind-map` draws.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct WindMapQuery {
    /// Inlet direction the wind comes from, degrees in [0, 360). Default: the site's inlet
    /// direction nearest 270 (westerly).
    #[param(minimum = 0, exclusive_maximum = 360)]
    pub direction_from_deg: Option<f64>,
    /// Height above ground, m, in [0, 1000]. Default 20.
    #[param(minimum = 0, maximum = 1000)]
    pub height_m: Option<f64>,
}

/// A site's horizontal wind at one height for one inlet direction, as a PNG (speed as colour,
/// arrows, buildings outlined), at the fields' reference inlet speed.
#[utoipa::path(
    get,
    path = "/v1/sites/{name}/wind-map",
    tag = "catalog",
    params(("name" = String, Path, description = "Site name"), WindMapQuery),
    responses(
        (status = 200, description = "The map", body = PngImage, content_type = "image/png", headers(("ETag" = String, description = "Strong tag of the bytes sent (each content encoding its own): send it back as If-None-Match"), ("Cache-Control" = String, description = "no-cache: keep the copy, revalidate it"))),
        (status = 304, description = "Not modified: the If-None-Match tag names the current representation; no body"),
        (status = 400, description = "Unreadable query", body = Problem, content_type = "application/problem+json"),
        Unauthorized,
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Direction or height out of range", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn get_wind_map(
    State(state): State<AppState>,
    name: Result<Path<String>, PathRejection>,
    query: Result<Query<WindMapQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::MalformedBody {
        field: "query".into(),
        detail: e.body_text(),
    })?;
    let mut errors = Vec::new();
    if let Some(d) = q
        .direction_from_deg
        .filter(|d| !(d.is_finite() && (0.0..360.0).contains(d)))
    {
        errors.push(FieldError {
            field: "direction_from_deg".into(),
            detail: format!("{d} must be in [0, 360) degrees"),
        });
    }
    let height_m = q.height_m.unwrap_or(20.0);
    if !(height_m.is_finite() && (0.0..=1000.0).contains(&height_m)) {
        errors.push(FieldError {
            field: "height_m".into(),
            detail: format!("{height_m} m must be in [0, 1000]"),
        });
    }
    if !errors.is_empty() {
        return Err(ApiError::Invalid(errors));
    }
    let site = find(&state, site_name(name)?).await?;
    let png = tokio::task::spawn_blocking(move || {
        let from_deg = q.direction_from_deg.unwrap_or_else(|| {
            let gap = |d: f64| ((d - 270.0 + 540.0) % 360.0 - 180.0).abs();
            site.field
                .directions_from_deg()
                .iter()
                .copied()
                .min_by(|a, b| gap(*a).total_cmp(&gap(*b)))
                .unwrap_or(270.0)
        });
        crate::plotting::use_font(None).map_err(|e| ApiError::Internal(e.to_string()))?;
        crate::cfd::plot::wind_png(&site, from_deg, height_m)
            .map_err(|e| ApiError::Internal(e.to_string()))
    })
    .await
    .map_err(|e| ApiError::Internal(format!("wind map: {e}")))??;
    Ok((
        [(header::CONTENT_TYPE, HeaderValue::from_static("image/png"))],
        png,
    )
        .into_response())
}

/// Build a site from the operator's buildings.
///
/// Buildings files checked at once. Each check is bounded (the footprint limits make it
/// O(n log n) in at most 200,000 corners, about a second of one core), and one at a time keeps
/// the other cores for assessments whatever a key holder sends.
pub const SITE_CHECK_SLOTS: usize = 1;
/// How long a `POST /v1/sites` waits for a check slot before it is answered 429.
pub const SITE_CHECK_WAIT: std::time::Duration = std::time::Duration::from_secs(10);
/// `Retry-After` of that 429, s.
const SITE_CHECK_RETRY_AFTER_S: u64 = 5;

/// A slot to check a site request in, waiting at most `wait`; a 429 beyond it.
async fn site_check_permit(
    slots: &Arc<tokio::sync::Semaphore>,
    wait: std::time::Duration,
) -> Result<tokio::sync::OwnedSemaphorePermit, ApiError> {
    match tokio::time::timeout(wait, slots.clone().acquire_owned()).await {
        Ok(Ok(permit)) => Ok(permit),
        _ => Err(ApiError::TooManyRequests {
            retry_after_s: SITE_CHECK_RETRY_AFTER_S,
            detail: format!(
                "other site requests have been checked here for {} s; retry in {SITE_CHECK_RETRY_AFTER_S} s",
                wait.as_secs()
            ),
        }),
    }
}

/// The buildings (GeoJSON footprints or an OpenStreetMap extract, WGS84) are read, repaired
/// and checked first, and the mesh's cells estimated: a request that cannot be built, or whose
/// estimate exceeds this server's `max_site_cells`, is a 422 naming the field, and never a job.
/// 202 with `Location: /v1/jobs/{id}`; the status's progress is the share of inlet directions
/// done (each one OpenFOAM case: minutes at 5 m over a few city blocks); `DELETE
/// /v1/jobs/{id}` kills the running solver. When the job succeeds the site is in this
/// server's catalogue at once: `GET /v1/sites/{name}`, routes and sweeps with `"site": name`.
/// It persists in the windfields folder; replicas sharing that folder load it on their first
/// request for it.
#[utoipa::path(
    post,
    path = "/v1/sites",
    tag = "catalog",
    request_body(content = SiteBuildRequest),
    params(("Idempotency-Key" = Option<String>, Header, description = "Makes retries of this POST return the first job")),
    responses(
        (status = 202, description = "Build accepted", body = JobStatusDto,
         headers(("Location" = String, description = "The job's status URL"))),
        (status = 200, description = "Same Idempotency-Key and body as an earlier POST: that job", body = JobStatusDto),
        JsonBodyProblems,
        Unauthorized,
        (status = 422, description = "Invalid request, a name in use, more cells than `max_site_cells`, or Idempotency-Key reused with another body", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "Queue full, or other site requests held the check slot for 10 s; retry after `Retry-After`", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "This server builds no sites (no OpenFOAM, or `max_concurrent_site_builds` 0)", body = Problem, content_type = "application/problem+json"),
    ),
    security(("bearer" = []), ())
)]
pub async fn create_site(
    State(state): State<AppState>,
    headers: HeaderMap,
    axum::Extension(caller): axum::Extension<super::auth::Caller>,
    ApiJson(req): ApiJson<SiteBuildRequest>,
) -> Result<Response, ApiError> {
    let max_cells = state.config.max_site_cells;
    let permit = site_check_permit(&state.site_checks, SITE_CHECK_WAIT).await?;
    let (req, checked) = super::off_runtime(&state, req, move |r, ctx| {
        // Held until the check ends, even if the client has gone.
        let _permit = permit;
        let spec = r.spec()?;
        if ctx.sites.contains(&spec.name) {
            return Err(vec![FieldError {
                field: "name".into(),
                detail: format!("a site named '{}' exists; choose another name", spec.name),
            }]);
        }
        let cells = crate::cfd::estimated_cells(&spec);
        if cells > max_cells {
            return Err(vec![FieldError {
                field: "resolution_m".into(),
                detail: format!(
                    "about {cells} cells per inlet direction at {} m; this server meshes at most {max_cells}: a coarser resolution_m or a smaller area",
                    r.resolution_m
                ),
            }]);
        }
        Ok(())
    })
    .await?;
    checked.map_err(ApiError::Invalid)?;
    // After validation: a client learns what is wrong with its request from any server.
    if state.config.max_concurrent_site_builds == 0 {
        return Err(ApiError::Unavailable(
            "this server builds no sites (max_concurrent_site_builds is 0)".into(),
        ));
    }
    let openfoam = tokio::task::spawn_blocking(crate::cfd::openfoam::available)
        .await
        .unwrap_or(false);
    if !openfoam {
        return Err(ApiError::Unavailable(
            "this server cannot build sites: OpenFOAM (Debian's openfoam package) is not installed"
                .into(),
        ));
    }
    let callback = req.callback_url.as_deref();
    enqueue(
        &state,
        &headers,
        &caller,
        JobKind::SiteBuild,
        &req,
        callback,
        Vec::new(),
    )
    .await
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With the one slot held, a site request waits its budget and gets a 429 with
    /// `Retry-After`; once the slot is free it gets it at once. (Paused clock: no real wait.)
    #[tokio::test(start_paused = true)]
    async fn a_busy_check_slot_is_a_429_after_the_wait() {
        let slots = Arc::new(tokio::sync::Semaphore::new(SITE_CHECK_SLOTS));
        let held = slots.clone().acquire_owned().await.unwrap();
        let started = tokio::time::Instant::now();
        let err = site_check_permit(&slots, SITE_CHECK_WAIT)
            .await
            .unwrap_err();
        assert_eq!(started.elapsed(), SITE_CHECK_WAIT);
        let resp = axum::response::IntoResponse::into_response(err);
        assert_eq!(resp.status(), axum::http::StatusCode::TOO_MANY_REQUESTS);
        assert_eq!(resp.headers()[axum::http::header::RETRY_AFTER], "5");
        drop(held);
        let started = tokio::time::Instant::now();
        let _permit = site_check_permit(&slots, SITE_CHECK_WAIT).await.unwrap();
        assert_eq!(started.elapsed(), std::time::Duration::ZERO);
    }
}
