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

pub use crate::limits::Limit;

fn refused(path: &Path, message: String) -> FileError {
    FileError::new(
        path,
        "cannot read",
        io::Error::new(io::ErrorKind::InvalidInput, message),
    )
}

fn check_metadata(path: &Path, meta: &fs::Metadata, limit: Limit) -> Result<u64, FileError> {
    if !meta.is_file() {
        let kind = if meta.is_dir() {
            "a folder"
        } else {
            "a pipe, socket or device"
        };
        return Err(refused(
            path,
            format!("{kind}, not a regular file, so not {}", limit.what),
        ));
    }
    if meta.len() > limit.max_bytes {
        return Err(refused(
            path,
            format!(
                "{} bytes, more than {} may have ({} bytes)",
                meta.len(),
                limit.what,
                limit.max_bytes
            ),
        ));
    }
    Ok(meta.len())
}

/// Checks that `path` is a regular file (symbolic links followed) of at most
/// `limit.max_bytes` bytes, without opening it (opening a FIFO would wait for a writer).
/// For files handed to a library that opens them itself (FFmpeg, memory maps). Returns the
/// size.
pub fn check_input(path: &Path, limit: Limit) -> Result<u64, FileError> {
    let meta = fs::metadata(path).map_err(|e| FileError::new(path, "cannot read", e))?;
    check_metadata(path, &meta, limit)
}

/// Opens an input file for reading after [`check_input`]; the open does not block even if
/// the path was swapped for a FIFO in between, and the opened file is checked again.
pub fn open_input(path: &Path, limit: Limit) -> Result<File, FileError> {
    check_input(path, limit)?;
    let mut options = fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options
        .open(path)
        .map_err(|e| FileError::new(path, "cannot read", e))?;
    let meta = file
        .metadata()
        .map_err(|e| FileError::new(path, "cannot read", e))?;
    check_metadata(path, &meta, limit)?;
    Ok(file)
}

/// The first `n` bytes of an input file (fewer for a shorter file), checked as
/// [`open_input`] checks it: to recognise a file's type before a library opens it.
pub fn read_head(path: &Path, n: usize, limit: Limit) -> Result<Vec<u8>, FileError> {
    let file = open_input(path, limit)?;
    let mut head = Vec::with_capacity(n);
    io::Read::read_to_end(&mut io::Read::take(file, n as u64), &mut head)
        .map_err(|e| FileError::new(path, "cannot read", e))?;
    Ok(head)
}

/// Reads a whole input file (see [`open_input`]); a file that grew past the limit while
/// being read is refused too.
pub fn read_input(path: &Path, limit: Limit) -> Result<Vec<u8>, FileError> {
    let file = open_input(path, limit)?;
    let mut bytes = Vec::new();
    io::Read::read_to_end(&mut io::Read::take(file, limit.max_bytes + 1), &mut bytes)
        .map_err(|e| FileError::new(path, "cannot read", e))?;
    if bytes.len() as u64 > limit.max_bytes {
        return Err(refused(
            path,
            format!(
                "more than {} may have ({} bytes)",
                limit.what, limit.max_bytes
            ),
        ));
    }
    Ok(bytes)
}

/// Reads a whole input file (see [`open_input`]) as UTF-8 text, dropping a leading
/// byte-order mark.
pub fn read_text(path: &Path, limit: Limit) -> Result<String, FileError> {
    decode_text(path, read_input(path, limit)?)
}

/// At most [`crate::limits::EXCERPT_CHARS`] characters of `text`, escaped (control and
/// non-printing characters as `\n`, `\u{..}`), with `...` when cut:
/// how error messages quote what a file holds.
pub fn excerpt(text: &str) -> String {
    let max = crate::limits::EXCERPT_CHARS;
    let mut out = String::new();
    for (n, c) in text.chars().enumerate() {
        if n == max {
            out.push_str("...");
            break;
        }
        if c == '\'' || c == '"' || c == ' ' {
            out.push(c);
        } else {
            out.extend(c.escape_debug());
        }
    }
    out
}

