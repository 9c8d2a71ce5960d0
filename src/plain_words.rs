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
            Segment::Map { key } | Segment::Enum { variant: key } => out = join_key(&out, key),
            Segment::Unknown => out.push_str("[?]"),
        }
    }
    out
}

/// `path` followed by the object key `key`, as [`field_path`] writes it.
pub fn join_key(path: &str, key: &str) -> String {
    let plain = !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    match (plain, path.is_empty()) {
        (true, true) => key.to_string(),
        (true, false) => format!("{path}.{key}"),
        (false, _) => format!("{path}[{}]", serde_json::Value::from(key)),
    }
}

/// `text` with every number longer than 21 digits (what Rust prints for an f64 beyond 1e21 or
/// below 1e-7: 1e308 as 309 digits) in `%g`-like form (`1e308`); shorter numbers, any integer
/// a `u64` holds among them, stay as written.
pub fn short_numbers(text: &str) -> String {
    let bytes = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < bytes.len() {
        let start = i;
        while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
            i += 1;
        }
        if i == start {
            let c = text[i..].chars().next().expect("inside the text");
            out.push(c);
            i += c.len_utf8();
            continue;
        }
        let token = &text[start..i];
        let digits = token.bytes().filter(u8::is_ascii_digit).count();
        match token.parse::<f64>() {
            Ok(x) if digits > 21 => out.push_str(&format!("{x:e}")),
            _ => out.push_str(token),
        }
    }
    out
}

/// `text` cut to its first 60 characters (an ellipsis marking the cut), for quoting a line of
/// a user's file back in a message.
pub fn short_quote(text: &str) -> String {
    const MAX_CHARS: usize = 60;
    match text.char_indices().nth(MAX_CHARS) {
        Some((cut, _)) => format!("{}...", &text[..cut]),
        None => text.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1e308 and 1e-300 as Rust prints them (309 and 302 digits) come out short; a seed a
    /// `u64` holds, a decimal and the words around them stay as written.
    #[test]
    fn long_numbers_are_written_short() {
        let huge = format!("cruise airspeed {} m/s must be in (0, 30]", 1e308);
        assert_eq!(
            short_numbers(&huge),
            "cruise airspeed 1e308 m/s must be in (0, 30]"
        );
        let tiny = format!("-{} kg", 1e-300);
        assert_eq!(short_numbers(&tiny), "-1e-300 kg");
        let kept = "seed 18446744073709551615, 0.25 m/s, routes[0]";
        assert_eq!(short_numbers(kept), kept);
    }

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
