//! Messages for people: serde's errors without Rust's vocabulary, and the JSON path of a field,
//! for every reader of requests and files (the API's bodies, mission files, buildings).

/// A serde message without Rust's vocabulary: `expected u64` becomes `expected a whole number
/// >= 0`, `expected struct BatteryDto` becomes `expected an object`.
pub fn for_people(message: &str) -> String {
    const WORDS: [(&str, &str); 11] = [
        ("expected u64", "expected a whole number >= 0"),
        ("expected u16", "expected a whole number from 0 to 65535"),
        ("expected u8", "expected a whole number from 0 to 255"),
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

/// The JSON path of a field as the API's problems name it (`routes[0].battery.capacity_wh`):
/// a key that is not a plain name is quoted in brackets (`routes[0][""]`, `a["x y"]`), so an
/// empty key is named, not left as a trailing dot; the whole body is the empty path.
pub fn field_path(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut out = String::new();
    for segment in path.iter() {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                let plain = !key.is_empty()
                    && key
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
                if plain {
                    if !out.is_empty() {
                        out.push('.');
                    }
                    out.push_str(key);
                } else {
                    out.push_str(&format!("[{}]", serde_json::Value::from(key.as_str())));
                }
            }
            Segment::Unknown => out.push_str("[?]"),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by fuzzing: 23 of 236 bad-input answers named Rust types.
    #[test]
    fn parse_errors_name_no_rust_types() {
        assert_eq!(
            for_people("invalid type: string \"many\", expected u64 at line 1 column 20"),
            "invalid type: string \"many\", expected a whole number >= 0 at line 1 column 20"
        );
        assert_eq!(
            for_people("invalid value: integer `70000`, expected u16"),
            "invalid value: integer `70000`, expected a whole number from 0 to 65535"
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
