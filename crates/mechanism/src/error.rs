//! Errors that name the file, the field and the offending value, and the bounds every
//! mechanism value is checked against when a file is loaded.

use std::path::{Path, PathBuf};

/// Largest magnitude of a length (m) or an angle (rad) in a mechanism file, and of a
/// configuration value: far beyond any robot, and small enough that no product the kinematics
/// and the SVD form (sums of squares of Jacobian entries of long chains) can overflow.
pub const MAX_MAGNITUDE: f64 = 1e6;
/// Bounds of a velocity or effort limit (SI units): the weighted Jacobians scale by them and
/// by their reciprocals.
pub const MIN_RATE: f64 = 1e-9;
pub const MAX_RATE: f64 = 1e9;
/// Longest name (of a joint, chain or coordinate), in characters.
pub const MAX_NAME: usize = 200;
/// Longest piece of input text quoted in a message, in characters.
pub const MAX_QUOTE: usize = 200;

/// `s`, cut to [`MAX_QUOTE`] characters (with a note of its full length) so that an error
/// never echoes a huge input line.
pub fn clip(s: &str) -> std::borrow::Cow<'_, str> {
    match s.char_indices().nth(MAX_QUOTE) {
        None => s.into(),
        Some((end, _)) => format!("{}… ({} bytes in all)", &s[..end], s.len()).into(),
    }
}

/// A toml parse error, with every line of it cut by [`clip`] (the message quotes the
/// offending line and sometimes a string value); a long line is shown as a window around the
/// error so that the caret still points at it.
pub fn toml_message(text: &str, e: &toml::de::Error) -> String {
    let full = e.to_string();
    if full.lines().all(|l| l.chars().count() <= MAX_QUOTE) {
        return full;
    }
    let mut out = String::new();
    if let Some(span) = e.span() {
        let mut start = span.start.min(text.len());
        while !text.is_char_boundary(start) {
            start -= 1;
        }
        let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
        let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
        let line_no = text[..start].matches('\n').count() + 1;
        let column = text[line_start..start].chars().count() + 1;
        // Up to 60 characters either side of the error.
        let before: String = {
            let b: Vec<char> = text[line_start..start].chars().rev().take(60).collect();
            b.into_iter().rev().collect()
        };
        let after: String = text[start..line_end].chars().take(60).collect();
        out.push_str(&format!(
            "TOML parse error at line {line_no}, column {column}\n  |\n  | …{before}{after}…\n  |  {}^\n",
            " ".repeat(before.chars().count())
        ));
    }
    for l in e.message().lines() {
        out.push_str(&clip(l));
        out.push('\n');
    }
    out
}

/// Read a text file; invalid UTF-8 is reported with its line and column.
pub fn read_text(path: &Path) -> Result<String, std::io::Error> {
    let bytes = std::fs::read(path)?;
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let valid = &e.as_bytes()[..at];
        let line = valid.iter().filter(|&&b| b == b'\n').count() + 1;
        let line_start = valid.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        // Valid UTF-8 up to `at`: count characters, not bytes.
        let column = std::str::from_utf8(&valid[line_start..]).map_or(0, |s| s.chars().count()) + 1;
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("invalid UTF-8 at line {line}, column {column} (byte {at})"),
        )
    })
}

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
            value: clip(&format!("{value:?}")).into_owned(),
            message: message.into(),
        }
    }

    /// Require a finite number with |value| ≤ [`MAX_MAGNITUDE`] (a length or an angle).
    pub fn finite(&self, field: impl Into<String>, value: f64) -> Result<f64, MechanismError> {
        if value.is_finite() && value.abs() <= MAX_MAGNITUDE {
            Ok(value)
        } else {
            Err(self.field(field, value, "must be a finite number with |x| ≤ 1e6"))
        }
    }

    /// Require a finite number in (0, [`MAX_MAGNITUDE`]].
    pub fn positive(&self, field: impl Into<String>, value: f64) -> Result<f64, MechanismError> {
        if value.is_finite() && value > 0.0 && value <= MAX_MAGNITUDE {
            Ok(value)
        } else {
            Err(self.field(field, value, "must be a finite number > 0 and ≤ 1e6"))
        }
    }

    /// Require a velocity or effort limit in [[`MIN_RATE`], [`MAX_RATE`]].
    pub fn rate(&self, field: impl Into<String>, value: f64) -> Result<f64, MechanismError> {
        if (MIN_RATE..=MAX_RATE).contains(&value) {
            Ok(value)
        } else {
            Err(self.field(
                field,
                value,
                "must be a finite number > 0, between 1e-9 and 1e9",
            ))
        }
    }

    /// Require a name of at most [`MAX_NAME`] characters without control characters (names
    /// are CSV headers and appear in messages).
    pub fn name(&self, field: impl Into<String>, name: &str) -> Result<(), MechanismError> {
        if name.chars().count() > MAX_NAME {
            return Err(self.field(field, name, "a name may have at most 200 characters"));
        }
        if name.chars().any(char::is_control) {
            return Err(self.field(field, name, "a name may not contain control characters"));
        }
        Ok(())
    }

    /// Require `lower < upper`, both finite with |x| ≤ [`MAX_MAGNITUDE`].
    pub fn interval(
        &self,
        field: impl Into<String>,
        lower: f64,
        upper: f64,
    ) -> Result<(f64, f64), MechanismError> {
        let field = field.into();
        if ![lower, upper]
            .iter()
            .all(|v| v.is_finite() && v.abs() <= MAX_MAGNITUDE)
        {
            return Err(self.field(
                field,
                [lower, upper],
                "limits must be finite numbers with |x| ≤ 1e6",
            ));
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
