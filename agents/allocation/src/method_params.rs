//! Every method's parameters in one value, addressed as `<section>.<key>`: `saude.*`, `dtag.*`,
//! `dtap.*`, `dtas.*` (each method's own config) and `interference.*` (the body's rule, the same
//! for every method). The scenario's `[methods.<section>]` tables and `run --set` go through
//! [`MethodParams::set`]; `summary.json` records [`MethodParams::entries_for`] per trial.

use scenario::spec::{Scenario, ScenarioError};

use crate::dtag::DtagConfig;
use crate::interference::InterferenceRule;
use crate::method::Method;
use crate::params::{ParamError, Params};
use crate::saude::SaudeConfig;
use crate::ssi::SsiConfig;

/// The sections, in the order error messages list them.
pub const SECTIONS: [&str; 5] = ["saude", "dtap", "dtas", "dtag", "interference"];

/// Parameters of all four methods and of the interference rule.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MethodParams {
    pub saude: SaudeConfig,
    pub dtag: DtagConfig,
    /// DTAP and DTAS share the SSI core's parameters, but each method has its own set.
    pub dtap: SsiConfig,
    pub dtas: SsiConfig,
    pub interference: InterferenceRule,
}

/// Why `section.key=value` could not be applied.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MethodParamError {
    /// Not of the form `section.key`, or an unknown section.
    UnknownSection {
        name: String,
    },
    Param {
        section: &'static str,
        error: ParamError,
    },
}

impl std::fmt::Display for MethodParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MethodParamError::UnknownSection { name } => write!(
                f,
                "'{name}' is not a method parameter: use SECTION.KEY with SECTION one of {}",
                SECTIONS.join(", ")
            ),
            MethodParamError::Param { section, error } => write!(f, "{section}: {error}"),
        }
    }
}

impl std::error::Error for MethodParamError {}

impl MethodParams {
    /// Set `name` (`section.key`) from its text form.
    pub fn set(&mut self, name: &str, value: &str) -> Result<(), MethodParamError> {
        let unknown = || MethodParamError::UnknownSection { name: name.to_string() };
        let (section, key) = name.split_once('.').ok_or_else(unknown)?;
        let (section, result) = match section {
            "saude" => ("saude", self.saude.set(key, value)),
            "dtag" => ("dtag", self.dtag.set(key, value)),
            "dtap" => ("dtap", self.dtap.set(key, value)),
            "dtas" => ("dtas", self.dtas.set(key, value)),
            "interference" => ("interference", self.interference.set(key, value)),
            _ => return Err(unknown()),
        };
        result.map_err(|error| MethodParamError::Param { section, error })
    }

    /// Apply `section.key=value` settings in order (later ones win).
    pub fn apply<'a>(
        &mut self,
        settings: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<(), MethodParamError> {
        settings.into_iter().try_for_each(|(name, value)| self.set(name, value))
    }

    /// The scenario's `[methods.*]` settings, then `overrides` (`section.key`, value; e.g. from
    /// `run --set`). A bad scenario setting names the file, line and field; a bad override names
    /// the `--set` it came from.
    pub fn from_scenario(scenario: &Scenario, overrides: &[(String, String)]) -> Result<Self, ScenarioError> {
        let mut params = MethodParams::default();
        for s in &scenario.method_settings {
            params.set(&s.name, &s.value).map_err(|e| ScenarioError {
                file: scenario.file.clone(),
                line: s.line,
                field: Some(format!("methods.{}", s.name)),
                message: e.to_string(),
            })?;
        }
        for (name, value) in overrides {
            params.set(name, value).map_err(|e| ScenarioError {
                file: "--set".into(),
                line: 0,
                field: Some(name.clone()),
                message: e.to_string(),
            })?;
        }
        Ok(params)
    }

    /// The parameters that govern `method`: its own section and the interference rule, as
    /// `section.key` with the value's text form.
    pub fn entries_for(&self, method: Method) -> Vec<(String, String)> {
        let own = match method {
            Method::Saude => self.saude.entries(),
            Method::Dtag => self.dtag.entries(),
            Method::Dtap => self.dtap.entries(),
            Method::Dtas => self.dtas.entries(),
        };
        let own = own.into_iter().map(|(k, v)| (format!("{}.{k}", method.name()), v));
        let rule = self.interference.entries().into_iter().map(|(k, v)| (format!("interference.{k}"), v));
        own.chain(rule).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sections_route_to_their_method_and_dtap_dtas_stay_apart() {
        let mut p = MethodParams::default();
        p.set("dtap.theta_hop", "-3").unwrap();
        p.set("interference.enabled", "false").unwrap();
        assert_eq!(p.dtap.theta_hop, -3.0);
        assert_eq!(p.dtas.theta_hop, SsiConfig::default().theta_hop);
        assert!(!p.interference.enabled);
        let e = p.entries_for(Method::Dtap);
        assert!(e.contains(&("dtap.theta_hop".to_string(), "-3".to_string())));
        assert!(e.contains(&("interference.enabled".to_string(), "false".to_string())));
        assert!(!e.iter().any(|(k, _)| k.starts_with("saude.")));
    }

    #[test]
    fn errors_name_the_sections_or_the_valid_keys() {
        let mut p = MethodParams::default();
        let e = p.set("sauda.window", "1s").unwrap_err().to_string();
        assert!(e.contains("saude, dtap, dtas, dtag, interference"), "{e}");
        let e = p.set("dtag.theta", "1").unwrap_err().to_string();
        assert!(e.starts_with("dtag: unknown parameter 'theta' (valid: theta_idl,"), "{e}");
        let e = p.set("saude.window", "soon").unwrap_err().to_string();
        assert!(e.contains("is not a duration"), "{e}");
    }
}
