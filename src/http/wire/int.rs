//! Whole numbers in JSON bodies. JSON has one number type, and JSON Schema
//! calls `6917.0` an integer as much as `6917`; serde's integers refuse the
//! first. `#[serde(default, deserialize_with = "int::opt")]` takes both
//! (and refuses a fraction, a negative or one beyond the target type, with
//! the field named by the body extractor), so a request the schema allows
//! is never a 422 for its spelling.

use serde::{de, Deserialize, Deserializer};

/// A whole number written as an integer or as an integral float.
#[derive(Deserialize)]
#[serde(untagged)]
enum Whole {
    Int(u64),
    Float(f64),
}

/// An optional whole number of type `T` (`usize`, `u32`, …).
pub fn opt<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: TryFrom<u64>,
{
    let Some(w) = Option::<Whole>::deserialize(d)? else {
        return Ok(None);
    };
    let n = match w {
        Whole::Int(n) => n,
        // Below 2^53 every integral f64 is exact.
        Whole::Float(f) if f.fract() == 0.0 && (0.0..9_007_199_254_740_992.0).contains(&f) => {
            f as u64
        }
        Whole::Float(f) => {
            return Err(de::Error::custom(format!(
                "expected a whole number ≥ 0, found {f}"
            )))
        }
    };
    T::try_from(n)
        .map(Some)
        .map_err(|_| de::Error::custom(format!("{n} is too large")))
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    #[derive(Deserialize, Debug)]
    struct B {
        #[serde(default, deserialize_with = "super::opt")]
        n: Option<u32>,
    }

    fn n(json: &str) -> Result<Option<u32>, String> {
        serde_json::from_str::<B>(json)
            .map(|b| b.n)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn integral_floats_are_whole_numbers_and_nothing_else_is() {
        assert_eq!(n("{}"), Ok(None));
        assert_eq!(n(r#"{"n": null}"#), Ok(None));
        assert_eq!(n(r#"{"n": 7}"#), Ok(Some(7)));
        assert_eq!(n(r#"{"n": 7.0}"#), Ok(Some(7)));
        assert_eq!(n(r#"{"n": 4294967295.0}"#), Ok(Some(u32::MAX)));
        for bad in ["7.5", "-1", "-1.0", "4294967296", "1e300", "\"7\""] {
            assert!(n(&format!(r#"{{"n": {bad}}}"#)).is_err(), "{bad}");
        }
    }
}
