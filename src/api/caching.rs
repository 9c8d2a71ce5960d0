//! Conditional GETs of the catalogue (sites, their wind maps, models, vehicles, the contract):
//! a strong ETag over the bytes sent, `Cache-Control: no-cache` (a client keeps its copy but
//! asks again, since a site built or a package added changes the catalogue while the service
//! runs), and 304 Not Modified to an `If-None-Match` that names it. Dashboards and integrators
//! polling the catalogue then pay a round trip, not the 40 KB of sites each time.
//!
//! The tag is computed after compression, over the encoded bytes: a gzip body and an
//! identity body are different representations, and so have different strong tags.

use axum::body::Body;
use axum::http::header::{CACHE_CONTROL, CONTENT_LENGTH, ETAG, IF_NONE_MATCH};
use axum::http::{HeaderValue, Method, Request, StatusCode};
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};

/// Whether `path` is a catalogue resource.
fn is_catalogue(path: &str) -> bool {
    path == "/openapi.json"
        || ["/v1/sites", "/v1/models", "/v1/vehicles"]
            .iter()
            .any(|p| path == *p || path.starts_with(&format!("{p}/")))
}

/// The middleware (see the module doc).
pub async fn conditional_get(req: Request<Body>, next: axum::middleware::Next) -> Response {
    let cacheable = req.method() == Method::GET && is_catalogue(req.uri().path());
    let asked = req.headers().get(IF_NONE_MATCH).cloned();
    let resp = next.run(req).await;
    if !cacheable || resp.status() != StatusCode::OK {
        return resp;
    }
    let (mut parts, body) = resp.into_parts();
    // The catalogue's bodies are the service's own, a few KB to a wind map's PNG.
    let bytes = match axum::body::to_bytes(body, usize::MAX).await {
        Ok(b) => b,
        Err(e) => {
            return super::problem::ApiError::Internal(format!("reading a response: {e}"))
                .into_response();
        }
    };
    let tag = strong_etag(&bytes);
    parts.headers.insert(ETAG, tag.clone());
    parts
        .headers
        .insert(CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if asked.as_ref().is_some_and(|a| matches(a, &tag)) {
        parts.status = StatusCode::NOT_MODIFIED;
        parts.headers.remove(CONTENT_LENGTH);
        return Response::from_parts(parts, Body::empty());
    }
    Response::from_parts(parts, Body::from(bytes))
}

/// `"` + the first 128 bits of the SHA-256 of `bytes` in hex + `"`.
fn strong_etag(bytes: &[u8]) -> HeaderValue {
    let digest = Sha256::digest(bytes);
    let hex = hex::encode(&digest[..16]);
    HeaderValue::from_str(&format!("\"{hex}\"")).expect("hex is a valid header value")
}

/// Whether an `If-None-Match` list names `tag` (RFC 9110 13.1.2: weak comparison, `*` any).
fn matches(if_none_match: &HeaderValue, tag: &HeaderValue) -> bool {
    let Ok(list) = if_none_match.to_str() else {
        return false;
    };
    let ours = tag.to_str().unwrap_or_default();
    list.split(',')
        .map(str::trim)
        .any(|t| t == "*" || t.trim_start_matches("W/") == ours)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn if_none_match_compares_weakly_and_takes_lists_and_any() {
        let tag = strong_etag(b"{}");
        let t = tag.to_str().unwrap().to_string();
        assert_eq!(t.len(), 34);
        assert!(t.starts_with('"') && t.ends_with('"'));
        let hv = |s: &str| HeaderValue::from_str(s).unwrap();
        assert!(matches(&hv(&t), &tag));
        assert!(matches(&hv(&format!("W/{t}")), &tag));
        assert!(matches(&hv(&format!("\"other\", {t}")), &tag));
        assert!(matches(&hv("*"), &tag));
        assert!(!matches(&hv("\"other\""), &tag));
        assert_ne!(strong_etag(b"{ }"), tag);
    }

    #[test]
    fn only_the_catalogue_is_cached() {
        for p in [
            "/v1/sites",
            "/v1/sites/campus",
            "/v1/sites/campus/wind-map",
            "/v1/models",
            "/v1/vehicles/m100",
            "/openapi.json",
        ] {
            assert!(is_catalogue(p), "{p}");
        }
        for p in [
            "/v1/jobs",
            "/v1/sitesx",
            "/v1/assessments",
            "/healthz",
            "/metrics",
        ] {
            assert!(!is_catalogue(p), "{p}");
        }
    }
}
