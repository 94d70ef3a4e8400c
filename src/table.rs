//! Numeric CSV tables: a header of column names, then one row of numbers per line —
//! the one CSV layer of the crate (simulate, model, plan and run outputs, the inputs
//! and transitions a user gives, the trajectories `compare` reads back).
//!
//! A blank cell stands for a missing value: written for NaN, read back as NaN where
//! the reader allows blanks (a trajectory's final state has no input).
//! Every error names the file, the line and, where it applies, the column.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A CSV file that does not have the expected shape or content.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{}: {message}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct CsvError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line, where the problem is on one line.
    pub line: Option<usize>,
    /// What is wrong and what was expected.
    pub message: String,
}

/// A numeric table: column names and rows of numbers (finite, or NaN for a blank
/// cell).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names, from the header line.
    pub header: Vec<String>,
    /// One entry per data line, each with `header.len()` values: finite numbers, NaN
    /// for a blank cell.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Parses CSV text read from `file` (used in messages). Blank lines are skipped;
    /// every other line must have as many fields as the header, each a finite number.
    pub fn parse(text: &str, file: &Path) -> Result<Self, CsvError> {
        Self::parse_expecting(text, file, None)
    }

    /// [`Self::parse`] that reads a blank cell as NaN (a missing value) instead of
    /// refusing it.
    pub fn parse_with_blanks(text: &str, file: &Path) -> Result<Self, CsvError> {
        Self::parse_with(text, file, None, true)
    }

    /// [`Self::parse`], and when `expected` is given, the header must be exactly those
    /// names in that order (checked before any data line).
    pub fn parse_expecting(text: &str, file: &Path, expected: Option<&[String]>) -> Result<Self, CsvError> {
        Self::parse_with(text, file, expected, false)
    }

    fn parse_with(
        text: &str,
        file: &Path,
        expected: Option<&[String]>,
        blanks: bool,
    ) -> Result<Self, CsvError> {
        let err = |line: Option<usize>, message: String| CsvError {
            file: file.to_path_buf(),
            line,
            message,
        };
        // A byte-order mark (spreadsheet exports write one) is not part of the header.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
            .filter(|(_, l)| !l.trim().is_empty());
        let (header_line, header) = lines
            .next()
            .ok_or_else(|| err(None, "the file is empty; expected a header line".into()))?;
        let header: Vec<String> = header.split(',').map(|h| h.trim().to_string()).collect();
        if let Some(i) = header.iter().position(|h| h.is_empty()) {
            return Err(err(
                Some(header_line),
                format!("header column {} has no name", i + 1),
            ));
        }
        if let Some(expected) = expected
            && header != expected
        {
            return Err(err(
                Some(header_line),
                format!(
                    "header is `{}`, expected `{}`",
                    header.join(","),
                    expected.join(",")
                ),
            ));
        }
        let mut rows = Vec::new();
        for (line, text) in lines {
            let fields: Vec<&str> = text.split(',').collect();
            if fields.len() != header.len() {
                return Err(err(
                    Some(line),
                    format!(
                        "expected {} columns ({}), found {}",
                        header.len(),
                        header.join(","),
                        fields.len()
                    ),
                ));
            }
            let mut row = Vec::with_capacity(fields.len());
            for (field, name) in fields.iter().zip(&header) {
                if blanks && field.trim().is_empty() {
                    row.push(f64::NAN);
                    continue;
                }
                let v: f64 = field.trim().parse().map_err(|_| {
                    err(
                        Some(line),
                        format!("column `{name}`: {:?} is not a number", field.trim()),
                    )
                })?;
                if !v.is_finite() {
                    return Err(err(
                        Some(line),
                        format!("column `{name}`: {v} is not a finite number"),
                    ));
                }
                row.push(v);
            }
            rows.push(row);
        }
        Ok(Table { header, rows })
    }

    /// Reads and parses the CSV file at `path`.
    pub fn read(path: &Path) -> Result<Self, CsvError> {
        Self::parse(&read_text(path)?, path)
    }

    /// Reads the CSV file at `path`, blank cells as NaN ([`Self::parse_with_blanks`]).
    pub fn read_with_blanks(path: &Path) -> Result<Self, CsvError> {
        Self::parse_with_blanks(&read_text(path)?, path)
    }

    /// Reads a CSV file whose header must be exactly `expected` (in that order).
    pub fn read_with_header(path: &Path, expected: &[String]) -> Result<Self, CsvError> {
        Self::parse_expecting(&read_text(path)?, path, Some(expected))
    }

    /// The table as CSV text. Numbers are written in Rust's shortest round-trip form,
    /// so reading the text back gives the same bits; NaN is written as a blank cell.
    pub fn to_csv(&self) -> String {
        let mut out = self.header.join(",");
        out.push('\n');
        for row in &self.rows {
            for (i, v) in row.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                if !v.is_nan() {
                    let _ = write!(out, "{v}");
                }
            }
            out.push('\n');
        }
        out
    }
}

