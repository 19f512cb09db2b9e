//! Explicit configuration lists read from CSV.

use std::path::Path;

use crate::error::clip;
use crate::{SamplerError, MAX_VALUE};

/// Read a text file; invalid UTF-8 is reported with its line and column. (The same rule as
/// `wsmap_mechanism::error::read_text`.)
fn read_text(path: &Path) -> Result<String, std::io::Error> {
    let bytes = std::fs::read(path)?;
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let valid = &e.as_bytes()[..at];
        let line = valid.iter().filter(|&&b| b == b'\n').count() + 1;
        let line_start = valid.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let column = std::str::from_utf8(&valid[line_start..]).map_or(0, |s| s.chars().count()) + 1;
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("invalid UTF-8 at line {line}, column {column} (byte {at})"),
        )
    })
}

/// Configurations given row by row, read from CSV text (the `wsmap eval` CONFIGS.csv format).
///
/// Format: one configuration per line, `dim` comma-separated numbers (surrounding spaces
/// ignored). Blank lines and lines whose first non-space character is `#` are skipped. The
/// first remaining line is a header of column names if none of its fields is a number (names
/// may be wrapped in double quotes). Values must be finite. Configuration `i` is the `i`-th
/// data row.
#[derive(Clone, Debug)]
pub struct ExplicitList {
    path: String,
    header: Option<Vec<String>>,
    header_line: usize,
    dim: usize,
    values: Vec<f64>,
}

impl ExplicitList {
    /// Parses `text`; `path_for_errors` names the file in error messages. Every row (and the
    /// header, if any) must have `expected_dim` columns.
    ///
    /// Errors ([`SamplerError::Csv`]) give the line, the column and the offending value;
    /// [`SamplerError::EmptyList`] if there is no data row.
    pub fn from_csv_str(
        text: &str,
        path_for_errors: impl AsRef<Path>,
        expected_dim: usize,
    ) -> Result<Self, SamplerError> {
        let path = path_for_errors.as_ref().display().to_string();
        if expected_dim == 0 {
            return Err(SamplerError::invalid(
                "sampler.file",
                &path,
                "a configuration needs at least one column",
            ));
        }
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut list = ExplicitList {
            path,
            header: None,
            header_line: 0,
            dim: expected_dim,
            values: Vec::new(),
        };
        let mut first = true;
        for (n, line) in text.lines().enumerate() {
            let trimmed = line.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                continue;
            }
            let line_no = n + 1;
            if first && line.split(',').all(|f| f.trim().parse::<f64>().is_err()) {
                let names = line
                    .split(',')
                    .map(|f| f.trim().trim_matches('"').trim().to_string())
                    .collect::<Vec<_>>();
                list.check_count(line_no, &names, |s| s.as_str())?;
                if let Some(c) = names.iter().position(|s| s.is_empty()) {
                    return Err(SamplerError::Csv {
                        path: list.path,
                        line: line_no,
                        column: c + 1,
                        value: String::new(),
                        reason: "empty column name in the header row".into(),
                    });
                }
                list.header = Some(names);
                list.header_line = line_no;
                first = false;
                continue;
            }
            list.parse_row(line_no, line, first)?;
            first = false;
        }
        if list.values.is_empty() {
            return Err(SamplerError::EmptyList { path: list.path });
        }
        list.values.shrink_to_fit();
        Ok(list)
    }

    /// Reads and parses the CSV file at `path` (see [`ExplicitList::from_csv_str`]).
    pub fn from_file(path: impl AsRef<Path>, expected_dim: usize) -> Result<Self, SamplerError> {
        let path = path.as_ref();
        let text = read_text(path).map_err(|source| SamplerError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_csv_str(&text, path, expected_dim)
    }

    fn parse_row(&mut self, line_no: usize, line: &str, first: bool) -> Result<(), SamplerError> {
        let fields: Vec<&str> = line.split(',').collect();
        self.check_count(line_no, &fields, |s| s)?;
        for (c, field) in fields.iter().enumerate() {
            let value = field.trim();
            let error = |reason: &str| SamplerError::Csv {
                path: self.path.clone(),
                line: line_no,
                column: c + 1,
                value: clip(value),
                reason: reason.to_string(),
            };
            let x = match value.parse::<f64>() {
                _ if value.is_empty() => return Err(error("empty field")),
                Ok(x) if x.is_finite() && x.abs() <= MAX_VALUE => x,
                Ok(x) if x.is_finite() => return Err(error("outside [-1e6, 1e6]")),
                Ok(_) => return Err(error("not a finite number")),
                Err(_) if first => {
                    return Err(error(
                        "not a number (a header row must hold names only, no numbers)",
                    ))
                }
                Err(_) => return Err(error("not a number")),
            };
            self.values.push(x);
        }
        Ok(())
    }

    fn check_count<T>(
        &self,
        line_no: usize,
        fields: &[T],
        text: impl Fn(&T) -> &str,
    ) -> Result<(), SamplerError> {
        let found = fields.len();
        if found == self.dim {
            return Ok(());
        }
        let (column, value, reason) = if found > self.dim {
            (
                self.dim + 1,
                clip(text(&fields[self.dim]).trim()),
                format!("extra column: expected {} columns, found {found}", self.dim),
            )
        } else {
            (
                found + 1,
                String::new(),
                format!(
                    "missing column: expected {} columns, found {found}",
                    self.dim
                ),
            )
        };
        Err(SamplerError::Csv {
            path: self.path.clone(),
            line: line_no,
            column,
            value,
            reason,
        })
    }

    /// Column names from the header row, if the file has one.
    pub fn header(&self) -> Option<&[String]> {
        self.header.as_deref()
    }

    /// 1-based line number of the header row (0 if none), for error messages.
    pub fn header_line(&self) -> usize {
        self.header_line
    }

    /// The file name used in messages.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Number of configuration columns.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The smallest and largest value of each column.
    pub fn ranges(&self) -> Vec<(f64, f64)> {
        let mut r = vec![(f64::INFINITY, f64::NEG_INFINITY); self.dim];
        for row in self.values.chunks_exact(self.dim) {
            for ((lo, hi), &v) in r.iter_mut().zip(row) {
                *lo = lo.min(v);
                *hi = hi.max(v);
            }
        }
        r
    }

    /// Number of configurations (data rows).
    pub fn len(&self) -> u64 {
        (self.values.len() / self.dim) as u64
    }

    /// Always false (an empty file is refused).
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    #[inline]
    pub(crate) fn fill_unchecked(&self, index: u64, out: &mut [f64]) {
        let start = index as usize * self.dim;
        out.copy_from_slice(&self.values[start..start + self.dim]);
    }
}
