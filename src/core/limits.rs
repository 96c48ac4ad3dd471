//! Hard limits of the crate: sizes and magnitudes beyond which a scene is
//! rejected up front, with the memory it would need, instead of exhausting
//! memory, hanging or overflowing later. See `docs/stability.md`.

use crate::core::error::ParamError;
use glam::Vec2;

/// Largest memory one solver may allocate (bytes).
pub const MAX_SOLVER_BYTES: u64 = 4 << 30;
/// Most particles a particle solver holds (emitters stop there).
pub const MAX_PARTICLES: usize = 4_000_000;
/// Most sweeps of any per-step iteration count (relaxation, correction, viscosity).
pub const MAX_ITERATIONS: u32 = 10_000;
/// Fastest initial, emitted or wall-edge speed accepted (m/s).
pub const MAX_SPEED: f32 = 1e3;
/// Largest gravity or body force (m/s², about 1,000 g).
pub const MAX_ACCELERATION: f32 = 1e4;
/// Shortest length accepted for a spacing, cell or shape size (m).
pub const MIN_LENGTH: f32 = 1e-6;
/// Longest length accepted for a shape size (m).
pub const MAX_LENGTH: f32 = 1e6;
/// Most particles per second one emitter may emit.
pub const MAX_EMITTER_RATE: f32 = 1e6;

/// `bytes` in a readable unit.
pub fn format_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else {
        format!("{:.0} kB", b / 1e3)
    }
}

/// Rejects `what` when its estimated `bytes` exceed [`MAX_SOLVER_BYTES`].
pub fn check_memory(field: &str, what: &str, bytes: f64) -> Result<(), ParamError> {
    if bytes.is_finite() && bytes <= MAX_SOLVER_BYTES as f64 {
        return Ok(());
    }
    let need = if bytes.is_finite() && bytes < 1e30 {
        format_bytes(bytes as u64)
    } else {
        "more memory than exists".to_string()
    };
    Err(ParamError {
        field: field.to_string(),
        value: what.to_string(),
        expected: format!(
            "a size that fits in {} (it would need {need})",
            format_bytes(MAX_SOLVER_BYTES)
        ),
    })
}

/// Checks `lo ≤ value ≤ hi` for a count.
pub fn check_count(field: &str, value: u32, lo: u32, hi: u32) -> Result<(), ParamError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ParamError::new(field, value, format!("{lo} ..= {hi}")))
    }
}

/// Checks a finite vector no longer than `max` (speeds, accelerations).
pub fn check_magnitude(field: &str, v: Vec2, max: f32, unit: &str) -> Result<(), ParamError> {
    if v.is_finite() && v.length() <= max {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            v,
            format!("finite components, magnitude ≤ {max} {unit}"),
        ))
    }
}

/// Checks a length in `[MIN_LENGTH, MAX_LENGTH]` (m).
pub fn check_length(field: &str, value: f32) -> Result<(), ParamError> {
    crate::core::error::check_range(field, value, MIN_LENGTH, MAX_LENGTH).map_err(|e| ParamError {
        expected: format!("{} (m)", e.expected),
        ..e
    })
}
