//! RFC 8785 JSON Canonicalization Scheme (JCS) for the values a certificate payload may hold.
//!
//! Object members are sorted by the UTF-16 code units of their names, no whitespace is
//! emitted, strings are escaped as ECMAScript's `JSON.stringify` does. Numbers are limited
//! to integers of magnitude ≤ 2⁵³ (which JCS prints as plain decimals): every real-valued
//! quantity in a payload is a decimal *string*, so no float formatting enters the signed bytes.

use serde_json::Value;

/// Why a value cannot be canonicalised.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{0}")]
pub struct JcsError(pub String);

fn escape(s: &str, out: &mut String) {
    out.push('"');
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\u{08}' => out.push_str("\\b"),
            '\u{0c}' => out.push_str("\\f"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
}

fn write(v: &Value, out: &mut String) -> Result<(), JcsError> {
    match v {
        Value::Null => out.push_str("null"),
        Value::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        Value::Number(n) => {
            const LIM: u64 = 1 << 53;
            if let Some(u) = n.as_u64().filter(|u| *u <= LIM) {
                out.push_str(&u.to_string());
            } else if let Some(i) = n.as_i64().filter(|i| i.unsigned_abs() <= LIM) {
                out.push_str(&i.to_string());
            } else {
                return Err(JcsError(format!(
                    "number {n} is not an integer of magnitude <= 2^53"
                )));
            }
        }
        Value::String(s) => escape(s, out),
        Value::Array(items) => {
            out.push('[');
            for (k, it) in items.iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                write(it, out)?;
            }
            out.push(']');
        }
        Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort_by(|a, b| a.encode_utf16().cmp(b.encode_utf16()));
            out.push('{');
            for (k, key) in keys.iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                escape(key, out);
                out.push(':');
                write(&map[*key], out)?;
            }
            out.push('}');
        }
    }
    Ok(())
}

/// The canonical UTF-8 bytes of `v`.
pub fn canonicalize(v: &Value) -> Result<Vec<u8>, JcsError> {
    let mut s = String::new();
    write(v, &mut s)?;
    Ok(s.into_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sorts_keys_by_utf16_and_drops_whitespace() {
        let v: Value = serde_json::from_str(
            r#"{ "b": [1, true, null], "a": "x\ny", "\uff61": 0, "\ud83d\ude00": 1 }"#,
        )
        .unwrap();
        let s = String::from_utf8(canonicalize(&v).unwrap()).unwrap();
        // U+1F600 is the surrogate pair D83D DE00, which sorts before U+FF61 in UTF-16
        // (in UTF-8 byte order it would sort after).
        assert_eq!(
            s,
            "{\"a\":\"x\\ny\",\"b\":[1,true,null],\"\u{1F600}\":1,\"\u{ff61}\":0}"
        );
    }

    #[test]
    fn refuses_floats() {
        let v: Value = serde_json::from_str(r#"{"g": 4.5}"#).unwrap();
        assert!(canonicalize(&v).is_err());
    }

    #[test]
    fn escapes_control_characters_in_lowercase_hex() {
        let v = Value::String("\u{1f}\u{7f}".into());
        assert_eq!(canonicalize(&v).unwrap(), b"\"\\u001f\x7f\"");
    }
}
