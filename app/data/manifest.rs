//! The clip manifest: JSON Lines, one clip a line.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fsutil::{AtomicOptions, FileError, parse_json, read_text, write_atomic};

/// Precomputed feature files of a clip, relative to the manifest: `.npy` matrices of the
/// clip itself, or `dir`, a feature folder of its whole video (`sous features extract`) that
/// the clip's rows are cut from by its times. A named file wins over the folder's.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeaturePaths {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dir: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visual: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub audio: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text: Option<String>,
}

/// One training or evaluation clip: a stretch of a video with its actions and/or caption.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Clip {
    pub id: String,
    pub video_id: String,
    pub start_secs: f64,
    pub end_secs: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub features: Option<FeaturePaths>,
    /// The subtitle (or narration) text of the clip.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subtitle: Option<String>,
    /// The action steps with class keys, `take plate, put plate`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actions: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caption: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<String>,
    /// Where the clip comes from: `epic`, `youcook`, `lesson`, ...
    pub domain: String,
}

/// A dataset file that could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: line {line}: {message}", path.display())]
    Line {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Lesson(#[from] crate::lesson::LessonError),
}

impl DataError {
    pub(crate) fn line(path: &Path, line: u64, message: impl Into<String>) -> Self {
        DataError::Line {
            path: path.to_path_buf(),
            line,
            message: message.into(),
        }
    }
}

impl Clip {
    fn check(&self) -> Result<(), String> {
        if self.id.trim().is_empty() {
            return Err("the clip id is empty".into());
        }
        if !(self.start_secs.is_finite() && self.start_secs >= 0.0) {
            return Err(format!("start_secs must be >= 0, got {}", self.start_secs));
        }
        if !(self.end_secs.is_finite() && self.end_secs >= self.start_secs) {
            return Err(format!(
                "end_secs ({}) must not be before start_secs ({})",
                self.end_secs, self.start_secs
            ));
        }
        let max = crate::limits::TEXT_CHARS;
        for (field, text) in [
            ("id", Some(&self.id)),
            ("subtitle", self.subtitle.as_ref()),
            ("caption", self.caption.as_ref()),
            ("actions", self.actions.as_ref()),
        ] {
            let n = text.map_or(0, |t| t.chars().count());
            if n > max {
                return Err(format!(
                    "{field}: {n} characters, more than a clip's text may have ({max})"
                ));
            }
        }
        if self.actions.is_none() && self.caption.is_none() {
            return Err(format!(
                "clip '{}' has neither actions nor a caption",
                self.id
            ));
        }
        Ok(())
    }
}

/// Reads a manifest; blank lines are skipped, a bad line is an error naming it.
pub fn read_manifest(path: &Path) -> Result<Vec<Clip>, DataError> {
    let text = read_text(path, crate::limits::DATA)?;
    let mut clips = Vec::new();
    let mut ids = std::collections::HashMap::new();
    for (i, line) in text.lines().enumerate() {
        let n = i as u64 + 1;
        if line.trim().is_empty() {
            continue;
        }
        let clip: Clip = parse_json(line).map_err(|e| DataError::line(path, n, e.to_string()))?;
        clip.check().map_err(|m| DataError::line(path, n, m))?;
        if let Some(first) = ids.insert(clip.id.clone(), n) {
            return Err(DataError::line(
                path,
                n,
                format!("clip id '{}' is already used on line {first}", clip.id),
            ));
        }
        clips.push(clip);
    }
    Ok(clips)
}

/// Writes a manifest atomically.
pub fn write_manifest(path: &Path, clips: &[Clip]) -> Result<(), DataError> {
    let mut text = String::new();
    for clip in clips {
        let line = serde_json::to_string(clip).map_err(|e| DataError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        text.push_str(&line);
        text.push('\n');
    }
    write_atomic(path, text.as_bytes(), AtomicOptions::default())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(id: &str) -> Clip {
        Clip {
            id: id.into(),
            video_id: "v".into(),
            start_secs: 1.0,
            end_secs: 2.0,
            features: None,
            subtitle: Some("take the plate".into()),
            actions: Some("take plate".into()),
            caption: None,
            split: Some("train".into()),
            domain: "epic".into(),
        }
    }

    #[test]
    fn round_trips_and_rejects_bad_lines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("clips.jsonl");
        write_manifest(&path, &[clip("a"), clip("b")]).unwrap();
        assert_eq!(read_manifest(&path).unwrap(), vec![clip("a"), clip("b")]);
        let good = serde_json::to_string(&clip("a")).unwrap();
        let cases = [
            (
                format!("{good}\n{good}\n"),
                "line 2: clip id 'a' is already used on line 1",
            ),
            (
                format!("{good}\n{{\"id\": 3}}\n"),
                "line 2: id: invalid type",
            ),
            (
                format!(
                    "\n{}\n",
                    good.replace("\"start_secs\":1.0", "\"start_secs\":-1.0")
                ),
                "line 2: start_secs",
            ),
            (
                good.replace(",\"actions\":\"take plate\"", ""),
                "neither actions nor a caption",
            ),
            (format!("{good}\nnot json\n"), "line 2: expected"),
            (
                good.replace("\"domain\"", "\"domian\""),
                "unknown field `domian`",
            ),
        ];
        for (text, expected) in cases {
            std::fs::write(&path, text).unwrap();
            let err = read_manifest(&path).unwrap_err().to_string();
            assert!(
                err.contains("clips.jsonl") && err.contains(expected),
                "{err} should contain {expected}"
            );
        }
    }
}
