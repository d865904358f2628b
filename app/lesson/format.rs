//! The lesson JSON format, its checks, loading and atomic saving.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fsutil::{AtomicOptions, FileError, parse_json, read_text, write_atomic};
use crate::media::subtitles::{self, SubtitleError, SubtitleTrack};
use crate::steps::{Step, StepError, Vocabulary, format_steps, parse_steps};

/// The `format` value of lessons this version writes: `sous.lesson/2` added who changed a
/// step and when (`by`, `at`), `sous.lesson/3` a generated step's `confidence` and
/// `alternatives`.
pub const LESSON_FORMAT: &str = "sous.lesson/3";
/// The formats this version reads; a lesson of an earlier one is written as
/// [`LESSON_FORMAT`] when it is saved.
pub const LESSON_FORMATS_READ: [&str; 3] = ["sous.lesson/1", "sous.lesson/2", LESSON_FORMAT];
/// The most alternatives a step keeps.
pub const MAX_ALTERNATIVES: usize = 8;
/// The file name of a lesson inside its folder.
pub const LESSON_FILE: &str = "lesson.json";

/// A lesson: media, segments with steps, a scene, metadata. Paths are relative to the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lesson {
    pub format: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub video: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub audio: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subtitles: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<String>,
    #[serde(default)]
    pub segments: Vec<Segment>,
    #[serde(default)]
    pub metadata: Metadata,
}

/// A stretch of the video and the steps it shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    pub start_secs: f64,
    pub end_secs: f64,
    #[serde(default)]
    pub steps: Vec<StepEntry>,
    /// A free-form description of the segment (the caption decoder's target).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caption: Option<String>,
    /// The subtitle text of the segment; when absent it is taken from the subtitle file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subtitle: Option<String>,
}

impl Segment {
    /// The segment's steps in their text form, `take bowl, put bowl top` (what the planner
    /// reads).
    pub fn steps_text(&self) -> String {
        self.steps
            .iter()
            .map(|e| e.step.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// One segment per cue with text (a teacher's sentence becomes a segment to generate
/// steps for), in time order.
pub fn segments_from_cues(cues: &[crate::media::subtitles::Cue]) -> Vec<Segment> {
    let mut segments: Vec<Segment> = cues
        .iter()
        .filter(|c| !c.text.trim().is_empty() && c.end_secs > c.start_secs)
        .map(|c| Segment {
            start_secs: c.start_secs,
            end_secs: c.end_secs,
            steps: Vec::new(),
            caption: None,
            subtitle: None,
        })
        .collect();
    segments.sort_by(|a, b| a.start_secs.total_cmp(&b.start_secs));
    segments
}

/// One step of a segment and where it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepEntry {
    /// The step as written, `pour milk bowl`.
    pub step: String,
    #[serde(default)]
    pub provenance: Provenance,
    /// The model that generated the step (required for generated and edited steps).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Who last changed the step: the person (their name in the preferences, else their
    /// login); for a generated step, none (the model says).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub by: Option<String>,
    /// When the step was last written or changed (RFC 3339, UTC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at: Option<String>,
    /// The model's probability of the step as written, given the segment and the steps
    /// before it (docs/model.md, "Confidence"): on steps a model wrote, and on an
    /// alternative a person picked; gone once a person changes the step otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f32>,
    /// Other steps the model would write in this place, most probable first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alternatives: Vec<Alternative>,
}

/// A step the model would write in another's place, and its probability there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Alternative {
    pub step: String,
    pub probability: f32,
}

impl StepEntry {
    /// A step written by a person.
    pub fn manual(step: &Step) -> Self {
        Self::new(step.to_string(), Provenance::Manual, None)
    }

    /// A step of `provenance` (by `model` for generated and edited ones), not yet stamped.
    pub fn new(step: String, provenance: Provenance, model: Option<String>) -> Self {
        Self {
            step,
            provenance,
            model,
            by: None,
            at: None,
            confidence: None,
            alternatives: Vec::new(),
        }
    }

    /// With the model's probability of the step and its alternatives (at most
    /// [`MAX_ALTERNATIVES`], most probable first).
    pub fn scored(mut self, confidence: f32, mut alternatives: Vec<Alternative>) -> Self {
        // Four decimals: what a person reads, and lessons that diff well.
        let round = |p: f32| (p * 1e4).round() / 1e4;
        for a in &mut alternatives {
            a.probability = round(a.probability);
        }
        alternatives.sort_by(|a, b| b.probability.total_cmp(&a.probability));
        alternatives.truncate(MAX_ALTERNATIVES);
        self.confidence = Some(round(confidence));
        self.alternatives = alternatives;
        self
    }

