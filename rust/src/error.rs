//! The one error type of the core. No pyo3 here: the binding maps it.

use std::fmt;

/// Everything the core can refuse, each naming the argument at fault.
#[derive(Debug, Clone, PartialEq)]
pub enum CoreError {
    /// An input that must hold at least `min` values holds fewer.
    TooShort {
        arg: &'static str,
        min: usize,
        got: usize,
    },
    /// A NaN or infinity at `index`.
    NonFinite { arg: &'static str, index: usize },
    /// A scalar or element outside its allowed range.
    OutOfRange { arg: &'static str, message: String },
    /// Two lengths that must agree do not.
    Length {
        arg: &'static str,
        expected: usize,
        got: usize,
    },
    /// The linear solver failed (the system was not positive definite).
    Solver { message: String },
}

impl CoreError {
    /// The argument at fault, if the error is about one.
    pub fn argument(&self) -> Option<&'static str> {
        match self {
            CoreError::TooShort { arg, .. }
            | CoreError::NonFinite { arg, .. }
            | CoreError::OutOfRange { arg, .. }
            | CoreError::Length { arg, .. } => Some(arg),
            CoreError::Solver { .. } => None,
        }
    }

    /// Shorthand for [`CoreError::OutOfRange`].
    pub fn range(arg: &'static str, message: impl Into<String>) -> Self {
        CoreError::OutOfRange {
            arg,
            message: message.into(),
        }
    }
}

impl fmt::Display for CoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CoreError::TooShort { arg, min, got } => {
                write!(f, "{arg}: needs at least {min} value(s), got {got}")
            }
            CoreError::NonFinite { arg, index } => {
                write!(f, "{arg}: value at index {index} is NaN or infinite")
            }
            CoreError::OutOfRange { arg, message } => write!(f, "{arg}: {message}"),
            CoreError::Length { arg, expected, got } => {
                write!(f, "{arg}: expected length {expected}, got {got}")
            }
            CoreError::Solver { message } => write!(f, "solver failed: {message}"),
        }
    }
}

impl std::error::Error for CoreError {}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, CoreError>;

/// Fails unless every value is finite.
pub fn check_finite(arg: &'static str, x: &[f64]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(CoreError::NonFinite { arg, index }),
        None => Ok(()),
    }
}

/// Fails unless `x` holds at least `min` values.
pub fn check_len(arg: &'static str, x: usize, min: usize) -> Result<()> {
    if x < min {
        Err(CoreError::TooShort { arg, min, got: x })
    } else {
        Ok(())
    }
}

/// Fails unless the scalar is finite and `>= 0`.
pub fn check_non_negative(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(CoreError::range(
            arg,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}
