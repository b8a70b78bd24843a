//! Method parameters by name: the scenario's `[methods.<method>]` tables and
//! `patrolbench run --set <method>.KEY=VALUE` set them through [`Params`], and `summary.json`
//! records every trial's effective values through [`Params::entries`].
//!
//! A config struct lists its parameters once, in [`params!`](crate::params!); each field's type says how its
//! text form is read and written ([`ParamValue`]).

use std::fmt;

use scenario::time::{SimDuration, parse_duration};

/// One settable parameter: its key, unit and meaning (shown in error messages and docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamInfo {
    pub key: &'static str,
    pub unit: &'static str,
    pub doc: &'static str,
}

/// Why a parameter could not be set.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ParamError {
    UnknownKey { key: String, valid: Vec<&'static str> },
    BadValue { key: &'static str, value: String, expected: String },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamError::UnknownKey { key, valid } => {
                write!(f, "unknown parameter '{key}' (valid: {})", valid.join(", "))
            }
            ParamError::BadValue { key, value, expected } => {
                write!(f, "parameter '{key}': '{value}' is not {expected}")
            }
        }
    }
}

impl std::error::Error for ParamError {}

/// A parameter value's text form.
pub trait ParamValue: Sized {
    /// What a valid value looks like, for error messages.
    const EXPECTED: &'static str;
    fn parse_param(text: &str) -> Option<Self>;
    fn format_param(&self) -> String;
}

impl ParamValue for f64 {
    const EXPECTED: &'static str = "a finite number";
    fn parse_param(text: &str) -> Option<Self> {
        text.trim().parse::<f64>().ok().filter(|v| v.is_finite())
    }
    fn format_param(&self) -> String {
        format!("{self}")
    }
}

impl ParamValue for u32 {
    const EXPECTED: &'static str = "a whole number";
    fn parse_param(text: &str) -> Option<Self> {
        text.trim().parse().ok()
    }
    fn format_param(&self) -> String {
        self.to_string()
    }
}

impl ParamValue for u8 {
    const EXPECTED: &'static str = "a whole number from 0 to 255";
    fn parse_param(text: &str) -> Option<Self> {
        text.trim().parse().ok()
    }
    fn format_param(&self) -> String {
        self.to_string()
    }
}

impl ParamValue for bool {
    const EXPECTED: &'static str = "true or false";
    fn parse_param(text: &str) -> Option<Self> {
        match text.trim() {
            "true" | "on" => Some(true),
            "false" | "off" => Some(false),
            _ => None,
        }
    }
    fn format_param(&self) -> String {
        self.to_string()
    }
}

impl ParamValue for SimDuration {
    const EXPECTED: &'static str = "a duration (e.g. 400ms, 3s, 2m)";
    fn parse_param(text: &str) -> Option<Self> {
        parse_duration(text.trim()).ok()
    }
    fn format_param(&self) -> String {
        // Divided, not multiplied by 1e-6, so 400 ms prints as 0.4 s.
        format!("{}s", self.micros() as f64 / 1e6)
    }
}

/// A method's parameter set, settable by key.
pub trait Params {
    /// Every key, in declaration order.
    fn info() -> &'static [ParamInfo];
    /// Set `key` from its text form.
    fn set(&mut self, key: &str, value: &str) -> Result<(), ParamError>;
    /// Every key with its current value, as text that [`Params::set`] accepts.
    fn entries(&self) -> Vec<(&'static str, String)>;
}

/// The error for a key that [`Params::info`] does not list.
pub fn unknown_key<P: Params>(key: &str) -> ParamError {
    ParamError::UnknownKey { key: key.to_string(), valid: P::info().iter().map(|i| i.key).collect() }
}

/// Parse `value` for `key` as a `T`.
pub fn parse_value<T: ParamValue>(key: &'static str, value: &str) -> Result<T, ParamError> {
    T::parse_param(value).ok_or_else(|| ParamError::BadValue {
        key,
        value: value.to_string(),
        expected: T::EXPECTED.to_string(),
    })
}

/// Implements [`Params`] for a config struct from one list of its fields:
/// `params!(Config { field: "unit", "meaning"; ... });` (each field's type implements
/// [`ParamValue`]).
#[macro_export]
macro_rules! params {
    ($ty:ty { $($field:ident : $unit:literal, $doc:literal;)* }) => {
        impl $crate::params::Params for $ty {
            fn info() -> &'static [$crate::params::ParamInfo] {
                &[$($crate::params::ParamInfo { key: stringify!($field), unit: $unit, doc: $doc },)*]
            }
            fn set(&mut self, key: &str, value: &str) -> Result<(), $crate::params::ParamError> {
                match key {
                    $(stringify!($field) => {
                        self.$field = $crate::params::parse_value(stringify!($field), value)?;
                        Ok(())
                    })*
                    _ => Err($crate::params::unknown_key::<Self>(key)),
                }
            }
            fn entries(&self) -> Vec<(&'static str, String)> {
                vec![$((stringify!($field), $crate::params::ParamValue::format_param(&self.$field)),)*]
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct Demo {
        weight: f64,
        wait: SimDuration,
        on: bool,
    }
    params!(Demo {
        weight: "", "a weight";
        wait: "s", "a wait";
        on: "", "a switch";
    });

    #[test]
    fn set_and_read_back_by_key() {
        let mut d = Demo::default();
        d.set("weight", "2.5").unwrap();
        d.set("wait", "400ms").unwrap();
        d.set("on", "true").unwrap();
        assert_eq!((d.weight, d.wait, d.on), (2.5, SimDuration::from_millis(400), true));
        assert_eq!(
            d.entries(),
            vec![("weight", "2.5".to_string()), ("wait", "0.4s".to_string()), ("on", "true".to_string())]
        );
    }

    #[test]
    fn unknown_keys_list_the_valid_ones_and_bad_values_say_what_was_expected() {
        let mut d = Demo::default();
        let e = d.set("wieght", "1").unwrap_err();
        assert_eq!(e.to_string(), "unknown parameter 'wieght' (valid: weight, wait, on)");
        let e = d.set("weight", "inf").unwrap_err();
        assert_eq!(e.to_string(), "parameter 'weight': 'inf' is not a finite number");
        assert!(d.set("on", "yes").is_err());
    }
}
