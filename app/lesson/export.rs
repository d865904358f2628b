//! A lesson's segments and steps for other tools: EPIC-KITCHENS-100 CSV (every column of
//! EPIC's annotation files, then sous's own, so that `crate::data` imports it back) and JSON.

use serde::Serialize;

use super::{Lesson, LessonError, Provenance};
use crate::steps::{Step, Vocabulary};

/// The steps of every segment parsed against `vocab`.
/// Why steps cannot be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("segment {segment}: {source}")]
    Step {
        /// The segment, from 1.
        segment: usize,
        #[source]
        source: crate::steps::StepError,
    },
    #[error("the frame rate {0} is not a positive number")]
    FrameRate(f64),
    #[error("cannot write the CSV: {0}")]
    Csv(String),
    #[error("cannot write the JSON: {0}")]
    Json(#[from] serde_json::Error),
}

fn parsed(lesson: &Lesson, vocab: &Vocabulary) -> Result<Vec<Vec<Step>>, ExportError> {
    lesson
        .segments
        .iter()
        .enumerate()
        .map(|(si, s)| {
            s.steps
                .iter()
                .map(|e| {
                    Step::parse(&e.step, vocab).map_err(|source| ExportError::Step {
                        segment: si + 1,
                        source,
                    })
                })
                .collect()
        })
        .collect()
}

/// The columns of EPIC-KITCHENS-100's annotation files (`EPIC_100_validation.csv`), in order.
pub const EPIC_COLUMNS: [&str; 15] = [
    "narration_id",
    "participant_id",
    "video_id",
    "narration_timestamp",
    "start_timestamp",
    "stop_timestamp",
    "start_frame",
    "stop_frame",
    "narration",
    "verb",
    "verb_class",
    "noun",
    "noun_class",
    "all_nouns",
    "all_noun_classes",
];

/// sous's columns after EPIC's, so that an export imports back to the same lesson
/// (`crate::data::read_epic_rows` reads them).
pub const SOUS_COLUMNS: [&str; 5] = [
    "segment",
    "provenance",
    "model",
    "segment_subtitle",
    "caption",
];

/// The frame rate frames are counted at when a lesson has no video: EPIC-KITCHENS-100's
/// most common one.
pub const DEFAULT_FPS: f64 = 60.0;

/// The frame a segment starting at `secs` starts on, frames numbered from 1 as EPIC numbers
/// them (frame `f` shows `[(f - 1) / fps, f / fps)`): the frame that shows `secs`.
pub fn epic_start_frame(secs: f64, fps: f64) -> u64 {
    (secs.max(0.0) * fps).floor() as u64 + 1
}

/// The last frame of a segment ending at `secs` (and starting on `start`): the one before the
/// frame a segment starting at `secs` starts on, so segments that meet share no frame; at
/// least `start`.
pub fn epic_stop_frame(secs: f64, fps: f64, start: u64) -> u64 {
    (epic_start_frame(secs, fps) - 1).max(start)
}

