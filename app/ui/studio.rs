//! The studio: the state of everything on screen and the frame that draws it.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::Instant;

use egui::{Color32, Key, KeyboardShortcut, Modifiers, RichText};

use super::document::{Autosaved, Document, pending_autosave};
use super::generate::{GenJob, GenMessage};
use super::notices::Notices;
use super::player::{AudioOut, Clock, DecodedAudio, VideoSource, decode_audio_in_background};
use super::preview::{Preview, Scope, Workbench};
use super::recent::Recent;
use crate::lesson::{Lesson, LessonError, LoadedLesson, Provenance, Segment, StepEntry, export};
use crate::media::MediaError;
use crate::model::lesson_gen::Streams;
use crate::steps::Vocabulary;

/// What the studio is opened with.
#[derive(Debug, Clone)]
pub struct StudioOptions {
    /// The lesson (file or folder).
    pub lesson: PathBuf,
    /// The model used by Generate (a `sous train` output folder).
    pub model: Option<PathBuf>,
    /// Play sound through the default output device.
    pub audio: bool,
    /// The EPIC-KITCHENS-100 class lists (else the built-in vocabulary).
    pub epic_dir: Option<PathBuf>,
    /// Where recent lessons are remembered (None: not remembered).
    pub recent_file: Option<PathBuf>,
    /// Where settings such as the Whisper folder are remembered (None: not remembered).
    pub settings_file: Option<PathBuf>,
    /// The scene used when the lesson names none.
    pub default_scene: Option<PathBuf>,
    /// The Whisper weights for speech to text (a folder; optional).
    pub whisper: Option<PathBuf>,
    /// Where fine-tuned models are written (None: fine-tuning is off).
    pub models_dir: Option<PathBuf>,
    /// The bundled model, offered in the Model menu beside the others.
    pub bundled_model: Option<PathBuf>,
}

/// The file dialogs the studio asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pick {
    OpenLesson,
    SaveLessonAs,
    NewFromVideo,
    ImportEpic,
    ImportYouCook,
    ExportStepsCsv,
    ExportStepsJson,
    ExportPlanCsv,
    /// A folder for the plan as ROS 2 plays it (JointTrajectory YAML/JSON, MCAP) and CSV.
    ExportPlanRobot,
    WhisperFolder,
}

/// Answers a file dialog: the path chosen, or None when cancelled.
pub type Picker = Box<dyn FnMut(Pick, &Path) -> Option<PathBuf>>;

/// A file dialog through rfd (the desktop's portal).
pub fn rfd_picker() -> Picker {
    Box::new(|pick, dir| {
        let d = rfd::FileDialog::new().set_directory(dir);
        match pick {
            Pick::OpenLesson => d
                .add_filter("Lesson", &["json"])
                .set_title("Open a lesson")
                .pick_file(),
            Pick::SaveLessonAs => d
                .add_filter("Lesson", &["json"])
                .set_file_name("lesson.json")
                .save_file(),
            Pick::NewFromVideo => d
                .add_filter("Video", &["mp4", "mkv", "webm", "mov", "avi"])
                .set_title("New lesson from a video")
                .pick_file(),
            Pick::ImportEpic => d.add_filter("EPIC-KITCHENS CSV", &["csv"]).pick_file(),
            Pick::ImportYouCook => d.add_filter("YouCookII JSON", &["json"]).pick_file(),
            Pick::ExportStepsCsv => d
                .add_filter("CSV", &["csv"])
                .set_file_name("steps.csv")
                .save_file(),
            Pick::ExportStepsJson => d
                .add_filter("JSON", &["json"])
                .set_file_name("steps.json")
                .save_file(),
            Pick::ExportPlanCsv => d
                .add_filter("CSV", &["csv"])
                .set_file_name("trajectory.csv")
                .save_file(),
            Pick::ExportPlanRobot => d
                .set_title("A folder for the robot's trajectory (ROS 2 JointTrajectory, MCAP, CSV)")
                .pick_folder(),
            Pick::WhisperFolder => d
                .set_title(
                    "A folder with Whisper's config.json, model.safetensors and tokenizer.json",
                )
                .pick_folder(),
        }
    })
}

/// A segment edge being dragged on the timeline.
#[derive(Debug, Clone, Copy)]
pub(super) struct EdgeDrag {
    pub segment: usize,
    pub end: bool,
}

/// The whole studio.
pub struct Studio {
    pub doc: Document,
    pub vocab: Arc<Vocabulary>,
    pub selected: Option<usize>,
    pub clock: Clock,
    pub video: Option<VideoSource>,
    audio_rx: Option<Receiver<Result<DecodedAudio, MediaError>>>,
    pub waveform: Vec<[f32; 2]>,
    pub show_subtitles: bool,
    pub show_help: bool,
    pub workbench: Option<Arc<Workbench>>,
    pub preview: Preview,
    /// egui's wgpu device, which the preview draws on when there is one.
    gpu: Option<egui_wgpu::RenderState>,
    pub notices: Notices,
    pub model_dir: Option<PathBuf>,
    /// The model in use and its scores, for the status bar.
    pub model_summary: Option<String>,
    pub generation: Option<GenJob>,
    pub teacher: super::teacher::Teacher,
    pub finetune: super::finetune::FineTune,
    pub picker: Picker,
    pub options: StudioOptions,
    pub recent: Recent,
    pub(super) drag: Option<EdgeDrag>,
    /// Where the timeline's segment lane was drawn and the duration it spans (for tests).
    pub timeline_lane: Option<(egui::Rect, f64)>,
    /// Where the cue lane was drawn (teacher mode) and the duration it spans (for tests).
    pub cue_lane: Option<(egui::Rect, f64)>,
    pub pending_restore: Option<Autosaved>,
    /// The last text edit (label, segment or cue, time) for merging keystrokes into one undo.
    last_text_edit: Option<(String, usize, Instant)>,
    /// Frame times of the last frames (seconds), for the status bar and `--bench-frames`.
    pub frame_secs: Vec<f64>,
    last_frame: Option<Instant>,
    /// Why the last lesson asked for could not be opened (`None` once one is open).
    pub open_error: Option<String>,
    /// A lesson waiting for the user to allow the files it names outside its folder.
    pub confirm_outside: Option<(PathBuf, Vec<crate::lesson::trust::Outside>)>,
}

