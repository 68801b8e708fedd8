//! Named parameter sets: one table per pipeline, with its defaults.
//!
//! [`param_table!`] declares a parameter struct once -- each field's name,
//! type, default and documentation -- and derives from that one list the
//! `Default`, the names, the values by name (what `_core.seed_defaults()`
//! and `_core.robust_defaults()` export) and the setter by name (what the
//! binding calls for each keyword), so nothing restates a default or a name.

use crate::error::{CoreError, Result};

/// A parameter's value, as it crosses the binding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A real number.
    Real(f64),
    /// A whole number.
    Int(i64),
    /// None (an optional parameter left unset).
    Absent,
}

/// A type a parameter can have.
pub trait Field: Sized {
    /// The value, for export.
    fn to_value(&self) -> Value;
    /// Converts a given value, naming `arg` when it does not fit.
    fn from_value(arg: &'static str, v: Value) -> Result<Self>;
}

fn wrong(arg: &'static str, want: &str, v: Value) -> CoreError {
    CoreError::range(arg, format!("must be {want}, got {v:?}"))
}

impl Field for f64 {
    fn to_value(&self) -> Value {
        Value::Real(*self)
    }
    fn from_value(arg: &'static str, v: Value) -> Result<Self> {
        match v {
            Value::Real(x) => Ok(x),
            Value::Int(i) => Ok(i as f64),
            Value::Absent => Err(wrong(arg, "a real number", v)),
        }
    }
}

impl Field for i64 {
    fn to_value(&self) -> Value {
        Value::Int(*self)
    }
    fn from_value(arg: &'static str, v: Value) -> Result<Self> {
        match v {
            Value::Int(i) => Ok(i),
            _ => Err(wrong(arg, "an integer", v)),
        }
    }
}

impl Field for usize {
    fn to_value(&self) -> Value {
        Value::Int(*self as i64)
    }
    fn from_value(arg: &'static str, v: Value) -> Result<Self> {
        match v {
            Value::Int(i) if i >= 0 => Ok(i as usize),
            Value::Int(i) => Err(CoreError::range(arg, format!("must be >= 0, got {i}"))),
            _ => Err(wrong(arg, "an integer", v)),
        }
    }
}

impl Field for Option<f64> {
    fn to_value(&self) -> Value {
        self.map_or(Value::Absent, Value::Real)
    }
    fn from_value(arg: &'static str, v: Value) -> Result<Self> {
        match v {
            Value::Absent => Ok(None),
            v => f64::from_value(arg, v).map(Some),
        }
    }
}

/// Declares a parameter struct with its defaults; see the module docs.
macro_rules! param_table {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* $field:ident : $ty:ty = $default:expr ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty, )*
        }

        impl Default for $name {
            fn default() -> Self {
                Self { $( $field: $default, )* }
            }
        }

        impl $name {
            /// The parameters' names, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($field)),*];

            /// Every parameter's name and value, in declaration order.
            pub fn values(&self) -> Vec<(&'static str, $crate::echo::params::Value)> {
                vec![$((stringify!($field), $crate::echo::params::Field::to_value(&self.$field))),*]
            }

            /// Sets the parameter called `key` (unchecked until `validate`).
            pub fn set(&mut self, key: &str, value: $crate::echo::params::Value) -> $crate::error::Result<()> {
                match key {
                    $(stringify!($field) => {
                        self.$field = $crate::echo::params::Field::from_value(stringify!($field), value)?;
                        Ok(())
                    })*
                    other => Err($crate::error::CoreError::range(
                        "params",
                        format!("{other:?} is not a parameter; known: {:?}", Self::NAMES),
                    )),
                }
            }
        }
    };
}

pub(crate) use param_table;

#[cfg(test)]
mod tests {
    use super::*;

    param_table! {
        /// A test table.
        pub struct T {
            /// Real.
            a_m: f64 = 1.5,
            /// Count.
            b_samples: usize = 3,
            /// Optional.
            c_m: Option<f64> = None,
        }
    }

    #[test]
    fn table_round_trips() {
        let mut t = T::default();
        assert_eq!(T::NAMES, &["a_m", "b_samples", "c_m"]);
        assert_eq!(
            t.values(),
            vec![
                ("a_m", Value::Real(1.5)),
                ("b_samples", Value::Int(3)),
                ("c_m", Value::Absent)
            ]
        );
        t.set("a_m", Value::Int(2)).unwrap();
        t.set("c_m", Value::Real(4.0)).unwrap();
        assert_eq!((t.a_m, t.c_m), (2.0, Some(4.0)));
        assert_eq!(
            t.set("b_samples", Value::Int(-1)).unwrap_err().argument(),
            Some("b_samples")
        );
        assert!(t.set("b_samples", Value::Real(1.0)).is_err());
        assert!(t.set("nope", Value::Int(1)).is_err());
    }
}
