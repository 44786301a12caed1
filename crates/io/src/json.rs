//! Strict JSON for every file a tool reads.
//!
//! RFC 8259 leaves duplicate member names to the reader, and `serde_json` keeps the last
//! one; a certificate with two `"payload"` members would then mean one thing to this tool
//! and another to a reader that keeps the first. I-JSON (RFC 7493), on which the RFC 8785
//! canonical form of a certificate rests, forbids them: so does every parser here.
//!
//! [`parse`] makes two passes over the text: the first refuses duplicate names anywhere in
//! the document, the second deserialises the typed value and reports a failure with the
//! path of the field (`ibrs[0].kiv`), the line and the column. [`value`] does both in one
//! pass (a model file of 2000 states is 87 MB of text).

use serde::de::{self, DeserializeOwned, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use std::cell::RefCell;
use std::collections::HashSet;
use std::fmt;

/// Why a JSON text was refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub struct JsonError {
    /// The path of the offending field (`certificates[1].file`), empty for the document.
    pub field: String,
    /// What is wrong.
    pub detail: String,
    /// Line of the error (1-based; 0 when unknown).
    pub line: usize,
    /// Column of the error (1-based; 0 when unknown).
    pub column: usize,
}

impl fmt::Display for JsonError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.field.is_empty() {
            write!(f, "{}: ", self.field)?;
        }
        write!(f, "{}", self.detail)?;
        if self.line > 0 {
            write!(f, " (line {}, column {})", self.line, self.column)?;
        }
        Ok(())
    }
}

impl JsonError {
    /// An error about a field found after parsing (no position).
    pub fn field(field: impl Into<String>, detail: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            detail: detail.into(),
            line: 0,
            column: 0,
        }
    }
}

/// One step of a path into a document.
#[derive(Clone, Debug)]
enum Step {
    Key(String),
    Index(usize),
}

