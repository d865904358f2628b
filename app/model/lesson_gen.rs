//! Generating a lesson's steps with a model: the features of its segments, task knowledge
//! from its scene, and one decode per segment. Used by `sous generate` and the studio.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::data::{Example, batch_inputs, check_widths};
use super::vocab::ActionVocab;
use super::{DecodeOptions, Model};
use crate::features::npy::Matrix;
use crate::features::text::{HASH_DIM, HashEmbedder, TextEmbedder};
use crate::features::{DEFAULT_RATE_HZ, Extractor, LoadedFeatures, SegmentSpec, segment_features};
use crate::lesson::{LoadedLesson, Provenance, StepEntry};
use crate::steps::{Step, Vocabulary, parse_steps};

/// Why steps could not be generated. Each message names the file it is about.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct GenerateError(pub String);

impl GenerateError {
    fn at(path: &Path, message: impl std::fmt::Display) -> Self {
        Self(format!("{}: {message}", path.display()))
    }
}

macro_rules! from_error {
    ($($t:ty),*) => {$(
        impl From<$t> for GenerateError {
            fn from(e: $t) -> Self {
                Self(e.to_string())
            }
        }
    )*};
}
from_error!(
    crate::lesson::LessonError,
    crate::features::FeatureError,
    crate::model::data::ExampleError,
    crate::scene::SceneError,
    crate::fsutil::FileError,
    crate::steps::StepError,
    candle_core::Error
);

/// The segments of a lesson with their subtitle texts (`LoadedLesson::segment_subtitles`).
pub fn segment_specs(lesson: &LoadedLesson, subtitles: &[Option<String>]) -> Vec<SegmentSpec> {
    lesson
        .lesson
        .segments
        .iter()
        .zip(subtitles)
        .map(|(s, subtitle)| SegmentSpec {
            start_secs: s.start_secs,
            end_secs: s.end_secs,
            subtitle: subtitle.clone(),
        })
        .collect()
}

/// The per-segment features of a lesson for `model`, extracted now from its video (or audio)
/// with the built-in extractors. Empty when the model reads subtitles alone and the lesson
/// has no media. `subtitles` are the segments' texts (`LoadedLesson::segment_subtitles`).
pub fn extract_lesson_features(
    lesson: &LoadedLesson,
    model: &Model,
    subtitles: &[Option<String>],
) -> Result<Vec<LoadedFeatures>, GenerateError> {
    extract_stream_features(lesson, model, subtitles, Streams::All)
}

/// Which of a lesson's streams generating reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Streams {
    /// Every stream the model was trained on: video, audio and subtitles.
    #[default]
    All,
    /// The paper's no-camera path: speech alone, i.e. the audio (the teacher's recording,
    /// else the video's sound) and the subtitles; the video's pictures are left out.
    Speech,
}

/// [`extract_lesson_features`] for the chosen streams.
pub fn extract_stream_features(
    lesson: &LoadedLesson,
    model: &Model,
    subtitles: &[Option<String>],
    streams: Streams,
) -> Result<Vec<LoadedFeatures>, GenerateError> {
    let (first, second) = match streams {
        Streams::All => (&lesson.lesson.video, &lesson.lesson.audio),
        Streams::Speech => (&lesson.lesson.audio, &lesson.lesson.video),
    };
    let source = first.as_ref().or(second.as_ref());
    if source.is_none() && model.config.text_in.is_none() {
        return Ok(Vec::new());
    }
    let Some(source) = source else {
        return Err(GenerateError::at(
            &lesson.path,
            "the lesson has no video or audio for the model's streams; extract features with `sous features extract --lesson`",
        ));
    };
    let extractor = Extractor::new(
        DEFAULT_RATE_HZ,
        TextEmbedder::Hash(HashEmbedder { dim: HASH_DIM }),
    );
    let path = lesson.resolve(source);
    let f = if streams == Streams::All && lesson.lesson.video.is_some() {
        extractor.video(&path)?
    } else {
        extractor.audio_file(&path)?
    };
    Ok(segment_features(
        &f,
        &extractor,
        &segment_specs(lesson, subtitles),
    ))
}

