//! The one HTTP error type, rendered as RFC 9457 `application/problem+json`.

use crate::assess::FieldError;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

/// RFC 9457 problem details.
#[derive(Debug, Clone, Serialize, serde::Deserialize, ToSchema)]
#[schema(example = json!({
    "type": "https://flightrisk.dev/problems/validation",
    "title": "invalid request",
    "status": 422,
    "detail": "1 field is invalid",
    "errors": [{"field": "routes[0].waypoints", "detail": "at least two waypoints are needed"}]
}))]
pub struct Problem {
    /// URI naming the problem type.
    #[serde(rename = "type")]
    pub kind: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    /// Field-level errors of an invalid request: JSON paths into the body.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<ProblemField>,
}

/// One invalid field.
#[derive(Debug, Clone, Serialize, serde::Deserialize, ToSchema)]
pub struct ProblemField {
    /// JSON path into the request body, e.g. `routes[0].battery.usable_energy_kj`.
    pub field: String,
    pub detail: String,
}

/// Everything a handler can answer besides success.
/// Problem responses several operations share, declared once for their `responses(...)`.
pub mod shared {
    use std::collections::BTreeMap;
    use utoipa::openapi::{ContentBuilder, Ref, RefOr, Response, ResponseBuilder};

    fn problem(description: &str) -> RefOr<Response> {
        ResponseBuilder::new()
            .description(description)
            .content(
                "application/problem+json",
                ContentBuilder::new()
                    .schema(Some(Ref::from_schema_name("Problem")))
                    .build(),
            )
            .build()
            .into()
    }

    fn map(items: &[(&str, &str)]) -> BTreeMap<String, RefOr<Response>> {
        items
            .iter()
            .map(|(status, description)| (status.to_string(), problem(description)))
            .collect()
    }

    /// 401 on every operation behind the API keys.
    pub struct Unauthorized;

    impl utoipa::IntoResponses for Unauthorized {
        fn responses() -> BTreeMap<String, RefOr<Response>> {
            map(&[("401", "Missing or wrong API key")])
        }
    }

    /// 400, 413 and 415 of an operation that reads a JSON body.
    pub struct JsonBodyProblems;

    impl utoipa::IntoResponses for JsonBodyProblems {
        fn responses() -> BTreeMap<String, RefOr<Response>> {
            map(&[
                ("400", "Malformed body"),
                ("413", "Body too large"),
                ("415", "Not JSON"),
            ])
        }
    }
}

