//! Errors that name the file, the field and the offending value.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum MechanismError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax errors and unknown/missing fields (the message carries line and column).
    #[error("{file}: {message}")]
    Parse { file: PathBuf, message: String },
    /// A field whose value is out of range or inconsistent.
    #[error("{file}: field `{field}`: {message} (got {value})")]
    Field {
        file: PathBuf,
        field: String,
        value: String,
        message: String,
    },
    #[error("{file}: URDF: {message}")]
    Urdf { file: PathBuf, message: String },
}

/// Collects the context (file, field path) while validating a parsed spec.
#[derive(Clone, Debug)]
pub struct Ctx {
    pub file: PathBuf,
}

impl Ctx {
    pub fn new(file: impl Into<PathBuf>) -> Self {
        Self { file: file.into() }
    }

    /// An error for `field` having `value`.
    pub fn field(
        &self,
        field: impl Into<String>,
        value: impl std::fmt::Debug,
        message: impl Into<String>,
    ) -> MechanismError {
        MechanismError::Field {
            file: self.file.clone(),
            field: field.into(),
            value: format!("{value:?}"),
            message: message.into(),
        }
    }

    /// Require a finite number.
    pub fn finite(&self, field: impl Into<String>, value: f64) -> Result<f64, MechanismError> {
        if value.is_finite() {
            Ok(value)
        } else {
            Err(self.field(field, value, "must be a finite number"))
        }
    }

    /// Require a finite, strictly positive number.
    pub fn positive(&self, field: impl Into<String>, value: f64) -> Result<f64, MechanismError> {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err(self.field(field, value, "must be a finite number > 0"))
        }
    }

    /// Require finite `lower < upper`.
    pub fn interval(
        &self,
        field: impl Into<String>,
        lower: f64,
        upper: f64,
    ) -> Result<(f64, f64), MechanismError> {
        let field = field.into();
        if !lower.is_finite() || !upper.is_finite() {
            return Err(self.field(field, [lower, upper], "limits must be finite numbers"));
        }
        if lower >= upper {
            return Err(self.field(
                field,
                [lower, upper],
                "lower limit must be below upper limit",
            ));
        }
        Ok((lower, upper))
    }
}