fn render(path: &[Step]) -> String {
    let mut s = String::new();
    for st in path {
        match st {
            Step::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Step::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Walks a document and fails at the first repeated member name, recording its path; with
/// `build`, also returns the document as a [`serde_json::Value`] (the same numbers: they come
/// from the same deserializer), so [`value`] parses the text once.
struct Unique<'a> {
    path: &'a RefCell<Vec<Step>>,
    duplicate: &'a RefCell<Option<String>>,
    build: bool,
}

type Built = Option<serde_json::Value>;

impl Unique<'_> {
    fn child(&self) -> Self {
        Unique {
            path: self.path,
            duplicate: self.duplicate,
            build: self.build,
        }
    }

    fn keep(&self, v: impl FnOnce() -> serde_json::Value) -> Built {
        self.build.then(v)
    }
}

impl<'de> DeserializeSeed<'de> for Unique<'_> {
    type Value = Built;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Built, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Unique<'_> {
    type Value = Built;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, b: bool) -> Result<Built, E> {
        Ok(self.keep(|| b.into()))
    }
    fn visit_i64<E>(self, x: i64) -> Result<Built, E> {
        Ok(self.keep(|| x.into()))
    }
    fn visit_u64<E>(self, x: u64) -> Result<Built, E> {
        Ok(self.keep(|| x.into()))
    }
    fn visit_f64<E>(self, x: f64) -> Result<Built, E> {
        // (JSON has no non-finite number, so `from_f64` always gives one.)
        Ok(self
            .keep(|| serde_json::Number::from_f64(x).map_or(serde_json::Value::Null, Into::into)))
    }
    fn visit_str<E>(self, x: &str) -> Result<Built, E> {
        Ok(self.keep(|| x.into()))
    }
    fn visit_string<E>(self, x: String) -> Result<Built, E> {
        Ok(self.keep(|| x.into()))
    }
    fn visit_unit<E>(self) -> Result<Built, E> {
        Ok(self.keep(|| serde_json::Value::Null))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Built, A::Error> {
        let mut items = Vec::new();
        // (Its own count: without `build`, `items` stays empty.)
        for i in 0.. {
            self.path.borrow_mut().push(Step::Index(i));
            let item = seq.next_element_seed(self.child())?;
            self.path.borrow_mut().pop();
            match item {
                Some(v) => items.extend(v),
                None => break,
            }
        }
        Ok(self.keep(|| items.into()))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Built, A::Error> {
        let mut seen = HashSet::new();
        let mut members = serde_json::Map::new();
        while let Some(k) = map.next_key::<String>()? {
            self.path.borrow_mut().push(Step::Key(k.clone()));
            if !seen.insert(k.clone()) {
                *self.duplicate.borrow_mut() = Some(render(&self.path.borrow()));
                return Err(de::Error::custom("duplicate member name"));
            }
            let v = map.next_value_seed(self.child())?;
            self.path.borrow_mut().pop();
            if let Some(v) = v {
                members.insert(k, v);
            }
        }
        Ok(self.keep(|| members.into()))
    }
}

/// The message of a `serde_json` error without its " at line L column C" suffix.
fn bare(e: &serde_json::Error) -> String {
    let s = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    s.strip_suffix(&suffix).unwrap_or(&s).to_string()
}

/// Refuses a text that is not one JSON value, or that repeats a member name in any object.
pub fn check_unique_names(text: &str) -> Result<(), JsonError> {
    walk(text, false).map(|_| ())
}

/// [`check_unique_names`], returning the document with `build`.
fn walk(text: &str, build: bool) -> Result<Built, JsonError> {
    let path = RefCell::new(Vec::new());
    let duplicate = RefCell::new(None);
    let mut de = serde_json::Deserializer::from_str(text);
    let r = Unique {
        path: &path,
        duplicate: &duplicate,
        build,
    }
    .deserialize(&mut de)
    .and_then(|v| de.end().map(|()| v));
    r.map_err(|e| match duplicate.into_inner() {
        Some(field) => JsonError {
            detail: "duplicate member name: a name may appear only once in an object".into(),
            field,
            line: e.line(),
            column: e.column(),
        },
        None => JsonError {
            field: render(&path.borrow()),
            detail: format!("malformed JSON: {}", bare(&e)),
            line: e.line(),
            column: e.column(),
        },
    })
}

/// Parses `text` strictly as a `T`: no duplicate names anywhere, and a type error names the
/// field's path, line and column. Unknown members are refused where `T` says
/// `#[serde(deny_unknown_fields)]`.
pub fn parse<T: DeserializeOwned>(text: &str) -> Result<T, JsonError> {
    check_unique_names(text)?;
    let mut de = serde_json::Deserializer::from_str(text);
    let r: Result<T, _> = serde_path_to_error::deserialize(&mut de);
    match r {
        Ok(v) => Ok(v),
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            Err(JsonError {
                field: if path == "." { String::new() } else { path },
                detail: bare(&inner),
                line: inner.line(),
                column: inner.column(),
            })
        }
    }
}

/// Deserialises an already parsed value as a `T`, a failure naming the field's path (for
/// formats dispatched on a member, such as an IBR file's `kind`, whose position in the
/// text the typed pass cannot see).
pub fn from_value<T: DeserializeOwned>(v: serde_json::Value) -> Result<T, JsonError> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let path = e.path().to_string();
        JsonError::field(
            if path == "." { String::new() } else { path },
            e.into_inner().to_string(),
        )
    })
}

/// [`parse`] for a file whose document is one JSON object (every signed or trusted file): an
/// array is refused, although serde would fill a struct from one, member by position.
pub fn parse_object<T: DeserializeOwned>(text: &str) -> Result<T, JsonError> {
    let v = value(text)?;
    require_objects(&v, "", &[])?;
    parse(text)
}