/// One row per step in every column of EPIC-KITCHENS-100's annotation files, frames at the
/// video's `fps`, then sous's columns (segment, provenance, model, the segment's subtitle and
/// caption). `subtitles` are the segments' subtitle texts, their own or the cues of the
/// lesson's subtitle file they overlap (`LoadedLesson::segment_subtitles`). The narration is
/// the segment's subtitle where it has one step, else the step in words. Segments without
/// steps write no row (an EPIC row is a step). Every step must parse in `vocab`.
pub fn steps_csv(
    lesson: &Lesson,
    subtitles: &[Option<String>],
    video_id: &str,
    fps: f64,
    vocab: &Vocabulary,
) -> Result<String, ExportError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(ExportError::FrameRate(fps));
    }
    let steps = parsed(lesson, vocab)?;
    let participant = video_id.split('_').next().unwrap_or(video_id);
    let mut w = csv::Writer::from_writer(Vec::new());
    let csv_error = |e: csv::Error| ExportError::Csv(e.to_string());
    w.write_record(EPIC_COLUMNS.iter().chain(&SOUS_COLUMNS))
        .map_err(csv_error)?;
    let mut n = 0;
    for (si, (segment, steps)) in lesson.segments.iter().zip(&steps).enumerate() {
        let subtitle = subtitles
            .get(si)
            .cloned()
            .flatten()
            .or_else(|| segment.subtitle.clone())
            .filter(|s| !s.trim().is_empty());
        let start_frame = epic_start_frame(segment.start_secs, fps);
        let stop_frame = epic_stop_frame(segment.end_secs, fps, start_frame);
        for (step, entry) in steps.iter().zip(&segment.steps) {
            let (nouns, classes) = epic_noun_lists(step);
            let first = step.nouns.first();
            let narration = match (&subtitle, steps.len()) {
                (Some(s), 1) => s.clone(),
                _ => step.to_string(),
            };
            w.write_record([
                format!("{video_id}_{n}"),
                participant.to_string(),
                video_id.to_string(),
                epic_timestamp_ms(segment.start_secs),
                epic_timestamp(segment.start_secs),
                epic_timestamp(segment.end_secs),
                start_frame.to_string(),
                stop_frame.to_string(),
                narration,
                step.verb.key.clone(),
                step.verb.id.to_string(),
                first.map(|n| n.key.clone()).unwrap_or_default(),
                first.map(|n| n.id.to_string()).unwrap_or_default(),
                nouns,
                classes,
                si.to_string(),
                provenance_name(entry.provenance).to_string(),
                entry.model.clone().unwrap_or_default(),
                subtitle.clone().unwrap_or_default(),
                segment.caption.clone().unwrap_or_default(),
            ])
            .map_err(csv_error)?;
            n += 1;
        }
    }
    let bytes = w
        .into_inner()
        .map_err(|e| ExportError::Csv(e.to_string()))?;
    String::from_utf8(bytes).map_err(|e| ExportError::Csv(e.to_string()))
}

fn provenance_name(p: Provenance) -> &'static str {
    match p {
        Provenance::Manual => "manual",
        Provenance::Generated => "generated",
        Provenance::Edited => "edited",
    }
}

/// A step's `all_nouns` and `all_noun_classes` columns as EPIC-100 writes them:
/// `['pizza', 'plate']` and `[91, 2]`.
pub fn epic_noun_lists(step: &Step) -> (String, String) {
    let nouns: Vec<String> = step.nouns.iter().map(|n| format!("'{}'", n.key)).collect();
    let classes: Vec<String> = step.nouns.iter().map(|n| n.id.to_string()).collect();
    (
        format!("[{}]", nouns.join(", ")),
        format!("[{}]", classes.join(", ")),
    )
}

/// `HH:MM:SS.ss`, as EPIC writes start and stop times.
pub fn epic_timestamp(secs: f64) -> String {
    clock(secs, 2)
}

/// `HH:MM:SS.sss`, as EPIC writes narration times.
pub fn epic_timestamp_ms(secs: f64) -> String {
    clock(secs, 3)
}

fn clock(secs: f64, decimals: i32) -> String {
    // Round first, so that 59.999 s becomes 00:01:00.00 and not 00:00:60.00.
    let scale = 10f64.powi(decimals);
    let units = (secs.max(0.0) * scale).round() as u64;
    let per_minute = 60 * scale as u64;
    let (h, rest) = (units / (60 * per_minute), units % (60 * per_minute));
    let (m, s) = (rest / per_minute, rest % per_minute);
    let width = 3 + decimals as usize;
    format!(
        "{h:02}:{m:02}:{:0width$.prec$}",
        s as f64 / scale,
        prec = decimals as usize
    )
}

#[derive(Serialize)]
struct JsonStep {
    step: String,
    verb: String,
    verb_class: u32,
    nouns: Vec<String>,
    noun_classes: Vec<u32>,
    provenance: &'static str,
}

#[derive(Serialize)]
struct JsonSegment {
    start_secs: f64,
    end_secs: f64,
    steps: Vec<JsonStep>,
}