/// `message` cut to a few hundred characters: serde's messages quote the offending value
/// whole (an unknown variant's name, a bad string), which a hostile file can make megabytes
/// long. A cut keeps the message's end (serde_json's " at line L column C").
pub fn shorten_message(message: &str) -> String {
    const MAX: usize = 4 * crate::limits::EXCERPT_CHARS;
    let message = shorten_quotes(message);
    if message.chars().count() <= MAX {
        return message;
    }
    let head: String = message.chars().take(MAX - 40).collect();
    let tail: Vec<char> = message.chars().rev().take(40).collect();
    let tail: String = tail.into_iter().rev().collect();
    format!("{head}...{tail}")
}

/// Each span of `message` between double quotes or backticks (how serde quotes a value it
/// could not take: `invalid type: string "..."`, ``unknown field `...` ``) cut to
/// [`crate::limits::EXCERPT_CHARS`] characters, so a message quotes no more of a file than
/// [`excerpt`] does.
fn shorten_quotes(message: &str) -> String {
    let max = crate::limits::EXCERPT_CHARS;
    let chars: Vec<char> = message.chars().collect();
    // Where the span opened at `start` closes: the next unescaped `"` (serde writes strings
    // as Rust's Debug does), or the next backtick.
    let close = |start: usize| {
        let q = chars[start];
        let mut escaped = false;
        for (k, &c) in chars.iter().enumerate().skip(start + 1) {
            if c == q && !escaped {
                return Some(k);
            }
            escaped = q == '"' && c == '\\' && !escaped;
        }
        None
    };
    let mut out = String::with_capacity(message.len().min(1024));
    let mut i = 0;
    // Once a quote of a kind is found never to close, none after it will (one scan each).
    let (mut open_dq, mut open_bt) = (true, true);
    while i < chars.len() {
        let c = chars[i];
        let may_close = (c == '"' && open_dq) || (c == '`' && open_bt);
        if may_close {
            // A quote that never closes (`12" pan`) is a character like any other.
            let end = close(i);
            if end.is_none() {
                if c == '"' {
                    open_dq = false;
                } else {
                    open_bt = false;
                }
            }
            if let Some(end) = end {
                out.push(c);
                let inner = &chars[i + 1..end];
                out.extend(inner.iter().take(max));
                if inner.len() > max {
                    out.push_str("...");
                }
                out.push(chars[end]);
                i = end + 1;
                continue;
            }
        }
        out.push(c);
        i += 1;
    }
    out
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

/// Text from a file as sous prints it on a terminal: control characters (C0 and C1, ESC and
/// CSI among them) and the bidirectional overrides escaped (`\u{1b}`), so that a title or
/// a cue cannot move the cursor, recolour the terminal or reorder what is shown. Nothing is
/// cut; tabs stay.
pub fn printable(text: &str) -> std::borrow::Cow<'_, str> {
    let escape = |c: char| {
        (c.is_control() && c != '\t')
            || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
    };
    if !text.chars().any(escape) {
        return std::borrow::Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if escape(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    std::borrow::Cow::Owned(out)
}

/// A count with its noun, singular for one: `1 segment`, `3 segments` (nouns whose plural
/// adds an `s`).
pub fn counted(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// A message as sous shows it (on stderr, in the studio's notices): control characters
/// escaped (a file's bytes cannot move the terminal's cursor or recolour it), each line
/// shortened by [`shorten_message`], at most 40 lines.
pub fn printable_message(message: &str) -> String {
    const MAX_LINES: usize = 40;
    let mut lines = Vec::new();
    for (n, line) in message.lines().enumerate() {
        if n == MAX_LINES {
            lines.push("...".to_string());
            break;
        }
        lines.push(shorten_message(&printable(line)));
    }
    lines.join("\n")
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
            message: shorten_message(&e.into_inner().to_string()),
        }
    })?;
    de.end().map_err(|e| JsonError {
        json_path: String::new(),
        message: shorten_message(&format!("trailing characters after the JSON value: {e}")),
    })?;
    Ok(value)
}