/// The model's noun ids of the objects named by a scene (`.json`) or a noun list (commas or
/// lines): decoding may only use these nouns.
pub fn task_knowledge(
    path: &Path,
    vocab: &Vocabulary,
    actions: &ActionVocab,
) -> Result<HashSet<usize>, GenerateError> {
    let classes: Vec<String> = if path.extension().is_some_and(|e| e == "json") {
        let scene = crate::scene::Scene::load(path, vocab)?;
        scene.objects.iter().map(|o| o.class.clone()).collect()
    } else {
        let text = crate::fsutil::read_text(path, crate::limits::SCENE)?;
        let mut out = Vec::new();
        for (i, word) in text
            .split([',', '\n'])
            .map(str::trim)
            .filter(|w| !w.is_empty())
            .enumerate()
        {
            let class = vocab
                .noun(word)
                .map_err(|e| GenerateError::at(path, format!("noun {}: {e}", i + 1)))?;
            out.push(class.key.clone());
        }
        out
    };
    let allowed: HashSet<usize> = classes
        .iter()
        .filter_map(|c| actions.nouns.iter().position(|n| n == c))
        .collect();
    if allowed.is_empty() {
        return Err(GenerateError::at(
            path,
            "names no noun of the model's vocabulary",
        ));
    }
    let mut named: Vec<&str> = Vec::new();
    for c in &classes {
        if !named.contains(&c.as_str()) {
            named.push(c);
        }
    }
    tracing::info!(
        "task knowledge: {} nouns of {} may be generated ({})",
        allowed.len(),
        path.display(),
        named.join(", ")
    );
    Ok(allowed)
}

/// The model's verb ids among a skill library's verbs (class keys, as its verb table names
/// them): decoding may only use these verbs. An error naming the library's file when none of
/// them is a verb the model writes.
pub fn skill_knowledge(
    skills: SkillVerbs<'_>,
    actions: &ActionVocab,
) -> Result<HashSet<usize>, GenerateError> {
    let allowed: HashSet<usize> = (0..actions.verbs.len())
        .filter(|&i| skills.verbs.contains(&actions.verbs[i]))
        .collect();
    if allowed.is_empty() {
        return Err(GenerateError::at(
            skills.source,
            format!(
                "names no verb the model writes ({}); generate without --only-skill-verbs",
                skills.verbs.join(", ")
            ),
        ));
    }
    let mut named: Vec<&str> = allowed.iter().map(|&i| actions.verbs[i].as_str()).collect();
    named.sort_unstable();
    tracing::info!(
        "skill knowledge: {} verbs of {} may be generated, those of {} ({})",
        allowed.len(),
        actions.verbs.len(),
        skills.source.display(),
        named.join(", ")
    );
    Ok(allowed)
}

/// Whether a person wrote or edited any step of a segment (generation keeps those).
pub fn has_person_steps(steps: &[StepEntry]) -> bool {
    steps.iter().any(|s| s.provenance != Provenance::Generated)
}

/// What generating a lesson's segments needs: the model, the vocabulary steps are read with,
/// the decoding options and the file errors are about.
pub struct Generator<'a> {
    pub model: &'a Model,
    pub vocab: &'a Vocabulary,
    pub opts: &'a DecodeOptions,
    pub device: &'a candle_core::Device,
    /// The file the features came from (named in errors).
    pub source: &'a Path,
}

impl Generator<'_> {
    /// Generates the steps of segment `index`: its subtitle and its features (None for
    /// subtitles alone), each step with its probability and up to `alternatives` other
    /// steps the model would write in its place.
    pub fn segment(
        &self,
        index: usize,
        subtitle: Option<String>,
        features: Option<&LoadedFeatures>,
        alternatives: usize,
    ) -> Result<Vec<GeneratedStep>, GenerateError> {
        let model = self.model;
        let example = model_example(model, format!("segment-{index}"), subtitle, features);
        check_widths(std::slice::from_ref(&example), &model.config, self.source)?;
        let inputs = batch_inputs(
            &[&example],
            &model.config,
            &model.vocab,
            &HashSet::new(),
            self.device,
        )?;
        let (text, scores) = model.generate_scored(
            &inputs,
            example.subtitle.as_deref(),
            self.opts,
            alternatives,
        )?;
        let steps = parse_steps(&text, self.vocab)?;
        if steps.len() != scores.len() {
            // Not expected: the model's text and its steps are the same list.
            tracing::warn!(
                "segment {}: {} steps but {} scores; the steps are kept without confidence",
                index + 1,
                steps.len(),
                scores.len()
            );
            return Ok(steps.into_iter().map(GeneratedStep::plain).collect());
        }
        Ok(steps
            .into_iter()
            .zip(scores)
            .map(|(step, score)| GeneratedStep {
                step,
                confidence: Some(score.probability),
                alternatives: score
                    .alternatives
                    .iter()
                    .filter_map(|(text, p)| {
                        let mut parsed = parse_steps(text, self.vocab).ok()?;
                        (parsed.len() == 1).then(|| (parsed.remove(0), *p))
                    })
                    .collect(),
            })
            .collect())
    }
}

