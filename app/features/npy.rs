//! Feature matrices (rows = time steps or tokens, columns = features) as NumPy `.npy` files.
//! sous writes little-endian f32 in C order; it reads f32 or f16, in C or Fortran order, as
//! other tools (BMT's extractors, numpy, PyTorch) save them.

use std::path::{Path, PathBuf};

use npyz::WriterBuilder;

use crate::fsutil::{AtomicOptions, FileError, write_atomic};

/// A dense row-major f32 matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    /// `rows * cols` values, row after row.
    pub data: Vec<f32>,
}

impl Matrix {
    /// A matrix of zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// A matrix from rows of equal length (`cols` is used when there are no rows).
    pub fn from_rows(rows: &[Vec<f32>], cols: usize) -> Self {
        let cols = rows.first().map_or(cols, Vec::len);
        let mut data = Vec::with_capacity(rows.len() * cols);
        for row in rows {
            debug_assert_eq!(row.len(), cols);
            data.extend_from_slice(row);
        }
        Self {
            rows: rows.len(),
            cols,
            data,
        }
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// Rows `range` as a new matrix.
    pub fn slice_rows(&self, range: std::ops::Range<usize>) -> Self {
        Self {
            rows: range.len(),
            cols: self.cols,
            data: self.data[range.start * self.cols..range.end * self.cols].to_vec(),
        }
    }

    /// The matrices side by side (equal row counts).
    pub fn hstack(parts: &[&Matrix]) -> Self {
        let rows = parts.first().map_or(0, |m| m.rows);
        let cols = parts.iter().map(|m| m.cols).sum();
        let mut data = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for part in parts {
                data.extend_from_slice(part.row(r));
            }
        }
        Self { rows, cols, data }
    }

    /// `[rows, cols]`, as features.json records shapes.
    pub fn shape(&self) -> [usize; 2] {
        [self.rows, self.cols]
    }
}

/// A `.npy` file that cannot be used as a feature matrix.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: {message}", path.display())]
    Format { path: PathBuf, message: String },
}