/// Options for [`write_atomic`].
#[derive(Debug, Clone, Copy, Default)]
pub struct AtomicOptions {
    /// Keep the file being replaced as `<name>.bak`.
    pub keep_backup: bool,
    /// When the path is a symbolic link, write the file it names (the link stays). Only for
    /// a file the user named (a lesson); files sous derives from a name (autosaves, exports)
    /// replace a link, so a link planted in a shared folder cannot redirect a write.
    pub follow_link: bool,
}

/// Writes `contents` to `path` so that readers see either the old or the new file, never a
/// torn one: a temporary file in the same folder is written, flushed to disk and renamed over
/// the target, and the folder is synced so the rename itself survives a crash.
pub fn write_atomic(path: &Path, contents: &[u8], options: AtomicOptions) -> Result<(), FileError> {
    let mut file = AtomicFile::create_with(path, options.follow_link)?;
    file.file()
        .write_all(contents)
        .map_err(|e| FileError::new(path, "cannot write", e))?;
    file.commit(options)
}

/// Writes a value as pretty JSON with a final newline, atomically (see [`write_atomic`]).
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), FileError> {
    let mut text = serde_json::to_string_pretty(value)
        .map_err(|e| FileError::new(path, "cannot write", io::Error::other(e)))?;
    text.push('\n');
    write_atomic(path, text.as_bytes(), AtomicOptions::default())
}

/// A file written in pieces that appears at its path only when complete, as
/// [`write_atomic`] writes one: write through [`AtomicFile::file`], then
/// [`AtomicFile::commit`]. Dropped without a commit, it leaves the path as it was.
///
/// A path that is a symbolic link is replaced, or, with [`AtomicFile::create_with`] and
/// `follow_link`, written through to the file it names (the link stays). The temporary file is locked while it is written, so the temporary files that a killed
/// writer left beside the same target (unlocked) are removed when the next one starts.
pub struct AtomicFile {
    path: PathBuf,
    dir: PathBuf,
    tmp: tempfile::NamedTempFile,
}

/// The most symbolic links followed from a path to the file it names (as Linux's `ELOOP`).
const MAX_SYMLINKS: usize = 40;

/// The file a path names once its symbolic links are followed (the path itself when it is
/// none, or does not exist yet). Only the last component is resolved: folders above it are
/// left to the operating system.
fn link_target(path: &Path) -> Result<PathBuf, FileError> {
    let mut at = path.to_path_buf();
    for _ in 0..MAX_SYMLINKS {
        match fs::symlink_metadata(&at) {
            Ok(meta) if meta.file_type().is_symlink() => {
                let target =
                    fs::read_link(&at).map_err(|e| FileError::new(path, "cannot follow", e))?;
                at = match at.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            _ => return Ok(at),
        }
    }
    Err(FileError::new(
        path,
        "cannot follow",
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("more than {MAX_SYMLINKS} symbolic links"),
        ),
    ))
}

/// Refuses to write over anything but a regular file (or a symbolic link, which is replaced
/// unless it is followed): renaming a new file over a device node or a FIFO would destroy it
/// (`--out /dev/full` as root would replace the system's device), and a folder cannot be
/// replaced by a file.
pub fn refuse_special(path: &Path) -> Result<(), FileError> {
    let Ok(meta) = fs::symlink_metadata(path) else {
        return Ok(());
    };
    let mut kind = meta.file_type();
    if kind.is_symlink() {
        if in_system_folder(path) {
            // `/dev/stdout` leads through `/proc/self/fd/1` to wherever the output goes, a
            // regular file too: the system's links are never replaced, whatever they lead to.
            return Err(FileError::new(
                path,
                "cannot write",
                io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "a link of the system's (/dev, /proc, /sys); sous will not replace it",
                ),
            ));
        }
        // Elsewhere a link is replaced, unless it leads to a device or a FIFO: that is
        // refused too.
        match fs::metadata(path) {
            Ok(target) if !target.is_file() && !target.is_dir() => kind = target.file_type(),
            _ => return Ok(()),
        }
    }
    if kind.is_file() {
        return Ok(());
    }
    let what = if kind.is_dir() {
        "a folder"
    } else {
        "a pipe, socket or device"
    };
    Err(FileError::new(
        path,
        "cannot write",
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{what}, not a regular file; sous writes only regular files and will not replace it"
            ),
        ),
    ))
}