/// The segments and their steps, with class ids, as JSON.
pub fn steps_json(lesson: &Lesson, vocab: &Vocabulary) -> Result<String, ExportError> {
    let steps = parsed(lesson, vocab)?;
    let segments: Vec<JsonSegment> = lesson
        .segments
        .iter()
        .zip(&steps)
        .map(|(seg, steps)| JsonSegment {
            start_secs: seg.start_secs,
            end_secs: seg.end_secs,
            steps: steps
                .iter()
                .zip(&seg.steps)
                .map(|(s, e)| JsonStep {
                    step: s.to_string(),
                    verb: s.verb.key.clone(),
                    verb_class: s.verb.id,
                    nouns: s.nouns.iter().map(|n| n.name().to_string()).collect(),
                    noun_classes: s.nouns.iter().map(|n| n.id).collect(),
                    provenance: provenance_name(e.provenance),
                })
                .collect(),
        })
        .collect();
    serde_json::to_string_pretty(&serde_json::json!({
        "format": "sous.steps/1",
        "title": lesson.metadata.title,
        "segments": segments,
    }))
    .map_err(ExportError::from)
}

/// Checks that a lesson can be exported: every step must parse.
pub fn check_exportable(
    lesson: &Lesson,
    vocab: &Vocabulary,
    path: &std::path::Path,
) -> Result<(), LessonError> {
    parsed(lesson, vocab)
        .map(|_| ())
        .map_err(|e| LessonError::Invalid {
            path: path.to_path_buf(),
            json_path: String::new(),
            message: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lesson::{Segment, StepEntry};

    #[test]
    fn timestamps_are_written_as_epic_writes_them() {
        assert_eq!(epic_timestamp(0.0), "00:00:00.00");
        assert_eq!(epic_timestamp(3723.456), "01:02:03.46");
        assert_eq!(epic_timestamp(59.999), "00:01:00.00");
        assert_eq!(epic_timestamp_ms(0.56), "00:00:00.560");
        // EPIC's P01_11_0: 0.00 s to 1.89 s at 59.94 fps is frames 1 to 113.
        assert_eq!(epic_start_frame(0.0, 59.94), 1);
        assert_eq!(epic_stop_frame(1.89, 59.94, 1), 113);
        // Segments that meet share no frame: 0-10 s is 1-100 at 10 fps, 10-20 s from 101.
        assert_eq!(epic_stop_frame(10.0, 10.0, 1), 100);
        assert_eq!(epic_start_frame(10.0, 10.0), 101);
        assert_eq!(epic_stop_frame(10.0, 30_000.0 / 1001.0, 1), 299);
        assert_eq!(epic_start_frame(10.0, 30_000.0 / 1001.0), 300);
        // A segment shorter than a frame is one frame.
        assert_eq!(
            epic_stop_frame(1.001, 10.0, epic_start_frame(1.0, 10.0)),
            11
        );
    }

    #[test]
    fn steps_export_with_class_ids() {
        let vocab = Vocabulary::epic100();
        let mut lesson = Lesson::new();
        lesson.segments.push(Segment {
            start_secs: 1.0,
            end_secs: 2.5,
            steps: vec![StepEntry::new(
                "pour milk bowl".into(),
                Provenance::Edited,
                Some("m".into()),
            )],
            caption: None,
            subtitle: None,
        });
        let csv = steps_csv(&lesson, &[], "P01_3", 50.0, &vocab).unwrap();
        let mut lines = csv.lines();
        assert_eq!(
            lines.next().unwrap(),
            "narration_id,participant_id,video_id,narration_timestamp,start_timestamp,stop_timestamp,start_frame,stop_frame,narration,verb,verb_class,noun,noun_class,all_nouns,all_noun_classes,segment,provenance,model,segment_subtitle,caption"
        );
        let row = lines.next().unwrap();
        let milk = vocab.noun("milk").unwrap().id;
        assert!(
            row.starts_with(
                "P01_3_0,P01,P01_3,00:00:01.000,00:00:01.00,00:00:02.50,51,125,pour milk bowl,pour,"
            ),
            "{row}"
        );
        assert!(row.contains(&format!(",milk,{milk},")), "{row}");
        assert!(row.ends_with(",0,edited,m,,"), "{row}");
        let json: serde_json::Value =
            serde_json::from_str(&steps_json(&lesson, &vocab).unwrap()).unwrap();
        assert_eq!(json["segments"][0]["steps"][0]["nouns"][1], "bowl");
        lesson.segments[0].steps[0].step = "pour nothingness".into();
        assert!(
            steps_csv(&lesson, &[], "v1", 50.0, &vocab)
                .unwrap_err()
                .to_string()
                .contains("nothingness")
        );
        assert!(steps_csv(&lesson, &[], "v1", f64::NAN, &vocab).is_err());
    }
}
