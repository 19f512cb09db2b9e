//! Errors of sampler construction, spec validation and CSV loading.

use thiserror::Error;

/// Why a sampler could not be built.
///
/// Field paths (`sampler.axes[2].step`, `sampler.count`, ...) refer to the job's `[sampler]`
/// table; the direct constructors ([`crate::Grid::new`], [`crate::Sobol::new`], ...) use the
/// same paths, with `axes[j]` meaning configuration column `j` (0-based).
#[derive(Debug, Error)]
pub enum SamplerError {
    /// A field has a value that is not allowed, or is set where this kind does not use it.
    #[error("{field} = {value}: {reason}")]
    Invalid {
        /// Path of the offending field, e.g. `sampler.axes[2].step`.
        field: String,
        /// The offending value as written (or as derived, e.g. a default joint limit).
        value: String,
        /// What is wrong and, where useful, what to write instead.
        reason: String,
    },
    /// A field that this kind needs is not set.
    #[error("{field} is missing: {reason}")]
    Missing {
        /// Path of the missing field.
        field: String,
        /// Why it is needed.
        reason: String,
    },
    /// The number of grid configurations does not fit in a `u64`.
    #[error("{field}: the grid {detail} has more than {max} configurations (u64 overflow); reduce the counts or use kind = \"sobol\" or \"random\" with an explicit count", max = u64::MAX)]
    Overflow {
        /// Path of the field whose count overflowed (`sampler.axes` for the product).
        field: String,
        /// The per-axis counts, e.g. `1000 × 1000 × ...`.
        detail: String,
    },
    /// The set is larger than the configured limit and was not confirmed.
    #[error("sampler: {what} has {size} configurations, more than the limit of {max}; to run it, set `max_configurations = {size}` in the job's [sampler] table or pass --yes-large")]
    TooLarge {
        /// Number of configurations the sampler would produce.
        size: u64,
        /// The limit in force.
        max: u64,
        /// What was sized, e.g. `the grid 101 × 101 × 101`.
        what: String,
    },
    /// A CSV field could not be used.
    #[error("{path}: line {line}, column {column}: {reason} (value `{value}`)")]
    Csv {
        /// The file, as given for error messages.
        path: String,
        /// 1-based line number in the file.
        line: usize,
        /// 1-based column (comma-separated field) number.
        column: usize,
        /// The field's text, trimmed (empty for a missing field).
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A CSV file has no data rows.
    #[error("{path}: no configurations (only blank lines, comments or a header)")]
    EmptyList {
        /// The file, as given for error messages.
        path: String,
    },
    /// A list file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file that could not be read.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

/// Longest piece of input text quoted in a message, in characters.
pub const MAX_QUOTE: usize = 200;

/// `s`, cut to [`MAX_QUOTE`] characters (with a note of its full length) so that an error
/// never echoes a huge input line. (The same rule as `wsmap_mechanism::error::clip`; this crate
/// does not depend on that one.)
pub fn clip(s: &str) -> String {
    match s.char_indices().nth(MAX_QUOTE) {
        None => s.to_string(),
        Some((end, _)) => format!("{}… ({} bytes in all)", &s[..end], s.len()),
    }
}

/// A value as a message shows it: numbers in shortest round-trip form (`1e-300`, not 300
/// digits), text cut by [`clip`].
pub(crate) trait Shown {
    fn shown(&self) -> String;
}

impl Shown for f64 {
    fn shown(&self) -> String {
        format!("{self:?}")
    }
}

macro_rules! shown_display {
    ($($t:ty),*) => {$(
        impl Shown for $t {
            fn shown(&self) -> String {
                self.to_string()
            }
        }
    )*};
}
shown_display!(i32, u64, usize);

impl Shown for str {
    fn shown(&self) -> String {
        clip(self)
    }
}

impl Shown for String {
    fn shown(&self) -> String {
        clip(self)
    }
}

impl<T: Shown + ?Sized> Shown for &T {
    fn shown(&self) -> String {
        (**self).shown()
    }
}

impl SamplerError {
    pub(crate) fn invalid(
        field: impl Into<String>,
        value: impl Shown,
        reason: impl Into<String>,
    ) -> Self {
        SamplerError::Invalid {
            field: field.into(),
            value: value.shown(),
            reason: reason.into(),
        }
    }

    pub(crate) fn missing(field: impl Into<String>, reason: impl Into<String>) -> Self {
        SamplerError::Missing {
            field: field.into(),
            reason: reason.into(),
        }
    }
}
