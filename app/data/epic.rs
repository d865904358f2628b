//! EPIC-KITCHENS-100 action annotations (`EPIC_100_train.csv`, `EPIC_100_validation.csv`)
//! turned into clips of K consecutive steps per video.

use std::collections::BTreeMap;
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::manifest::{Clip, DataError};
use super::spoken::SpokenStyle;
use crate::fsutil::read_text;
use crate::lesson::export::SOUS_COLUMNS;
use crate::steps::py_literal::{parse_int_list, parse_str_list};
use crate::steps::{VocabClass, Vocabulary, WordKind};

/// How annotation rows become clips.
#[derive(Debug, Clone)]
pub struct EpicOptions {
    /// Consecutive steps per clip (the last clip of a video may hold fewer).
    pub clip_steps: usize,
    /// The split written on every clip; by default taken from the file name.
    pub split: Option<String>,
    /// Rows between the starts of consecutive clips: `None` (or `clip_steps`) cuts a video
    /// into consecutive clips; less gives overlapping windows (more training clips) of
    /// `clip_steps` rows, and shorter ones at the end of each video.
    pub stride: Option<usize>,
    /// What to do with rows that name a class the vocabulary lacks.
    pub unknown: UnknownClasses,
    /// How a clip's narrations become its subtitle.
    pub subtitles: ClipText,
}

/// How a clip's narrations become its subtitle.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum ClipText {
    /// The narrations joined by `, ` (one step a comma-separated part).
    #[default]
    Narrations,
    /// Said as one run of speech in a spoken style; each clip's words come from `seed` and
    /// the clip's id, so a clip reads the same whatever else is in the file.
    Spoken { style: SpokenStyle, seed: u64 },
}

impl ClipText {
    /// The subtitle of a clip of these narrations.
    pub fn text(&self, clip_id: &str, narrations: &[&str]) -> String {
        match self {
            ClipText::Narrations => narrations.join(", "),
            ClipText::Spoken { style, seed } => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ fnv1a(clip_id.as_bytes()));
                style.speak(narrations, &mut rng)
            }
        }
    }
}

/// FNV-1a, a stable hash of a clip id (std's hasher may change between releases).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Rows that name a class the vocabulary lacks (a smaller vocabulary than EPIC-100's, such
/// as the built-in one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UnknownClasses {
    /// The file is refused, with the line and the column.
    #[default]
    Refuse,
    /// Those rows are left out.
    Skip,
}

/// One annotation row, checked against the vocabulary.
#[derive(Debug, Clone, PartialEq)]
pub struct EpicRow {
    /// The row's line in the file (1 is the header).
    pub line: u64,
    pub narration_id: String,
    pub video_id: String,
    pub start_frame: u64,
    pub stop_frame: u64,
    pub start_secs: f64,
    pub stop_secs: f64,
    pub narration: String,
    /// The step in class keys: `put plate top`.
    pub action: String,
    /// sous's own columns, present in its exports (`sous lesson export --format epic-csv`)
    /// and absent from EPIC's files.
    pub sous: Option<SousColumns>,
}

/// The columns sous writes after EPIC's, so that an export imports back to the same lesson.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SousColumns {
    /// The index of the lesson segment the step belongs to.
    pub segment: usize,
    /// `manual`, `generated` or `edited` (empty: manual).
    pub provenance: String,
    /// The model that generated the step.
    pub model: Option<String>,
    /// The segment's own subtitle text.
    pub subtitle: Option<String>,
    pub caption: Option<String>,
}

impl EpicOptions {
    /// One clip a row: every annotated action on its own, with its own narration.
    pub fn one_step() -> Self {
        Self {
            clip_steps: 1,
            split: None,
            stride: None,
            unknown: UnknownClasses::Refuse,
            subtitles: ClipText::Narrations,
        }
    }
}

/// Parses `HH:MM:SS.ff` (EPIC timestamps) into seconds.
fn parse_epic_time(text: &str) -> Result<f64, String> {
    let parts: Vec<&str> = text.trim().split(':').collect();
    let bad = || {
        format!(
            "bad timestamp '{}' (expected HH:MM:SS.ff)",
            crate::fsutil::excerpt(text)
        )
    };
    let [h, m, s] = parts.as_slice() else {
        return Err(bad());
    };
    let h: u64 = h.parse().map_err(|_| bad())?;
    let m: u64 = m.parse().map_err(|_| bad())?;
    let s: f64 = s.parse().map_err(|_| bad())?;
    if m >= 60 || !(0.0..60.0).contains(&s) || h > crate::limits::TIMESTAMP_HOURS {
        return Err(bad());
    }
    Ok((h * 3600 + m * 60) as f64 + s)
}