    /// The step with `alternatives[index]` put in its place by a person (`who`): the
    /// step it replaces becomes an alternative (so a second click brings it back), its
    /// provenance `edited` for a model's step. `None` when there is no such alternative.
    pub fn with_alternative(&self, index: usize, who: Option<&str>) -> Option<Self> {
        let chosen = self.alternatives.get(index)?;
        let mut alternatives: Vec<Alternative> = self
            .alternatives
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != index)
            .map(|(_, a)| a.clone())
            .collect();
        if let Some(p) = self.confidence {
            alternatives.push(Alternative {
                step: self.step.clone(),
                probability: p,
            });
        }
        let provenance = match self.provenance {
            Provenance::Generated | Provenance::Edited => Provenance::Edited,
            Provenance::Manual => Provenance::Manual,
        };
        Some(
            Self::new(chosen.step.clone(), provenance, self.model.clone())
                .scored(chosen.probability, alternatives)
                .stamped(who),
        )
    }

    /// Whether the model's probability of the step is below `below` (a model's unsure
    /// threshold).
    pub fn is_unsure(&self, below: f32) -> bool {
        self.confidence.is_some_and(|p| p < below)
    }

    /// Records that `who` (a person; `None` for a model) changed the step now.
    pub fn stamped(mut self, who: Option<&str>) -> Self {
        self.by = who.map(str::to_string);
        self.at = Some(now_rfc3339());
        self
    }
}

/// The time now as RFC 3339 in UTC, to the second (`2026-12-24T21:30:00Z`).
pub fn now_rfc3339() -> String {
    chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true)
}

/// Who wrote a step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Provenance {
    /// Written by a person.
    #[default]
    Manual,
    /// Generated by a model and not changed since.
    Generated,
    /// Generated by a model, then changed by a person.
    Edited,
}

/// Free-form facts about a lesson; unknown keys are kept.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub title: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub author: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub language: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub created: Option<String>,
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// A lesson that could not be read, checked or written.
#[derive(Debug, thiserror::Error)]
pub enum LessonError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: {message}", path.display())]
    NotFound { path: PathBuf, message: String },
    #[error("{}: {}{message}", path.display(), at(json_path))]
    Invalid {
        path: PathBuf,
        json_path: String,
        message: String,
    },
    #[error("{}: {}: {source}", path.display(), at(json_path).trim_end_matches(": "))]
    Step {
        path: PathBuf,
        json_path: String,
        #[source]
        source: Box<StepError>,
    },
    #[error(
        "{}: names {} outside its folder ({}); open it with --allow-outside, or confirm in the studio, only if you trust where it came from",
        path.display(),
        if files.len() == 1 { "a file" } else { "files" },
        files.iter().map(|o| format!("{} {}", o.field, o.path.display())).collect::<Vec<_>>().join(", ")
    )]
    Outside {
        path: PathBuf,
        files: Vec<super::trust::Outside>,
    },
    #[error("{}: subtitles: {source}", path.display())]
    Subtitles {
        path: PathBuf,
        #[source]
        source: SubtitleError,
    },
}

fn at(json_path: &str) -> String {
    if json_path.is_empty() || json_path == "." {
        String::new()
    } else {
        format!("{json_path}: ")
    }
}

/// The `lesson.json` of a lesson given as its file or its folder.
pub fn resolve_lesson_path(path: &Path) -> Result<PathBuf, LessonError> {
    if path.is_dir() {
        let file = path.join(LESSON_FILE);
        let not_found = |message: String| LessonError::NotFound {
            path: file.clone(),
            message,
        };
        let Ok(own) = std::fs::symlink_metadata(&file) else {
            return Err(LessonError::NotFound {
                path: path.to_path_buf(),
                message: format!("the folder has no {LESSON_FILE}"),
            });
        };
        let Ok(meta) = std::fs::metadata(&file) else {
            return Err(not_found(
                "a symbolic link that leads to no file (or to itself)".into(),
            ));
        };
        if !meta.is_file() {
            return Err(not_found(
                if meta.is_dir() {
                    "a folder, not a lesson file"
                } else {
                    "a pipe, socket or device, not a regular file"
                }
                .into(),
            ));
        }
        // A lesson folder's own file: a link in it that leads out of the folder would have
        // another file read (and its values quoted in errors) as this lesson.
        if own.file_type().is_symlink() && !crate::paths::resolves_inside(&file, path) {
            return Err(not_found(
                "a symbolic link to a file outside the lesson's folder; open that file itself if you trust it".into(),
            ));
        }
        Ok(file)
    } else if path.exists() {
        Ok(path.to_path_buf())
    } else {
        Err(LessonError::NotFound {
            path: path.to_path_buf(),
            message: "no such lesson file or folder".to_string(),
        })
    }
}

impl Lesson {
    /// The scene task that judges the whole lesson (`metadata.task`), if it names one.
    pub fn task(&self) -> Option<&str> {
        self.metadata.extra.get("task").and_then(|v| v.as_str())
    }

    /// The stem of the lesson's video file (`P01_01` for `P01_01.mp4`): the video id its
    /// annotations use.
    pub fn video_stem(&self) -> Option<String> {
        self.video
            .as_deref()
            .and_then(|v| Path::new(v).file_stem())
            .map(|s| s.to_string_lossy().into_owned())
    }