fn format_error(path: &Path, message: impl Into<String>) -> NpyError {
    NpyError::Format {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Checks the header of a `.npy` file before npyz parses it: its size (numpy's own limit)
/// and the nesting of its brackets (npyz's parser takes exponential time on deep nesting; a
/// header of 1,000 `{` ran for minutes).
fn check_header(bytes: &[u8]) -> Result<(), String> {
    const MAGIC: &[u8] = b"\x93NUMPY";
    if bytes.len() < 10 || !bytes.starts_with(MAGIC) {
        return Err("not a NumPy .npy file (no \\x93NUMPY at the start)".into());
    }
    let (len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(format!("not a NumPy .npy file (format version {v})")),
    };
    let max = crate::limits::NPY_HEADER_BYTES;
    if len > max {
        return Err(format!(
            "a header of {len} bytes, more than numpy writes or reads ({max})"
        ));
    }
    let header = bytes
        .get(start..start + len)
        .ok_or("the header is cut short")?;
    // npyz multiplies the numbers of each tuple (the shape, sub-array shapes) unchecked: an
    // overflow would panic (or wrap), and a product beyond the file's size cannot be there.
    let mut rest = header;
    while let Some(open) = rest.iter().position(|&b| b == b'(') {
        let after = &rest[open + 1..];
        let close = after
            .iter()
            .position(|&b| b == b')' || b == b'(')
            .unwrap_or(after.len());
        let inner = String::from_utf8_lossy(&after[..close]);
        let items: Vec<&str> = inner
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .collect();
        // A tuple of numbers (not of names and types): each a plain count.
        let numeric = !items.is_empty()
            && items.iter().all(|s| {
                s.bytes()
                    .all(|b| b.is_ascii_digit() || b"+-L_ ".contains(&b))
            });
        if numeric {
            let numbers: Option<Vec<u64>> = items
                .iter()
                .map(|s| s.strip_suffix('L').unwrap_or(s).parse().ok())
                .collect();
            let Some(numbers) = numbers else {
                return Err(format!(
                    "the shape ({}) is not a list of counts",
                    crate::fsutil::excerpt(inner.trim())
                ));
            };
            let product = numbers
                .iter()
                .try_fold(1u64, |acc, &n| acc.checked_mul(n))
                .filter(|&p| p <= bytes.len() as u64);
            if product.is_none() {
                return Err(format!(
                    "the shape ({}) holds more values than the file's {} bytes",
                    crate::fsutil::excerpt(inner.trim()),
                    bytes.len()
                ));
            }
        }
        // On from just after this bracket: a tuple may hold tuples.
        rest = after;
    }
    let mut depth = 0usize;
    for &b in header {
        match b {
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > crate::limits::NPY_HEADER_DEPTH {
                    return Err(format!(
                        "brackets nested more than {} deep in the header",
                        crate::limits::NPY_HEADER_DEPTH
                    ));
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(())
}

/// Reads a 2-D f32 or f16 array. NaN or infinite values are refused.
pub fn read_matrix(path: &Path) -> Result<Matrix, NpyError> {
    let bytes = crate::fsutil::read_input(path, crate::limits::NPY)?;
    check_header(&bytes).map_err(|m| format_error(path, m))?;
    let npy = npyz::NpyFile::new(&bytes[..])
        .map_err(|e| format_error(path, format!("not a NumPy .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    let [rows, cols] = shape[..] else {
        let dims: Vec<String> = shape.iter().map(u64::to_string).collect();
        return Err(format_error(
            path,
            format!(
                "expected a 2-D array (time steps x features), got shape ({})",
                dims.join(", ")
            ),
        ));
    };
    let (rows, cols) = (rows as usize, cols as usize);
    let fortran = npy.order() == npyz::Order::Fortran;
    let descr = npy.dtype().descr();
    let read_error =
        |e: std::io::Error| format_error(path, format!("truncated or damaged data: {e}"));
    let values: Vec<f32> = match npy.try_data::<f32>() {
        Ok(data) => data.collect::<std::io::Result<_>>().map_err(read_error)?,
        Err(npy) => match npy.try_data::<half::f16>() {
            Ok(data) => data
                .map(|v| v.map(f32::from))
                .collect::<std::io::Result<_>>()
                .map_err(read_error)?,
            Err(_) => {
                return Err(format_error(
                    path,
                    format!("holds {descr} values; features must be f32 or f16"),
                ));
            }
        },
    };
    if values.len() != rows * cols {
        return Err(format_error(
            path,
            format!("holds {} values for shape ({rows}, {cols})", values.len()),
        ));
    }
    let data = if fortran {
        let mut data = vec![0.0; values.len()];
        for c in 0..cols {
            for r in 0..rows {
                data[r * cols + c] = values[c * rows + r];
            }
        }
        data
    } else {
        values
    };
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(format_error(
            path,
            format!(
                "row {}, column {} is {} (features must be finite numbers)",
                i / cols.max(1),
                i % cols.max(1),
                data[i]
            ),
        ));
    }
    Ok(Matrix { rows, cols, data })
}

/// The bytes of a `.npy` file holding `m` as little-endian f32 in C order.
pub fn matrix_bytes(m: &Matrix) -> Vec<u8> {
    let mut out = Vec::with_capacity(128 + m.data.len() * 4);
    {
        let writer = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[m.rows as u64, m.cols as u64])
            .writer(&mut out)
            .begin_nd();
        // Writing into memory cannot fail.
        if let Ok(mut writer) = writer {
            let _ = writer.extend(m.data.iter().copied());
            let _ = writer.finish();
        }
    }
    out
}

/// Writes `m` to `path` atomically.
pub fn write_matrix(path: &Path, m: &Matrix) -> Result<(), FileError> {
    write_atomic(path, &matrix_bytes(m), AtomicOptions::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_fortran_order() {
        let dir = tempfile::tempdir().unwrap();
        let m = Matrix {
            rows: 2,
            cols: 3,
            data: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        };
        let path = dir.path().join("m.npy");
        write_matrix(&path, &m).unwrap();
        assert_eq!(read_matrix(&path).unwrap(), m);

        // The same matrix stored column after column, as Fortran-ordered f16.
        let mut bytes = Vec::new();
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .order(npyz::Order::Fortran)
            .shape(&[2, 3])
            .writer(&mut bytes)
            .begin_nd()
            .unwrap();
        for v in [1.0f32, 4.0, 2.0, 5.0, 3.0, 6.0] {
            w.push(&half::f16::from_f32(v)).unwrap();
        }
        w.finish().unwrap();
        let path = dir.path().join("f.npy");
        std::fs::write(&path, bytes).unwrap();
        assert_eq!(read_matrix(&path).unwrap(), m);
    }

    #[test]
    fn wrong_shapes_types_and_values_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.npy");
        npyz::to_file_1d(&path, vec![1.0f32, 2.0]).unwrap();
        let err = read_matrix(&path).unwrap_err().to_string();
        assert!(err.contains("bad.npy") && err.contains("2-D"), "{err}");

        let mut bytes = Vec::new();
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[1, 2])
            .writer(&mut bytes)
            .begin_nd()
            .unwrap();
        w.extend([1i64, 2]).unwrap();
        w.finish().unwrap();
        std::fs::write(&path, &bytes).unwrap();
        let err = read_matrix(&path).unwrap_err().to_string();
        assert!(err.contains("f32 or f16"), "{err}");

        let m = Matrix {
            rows: 1,
            cols: 2,
            data: vec![1.0, f32::NAN],
        };
        write_matrix(&path, &m).unwrap();
        let err = read_matrix(&path).unwrap_err().to_string();
        assert!(err.contains("row 0, column 1 is NaN"), "{err}");

        std::fs::write(&path, &matrix_bytes(&Matrix::zeros(4, 4))[..90]).unwrap();
        let err = read_matrix(&path).unwrap_err().to_string();
        assert!(err.contains("bad.npy"), "{err}");

        std::fs::write(&path, b"hello").unwrap();
        let err = read_matrix(&path).unwrap_err().to_string();
        assert!(err.contains("not a NumPy"), "{err}");
    }
}