/// A generated step, with the model's probability of it and the other steps it would write
/// in its place (none from the dictionary parser).
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedStep {
    pub step: Step,
    pub confidence: Option<f32>,
    pub alternatives: Vec<(Step, f32)>,
}

impl GeneratedStep {
    /// A step with no probability (the dictionary parser's).
    pub fn plain(step: Step) -> Self {
        Self {
            step,
            confidence: None,
            alternatives: Vec::new(),
        }
    }
}

/// How many alternatives a generated step keeps by default.
pub const DEFAULT_ALTERNATIVES: usize = 3;

/// A segment's inputs as `model` reads them: its subtitle and the streams of `features` the
/// model was trained on. A stream the model was not trained on is left out: one it has no
/// statistics for when it has some (`FreshModel` fits them on the streams its clips have),
/// else one of another width (a model trained on subtitles alone, or from before statistics).
pub fn model_example(
    model: &Model,
    id: String,
    subtitle: Option<String>,
    features: Option<&LoadedFeatures>,
) -> Example {
    let stats = model.input_stats();
    let fitted = stats.visual.is_some() || stats.audio.is_some();
    let keep = |m: &Matrix, width: usize, has_stats: bool| {
        if fitted { has_stats } else { m.cols == width }
    };
    Example {
        id,
        visual: features
            .and_then(|f| f.visual.clone())
            .filter(|m| keep(m, model.config.visual_in, stats.visual.is_some())),
        audio: features
            .map(|f| f.audio.clone())
            .filter(|m| keep(m, model.config.audio_in, stats.audio.is_some())),
        text_vectors: features
            .filter(|_| model.config.text_in.is_some())
            .map(|f| f.text.clone()),
        subtitle,
        actions: None,
        action_text: None,
        caption: None,
    }
}

/// Generated steps as lesson entries marked with what made them (a model's id, or
/// [`PARSER_ID`]), with their probabilities and alternatives.
pub fn generated_entries(steps: &[GeneratedStep], by: &str) -> Vec<StepEntry> {
    steps
        .iter()
        .map(|s| {
            let entry = StepEntry::new(
                s.step.to_string(),
                Provenance::Generated,
                Some(by.to_string()),
            );
            match s.confidence {
                Some(p) => entry.scored(
                    p,
                    s.alternatives
                        .iter()
                        .map(|(step, probability)| crate::lesson::Alternative {
                            step: step.to_string(),
                            probability: *probability,
                        })
                        .collect(),
                ),
                None => entry,
            }
        })
        .collect()
}

/// What generated steps are marked with when the dictionary parser wrote them (a model that
/// cannot run, see [`LessonEvent::Fallback`]).
pub const PARSER_ID: &str = "dictionary-parser";

/// The dictionary parser's steps for a subtitle, in the vocabulary's canonical form (as a
/// model's steps are).
pub fn parser_steps(
    parser: &crate::steps::Lexicon,
    vocab: &Vocabulary,
    subtitle: Option<&str>,
) -> Result<Vec<Step>, GenerateError> {
    let text = crate::steps::format_class_steps(&parser.parse(subtitle.unwrap_or_default()));
    Ok(parse_steps(&text, vocab)?)
}

/// The file task knowledge comes from by default: the lesson's scene, if it names one.
pub fn lesson_scene(lesson: &LoadedLesson) -> Option<PathBuf> {
    lesson.scene_path()
}

/// Where the task knowledge (the nouns of the objects on the workbench) comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TaskKnowledge {
    /// The lesson's scene, if it names one.
    LessonScene,
    /// A scene file given by the user.
    Scene(PathBuf),
    /// No masking: every noun the model knows.
    Off,
}

/// The keys of a skill library's verb table (`SkillLibrary::verbs`) and the file they were
/// read from (what an error names).
#[derive(Debug, Clone, Copy)]
pub struct SkillVerbs<'a> {
    pub source: &'a Path,
    pub verbs: &'a [String],
}

/// Whether segments whose steps a person wrote or edited are generated again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Kept as they are.
    PersonSteps,
    /// Replaced like the others.
    Nothing,
}

