//! `features.json`: what a feature folder holds, and loading it back.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::extract::FeatureError;
use super::npy::{self, Matrix};
use crate::fsutil::{self, AtomicOptions};

/// The manifest's format tag.
pub const FEATURES_FORMAT: &str = "sous.features/1";
/// The manifest's file name in a feature folder.
pub const MANIFEST_FILE: &str = "features.json";

/// A visual or audio matrix in a feature folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamEntry {
    /// The `.npy` file, relative to the folder.
    pub file: String,
    /// `[rows, columns]`.
    pub shape: [usize; 2],
    /// Rows per second of the source.
    pub rate_hz: f64,
    /// The extractor and its version.
    pub extractor: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The text matrix: one row per token.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextEntry {
    pub file: String,
    pub shape: [usize; 2],
    pub extractor: String,
    pub tokens: Vec<String>,
}

/// One lesson segment's features, cut from the whole video's, in their own folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentEntry {
    pub index: usize,
    pub start_secs: f64,
    pub end_secs: f64,
    /// The segment's folder (holding visual.npy, audio.npy, text.npy), relative.
    pub dir: String,
    #[serde(default)]
    pub visual: Option<[usize; 2]>,
    pub audio: [usize; 2],
    pub text: [usize; 2],
    pub tokens: Vec<String>,
}

/// The manifest of a feature folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: String,
    /// The version of sous that wrote it.
    pub sous_version: String,
    /// The video (or audio file) the features come from, as it was named.
    pub source: String,
    pub duration_secs: f64,
    #[serde(default)]
    pub visual: Option<StreamEntry>,
    pub audio: StreamEntry,
    pub text: TextEntry,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<SegmentEntry>,
}

impl Manifest {
    /// Reads `DIR/features.json`.
    pub fn load(dir: &Path) -> Result<Self, FeatureError> {
        let path = dir.join(MANIFEST_FILE);
        let text = fsutil::read_text(&path, crate::limits::DATA)?;
        let manifest: Manifest = fsutil::parse_json(&text).map_err(|e| FeatureError::Invalid {
            path: path.clone(),
            message: e.to_string(),
        })?;
        if manifest.format != FEATURES_FORMAT {
            return Err(FeatureError::Invalid {
                path,
                message: format!(
                    "format is '{}', expected '{FEATURES_FORMAT}'",
                    manifest.format
                ),
            });
        }
        Ok(manifest)
    }

    /// Writes `DIR/features.json` atomically (written last, it marks the folder complete).
    pub fn save(&self, dir: &Path) -> Result<(), FeatureError> {
        let mut json = serde_json::to_string_pretty(self).map_err(|e| FeatureError::Invalid {
            path: dir.join(MANIFEST_FILE),
            message: e.to_string(),
        })?;
        json.push('\n');
        fsutil::write_atomic(
            &dir.join(MANIFEST_FILE),
            json.as_bytes(),
            AtomicOptions::default(),
        )?;
        Ok(())
    }
}

/// The matrices of a feature folder (or of one of its segments).
#[derive(Debug, Clone)]
pub struct LoadedFeatures {
    pub visual: Option<Matrix>,
    pub audio: Matrix,
    pub text: Matrix,
    pub tokens: Vec<String>,
}

fn load_checked(path: PathBuf, shape: [usize; 2]) -> Result<Matrix, FeatureError> {
    let m = npy::read_matrix(&path)?;
    if m.shape() != shape {
        return Err(FeatureError::Invalid {
            path,
            message: format!(
                "has shape {} x {}, but features.json says {} x {}",
                m.rows, m.cols, shape[0], shape[1]
            ),
        });
    }
    Ok(m)
}

impl LoadedFeatures {
    /// Loads the whole-video matrices of a feature folder, checked against its manifest.
    pub fn load(dir: &Path) -> Result<(Manifest, Self), FeatureError> {
        let manifest = Manifest::load(dir)?;
        let visual = match &manifest.visual {
            Some(v) => Some(load_checked(dir.join(&v.file), v.shape)?),
            None => None,
        };
        let loaded = Self {
            visual,
            audio: load_checked(dir.join(&manifest.audio.file), manifest.audio.shape)?,
            text: load_checked(dir.join(&manifest.text.file), manifest.text.shape)?,
            tokens: manifest.text.tokens.clone(),
        };
        Ok((manifest, loaded))
    }

    /// Loads one segment's matrices.
    pub fn load_segment(dir: &Path, segment: &SegmentEntry) -> Result<Self, FeatureError> {
        let seg = dir.join(&segment.dir);
        let visual = match segment.visual {
            Some(shape) => Some(load_checked(seg.join("visual.npy"), shape)?),
            None => None,
        };
        Ok(Self {
            visual,
            audio: load_checked(seg.join("audio.npy"), segment.audio)?,
            text: load_checked(seg.join("text.npy"), segment.text)?,
            tokens: segment.tokens.clone(),
        })
    }
}
