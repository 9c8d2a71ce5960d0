//! A JSON body extractor whose every rejection is a problem response naming the field.

use super::problem::ApiError;
use axum::extract::{FromRequest, Request};
use axum::http::header;
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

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
        let value =
            serde_path_to_error::deserialize(&mut *de).map_err(|e| ApiError::MalformedBody {
                field: crate::plain_words::field_path(e.path()),
                detail: crate::plain_words::for_people(&e.into_inner().to_string()),
            })?;
        // Strict JSON: nothing but whitespace after the object (`{...}garbage` used to run).
        de.end().map_err(|e| ApiError::MalformedBody {
            field: String::new(),
            detail: format!("data after the JSON object: {e}"),
        })?;
        refuse_positional_structs(&bytes, &value)?;
        Ok(ApiJson(value))
    }
}

/// The configured body limit, carried in request extensions for error messages.
#[derive(Debug, Clone, Copy)]
pub struct BodyLimit(pub usize);

/// Refuses a body in which a struct came as an array: serde's derived structs also accept
/// their fields in order (`[e, n, lat, lon, alt, hover]` for a waypoint, `[0.5]` for a
/// decision), which slips past `deny_unknown_fields` and turns a reordering into a wrong answer.
/// The parsed value is written back and compared with the body: wherever the value is an
/// object and the body holds an array, that is the field named.
fn refuse_positional_structs<T: Serialize>(bytes: &[u8], value: &T) -> Result<(), ApiError> {
    let (Ok(body), Ok(parsed)) = (
        serde_json::from_slice::<Value>(bytes),
        serde_json::to_value(value),
    ) else {
        return Ok(()); // parsed once already; a value that does not write back has no structs
    };
    match positional_struct(&body, &parsed, String::new()) {
        Some(field) => Err(ApiError::MalformedBody {
            field,
            detail: "an object with named fields is expected here, not an array".into(),
        }),
        None => Ok(()),
    }
}

/// The path of the first place where `parsed` has an object and `body` an array.
fn positional_struct(body: &Value, parsed: &Value, at: String) -> Option<String> {
    match (body, parsed) {
        (Value::Array(_), Value::Object(_)) => Some(at),
        (Value::Object(b), Value::Object(p)) => b.iter().find_map(|(k, bv)| {
            let pv = p.get(k)?;
            positional_struct(bv, pv, crate::plain_words::join_key(&at, k))
        }),
        (Value::Array(b), Value::Array(p)) => b
            .iter()
            .zip(p)
            .enumerate()
            .find_map(|(i, (bv, pv))| positional_struct(bv, pv, format!("{at}[{i}]"))),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn arrays_where_the_value_has_objects_are_named() {
        let parsed = json!({"routes": [{"waypoints": [{"east_m": 1.0}, {"east_m": 2.0}]}]});
        let body = json!({"routes": [{"waypoints": [{"east_m": 1.0}, [2.0]]}]});
        assert_eq!(
            positional_struct(&body, &parsed, String::new()).as_deref(),
            Some("routes[0].waypoints[1]")
        );
        assert_eq!(positional_struct(&parsed, &parsed, String::new()), None);
        // Arrays the value keeps as arrays (corners, a GeoJSON object's content) are fine.
        let corners = json!({"area": [1, 2, 3, 4], "content": {"coordinates": [[1, 2]]}});
        assert_eq!(positional_struct(&corners, &corners, String::new()), None);
        assert_eq!(
            positional_struct(
                &json!({"a b": [1]}),
                &json!({"a b": {"x": 1}}),
                String::new()
            )
            .as_deref(),
            Some(r#"["a b"]"#)
        );
    }
}