impl Studio {
    /// Opens the studio on `options.lesson`. Never fails: what cannot be opened becomes a
    /// message and an empty lesson.
    pub fn new(options: StudioOptions) -> Self {
        let mut notices = Notices::default();
        let vocab = match Vocabulary::load_or_default(options.epic_dir.as_deref()) {
            Ok(v) => v,
            Err(e) => {
                notices.error(format!(
                    "{e}; using the shipped EPIC-KITCHENS-100 class lists"
                ));
                Vocabulary::epic100()
            }
        };
        let recent = Recent::load(options.recent_file.clone());
        let model_dir = options.model.clone();
        let empty = LoadedLesson {
            path: options.lesson.clone(),
            lesson: Lesson::new(),
        };
        let mut studio = Self {
            doc: Document::new(empty),
            vocab: Arc::new(vocab),
            selected: None,
            clock: Clock::new(1.0),
            video: None,
            audio_rx: None,
            waveform: Vec::new(),
            show_subtitles: true,
            show_help: false,
            workbench: None,
            preview: Preview::new(None, None),
            gpu: None,
            notices,
            model_summary: None,
            model_dir,
            generation: None,
            teacher: super::teacher::Teacher::default(),
            finetune: super::finetune::FineTune::default(),
            picker: rfd_picker(),
            recent,
            drag: None,
            timeline_lane: None,
            cue_lane: None,
            pending_restore: None,
            last_text_edit: None,
            frame_secs: Vec::new(),
            last_frame: None,
            open_error: None,
            confirm_outside: None,
            options,
        };
        // The Whisper folder given, else the one chosen last (if it is still one).
        let remembered = crate::settings::Settings::load(studio.options.settings_file.as_deref())
            .whisper_dir
            .filter(|d| crate::features::whisper::Layout::of(d).is_ok());
        if let Some(dir) = studio.options.whisper.clone().or(remembered) {
            studio.set_whisper_dir(dir);
        }
        let lesson = studio.options.lesson.clone();
        studio.open_path(&lesson);
        match &studio.model_dir {
            Some(dir) if !dir.join("config.json").is_file() => {
                studio.notices.warn(format!(
                    "{}: no model there (config.json is missing); Generate is off until one is chosen",
                    dir.display()
                ));
                studio.model_dir = None;
            }
            None => studio.notices.info(
                "No model loaded: Generate needs one (`sous studio --model DIR`, a `sous train` output)",
            ),
            Some(dir) => studio.model_summary = crate::model::finetune::model_summary(dir),
        }
        studio
    }

    /// Opens a lesson, replacing the current one (which is autosaved first, with a take
    /// being recorded stopped and kept as its narration).
    pub fn open_path(&mut self, path: &Path) {
        self.stop_recording();
        self.autosave_now();
        self.confirm_outside = None;
        match LoadedLesson::load_with_settings(path, self.options.settings_file.as_deref()) {
            Ok(loaded) => self.open_loaded(loaded),
            Err(e) => {
                let message = e.to_string();
                if let LessonError::Outside { path, files } = e {
                    self.notices.warn(format!("not opened yet: {message}"));
                    self.confirm_outside = Some((path, files));
                } else {
                    self.notices
                        .error(format!("cannot open the lesson: {message}"));
                    if self.doc.lesson().segments.is_empty() && self.workbench.is_none() {
                        self.attach_media();
                    }
                }
                self.open_error = Some(message);
            }
        }
    }

    /// Opens a lesson that was read (its files' places checked or allowed).
    fn open_loaded(&mut self, loaded: LoadedLesson) {
        self.pending_restore = match pending_autosave(
            &loaded,
            self.options.settings_file.as_deref(),
        ) {
            Some(Ok(lesson)) => {
                // The path is in the status bar; the message stays the same wherever the
                // lesson lives.
                self.notices.warn(
                    "This lesson has unsaved edits from an earlier session: restore or discard them (top right)",
                );
                Some(lesson)
            }
            Some(Err(e)) => {
                self.notices
                    .warn(format!("an autosave was found but cannot be read: {e}"));
                None
            }
            None => None,
        };
        self.recent.add(&loaded.path);
        self.open_error = None;
        self.set_document(Document::new(loaded));
    }

    /// The user's answer to "this lesson names files outside its folder": open it (and
    /// remember that these files are allowed for it), or not.
    pub fn answer_outside(&mut self, open: bool) {
        let Some((path, files)) = self.confirm_outside.take() else {
            return;
        };
        if !open {
            return;
        }
        let allowed: Vec<PathBuf> = files.iter().map(|o| o.path.clone()).collect();
        crate::lesson::trust::allow(self.options.settings_file.as_deref(), &path, &allowed);
        match LoadedLesson::load_unchecked(&path) {
            Ok(loaded) => {
                // The file may have changed since the question: only what was shown is allowed.
                let settings =
                    crate::settings::Settings::load(self.options.settings_file.as_deref());
                let new: Vec<_> = crate::lesson::trust::outside_files(&loaded, &settings)
                    .into_iter()
                    .filter(|o| !allowed.contains(&o.path))
                    .collect();
                if new.is_empty() {
                    self.open_loaded(loaded);
                } else {
                    self.confirm_outside = Some((path, new));
                }
            }
            Err(e) => {
                self.notices.error(format!("cannot open the lesson: {e}"));
                self.open_error = Some(e.to_string());
            }
        }
    }

    /// The question asked by [`Self::answer_outside`], as a modal window.
    fn outside_ui(&mut self, ctx: &egui::Context) {
        let Some((path, files)) = &self.confirm_outside else {
            return;
        };
        let mut answer = None;
        egui::Modal::new(egui::Id::unique("sous").with("confirm outside")).show(ctx, |ui| {
            ui.set_max_width(560.0);
            ui.heading("Open a lesson that names files outside its folder?");
            ui.label(path.display().to_string());
            ui.add_space(6.0);
            for o in files {
                ui.label(format!("{}: {}", o.field, o.path.display()));
            }
            ui.add_space(6.0);
            ui.label(
                "A lesson can name any file you can read. Open it only if you trust where \
                 it came from; these files are then allowed for this lesson.",
            );
            ui.horizontal(|ui| {
                if ui.button("Open it").clicked() {
                    answer = Some(true);
                }
                if ui.button("Cancel").clicked() {
                    answer = Some(false);
                }
            });
        });
        if let Some(open) = answer {
            self.answer_outside(open);
        }
    }

    fn set_document(&mut self, doc: Document) {
        // Work on the previous lesson must not land in this one.
        if let Some(job) = self.generation.take() {
            job.cancel();
            self.notices
                .info("generation stopped: another lesson was opened");
        }
        if self.teacher.transcription.take().is_some() {
            self.notices
                .info("speech to text stopped: another lesson was opened");
        }
        self.doc = doc;
        self.selected = (!self.doc.lesson().segments.is_empty()).then_some(0);
        self.last_text_edit = None;
        self.teacher.selected_cue = None;
        self.teacher.last_take = None;
        if let Some(e) = self.doc.cues_error() {
            self.notices.warn(format!("no subtitles: {e}"));
        }
        self.attach_media();
    }

    /// Opens the lesson's video, audio, subtitles and scene, each failure a message.
    fn attach_media(&mut self) {
        self.video = None;
        self.audio_rx = None;
        self.waveform.clear();
        let loaded = self.doc.loaded.clone();
        let lesson = &loaded.lesson;
        if let Some(rel) = &lesson.video {
            let path = loaded.resolve(rel);
            match VideoSource::open(&path) {
                Ok(v) => {
                    if v.probe.audio.is_some() && lesson.audio.is_none() {
                        self.audio_rx = Some(decode_audio_in_background(path.clone()));
                    }
                    self.video = Some(v);
                }
                Err(e) => self.notices.error(format!("cannot play the video: {e}")),
            }
        }
        if let Some(rel) = &lesson.audio {
            self.audio_rx = Some(decode_audio_in_background(loaded.resolve(rel)));
        }
        let scene = lesson
            .scene
            .as_ref()
            .map(|s| loaded.resolve(s))
            .or_else(|| self.options.default_scene.clone());
        self.workbench = match scene {
            Some(path) => match Workbench::load(&path, Arc::clone(&self.vocab)) {
                Ok(w) => Some(Arc::new(w)),
                Err(e) => {
                    self.notices
                        .warn(format!("no arm preview: the scene cannot be loaded: {e}"));
                    None
                }
            },
            None => {
                self.notices
                    .info("The lesson names no scene: the arm preview is off");
                None
            }
        };
        self.preview = Preview::new(self.workbench.as_deref(), self.gpu.clone());
        let duration = self.duration_secs();
        self.clock = Clock::new(duration);
    }