/// What to generate: which segments of which lesson, from which inputs.
pub struct LessonRequest<'a> {
    pub lesson: &'a LoadedLesson,
    /// The subtitle text of each segment (`LoadedLesson::segment_subtitles`, or with cues
    /// being edited, `segment_subtitles_from`).
    pub subtitles: &'a [Option<String>],
    /// The segments, in order; `None`: every segment.
    pub segments: Option<&'a [usize]>,
    pub keep: Keep,
    pub streams: Streams,
    /// A features folder made for the lesson (`sous features extract --lesson`); else they
    /// are extracted now with the built-in extractors.
    pub features: Option<&'a Path>,
    pub task_knowledge: TaskKnowledge,
    /// The verbs the robot has a skill for: decoding writes only these (a step of any other
    /// verb cannot be planned). `None`: any verb.
    pub skill_verbs: Option<SkillVerbs<'a>>,
    /// Beam width (1: greedy).
    pub beam: usize,
    /// How many other steps each generated step offers (0: none, only its probability).
    pub alternatives: usize,
}

/// What generating reports as it goes.
#[derive(Debug)]
pub enum LessonEvent {
    /// A stage begins (`done` of `total` units: the features, then one per segment).
    Stage {
        done: usize,
        total: usize,
        what: String,
    },
    /// The model cannot read subtitles as it was trained to (a model that reads them through
    /// a pretrained text encoder that is not installed): every segment's steps are the
    /// dictionary parser's instead. `why` says how to install what is missing.
    Fallback { why: String },
    /// New steps for segment `index`, written by `by` (the model's id, or [`PARSER_ID`]).
    Segment {
        index: usize,
        steps: Vec<GeneratedStep>,
        by: String,
    },
    /// Segment `index` kept: a person wrote or edited its steps.
    Kept { index: usize },
}

/// How a generation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    Finished,
    /// `on_event` asked to stop.
    Cancelled,
}

