//! A JSON body extractor whose every rejection is a problem response naming the field.

use super::problem::ApiError;
use axum::extract::{FromRequest, Request};
use axum::http::header;
use serde::de::DeserializeOwned;

/// Like `axum::Json`, but malformed bodies name the JSON path that broke (`routes[0].runs`) and
/// oversized bodies get 413, all as problem+json.
pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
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
            return Err(ApiError::UnsupportedMediaType);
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
        // Objects only: a positional (array) body would slip past deny_unknown_fields.
        if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
            return Err(ApiError::MalformedBody {
                field: String::new(),
                detail: "the body must be a JSON object".into(),
            });
        }
        let de = &mut serde_json::Deserializer::from_slice(&bytes);
        let value = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
            let path = e.path().to_string();
            ApiError::MalformedBody {
                field: if path == "." { String::new() } else { path },
                detail: for_people(&e.into_inner().to_string()),
            }
        })?;
        // Strict JSON: nothing but whitespace after the object (`{...}garbage` used to run).
        de.end().map_err(|e| ApiError::MalformedBody {
            field: String::new(),
            detail: format!("data after the JSON object: {e}"),
        })?;
        Ok(ApiJson(value))
    }
}

/// A serde message without Rust's vocabulary: `expected u64` becomes `expected a whole number
/// >= 0`, `expected struct BatteryDto` becomes `expected an object`.
fn for_people(message: &str) -> String {
    const WORDS: [(&str, &str); 9] = [
        ("expected u64", "expected a whole number >= 0"),
        ("expected u32", "expected a whole number >= 0"),
        ("expected usize", "expected a whole number >= 0"),
        ("expected i64", "expected a whole number"),
        ("expected i32", "expected a whole number"),
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected a sequence", "expected an array"),
        ("expected a map", "expected an object"),
    ];
    let mut out = message.to_string();
    for (rust, people) in WORDS {
        out = out.replace(rust, people);
    }
    for (kind, people) in [
        ("struct ", "an object"),
        ("enum ", "one of the documented values"),
    ] {
        while let Some(at) = out.find(&format!("expected {kind}")) {
            let name_start = at + "expected ".len() + kind.len();
            let name_end = out[name_start..]
                .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                .map_or(out.len(), |n| name_start + n);
            out.replace_range(at..name_end, &format!("expected {people}"));
        }
    }
    out
}

/// The configured body limit, carried in request extensions for error messages.
#[derive(Debug, Clone, Copy)]
pub struct BodyLimit(pub usize);

#[cfg(test)]
mod tests {
    use super::for_people;

    /// Found by fuzzing: 23 of 236 bad-input answers named Rust types.
    #[test]
    fn parse_errors_name_no_rust_types() {
        assert_eq!(
            for_people("invalid type: string \"many\", expected u64 at line 1 column 20"),
            "invalid type: string \"many\", expected a whole number >= 0 at line 1 column 20"
        );
        assert_eq!(
            for_people("invalid type: integer `5`, expected struct BatteryDto"),
            "invalid type: integer `5`, expected an object"
        );
        assert_eq!(
            for_people("invalid type: map, expected enum FlightProfileDto at line 3"),
            "invalid type: map, expected one of the documented values at line 3"
        );
        assert_eq!(for_people("expected f64"), "expected a number");
    }
}
