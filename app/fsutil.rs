//! Small file-system helpers shared by every stage: atomic writes and readable errors.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// An I/O failure on a named file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {action}: {source}", path.display())]
pub struct FileError {
    pub path: PathBuf,
    pub action: &'static str,
    #[source]
    pub source: io::Error,
}

impl FileError {
    pub fn new(path: &Path, action: &'static str, source: io::Error) -> Self {
        Self {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
}

/// Reads a whole file as UTF-8 text, dropping a leading byte-order mark.
pub fn read_text(path: &Path) -> Result<String, FileError> {
    let bytes = fs::read(path).map_err(|e| FileError::new(path, "cannot read", e))?;
    decode_text(path, bytes)
}

/// [`read_text`] for a file that has a size limit: a FIFO, device or folder, or a file of more
/// than `max_bytes` bytes, is an error before anything is read (reading `/dev/zero` or a pipe
/// would never end).
pub fn read_text_limited(path: &Path, max_bytes: u64, what: &str) -> Result<String, FileError> {
    let mut file = File::open(path).map_err(|e| FileError::new(path, "cannot read", e))?;
    let meta = file
        .metadata()
        .map_err(|e| FileError::new(path, "cannot read", e))?;
    let refuse = |message: String| {
        FileError::new(
            path,
            "cannot read",
            io::Error::new(io::ErrorKind::InvalidInput, message),
        )
    };
    if !meta.is_file() {
        return Err(refuse(format!(
            "not a regular file (a folder, pipe or device), so not {what}"
        )));
    }
    if meta.len() > max_bytes {
        return Err(refuse(format!(
            "{} bytes, more than {what} may have ({max_bytes})",
            meta.len()
        )));
    }
    let mut bytes = Vec::new();
    io::Read::read_to_end(&mut io::Read::take(&mut file, max_bytes + 1), &mut bytes)
        .map_err(|e| FileError::new(path, "cannot read", e))?;
    if bytes.len() as u64 > max_bytes {
        return Err(refuse(format!(
            "more than {what} may have ({max_bytes} bytes)"
        )));
    }
    decode_text(path, bytes)
}

fn decode_text(path: &Path, bytes: Vec<u8>) -> Result<String, FileError> {
    let text = String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        FileError::new(
            path,
            "not UTF-8 text",
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("invalid byte at offset {at}"),
            ),
        )
    })?;
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_string(),
        None => text,
    })
}

/// A JSON document that does not parse into the expected type, with the JSON path of the
/// problem (`segments[2].end_secs`; empty at the top level).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{message}", if json_path.is_empty() { String::new() } else { format!("{json_path}: ") })]
pub struct JsonError {
    pub json_path: String,
    pub message: String,
}

/// Parses a whole JSON document (nothing may follow it) into `T`.
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, JsonError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        JsonError {
            json_path: if path == "." { String::new() } else { path },
            // serde_json's message ends with " at line L column C", which is kept.
            message: e.into_inner().to_string(),
        }
    })?;
    de.end().map_err(|e| JsonError {
        json_path: String::new(),
        message: format!("trailing characters after the JSON value: {e}"),
    })?;
    Ok(value)
}

/// Options for [`write_atomic`].
#[derive(Debug, Clone, Copy, Default)]
pub struct AtomicOptions {
    /// Keep the file being replaced as `<name>.bak`.
    pub keep_backup: bool,
}

/// Writes `contents` to `path` so that readers see either the old or the new file, never a
/// torn one: a temporary file in the same folder is written, flushed to disk and renamed over
/// the target, and the folder is synced so the rename itself survives a crash.
pub fn write_atomic(path: &Path, contents: &[u8], options: AtomicOptions) -> Result<(), FileError> {
    let mut file = AtomicFile::create(path)?;
    file.file()
        .write_all(contents)
        .map_err(|e| FileError::new(path, "cannot write", e))?;
    file.commit(options)
}

/// A file written in pieces that appears at its path only when complete, as
/// [`write_atomic`] writes one: write through [`AtomicFile::file`], then
/// [`AtomicFile::commit`]. Dropped without a commit, it leaves the path as it was.
pub struct AtomicFile {
    path: PathBuf,
    dir: PathBuf,
    tmp: tempfile::NamedTempFile,
}

