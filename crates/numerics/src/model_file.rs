//! The LTI model file format (`specs/formats/model.md`):
//!
//! ```json
//! {"name": "optional", "a": [[...], ...], "b": [[...]], "c": [[...]], "d": [[...]]}
//! ```
//!
//! Rows are arrays; `d` is optional (zeros); other fields are allowed and ignored.
//! A file may also hold a JSON array of such objects (a product line).

use crate::error::{NumericsError, Result};
use crate::ss::{mat_from_rows, StateSpace};
use serde_json::Value;

/// One model of a model file.
#[derive(Clone, Debug)]
pub struct NamedModel {
    /// The `name` field, if present.
    pub name: Option<String>,
    /// The validated system.
    pub sys: StateSpace,
    /// SHA-256 (hex) of the FMU this model was linearised from (`fmu.sha256`, written by
    /// `gain-cert model --fmu`): the certificate's commitment binds it.
    pub fmu_sha256: Option<String>,
}

/// Default limit on the number of states accepted from a file: the work grows as n³
/// (2.6–2.8 s and 139 MB at 996 states with 2 inputs and 2 outputs, 12.8–13.9 s and 414 MB
/// at 1996, measured 2026-12-21, docs/performance.md); `--max-states` raises it.
pub const DEFAULT_MAX_STATES: usize = 1000;

/// Most models of a product-line file.
pub const MAX_MODELS: usize = 1000;

/// Largest magnitude of a model entry.
pub const MAX_MAGNITUDE: f64 = 1e100;
/// Smallest magnitude of a non-zero model entry.
pub const MIN_MAGNITUDE: f64 = 1e-100;

fn prefix(err: NumericsError, at: &str) -> NumericsError {
    let p = |f: String| {
        if at.is_empty() {
            f
        } else {
            format!("{at}.{f}")
        }
    };
    match err {
        NumericsError::Dimension { field, detail } => NumericsError::Dimension {
            field: p(field),
            detail,
        },
        NumericsError::NonFinite { field, row, col } => NumericsError::NonFinite {
            field: p(field),
            row,
            col,
        },
        NumericsError::Empty(s) => NumericsError::Empty(p(s)),
        NumericsError::Invalid { field, detail } => NumericsError::Invalid {
            field: p(field),
            detail,
        },
        other => other,
    }
}

fn invalid(field: String, detail: impl Into<String>) -> NumericsError {
    NumericsError::Invalid {
        field,
        detail: detail.into(),
    }
}

fn parse_matrix(obj: &serde_json::Map<String, Value>, key: &str) -> Result<Option<Vec<Vec<f64>>>> {
    let Some(v) = obj.get(key) else {
        return Ok(None);
    };
    let rows = v
        .as_array()
        .ok_or_else(|| invalid(key.into(), "must be an array of rows (arrays of numbers)"))?;
    let mut out = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        let r = r
            .as_array()
            .ok_or_else(|| invalid(format!("{key}[{i}]"), "must be an array of numbers (a row)"))?;
        let mut row = Vec::with_capacity(r.len());
        for (j, x) in r.iter().enumerate() {
            let at = || format!("{key}: row {}, column {}", i + 1, j + 1);
            let x = x
                .as_f64()
                .ok_or_else(|| invalid(at(), "must be a number"))?;
            if x != 0.0 && !(MIN_MAGNITUDE..=MAX_MAGNITUDE).contains(&x.abs()) {
                return Err(invalid(
                    at(),
                    format!(
                        "{x:e} is outside the magnitudes [{MIN_MAGNITUDE:e}, {MAX_MAGNITUDE:e}] a model \
                         entry may have (0 aside): the H-infinity computation squares and \
                         inverts such numbers and would overflow or underflow"
                    ),
                ));
            }
            row.push(x);
        }
        out.push(row);
    }
    Ok(Some(out))
}