/// The folder a file is in: its parent, or `.` for a bare file name (as `paths::folder_of`,
/// which this layer below `paths` cannot use).
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Whether `path`'s folder is one of the system's virtual ones, where nothing is a file of
/// the user's.
fn in_system_folder(path: &Path) -> bool {
    let dir = parent_dir(path);
    let dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    ["/dev", "/proc", "/sys"]
        .iter()
        .any(|root| dir.starts_with(root))
}

/// The prefix of the temporary files written beside `file_name`: `.lesson.json.`.
fn temp_prefix(file_name: &str) -> String {
    format!(".{file_name}.")
}

/// The random part of a temporary file's name (tempfile's default length).
const TEMP_RANDOM_CHARS: usize = 6;

/// Whether `name` is a temporary file of the target whose prefix is `prefix`: exactly
/// `<prefix>XXXXXX.tmp` or `<prefix>bak.XXXXXX.tmp` (so `a`'s leftovers never match
/// `a.json`'s files).
fn is_temp_of(name: &str, prefix: &str, suffix: &str) -> bool {
    let Some(rest) = name.strip_prefix(prefix) else {
        return false;
    };
    let rest = rest.strip_prefix("bak.").unwrap_or(rest);
    rest.strip_suffix(suffix).is_some_and(|random| {
        random.len() == TEMP_RANDOM_CHARS && random.bytes().all(|b| b.is_ascii_alphanumeric())
    })
}

/// Removes the temporary files that writers of `path` left behind when they were killed:
/// files named `.<name>.*.tmp` beside it that no running writer holds locked. Errors are
/// ignored (a read-only folder keeps its leftovers). Returns how many were removed.
pub fn remove_stale_temps(path: &Path) -> usize {
    let Ok(path) = link_target(path) else {
        return 0;
    };
    remove_stale_with_suffix(&path, ".tmp")
}

/// [`remove_stale_temps`] for temporary files named `.<name>.XXXXXX<suffix>` beside `path`
/// itself (a link is not followed: a video being encoded, `.<name>.XXXXXX.part`, is written
/// beside the path it replaces).
pub fn remove_stale_with_suffix(path: &Path, suffix: &str) -> usize {
    let Some(name) = path.file_name() else {
        return 0;
    };
    let dir = parent_dir(path);
    let prefix = temp_prefix(&name.to_string_lossy());
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let file_name = file_name.to_string_lossy();
        if !is_temp_of(&file_name, &prefix, suffix) {
            continue;
        }
        if !entry.file_type().is_ok_and(|t| t.is_file()) {
            continue;
        }
        let Ok(file) = File::open(entry.path()) else {
            continue;
        };
        // A writer that is still running holds its temporary file locked.
        if file.try_lock().is_ok() && fs::remove_file(entry.path()).is_ok() {
            tracing::debug!(
                "removed {}, left by a writer that did not finish",
                entry.path().display()
            );
            removed += 1;
        }
    }
    removed
}

impl AtomicFile {
    /// Starts the temporary file beside `path`; a symbolic link there is replaced.
    pub fn create(path: &Path) -> Result<Self, FileError> {
        Self::create_with(path, false)
    }