#[derive(Debug)]
pub enum ApiError {
    /// The body is not the JSON the endpoint takes (syntax or shape).
    MalformedBody {
        field: String,
        detail: String,
    },
    /// The request is well-formed but invalid.
    Invalid(Vec<FieldError>),
    /// Too large for a synchronous answer: use the job endpoint.
    TooLargeForSync {
        detail: String,
    },
    PayloadTooLarge {
        max_bytes: usize,
    },
    /// The body's Content-Type is not this one (what the endpoint takes, in words).
    UnsupportedMediaType(&'static str),
    NotFound(String),
    MethodNotAllowed,
    /// The resource is not in a state that allows this.
    Conflict(String),
    /// The resource exists but not in the asked representation.
    NotAcceptable(String),
    /// An idempotency key reused with a different body.
    IdempotencyMismatch,
    Unauthorized,
    /// A valid key that may not do this (only an admin key may).
    Forbidden(String),
    /// Saturated: retry after the given seconds.
    TooManyRequests {
        retry_after_s: u64,
        detail: String,
    },
    /// The request took longer than the configured timeout.
    Timeout {
        seconds: f64,
    },
    /// Not ready (loading or shutting down).
    Unavailable(String),
    /// This build of the server lacks the capability (a compile-time feature).
    NotImplemented(String),
    /// The job store stayed locked by another process past its busy timeout.
    StoreBusy,
    /// The body did not arrive in full (too slow, or the connection broke).
    BodyNotReceived,
    /// The request URI is longer than the server reads.
    UriTooLong {
        max_bytes: usize,
    },
    /// Every connection slot is taken; this connection is answered and closed.
    TooManyConnections {
        max_connections: usize,
    },
    /// A bug or a broken dependency; the detail is logged, not sent.
    Internal(String),
}

const BASE: &str = "https://flightrisk.dev/problems/";

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedBody { .. } => StatusCode::BAD_REQUEST,
            ApiError::Invalid(_) | ApiError::TooLargeForSync { .. } => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
            ApiError::IdempotencyMismatch => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::NotImplemented(_) => StatusCode::NOT_IMPLEMENTED,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::NotAcceptable(_) => StatusCode::NOT_ACCEPTABLE,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::TooManyRequests { .. } => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Timeout { .. }
            | ApiError::Unavailable(_)
            | ApiError::StoreBusy
            | ApiError::TooManyConnections { .. } => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::UriTooLong { .. } => StatusCode::URI_TOO_LONG,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
            ApiError::BodyNotReceived => StatusCode::REQUEST_TIMEOUT,
        }
    }

    fn problem(&self) -> Problem {
        let (kind, title, detail, errors) = match self {
            ApiError::MalformedBody { field, detail } => (
                "malformed-body",
                "malformed request body",
                detail.clone(),
                vec![ProblemField {
                    field: field.clone(),
                    detail: detail.clone(),
                }],
            ),
            ApiError::Invalid(errs) => (
                "validation",
                "invalid request",
                format!(
                    "{} field{} invalid",
                    errs.len(),
                    if errs.len() == 1 { " is" } else { "s are" }
                ),
                errs.iter()
                    .map(|e| ProblemField {
                        field: e.field.clone(),
                        detail: e.readable_detail(),
                    })
                    .collect(),
            ),
            ApiError::TooLargeForSync { detail } => (
                "too-large-for-sync",
                "too large for a synchronous assessment",
                format!("{detail}; POST the same body to /v1/assessment-jobs"),
                vec![ProblemField {
                    field: "routes".into(),
                    detail: detail.clone(),
                }],
            ),
            ApiError::PayloadTooLarge { max_bytes } => (
                "payload-too-large",
                "request body too large",
                format!("the body exceeds {max_bytes} bytes"),
                vec![],
            ),
            ApiError::UnsupportedMediaType(takes) => (
                "unsupported-media-type",
                "unsupported media type",
                format!("send Content-Type: {takes}"),
                vec![],
            ),
            ApiError::NotImplemented(what) => {
                ("not-implemented", "not implemented", what.clone(), vec![])
            }
            ApiError::NotFound(what) => ("not-found", "not found", what.clone(), vec![]),
            ApiError::MethodNotAllowed => (
                "method-not-allowed",
                "method not allowed",
                "this endpoint does not take this method".into(),
                vec![],
            ),
            ApiError::Conflict(what) => ("conflict", "conflict", what.clone(), vec![]),
            ApiError::NotAcceptable(what) => {
                ("not-acceptable", "not acceptable", what.clone(), vec![])
            }
            ApiError::IdempotencyMismatch => (
                "idempotency-key-reused",
                "idempotency key reused with a different body",
                "this Idempotency-Key was used for a different request; use a new key".into(),
                vec![ProblemField {
                    field: "Idempotency-Key".into(),
                    detail: "already used with a different body".into(),
                }],
            ),
            ApiError::Unauthorized => (
                "unauthorized",
                "unauthorized",
                "send Authorization: Bearer <api key>".into(),
                vec![],
            ),
            ApiError::Forbidden(what) => ("forbidden", "forbidden", what.clone(), vec![]),
            ApiError::TooManyRequests { detail, .. } => (
                "too-many-requests",
                "too many requests",
                detail.clone(),
                vec![],
            ),
            ApiError::Timeout { seconds } => (
                "timeout",
                "request timed out",
                format!(
                    "not finished within {seconds} s; use /v1/assessment-jobs for long requests"
                ),
                vec![],
            ),
            ApiError::Unavailable(why) => {
                ("unavailable", "service unavailable", why.clone(), vec![])
            }
            ApiError::BodyNotReceived => (
                "body-not-received",
                "request body not received",
                "the body did not arrive in full within the body timeout".into(),
                vec![],
            ),
            ApiError::UriTooLong { max_bytes } => (
                "uri-too-long",
                "request URI too long",
                format!("the request URI exceeds {max_bytes} bytes"),
                vec![],
            ),
            ApiError::TooManyConnections { max_connections } => (
                "too-many-connections",
                "too many connections",
                format!("all {max_connections} connections are in use; retry shortly"),
                vec![],
            ),
            ApiError::StoreBusy => (
                "store-busy",
                "job store busy",
                "the job store is busy with other writers; retry shortly".into(),
                vec![],
            ),
            ApiError::Internal(_) => (
                "internal",
                "internal error",
                "the server failed; the error is logged with this request's id".into(),
                vec![],
            ),
        };
        Problem {
            kind: format!("{BASE}{kind}"),
            title: title.into(),
            status: self.status().as_u16(),
            detail,
            errors,
        }
    }
}

