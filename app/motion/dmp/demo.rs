//! Demonstrations and trajectories as CSV: a header `t,<dimension names>`, one row per sample.

use std::path::{Path, PathBuf};

use crate::fsutil::{AtomicOptions, FileError, read_text, write_atomic};

/// A DMP file or demonstration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum DmpError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: line {line}: {message}", path.display())]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("{0}")]
    Argument(String),
}

/// Samples over time: `rows[i]` holds every dimension at `times[i]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub names: Vec<String>,
    pub times: Vec<f64>,
    pub rows: Vec<Vec<f64>>,
}

/// The fewest samples a demonstration may have.
pub const MIN_DEMO_ROWS: usize = 3;

impl Trajectory {
    /// Reads a CSV with a `t,<names>` header; times must increase strictly and every value
    /// must be a finite number.
    pub fn read_csv(path: &Path) -> Result<Self, DmpError> {
        let text = read_text(path, crate::limits::SKILLS)?;
        Self::parse_csv(&text, path)
    }

    /// Parses CSV text; `path` names it in errors.
    pub fn parse_csv(text: &str, path: &Path) -> Result<Self, DmpError> {
        let err = |line: usize, message: String| DmpError::Line {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let header = reader.headers().map_err(|e| err(1, e.to_string()))?.clone();
        if header.get(0) != Some("t") {
            return Err(err(
                1,
                format!(
                    "the header must start with 't', found '{}'",
                    crate::fsutil::excerpt(header.get(0).unwrap_or(""))
                ),
            ));
        }
        let names: Vec<String> = header.iter().skip(1).map(str::to_string).collect();
        if names.is_empty() {
            return Err(err(1, "the header names no dimension after 't'".into()));
        }
        if let Some(empty) = names.iter().position(|n| n.is_empty()) {
            return Err(err(1, format!("column {} has no name", empty + 2)));
        }
        let mut times = Vec::new();
        let mut rows = Vec::new();
        for record in reader.records() {
            let record = record
                .map_err(|e| err(e.position().map_or(0, |p| p.line() as usize), e.to_string()))?;
            let line = record.position().map_or(0, |p| p.line() as usize);
            let mut values = Vec::with_capacity(record.len());
            for (col, field) in record.iter().enumerate() {
                let name = if col == 0 { "t" } else { &names[col - 1] };
                let v: f64 = field.parse().map_err(|_| {
                    let field = crate::fsutil::excerpt(field);
                    err(line, format!("{name}: '{field}' is not a number"))
                })?;
                if !v.is_finite() {
                    return Err(err(line, format!("{name}: {field} is not a finite number")));
                }
                values.push(v);
            }
            let t = values.remove(0);
            if let Some(&last) = times.last()
                && t <= last
            {
                return Err(err(
                    line,
                    format!("time {t} does not come after {last}; times must increase strictly"),
                ));
            }
            if times.len() == crate::limits::DEMO_SAMPLES {
                return Err(err(
                    line,
                    format!(
                        "more than {} samples; a demonstration needs far fewer",
                        crate::limits::DEMO_SAMPLES
                    ),
                ));
            }
            times.push(t);
            rows.push(values);
        }
        Ok(Self { names, times, rows })
    }

    /// The CSV text, `t,<names>` then one line per sample.
    pub fn to_csv(&self) -> String {
        let mut out = String::from("t");
        for n in &self.names {
            out.push(',');
            out.push_str(n);
        }
        out.push('\n');
        for (t, row) in self.times.iter().zip(&self.rows) {
            out.push_str(&t.to_string());
            for v in row {
                out.push(',');
                out.push_str(&v.to_string());
            }
            out.push('\n');
        }
        out
    }

    /// Writes the CSV atomically.
    pub fn write_csv(&self, path: &Path) -> Result<(), DmpError> {
        write_atomic(path, self.to_csv().as_bytes(), AtomicOptions::default())?;
        Ok(())
    }

    /// The number of dimensions.
    pub fn dims(&self) -> usize {
        self.names.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_and_rejects_demos() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("demo.csv");
        std::fs::write(&path, "t, x, y\n0, 1, 2\n0.5, 1.5, 2.5\n1.25, 2, 3\n").unwrap();
        let demo = Trajectory::read_csv(&path).unwrap();
        assert_eq!(demo.names, vec!["x", "y"]);
        assert_eq!(demo.times, vec![0.0, 0.5, 1.25]);
        let again = dir.path().join("again.csv");
        demo.write_csv(&again).unwrap();
        assert_eq!(Trajectory::read_csv(&again).unwrap(), demo);
        let cases = [
            ("x,y\n0,1\n", "line 1: the header must start with 't'"),
            ("t\n0\n", "names no dimension"),
            ("t,x\n0,1\n0,2\n", "line 3: time 0 does not come after 0"),
            ("t,x\n0,1\n1,NaN\n", "line 3: x: NaN is not a finite number"),
            ("t,x\n0,1\n1,abc\n", "line 3: x: 'abc' is not a number"),
            ("t,x\n0,1\n1,2,3\n", "line 3"),
        ];
        for (text, expected) in cases {
            std::fs::write(&path, text).unwrap();
            let e = Trajectory::read_csv(&path).unwrap_err().to_string();
            assert!(
                e.contains("demo.csv") && e.contains(expected),
                "{e} should contain {expected}"
            );
        }
    }
}