    /// [`Self::create`]; with `follow_link`, a symbolic link at `path` is followed and the
    /// file it names is written (the link stays).
    pub fn create_with(path: &Path, follow_link: bool) -> Result<Self, FileError> {
        let target;
        let path = if follow_link {
            target = link_target(path)?;
            &target
        } else {
            path
        };
        let dir = parent_dir(path).to_path_buf();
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
        refuse_special(path)?;
        let prefix = temp_prefix(&file_name);
        let mut builder = tempfile::Builder::new();
        builder
            .prefix(&prefix)
            .suffix(".tmp")
            .rand_bytes(TEMP_RANDOM_CHARS);
        // A new file gets the usual mode (0666 less the umask), not the temporary file's 0600.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(fs::Permissions::from_mode(0o666));
        }
        let tmp = builder
            .tempfile_in(&dir)
            .map_err(|e| FileError::new(path, "cannot create a temporary file beside", e))?;
        // Held until the file is renamed or dropped: the mark of a writer still at work.
        // Where the file system has no locks, leftovers are simply not cleaned.
        let _ = tmp.as_file().try_lock();
        remove_stale_temps(path);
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
        if options.keep_backup && path.is_file() {
            keep_backup(path, &self.dir)?;
        }
        // Checked again: the path may have been swapped for a FIFO while the file was written.
        refuse_special(path)?;
        self.tmp
            .persist(path)
            .map_err(|e| FileError::new(path, "cannot replace", e.error))?;
        // Sync the folder so the renames are durable; not every platform allows opening a
        // folder.
        if let Ok(d) = File::open(&self.dir) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// Makes the file at `path` its own `.bak`, atomically: a hard link to it under a temporary
/// name, renamed over the old backup (no copy, so nothing can be torn). Where hard links are
/// not allowed, a copy is written as [`write_atomic`] writes.
fn keep_backup(path: &Path, dir: &Path) -> Result<(), FileError> {
    let backup = backup_path(path);
    refuse_special(&backup)?;
    let fail = |e: io::Error| FileError::new(&backup, "cannot write the backup", e);
    // A save killed after its backup was made but before the new file replaced the old one
    // leaves the backup as a second name of the file itself: it already is the backup (and a
    // rename between two names of one file does nothing, which would leave the link behind).
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(a), Ok(b)) = (fs::metadata(path), fs::metadata(&backup))
            && (a.dev(), a.ino()) == (b.dev(), b.ino())
        {
            return Ok(());
        }
    }
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    // The same prefix as the lesson's temporary files: a leftover is cleaned the same way.
    let link = tempfile::Builder::new()
        .prefix(&format!("{}bak.", temp_prefix(&name)))
        .suffix(".tmp")
        .rand_bytes(TEMP_RANDOM_CHARS)
        .make_in(dir, |p| fs::hard_link(path, p));
    match link {
        Ok(link) => {
            let link = link.into_temp_path();
            // Locked like any temporary file while it exists, so a cleanup leaves it alone.
            let guard = File::open(&link).ok();
            if let Some(g) = &guard {
                let _ = g.try_lock();
            }
            link.persist(&backup).map_err(|e| fail(e.error))?;
        }
        Err(_) => {
            let old = fs::read(path).map_err(|e| FileError::new(path, "cannot read", e))?;
            let mut copy = AtomicFile::create(&backup)?;
            copy.file().write_all(&old).map_err(fail)?;
            copy.commit(AtomicOptions::default())?;
        }
    }
    Ok(())
}

/// The backup kept beside `path` by [`write_atomic`]: `lesson.json` -> `lesson.json.bak`.
pub fn backup_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".bak");
    PathBuf::from(name)
}

/// A folder that an output is written into, made with its missing parents by
/// [`OutputDir::create`]. Dropped before [`OutputDir::keep`], the folders it made are removed
/// again with what was written into them, so a command that fails leaves no empty or half
/// filled output folder; a folder that was there before is left as it was.
#[derive(Debug)]
pub struct OutputDir {
    /// The outermost folder this made, if any.
    made: Option<PathBuf>,
}

