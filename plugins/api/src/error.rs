//! The typed error shared by the library crates.

use std::path::PathBuf;

/// Result alias with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in a plugin, with enough context to act on it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A vector had the wrong number of entries.
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        /// What was being checked (e.g. "input of CartPoleOde::step").
        what: String,
        /// The expected length.
        expected: usize,
        /// The length that was given.
        got: usize,
    },
    /// A value was NaN or infinite where a finite number is required.
    #[error("{what}: entry {index} is {value}, expected a finite number")]
    NotFinite {
        /// What was being checked.
        what: String,
        /// Index of the offending entry.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A parameter or argument was outside its valid range.
    #[error("{what}: {reason}")]
    Invalid {
        /// What was being checked (a config key, an argument name).
        what: String,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A config file could not be turned into plugins.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// A numerical method failed (e.g. a matrix that stayed indefinite with the
    /// largest jitter allowed).
    #[error("numerical failure in {what}: {reason}")]
    Numerical {
        /// Where (e.g. "GP delta p_dot: Cholesky of the Gram matrix").
        what: String,
        /// What happened.
        reason: String,
    },
    /// A simulation engine reported a failure.
    #[error("simulation failed: {0}")]
    Simulation(String),
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            reason: reason.into(),
        }
    }
}

/// The first of `rules` — `(key, holds, what it must be, the value)` — that does not
/// hold, as an error naming `what.key`, the rule and the value: one broken key per
/// message, not the list of every rule.
pub fn first_broken_rule(what: &str, rules: &[(&str, bool, &str, String)]) -> Result<()> {
    match rules.iter().find(|(_, ok, _, _)| !ok) {
        Some((key, _, rule, got)) => Err(Error::invalid(
            format!("{what}.{key}"),
            format!("must be {rule}, got {got}"),
        )),
        None => Ok(()),
    }
}

/// Checks that `values` has `expected` entries, all finite.
pub fn check_vector(what: &str, values: &[f64], expected: usize) -> Result<()> {
    if values.len() != expected {
        return Err(Error::Dimension {
            what: what.to_string(),
            expected,
            got: values.len(),
        });
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: what.to_string(),
            index,
            value,
        });
    }
    Ok(())
}
