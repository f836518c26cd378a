//! JSON for numbers that may not be finite: a finite value is a JSON number (written so it
//! reads back to the same bits), NaN is `null`, ±∞ are the strings `"inf"` / `"-inf"`. Result
//! files (fit shards) keep every value exactly, so merged shards equal the unsharded run.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Repr {
    Number(f64),
    Text(String),
    Null(()),
}

fn to_repr(x: f64) -> Repr {
    if x.is_finite() {
        Repr::Number(x)
    } else if x.is_nan() {
        Repr::Null(())
    } else if x > 0.0 {
        Repr::Text("inf".into())
    } else {
        Repr::Text("-inf".into())
    }
}

fn from_repr(r: Option<Repr>) -> f64 {
    match r {
        Some(Repr::Number(x)) => x,
        Some(Repr::Text(t)) if t == "inf" => f64::INFINITY,
        Some(Repr::Text(t)) if t == "-inf" => f64::NEG_INFINITY,
        _ => f64::NAN,
    }
}

/// One `f64`.
pub mod real {
    use super::*;

    /// Writes `x`.
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        to_repr(*x).serialize(s)
    }

    /// Reads a value written by [`serialize`].
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Option::<Repr>::deserialize(d).map(from_repr)
    }
}

/// Rows of `f64`.
pub mod matrix {
    use super::*;

    /// Writes `m`.
    pub fn serialize<S: Serializer>(m: &[Vec<f64>], s: S) -> Result<S::Ok, S::Error> {
        let rows: Vec<Vec<Repr>> = m
            .iter()
            .map(|r| r.iter().map(|&x| to_repr(x)).collect())
            .collect();
        rows.serialize(s)
    }

    /// Reads rows written by [`serialize`].
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<f64>>, D::Error> {
        let rows = Vec::<Vec<Option<Repr>>>::deserialize(d)?;
        Ok(rows
            .into_iter()
            .map(|r| r.into_iter().map(from_repr).collect())
            .collect())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    #[derive(serde::Serialize, serde::Deserialize, Debug)]
    struct T {
        #[serde(with = "super::real")]
        x: f64,
        #[serde(with = "super::matrix")]
        m: Vec<Vec<f64>>,
    }

    #[test]
    fn every_value_reads_back_exactly() {
        let t = T {
            x: 0.1 + 0.2,
            m: vec![vec![
                f64::NAN,
                f64::INFINITY,
                -f64::INFINITY,
                1e-300,
                123.456789e10,
            ]],
        };
        let text = serde_json::to_string(&t).unwrap();
        let back: T = serde_json::from_str(&text).unwrap();
        assert_eq!(back.x.to_bits(), t.x.to_bits());
        assert!(back.m[0][0].is_nan());
        assert_eq!(back.m[0][1], f64::INFINITY);
        assert_eq!(back.m[0][2], f64::NEG_INFINITY);
        assert_eq!(back.m[0][3].to_bits(), 1e-300f64.to_bits());
        assert_eq!(back.m[0][4].to_bits(), 123.456789e10f64.to_bits());
        assert_eq!(serde_json::to_string(&back).unwrap(), text);
    }
}
