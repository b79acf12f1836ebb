//! Errors of the core: each names the field, the value and what was expected.
use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A parameter outside its physical range.
    #[error("{field}: got {value}, expected {expected}")]
    InvalidParameter {
        field: String,
        value: String,
        expected: String,
    },
    /// The simulated state turned NaN or infinite.
    #[error("simulation: the state turned non-finite at t = {time_s} s; expected forces, speeds and dt_s the model can integrate (weather within physical bounds, a smaller dt_s)")]
    Diverged { time_s: f64 },
    /// The mass matrix could not be inverted.
    #[error("mass_matrix: not invertible (expected symmetric positive definite)")]
    SingularMass,
}

impl CoreError {
    pub fn invalid(
        field: impl Into<String>,
        value: impl Shown,
        expected: impl Into<String>,
    ) -> Self {
        CoreError::InvalidParameter {
            field: field.into(),
            value: value.shown(),
            expected: expected.into(),
        }
    }
}

/// A value as an error message shows it: numbers short (1e200, not 201 digits).
pub trait Shown {
    fn shown(&self) -> String;
}

impl Shown for f64 {
    fn shown(&self) -> String {
        let a = self.abs();
        if a == 0.0 || !a.is_finite() || (1e-4..1e9).contains(&a) {
            format!("{self}")
        } else {
            format!("{self:e}")
        }
    }
}

impl Shown for usize {
    fn shown(&self) -> String {
        self.to_string()
    }
}

impl Shown for &str {
    fn shown(&self) -> String {
        (*self).to_string()
    }
}

impl Shown for String {
    fn shown(&self) -> String {
        self.clone()
    }
}