impl OutputDir {
    pub fn create(dir: &Path) -> Result<Self, FileError> {
        let mut made = None;
        let mut at = Some(dir);
        while let Some(p) = at.filter(|p| !p.as_os_str().is_empty()) {
            if fs::symlink_metadata(p).is_ok() {
                break;
            }
            made = Some(p.to_path_buf());
            at = p.parent();
        }
        fs::create_dir_all(dir).map_err(|e| FileError::new(dir, "cannot create the folder", e))?;
        Ok(Self { made })
    }

    /// The output is complete: the folder stays.
    pub fn keep(mut self) {
        self.made = None;
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if let Some(made) = self.made.take() {
            let _ = fs::remove_dir_all(&made);
        }
    }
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
    #[cfg(unix)]
    use std::os::unix::fs::FileTypeExt;

    const BACKUP: AtomicOptions = AtomicOptions {
        keep_backup: true,
        follow_link: false,
    };

    #[test]
    fn a_failed_output_leaves_no_folder_and_a_folder_that_was_there_stays() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a/b/c");
        {
            let made = OutputDir::create(&out).unwrap();
            fs::write(out.join("half.npy"), b"x").unwrap();
            drop(made);
        }
        assert!(!dir.path().join("a").exists());
        let kept = OutputDir::create(&out).unwrap();
        kept.keep();
        assert!(out.is_dir());
        // Already there: a failure leaves it, and what it held, alone.
        fs::write(out.join("mine"), b"x").unwrap();
        drop(OutputDir::create(&out).unwrap());
        assert!(out.join("mine").is_file());
    }

    #[test]
    fn printed_text_has_its_control_characters_escaped() {
        assert_eq!(printable("take\tbowl"), "take\tbowl");
        assert_eq!(
            printable("a\u{1b}[2Jb\rc\u{9b}1m"),
            "a\\u{1b}[2Jb\\rc\\u{9b}1m"
        );
        assert_eq!(printable("x\u{202e}y"), "x\\u{202e}y");
    }

    #[test]
    fn messages_quote_at_most_an_excerpt_of_each_value() {
        let long = "SECRET".repeat(100);
        let m = format!(
            "segments: invalid type: string \"{long}\", expected a sequence at line 1 column 700"
        );
        let short = shorten_message(&m);
        assert!(short.len() < 200, "{short}");
        assert!(short.ends_with("at line 1 column 700"), "{short}");
        assert!(short.contains("...\", expected"), "{short}");
        let m = format!("unknown field `{long}`, expected one of `a`, `b`");
        let short = shorten_message(&m);
        assert!(short.contains("...`, expected one of `a`, `b`"), "{short}");
        // An escaped quote does not end the value; short messages are kept as they are.
        let m = format!("string \"a\\\"{long}\" x");
        assert!(shorten_message(&m).len() < 120);
        assert_eq!(shorten_message("unknown field `x`"), "unknown field `x`");
        // A quote that never closes cuts nothing; the message's end is kept.
        let m = format!("expected `,` 12\" pan {long} at line 3 column 9");
        assert!(shorten_message(&m).ends_with("at line 3 column 9"));
    }

    #[cfg(unix)]
    #[test]
    fn writers_refuse_to_replace_pipes_devices_and_folders() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if !made.is_ok_and(|s| s.success()) {
            eprintln!("skipped: mkfifo is not allowed here");
            return;
        }
        let e = write_atomic(&fifo, b"x", AtomicOptions::default()).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        assert!(fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
        let folder = dir.path().join("folder");
        fs::create_dir(&folder).unwrap();
        let e = write_atomic(&folder, b"x", AtomicOptions::default()).unwrap_err();
        assert!(e.to_string().contains("a folder"), "{e}");
        // A link to the FIFO, followed, is refused too; replaced, the link goes and the FIFO stays.
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&fifo, &link).unwrap();
        let follow = AtomicOptions {
            follow_link: true,
            ..AtomicOptions::default()
        };
        assert!(write_atomic(&link, b"x", follow).is_err());
        // Not followed, a link to a FIFO or device is not replaced either (`/dev/stdout`).
        assert!(write_atomic(&link, b"x", AtomicOptions::default()).is_err());
        assert!(
            fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert!(fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
        // A link to a regular file is replaced (a derived file in a shared folder).
        let plain = dir.path().join("plain");
        fs::write(&plain, b"mine").unwrap();
        let to_plain = dir.path().join("to-plain");
        std::os::unix::fs::symlink(&plain, &to_plain).unwrap();
        write_atomic(&to_plain, b"x", AtomicOptions::default()).unwrap();
        assert!(fs::symlink_metadata(&to_plain).unwrap().is_file());
        assert_eq!(fs::read(&plain).unwrap(), b"mine");
        // No temporary file is left.
        let names: Vec<_> = fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 5);
    }

    #[test]
    fn atomic_write_replaces_and_keeps_backup() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write_atomic(&path, b"one", BACKUP).unwrap();
        assert!(!backup_path(&path).exists());
        write_atomic(&path, b"two", BACKUP).unwrap();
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
        let limit = Limit::new("a test file", 100);
        assert_eq!(read_text(&path, limit).unwrap(), "hello");
        fs::write(&path, [0x66, 0xff, 0xfe]).unwrap();
        let err = read_text(&path, limit).unwrap_err().to_string();
        assert!(err.contains("t.txt") && err.contains("UTF-8"), "{err}");
        let missing = dir.path().join("missing.txt");
        let err = read_text(&missing, limit).unwrap_err().to_string();
        assert!(err.contains("missing.txt"), "{err}");
    }

    #[test]
    fn inputs_must_be_regular_files_within_their_limit() {
        let dir = tempfile::tempdir().unwrap();
        let limit = Limit::new("a test file", 10);
        let path = dir.path().join("t.txt");
        fs::write(&path, "0123456789").unwrap();
        assert_eq!(read_input(&path, limit).unwrap().len(), 10);
        fs::write(&path, "0123456789x").unwrap();
        let err = read_input(&path, limit).unwrap_err().to_string();
        assert!(
            err.contains("t.txt")
                && err.contains("11 bytes, more than a test file may have (10 bytes)"),
            "{err}"
        );
        let err = read_input(dir.path(), limit).unwrap_err().to_string();
        assert!(
            err.contains("a folder, not a regular file, so not a test file"),
            "{err}"
        );
        #[cfg(unix)]
        {
            let err = read_input(Path::new("/dev/null"), limit)
                .unwrap_err()
                .to_string();
            assert!(err.contains("a pipe, socket or device"), "{err}");
            let fifo = dir.path().join("fifo");
            assert!(
                std::process::Command::new("mkfifo")
                    .arg(&fifo)
                    .status()
                    .unwrap()
                    .success()
            );
            // Refused before it is opened (an open would wait for a writer).
            let err = read_input(&fifo, limit).unwrap_err().to_string();
            assert!(err.contains("a pipe, socket or device"), "{err}");
            assert!(check_input(&fifo, limit).is_err());
        }
    }

    #[test]
    fn excerpts_are_short_and_escaped() {
        assert_eq!(excerpt("take the bowl"), "take the bowl");
        assert_eq!(excerpt("a\tb\x1b[31m'q'"), "a\\tb\\u{1b}[31m'q'");
        let long = "é".repeat(500);
        let e = excerpt(&long);
        assert_eq!(e.chars().count(), crate::limits::EXCERPT_CHARS + 3);
        assert!(e.ends_with("..."));
        let message = format!(
            "unknown variant `{}` at line 1 column 9",
            "x".repeat(100_000)
        );
        let short = shorten_message(&message);
        assert!(short.len() < 400, "{}", short.len());
        assert!(short.ends_with("at line 1 column 9"), "{short}");
        let printable = printable_message("one\x1b[2J\ntwo\u{7}");
        assert_eq!(printable, "one\\u{1b}[2J\ntwo\\u{7}");
    }

    #[test]
    fn a_killed_writers_temporary_files_go_at_the_next_save() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write_atomic(&path, b"one", BACKUP).unwrap();
        let stale = dir.path().join(".a.json.k1ll3d.tmp");
        fs::write(&stale, "torn").unwrap();
        let stale_backup = dir.path().join(".a.json.bak.k1ll3d.tmp");
        fs::write(&stale_backup, "torn").unwrap();
        // Another file's leftovers, and files that only look alike, are not touched.
        let other = dir.path().join(".b.json.k1ll3d.tmp");
        fs::write(&other, "b").unwrap();
        let busy = dir.path().join(".a.json.runn1g.tmp");
        // Only a temporary file of this very name: not a.json.x's, not one of another shape.
        let not_ours = [
            ".a.json.x.k1ll3d.tmp",
            ".a.json.k1ll3d.tmp.tmp",
            ".a.json.short.tmp",
        ];
        for n in not_ours {
            fs::write(dir.path().join(n), "x").unwrap();
        }
        let held = File::create(&busy).unwrap();
        held.lock().unwrap();
        write_atomic(&path, b"two", BACKUP).unwrap();
        assert!(!stale.exists() && !stale_backup.exists());
        assert!(other.exists() && busy.exists());
        assert!(not_ours.iter().all(|n| dir.path().join(n).exists()));
        drop(held);
        assert_eq!(remove_stale_temps(&path), 1);
        assert_eq!(fs::read(&path).unwrap(), b"two");
        assert_eq!(fs::read(backup_path(&path)).unwrap(), b"one");
    }

    #[cfg(unix)]
    #[test]
    fn the_backup_is_the_old_file_itself_and_links_are_written_through() {
        use std::os::unix::fs::MetadataExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write_atomic(&path, b"one", AtomicOptions::default()).unwrap();
        let old_inode = fs::metadata(&path).unwrap().ino();
        write_atomic(&path, b"two", BACKUP).unwrap();
        // No copy that a kill could tear: the backup is the old file, renamed into place.
        assert_eq!(fs::metadata(backup_path(&path)).unwrap().ino(), old_inode);
        let link = dir.path().join("link.json");
        std::os::unix::fs::symlink("a.json", &link).unwrap();
        let through = AtomicOptions {
            keep_backup: true,
            follow_link: true,
        };
        write_atomic(&link, b"three", through).unwrap();
        assert!(
            fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(fs::read(&path).unwrap(), b"three");
        assert_eq!(fs::read(backup_path(&path)).unwrap(), b"two");
        assert!(!backup_path(&link).exists());
        // Killed after the backup was made, before the new file replaced the old one: the
        // backup is a second name of the file; the next save leaves no link behind.
        fs::remove_file(backup_path(&path)).unwrap();
        fs::hard_link(&path, backup_path(&path)).unwrap();
        write_atomic(&path, b"four", BACKUP).unwrap();
        assert_eq!(fs::read(backup_path(&path)).unwrap(), b"three");
        let temps: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(temps.is_empty(), "{temps:?}");
        // Without follow_link (files sous derives, such as autosaves), a link is replaced and
        // the file it named is left alone.
        let planted = dir.path().join("planted.autosave");
        std::os::unix::fs::symlink("a.json", &planted).unwrap();
        write_atomic(&planted, b"derived", AtomicOptions::default()).unwrap();
        assert!(
            !fs::symlink_metadata(&planted)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(fs::read(&path).unwrap(), b"four");
        // A loop of links is an error, not a hang.
        let (x, y) = (dir.path().join("x"), dir.path().join("y"));
        std::os::unix::fs::symlink(&y, &x).unwrap();
        std::os::unix::fs::symlink(&x, &y).unwrap();
        let err = write_atomic(&x, b"z", through).unwrap_err().to_string();
        assert!(err.contains("symbolic links"), "{err}");
    }
}
