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
    /// The mass matrix could not be inverted.
    #[error("mass_matrix: not invertible (expected symmetric positive definite)")]
    SingularMass,
}

impl CoreError {
    pub fn invalid(
        field: impl Into<String>,
        value: impl ToString,
        expected: impl Into<String>,
    ) -> Self {
        CoreError::InvalidParameter {
            field: field.into(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}