    /// Draws the preview on egui's own wgpu device (the window's, kittest's, the
    /// screenshot's) instead of a device of its own.
    pub fn set_gpu(&mut self, gpu: Option<egui_wgpu::RenderState>) {
        let scope = self.preview.scope;
        self.gpu = gpu;
        self.preview = Preview::new(self.workbench.as_deref(), self.gpu.clone());
        self.preview.scope = scope;
    }

    pub fn has_gpu(&self) -> bool {
        self.gpu.is_some()
    }

    /// The length of the timeline: the video's, else the end of the last segment or cue.
    pub fn duration_secs(&self) -> f64 {
        if let Some(v) = &self.video
            && v.probe.duration_secs > 0.0
        {
            return v.probe.duration_secs;
        }
        let seg = self
            .doc
            .lesson()
            .segments
            .iter()
            .map(|s| s.end_secs)
            .fold(0.0, f64::max);
        let cue = self
            .doc
            .cues()
            .and_then(|t| t.cues().iter().map(|c| c.end_secs).reduce(f64::max))
            .unwrap_or(0.0);
        let sound = self.waveform.len() as f64 / super::player::waveform_rate();
        seg.max(cue).max(sound).max(1.0)
    }

    /// The duration of a video frame (the snapping step of the timeline).
    pub fn frame_step_secs(&self) -> f64 {
        self.video
            .as_ref()
            .map_or(1.0 / 30.0, VideoSource::frame_secs)
    }

    /// `t` snapped to the nearest frame.
    pub fn snap(&self, t: f64) -> f64 {
        let step = self.frame_step_secs();
        ((t / step).round() * step).clamp(0.0, self.duration_secs())
    }

    // ---- edits -------------------------------------------------------------------------

    /// A text edit merged with the previous keystrokes of the same field into one undo step.
    pub(super) fn text_edit(&mut self, label: &str, segment: usize, f: impl FnOnce(&mut Lesson)) {
        let merge = self.merges_text_edit(label, segment) && self.doc.undo_label() == Some(label);
        if merge {
            f(self.doc.lesson_mut_untracked());
        } else {
            self.doc.edit(label, f);
        }
        self.note_text_edit(label, segment);
    }

    /// Whether a keystroke in field `label` of item `index` continues the last text edit.
    pub(super) fn merges_text_edit(&self, label: &str, index: usize) -> bool {
        self.last_text_edit
            .as_ref()
            .is_some_and(|(l, s, at)| l == label && *s == index && at.elapsed().as_secs_f64() < 2.0)
    }

    pub(super) fn note_text_edit(&mut self, label: &str, index: usize) {
        self.last_text_edit = Some((label.to_string(), index, Instant::now()));
    }

    /// The next text edit starts a new undo step.
    pub(super) fn end_text_merge(&mut self) {
        self.last_text_edit = None;
    }

    pub(super) fn edit(&mut self, label: &str, f: impl FnOnce(&mut Lesson)) {
        self.last_text_edit = None;
        self.doc.edit(label, f);
    }

    pub fn undo(&mut self) {
        self.last_text_edit = None;
        let audio = self.doc.lesson().audio.clone();
        if !self.doc.undo() {
            return;
        }
        self.after_history_step(audio);
    }

    pub fn redo(&mut self) {
        self.last_text_edit = None;
        let audio = self.doc.lesson().audio.clone();
        if !self.doc.redo() {
            return;
        }
        self.after_history_step(audio);
    }

    /// After undo or redo: the selections stay in range, and a narration that changed plays.
    fn after_history_step(&mut self, audio_before: Option<String>) {
        self.clamp_selection();
        let n = self.doc.cues().map_or(0, |c| c.cues().len());
        self.teacher.selected_cue = self.teacher.selected_cue.filter(|&i| i < n);
        if self.doc.lesson().audio != audio_before {
            self.reattach_sound();
        }
    }

    /// Plays and draws the lesson's narration, else the video's own sound.
    pub(super) fn reattach_sound(&mut self) {
        self.waveform.clear();
        let loaded = &self.doc.loaded;
        let source = match (&loaded.lesson.audio, &self.video) {
            (Some(rel), _) => Some(loaded.resolve(rel)),
            (None, Some(v)) if v.probe.audio.is_some() => Some(v.path.clone()),
            _ => None,
        };
        match source {
            Some(path) => self.set_audio_source(decode_audio_in_background(path)),
            None => {
                self.clock.detach_audio();
                self.audio_rx = None;
            }
        }
    }

    fn clamp_selection(&mut self) {
        let n = self.doc.lesson().segments.len();
        self.selected = match self.selected {
            _ if n == 0 => None,
            Some(i) => Some(i.min(n - 1)),
            None => Some(0),
        };
    }

    /// Where a new span (segment or cue) fits at the playhead: from it, at most `max_secs`,
    /// up to the next of `spans` (start, end) or the end of the timeline, on frames.
    /// `Err(Some(i))`: the playhead is inside span `i`; `Err(None)`: there is no room.
    pub(super) fn room_at_playhead(
        &self,
        spans: &[(f64, f64)],
        max_secs: f64,
    ) -> Result<(f64, f64), Option<usize>> {
        let t = self.snap(self.clock.position_secs());
        if let Some(i) = spans.iter().position(|&(s, e)| t >= s && t < e) {
            return Err(Some(i));
        }
        let next = spans
            .iter()
            .map(|&(s, _)| s)
            .filter(|&s| s > t)
            .fold(self.duration_secs(), f64::min);
        let end = self.snap((t + max_secs).min(next));
        if end - t < self.frame_step_secs() * 0.5 {
            return Err(None);
        }
        Ok((t, end))
    }

    /// Adds a segment at the playhead: up to 3 s long, in the gap it falls in.
    pub fn add_segment(&mut self) {
        let spans: Vec<(f64, f64)> = (self.doc.lesson().segments.iter())
            .map(|s| (s.start_secs, s.end_secs))
            .collect();
        let (t, end) = match self.room_at_playhead(&spans, 3.0) {
            Ok(room) => room,
            Err(Some(i)) => {
                self.notices.info(format!(
                    "the playhead is inside segment {}: split it (Edit > Split) or move the playhead",
                    i + 1
                ));
                return;
            }
            Err(None) => {
                self.notices.info("no room for a segment at the playhead");
                return;
            }
        };
        let segment = Segment {
            start_secs: t,
            end_secs: end,
            steps: Vec::new(),
            caption: None,
            subtitle: None,
        };
        let mut index = 0;
        self.edit("add segment", |l| {
            index = l.segments.iter().filter(|s| s.start_secs < t).count();
            l.segments.insert(index, segment);
        });
        self.selected = Some(index);
    }