/// Parses one model object.
pub fn model_from_value(v: &Value, max_states: usize) -> Result<NamedModel> {
    let obj = v.as_object().ok_or_else(|| {
        invalid(
            String::new(),
            "a model must be a JSON object with fields a, b, c",
        )
    })?;
    let name = match obj.get("name") {
        None => None,
        Some(Value::String(s)) => Some(s.clone()),
        Some(_) => return Err(invalid("name".into(), "must be a string")),
    };
    let get = |k: &str| -> Result<Vec<Vec<f64>>> {
        parse_matrix(obj, k)?.ok_or_else(|| invalid(k.into(), "missing"))
    };
    let a = get("a")?;
    if a.is_empty() {
        return Err(NumericsError::Empty(
            "a: the model has no states (empty A)".into(),
        ));
    }
    if a.len() > max_states {
        return Err(NumericsError::TooLarge {
            n: a.len(),
            limit: max_states,
        });
    }
    let b = get("b")?;
    let c = get("c")?;
    // The work grows as the cube of the Hamiltonian's size, which counts inputs and outputs.
    let size = a.len() + b.first().map_or(0, Vec::len) + c.len();
    if size > max_states {
        return Err(NumericsError::TooLarge {
            n: size,
            limit: max_states,
        });
    }
    let a = mat_from_rows("a", &a, 0)?;
    let b = mat_from_rows("b", &b, 0)?;
    let c = mat_from_rows("c", &c, a.ncols())?;
    let d = match parse_matrix(obj, "d")? {
        Some(d) => mat_from_rows("d", &d, b.ncols())?,
        None => crate::dense::zeros(c.nrows(), b.ncols()),
    };
    let sys = StateSpace::new(a, b, c, d)?;
    let fmu_sha256 = match obj.get("fmu") {
        None => None,
        Some(Value::Object(f)) => match f.get("sha256") {
            Some(Value::String(h))
                if h.len() == 64
                    && h.bytes()
                        .all(|c| c.is_ascii_digit() || (b'a'..=b'f').contains(&c)) =>
            {
                Some(h.clone())
            }
            _ => {
                return Err(invalid(
                    "fmu.sha256".into(),
                    "must be the FMU's SHA-256, 64 lowercase hex digits",
                ))
            }
        },
        Some(_) => return Err(invalid("fmu".into(), "must be an object")),
    };
    Ok(NamedModel {
        name,
        sys,
        fmu_sha256,
    })
}

/// Parses the text of a model file: one object or an array of objects.
/// Error fields are prefixed with `[i]` for the i-th model of an array.
pub fn parse_models(text: &str, max_states: usize) -> Result<Vec<NamedModel>> {
    let v: Value = sei_io::json::value(text).map_err(|e| {
        invalid(e.field, {
            let mut d = e.detail;
            if e.line > 0 {
                d += &format!(" (line {}, column {})", e.line, e.column);
            }
            d
        })
    })?;
    match &v {
        Value::Array(items) => {
            if items.is_empty() {
                return Err(NumericsError::Empty(
                    "the file holds an empty array of models".into(),
                ));
            }
            if items.len() > MAX_MODELS {
                return Err(invalid(
                    String::new(),
                    format!(
                        "{} models, above the {MAX_MODELS} a product-line file may hold",
                        items.len()
                    ),
                ));
            }
            items
                .iter()
                .enumerate()
                .map(|(i, it)| {
                    model_from_value(it, max_states).map_err(|e| prefix(e, &format!("[{i}]")))
                })
                .collect()
        }
        _ => Ok(vec![model_from_value(&v, max_states)?]),
    }
}

/// Serialises a model to the file format.
pub fn model_to_value(name: Option<&str>, sys: &StateSpace) -> Value {
    let [a, b, c, d] = sys.to_rows();
    let mut m = serde_json::Map::new();
    if let Some(n) = name {
        m.insert("name".into(), Value::String(n.into()));
    }
    m.insert("a".into(), serde_json::json!(a));
    m.insert("b".into(), serde_json::json!(b));
    m.insert("c".into(), serde_json::json!(c));
    m.insert("d".into(), serde_json::json!(d));
    Value::Object(m)
}
