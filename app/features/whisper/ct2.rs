//! CTranslate2's `model.bin`, as faster-whisper's converter writes it: the model's spec
//! name and revision, then each variable (name, shape, type, bytes), then aliases.
//!
//! The layout is CTranslate2's `ModelSpec._serialize` (binary versions 4 to 6; earlier
//! versions predate Whisper). Quantised weights (`int8`, `int16`) come with a `<name>_scale`
//! variable and are turned back into floats here: `weight / scale`, per row for int8.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};

use super::{WhisperError, invalid};

/// The binary versions sous reads.
const VERSIONS: std::ops::RangeInclusive<u32> = 4..=6;

/// The element types of CTranslate2, by type id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ct2Type {
    F32,
    I8,
    I16,
    I32,
    F16,
    Bf16,
}

impl Ct2Type {
    fn from_id(id: u8) -> Option<Self> {
        Some(match id {
            0 => Self::F32,
            1 => Self::I8,
            2 => Self::I16,
            3 => Self::I32,
            4 => Self::F16,
            5 => Self::Bf16,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 => 1,
            Self::I16 | Self::F16 | Self::Bf16 => 2,
            Self::F32 | Self::I32 => 4,
        }
    }
}

/// One variable of the file: where its bytes are.
#[derive(Debug, Clone)]
pub struct Variable {
    pub shape: Vec<usize>,
    pub dtype: Ct2Type,
    offset: usize,
    len: usize,
}

/// A parsed `model.bin`, its bytes mapped read-only.
pub struct Ct2File {
    pub spec: String,
    pub revision: u32,
    pub variables: HashMap<String, Variable>,
    aliases: HashMap<String, String>,
    bytes: memmap2::Mmap,
    path: std::path::PathBuf,
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    path: &'a Path,
}

impl Reader<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], WhisperError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(invalid(
                self.path,
                format!(
                    "ends after {} bytes, in the middle of {what} (truncated?)",
                    self.bytes.len()
                ),
            ));
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn u8(&mut self, what: &str) -> Result<u8, WhisperError> {
        Ok(self.take(1, what)?[0])
    }

    fn u16(&mut self, what: &str) -> Result<u16, WhisperError> {
        let b = self.take(2, what)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    fn u32(&mut self, what: &str) -> Result<u32, WhisperError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// A length-prefixed, NUL-terminated UTF-8 string.
    fn string(&mut self, what: &str) -> Result<String, WhisperError> {
        let n = self.u16(what)? as usize;
        let at = self.at;
        let b = self.take(n, what)?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| {
            invalid(
                self.path,
                format!("{what} at byte {at} is not UTF-8: not a CTranslate2 model"),
            )
        })
    }
}

impl Ct2File {
    /// Reads the header and the table of variables (the weights stay in the mapped file).
    pub fn open(path: &Path) -> Result<Self, WhisperError> {
        let file = crate::fsutil::open_input(path, crate::limits::WEIGHTS)
            .map_err(|e| invalid(path, e.source.to_string()))?;
        // SAFETY: the file is mapped read-only; sous does not change it while it is mapped.
        let bytes = unsafe { memmap2::Mmap::map(&file) }
            .map_err(|e| invalid(path, format!("cannot map the file: {e}")))?;
        let mut r = Reader {
            bytes: &bytes,
            at: 0,
            path,
        };
        let version = r.u32("the binary version")?;
        if !VERSIONS.contains(&version) {
            return Err(invalid(
                path,
                format!(
                    "CTranslate2 binary version {version}; sous reads versions {} to {} (a model.bin that faster-whisper's converter wrote)",
                    VERSIONS.start(),
                    VERSIONS.end()
                ),
            ));
        }
        let spec = r.string("the spec name")?;
        let revision = r.u32("the spec revision")?;
        let count = r.u32("the number of variables")? as usize;
        // Each variable takes at least 8 bytes of header: a count past that is not a model.
        if count > bytes.len() / 8 {
            return Err(invalid(
                path,
                format!(
                    "says it holds {count} variables in {} bytes: not a CTranslate2 model",
                    bytes.len()
                ),
            ));
        }
        let mut variables = HashMap::with_capacity(count);
        for _ in 0..count {
            let name = r.string("a variable name")?;
            let rank = r.u8(&format!("the rank of {name}"))? as usize;
            let mut shape = Vec::with_capacity(rank);
            for _ in 0..rank {
                shape.push(r.u32(&format!("the shape of {name}"))? as usize);
            }
            let id = r.u8(&format!("the type of {name}"))?;
            let dtype = Ct2Type::from_id(id).ok_or_else(|| {
                invalid(
                    path,
                    format!("variable {name} has the unknown type id {id}"),
                )
            })?;
            let len = r.u32(&format!("the size of {name}"))? as usize;
            let elements = shape
                .iter()
                .try_fold(1usize, |acc, &d| acc.checked_mul(d))
                .unwrap_or(usize::MAX);
            if elements.checked_mul(dtype.size()) != Some(len) {
                return Err(invalid(
                    path,
                    format!(
                        "variable {name} has shape {shape:?} of {dtype:?} but {len} bytes: the file is damaged"
                    ),
                ));
            }
            let offset = r.at;
            r.take(len, &format!("the values of {name}"))?;
            variables.insert(
                name,
                Variable {
                    shape,
                    dtype,
                    offset,
                    len,
                },
            );
        }
        let mut aliases = HashMap::new();
        let n_aliases = r.u32("the number of aliases")? as usize;
        if n_aliases > bytes.len() / 4 {
            return Err(invalid(
                path,
                format!("says it holds {n_aliases} aliases: the file is damaged"),
            ));
        }
        for _ in 0..n_aliases {
            let alias = r.string("an alias")?;
            let target = r.string("an alias target")?;
            aliases.insert(alias, target);
        }
        Ok(Self {
            spec,
            revision,
            variables,
            aliases,
            bytes,
            path: path.to_path_buf(),
        })
    }

