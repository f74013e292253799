//! One rule for JSON that comes from outside (a piece, an upload, an export, a study file):
//! an object never names a key twice, at any depth.
//!
//! Contract: [`unique_keys`] walks the text once with serde_json's own parser, keeping only
//! the keys of the objects on the path it is in, and names the first key it meets twice.
//! serde's derived structs refuse a repeated field, but maps (a questionnaire's `likert`,
//! `text`) keep the last value silently, so `{"q1": 1, "q1": 7}` would store an answer the
//! participant never gave beside a raw body that shows both: two readers of one record
//! must not see two records.

use std::collections::HashSet;
use std::fmt;

use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};

/// Whether `text` is JSON whose objects each name their keys once; the error is serde_json's,
/// with its line and column, and names the repeated key.
pub fn unique_keys(text: &str) -> Result<(), serde_json::Error> {
    let mut d = serde_json::Deserializer::from_str(text);
    Unique.deserialize(&mut d)?;
    d.end()
}

/// A value checked for repeated keys and thrown away.
struct Unique;

impl<'de> DeserializeSeed<'de> for Unique {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(Unique)
    }
}

impl<'de> Visitor<'de> for Unique {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<(), E> {
        Ok(())
    }
    fn visit_i64<E>(self, _: i64) -> Result<(), E> {
        Ok(())
    }
    fn visit_u64<E>(self, _: u64) -> Result<(), E> {
        Ok(())
    }
    fn visit_f64<E>(self, _: f64) -> Result<(), E> {
        Ok(())
    }
    fn visit_str<E>(self, _: &str) -> Result<(), E> {
        Ok(())
    }
    fn visit_unit<E>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        while seq.next_element_seed(Unique)?.is_some() {}
        Ok(())
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let mut seen = HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            map.next_value_seed(Unique)?;
            if !seen.insert(key.clone()) {
                return Err(de::Error::custom(format!("the key {key:?} appears twice")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A duplicate key inside `likert` was accepted and the raw body stored: the record
    /// said 7 where the body also said 1.
    #[test]
    fn a_key_named_twice_is_refused_at_any_depth() {
        assert!(unique_keys(r#"{"a": [1, {"b": {"c": 2}}], "d": "x"}"#).is_ok());
        let e = unique_keys(r#"{"answers": [{"likert": {"q1": 1, "q1": 7}}]}"#).unwrap_err();
        assert!(e.to_string().contains("\"q1\" appears twice"), "{e}");
        assert!(unique_keys(r#"{"a": 1, "a": 1}"#).is_err());
        // Keys of sibling objects are their own.
        assert!(unique_keys(r#"[{"a": 1}, {"a": 2}]"#).is_ok());
        // Escapes are keys like any other: "\u0061" is "a".
        assert!(unique_keys(r#"{"a": 1, "\u0061": 2}"#).is_err());
        assert!(unique_keys(r#"{"a": 1} x"#).is_err());
    }
}