    /// Every step of every segment in their text form, in order (what the planner reads for
    /// the whole lesson).
    pub fn steps_text(&self) -> String {
        self.segments
            .iter()
            .flat_map(|s| s.steps.iter().map(|e| e.step.as_str()))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// An empty lesson of the current format.
    pub fn new() -> Self {
        Self {
            format: LESSON_FORMAT.to_string(),
            video: None,
            audio: None,
            subtitles: None,
            scene: None,
            segments: Vec::new(),
            metadata: Metadata::default(),
        }
    }

    /// Parses lesson JSON; `path` names the source in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, LessonError> {
        let invalid = |json_path: String, message: String| LessonError::Invalid {
            path: path.to_path_buf(),
            json_path,
            message,
        };
        let mut lesson: Lesson = parse_json(text).map_err(|e| invalid(e.json_path, e.message))?;
        lesson.check_structure(path)?;
        // An earlier format is read as this one (written so when it is saved).
        lesson.format = LESSON_FORMAT.to_string();
        Ok(lesson)
    }

    pub(crate) fn check_structure(&self, path: &Path) -> Result<(), LessonError> {
        let invalid = |json_path: String, message: String| LessonError::Invalid {
            path: path.to_path_buf(),
            json_path,
            message,
        };
        if !LESSON_FORMATS_READ.contains(&self.format.as_str()) {
            return Err(invalid(
                "format".into(),
                format!(
                    "unsupported lesson format '{}' (this version of sous reads {})",
                    self.format,
                    LESSON_FORMATS_READ.map(|f| format!("'{f}'")).join(" and ")
                ),
            ));
        }
        for (name, value) in self.files() {
            if value.is_some_and(|v| v.trim().is_empty()) {
                return Err(invalid(name.into(), "the path is empty".into()));
            }
        }
        if let Some(name) = self
            .scene
            .as_deref()
            .and_then(crate::paths::bundled_scene_name)
            && crate::paths::bundled_scene(name).is_none()
        {
            return Err(invalid(
                "scene".into(),
                format!(
                    "{}; name a scene file instead",
                    crate::paths::no_bundled_scene(name)
                ),
            ));
        }
        let max_chars = crate::limits::TEXT_CHARS;
        let too_long = |json_path: String, text: &str| {
            let n = text.chars().count();
            (n > max_chars).then(|| {
                invalid(
                    json_path,
                    format!("{n} characters, more than a lesson's text may have ({max_chars})"),
                )
            })
        };
        let meta = &self.metadata;
        for (name, value) in [
            ("title", &meta.title),
            ("author", &meta.author),
            ("language", &meta.language),
            ("created", &meta.created),
        ] {
            if let Some(e) = value
                .as_deref()
                .and_then(|v| too_long(format!("metadata.{name}"), v))
            {
                return Err(e);
            }
        }
        let max_segments = crate::limits::LESSON_SEGMENTS;
        if self.segments.len() > max_segments {
            return Err(invalid(
                "segments".into(),
                format!(
                    "{} segments, more than a lesson may have ({max_segments}); cut the video into several lessons",
                    self.segments.len()
                ),
            ));
        }
        let max_secs = crate::limits::MEDIA_SECS;
        let max_steps = crate::limits::SEGMENT_STEPS;
        for (i, seg) in self.segments.iter().enumerate() {
            let p = |field: &str| format!("segments[{i}].{field}");
            for (field, t) in [("start_secs", seg.start_secs), ("end_secs", seg.end_secs)] {
                if t > max_secs {
                    return Err(invalid(
                        p(field),
                        format!(
                            "{t:e} s is later than a lesson's times may be ({max_secs} s, a day)"
                        ),
                    ));
                }
            }
            for (field, text) in [("subtitle", &seg.subtitle), ("caption", &seg.caption)] {
                if let Some(e) = text.as_deref().and_then(|t| too_long(p(field), t)) {
                    return Err(e);
                }
            }
            if seg.steps.len() > max_steps {
                return Err(invalid(
                    p("steps"),
                    format!(
                        "{} steps, more than a segment may have ({max_steps}); cut the segment into shorter ones",
                        seg.steps.len()
                    ),
                ));
            }
            if !seg.start_secs.is_finite() || seg.start_secs < 0.0 {
                return Err(invalid(
                    p("start_secs"),
                    format!("must be a time >= 0, got {}", seg.start_secs),
                ));
            }
            if !seg.end_secs.is_finite() || seg.end_secs <= seg.start_secs {
                return Err(invalid(
                    p("end_secs"),
                    format!(
                        "must be after start_secs ({}), got {}",
                        seg.start_secs, seg.end_secs
                    ),
                ));
            }
            for (j, entry) in seg.steps.iter().enumerate() {
                if let Some(e) = too_long(format!("segments[{i}].steps[{j}].step"), &entry.step) {
                    return Err(e);
                }
                let field = |name: &str| format!("segments[{i}].steps[{j}].{name}");
                let probability = |json_path: String, p: f32| {
                    (!(p.is_finite() && (0.0..=1.0).contains(&p))).then(|| {
                        invalid(
                            json_path,
                            format!("a probability is between 0 and 1, got {p}"),
                        )
                    })
                };
                if let Some(e) = entry
                    .confidence
                    .and_then(|p| probability(field("confidence"), p))
                {
                    return Err(e);
                }
                if entry.alternatives.len() > MAX_ALTERNATIVES {
                    return Err(invalid(
                        field("alternatives"),
                        format!(
                            "{} alternatives, more than a step keeps ({MAX_ALTERNATIVES})",
                            entry.alternatives.len()
                        ),
                    ));
                }
                for (k, alt) in entry.alternatives.iter().enumerate() {
                    let at = field(&format!("alternatives[{k}]"));
                    if let Some(e) = too_long(format!("{at}.step"), &alt.step) {
                        return Err(e);
                    }
                    if let Some(e) = probability(format!("{at}.probability"), alt.probability) {
                        return Err(e);
                    }
                }
                let needs_model =
                    matches!(entry.provenance, Provenance::Generated | Provenance::Edited);
                if needs_model && entry.model.as_deref().is_none_or(|m| m.trim().is_empty()) {
                    return Err(invalid(
                        format!("segments[{i}].steps[{j}].model"),
                        "a generated or edited step must name its model".into(),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The files the lesson names, by field, as written (relative to its folder): video,
    /// audio, subtitles, scene.
    pub fn files(&self) -> [(&'static str, Option<&str>); 4] {
        [
            ("video", self.video.as_deref()),
            ("audio", self.audio.as_deref()),
            ("subtitles", self.subtitles.as_deref()),
            ("scene", self.scene.as_deref()),
        ]
    }

    /// The JSON text of the lesson, as saved.
    pub fn to_json(&self) -> serde_json::Result<String> {
        let mut text = serde_json::to_string_pretty(self)?;
        text.push('\n');
        Ok(text)
    }
}

impl Default for Lesson {
    fn default() -> Self {
        Self::new()
    }
}

/// What a lesson's scene becomes when it is read: `sous:NAME` where the path written is one
/// of sous's bundled scenes, so the lesson keeps its workbench wherever it is copied; and
/// where the path no longer resolves but was written as a bundled scene is (`../../scenes/
/// kitchen.json` in a sample lesson copied out of sous's assets), that bundled scene, said
/// in the log. `None`: the scene stays as written.
fn migrated_scene(dir: &Path, written: &str) -> Option<String> {
    use crate::paths::{
        BUNDLED_SCENE_PREFIX, bundled_reference, bundled_scene, bundled_scene_name,
    };
    if bundled_scene_name(written).is_some() {
        return None;
    }
    let file = dir.join(written);
    if let Some(named) = bundled_reference(&file) {
        return Some(named);
    }
    if std::fs::symlink_metadata(&file).is_ok() {
        return None;
    }
    let as_written = Path::new(written);
    let name = as_written.file_stem()?.to_str()?;
    let in_scenes = as_written.extension()? == "json"
        && as_written.parent()?.file_name()? == "scenes"
        && bundled_scene(name).is_some();
    in_scenes.then(|| {
        let named = format!("{BUNDLED_SCENE_PREFIX}{name}");
        tracing::warn!(
            "{}: the scene {written} is not there; using sous's bundled {name} ({named}), which it was written as (the lesson says so once it is saved)",
            dir.display()
        );
        named
    })
}

/// A lesson together with the file it was read from.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedLesson {
    /// The `lesson.json` path.
    pub path: PathBuf,
    pub lesson: Lesson,
    /// What the file held when it was read or last saved from here; `None` for a lesson
    /// that did not come from its file (a new one, or one saved under a new name). A save
    /// that finds the file changed since (another program saved it) keeps that version
    /// beside it ([`LoadedLesson::save`]).
    pub on_disk: Option<Fingerprint>,
}

/// The length and a hash of a lesson file's text: enough to tell that another writer
/// changed it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fingerprint {
    len: usize,
    hash: u64,
}

impl Fingerprint {
    pub fn of(text: &str) -> Self {
        use std::hash::{Hash, Hasher};
        // SipHash with fixed keys: the same text gives the same value in every process.
        let mut h = std::hash::DefaultHasher::new();
        text.hash(&mut h);
        Self {
            len: text.len(),
            hash: h.finish(),
        }
    }
}

/// Where [`LoadedLesson::save`] kept another writer's version of `path`:
/// `lesson.json` -> `lesson.conflict-20261224-113005.json` (`-2`, `-3`, ... if taken).
fn conflict_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| LESSON_FILE.into(), |n| n.to_string_lossy().into_owned());
    let stem = name.strip_suffix(".json").unwrap_or(&name).to_string();
    let stamp = chrono::Local::now().format("%Y%m%d-%H%M%S");
    let dir = crate::paths::folder_of(path);
    let mut candidate = dir.join(format!("{stem}.conflict-{stamp}.json"));
    let mut n = 2;
    while std::fs::symlink_metadata(&candidate).is_ok() {
        candidate = dir.join(format!("{stem}.conflict-{stamp}-{n}.json"));
        n += 1;
    }
    candidate
}

/// An exclusive lock on the folder of `path`, held while a save reads, compares and
/// replaces the file, so that two writers' saves follow one another. Best effort: a folder
/// that cannot be opened or locked (another platform, a network share) is not locked.
fn lock_folder(path: &Path) -> Option<std::fs::File> {
    let dir = std::fs::File::open(crate::paths::folder_of(path)).ok()?;
    dir.lock().ok()?;
    Some(dir)
}

impl LoadedLesson {
    /// Reads a lesson from its file or folder and checks its structure, and that the files
    /// it names lie where it may name them (see [`super::trust`]; the user's allowances are
    /// read from the default settings file).
    pub fn load(path: &Path) -> Result<Self, LessonError> {
        Self::load_with_settings(path, crate::settings::default_settings_file().as_deref())
    }

    /// [`Self::load`] with the allowances of `settings_file` (none without one).
    pub fn load_with_settings(
        path: &Path,
        settings_file: Option<&Path>,
    ) -> Result<Self, LessonError> {
        let loaded = Self::load_unchecked(path)?;
        let settings = crate::settings::Settings::load(settings_file);
        let files = super::trust::outside_files(&loaded, &settings);
        if !files.is_empty() {
            return Err(LessonError::Outside {
                path: loaded.path,
                files,
            });
        }
        Ok(loaded)
    }

    /// Reads a lesson without checking where its files are: only for a lesson whose files
    /// the user has just allowed.
    pub fn load_unchecked(path: &Path) -> Result<Self, LessonError> {
        let path = resolve_lesson_path(path)?;
        // What a save that was killed left beside the file goes, now that it is opened.
        crate::fsutil::remove_stale_temps(&path);
        let text = read_text(&path, crate::limits::LESSON)?;
        let mut lesson = Lesson::from_json(&text, &path)?;
        let dir = crate::paths::folder_of(&path);
        if let Some(named) = lesson.scene.as_deref().and_then(|s| migrated_scene(dir, s)) {
            // Written on the next save.
            lesson.scene = Some(named);
        }
        Ok(Self {
            path,
            lesson,
            on_disk: Some(Fingerprint::of(&text)),
        })
    }

    /// A lesson that is not (yet) its file's: saving it replaces whatever is there.
    pub fn new(path: PathBuf, lesson: Lesson) -> Self {
        Self {
            path,
            lesson,
            on_disk: None,
        }
    }

    /// Saves atomically (temp file, fsync, rename), keeping the previous file as `.bak`.
    ///
    /// Two writers (the studio and a `sous generate`, say) never lose what the file held:
    /// the save holds a lock on the folder while it compares and replaces, and when the file
    /// is no longer what this lesson was read from, that other version is kept beside it
    /// (`lesson.conflict-DATE-TIME.json`, returned) and the `.bak` is left alone, so the
    /// lesson as it was before either writer stays there too.
    pub fn save(&mut self) -> Result<Option<PathBuf>, LessonError> {
        self.lesson.check_structure(&self.path)?;
        let text = self.lesson.to_json().map_err(|e| LessonError::Invalid {
            path: self.path.clone(),
            json_path: String::new(),
            message: format!("cannot be written as JSON: {e}"),
        })?;
        let _lock = lock_folder(&self.path);
        let mut kept = None;
        if let Some(read) = self.on_disk
            && let Ok(now) = read_text(&self.path, crate::limits::LESSON)
            && Fingerprint::of(&now) != read
        {
            let other = conflict_path(&self.path);
            write_atomic(&other, now.as_bytes(), AtomicOptions::default())?;
            tracing::warn!(
                "{} was changed by another program since it was read; that version is kept as {}",
                self.path.display(),
                other.display()
            );
            kept = Some(other);
        }
        write_atomic(
            &self.path,
            text.as_bytes(),
            AtomicOptions {
                // After another writer's save, the backup still holds the lesson as it was
                // before both.
                keep_backup: kept.is_none(),
                follow_link: true,
            },
        )?;
        self.on_disk = Some(Fingerprint::of(&text));
        Ok(kept)
    }

    /// The lesson as it would be at `path`: the files it names (video, audio, subtitles, a
    /// scene file) named relative to the new folder so they stay the same files (a bundled
    /// scene's `sous:NAME` stays as it is), and no file there read yet (saving writes it).
    pub fn relocate(&mut self, path: &Path) {
        let old_dir = self.dir();
        let new_dir = crate::paths::folder_of(path).to_path_buf();
        let lesson = &mut self.lesson;
        for p in [
            &mut lesson.video,
            &mut lesson.audio,
            &mut lesson.subtitles,
            &mut lesson.scene,
        ] {
            if let Some(rel) = p
                .as_mut()
                .filter(|r| crate::paths::bundled_scene_name(r).is_none())
            {
                let abs = old_dir.join(&*rel);
                *rel = crate::paths::relative_to(&abs, &new_dir)
                    .to_string_lossy()
                    .replace('\\', "/");
            }
        }
        self.path = path.to_path_buf();
        self.on_disk = None;
    }

    /// The folder the lesson's relative paths start from.
    pub fn dir(&self) -> PathBuf {
        crate::paths::folder_of(&self.path).to_path_buf()
    }

    /// A path of the lesson (video, subtitles, ...) made absolute against the lesson folder.
    pub fn resolve(&self, relative: &str) -> PathBuf {
        self.dir().join(relative)
    }

    /// The scene file the lesson names: a path against its folder, or for `sous:NAME` the
    /// bundled scene NAME.
    pub fn scene_path(&self) -> Option<PathBuf> {
        let scene = self.lesson.scene.as_deref()?;
        Some(match crate::paths::bundled_scene_name(scene) {
            Some(_) => crate::paths::scene_file(Path::new(scene)),
            None => self.resolve(scene),
        })
    }

    /// A path the lesson names in `field` ("video", "audio", "subtitles", "scene"), made
    /// absolute: [`Self::resolve`], and [`Self::scene_path`] for the scene.
    pub fn resolve_field(&self, field: &str, written: &str) -> PathBuf {
        if field == "scene" && crate::paths::bundled_scene_name(written).is_some() {
            crate::paths::scene_file(Path::new(written))
        } else {
            self.resolve(written)
        }
    }

    /// A name for the lesson: its folder's name, or the file stem for a loose file.
    pub fn name(&self) -> String {
        let from_dir = self
            .path
            .file_name()
            .is_some_and(|f| f == LESSON_FILE)
            .then(|| self.dir().canonicalize().ok())
            .flatten()
            .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()));
        from_dir.unwrap_or_else(|| {
            self.path.file_stem().map_or_else(
                || "lesson".to_string(),
                |s| s.to_string_lossy().into_owned(),
            )
        })
    }

    /// Reads the subtitle file, if the lesson has one.
    pub fn subtitle_track(&self) -> Result<Option<SubtitleTrack>, LessonError> {
        let Some(rel) = &self.lesson.subtitles else {
            return Ok(None);
        };
        subtitles::read(&self.resolve(rel))
            .map(Some)
            .map_err(|source| LessonError::Subtitles {
                path: self.path.clone(),
                source,
            })
    }

    /// The steps of segment `index`, checked against the vocabulary.
    pub fn steps(&self, index: usize, vocab: &Vocabulary) -> Result<Vec<Step>, LessonError> {
        let Some(segment) = self.lesson.segments.get(index) else {
            return Err(LessonError::Invalid {
                path: self.path.clone(),
                json_path: "segments".into(),
                message: format!("there is no segment {index}"),
            });
        };
        segment
            .steps
            .iter()
            .enumerate()
            .map(|(j, entry)| {
                let mut steps =
                    parse_steps(&entry.step, vocab).map_err(|source| LessonError::Step {
                        path: self.path.clone(),
                        json_path: format!("segments[{index}].steps[{j}].step"),
                        source: Box::new(source),
                    })?;
                if steps.len() != 1 {
                    return Err(LessonError::Invalid {
                        path: self.path.clone(),
                        json_path: format!("segments[{index}].steps[{j}].step"),
                        message: format!(
                            "holds {} steps ('{}'); write one step per entry",
                            steps.len(),
                            format_steps(&steps)
                        ),
                    });
                }
                Ok(steps.remove(0))
            })
            .collect()
    }

    /// Checks every step of every segment against the vocabulary.
    pub fn check_steps(&self, vocab: &Vocabulary) -> Result<Vec<Vec<Step>>, LessonError> {
        (0..self.lesson.segments.len())
            .map(|i| self.steps(i, vocab))
            .collect()
    }

    /// The subtitle text of each segment: its own `subtitle`, else the cues it overlaps.
    pub fn segment_subtitles(&self) -> Result<Vec<Option<String>>, LessonError> {
        let track = self.subtitle_track()?;
        Ok(self.segment_subtitles_from(track.as_ref()))
    }

    /// The subtitle text of each segment with the cues of `track` (cues being edited, not
    /// yet saved): its own `subtitle`, else the cues it overlaps.
    pub fn segment_subtitles_from(&self, track: Option<&SubtitleTrack>) -> Vec<Option<String>> {
        self.lesson
            .segments
            .iter()
            .map(|seg| {
                seg.subtitle.clone().or_else(|| {
                    track
                        .map(|t| t.text_between(seg.start_secs, seg.end_secs))
                        .filter(|t| !t.is_empty())
                })
            })
            .collect()
    }

    /// Files the lesson names that are not on disk as regular files (missing, or a folder,
    /// FIFO or device, which sous does not read), as (field, path).
    pub fn missing_files(&self) -> Vec<(&'static str, PathBuf)> {
        self.lesson
            .files()
            .into_iter()
            .filter_map(|(field, rel)| rel.map(|r| (field, self.resolve_field(field, r))))
            .filter(|(_, p)| !p.is_file())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{
      "format": "sous.lesson/1",
      "subtitles": "subs.srt",
      "segments": [
        {"start_secs": 0.0, "end_secs": 2.0,
         "steps": [{"step": "take bowl"}, {"step": "put bowl", "provenance": "generated", "model": "m1"}],
         "caption": "take a bowl and set it down"},
        {"start_secs": 2.0, "end_secs": 4.5, "steps": [{"step": "pour milk bowl", "provenance": "edited", "model": "m1"}]}
      ],
      "metadata": {"title": "Cereal", "rating": 5}
    }"#;

    fn load(text: &str) -> Result<Lesson, LessonError> {
        Lesson::from_json(text, Path::new("dir/lesson.json"))
    }

    #[test]
    fn a_save_after_another_writers_keeps_both_versions_and_the_original() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(LESSON_FILE);
        std::fs::write(&path, GOOD).unwrap();
        let original = std::fs::read_to_string(&path).unwrap();
        let mut studio = LoadedLesson::load_unchecked(dir.path()).unwrap();
        let mut cli = LoadedLesson::load_unchecked(dir.path()).unwrap();
        cli.lesson.metadata.title = Some("from the command line".into());
        assert_eq!(cli.save().unwrap(), None);
        studio.lesson.metadata.title = Some("from the studio".into());
        let kept = studio.save().unwrap().expect("the other version is kept");
        let name = kept.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with("lesson.conflict-") && name.ends_with(".json"),
            "{name}"
        );
        let read = |p: &Path| std::fs::read_to_string(p).unwrap();
        assert!(read(&kept).contains("from the command line"));
        assert!(read(&path).contains("from the studio"));
        // The lesson as it was before either is still the backup.
        assert_eq!(read(&crate::fsutil::backup_path(&path)), original);
        // The studio's next save is its own again: no conflict.
        studio.lesson.metadata.title = Some("again".into());
        assert_eq!(studio.save().unwrap(), None);
        assert!(read(&crate::fsutil::backup_path(&path)).contains("from the studio"));
        // A second conflict in the same second gets a name of its own.
        let mut third = LoadedLesson::load_unchecked(dir.path()).unwrap();
        studio.lesson.metadata.title = Some("once more".into());
        studio.save().unwrap();
        third.lesson.metadata.title = Some("third".into());
        let other = third.save().unwrap().unwrap();
        assert_ne!(other, kept);
        assert!(read(&other).contains("once more"));
    }