    /// Splits the selected segment at the playhead; the steps stay with the first part.
    pub fn split_segment(&mut self) {
        let Some(i) = self.selected else { return };
        let t = self.snap(self.clock.position_secs());
        let Some(s) = self.doc.lesson().segments.get(i) else {
            return;
        };
        if !(t > s.start_secs && t < s.end_secs) {
            self.notices
                .info("move the playhead inside the selected segment to split it");
            return;
        }
        self.edit("split segment", |l| {
            let mut second = l.segments[i].clone();
            l.segments[i].end_secs = t;
            second.start_secs = t;
            second.steps.clear();
            second.caption = None;
            second.subtitle = None;
            l.segments.insert(i + 1, second);
        });
    }

    /// Merges the selected segment with the next one.
    pub fn merge_segment(&mut self) {
        let Some(i) = self.selected else { return };
        if i + 1 >= self.doc.lesson().segments.len() {
            self.notices
                .info("the selected segment has no next segment to merge with");
            return;
        }
        self.edit("merge segments", |l| {
            let next = l.segments.remove(i + 1);
            let seg = &mut l.segments[i];
            seg.end_secs = seg.end_secs.max(next.end_secs);
            seg.steps.extend(next.steps);
            seg.caption = match (seg.caption.take(), next.caption) {
                (Some(a), Some(b)) => Some(format!("{a}; {b}")),
                (a, b) => a.or(b),
            };
            seg.subtitle = match (seg.subtitle.take(), next.subtitle) {
                (Some(a), Some(b)) => Some(format!("{a} {b}")),
                (a, b) => a.or(b),
            };
        });
    }

    pub fn delete_segment(&mut self) {
        let Some(i) = self.selected else { return };
        if i >= self.doc.lesson().segments.len() {
            return;
        }
        self.edit("delete segment", |l| {
            l.segments.remove(i);
        });
        self.clamp_selection();
    }

    pub fn select(&mut self, index: usize) {
        if index < self.doc.lesson().segments.len() {
            self.selected = Some(index);
        }
    }

    pub fn select_next(&mut self, forward: bool) {
        let n = self.doc.lesson().segments.len();
        if n == 0 {
            return;
        }
        self.selected = Some(match self.selected {
            None => 0,
            Some(i) if forward => (i + 1) % n,
            Some(i) => (i + n - 1) % n,
        });
        if let Some(i) = self.selected {
            let t = self.doc.lesson().segments[i].start_secs;
            self.clock.seek(t);
        }
    }

    /// Sets the steps of a segment from the editor; a generated step that is changed
    /// becomes `edited`.
    pub fn set_step(&mut self, segment: usize, index: usize, text: String) {
        self.edit("edit step", |l| {
            if let Some(e) = l
                .segments
                .get_mut(segment)
                .and_then(|s| s.steps.get_mut(index))
                && e.step != text
            {
                e.step = text;
                if e.provenance == Provenance::Generated {
                    e.provenance = Provenance::Edited;
                }
            }
        });
    }

    pub fn add_step(&mut self, segment: usize, text: &str) {
        self.edit("add step", |l| {
            if let Some(s) = l.segments.get_mut(segment) {
                s.steps.push(StepEntry {
                    step: text.to_string(),
                    provenance: Provenance::Manual,
                    model: None,
                });
            }
        });
    }

    pub fn delete_step(&mut self, segment: usize, index: usize) {
        self.edit("delete step", |l| {
            if let Some(s) = l.segments.get_mut(segment)
                && index < s.steps.len()
            {
                s.steps.remove(index);
            }
        });
    }

    /// Moves step `from` of a segment to position `to` (before the step now there).
    pub fn move_step(&mut self, segment: usize, from: usize, to: usize) {
        self.edit("reorder steps", |l| {
            if let Some(s) = l.segments.get_mut(segment)
                && from < s.steps.len()
            {
                let step = s.steps.remove(from);
                let to = if to > from { to - 1 } else { to };
                s.steps.insert(to.min(s.steps.len()), step);
            }
        });
    }

    // ---- generation --------------------------------------------------------------------

    /// Starts generating the steps of one segment (`Some`, replacing its steps) or of all
    /// (keeping segments a person wrote or edited).
    pub fn generate(&mut self, segment: Option<usize>) {
        self.generate_streams(segment, Streams::All);
    }

    /// [`Self::generate`] reading only `streams` of the lesson.
    pub fn generate_streams(&mut self, segment: Option<usize>, streams: Streams) {
        if self.generation.is_some() {
            return;
        }
        let Some(model) = self.model_dir.clone() else {
            self.notices.warn(
                "no model: start the studio with `--model DIR` (a `sous train` output folder)",
            );
            return;
        };
        // Generation replaces steps: keep an autosave of the lesson as it was.
        self.autosave_now();
        let (segments, overwrite) = match segment {
            Some(i) => (vec![i], true),
            None => ((0..self.doc.lesson().segments.len()).collect(), false),
        };
        self.generation = Some(GenJob::start(
            model,
            self.doc.loaded.clone(),
            self.doc.cues().cloned(),
            segments,
            overwrite,
            streams,
            Arc::clone(&self.vocab),
        ));
    }

    /// Applies what the generation job has finished. `block` waits for it to end.
    pub fn poll_generation(&mut self, block: bool) {
        loop {
            let Some(job) = &mut self.generation else {
                return;
            };
            let messages = if block {
                job.wait_message().into_iter().collect()
            } else {
                job.poll()
            };
            if messages.is_empty() {
                return;
            }
            let mut done = false;
            for m in messages {
                match m {
                    GenMessage::Segment { index, steps } => {
                        if let Some(job) = &mut self.generation {
                            job.generated += 1;
                        }
                        self.edit("generate steps", |l| {
                            if let Some(s) = l.segments.get_mut(index) {
                                s.steps = steps;
                            }
                        });
                    }
                    GenMessage::Kept { .. } => {
                        if let Some(job) = &mut self.generation {
                            job.kept += 1;
                        }
                    }
                    GenMessage::Finished => {
                        if let Some(job) = &self.generation {
                            let kept = if job.kept > 0 {
                                format!(
                                    "; kept {} segment(s) with steps a person wrote or edited",
                                    job.kept
                                )
                            } else {
                                String::new()
                            };
                            self.notices.info(format!(
                                "generated the steps of {} segment(s){kept}",
                                job.generated
                            ));
                        }
                        done = true;
                    }
                    GenMessage::Cancelled => {
                        self.notices.info("generation cancelled");
                        done = true;
                    }
                    GenMessage::Failed(e) => {
                        self.notices.error(format!("generation failed: {e}"));
                        done = true;
                    }
                    GenMessage::Progress { .. } => {}
                }
            }
            if done {
                self.generation = None;
                return;
            }
            if !block {
                return;
            }
        }
    }

    // ---- files -------------------------------------------------------------------------

