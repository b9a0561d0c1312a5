//! Lenient float lists for the JSON files of a bundle (`manifest.json`, code files).
//!
//! Python's `json.dump` writes non-finite numbers as the bare words `NaN`, `Infinity`,
//! `-Infinity`, which strict JSON refuses. [`quote_non_finite`] rewrites them (outside
//! strings) as strings, and [`lenient_floats`] reads a list of numbers where those strings
//! and `null` become non-finite values, so validation can refuse them naming the field
//! instead of failing with a bare parse error.

use serde::{Deserialize, Deserializer};

/// Rewrites the bare words `NaN`, `Infinity`, `-Infinity` outside strings as the strings
/// `"NaN"`, `"Infinity"`, `"-Infinity"`, which [`lenient_floats`] understands.
pub(crate) fn quote_non_finite(text: &str) -> String {
    const WORDS: [&str; 3] = ["-Infinity", "Infinity", "NaN"];
    let bytes = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut i = 0;
    let mut copied_to = 0;
    while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
            i += 1;
            continue;
        }
        if b == b'"' {
            in_string = true;
            i += 1;
            continue;
        }
        if let Some(word) = WORDS.iter().find(|w| bytes[i..].starts_with(w.as_bytes())) {
            out.push_str(&text[copied_to..i]);
            out.push('"');
            out.push_str(word);
            out.push('"');
            i += word.len();
            copied_to = i;
            continue;
        }
        i += 1;
    }
    out.push_str(&text[copied_to..]);
    out
}

/// A list of numbers where `"NaN"`, `"Infinity"`, `"-Infinity"` and `null` are accepted
/// as non-finite values (rejected later by validation, with the field named).
pub(crate) fn lenient_floats<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> Result<Vec<f32>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Num {
        Number(f64),
        Word(String),
        Null(()),
    }
    let raw: Vec<Num> = Vec::deserialize(deserializer)?;
    raw.into_iter()
        .map(|n| match n {
            Num::Number(v) => Ok(v as f32),
            Num::Null(()) => Ok(f32::NAN),
            Num::Word(w) => match w.as_str() {
                "NaN" => Ok(f32::NAN),
                "Infinity" => Ok(f32::INFINITY),
                "-Infinity" => Ok(f32::NEG_INFINITY),
                other => Err(serde::de::Error::custom(format!(
                    "expected a number, found the string {other:?}"
                ))),
            },
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_leaves_strings_alone() {
        let s = r#"{"a": NaN, "b": "NaN \" Infinity", "c": [-Infinity, Infinity, 1.5]}"#;
        assert_eq!(
            quote_non_finite(s),
            r#"{"a": "NaN", "b": "NaN \" Infinity", "c": ["-Infinity", "Infinity", 1.5]}"#
        );
    }

    #[test]
    fn lenient_floats_reads_python_words() {
        #[derive(Deserialize)]
        struct T {
            #[serde(deserialize_with = "lenient_floats")]
            v: Vec<f32>,
        }
        let t: T =
            serde_json::from_str(&quote_non_finite(r#"{"v": [1, NaN, -Infinity, null]}"#)).unwrap();
        assert_eq!(t.v[0], 1.0);
        assert!(t.v[1].is_nan());
        assert_eq!(t.v[2], f32::NEG_INFINITY);
        assert!(t.v[3].is_nan());
    }
}
