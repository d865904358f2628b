//! Writing a feature folder: the whole video's matrices, each lesson segment's cut, and the
//! manifest last.

use std::path::Path;

use super::extract::{Extractor, FeatureError, VideoFeatures, segment_rows};
use super::manifest::{
    FEATURES_FORMAT, LoadedFeatures, Manifest, SegmentEntry, StreamEntry, TextEntry,
};
use super::npy::{self, Matrix};

/// A lesson segment to cut out: its time range and subtitle text.
#[derive(Debug, Clone)]
pub struct SegmentSpec {
    pub start_secs: f64,
    pub end_secs: f64,
    pub subtitle: Option<String>,
}

fn write(path: &Path, m: &Matrix) -> Result<(), FeatureError> {
    npy::write_matrix(path, m)?;
    Ok(())
}

fn create_dir(dir: &Path) -> Result<(), FeatureError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| crate::fsutil::FileError::new(dir, "cannot create the folder", e).into())
}

/// Each segment's features cut from the whole video's (as BMT cuts them), with its own
/// subtitle's tokens and vectors.
pub fn segment_features(
    features: &VideoFeatures,
    extractor: &Extractor,
    segments: &[SegmentSpec],
) -> Vec<LoadedFeatures> {
    let duration = features.duration_secs;
    segments
        .iter()
        .map(|seg| {
            let cut = |m: &Matrix| {
                m.slice_rows(segment_rows(m.rows, duration, seg.start_secs, seg.end_secs))
            };
            let (tokens, text) = extractor.text.embed(seg.subtitle.as_deref());
            LoadedFeatures {
                visual: features.visual.as_ref().map(|v| cut(&v.matrix)),
                audio: cut(&features.audio.matrix),
                text,
                tokens,
            }
        })
        .collect()
}

/// Writes `DIR/{visual,audio,text}.npy`, `DIR/segments/NNN/*.npy` for each segment, and
/// `DIR/features.json`. `text` is the whole video's subtitle text.
pub fn write_folder(
    dir: &Path,
    source: &str,
    features: &VideoFeatures,
    extractor: &Extractor,
    text: Option<&str>,
    segments: &[SegmentSpec],
) -> Result<Manifest, FeatureError> {
    let output = crate::fsutil::OutputDir::create(dir)?;
    let duration = features.duration_secs;
    let visual = match &features.visual {
        Some(v) => {
            write(&dir.join("visual.npy"), &v.matrix)?;
            Some(StreamEntry {
                file: "visual.npy".into(),
                shape: v.matrix.shape(),
                rate_hz: v.rate_hz,
                extractor: v.extractor.clone(),
                note: v.note.clone(),
            })
        }
        None => None,
    };
    let a = &features.audio;
    write(&dir.join("audio.npy"), &a.matrix)?;
    let (tokens, text_matrix) = extractor.text.embed(text);
    write(&dir.join("text.npy"), &text_matrix)?;

    let mut entries = Vec::with_capacity(segments.len());
    for (index, (seg, cut)) in segments
        .iter()
        .zip(segment_features(features, extractor, segments))
        .enumerate()
    {
        let name = format!("segments/{index:03}");
        let seg_dir = dir.join(&name);
        create_dir(&seg_dir)?;
        if let Some(v) = &cut.visual {
            write(&seg_dir.join("visual.npy"), v)?;
        }
        write(&seg_dir.join("audio.npy"), &cut.audio)?;
        write(&seg_dir.join("text.npy"), &cut.text)?;
        entries.push(SegmentEntry {
            index,
            start_secs: seg.start_secs,
            end_secs: seg.end_secs,
            dir: name,
            visual: cut.visual.map(|v| v.shape()),
            audio: cut.audio.shape(),
            text: cut.text.shape(),
            tokens: cut.tokens,
        });
    }
    let manifest = Manifest {
        format: FEATURES_FORMAT.into(),
        sous_version: env!("CARGO_PKG_VERSION").into(),
        source: source.into(),
        duration_secs: duration,
        visual,
        audio: StreamEntry {
            file: "audio.npy".into(),
            shape: a.matrix.shape(),
            rate_hz: a.rate_hz,
            extractor: a.extractor.clone(),
            note: a.note.clone(),
        },
        text: TextEntry {
            file: "text.npy".into(),
            shape: text_matrix.shape(),
            extractor: extractor.text.id(),
            tokens,
        },
        segments: entries,
    };
    manifest.save(dir)?;
    output.keep();
    Ok(manifest)
}