    pub fn save(&mut self) {
        match self.doc.save() {
            Ok(()) => self
                .notices
                .info(format!("saved {}", self.doc.path().display())),
            Err(e) => self.notices.error(format!("not saved: {e}")),
        }
    }

    pub fn save_as(&mut self, path: &Path) {
        match self.doc.save_as(path) {
            Ok(()) => {
                // Files the lesson named before it moved stay the user's choice.
                crate::lesson::trust::allow_its_files(
                    self.options.settings_file.as_deref(),
                    &self.doc.loaded,
                );
                self.recent.add(path);
                self.notices.info(format!("saved {}", path.display()));
            }
            Err(e) => self.notices.error(format!("not saved: {e}")),
        }
    }

    /// Writes the autosave now (before anything risky). Failures are messages.
    pub fn autosave_now(&mut self) {
        // An earlier session's autosave on offer is kept until the user chooses.
        if self.pending_restore.is_some() {
            return;
        }
        if let Err(e) = self.doc.autosave(true) {
            self.notices.error(format!("autosave failed: {e}"));
        }
    }

    /// A new lesson beside a video (`<video>.lesson.json`), opened at once.
    pub fn new_from_video(&mut self, video: &Path) {
        let stem = video.file_stem().unwrap_or_default().to_string_lossy();
        let path = video.with_file_name(format!("{stem}.lesson.json"));
        if path.exists() {
            self.notices.warn(format!(
                "{} exists: opened it instead of making a new lesson",
                path.display()
            ));
            self.open_path(&path);
            return;
        }
        let mut lesson = Lesson::new();
        lesson.video = video.file_name().map(|n| n.to_string_lossy().into_owned());
        for ext in ["srt", "vtt"] {
            let subs = video.with_extension(ext);
            if subs.is_file() {
                lesson.subtitles = subs.file_name().map(|n| n.to_string_lossy().into_owned());
                break;
            }
        }
        lesson.metadata.title = Some(stem.to_string());
        let loaded = LoadedLesson { path, lesson };
        match loaded.save() {
            Ok(()) => self.open_path(&loaded.path),
            Err(e) => self.notices.error(format!("cannot create the lesson: {e}")),
        }
    }

    /// Imports the segments of this lesson's video from annotations (EPIC CSV, sous's own
    /// EPIC CSV export, or YouCookII JSON), appended as an undoable edit.
    pub fn import_segments(&mut self, path: &Path, youcook: bool) {
        let video_stem = self
            .doc
            .lesson()
            .video
            .as_deref()
            .and_then(|v| Path::new(v).file_stem())
            .map(|s| s.to_string_lossy().into_owned());
        let wanted = video_stem.as_deref();
        let imported = if youcook {
            crate::data::youcook_clips(path, None).and_then(|clips| {
                let (id, chosen) =
                    crate::data::of_video(&clips, |c| c.video_id.as_str(), wanted, path)?;
                Ok((id, crate::data::segments_from_clips(&chosen)))
            })
        } else {
            let probe = self
                .video
                .as_ref()
                .map(|v| (v.probe.frames, v.probe.duration_secs));
            crate::data::read_epic_rows(path, &self.vocab, false).and_then(|rows| {
                let (id, chosen) =
                    crate::data::of_video(&rows, |r| r.video_id.as_str(), wanted, path)?;
                // The rows are bounded by the lesson's video when they are of it.
                if let Some((frames, duration)) =
                    probe.filter(|(f, _)| *f > 0 && wanted == Some(id.as_str()))
                {
                    crate::data::check_rows_within(&chosen, path, frames, duration)?;
                }
                Ok((id, crate::data::segments_from_rows(&chosen)))
            })
        };
        let (id, segments) = match imported {
            Ok(found) => found,
            Err(e) => {
                self.notices.error(format!("cannot import: {e}"));
                return;
            }
        };
        let n = segments.len();
        self.edit("import segments", |l| {
            l.segments.extend(segments);
            l.segments
                .sort_by(|a, b| a.start_secs.total_cmp(&b.start_secs));
        });
        self.clamp_selection();
        self.notices.info(format!(
            "imported {n} segment(s) of video {id} from {}",
            path.display()
        ));
    }