    #[test]
    fn reads_and_round_trips() {
        let lesson = load(GOOD).unwrap();
        assert_eq!(lesson.segments.len(), 2);
        assert_eq!(
            lesson.segments[0].steps[1].provenance,
            Provenance::Generated
        );
        assert_eq!(lesson.metadata.extra["rating"], 5);
        assert_eq!(load(&lesson.to_json().unwrap()).unwrap(), lesson);
    }

    #[test]
    fn a_steps_probability_and_alternatives_round_trip_and_are_checked() {
        let scored = GOOD.replace(
            r#"{"step": "put bowl", "provenance": "generated", "model": "m1"}"#,
            r#"{"step": "put bowl", "provenance": "generated", "model": "m1", "confidence": 0.41,
               "alternatives": [{"step": "insert bowl", "probability": 0.3}]}"#,
        );
        let lesson = load(&scored).unwrap();
        let entry = &lesson.segments[0].steps[1];
        assert_eq!(entry.confidence, Some(0.41));
        assert_eq!(entry.alternatives[0].step, "insert bowl");
        let again = load(&lesson.to_json().unwrap()).unwrap();
        assert_eq!(again, lesson);
        assert!(lesson.to_json().unwrap().contains(LESSON_FORMAT));
        // Picking the alternative, then the step it replaced: back where it was, edited.
        let picked = entry.with_alternative(0, Some("ana")).unwrap();
        assert_eq!(
            (picked.step.as_str(), picked.provenance, picked.confidence),
            ("insert bowl", Provenance::Edited, Some(0.3))
        );
        assert_eq!(picked.by.as_deref(), Some("ana"));
        let back = picked.with_alternative(0, Some("ana")).unwrap();
        assert_eq!(
            (back.step.as_str(), back.confidence),
            ("put bowl", Some(0.41))
        );
        assert_eq!(back.alternatives, entry.alternatives);
        assert!(entry.with_alternative(1, None).is_none());
        // Out of range, named by field.
        for (bad, at) in [
            (
                scored.replace("0.41", "1.5"),
                "segments[0].steps[1].confidence",
            ),
            (
                scored.replace("0.41", "-0.1"),
                "segments[0].steps[1].confidence",
            ),
            (
                scored.replace("0.3}", "7}"),
                "segments[0].steps[1].alternatives[0].probability",
            ),
            (
                scored.replace("\"probability\": 0.3", "\"p\": 0.3"),
                "segments[0].steps[1].alternatives[0]",
            ),
        ] {
            let e = load(&bad).unwrap_err().to_string();
            assert!(e.contains(at), "{e}");
        }
        let many: Vec<String> = (0..MAX_ALTERNATIVES + 1)
            .map(|_| r#"{"step": "insert bowl", "probability": 0.01}"#.to_string())
            .collect();
        let e = load(&scored.replace(
            r#"[{"step": "insert bowl", "probability": 0.3}]"#,
            &format!("[{}]", many.join(",")),
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("more than a step keeps"), "{e}");
        // Scores keep four decimals, the alternatives most probable first and at most 8.
        let e = StepEntry::new("take cup".into(), Provenance::Generated, Some("m".into())).scored(
            0.123456,
            (0..10)
                .map(|i| Alternative {
                    step: format!("take cup{i}"),
                    probability: i as f32 / 100.0,
                })
                .collect(),
        );
        assert_eq!(e.confidence, Some(0.1235));
        assert_eq!(e.alternatives.len(), MAX_ALTERNATIVES);
        assert_eq!(e.alternatives[0].probability, 0.09);
    }

    #[test]
    fn errors_name_the_file_and_json_path() {
        let cases = [
            (
                GOOD.replace("\"end_secs\": 2.0", "\"end_secs\": \"2\""),
                "segments[0].end_secs",
            ),
            (
                GOOD.replace("sous.lesson/1", "sous.lesson/9"),
                "format: unsupported",
            ),
            (
                GOOD.replace("\"end_secs\": 4.5", "\"end_secs\": 1.0"),
                "segments[1].end_secs: must be after",
            ),
            (
                GOOD.replace(
                    "\"provenance\": \"generated\"",
                    "\"provenance\": \"guessed\"",
                ),
                "segments[0].steps[1].provenance",
            ),
            (
                GOOD.replace(", \"model\": \"m1\"}]}", "}]}"),
                "segments[1].steps[0].model",
            ),
            (
                GOOD.replace("\"caption\"", "\"captoin\""),
                "segments[0].captoin: unknown field",
            ),
            (
                GOOD.replace("\"subs.srt\"", "\"\""),
                "subtitles: the path is empty",
            ),
            (GOOD[..40].to_string(), "EOF"),
            (format!("{GOOD} x"), "trailing"),
            ("{\"segments\": []}".to_string(), "missing field `format`"),
        ];
        for (text, expected) in cases {
            let err = load(&text).unwrap_err().to_string();
            assert!(err.starts_with("dir/lesson.json: "), "{err}");
            assert!(err.contains(expected), "{err} should contain {expected}");
        }
    }

    #[test]
    fn steps_are_checked_against_the_vocabulary() {
        let vocab = Vocabulary::epic100();
        let mut loaded = LoadedLesson::new(PathBuf::from("x/lesson.json"), load(GOOD).unwrap());
        let steps = loaded.check_steps(&vocab).unwrap();
        assert_eq!(steps[1][0].to_string(), "pour milk bowl");
        loaded.lesson.segments[1].steps[0].step = "pour milk bowel".into();
        let err = loaded.check_steps(&vocab).unwrap_err().to_string();
        assert!(
            err.starts_with("x/lesson.json: segments[1].steps[0].step: step 1"),
            "{err}"
        );
        assert!(err.contains("did you mean bowl"), "{err}");
        loaded.lesson.segments[1].steps[0].step = "take bowl, put bowl".into();
        let err = loaded.check_steps(&vocab).unwrap_err().to_string();
        assert!(err.contains("one step per entry"), "{err}");
    }

    #[test]
    fn saves_atomically_and_loads_from_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let mut loaded = LoadedLesson::new(dir.path().join(LESSON_FILE), load(GOOD).unwrap());
        loaded.save().unwrap();
        loaded.lesson.metadata.title = Some("Changed".into());
        loaded.save().unwrap();
        let again = LoadedLesson::load(dir.path()).unwrap();
        assert_eq!(again.lesson.metadata.title.as_deref(), Some("Changed"));
        let backup = LoadedLesson::load(&crate::fsutil::backup_path(&loaded.path)).unwrap();
        assert_eq!(backup.lesson.metadata.title.as_deref(), Some("Cereal"));
        // An invalid lesson is refused before anything is written.
        loaded.lesson.segments[0].end_secs = -1.0;
        assert!(loaded.save().is_err());
        assert_eq!(LoadedLesson::load(dir.path()).unwrap(), again);
        let err = LoadedLesson::load(&dir.path().join("nope"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("nope") && err.contains("no such lesson"),
            "{err}"
        );
    }
}
