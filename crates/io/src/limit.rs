//! Work estimated before it starts, and refused above a limit.
//!
//! A command that could exhaust memory or run for hours computes an estimate of what it
//! is about to do (bytes, steps, points) and compares it with a limit that has a
//! documented default and a flag that raises it. A refusal says both.

/// Work that would exceed a limit.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{what}: estimated {estimate}, above the limit of {limit}; {hint}")]
pub struct LimitError {
    /// What is being estimated ("EMT steps", "memory of the output table").
    pub what: String,
    /// The estimate, with its unit.
    pub estimate: String,
    /// The limit, with its unit.
    pub limit: String,
    /// How to change the request or raise the limit (names the flag).
    pub hint: String,
}

/// Refuses `estimate > limit` (a non-finite estimate is above every limit).
pub fn check(
    what: &str,
    estimate: f64,
    limit: f64,
    unit: &str,
    hint: &str,
) -> Result<(), LimitError> {
    if estimate.is_finite() && estimate <= limit {
        return Ok(());
    }
    Err(LimitError {
        what: what.into(),
        estimate: human(estimate, unit),
        limit: human(limit, unit),
        hint: hint.into(),
    })
}

/// `x unit`, with bytes in GiB/MiB and large counts in scientific notation.
pub fn human(x: f64, unit: &str) -> String {
    if !x.is_finite() {
        return format!("unbounded {unit}");
    }
    if unit == "bytes" {
        const GIB: f64 = (1u64 << 30) as f64;
        return if x >= GIB {
            format!("{:.1} GiB", x / GIB)
        } else {
            format!("{:.1} MiB", x / (1u64 << 20) as f64)
        };
    }
    if x >= 1e6 {
        format!("{x:.2e} {unit}")
    } else {
        format!("{x:.0} {unit}")
    }
}

/// Bytes from a `--max-memory` value in GiB.
pub fn gib(x: f64) -> f64 {
    x * (1u64 << 30) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_above_and_nan_and_names_the_flag() {
        assert!(check("steps", 10.0, 10.0, "steps", "").is_ok());
        let e = check("EMT steps", 1.6e14, 1e8, "steps", "raise --max-steps").unwrap_err();
        assert_eq!(e.to_string(), "EMT steps: estimated 1.60e14 steps, above the limit of 1.00e8 steps; raise --max-steps");
        assert!(check("x", f64::NAN, 1.0, "bytes", "").is_err());
        assert_eq!(human(gib(16.0 * 1024.0), "bytes"), "16384.0 GiB");
    }
}
