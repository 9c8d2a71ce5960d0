//! How many Monte Carlo runs a route gets: a fixed count (`"runs": 1000`), or batches until the
//! CVaR's 95 % interval is narrow enough (`"runs": {"target_cvar_halfwidth": 0.005, "max":
//! 20000}`).

use crate::json_number::{optional_whole_number, whole_number};
use serde::de::{IntoDeserializer, MapAccess, Visitor, value::MapAccessDeserializer};
use serde::{Deserialize, Deserializer, Serialize};

/// A route's run count: fixed, or adaptive up to a budget.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum RunsDto {
    Fixed(u64),
    Adaptive(AdaptiveRunsDto),
}

impl Default for RunsDto {
    fn default() -> Self {
        Self::Fixed(1000)
    }
}

impl RunsDto {
    /// The most runs this may fly: what budgets are checked against.
    pub fn max(&self) -> u64 {
        match self {
            Self::Fixed(n) => *n,
            Self::Adaptive(a) => a.max,
        }
    }
}

/// Run batches in index order until the half-width of the CVaR's 95 % interval is at most
/// `target_cvar_halfwidth`, or `max` runs are spent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveRunsDto {
    /// Half-width of the CVaR's 95 % interval to reach, in risk units (`risk.cvar_ci95`).
    pub target_cvar_halfwidth: f64,
    /// Budget: the most runs; the request's run limits apply to it.
    #[serde(deserialize_with = "whole_number")]
    pub max: u64,
    /// Runs of the first batch, before the interval is first looked at: the asymptotic interval
    /// needs a tail of some size. Default 1000 (50 tail runs at nu = 0.95), at most `max`.
    #[serde(
        default,
        deserialize_with = "optional_whole_number",
        skip_serializing_if = "Option::is_none"
    )]
    pub min: Option<u64>,
}

/// Default first batch of an adaptive run count.
pub const DEFAULT_FIRST_BATCH: u64 = 1000;

impl<'de> Deserialize<'de> for RunsDto {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(RunsVisitor)
    }
}

/// Reads a number as a fixed count (any whole number, `10.0` included) and an object as an
/// adaptive count, with the inner error's own message (an untagged enum would lose it).
struct RunsVisitor;

impl<'de> Visitor<'de> for RunsVisitor {
    type Value = RunsDto;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a whole number of runs, or {\"target_cvar_halfwidth\": ..., \"max\": ...}")
    }

    fn visit_u64<E: serde::de::Error>(self, n: u64) -> Result<RunsDto, E> {
        Ok(RunsDto::Fixed(n))
    }

    fn visit_i64<E: serde::de::Error>(self, n: i64) -> Result<RunsDto, E> {
        whole_number(n.into_deserializer()).map(RunsDto::Fixed)
    }

    fn visit_f64<E: serde::de::Error>(self, x: f64) -> Result<RunsDto, E> {
        whole_number(x.into_deserializer()).map(RunsDto::Fixed)
    }

    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<RunsDto, A::Error> {
        AdaptiveRunsDto::deserialize(MapAccessDeserializer::new(map)).map(RunsDto::Adaptive)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(json: &str) -> Result<RunsDto, String> {
        serde_json::from_str(json).map_err(|e| e.to_string())
    }

    #[test]
    fn a_number_is_fixed_and_an_object_adaptive() {
        assert_eq!(parse("1000"), Ok(RunsDto::Fixed(1000)));
        assert_eq!(parse("10.0"), Ok(RunsDto::Fixed(10)));
        assert_eq!(
            parse(r#"{"target_cvar_halfwidth": 0.005, "max": 20000}"#),
            Ok(RunsDto::Adaptive(AdaptiveRunsDto {
                target_cvar_halfwidth: 0.005,
                max: 20000,
                min: None
            }))
        );
        assert_eq!(
            parse(r#"{"target_cvar_halfwidth": 0.01, "max": 500.0, "min": 100}"#)
                .unwrap()
                .max(),
            500
        );
        // Round trip: the wire form is what was read.
        let a = parse(r#"{"target_cvar_halfwidth":0.005,"max":20000}"#).unwrap();
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            r#"{"target_cvar_halfwidth":0.005,"max":20000}"#
        );
    }

    #[test]
    fn bad_run_counts_say_why() {
        for (json, says) in [
            ("-1", "not a whole number"),
            ("10.5", "not a whole number"),
            ("\"many\"", "a whole number of runs"),
            (r#"{"max": 100}"#, "missing field `target_cvar_halfwidth`"),
            (r#"{"target_cvar_halfwidth": 0.01}"#, "missing field `max`"),
            (
                r#"{"target_cvar_halfwidth": 0.01, "max": 10, "maxx": 1}"#,
                "unknown field `maxx`",
            ),
            (
                r#"{"target_cvar_halfwidth": 0.01, "max": 1.5}"#,
                "not a whole number",
            ),
        ] {
            let e = parse(json).unwrap_err();
            assert!(e.contains(says), "{json}: {e}");
        }
    }
}
