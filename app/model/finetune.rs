//! Fine-tuning a model on a demonstrator's corrections: the segments whose steps a person
//! wrote or edited become training clips, a seeded part of them is held out, and the old and
//! the new model are scored on that part.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::Example;
use super::lesson_gen::{GenerateError, extract_lesson_features, has_person_steps, model_example};
use super::train::{LrSchedule, Mode, TrainControl, TrainError, TrainOptions, evaluate, train};
use super::vocab::{ActionVocab, UNK};
use super::{DecodeOptions, Model, checkpoint};
use crate::fsutil::{AtomicOptions, write_atomic};
use crate::lesson::LoadedLesson;
use crate::media::subtitles::SubtitleTrack;
use crate::metrics::{Meteor, Scores};
use crate::steps::{Vocabulary, format_class_steps};

/// The file beside a fine-tuned model with its scores.
pub const SCORES_FILE: &str = "scores.json";

/// The corrections of some lessons as training clips.
#[derive(Debug, Clone, Default)]
pub struct Corrections {
    pub examples: Vec<Example>,
    /// Lessons that gave at least one clip.
    pub lessons: usize,
    /// Corrected segments left out, with why (a class the model lacks).
    pub skipped: Vec<String>,
}

/// The segments of `lessons` (each with its cues as edited, if any) whose steps a person
/// wrote or edited, as clips for `model`: its streams of the lesson's media, the subtitle,
/// the steps and the caption. A lesson that cannot be read that way (a missing video, a step
/// that no longer parses) is left out, with why, in `skipped`.
pub fn correction_examples(
    lessons: &[(LoadedLesson, Option<SubtitleTrack>)],
    model: &Model,
    vocab: &Vocabulary,
) -> Result<Corrections, GenerateError> {
    let mut out = Corrections::default();
    for (lesson, cues) in lessons {
        let corrected: Vec<usize> = lesson
            .lesson
            .segments
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.steps.is_empty() && has_person_steps(&s.steps))
            .map(|(i, _)| i)
            .collect();
        if corrected.is_empty() {
            continue;
        }
        let read = || -> Result<_, GenerateError> {
            let steps = lesson.check_steps(vocab)?;
            let subtitles = match cues {
                Some(track) => lesson.segment_subtitles_from(Some(track)),
                None => lesson.segment_subtitles()?,
            };
            let features = extract_lesson_features(lesson, model, &subtitles)?;
            Ok((steps, subtitles, features))
        };
        let (steps, subtitles, features) = match read() {
            Ok(r) => r,
            Err(e) => {
                out.skipped.push(e.to_string());
                continue;
            }
        };
        let name = lesson.name();
        let before = out.examples.len();
        for i in corrected {
            let text = format_class_steps(&steps[i]);
            let tokens = model.vocab.actions.encode_text(&text, vocab).map_err(|e| {
                GenerateError(format!("{}: segment {}: {e}", lesson.path.display(), i + 1))
            })?;
            if tokens.contains(&UNK) {
                out.skipped.push(format!(
                    "{} segment {}: '{text}' uses a class the model does not know",
                    name,
                    i + 1
                ));
                continue;
            }
            let mut e = model_example(
                model,
                format!("{name}_s{i:03}"),
                subtitles.get(i).cloned().flatten(),
                features.get(i),
            );
            e.actions = Some(tokens);
            e.action_text = Some(ActionVocab::normalise(&text, vocab).map_err(|e| {
                GenerateError(format!("{}: segment {}: {e}", lesson.path.display(), i + 1))
            })?);
            e.caption = lesson.lesson.segments[i]
                .caption
                .clone()
                .filter(|c| !c.trim().is_empty());
            out.examples.push(e);
        }
        if out.examples.len() > before {
            out.lessons += 1;
        }
    }
    Ok(out)
}

/// Splits the clips into training and held-out ones (a quarter, at least one), by seed.
pub fn hold_out(mut examples: Vec<Example>, seed: u64) -> (Vec<Example>, Vec<Example>) {
    examples.sort_by(|a, b| a.id.cmp(&b.id));
    examples.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let held = (examples.len() as f64 * 0.25).round().max(1.0) as usize;
    let train = examples.split_off(held.min(examples.len()));
    (train, examples)
}

