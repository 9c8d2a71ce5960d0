//! Request JSON read strictly, for the service and the command line alike: one object, nothing
//! after it, every field where the type says (serde's derived structs would also take their
//! fields positionally, as an array), and every refusal naming its field
//! (`routes[0].waypoints[1]`) in plain words.

use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

/// Why a request's JSON was refused: the field's path (empty for the whole body) and what is
/// wrong, in plain words.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{detail}", if field.is_empty() { String::new() } else { format!("{field}: ") })]
pub struct StrictJsonError {
    pub field: String,
    pub detail: String,
}

impl StrictJsonError {
    /// A file inside the body (a mission, buildings) past its reading budget
    /// ([`crate::json_budget`]): well-formed as far as it was read, refused for its size, so a
    /// refused field rather than a malformed body.
    pub fn is_over_budget(&self) -> bool {
        crate::json_budget::is_over_budget(&self.detail)
    }
}

fn refuse(field: impl Into<String>, detail: impl Into<String>) -> StrictJsonError {
    StrictJsonError {
        field: field.into(),
        detail: detail.into(),
    }
}

/// `bytes` as a `T`, strictly (see the module).
pub fn parse<T: DeserializeOwned + Serialize>(bytes: &[u8]) -> Result<T, StrictJsonError> {
    // Objects only: a positional (array) body would slip past deny_unknown_fields.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(refuse("", "the body must be a JSON object"));
    }
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let value: T = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
        refuse(
            crate::plain_words::field_path(e.path()),
            crate::plain_words::for_people(&e.into_inner().to_string()),
        )
    })?;
    // Nothing but whitespace after the object (`{...}garbage` used to run).
    de.end()
        .map_err(|e| refuse("", format!("data after the JSON object: {e}")))?;
    refuse_positional_structs(bytes, &value)?;
    Ok(value)
}

/// Refuses a body in which a struct came as an array: serde's derived structs also accept
/// their fields in order (`[e, n, lat, lon, alt, hover]` for a waypoint, `[0.5]` for a
/// decision), which slips past `deny_unknown_fields` and turns a reordering into a wrong answer.
/// The parsed value is written back and compared with the body: wherever the value is an
/// object and the body holds an array, that is the field named.
fn refuse_positional_structs<T: Serialize>(bytes: &[u8], value: &T) -> Result<(), StrictJsonError> {
    let (Ok(body), Ok(parsed)) = (
        serde_json::from_slice::<Value>(bytes),
        serde_json::to_value(value),
    ) else {
        return Ok(()); // parsed once already; a value that does not write back has no structs
    };
    match positional_struct(&body, &parsed, String::new()) {
        Some(field) => Err(refuse(
            field,
            "an object with named fields is expected here, not an array",
        )),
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