impl From<crate::store::StoreError> for ApiError {
    fn from(e: crate::store::StoreError) -> Self {
        match e {
            crate::store::StoreError::Busy(why) => {
                tracing::warn!(error = %why, "job store busy past its timeout");
                ApiError::StoreBusy
            }
            crate::store::StoreError::Failed(_) => ApiError::Internal(e.to_string()),
        }
    }
}

/// The one map from a use case's failure to an answer: invalid input names its fields, a store
/// locked by another process is a 503 to retry, everything else is logged and sent as a bare
/// 500.
impl From<crate::error::UseCaseError> for ApiError {
    fn from(e: crate::error::UseCaseError) -> Self {
        use crate::error::UseCaseError;
        match e {
            UseCaseError::Invalid(errs) => ApiError::Invalid(errs),
            UseCaseError::Cancelled => ApiError::Unavailable("the request was cancelled".into()),
            UseCaseError::Store(e) => ApiError::from(e),
            other => ApiError::Internal(other.to_string()),
        }
    }
}

/// Renders a problem with the right media type.
pub fn problem_response(status: StatusCode, problem: &Problem) -> Response {
    let body = serde_json::to_vec(problem).unwrap_or_default();
    (
        status,
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        )],
        body,
    )
        .into_response()
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(e) = &self {
            tracing::error!(error = %e, "internal error");
        }
        let mut resp = problem_response(self.status(), &self.problem());
        let retry_after_s = match &self {
            ApiError::TooManyRequests { retry_after_s, .. } => Some(*retry_after_s),
            ApiError::StoreBusy | ApiError::TooManyConnections { .. } => Some(1),
            _ => None,
        };
        if let Some(s) = retry_after_s {
            resp.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if matches!(self, ApiError::Unauthorized) {
            resp.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        resp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A store locked by another process past its busy timeout is a 503 to retry, not a 500.
    #[test]
    fn a_busy_store_is_a_503_with_retry_after() {
        let busy = rusqlite::Error::SqliteFailure(
            rusqlite::ffi::Error::new(rusqlite::ffi::SQLITE_BUSY),
            Some("database is locked".into()),
        );
        let e = ApiError::from(crate::store::StoreError::from(busy));
        let resp = e.into_response();
        assert_eq!(resp.status(), StatusCode::SERVICE_UNAVAILABLE);
        assert_eq!(resp.headers()[header::RETRY_AFTER], "1");
        let other = rusqlite::Error::InvalidQuery;
        let e = ApiError::from(crate::store::StoreError::from(other));
        assert_eq!(e.status(), StatusCode::INTERNAL_SERVER_ERROR);
    }
}