/// How to fine-tune.
#[derive(Debug, Clone)]
pub struct FineTuneOptions {
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub seed: u64,
    /// The folder the new model is written to.
    pub out: PathBuf,
    pub control: Option<TrainControl>,
}

impl FineTuneOptions {
    /// The studio's settings: a few epochs at a small learning rate.
    pub fn studio(out: PathBuf) -> Self {
        Self {
            epochs: 10,
            batch_size: 4,
            lr: 3e-4,
            seed: 1,
            out,
            control: None,
        }
    }
}

/// The old and the new model's scores on the held-out corrections (`scores.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FineTuneReport {
    pub format: String,
    /// The model that was fine-tuned.
    pub base: PathBuf,
    pub base_id: String,
    pub id: String,
    pub train_clips: usize,
    pub held_out_clips: usize,
    pub epochs: usize,
    pub old: Scores,
    pub new: Scores,
}

impl FineTuneReport {
    /// Whether the new model scores better (METEOR on the held-out corrections).
    pub fn improved(&self) -> bool {
        self.new.meteor > self.old.meteor
    }
}

/// Fine-tunes `model` (loaded from `base`) on `corrections` (multi-task, starting from its
/// weights), scores the old and the new model on the held-out part and writes the new model
/// with `scores.json` to `opts.out`.
pub fn fine_tune(
    base: &Path,
    mut model: Model,
    corrections: Vec<Example>,
    vocab: &Vocabulary,
    opts: &FineTuneOptions,
) -> Result<FineTuneReport, TrainError> {
    if corrections.len() < 2 {
        return Err(TrainError::Data(format!(
            "fine-tuning needs at least 2 corrected segments (one is held out to score the models); there are {}",
            corrections.len()
        )));
    }
    let device = model.device().clone();
    let (train_set, held_out) = hold_out(corrections, opts.seed);
    let meteor = Meteor::english();
    let decode = DecodeOptions::default();
    let none = HashSet::new();
    let (old, _) = evaluate(&model, &held_out, &none, &decode, &meteor)?;
    let base_id = model.id.clone();
    model.id = if base_id.ends_with("+corrections") {
        base_id.clone()
    } else {
        format!("{base_id}+corrections")
    };
    train(
        &mut model,
        &train_set,
        None,
        &TrainOptions {
            mode: Mode::Multitask,
            epochs: opts.epochs,
            batch_size: opts.batch_size,
            lr: opts.lr,
            schedule: LrSchedule::CONSTANT,
            seed: opts.seed,
            drop: HashSet::new(),
            out: opts.out.clone(),
            progress: false,
            control: opts.control.clone(),
        },
    )?;
    let tuned = checkpoint::load_for(&opts.out, &device, vocab)?;
    let (new, _) = evaluate(&tuned, &held_out, &none, &decode, &meteor)?;
    let report = FineTuneReport {
        format: "sous.finetune/1".into(),
        base: std::path::absolute(base).unwrap_or_else(|_| base.to_path_buf()),
        base_id,
        id: tuned.id.clone(),
        train_clips: train_set.len(),
        held_out_clips: held_out.len(),
        epochs: opts.epochs,
        old,
        new,
    };
    let json = serde_json::to_string_pretty(&report)
        .map_err(|e| TrainError::Data(format!("cannot write the scores: {e}")))?;
    write_atomic(
        &opts.out.join(SCORES_FILE),
        json.as_bytes(),
        AtomicOptions::default(),
    )?;
    Ok(report)
}