fn read_text(path: &Path) -> Result<String, CsvError> {
    std::fs::read_to_string(path).map_err(|e| CsvError {
        file: path.to_path_buf(),
        line: None,
        message: format!("cannot read the file: {e}"),
    })
}

/// Parses a comma-separated list of `n` finite numbers (a CLI argument such as
/// `--x0 0,0,0.1,0`); `what` names the argument in errors.
pub fn parse_vector(what: &str, text: &str, n: usize) -> Result<Vec<f64>, String> {
    let values: Vec<f64> = text
        .split(',')
        .enumerate()
        .map(|(i, s)| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{what}: entry {} ({:?}) is not a finite number", i + 1, s.trim()))
        })
        .collect::<Result<_, _>>()?;
    if values.len() != n {
        return Err(format!(
            "{what}: expected {n} comma-separated values, got {}",
            values.len()
        ));
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Table, CsvError> {
        Table::parse(text, Path::new("in.csv"))
    }

    #[test]
    fn round_trips_exactly() {
        let t = Table {
            header: vec!["a".into(), "b".into()],
            rows: vec![vec![0.1, -1e-300], vec![std::f64::consts::PI, 3.0]],
        };
        assert_eq!(parse(&t.to_csv()).unwrap(), t);
    }

    /// NaN is written as a blank cell and read back as NaN where blanks are allowed;
    /// elsewhere a blank cell is an error naming its line and column.
    #[test]
    fn blank_cells_are_missing_values() {
        let t = Table {
            header: vec!["t".into(), "x".into(), "u".into()],
            rows: vec![vec![0.0, 1.5, 2.0], vec![0.05, 1.25, f64::NAN]],
        };
        let text = t.to_csv();
        assert_eq!(text, "t,x,u\n0,1.5,2\n0.05,1.25,\n");
        let back = Table::parse_with_blanks(&text, Path::new("in.csv")).unwrap();
        assert_eq!(back.rows[0], t.rows[0]);
        assert!(back.rows[1][2].is_nan() && back.rows[1][..2] == t.rows[1][..2]);
        let err = parse(&text).unwrap_err().to_string();
        assert_eq!(err, "in.csv:3: column `u`: \"\" is not a number");
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = parse("u\n1\n2,3\n").unwrap_err();
        assert_eq!(e.to_string(), "in.csv:3: expected 1 columns (u), found 2");
        let e = parse("a,b\n1,2\n\n1,x\n").unwrap_err();
        assert_eq!(e.to_string(), "in.csv:4: column `b`: \"x\" is not a number");
        let e = parse("a\nNaN\n").unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(e.message.contains("not a finite number"), "{e}");
        assert!(parse("").is_err());
        assert!(
            parse("a,,b\n")
                .unwrap_err()
                .to_string()
                .contains("column 2 has no name")
        );
        let e = Table::parse_expecting("\nx,y\n1,z\n", Path::new("in.csv"), Some(&["u".to_string()]))
            .unwrap_err();
        assert_eq!(e.to_string(), "in.csv:2: header is `x,y`, expected `u`");
    }

    #[test]
    fn parses_vectors_with_count_check() {
        assert_eq!(
            parse_vector("--x0", "1, -2.5,0", 3).unwrap(),
            vec![1.0, -2.5, 0.0]
        );
        assert!(parse_vector("--x0", "1,2", 3).unwrap_err().contains("expected 3"));
        assert!(parse_vector("--x0", "1,a,2", 3).unwrap_err().contains("entry 2"));
        assert!(parse_vector("--x0", "1,nan,2", 3).is_err());
    }
}
