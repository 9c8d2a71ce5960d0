//! Free-form JSON (a mission or buildings file given inline or as text) read under a budget of
//! values: every object, array, member value, item and scalar counts one, and reading stops at
//! the first value past the budget. A file's memory is then bounded by its budget, not by the
//! request body: a 37 MB plan of 300,000 items used to be built in full (818 MB) before its
//! item count was refused.

use serde::Deserializer;
use serde::de::{DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Number, Value};
use std::cell::Cell;
use std::fmt;

/// JSON values a mission file may hold: some 20 per item in the plans QGroundControl writes,
/// so about 10,000 items, ten times the default waypoint limit.
pub const MAX_MISSION_VALUES: usize = 200_000;

/// JSON values a buildings file may hold: the footprint limits' 200,000 corners at three values
/// each, and 30 for each of their 20,000 buildings' features, geometries and properties.
pub const MAX_BUILDINGS_VALUES: usize = 1_500_000;

/// What every refusal of a file past its budget says (JSON values here, a mission's lines, an
/// OpenStreetMap file's nodes), so that a request's reader can answer it as a refused field
/// (422) rather than as a malformed body.
pub const NOT_READ: &str = "a file this size is not read";

/// Whether a refusal (its message) is a budget's.
pub fn is_over_budget(message: &str) -> bool {
    message.contains(NOT_READ)
}

/// A file's refusal in plain words: a budget's as it is, any other after `not_what` ("not a
/// QGroundControl plan"), since a file cut off by its budget is not known to be malformed.
pub fn refusal(not_what: &str, error: &impl std::fmt::Display) -> String {
    let message = crate::plain_words::for_people(&error.to_string());
    if is_over_budget(&message) {
        message
    } else {
        format!("{not_what}: {message}")
    }
}

/// `text` as JSON, reading at most `max_values` values; the error says what is wrong in
/// serde_json's words (a budget overrun: "more than N JSON values").
pub fn parse_str(text: &str, max_values: usize) -> Result<Value, serde_json::Error> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value = read(&mut de, max_values)?;
    de.end()?;
    Ok(value)
}

/// A value from `de`, reading at most `max_values` values.
pub fn read<'de, D: Deserializer<'de>>(de: D, max_values: usize) -> Result<Value, D::Error> {
    let left = Cell::new(max_values);
    Budgeted {
        left: &left,
        max: max_values,
    }
    .deserialize(de)
}

/// For `#[serde(deserialize_with)]` on a mission file's content.
pub fn mission_content<'de, D: Deserializer<'de>>(de: D) -> Result<Value, D::Error> {
    read(de, MAX_MISSION_VALUES)
}

/// For `#[serde(deserialize_with)]` on a buildings file's content.
pub fn buildings_content<'de, D: Deserializer<'de>>(de: D) -> Result<Value, D::Error> {
    read(de, MAX_BUILDINGS_VALUES)
}

/// One value, drawn from the budget `left` shared by the whole file.
#[derive(Clone, Copy)]
struct Budgeted<'a> {
    left: &'a Cell<usize>,
    max: usize,
}

impl Budgeted<'_> {
    fn spend<E: serde::de::Error>(&self) -> Result<(), E> {
        match self.left.get().checked_sub(1) {
            Some(left) => {
                self.left.set(left);
                Ok(())
            }
            None => Err(E::custom(format!(
                "more than {} JSON values; {NOT_READ}",
                self.max
            ))),
        }
    }
}

impl<'de> DeserializeSeed<'de> for Budgeted<'_> {
    type Value = Value;

    fn deserialize<D: Deserializer<'de>>(self, de: D) -> Result<Value, D::Error> {
        de.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Budgeted<'_> {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }

    fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<Value, E> {
        self.spend()?;
        Ok(Value::Bool(v))
    }

    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Value, E> {
        self.spend()?;
        Ok(Value::Number(v.into()))
    }

    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Value, E> {
        self.spend()?;
        Ok(Value::Number(v.into()))
    }

    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Value, E> {
        self.spend()?;
        Ok(Number::from_f64(v).map_or(Value::Null, Value::Number))
    }

    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Value, E> {
        self.spend()?;
        Ok(Value::String(v.to_owned()))
    }

    fn visit_string<E: serde::de::Error>(self, v: String) -> Result<Value, E> {
        self.spend()?;
        Ok(Value::String(v))
    }

    fn visit_unit<E: serde::de::Error>(self) -> Result<Value, E> {
        self.spend()?;
        Ok(Value::Null)
    }

    fn visit_none<E: serde::de::Error>(self) -> Result<Value, E> {
        self.visit_unit()
    }

    fn visit_some<D: Deserializer<'de>>(self, de: D) -> Result<Value, D::Error> {
        self.deserialize(de)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        self.spend()?;
        let mut items = Vec::new();
        while let Some(item) = seq.next_element_seed(self)? {
            items.push(item);
        }
        Ok(Value::Array(items))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        self.spend()?;
        let mut members = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            let value = map.next_value_seed(self)?;
            members.insert(key, value);
        }
        Ok(Value::Object(members))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_within_its_budget_reads_as_serde_json_reads_it() {
        let text = r#"{"a": [1, -2, 3.5, true, null, "x"], "b": {"c": {}}, "d": []}"#;
        let expected: Value = serde_json::from_str(text).unwrap();
        // The object, its 3 members' values (2 arrays, 1 object), 6 items and the inner object.
        assert_eq!(parse_str(text, 11).unwrap(), expected);
        let refused = parse_str(text, 10).unwrap_err().to_string();
        assert!(refused.contains("more than 10 JSON values"), "{refused}");
        assert!(parse_str("[1] 2", 10).is_err(), "nothing after the value");
    }

    #[test]
    fn reading_stops_at_the_budget_not_at_the_end_of_the_file() {
        // A huge array whose tail is not JSON: the budget is spent before the bad tail is
        // reached, so the refusal is the budget's (the reading stopped early).
        let text = format!("[{}garbage", "0,".repeat(1_000));
        let refused = parse_str(&text, 100).unwrap_err();
        assert!(
            refused.to_string().contains("more than 100 JSON values"),
            "{refused}"
        );
        assert!(
            refused.column() < 300,
            "stopped at the 101st value: {refused}"
        );
    }

    #[test]
    fn a_field_reads_within_its_budget() {
        #[derive(serde::Deserialize)]
        struct Holder {
            #[serde(deserialize_with = "mission_content")]
            content: Value,
        }
        let small: Holder = serde_json::from_str(r#"{"content": {"items": [1, 2]}}"#).unwrap();
        assert_eq!(small.content["items"][1], 2);
        let big = format!(r#"{{"content": [{}0]}}"#, "0,".repeat(MAX_MISSION_VALUES));
        let refused = serde_json::from_str::<Holder>(&big)
            .err()
            .unwrap()
            .to_string();
        assert!(
            refused.contains(&format!("more than {MAX_MISSION_VALUES}")),
            "{refused}"
        );
    }
}
