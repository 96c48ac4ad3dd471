//! Parameter validation: every rejected value names its field and the valid range.

use std::fmt;

/// An invalid solver or scene parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// Dotted path of the offending field, e.g. `sph.smoothing_radius`.
    pub field: String,
    /// The rejected value, as text.
    pub value: String,
    /// What would have been accepted.
    pub expected: String,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid `{}` = {}: expected {}",
            self.field, self.value, self.expected
        )
    }
}

impl std::error::Error for ParamError {}

impl ParamError {
    /// Builds an error for `field`.
    pub fn new(
        field: impl Into<String>,
        value: impl fmt::Debug,
        expected: impl Into<String>,
    ) -> Self {
        Self {
            field: field.into(),
            value: format!("{value:?}"),
            expected: expected.into(),
        }
    }

    /// Prefixes the field path (`walls[2]` + `.friction`).
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

/// Checks `lo < value` (or `lo <= value` when `inclusive`) and `value` finite.
pub fn check_min(field: &str, value: f32, lo: f32, inclusive: bool) -> Result<(), ParamError> {
    let ok = value.is_finite() && if inclusive { value >= lo } else { value > lo };
    if ok {
        Ok(())
    } else {
        let op = if inclusive { "≥" } else { ">" };
        Err(ParamError::new(
            field,
            value,
            format!("a finite number {op} {lo}"),
        ))
    }
}

/// Checks `lo <= value <= hi`.
pub fn check_range(field: &str, value: f32, lo: f32, hi: f32) -> Result<(), ParamError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            value,
            format!("a number in [{lo}, {hi}]"),
        ))
    }
}

/// Checks `lo < value < hi` (NaN fails).
pub fn check_open(field: &str, value: f32, lo: f32, hi: f32) -> Result<(), ParamError> {
    if value > lo && value < hi {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            value,
            format!("a number in ({lo}, {hi})"),
        ))
    }
}

/// Checks an update's time step: finite and > 0 s.
pub fn check_dt(dt: f32) -> Result<(), ParamError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(ParamError::new("dt", dt, "a finite time step > 0 s"))
    }
}

/// Checks that both components are finite.
pub fn check_finite_vec(field: &str, v: glam::Vec2) -> Result<(), ParamError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ParamError::new(field, v, "finite components"))
    }
}