/// What the status bar says about a model folder: its id and a score, from `scores.json`
/// (a fine-tuned model) or `card.json` (the bundled model).
pub fn model_summary(dir: &Path) -> Option<String> {
    if let Ok(text) = crate::fsutil::read_text(&dir.join(SCORES_FILE), crate::limits::CONFIG)
        && let Ok(r) = serde_json::from_str::<FineTuneReport>(&text)
    {
        return Some(format!(
            "{}: METEOR {:.3} on {} held-out corrections (was {:.3})",
            r.id, r.new.meteor, r.held_out_clips, r.old.meteor
        ));
    }
    let text = crate::fsutil::read_text(&dir.join("card.json"), crate::limits::CONFIG).ok()?;
    let card: serde_json::Value = serde_json::from_str(&text).ok()?;
    let id = card.get("id")?.as_str()?.to_string();
    let meteor = card
        .get("tests")
        .and_then(|s| s.as_array())
        .and_then(|rows| rows.first())
        .and_then(|r| {
            Some((
                r.get("name")?.as_str()?.to_string(),
                r.get("scores")?.get("meteor")?.as_f64()?,
            ))
        });
    Some(match meteor {
        Some((set, m)) => format!("{id}: METEOR {m:.3} ({set})"),
        None => id,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lesson::Provenance;

    fn example(id: &str) -> Example {
        Example {
            id: id.into(),
            visual: None,
            audio: None,
            text_vectors: None,
            subtitle: None,
            actions: None,
            action_text: None,
            caption: None,
        }
    }

    #[test]
    fn a_seeded_quarter_is_held_out() {
        let ids: Vec<Example> = (0..8).map(|i| example(&format!("c{i}"))).collect();
        let (train, held) = hold_out(ids.clone(), 1);
        assert_eq!((train.len(), held.len()), (6, 2));
        assert!(held.iter().all(|h| train.iter().all(|t| t.id != h.id)));
        // The same clips in another order give the same split.
        let mut reversed = ids.clone();
        reversed.reverse();
        let (_, again) = hold_out(reversed, 1);
        assert_eq!(
            held.iter().map(|e| &e.id).collect::<Vec<_>>(),
            again.iter().map(|e| &e.id).collect::<Vec<_>>()
        );
        let (train, held) = hold_out(ids[..3].to_vec(), 1);
        assert_eq!((train.len(), held.len()), (2, 1));
    }

    #[test]
    fn only_segments_a_person_corrected_become_clips() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let vocab = Vocabulary::epic100();
        let model = checkpoint::load_for(
            &root.join("models/default"),
            &candle_core::Device::Cpu,
            &vocab,
        )
        .unwrap();
        let mut lesson = LoadedLesson::load(&root.join("tests/data/lessons/cereal")).unwrap();
        for e in &mut lesson.lesson.segments[1].steps {
            e.provenance = Provenance::Generated;
            e.model = Some("sous-tiny".into());
        }
        let c = correction_examples(&[(lesson, None)], &model, &vocab).unwrap();
        assert_eq!(c.lessons, 1);
        let ids: Vec<&str> = c.examples.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["cereal_s000", "cereal_s002"]);
        assert_eq!(
            c.examples[0].action_text.as_deref(),
            Some("take bowl, put bowl top")
        );
        assert!(
            c.examples[0]
                .subtitle
                .as_deref()
                .unwrap()
                .starts_with("First, take a bowl")
        );
        assert_eq!(
            c.examples[0].caption.as_deref(),
            Some("take a bowl and put it on the table")
        );
        // Too few corrections to hold one out is a clear error.
        let one = vec![c.examples[0].clone()];
        let dir = tempfile::tempdir().unwrap();
        let e = fine_tune(
            &root.join("models/default"),
            model,
            one,
            &vocab,
            &FineTuneOptions::studio(dir.path().join("out")),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("at least 2 corrected segments"), "{e}");
    }

    #[test]
    fn the_status_bar_reads_the_bundled_models_card() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = root.join("models/default");
        let s = model_summary(&dir).unwrap();
        let card: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("card.json")).unwrap()).unwrap();
        let meteor = card["tests"][0]["scores"]["meteor"].as_f64().unwrap();
        assert!(
            s.starts_with(&format!("sous-default: METEOR {meteor:.3}"))
                && s.contains("kitchen-bench in-house"),
            "{s}"
        );
        assert_eq!(model_summary(Path::new("/nonexistent")), None);
    }
}
