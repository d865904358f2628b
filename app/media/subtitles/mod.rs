//! Subtitles: SRT and WebVTT, read tolerantly and written back.

mod cue;
mod srt;
mod text;
mod vtt;

use std::path::{Path, PathBuf};

pub use cue::{Cue, SubtitleTrack};

use crate::fsutil::{FileError, read_text};

/// A subtitle file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SubtitleFormat {
    Srt,
    Vtt,
}

impl SubtitleFormat {
    /// Guesses the format from the extension (`.srt`, `.vtt`), then from a `WEBVTT` header.
    pub fn detect(path: &Path, text: &str) -> Self {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("vtt") => SubtitleFormat::Vtt,
            Some("srt") => SubtitleFormat::Srt,
            _ if text.trim_start_matches('\u{feff}').starts_with("WEBVTT") => SubtitleFormat::Vtt,
            _ => SubtitleFormat::Srt,
        }
    }
}

/// A subtitle file that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SubtitleError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: line {line}: {message}", path.display())]
    Syntax {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// A syntax problem before the file name is attached.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LineError {
    pub line: usize,
    pub message: String,
}

impl LineError {
    pub fn new(line: usize, message: impl Into<String>) -> Self {
        Self {
            line,
            message: message.into(),
        }
    }

    fn at(self, path: &Path) -> SubtitleError {
        SubtitleError::Syntax {
            path: path.to_path_buf(),
            line: self.line,
            message: self.message,
        }
    }
}

/// A cue's text within [`crate::limits::TEXT_CHARS`]: what everything after reading (the
/// model's input, the player's overlay, the cue editor) may be given.
fn check_cue_length(text: &str, line: usize) -> Result<(), LineError> {
    let max = crate::limits::TEXT_CHARS;
    let n = text.chars().count();
    if n > max {
        return Err(LineError::new(
            line,
            format!(
                "the cue's text has {n} characters, more than a cue may have ({max}); split it into shorter cues"
            ),
        ));
    }
    Ok(())
}

/// Parses subtitle text in the given format; `path` names the source in errors.
pub fn parse(
    text: &str,
    format: SubtitleFormat,
    path: &Path,
) -> Result<SubtitleTrack, SubtitleError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let cues = match format {
        SubtitleFormat::Srt => srt::parse(text),
        SubtitleFormat::Vtt => vtt::parse(text),
    }
    .map_err(|e| e.at(path))?;
    Ok(SubtitleTrack::new(cues))
}

/// Reads an SRT or WebVTT file, the format taken from its extension or header.
pub fn read(path: &Path) -> Result<SubtitleTrack, SubtitleError> {
    let text = read_text(path, crate::limits::SUBTITLES)?;
    let format = SubtitleFormat::detect(path, &text);
    parse(&text, format, path)
}

/// Writes a track as SRT or WebVTT text.
pub fn write_string(track: &SubtitleTrack, format: SubtitleFormat) -> String {
    match format {
        SubtitleFormat::Srt => srt::write(track.cues()),
        SubtitleFormat::Vtt => vtt::write(track.cues()),
    }
}