impl AtomicFile {
    /// Starts the temporary file beside `path`.
    pub fn create(path: &Path) -> Result<Self, FileError> {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let file_name = path
            .file_name()
            .ok_or_else(|| {
                FileError::new(
                    path,
                    "cannot write",
                    io::Error::new(io::ErrorKind::InvalidInput, "not a file path"),
                )
            })?
            .to_string_lossy()
            .into_owned();
        let prefix = format!(".{file_name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp");
        // A new file gets the usual mode (0666 less the umask), not the temporary file's 0600.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(fs::Permissions::from_mode(0o666));
        }
        let tmp = builder
            .tempfile_in(&dir)
            .map_err(|e| FileError::new(path, "cannot create a temporary file beside", e))?;
        // A file written over keeps its permissions.
        if let Ok(meta) = fs::metadata(path) {
            tmp.as_file()
                .set_permissions(meta.permissions())
                .map_err(|e| FileError::new(path, "cannot write", e))?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            dir,
            tmp,
        })
    }

    /// The temporary file, to write to.
    pub fn file(&mut self) -> &mut File {
        self.tmp.as_file_mut()
    }

    /// Flushes the file to disk and renames it over the path (keeping a `.bak` if asked).
    pub fn commit(self, options: AtomicOptions) -> Result<(), FileError> {
        let path = &self.path;
        self.tmp
            .as_file()
            .sync_all()
            .map_err(|e| FileError::new(path, "cannot write", e))?;
        if options.keep_backup && path.exists() {
            let backup = backup_path(path);
            fs::copy(path, &backup)
                .and_then(|_| File::open(&backup)?.sync_all())
                .map_err(|e| FileError::new(&backup, "cannot write the backup", e))?;
        }
        self.tmp
            .persist(path)
            .map_err(|e| FileError::new(path, "cannot replace", e.error))?;
        // Sync the folder so the rename is durable; not every platform allows opening a folder.
        if let Ok(d) = File::open(&self.dir) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// The backup kept beside `path` by [`write_atomic`]: `lesson.json` -> `lesson.json.bak`.
pub fn backup_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".bak");
    PathBuf::from(name)
}

/// Writes an 8-bit image as a PNG file, atomically (nothing at `path` until it is complete).
pub fn write_png<P>(path: &Path, image: &image::ImageBuffer<P, Vec<u8>>) -> Result<(), FileError>
where
    P: image::Pixel<Subpixel = u8> + image::PixelWithColorType,
{
    let fail = |e: io::Error| FileError::new(path, "cannot write the PNG", e);
    let mut file = AtomicFile::create(path)?;
    {
        let mut writer = io::BufWriter::new(file.file());
        image
            .write_to(&mut writer, image::ImageFormat::Png)
            .map_err(|e| fail(io::Error::other(e)))?;
        writer.flush().map_err(fail)?;
    }
    file.commit(AtomicOptions::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_keeps_backup() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write_atomic(&path, b"one", AtomicOptions { keep_backup: true }).unwrap();
        assert!(!backup_path(&path).exists());
        write_atomic(&path, b"two", AtomicOptions { keep_backup: true }).unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"two");
        assert_eq!(fs::read(backup_path(&path)).unwrap(), b"one");
        // No temporary files are left behind.
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    #[cfg(unix)]
    #[test]
    fn atomic_write_gives_new_files_the_usual_mode_and_keeps_an_old_files_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let mode = |p: &Path| fs::metadata(p).unwrap().permissions().mode() & 0o777;
        // What the umask lets a plain new file have.
        let plain = dir.path().join("plain");
        fs::write(&plain, b"x").unwrap();
        let path = dir.path().join("a.json");
        write_atomic(&path, b"one", AtomicOptions::default()).unwrap();
        assert_eq!(mode(&path), mode(&plain));
        fs::set_permissions(&path, fs::Permissions::from_mode(0o640)).unwrap();
        write_atomic(&path, b"two", AtomicOptions::default()).unwrap();
        assert_eq!(mode(&path), 0o640);
        assert_eq!(fs::read(&path).unwrap(), b"two");
    }

    #[test]
    fn json_errors_carry_the_path() {
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Doc {
            items: Vec<u32>,
        }
        let err = parse_json::<Doc>(r#"{"items": [1, "x"]}"#).unwrap_err();
        assert_eq!(err.json_path, "items[1]");
        assert!(
            err.to_string().starts_with("items[1]: invalid type"),
            "{err}"
        );
        let err = parse_json::<Doc>(r#"{"items": []} {}"#).unwrap_err();
        assert!(err.message.contains("trailing characters"), "{err}");
        assert!(parse_json::<Doc>(r#"{"items": [3]}"#).is_ok());
    }

    #[test]
    fn read_text_strips_bom_and_rejects_binary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.txt");
        fs::write(&path, "\u{feff}hello").unwrap();
        assert_eq!(read_text(&path).unwrap(), "hello");
        fs::write(&path, [0x66, 0xff, 0xfe]).unwrap();
        let err = read_text(&path).unwrap_err().to_string();
        assert!(err.contains("t.txt") && err.contains("UTF-8"), "{err}");
        let missing = dir.path().join("missing.txt");
        let err = read_text(&missing).unwrap_err().to_string();
        assert!(err.contains("missing.txt"), "{err}");
    }
}
