//! Exchanging a lesson's segments and steps with other tools: EPIC-style CSV and JSON out,
//! EPIC-KITCHENS and YouCookII annotations in.

use serde::Serialize;

use super::{Lesson, LessonError, Provenance, Segment, StepEntry};
use crate::data::Clip;
use crate::steps::{Step, Vocabulary};

/// The steps of every segment parsed against `vocab`.
fn parsed(lesson: &Lesson, vocab: &Vocabulary) -> Result<Vec<Vec<Step>>, String> {
    lesson
        .segments
        .iter()
        .enumerate()
        .map(|(si, s)| {
            s.steps
                .iter()
                .map(|e| {
                    Step::parse(&e.step, vocab).map_err(|err| format!("segment {}: {err}", si + 1))
                })
                .collect()
        })
        .collect()
}

/// One row per step in the columns of the EPIC-KITCHENS-100 annotations (`narration_id,
/// video_id, start_timestamp, stop_timestamp, narration, verb, verb_class, noun, noun_class,
/// all_nouns, all_noun_classes`) plus `segment` and `provenance`.
pub fn steps_csv(lesson: &Lesson, video_id: &str, vocab: &Vocabulary) -> Result<String, String> {
    let steps = parsed(lesson, vocab)?;
    let mut w = csv::Writer::from_writer(Vec::new());
    let header = [
        "narration_id",
        "video_id",
        "start_timestamp",
        "stop_timestamp",
        "narration",
        "verb",
        "verb_class",
        "noun",
        "noun_class",
        "all_nouns",
        "all_noun_classes",
        "segment",
        "provenance",
    ];
    w.write_record(header).map_err(|e| e.to_string())?;
    let mut n = 0;
    for (si, (segment, steps)) in lesson.segments.iter().zip(&steps).enumerate() {
        for (step, entry) in steps.iter().zip(&segment.steps) {
            let (nouns, classes) = epic_noun_lists(step);
            let first = step.nouns.first();
            w.write_record([
                format!("{video_id}_{n}"),
                video_id.to_string(),
                epic_timestamp(segment.start_secs),
                epic_timestamp(segment.end_secs),
                step.to_string(),
                step.verb.key.clone(),
                step.verb.id.to_string(),
                first.map(|n| n.key.clone()).unwrap_or_default(),
                first.map(|n| n.id.to_string()).unwrap_or_default(),
                nouns,
                classes,
                si.to_string(),
                provenance_name(entry.provenance).to_string(),
            ])
            .map_err(|e| e.to_string())?;
            n += 1;
        }
    }
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    String::from_utf8(bytes).map_err(|e| e.to_string())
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

/// `HH:MM:SS.ss`, as EPIC writes times.
pub fn epic_timestamp(secs: f64) -> String {
    let secs = secs.max(0.0);
    let h = (secs / 3600.0).floor();
    let m = ((secs - h * 3600.0) / 60.0).floor();
    let s = secs - h * 3600.0 - m * 60.0;
    format!("{:02}:{:02}:{:05.2}", h as u64, m as u64, s)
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
pub fn steps_json(lesson: &Lesson, vocab: &Vocabulary) -> Result<String, String> {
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
    .map_err(|e| e.to_string())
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
                        .map(|s| StepEntry {
                            step: s.to_string(),
                            provenance: Provenance::Manual,
                            model: None,
                        })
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

/// The video ids of clips, in first-seen order.
pub fn video_ids(clips: &[Clip]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for c in clips {
        if !out.contains(&c.video_id) {
            out.push(c.video_id.clone());
        }
    }
    out
}

/// Checks that a lesson can be exported: every step must parse.
pub fn check_exportable(
    lesson: &Lesson,
    vocab: &Vocabulary,
    path: &std::path::Path,
) -> Result<(), LessonError> {
    parsed(lesson, vocab)
        .map(|_| ())
        .map_err(|message| LessonError::Invalid {
            path: path.to_path_buf(),
            json_path: String::new(),
            message,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_written_as_epic_writes_them() {
        assert_eq!(epic_timestamp(0.0), "00:00:00.00");
        assert_eq!(epic_timestamp(3723.456), "01:02:03.46");
    }

    #[test]
    fn steps_export_with_class_ids() {
        let vocab = Vocabulary::builtin();
        let mut lesson = Lesson::new();
        lesson.segments.push(Segment {
            start_secs: 1.0,
            end_secs: 2.5,
            steps: vec![StepEntry {
                step: "pour milk bowl".into(),
                provenance: Provenance::Edited,
                model: Some("m".into()),
            }],
            caption: None,
            subtitle: None,
        });
        let csv = steps_csv(&lesson, "v1", &vocab).unwrap();
        let mut lines = csv.lines();
        assert!(lines.next().unwrap().starts_with("narration_id,video_id"));
        let row = lines.next().unwrap();
        let milk = vocab.noun("milk").unwrap().id;
        assert!(row.starts_with("v1_0,v1,00:00:01.00,00:00:02.50,pour milk bowl,pour,"));
        assert!(row.contains(&format!(",milk,{milk},")), "{row}");
        assert!(row.ends_with(",0,edited"));
        let json: serde_json::Value =
            serde_json::from_str(&steps_json(&lesson, &vocab).unwrap()).unwrap();
        assert_eq!(json["segments"][0]["steps"][0]["nouns"][1], "bowl");
        lesson.segments[0].steps[0].step = "pour nothingness".into();
        assert!(
            steps_csv(&lesson, "v1", &vocab)
                .unwrap_err()
                .contains("nothingness")
        );
    }
}
