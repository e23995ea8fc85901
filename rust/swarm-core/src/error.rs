//! Error types of the core. None of them is ever a panic.

use std::fmt;

/// An invalid configuration value; `field` is a dotted path such as `swarm.max_acc`.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    pub field: String,
    pub reason: String,
}

impl ConfigError {
    pub fn new(field: impl Into<String>, reason: String) -> Self {
        Self {
            field: field.into(),
            reason,
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid configuration field `{}`: {}",
            self.field, self.reason
        )
    }
}

impl std::error::Error for ConfigError {}

/// Misuse of an environment at run time.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EnvError {
    /// `step` before the first `reset`, or after the episode ended.
    #[error("{0}")]
    NeedsReset(&'static str),
    /// An action buffer of the wrong length.
    #[error("expected {expected} action values ({per_drone} per drone), got {got}")]
    ActionShape {
        expected: usize,
        per_drone: usize,
        got: usize,
    },
    /// A controller built for another scenario.
    #[error("{0}")]
    Incompatible(&'static str),
    /// A non-finite action value for drone `drone`.
    #[error("action of drone_{drone} is not finite: {value}")]
    NonFiniteAction { drone: usize, value: f32 },
}
