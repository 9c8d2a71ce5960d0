//! `GET /v1/models`: the energy model the service assesses with.

use super::AppState;
use super::problem::shared::Unauthorized;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// An energy model the service runs.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "name": "s-tcn", "version": "1", "runtime": "native-avx512", "sample_period_s": 0.1,
    "manifest": {"name": "s-tcn", "onnx_file": "s-tcn.onnx", "parameters": 5225,
                 "metrics": {"test": {"mape": 7.56, "re": 2.6}}}
}))]
#[schema(as = Model)]
pub struct ModelDto {
    pub name: String,
    pub version: String,
    /// What executes it (`native-avx512`, `tract`, ...); empty for analytical models.
    pub runtime: String,
    /// Period of the feature rows, s.
    pub sample_period_s: f64,
    /// The model's manifest (`models/<name>.json`): contract, provenance and metrics.
    #[schema(value_type = crate::assess::dto::schemas::JsonDocument)]
    pub manifest: serde_json::Value,
}

/// The energy model in use.
#[utoipa::path(
    get,
    path = "/v1/models",
    tag = "catalog",
    responses(
        (status = 200, body = Vec<ModelDto>, headers(("ETag" = String, description = "Strong tag of the bytes sent (each content encoding its own): send it back as If-None-Match"), ("Cache-Control" = String, description = "no-cache: keep the copy, revalidate it"))),
        (status = 304, description = "Not modified: the If-None-Match tag names the current representation; no body"),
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