    pub fn export_steps(&mut self, path: &Path, json: bool) {
        let lesson = self.doc.lesson();
        let video_id = lesson
            .video
            .as_deref()
            .and_then(|v| Path::new(v).file_stem())
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| self.doc.loaded.name());
        let fps = self
            .video
            .as_ref()
            .map(|v| v.probe.fps)
            .filter(|f| f.is_finite() && *f > 0.0)
            .unwrap_or(export::DEFAULT_FPS);
        let text = if json {
            export::steps_json(lesson, &self.vocab)
        } else {
            export::steps_csv(lesson, &video_id, fps, &self.vocab)
        };
        self.write_export(path, text);
    }

    pub fn export_plan(&mut self, path: &Path) {
        let text = match &self.preview.plan {
            Some(plan) => Ok(plan.to_csv()),
            None => Err("there is no plan to export: the preview has not planned any steps".into()),
        };
        self.write_export(path, text);
    }

    /// The preview's plan for the robot: `trajectory.csv`, `joint_trajectory.yaml` and
    /// `.json` (trajectory_msgs/msg/JointTrajectory) and `trajectory.mcap`, in `dir`.
    pub fn export_plan_for_robot(&mut self, dir: &Path) {
        let Some(plan) = &self.preview.plan else {
            self.notices.error(format!(
                "{}: not exported: there is no plan to export: the preview has not planned any steps",
                dir.display()
            ));
            return;
        };
        let frame = self
            .workbench
            .as_ref()
            .and_then(|w| w.robot.root.map(|r| w.robot.links[r].name.clone()))
            .unwrap_or_default();
        match crate::motion::ros::export(plan, &frame, dir) {
            Ok(done) => self.notices.info(format!(
                "exported {} trajectory points and {} gripper commands into {}",
                done.points,
                done.gripper_commands,
                dir.display()
            )),
            Err(e) => self
                .notices
                .error(format!("{}: not exported: {e}", dir.display())),
        }
    }

    fn write_export(&mut self, path: &Path, text: Result<String, String>) {
        let result = text.and_then(|t| {
            crate::fsutil::write_atomic(path, t.as_bytes(), Default::default())
                .map_err(|e| e.to_string())
        });
        match result {
            Ok(()) => self.notices.info(format!("exported {}", path.display())),
            Err(e) => self
                .notices
                .error(format!("{}: not exported: {e}", path.display())),
        }
    }

    /// Asks the picker for a path and acts on it.
    pub fn pick(&mut self, pick: Pick) {
        let dir = self.doc.loaded.dir();
        let Some(path) = (self.picker)(pick, &dir) else {
            return;
        };
        match pick {
            Pick::OpenLesson => self.open_path(&path),
            Pick::SaveLessonAs => self.save_as(&path),
            Pick::NewFromVideo => self.new_from_video(&path),
            Pick::ImportEpic => self.import_segments(&path, false),
            Pick::ImportYouCook => self.import_segments(&path, true),
            Pick::ExportStepsCsv => self.export_steps(&path, false),
            Pick::ExportStepsJson => self.export_steps(&path, true),
            Pick::ExportPlanCsv => self.export_plan(&path),
            Pick::ExportPlanRobot => self.export_plan_for_robot(&path),
            Pick::WhisperFolder => self.set_whisper_dir(path),
        }
    }

    // ---- the frame ---------------------------------------------------------------------

    /// Background work: decoded audio, the preview's plan and simulation, generation.
    pub fn poll_background(&mut self, ctx: &egui::Context) {
        if let Some(rx) = &self.audio_rx
            && let Ok(decoded) = rx.try_recv()
        {
            self.audio_rx = None;
            match decoded {
                Ok(audio) => {
                    if self.options.audio {
                        match AudioOut::new(&audio.samples) {
                            Ok(out) => self.clock.attach_audio(Box::new(out)),
                            Err(e) => self.notices.warn(e),
                        }
                    }
                    self.waveform = audio.waveform;
                    // A narration may be longer than the video or the cues.
                    self.clock.duration_secs = self.duration_secs();
                }
                Err(e) => self.notices.warn(format!("no sound: {e}")),
            }
            ctx.request_repaint();
        }
        if let Some(wb) = &self.workbench {
            let wb = Arc::clone(wb);
            if self.preview.poll(&wb) {
                ctx.request_repaint();
            }
        }
        self.poll_generation(false);
        self.poll_teacher();
        self.poll_fine_tune(false);
    }

    /// Plays and draws the sound that `rx` decodes (the video's, or a narration).
    pub(super) fn set_audio_source(&mut self, rx: Receiver<Result<DecodedAudio, MediaError>>) {
        self.clock.detach_audio();
        self.audio_rx = Some(rx);
    }

    /// Waits for all background work (screenshots, tests).
    pub fn wait_background(&mut self) {
        if let Some(rx) = self.audio_rx.take() {
            match rx.recv() {
                Ok(Ok(audio)) => {
                    self.waveform = audio.waveform;
                    self.clock.duration_secs = self.duration_secs();
                }
                Ok(Err(e)) => self.notices.warn(format!("no sound: {e}")),
                Err(_) => {}
            }
        }
        self.request_preview();
        if let Some(wb) = &self.workbench {
            let wb = Arc::clone(wb);
            self.preview.wait(&wb);
        }
        self.poll_generation(true);
        self.poll_transcription(true);
        self.poll_fine_tune(true);
    }

    /// The steps the preview should play, and the task that decides success.
    fn preview_steps(&self) -> (String, Option<String>) {
        let lesson = self.doc.lesson();
        let task = lesson
            .metadata
            .extra
            .get("task")
            .and_then(|v| v.as_str())
            .map(str::to_string);
        let steps: Vec<&str> = match (self.preview.scope, self.selected) {
            (Scope::Segment, Some(i)) => lesson
                .segments
                .get(i)
                .map(|s| s.steps.iter().map(|e| e.step.as_str()).collect())
                .unwrap_or_default(),
            (Scope::Segment, None) => Vec::new(),
            (Scope::Lesson, _) => lesson
                .segments
                .iter()
                .flat_map(|s| s.steps.iter().map(|e| e.step.as_str()))
                .collect(),
        };
        let task = (self.preview.scope == Scope::Lesson)
            .then_some(task)
            .flatten();
        (steps.join(", "), task)
    }

    /// The steps of each segment before the selected one (segment scope): the preview starts
    /// where they leave the kitchen.
    fn preview_before(&self) -> Vec<String> {
        match (self.preview.scope, self.selected) {
            (Scope::Segment, Some(i)) => self.doc.lesson().segments
                [..i.min(self.doc.lesson().segments.len())]
                .iter()
                .map(|s| {
                    s.steps
                        .iter()
                        .map(|e| e.step.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .collect(),
            _ => Vec::new(),
        }
    }

    pub(super) fn request_preview(&mut self) {
        let (steps, task) = self.preview_steps();
        let before = self.preview_before();
        if let Some(wb) = &self.workbench {
            let wb = Arc::clone(wb);
            self.preview.request(&wb, &steps, task, &before);
        }
    }

    /// Keyboard shortcuts (not while a text field has the keyboard).
    fn keys(&mut self, ctx: &egui::Context) {
        let undo = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
        let redo = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
        let save = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
        // The longer shortcut first: Ctrl+Shift+Z also matches Ctrl+Z.
        if ctx.input_mut(|i| i.consume_shortcut(&redo)) {
            self.redo();
        }
        if ctx.input_mut(|i| i.consume_shortcut(&undo)) {
            self.undo();
        }
        if ctx.input_mut(|i| i.consume_shortcut(&save)) {
            self.save();
        }
        if ctx.input(|i| i.key_pressed(Key::F1)) {
            self.show_help = !self.show_help;
        }
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let pressed = |k: Key| ctx.input(|i| i.key_pressed(k) && i.modifiers.is_none());
        let shift_tab = ctx.input(|i| i.key_pressed(Key::Tab) && i.modifiers.shift);
        let frame = self.frame_step_secs();
        let t = self.clock.position_secs();
        if pressed(Key::Space) {
            let playing = !self.clock.playing;
            self.clock.set_playing(playing);
        }
        if pressed(Key::K) {
            self.clock.set_playing(false);
        }
        if pressed(Key::L) {
            if self.clock.playing {
                self.clock.step_speed(true);
            } else {
                self.clock.set_speed(1.0);
                self.clock.set_playing(true);
            }
        }
        if pressed(Key::J) {
            if self.clock.playing && self.clock.speed > 1.0 {
                self.clock.step_speed(false);
            } else {
                // Shuttle back: two seconds at a press.
                self.clock.seek(t - 2.0);
            }
        }
        if pressed(Key::ArrowRight) {
            self.clock.set_playing(false);
            self.clock.seek(self.snap(t) + frame);
        }
        if pressed(Key::ArrowLeft) {
            self.clock.set_playing(false);
            self.clock.seek(self.snap(t) - frame);
        }
        if pressed(Key::A) {
            self.add_segment();
        }
        if shift_tab || pressed(Key::Tab) || pressed(Key::ArrowLeft) || pressed(Key::ArrowRight) {
            // These keys are the studio's, not egui's focus navigation.
            ctx.memory_mut(|m| m.move_focus(egui::FocusDirection::None));
        }
        if shift_tab {
            self.select_next(false);
        } else if pressed(Key::Tab) {
            self.select_next(true);
        }
        if pressed(Key::Backspace) || pressed(Key::Delete) {
            self.delete_segment();
        }
        if let Some(s) = self
            .selected
            .and_then(|i| self.doc.lesson().segments.get(i))
        {
            let (start, end) = (s.start_secs, s.end_secs);
            if pressed(Key::S) {
                self.clock.seek(start);
            }
            if pressed(Key::E) {
                self.clock.seek(end);
            }
        }
    }

    /// One frame of the whole studio.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let now = Instant::now();
        if let Some(last) = self.last_frame {
            self.frame_secs.push(now.duration_since(last).as_secs_f64());
            if self.frame_secs.len() > 100_000 {
                self.frame_secs.drain(..50_000);
            }
        }
        self.last_frame = Some(now);
        self.poll_background(&ctx);
        let dt = f64::from(ctx.input(|i| i.stable_dt)).clamp(0.0, 0.1);
        self.clock.tick(dt);
        self.preview.tick(dt);
        self.keys(&ctx);
        self.request_preview();

        egui::Panel::top("menu").show(ui, |ui| self.menu_ui(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_ui(ui));
        let timeline_h = if self.teacher.enabled {
            132.0 + super::timeline::CUE_LANE_H
        } else {
            132.0
        };
        egui::Panel::bottom("timeline")
            .resizable(false)
            .exact_size(timeline_h)
            .show(ui, |ui| super::timeline::timeline_ui(self, ui));
        egui::Panel::right("steps")
            .resizable(true)
            .default_size(360.0)
            .min_size(280.0)
            .show(ui, |ui| {
                super::steps_editor::restore_prompt_ui(self, ui);
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.teacher.enabled, false, "Steps");
                    ui.selectable_value(&mut self.teacher.enabled, true, "Teacher");
                });
                ui.separator();
                if self.teacher.enabled {
                    egui::ScrollArea::vertical()
                        .id_salt("teacher")
                        .show(ui, |ui| super::teacher::teacher_ui(self, ui));
                } else {
                    super::steps_editor::steps_ui(self, ui);
                }
            });
        egui::CentralPanel::default().show(ui, |ui| {
            self.notices.ui(ui);
            let avail = ui.available_size();
            ui.columns(2, |cols| {
                self.player_ui(&mut cols[0], avail.y);
                super::preview_panel::preview_ui(self, &mut cols[1], avail.y);
            });
        });
        if let Some(e) = self.preview.renderer_error.take() {
            self.notices.error(e);
        }
        if self.show_help {
            self.help_ui(&ctx);
        }
        super::finetune::fine_tune_ui(self, &ctx);
        self.outside_ui(&ctx);
        // While an earlier session's autosave is on offer, it is not written over.
        if self.pending_restore.is_none()
            && let Err(e) = self.doc.autosave(false)
        {
            self.notices.error(format!("autosave failed: {e}"));
        }
        if self.clock.playing
            || self.preview.playing
            || self.preview.simulating
            || self.generation.is_some()
            || self.teacher_busy()
            || self.finetune.job.is_some()
            || self.audio_rx.is_some()
            || self.doc.autosave_pending()
        {
            ctx.request_repaint();
        }
    }

    fn menu_ui(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("Open lesson…").clicked() {
                    self.pick(Pick::OpenLesson);
                }
                if ui.button("Save  (Ctrl+S)").clicked() {
                    self.save();
                }
                if ui.button("Save as…").clicked() {
                    self.pick(Pick::SaveLessonAs);
                }
                ui.menu_button("Recent lessons", |ui| {
                    let recent: Vec<PathBuf> = self.recent.paths().to_vec();
                    if recent.is_empty() {
                        ui.label("none yet");
                    }
                    for p in recent {
                        if ui.button(p.display().to_string()).clicked() {
                            self.open_path(&p);
                        }
                    }
                });
                ui.separator();
                if ui.button("New lesson from a video…").clicked() {
                    self.pick(Pick::NewFromVideo);
                }
                ui.menu_button("Import segments", |ui| {
                    if ui.button("EPIC-KITCHENS CSV…").clicked() {
                        self.pick(Pick::ImportEpic);
                    }
                    if ui.button("YouCookII JSON…").clicked() {
                        self.pick(Pick::ImportYouCook);
                    }
                });
                ui.menu_button("Export", |ui| {
                    if ui.button("Steps as CSV (EPIC columns)…").clicked() {
                        self.pick(Pick::ExportStepsCsv);
                    }
                    if ui.button("Steps as JSON…").clicked() {
                        self.pick(Pick::ExportStepsJson);
                    }
                    if ui.button("Plan: joint trajectory CSV…").clicked() {
                        self.pick(Pick::ExportPlanCsv);
                    }
                    if ui.button("Plan for the robot (ROS 2, MCAP)…").clicked() {
                        self.pick(Pick::ExportPlanRobot);
                    }
                });
            });
            ui.menu_button("Edit", |ui| {
                let undo = self.doc.undo_label().map(|l| format!("Undo {l}  (Ctrl+Z)"));
                if ui
                    .add_enabled(
                        undo.is_some(),
                        egui::Button::new(undo.unwrap_or("Undo".into())),
                    )
                    .clicked()
                {
                    self.undo();
                }
                let redo = self
                    .doc
                    .redo_label()
                    .map(|l| format!("Redo {l}  (Ctrl+Shift+Z)"));
                if ui
                    .add_enabled(
                        redo.is_some(),
                        egui::Button::new(redo.unwrap_or("Redo".into())),
                    )
                    .clicked()
                {
                    self.redo();
                }
                ui.separator();
                if ui.button("Add segment at the playhead  (A)").clicked() {
                    self.add_segment();
                }
                if ui.button("Split segment at the playhead").clicked() {
                    self.split_segment();
                }
                if ui.button("Merge with the next segment").clicked() {
                    self.merge_segment();
                }
                if ui.button("Delete segment  (Backspace)").clicked() {
                    self.delete_segment();
                }
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut self.show_subtitles, "Subtitles on the video");
                ui.separator();
                ui.radio_value(
                    &mut self.preview.scope,
                    Scope::Segment,
                    "Preview the segment",
                );
                ui.radio_value(&mut self.preview.scope, Scope::Lesson, "Preview the lesson");
                ui.separator();
                ui.checkbox(&mut self.teacher.enabled, "Teacher mode");
            });
            ui.menu_button("Model", |ui| {
                if ui.button("Fine-tune on my corrections…").clicked() {
                    self.finetune.open = true;
                }
                ui.separator();
                ui.label(RichText::new("Generate with").weak());
                for (label, dir) in self.model_choices() {
                    let current = self.model_dir.as_ref() == Some(&dir);
                    if ui
                        .radio(current, label)
                        .on_hover_text(dir.display().to_string())
                        .clicked()
                        && !current
                    {
                        self.notices
                            .info(format!("now generating with {}", dir.display()));
                        self.set_model(dir);
                    }
                }
            });
            ui.menu_button("Help", |ui| {
                if ui.button("Keyboard shortcuts  (F1)").clicked() {
                    self.show_help = true;
                }
            });
        });
    }

    /// The models the Model menu offers: the one the studio was started with, and those
    /// fine-tuned into `models_dir`, each with its summary.
    fn model_choices(&self) -> Vec<(String, PathBuf)> {
        let mut dirs: Vec<PathBuf> = Vec::new();
        for d in self.options.model.iter().chain(&self.options.bundled_model) {
            if d.join("config.json").is_file() && !dirs.contains(d) {
                dirs.push(d.clone());
            }
        }
        if let Some(root) = &self.options.models_dir
            && let Ok(entries) = std::fs::read_dir(root)
        {
            let mut tuned: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.join("config.json").is_file())
                .collect();
            tuned.sort();
            for t in tuned {
                let abs = std::path::absolute(&t).unwrap_or_else(|_| t.clone());
                let known = dirs
                    .iter()
                    .any(|d| std::path::absolute(d).ok().as_ref() == Some(&abs));
                if !known {
                    dirs.push(t);
                }
            }
        }
        if let Some(current) = &self.model_dir
            && !dirs.contains(current)
        {
            dirs.push(current.clone());
        }
        dirs.into_iter()
            .map(|d| {
                let name = d
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let label = match crate::model::finetune::model_summary(&d) {
                    Some(s) => format!("{name}: {s}"),
                    None => name,
                };
                (label, d)
            })
            .collect()
    }

    fn status_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let dirty = if self.doc.is_dirty() { " •" } else { "" };
            let title = self
                .doc
                .lesson()
                .metadata
                .title
                .clone()
                .unwrap_or_else(|| self.doc.loaded.name());
            ui.label(format!("{title}{dirty}")).on_hover_text(format!(
                "{}: {}",
                self.doc.path().display(),
                if dirty.is_empty() {
                    "saved"
                } else {
                    "unsaved edits (autosaved beside the lesson)"
                }
            ));
            ui.separator();
            let model = self
                .model_summary
                .clone()
                .or_else(|| self.model_dir.as_ref().map(|m| m.display().to_string()))
                .map(|m| format!("model: {m}"))
                .unwrap_or_else(|| "no model".into());
            let shown = ui.label(model);
            if let Some(dir) = &self.model_dir {
                shown.on_hover_text(dir.display().to_string());
            }
            ui.separator();
            ui.label(if self.clock.has_sound() {
                "sound on"
            } else {
                "no sound"
            });
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                ui.label(format!(
                    "{} / {}",
                    clock_text(self.clock.position_secs()),
                    clock_text(self.duration_secs())
                ));
            });
        });
    }

    fn player_ui(&mut self, ui: &mut egui::Ui, height: f32) {
        ui.strong("Video");
        let t = self.clock.position_secs();
        let width = ui.available_width();
        let view_h = (height - 90.0).max(80.0);
        let subtitle = self
            .doc
            .cues()
            .filter(|_| self.show_subtitles)
            .and_then(|s| s.text_at(t));
        let ctx = ui.ctx().clone();
        let shown = match &mut self.video {
            Some(v) => {
                let (w, h) = (v.probe.width as f32, v.probe.height as f32);
                let scale = (width / w).min(view_h / h);
                let size = egui::vec2(w * scale, h * scale);
                match v.texture(&ctx, t) {
                    Ok(tex) => {
                        let r = ui.add(egui::Image::new((tex.id(), size)));
                        Some(r.rect)
                    }
                    Err(e) => {
                        let msg = format!("cannot decode the video: {e}");
                        self.notices.error(msg);
                        self.video = None;
                        None
                    }
                }
            }
            None => None,
        };
        let rect = match shown {
            Some(r) => r,
            None => {
                let size = egui::vec2(width, (width * 9.0 / 16.0).min(view_h));
                let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
                ui.painter()
                    .rect_filled(rect, 4.0, ui.visuals().extreme_bg_color);
                ui.painter().text(
                    rect.center(),
                    egui::Align2::CENTER_CENTER,
                    "No video in this lesson",
                    egui::FontId::proportional(14.0),
                    ui.visuals().weak_text_color(),
                );
                rect
            }
        };
        if let Some(text) = subtitle {
            let galley = ui.painter().layout(
                text,
                egui::FontId::proportional(16.0),
                Color32::WHITE,
                rect.width() - 24.0,
            );
            let pos = egui::pos2(
                rect.center().x - galley.size().x / 2.0,
                rect.bottom() - galley.size().y - 12.0,
            );
            ui.painter().rect_filled(
                egui::Rect::from_min_size(pos, galley.size()).expand(4.0),
                3.0,
                Color32::from_black_alpha(170),
            );
            ui.painter().galley(pos, galley, Color32::WHITE);
        }
        ui.horizontal(|ui| {
            let icon = if self.clock.playing { "⏸" } else { "▶" };
            if ui
                .button(icon)
                .on_hover_text("Play / pause (Space)")
                .clicked()
            {
                let p = !self.clock.playing;
                self.clock.set_playing(p);
            }
            let frame = self.frame_step_secs();
            if ui
                .button("⏴")
                .on_hover_text("Previous frame (Left arrow)")
                .clicked()
            {
                self.clock.seek(self.snap(t) - frame);
            }
            if ui
                .button("⏵")
                .on_hover_text("Next frame (Right arrow)")
                .clicked()
            {
                self.clock.seek(self.snap(t) + frame);
            }
            let mut speed = self.clock.speed;
            let combo = egui::ComboBox::from_id_salt("speed")
                .selected_text(format!("{speed}x"))
                .width(60.0)
                .show_ui(ui, |ui| {
                    for s in super::player::SPEEDS {
                        ui.selectable_value(&mut speed, s, format!("{s}x"));
                    }
                });
            super::name_combo(&combo.response, "video speed", &format!("{speed}x"));
            if speed != self.clock.speed {
                self.clock.set_speed(speed);
            }
            let mut pos = t;
            let dur = self.duration_secs();
            ui.spacing_mut().slider_width = (ui.available_width() - 110.0).max(40.0);
            if ui
                .add(
                    egui::Slider::new(&mut pos, 0.0..=dur)
                        .show_value(false)
                        .text("video time"),
                )
                .changed()
            {
                self.clock.seek(pos);
            }
        });
        ui.label(
            RichText::new(format!(
                "{}  ·  {}",
                clock_text(t),
                match &self.video {
                    Some(v) => format!(
                        "{}x{} {:.3} fps {}",
                        v.probe.width, v.probe.height, v.probe.fps, v.probe.video_codec
                    ),
                    None => "no video".into(),
                }
            ))
            .weak(),
        );
    }

    fn help_ui(&mut self, ctx: &egui::Context) {
        let mut open = self.show_help;
        egui::Window::new("Keyboard shortcuts")
            .open(&mut open)
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
            .show(ctx, |ui| {
                egui::Grid::new("keys").striped(true).show(ui, |ui| {
                    for (k, what) in SHORTCUTS {
                        ui.strong(*k);
                        ui.label(*what);
                        ui.end_row();
                    }
                });
            });
        self.show_help = open;
    }
}

/// Every shortcut, as the help overlay lists it.
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("Space", "play / pause"),
    ("J", "shuttle back (2 s; slower while fast-forwarding)"),
    ("K", "pause"),
    ("L", "play; faster while playing (up to 2x)"),
    ("Left / Right", "previous / next frame (arrow keys)"),
    ("A", "add a segment at the playhead"),
    ("Tab / Shift+Tab", "next / previous segment"),
    ("Backspace", "delete the selected segment"),
    ("S / E", "jump to the selected segment's start / end"),
    ("Ctrl+Z / Ctrl+Shift+Z", "undo / redo"),
    ("Ctrl+S", "save"),
    ("F1", "this help"),
];

/// `m:ss.cc`.
pub fn clock_text(secs: f64) -> String {
    let secs = secs.max(0.0);
    let m = (secs / 60.0).floor();
    format!("{}:{:05.2}", m as u64, secs - m * 60.0)
}
