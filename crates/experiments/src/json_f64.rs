//! `f64` in JSON that reads back whatever it was: JSON has no NaN or infinity (`serde_json`
//! writes them as `null`, which then does not parse as a number), so these are written as the
//! strings `"NaN"`, `"inf"` and `"-inf"`. Use with `#[serde(with = "crate::json_f64")]`.

use serde::{Deserialize, Deserializer, Serializer};

/// `v` as a JSON value: a number, or a string for NaN and the infinities.
pub fn value(v: f64) -> serde_json::Value {
    match serde_json::Number::from_f64(v) {
        Some(n) => n.into(),
        None => non_finite_name(v).into(),
    }
}

fn non_finite_name(v: f64) -> &'static str {
    if v.is_nan() {
        "NaN"
    } else if v > 0.0 {
        "inf"
    } else {
        "-inf"
    }
}

/// Writes a number, or `"NaN"`, `"inf"`, `"-inf"`.
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_str(non_finite_name(*v))
    }
}

/// Reads a number, `"NaN"`, `"inf"`, `"-inf"` (or `"infinity"`, any case), or `null` (NaN: how
/// older files spelled any non-finite value).
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Num(f64),
        Text(String),
        Null(()),
    }
    match Repr::deserialize(d)? {
        Repr::Num(v) => Ok(v),
        Repr::Null(()) => Ok(f64::NAN),
        Repr::Text(t) => match t.to_ascii_lowercase().as_str() {
            "nan" => Ok(f64::NAN),
            "inf" | "+inf" | "infinity" => Ok(f64::INFINITY),
            "-inf" | "-infinity" => Ok(f64::NEG_INFINITY),
            _ => Err(serde::de::Error::custom(format!(
                "{t:?} is not a number (nor NaN, inf, -inf)"
            ))),
        },
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, Serialize, Deserialize)]
    struct S {
        #[serde(with = "super")]
        x: f64,
    }

    #[test]
    fn every_value_reads_back() {
        for x in [0.0, -1.5, 1e300, f64::INFINITY, f64::NEG_INFINITY] {
            let t = serde_json::to_string(&S { x }).unwrap();
            assert_eq!(serde_json::from_str::<S>(&t).unwrap().x, x, "{t}");
        }
        let t = serde_json::to_string(&S { x: f64::NAN }).unwrap();
        assert_eq!(t, r#"{"x":"NaN"}"#);
        assert!(serde_json::from_str::<S>(&t).unwrap().x.is_nan());
        assert!(
            serde_json::from_str::<S>(r#"{"x":null}"#)
                .unwrap()
                .x
                .is_nan()
        );
        assert!(serde_json::from_str::<S>(r#"{"x":"lots"}"#).is_err());
    }
}