fn split_from_file_name(path: &Path) -> Option<String> {
    let name = path.file_name()?.to_string_lossy().to_lowercase();
    ["train", "validation", "test"]
        .into_iter()
        .find(|s| name.contains(s))
        .map(str::to_string)
}

/// Reads the rows of an EPIC-100 annotation CSV (columns found by name, in any order):
/// class ids must be in `vocab` (or, with [`UnknownClasses::Skip`], such rows are left out), and a row's
/// `verb`, `noun` and `all_nouns` words must not name another class than its ids. Every error
/// names the file, the line and the column.
pub fn read_epic_rows(
    path: &Path,
    vocab: &Vocabulary,
    unknown: UnknownClasses,
) -> Result<Vec<EpicRow>, DataError> {
    let known_only = unknown == UnknownClasses::Skip;
    let text = read_text(path, crate::limits::ANNOTATIONS)?;
    let mut reader = csv::ReaderBuilder::new().from_reader(text.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| DataError::line(path, 1, e.to_string()))?
        .clone();
    let find = |name: &str| headers.iter().position(|h| h.trim() == name);
    let column = |name: &str| {
        find(name).ok_or_else(|| {
            DataError::line(
                path,
                1,
                format!(
                    "missing column '{name}' (is this an EPIC-100 annotation CSV? it needs video_id, start_timestamp, stop_timestamp, start_frame, stop_frame, narration, verb_class and all_noun_classes)"
                ),
            )
        })
    };
    let video_col = column("video_id")?;
    let start_ts_col = column("start_timestamp")?;
    let stop_ts_col = column("stop_timestamp")?;
    let start_frame_col = column("start_frame")?;
    let stop_frame_col = column("stop_frame")?;
    let narration_col = column("narration")?;
    let verb_col = column("verb_class")?;
    let nouns_col = column("all_noun_classes")?;
    let (id_col, verb_word_col, noun_word_col, noun_class_col, noun_words_col) = (
        find("narration_id"),
        find("verb"),
        find("noun"),
        find("noun_class"),
        find("all_nouns"),
    );
    let sous_cols = SOUS_COLUMNS.map(find);

    let mut rows = Vec::new();
    let mut unknown = 0usize;
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            DataError::line(path, line, e.to_string())
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let field = |col: usize| record.get(col).unwrap_or("").trim();
        let err = |m: String| DataError::line(path, line, m);
        let number = |col: usize, name: &str| -> Result<u64, DataError> {
            field(col).parse().map_err(|_| {
                err(format!(
                    "{name} '{}' is not a whole number",
                    crate::fsutil::excerpt(field(col))
                ))
            })
        };
        let video_id = field(video_col).to_string();
        if video_id.is_empty() {
            return Err(err("video_id is empty".into()));
        }
        let start_frame = number(start_frame_col, "start_frame")?;
        let stop_frame = number(stop_frame_col, "stop_frame")?;
        if stop_frame < start_frame {
            return Err(err(format!(
                "stop_frame {stop_frame} is before start_frame {start_frame}"
            )));
        }
        let start_secs = parse_epic_time(field(start_ts_col))
            .map_err(|m| err(format!("start_timestamp: {m}")))?;
        let stop_secs =
            parse_epic_time(field(stop_ts_col)).map_err(|m| err(format!("stop_timestamp: {m}")))?;
        let verb_id: u32 = field(verb_col).parse().map_err(|_| {
            err(format!(
                "verb_class '{}' is not a class id",
                crate::fsutil::excerpt(field(verb_col))
            ))
        })?;
        let noun_ids =
            parse_int_list(field(nouns_col)).map_err(|m| err(format!("all_noun_classes: {m}")))?;
        if noun_ids.is_empty() {
            return Err(err("all_noun_classes is empty".into()));
        }
        let Some(verb) = vocab.verbs().by_id(verb_id) else {
            if known_only {
                unknown += 1;
                continue;
            }
            return Err(err(format!(
                "verb_class {verb_id} is not a verb class of the vocabulary ({}, ids 0 to {})",
                vocab.source(),
                vocab.verbs().len().saturating_sub(1)
            )));
        };
        if let Some(col) = verb_word_col {
            check_word(vocab, WordKind::Verb, field(col), verb)
                .map_err(|m| err(format!("verb: {m}")))?;
        }
        let mut nouns = Vec::with_capacity(noun_ids.len());
        let mut known = true;
        for id in &noun_ids {
            match u32::try_from(*id)
                .ok()
                .and_then(|id| vocab.nouns().by_id(id))
            {
                Some(noun) => nouns.push(noun),
                None if known_only => known = false,
                None => {
                    return Err(err(format!(
                        "all_noun_classes: {id} is not a noun class of the vocabulary ({}, ids 0 to {})",
                        vocab.source(),
                        vocab.nouns().len().saturating_sub(1)
                    )));
                }
            }
        }
        if !known {
            unknown += 1;
            continue;
        }
        if let Some(col) = noun_class_col.filter(|&c| !field(c).is_empty()) {
            let first = noun_ids[0].to_string();
            if field(col) != first {
                return Err(err(format!(
                    "noun_class {} is not the first of all_noun_classes ({first})",
                    field(col)
                )));
            }
        }
        if let Some(col) = noun_word_col {
            check_word(vocab, WordKind::Noun, field(col), nouns[0])
                .map_err(|m| err(format!("noun: {m}")))?;
        }
        if let Some(col) = noun_words_col.filter(|&c| !field(c).is_empty()) {
            let words = parse_str_list(field(col)).map_err(|m| err(format!("all_nouns: {m}")))?;
            if words.len() != nouns.len() {
                return Err(err(format!(
                    "all_nouns has {} nouns but all_noun_classes {}",
                    words.len(),
                    nouns.len()
                )));
            }
            for (word, class) in words.iter().zip(&nouns) {
                check_word(vocab, WordKind::Noun, word, class)
                    .map_err(|m| err(format!("all_nouns: {m}")))?;
            }
        }
        let mut action = verb.key.clone();
        for noun in &nouns {
            action.push(' ');
            action.push_str(&noun.key);
        }
        let sous = match sous_cols[0] {
            Some(col) => {
                let text = |i: usize| {
                    sous_cols[i]
                        .map(field)
                        .filter(|t| !t.is_empty())
                        .map(str::to_string)
                };
                let segment = field(col).parse::<usize>().map_err(|_| {
                    err(format!(
                        "segment '{}' is not a whole number",
                        crate::fsutil::excerpt(field(col))
                    ))
                })?;
                let provenance = text(1).unwrap_or_default();
                if !["", "manual", "generated", "edited"].contains(&provenance.as_str()) {
                    return Err(err(format!(
                        "provenance '{provenance}' is not manual, generated or edited"
                    )));
                }
                Some(SousColumns {
                    segment,
                    provenance,
                    model: text(2),
                    subtitle: text(3),
                    caption: text(4),
                })
            }
            None => None,
        };
        rows.push(EpicRow {
            line,
            narration_id: id_col.map(field).unwrap_or_default().to_string(),
            video_id,
            start_frame,
            stop_frame,
            start_secs,
            stop_secs,
            narration: field(narration_col).to_string(),
            action,
            sous,
        });
    }
    if unknown > 0 {
        tracing::info!(
            file = %path.display(),
            rows = unknown,
            "left out rows naming classes the vocabulary lacks"
        );
    }
    Ok(rows)
}

