//! The one error type of the core (arguments, the solver, map files). No
//! pyo3 here: the binding maps it, in one place.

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
    /// A map file is not a grid, is corrupt or is cut short.
    MapFormat(String),
    /// The operating system refused a file operation.
    Io {
        kind: std::io::ErrorKind,
        message: String,
    },
}

impl From<std::io::Error> for CoreError {
    fn from(e: std::io::Error) -> Self {
        CoreError::Io {
            kind: e.kind(),
            message: e.to_string(),
        }
    }
}

impl CoreError {
    /// The argument at fault, if the error is about one.
    pub fn argument(&self) -> Option<&'static str> {
        match self {
            CoreError::TooShort { arg, .. }
            | CoreError::NonFinite { arg, .. }
            | CoreError::OutOfRange { arg, .. }
            | CoreError::Length { arg, .. } => Some(arg),
            CoreError::Solver { .. } | CoreError::MapFormat(_) | CoreError::Io { .. } => None,
        }
    }

    /// What is wrong, without the argument's name.
    pub fn message(&self) -> String {
        match self {
            CoreError::TooShort { min, got, .. } => {
                format!("needs at least {min} value(s), got {got}")
            }
            CoreError::NonFinite { index, .. } => {
                format!("value at index {index} is NaN or infinite")
            }
            CoreError::OutOfRange { message, .. } => message.clone(),
            CoreError::Length { expected, got, .. } => {
                format!("expected length {expected}, got {got}")
            }
            CoreError::Solver { message } => format!("solver failed: {message}"),
            CoreError::MapFormat(message) | CoreError::Io { message, .. } => message.clone(),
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
        match self.argument() {
            Some(arg) => write!(f, "{arg}: {}", self.message()),
            None => write!(f, "{}", self.message()),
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

/// Fails unless the scalar is finite and `> 0`.
pub fn check_positive(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(CoreError::range(
            arg,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

/// Fails unless the scalar is finite.
pub fn check_finite_scalar(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(CoreError::range(arg, format!("must be finite, got {v}")))
    }
}

/// Fails unless the scalar is in `(0, 1]`.
pub fn check_fraction(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(CoreError::range(arg, format!("must be in (0, 1], got {v}")))
    }
}

/// Fails unless the scalar is in `[0, 1]`.
pub fn check_unit(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(CoreError::range(arg, format!("must be in [0, 1], got {v}")))
    }
}