    fn resolve<'a>(&'a self, name: &'a str) -> &'a str {
        self.aliases.get(name).map(String::as_str).unwrap_or(name)
    }

    /// The variable called `name` (or an alias of it).
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.get(self.resolve(name))
    }

    /// The shape of `name`, or an error naming it.
    pub fn shape(&self, name: &str) -> Result<&[usize], WhisperError> {
        self.variable(name)
            .map(|v| v.shape.as_slice())
            .ok_or_else(|| self.missing(name))
    }

    fn missing(&self, name: &str) -> WhisperError {
        invalid(
            &self.path,
            format!(
                "has no variable {name}: not the layout of a {} model",
                self.spec
            ),
        )
    }

    /// A scalar integer attribute such as `encoder/num_heads`.
    pub fn scalar(&self, name: &str) -> Result<i64, WhisperError> {
        let v = self.variable(name).ok_or_else(|| self.missing(name))?;
        let b = &self.bytes[v.offset..v.offset + v.len];
        let value = match (v.dtype, b.len()) {
            (Ct2Type::I8, 1) => i64::from(b[0] as i8),
            (Ct2Type::I16, 2) => i64::from(i16::from_le_bytes([b[0], b[1]])),
            (Ct2Type::I32, 4) => i64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => {
                return Err(invalid(
                    &self.path,
                    format!("variable {name} is not an integer scalar"),
                ));
            }
        };
        Ok(value)
    }

    /// The variable as an f32 tensor; quantised weights are scaled back.
    pub fn tensor(&self, name: &str, device: &Device) -> Result<Tensor, WhisperError> {
        let v = self.variable(name).ok_or_else(|| self.missing(name))?;
        let b = &self.bytes[v.offset..v.offset + v.len];
        let shape = v.shape.clone();
        let t = match v.dtype {
            Ct2Type::F32 => Tensor::from_raw_buffer(b, DType::F32, &shape, device)?,
            Ct2Type::F16 => {
                Tensor::from_raw_buffer(b, DType::F16, &shape, device)?.to_dtype(DType::F32)?
            }
            Ct2Type::Bf16 => {
                Tensor::from_raw_buffer(b, DType::BF16, &shape, device)?.to_dtype(DType::F32)?
            }
            Ct2Type::I8 | Ct2Type::I16 => {
                let values: Vec<f32> = if v.dtype == Ct2Type::I8 {
                    b.iter().map(|&x| f32::from(x as i8)).collect()
                } else {
                    b.chunks_exact(2)
                        .map(|c| f32::from(i16::from_le_bytes([c[0], c[1]])))
                        .collect()
                };
                let q = Tensor::from_vec(values, shape.as_slice(), device)?;
                let scale_name = format!("{}_scale", self.resolve(name));
                let scale = self.tensor(&scale_name, device).map_err(|_| {
                    invalid(
                        &self.path,
                        format!("variable {name} is quantised but {scale_name} is missing"),
                    )
                })?;
                let rows = shape.first().copied().unwrap_or(1);
                let scale = if scale.elem_count() == 1 {
                    scale.reshape(())?
                } else if scale.elem_count() == rows {
                    let mut s = vec![rows];
                    s.extend(std::iter::repeat_n(1, shape.len().saturating_sub(1)));
                    scale.reshape(s)?
                } else {
                    return Err(invalid(
                        &self.path,
                        format!(
                            "{scale_name} has {} values for {rows} rows",
                            scale.elem_count()
                        ),
                    ));
                };
                q.broadcast_div(&scale)?
            }
            Ct2Type::I32 => {
                return Err(invalid(
                    &self.path,
                    format!("variable {name} holds integers, not weights"),
                ));
            }
        };
        Ok(t)
    }
}
