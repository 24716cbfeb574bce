//! The data behind a figure, written as CSV.

use std::fmt::Write as _;
use std::path::Path;

use super::PaperError;

/// A table of numbers with named columns, written as CSV (one header line, then one line per
/// row; numbers in Rust's shortest round-trip form, flags as 0/1).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub columns: Vec<&'static str>,
    /// Rows, each with one value per column.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// An empty table with these columns.
    #[must_use]
    pub fn new(columns: &[&'static str]) -> Self {
        Self { columns: columns.to_vec(), rows: Vec::new() }
    }

    /// Appends a row (one value per column; a longer or shorter row is written as it is).
    pub fn push(&mut self, row: Vec<f64>) {
        self.rows.push(row);
    }

    /// The CSV text.
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut out = self.columns.join(",");
        out.push('\n');
        for row in &self.rows {
            for (i, v) in row.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                let _ = write!(out, "{v}");
            }
            out.push('\n');
        }
        out
    }

    /// Writes the CSV text to `path`.
    ///
    /// # Errors
    /// The file cannot be written.
    pub fn write(&self, path: &Path) -> Result<(), PaperError> {
        std::fs::write(path, self.to_csv()).map_err(|source| PaperError::Io { path: path.to_path_buf(), source })
    }
}