/// Generates the steps of a lesson's segments with `model`: its features (from the folder
/// given, else extracted now for the chosen streams), task knowledge, one decode per
/// segment. Every result goes to `on_event`, which returns false to stop. The one
/// orchestration behind `sous generate` and the studio's Generate.
pub fn generate_lesson(
    model: &Model,
    vocab: &Vocabulary,
    device: &candle_core::Device,
    request: &LessonRequest<'_>,
    on_event: &mut dyn FnMut(LessonEvent) -> bool,
) -> Result<Ended, GenerateError> {
    let lesson = request.lesson;
    let all: Vec<usize> = (0..lesson.lesson.segments.len()).collect();
    let segments = request.segments.unwrap_or(&all);
    let total = segments.len() + 1;
    let stage = |done, what: &str| LessonEvent::Stage {
        done,
        total,
        what: what.to_string(),
    };
    let fallback = model.missing_text_encoder();
    if let Some(why) = &fallback
        && !on_event(LessonEvent::Fallback { why: why.clone() })
    {
        return Ok(Ended::Cancelled);
    }
    if !on_event(stage(0, "extracting features")) {
        return Ok(Ended::Cancelled);
    }
    let started = std::time::Instant::now();
    let features = match (request.features, &fallback) {
        // The parser reads the subtitles alone.
        (_, Some(_)) => Vec::new(),
        (Some(dir), None) => load_feature_folder(dir)?,
        (None, None) => extract_stream_features(lesson, model, request.subtitles, request.streams)?,
    };
    if !features.is_empty() {
        tracing::info!(
            "features of {} segments {} in {:.2} s",
            features.len(),
            match request.features {
                Some(dir) => format!("read from {}", dir.display()),
                None => format!("extracted ({:?} streams)", request.streams).to_lowercase(),
            },
            started.elapsed().as_secs_f64()
        );
    }
    if !features.is_empty() && features.len() != lesson.lesson.segments.len() {
        return Err(GenerateError::at(
            request.features.unwrap_or(&lesson.path),
            format!(
                "the features hold {} segments but the lesson has {}: extract them again with --lesson",
                features.len(),
                lesson.lesson.segments.len()
            ),
        ));
    }
    let scene = match &request.task_knowledge {
        TaskKnowledge::LessonScene => lesson_scene(lesson),
        TaskKnowledge::Scene(p) => Some(p.clone()),
        TaskKnowledge::Off => None,
    };
    let verbs = request
        .skill_verbs
        .map(|skills| skill_knowledge(skills, &model.vocab.actions))
        .transpose()?;
    let allowed = scene
        .map(|p| task_knowledge(&p, vocab, &model.vocab.actions))
        .transpose()?;
    let opts = DecodeOptions {
        beam: request.beam.max(1),
        ..DecodeOptions::within(vocab, &model.vocab.actions, allowed).with_verbs(verbs)
    };
    let parser = fallback.as_ref().map(|_| crate::steps::Lexicon::new(vocab));
    let generator = Generator {
        model,
        vocab,
        opts: &opts,
        device,
        source: request.features.unwrap_or(&lesson.path),
    };
    for (k, &i) in segments.iter().enumerate() {
        if !on_event(stage(1 + k, &format!("segment {}", i + 1))) {
            return Ok(Ended::Cancelled);
        }
        let Some(segment) = lesson.lesson.segments.get(i) else {
            continue;
        };
        let event = if request.keep == Keep::PersonSteps && has_person_steps(&segment.steps) {
            LessonEvent::Kept { index: i }
        } else {
            let subtitle = request.subtitles.get(i).cloned().flatten().map(|text| {
                let past = super::data::words_past_model(&text);
                if past == 0 {
                    return text;
                }
                tracing::warn!(
                    "{}: segment {}: the model reads the first {} words of its subtitle; {past} more are left out",
                    lesson.path.display(),
                    i + 1,
                    crate::limits::MODEL_WORDS
                );
                super::data::model_text(&text).to_string()
            });
            match &parser {
                Some(parser) => LessonEvent::Segment {
                    index: i,
                    steps: parser_steps(parser, vocab, subtitle.as_deref())?
                        .into_iter()
                        .map(GeneratedStep::plain)
                        .collect(),
                    by: PARSER_ID.to_string(),
                },
                None => LessonEvent::Segment {
                    index: i,
                    steps: generator.segment(i, subtitle, features.get(i), request.alternatives)?,
                    by: model.id.clone(),
                },
            }
        };
        match &event {
            LessonEvent::Segment { steps, by, .. } => tracing::info!(
                "segment {}: {} ({by})",
                i + 1,
                if steps.is_empty() {
                    "no steps".to_string()
                } else {
                    steps
                        .iter()
                        .map(|s| match s.confidence {
                            Some(p) => format!("{} ({:.0} %)", s.step, p * 100.0),
                            None => s.step.to_string(),
                        })
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            ),
            LessonEvent::Kept { .. } => {
                tracing::info!("segment {}: a person's steps, kept", i + 1)
            }
            _ => {}
        }
        if !on_event(event) {
            return Ok(Ended::Cancelled);
        }
    }
    Ok(Ended::Finished)
}

/// The segments of a features folder made for a lesson.
fn load_feature_folder(dir: &Path) -> Result<Vec<LoadedFeatures>, GenerateError> {
    let manifest = crate::features::Manifest::load(dir)?;
    manifest
        .segments
        .iter()
        .map(|s| LoadedFeatures::load_segment(dir, s).map_err(GenerateError::from))
        .collect()
}

/// Extracts a lesson's features into `out` (`sous features extract --lesson`): its video (else
/// its narration) whole and each of its segments, with their subtitles.
pub fn extract_lesson_folder(
    path: &Path,
    options: &crate::features::batch::ExtractorOptions,
    out: &Path,
) -> Result<crate::features::Manifest, GenerateError> {
    let lesson = LoadedLesson::load(path)?;
    let track = lesson.subtitle_track()?;
    let whole = track
        .as_ref()
        .map(|t| t.text_between(f64::NEG_INFINITY, f64::INFINITY))
        .filter(|t| !t.is_empty());
    let segment_texts = lesson.segment_subtitles()?;
    let segments = segment_specs(&lesson, &segment_texts);
    let mut texts = segment_texts;
    texts.push(whole.clone());
    let extractor = options.extractor(&texts)?;
    let (source, features) = match (&lesson.lesson.video, &lesson.lesson.audio) {
        (Some(video), _) => (video.clone(), extractor.video(&lesson.resolve(video))?),
        (None, Some(audio)) => (audio.clone(), extractor.audio_file(&lesson.resolve(audio))?),
        (None, None) => {
            return Err(GenerateError::at(
                &lesson.path,
                "the lesson has neither a video nor an audio file to take features from",
            ));
        }
    };
    Ok(crate::features::write_folder(
        out,
        &source,
        &features,
        &extractor,
        whole.as_deref(),
        &segments,
    )?)
}
