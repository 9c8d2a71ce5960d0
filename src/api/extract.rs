//! A JSON body extractor whose every rejection is a problem response naming the field.

use super::problem::ApiError;
use crate::assess::FieldError;
use axum::extract::{FromRequest, Request};
use axum::http::header;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Like `axum::Json`, but malformed bodies name the JSON path that broke (`routes[0].runs`) and
/// oversized bodies get 413, all as problem+json.
pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    S: Send + Sync,
    T: DeserializeOwned + Serialize,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|ct| {
                let mime = ct.split(';').next().unwrap_or("").trim();
                mime.eq_ignore_ascii_case("application/json")
            });
        if !json {
            return Err(ApiError::UnsupportedMediaType("application/json"));
        }
        let limit = req
            .extensions()
            .get::<BodyLimit>()
            .map_or(usize::MAX, |l| l.0);
        let bytes = axum::body::Bytes::from_request(req, state)
            .await
            .map_err(|rejection| {
                if rejection.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
                    ApiError::PayloadTooLarge { max_bytes: limit }
                } else {
                    ApiError::BodyNotReceived
                }
            })?;
        let value = crate::strict_json::parse(&bytes).map_err(|e| {
            if e.is_over_budget() {
                ApiError::Invalid(vec![FieldError {
                    field: e.field,
                    detail: e.detail,
                }])
            } else {
                ApiError::MalformedBody {
                    field: e.field,
                    detail: e.detail,
                }
            }
        })?;
        Ok(ApiJson(value))
    }
}

/// The configured body limit, carried in request extensions for error messages.
#[derive(Debug, Clone, Copy)]
pub struct BodyLimit(pub usize);
