//! JSON numbers as the wire types read them: OpenAPI's `integer` is any number without a
//! fraction, so a client may send `50` or `50.0` where a count is due.

use serde::Deserialize;

/// A whole number from JSON: `50` or `50.0` (OpenAPI's `integer` is any number without a
/// fraction, so clients may send either), nothing negative, fractional or too large.
pub fn whole_number<'de, D, T>(d: D) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: TryFrom<u64>,
{
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Number {
        Whole(u64),
        Float(f64),
    }
    let n = match Number::deserialize(d)
        .map_err(|_| serde::de::Error::custom("expected a whole number >= 0"))?
    {
        Number::Whole(n) => n,
        Number::Float(f) if f >= 0.0 && f.fract() == 0.0 && f <= u64::MAX as f64 => f as u64,
        Number::Float(f) => {
            return Err(serde::de::Error::custom(format!(
                "{f} is not a whole number >= 0"
            )));
        }
    };
    T::try_from(n).map_err(|_| serde::de::Error::custom(format!("{n} is too large")))
}

/// [`whole_number`] for an optional field (`null` or absent is `None`).
pub fn optional_whole_number<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: TryFrom<u64>,
{
    #[derive(Deserialize)]
    struct Whole<T: TryFrom<u64>>(#[serde(deserialize_with = "whole_number")] T);
    Ok(Option::<Whole<T>>::deserialize(d)?.map(|w| w.0))
}

#[cfg(test)]
mod tests {
    use crate::sweep::PlannerDto;

    #[test]
    fn planner_counts_take_integral_floats_and_null() {
        let p: PlannerDto = serde_json::from_str(
            r#"{"batch_size": 50.0, "max_batches": 7, "seed": 3.0, "stall_batches": 4.0}"#,
        )
        .unwrap();
        assert_eq!(
            (p.batch_size, p.max_batches, p.seed, p.stall_batches),
            (50, 7, 3, Some(4))
        );
        let p: PlannerDto = serde_json::from_str(r#"{"stall_batches": null}"#).unwrap();
        assert_eq!(p.stall_batches, None);
        let p: PlannerDto = serde_json::from_str("{}").unwrap();
        assert_eq!(p.stall_batches, PlannerDto::default().stall_batches);
        for bad in [r#"{"batch_size": 2.5}"#, r#"{"stall_batches": -1}"#] {
            let e = serde_json::from_str::<PlannerDto>(bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains("whole number"), "{bad}: {e}");
        }
    }
}