/// Refuses `v` unless it is an object and so is each member named in `nested` (paths
/// with '.' between names), where present.
pub fn require_objects(
    v: &serde_json::Value,
    field: &str,
    nested: &[&str],
) -> Result<(), JsonError> {
    if !v.is_object() {
        return Err(JsonError::field(field, "must be a JSON object"));
    }
    for n in nested {
        let mut cur = Some(v);
        for part in n.split('.') {
            cur = cur.and_then(|c| c.get(part));
        }
        if let Some(c) = cur {
            if !c.is_object() {
                let path = if field.is_empty() {
                    n.to_string()
                } else {
                    format!("{field}.{n}")
                };
                return Err(JsonError::field(path, "must be a JSON object"));
            }
        }
    }
    Ok(())
}

/// Parses `text` strictly into a [`serde_json::Value`] (no duplicate names), in one pass.
pub fn value(text: &str) -> Result<serde_json::Value, JsonError> {
    // With `build` the walk returns a value for every document it accepts; should it not,
    // that is an error, never a silent `null`.
    walk(text, true)?.ok_or_else(|| JsonError::field("", "the document produced no value"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Ibr {
        kiv: f64,
    }
    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct Sc {
        ibrs: Vec<Ibr>,
    }

    #[test]
    fn duplicate_names_are_refused_anywhere_with_their_path() {
        let e = check_unique_names(r#"{"a": [{"b": 1, "c": {"d": 1, "d": 2}}]}"#).unwrap_err();
        assert_eq!(e.field, "a[0].c.d");
        assert!(e.detail.contains("duplicate"), "{e}");
        assert_eq!(e.line, 1);
        let e = check_unique_names("{\"payload\": 1,\n \"payload\": 2}").unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("payload", 2));
        check_unique_names(r#"{"a": {"x": 1}, "b": {"x": 1}}"#).unwrap();
        // The element's index, in both walks (found in review: it once stayed 0 in the
        // checking walk).
        let text = r#"{"ibrs": [{"kiv": 1}, {"kiv": 1, "kiv": 2}]}"#;
        assert_eq!(check_unique_names(text).unwrap_err().field, "ibrs[1].kiv");
        assert_eq!(value(text).unwrap_err().field, "ibrs[1].kiv");
    }

    /// The one-pass [`value`] is serde_json's own value of the document (every kind of
    /// member, escapes, integers at the ends of their ranges, floats to the last bit), and
    /// refuses duplicates and trailing text as [`check_unique_names`] does.
    #[test]
    fn one_pass_value_is_serde_json_s_value() {
        let text = r#"{"a": [[1.5e-300, -0.1, 0.30000000000000004, 2], [18446744073709551615,
            -9223372036854775808, 1e300]], "s": "x\"\u00e9\n", "t": true, "f": false,
            "n": null, "o": {"e": {}, "l": []}, "m": -0.0}"#;
        let ours = value(text).unwrap();
        let theirs: serde_json::Value = serde_json::from_str(text).unwrap();
        assert_eq!(ours, theirs);
        assert_eq!(ours.to_string(), theirs.to_string());
        assert_eq!(value(r#"{"a": 1, "a": 1}"#).unwrap_err().field, "a");
        assert!(value("[1] 2").is_err());
        assert_eq!(value("3").unwrap(), serde_json::json!(3));
    }

    #[test]
    fn type_errors_name_the_field_line_and_column() {
        let e = parse::<Sc>("{\"ibrs\": [{\"kiv\": 1}, {\"kiv\": \"390\"}]}").unwrap_err();
        assert_eq!(e.field, "ibrs[1].kiv");
        assert!(e.detail.contains("expected f64"), "{e}");
        assert!(e.line == 1 && e.column > 20, "{e:?}");
        let e = parse::<Sc>(r#"{"ibrs": [{"kiv": 1, "kvi": 2}]}"#).unwrap_err();
        assert_eq!(e.field, "ibrs[0].kvi");
        assert!(e.detail.contains("unknown field"), "{e}");
    }

    #[test]
    fn trailing_text_and_bad_numbers_are_refused() {
        assert!(value("{} {}").is_err());
        assert!(value("[1e400]")
            .unwrap_err()
            .detail
            .contains("out of range"));
        assert!(value("").is_err());
    }
}
