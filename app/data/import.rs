//! Lesson segments made from annotations: EPIC-100 rows (an EPIC file, or a sous export with
//! its own columns) and annotation clips (YouCookII).

use std::collections::BTreeMap;
use std::path::Path;

use super::epic::EpicRow;
use super::manifest::{Clip, DataError};
use crate::lesson::{Provenance, Segment, StepEntry};

/// The video ids of rows or clips, in first-seen order.
fn video_ids<'a>(ids: impl IntoIterator<Item = &'a str>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for id in ids {
        if !out.iter().any(|o| o == id) {
            out.push(id.to_string());
        }
    }
    out
}

/// The rows or clips of one video, and its id: `wanted` where the file has it, else the
/// file's only video. A file of several videos none of which is `wanted` is an error that
/// lists them.
pub fn of_video<'a, T>(
    items: &'a [T],
    video_id: impl Fn(&T) -> &str,
    wanted: Option<&str>,
    path: &Path,
) -> Result<(String, Vec<&'a T>), DataError> {
    let ids = video_ids(items.iter().map(&video_id));
    let id = match (wanted, ids.as_slice()) {
        (Some(w), _) if ids.iter().any(|i| i == w) => w.to_string(),
        (_, [only]) => only.clone(),
        _ => {
            return Err(DataError::Invalid {
                path: path.to_path_buf(),
                message: format!(
                    "holds {} videos ({}{}); {}",
                    ids.len(),
                    ids.iter().take(5).cloned().collect::<Vec<_>>().join(", "),
                    if ids.len() > 5 { ", ..." } else { "" },
                    match wanted {
                        Some(w) => format!("none is {w}"),
                        None => "name the one to import".into(),
                    }
                ),
            });
        }
    };
    let chosen = items.iter().filter(|t| video_id(t) == id).collect();
    Ok((id, chosen))
}

/// Checks that no row ends past the end of its video (`frames` frames at `fps`, lasting
/// `duration_secs`): one error naming the line and the column.
pub fn check_rows_within(
    rows: &[&EpicRow],
    path: &Path,
    frames: u64,
    duration_secs: f64,
) -> Result<(), DataError> {
    // EPIC counts frames from 1; a frame of slack for rounding.
    let last = frames + 1;
    for r in rows {
        if r.stop_frame > last {
            return Err(DataError::line(
                path,
                r.line,
                format!(
                    "stop_frame {} is past the end of the video ({frames} frames)",
                    r.stop_frame
                ),
            ));
        }
        if r.stop_secs > duration_secs + 0.05 {
            return Err(DataError::line(
                path,
                r.line,
                format!(
                    "stop_timestamp {:.2} s is past the end of the video ({duration_secs:.2} s)",
                    r.stop_secs
                ),
            ));
        }
    }
    Ok(())
}

fn provenance(text: &str) -> Provenance {
    match text {
        "generated" => Provenance::Generated,
        "edited" => Provenance::Edited,
        _ => Provenance::Manual,
    }
}

/// Segments from the rows of one video. Rows that carry sous's columns (an export) go back
/// into the segments they came from, with their provenance, model, subtitle and caption;
/// otherwise (an EPIC file) each row is a segment of one manual step whose subtitle is the
/// narration. Segments are in time order.
pub fn segments_from_rows(rows: &[&EpicRow]) -> Vec<Segment> {
    let mut grouped: BTreeMap<usize, Segment> = BTreeMap::new();
    let mut single = Vec::new();
    for r in rows {
        match &r.sous {
            Some(s) => {
                let segment = grouped.entry(s.segment).or_insert_with(|| Segment {
                    start_secs: r.start_secs,
                    end_secs: r.stop_secs.max(r.start_secs),
                    steps: Vec::new(),
                    caption: s.caption.clone(),
                    subtitle: s.subtitle.clone(),
                });
                let provenance = provenance(&s.provenance);
                segment.steps.push(StepEntry::new(
                    r.action.clone(),
                    provenance,
                    s.model.clone().filter(|_| provenance != Provenance::Manual),
                ));
            }
            None => single.push(Segment {
                start_secs: r.start_secs,
                end_secs: r.stop_secs.max(r.start_secs),
                steps: vec![StepEntry::new(r.action.clone(), Provenance::Manual, None)],
                caption: None,
                subtitle: Some(r.narration.clone()).filter(|n| !n.trim().is_empty()),
            }),
        }
    }
    let mut segments: Vec<Segment> = grouped.into_values().chain(single).collect();
    segments.sort_by(|a, b| {
        a.start_secs
            .total_cmp(&b.start_secs)
            .then(a.end_secs.total_cmp(&b.end_secs))
    });
    segments
}

/// Segments made from annotation clips (EPIC or YouCookII) of one video: their times, their
/// actions as manual steps and their sentences as captions, in time order.
pub fn segments_from_clips(clips: &[&Clip]) -> Vec<Segment> {
    let mut segments: Vec<Segment> = clips
        .iter()
        .map(|c| Segment {
            start_secs: c.start_secs,
            end_secs: c.end_secs,
            steps: c
                .actions
                .as_deref()
                .map(|a| {
                    a.split(',')
                        .map(str::trim)
                        .filter(|s| !s.is_empty())
                        .map(|s| StepEntry::new(s.to_string(), Provenance::Manual, None))
                        .collect()
                })
                .unwrap_or_default(),
            caption: c.caption.clone(),
            subtitle: c.subtitle.clone(),
        })
        .collect();
    segments.sort_by(|a, b| a.start_secs.total_cmp(&b.start_secs));
    segments
}

/// The annotation files a video's segments are imported from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Annotations {
    /// An EPIC-KITCHENS-100 annotation CSV, or sous's own EPIC CSV export.
    EpicCsv,
    /// YouCookII annotations (youcookii_annotations_trainval.json).
    YouCookJson,
}

/// The segments of one video in an annotation file: the video `wanted` (a file stem), else
/// the file's only video. EPIC rows of that video must lie within `video` (its frame count
/// and duration) when it is given. Returns the video id and its segments, in time order.
pub fn segments_of_video(
    path: &Path,
    format: Annotations,
    vocab: &crate::steps::Vocabulary,
    wanted: Option<&str>,
    video: Option<(u64, f64)>,
) -> Result<(String, Vec<Segment>), DataError> {
    match format {
        Annotations::EpicCsv => {
            let rows = super::read_epic_rows(path, vocab, super::UnknownClasses::Refuse)?;
            let (id, chosen) = of_video(&rows, |r| r.video_id.as_str(), wanted, path)?;
            // The rows are bounded by the video when they are of it.
            if let Some((frames, duration)) =
                video.filter(|(f, _)| *f > 0 && wanted.is_none_or(|w| w == id))
            {
                check_rows_within(&chosen, path, frames, duration)?;
            }
            Ok((id, segments_from_rows(&chosen)))
        }
        Annotations::YouCookJson => {
            let clips = super::youcook_clips(path, None)?;
            let (id, chosen) = of_video(&clips, |c| c.video_id.as_str(), wanted, path)?;
            Ok((id, segments_from_clips(&chosen)))
        }
    }
}