/// Checks that the word a row writes for a class (`put-down` for verb class 1, `put`) does not
/// name another class. A word that names no class at all is left to the id (EPIC has one such
/// row in 30,785: `bring-into`, class 89).
fn check_word(
    vocab: &Vocabulary,
    kind: WordKind,
    word: &str,
    class: &VocabClass,
) -> Result<(), String> {
    let lower = word.trim().to_lowercase();
    if lower.is_empty()
        || class.key.to_lowercase() == lower
        || class.instances.iter().any(|i| i.to_lowercase() == lower)
    {
        return Ok(());
    }
    match vocab.classes(kind).find(&lower) {
        Some(other) => Err(format!(
            "'{word}' is the {kind} class {} ({}), but the row's class id is {} ({})",
            other.class.id, other.class.key, class.id, class.key
        )),
        None => Ok(()),
    }
}

/// Reads an EPIC-100 annotation CSV (15 columns) and returns clips of `clip_steps` steps.
/// Rows are ordered by start frame within each video (narration ids do not sort in time).
pub fn epic_clips(
    path: &Path,
    vocab: &Vocabulary,
    options: &EpicOptions,
) -> Result<Vec<Clip>, DataError> {
    if options.clip_steps == 0 {
        return Err(DataError::Invalid {
            path: path.to_path_buf(),
            message: "clip steps must be at least 1".into(),
        });
    }
    let mut videos: BTreeMap<String, Vec<EpicRow>> = BTreeMap::new();
    for row in read_epic_rows(path, vocab, options.unknown)? {
        videos.entry(row.video_id.clone()).or_default().push(row);
    }
    let split = options.split.clone().or_else(|| split_from_file_name(path));
    let mut clips = Vec::new();
    for (video_id, mut rows) in videos {
        rows.sort_by_key(|r| (r.start_frame, r.stop_frame, r.line));
        let k = options.clip_steps;
        let stride = options.stride.unwrap_or(k).max(1);
        // With overlapping windows, the last ones of a video are shorter: a model trained on
        // them also learns clips of fewer steps (a video's last clip, a short segment).
        for (n, start) in (0..rows.len()).step_by(stride).enumerate() {
            let chunk = &rows[start..(start + k).min(rows.len())];
            let start_secs = chunk
                .iter()
                .map(|r| r.start_secs)
                .fold(f64::INFINITY, f64::min);
            let end_secs = chunk.iter().map(|r| r.stop_secs).fold(0.0, f64::max);
            let id = format!("{video_id}_c{n:04}");
            let narrations: Vec<&str> = chunk.iter().map(|r| r.narration.as_str()).collect();
            let actions: Vec<&str> = chunk.iter().map(|r| r.action.as_str()).collect();
            clips.push(Clip {
                subtitle: Some(options.subtitles.text(&id, &narrations)),
                actions: Some(actions.join(", ")),
                id,
                video_id: video_id.clone(),
                start_secs,
                end_secs: end_secs.max(start_secs),
                features: None,
                caption: None,
                split: split.clone(),
                domain: "epic".into(),
            });
        }
    }
    Ok(clips)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "narration_id,participant_id,video_id,narration_timestamp,start_timestamp,stop_timestamp,start_frame,stop_frame,narration,verb,verb_class,noun,noun_class,all_nouns,all_noun_classes\n";

    fn write(dir: &Path, rows: &str) -> std::path::PathBuf {
        let path = dir.join("EPIC_100_validation.csv");
        std::fs::write(&path, format!("{HEADER}{rows}")).unwrap();
        path
    }

    #[test]
    fn sorts_by_start_frame_and_chunks_per_video() {
        let dir = tempfile::tempdir().unwrap();
        // P01_1_10 sorts before P01_1_2 by id but comes later in time.
        let rows = "P01_1_10,P01,P01_1,00:00:09.00,00:00:09.00,00:00:10.00,540,600,wash plate,wash,2,plate,2,['plate'],[2]\n\
                    P01_1_2,P01,P01_1,00:00:01.00,00:00:01.00,00:00:02.00,60,120,pick up plate,pick-up,0,plate,2,['plate'],[2]\n\
                    P01_1_3,P01,P01_1,00:00:03.00,00:00:03.00,00:00:04.50,180,270,pour milk in bowl,pour,9,milk,64,\"['milk', 'bowl']\",\"[64, 7]\"\n\
                    P02_1_0,P02,P02_1,00:00:00.50,00:00:00.50,00:00:01.00,30,60,open tap,open,3,tap,0,['tap'],[0]\n";
        let path = write(dir.path(), rows);
        let clips = epic_clips(
            &path,
            &Vocabulary::epic100(),
            &EpicOptions {
                clip_steps: 2,
                split: None,
                stride: None,
                unknown: UnknownClasses::Refuse,
                subtitles: ClipText::Narrations,
            },
        )
        .unwrap();
        assert_eq!(clips.len(), 3);
        assert_eq!(clips[0].id, "P01_1_c0000");
        assert_eq!(
            clips[0].actions.as_deref(),
            Some("take plate, pour milk bowl")
        );
        assert_eq!(
            clips[0].subtitle.as_deref(),
            Some("pick up plate, pour milk in bowl")
        );
        assert_eq!((clips[0].start_secs, clips[0].end_secs), (1.0, 4.5));
        assert_eq!(clips[1].actions.as_deref(), Some("wash plate"));
        assert_eq!(clips[2].video_id, "P02_1");
        assert_eq!(clips[2].split.as_deref(), Some("validation"));
    }

    #[test]
    fn bad_rows_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let good = "P01_1_2,P01,P01_1,00:00:01.00,00:00:01.00,00:00:02.00,60,120,take plate,take,0,plate,2,['plate'],[2]\n";
        let cases = [
            (good.replace("60,120", "x,120"), "line 3: start_frame 'x'"),
            (
                good.replace(",0,plate", ",500,plate"),
                "line 3: verb_class 500 is not a verb class of the vocabulary",
            ),
            (good.replace("[2]\n", "[2\n"), "line 3: all_noun_classes"),
            (
                good.replace("[2]\n", "[999]\n"),
                "line 3: all_noun_classes: 999 is not a noun class",
            ),
            (
                good.replace("00:00:01.00,00:00:02", "00:00:01.00,00:0x:02"),
                "line 3: stop_timestamp",
            ),
            (
                good.replace("60,120", "160,120"),
                "line 3: stop_frame 120 is before",
            ),
            (good.replace(",['plate'],[2]", ""), "line 3"),
        ];
        for (row, expected) in cases {
            let path = write(dir.path(), &format!("{good}{row}"));
            let err = epic_clips(
                &path,
                &Vocabulary::epic100(),
                &EpicOptions {
                    clip_steps: 5,
                    split: None,
                    stride: None,
                    unknown: UnknownClasses::Refuse,
                    subtitles: ClipText::Narrations,
                },
            )
            .unwrap_err()
            .to_string();
            assert!(
                err.contains("EPIC_100_validation.csv") && err.contains(expected),
                "{err} should contain {expected}"
            );
        }
        let path = dir.path().join("test.csv");
        std::fs::write(&path, "narration_id,video_id\nx,y\n").unwrap();
        let err = epic_clips(
            &path,
            &Vocabulary::epic100(),
            &EpicOptions {
                clip_steps: 5,
                split: None,
                stride: None,
                unknown: UnknownClasses::Refuse,
                subtitles: ClipText::Narrations,
            },
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("missing column 'start_timestamp'"),
            "{err}"
        );
    }

    #[test]
    fn overlapping_windows_start_every_stride_rows() {
        let dir = tempfile::tempdir().unwrap();
        let mut rows = String::new();
        for i in 0..5 {
            rows.push_str(&format!(
                "P01_1_{i},P01,P01_1,00:00:0{i}.00,00:00:0{i}.00,00:00:0{i}.50,{s},{e},take plate,take,0,plate,2,['plate'],[2]\n",
                s = i * 60 + 1,
                e = i * 60 + 30
            ));
        }
        let path = write(dir.path(), &rows);
        let clips = |stride| {
            epic_clips(
                &path,
                &Vocabulary::epic100(),
                &EpicOptions {
                    clip_steps: 3,
                    split: None,
                    stride,
                    unknown: UnknownClasses::Refuse,
                    subtitles: ClipText::Narrations,
                },
            )
            .unwrap()
        };
        let steps = |c: &Clip| c.actions.as_deref().unwrap().split(", ").count();
        let chunks = clips(None);
        assert_eq!(chunks.iter().map(steps).collect::<Vec<_>>(), [3, 2]);
        let windows = clips(Some(1));
        assert_eq!(
            windows.iter().map(steps).collect::<Vec<_>>(),
            [3, 3, 3, 2, 1]
        );
        assert_eq!(windows[1].start_secs, 1.0);
    }

    #[test]
    fn known_only_leaves_out_rows_with_classes_the_vocabulary_lacks() {
        let dir = tempfile::tempdir().unwrap();
        let rows = "P01_1_1,P01,P01_1,00:00:01.00,00:00:01.00,00:00:02.00,60,120,take plate,take,0,plate,2,['plate'],[2]\n\
                    P01_1_2,P01,P01_1,00:00:03.00,00:00:03.00,00:00:04.00,180,240,scoop pulp,scoop,500,pulp,2,['pulp'],[2]\n\
                    P01_1_3,P01,P01_1,00:00:05.00,00:00:05.00,00:00:06.00,300,360,wash plate and grater,wash,2,plate,2,\"['plate', 'grater']\",\"[2, 999]\"\n\
                    P01_1_4,P01,P01_1,00:00:07.00,00:00:07.00,00:00:08.00,420,480,wash plate,wash,2,plate,2,['plate'],[2]\n";
        let path = write(dir.path(), rows);
        let options = |unknown| EpicOptions {
            clip_steps: 5,
            split: None,
            stride: None,
            unknown,
            subtitles: ClipText::Narrations,
        };
        let vocab = Vocabulary::epic100();
        let err = epic_clips(&path, &vocab, &options(UnknownClasses::Refuse)).unwrap_err();
        assert!(err.to_string().contains("line 3: verb_class 500"), "{err}");
        let clips = epic_clips(&path, &vocab, &options(UnknownClasses::Skip)).unwrap();
        assert_eq!(clips.len(), 1);
        assert_eq!(clips[0].actions.as_deref(), Some("take plate, wash plate"));
        assert_eq!(clips[0].subtitle.as_deref(), Some("take plate, wash plate"));
    }
}
