//! The studio's state and logic, with no egui in it: the lesson document with its undo
//! history, the selection, the playback clock and sound, the rehearsal on the workbench, the
//! background jobs, teacher mode, the models and the messages. Everything a person does
//! arrives as a [`Command`] through [`Session::apply`]; the UI only draws a session and
//! pushes commands, and tests drive a session directly, without a window or a GPU.

pub mod clock;
pub mod command;
pub mod document;
mod edits;
pub mod files;
pub mod finetune;
pub mod generate;
pub mod job;
pub mod latency;
pub mod locate;
pub mod notices;
pub mod recent;
pub mod rehearsal;
pub mod teacher;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

pub use crate::data::Annotations;
pub use command::{Command, Edge, EdgeDrag, PlanFormat, Span, StepsFormat};

use self::clock::{AudioJob, AudioOut, Clock, decode_audio};
use self::document::{Autosaved, Document, When, pending_autosave};
use self::finetune::FineTune;
use self::generate::{GenJob, GenMessage, GenRequest};
use self::job::{Event, Wait};
use self::notices::Notices;
use self::recent::Recent;
use self::rehearsal::{Rehearsal, Scope};
use self::teacher::Teacher;
use crate::lesson::{Lesson, LessonError, LoadedLesson, Segment};
use crate::media::Probe;
use crate::model::lesson_gen::{Ended, Keep, Streams};
use crate::motion::workbench::Workbench;
use crate::steps::Vocabulary;

/// The message that offers an earlier session's unsaved edits; it goes once they are
/// restored or discarded.
pub const RESTORE_OFFER: &str =
    "This lesson has unsaved edits from an earlier session: restore or discard them (top right)";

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

/// The lesson's video as the session knows it (the UI decodes its frames).
#[derive(Debug, Clone)]
pub struct VideoInfo {
    pub path: PathBuf,
    pub probe: Probe,
}

impl VideoInfo {
    /// The duration of one frame.
    pub fn frame_secs(&self) -> f64 {
        if self.probe.fps > 0.0 {
            1.0 / self.probe.fps
        } else {
            1.0 / 30.0
        }
    }
}

/// The whole studio, without its drawing.
pub struct Session {
    pub doc: Document,
    pub vocab: Arc<Vocabulary>,
    pub selected: Option<usize>,
    pub clock: Clock,
    pub video: Option<VideoInfo>,
    audio: Option<AudioJob>,
    /// The sound to stream from the next frame on (the video's, or a narration).
    sound_from: Option<PathBuf>,
    pub waveform: Vec<[f32; 2]>,
    pub workbench: Option<Arc<Workbench>>,
    pub rehearsal: Rehearsal,
    /// Counts the lessons' media opened (the UI reopens its video and preview on a change).
    pub media_generation: u64,
    pub notices: Notices,
    pub model_dir: Option<PathBuf>,
    /// Generated steps with a lower probability are marked as unsure: the threshold chosen
    /// for the model in use (its `confidence.json`), else [`DEFAULT_UNSURE_BELOW`].
    pub unsure_below: f32,
    /// The name in the preferences that a person's step changes are signed with (`None`:
    /// their login name; [`Session::author`]).
    pub author: Option<String>,
    /// The model in use and its scores, for the status bar.
    pub model_summary: Option<String>,
    pub generation: Option<GenJob>,
    pub teacher: Teacher,
    pub finetune: FineTune,
    pub options: StudioOptions,
    pub recent: Recent,
    pub pending_restore: Option<Autosaved>,
    /// The last text edit (label, segment or cue, time) for merging keystrokes into one undo.
    last_text_edit: Option<(String, usize, Instant)>,
    /// Why the last lesson asked for could not be opened (`None` once one is open).
    pub open_error: Option<String>,
    /// A lesson waiting for the user to allow the files it names outside its folder.
    pub confirm_outside: Option<(PathBuf, Vec<crate::lesson::trust::Outside>)>,
    /// What the last photo of the workbench showed (Scene > "Locate objects from a photo").
    pub located: Option<Arc<locate::LocatedPhoto>>,
}

/// What opening a lesson does with the messages shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Messages {
    Keep,
    Clear,
}

pub use crate::model::checkpoint::{DEFAULT_UNSURE_BELOW, unsure_below_for};

impl Session {
    /// Opens a session on `options.lesson`. Never fails: what cannot be opened becomes a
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
        let empty = LoadedLesson::new(options.lesson.clone(), Lesson::new());
        let mut session = Self {
            doc: Document::new(empty),
            vocab: Arc::new(vocab),
            selected: None,
            clock: Clock::new(1.0),
            video: None,
            audio: None,
            sound_from: None,
            waveform: Vec::new(),
            workbench: None,
            rehearsal: Rehearsal::default(),
            media_generation: 0,
            located: None,
            notices,
            model_summary: None,
            unsure_below: DEFAULT_UNSURE_BELOW,
            author: crate::settings::Settings::load(options.settings_file.as_deref()).author,
            model_dir,
            generation: None,
            teacher: Teacher::default(),
            finetune: FineTune::default(),
            recent,
            pending_restore: None,
            last_text_edit: None,
            open_error: None,
            confirm_outside: None,
            options,
        };
        // The Whisper folder given, else the one chosen last (if it is still one).
        let remembered = crate::settings::Settings::load(session.options.settings_file.as_deref())
            .whisper_dir
            .filter(|d| crate::features::whisper::Layout::of(d).is_ok());
        if let Some(dir) = session.options.whisper.clone().or(remembered) {
            session.set_whisper_dir(dir);
        }
        let lesson = session.options.lesson.clone();
        session.open_path(&lesson);
        match &session.model_dir {
            Some(dir) if !dir.join("config.json").is_file() => {
                session.notices.warn(format!(
                    "{}: no model there (config.json is missing); Generate is off until one is chosen",
                    dir.display()
                ));
                session.model_dir = None;
            }
            None => session.notices.info(
                "No model loaded: Generate needs one (`sous studio --model DIR`, a `sous train` output)",
            ),
            Some(dir) => {
                session.model_summary = crate::model::finetune::model_summary(dir);
                session.unsure_below = unsure_below_for(dir);
            }
        }
        session
    }

    /// Opens a lesson, replacing the current one (which is autosaved first, with a take
    /// being recorded stopped and kept as its narration).
    pub fn open_path(&mut self, path: &Path) {
        self.open_path_with(path, Messages::Keep);
    }

    /// [`Session::open_path`]; with [`Messages::Clear`] the messages of the lesson open
    /// before go once the new one is read (they belong to their lesson; when it cannot be
    /// read, the lesson open before stays, and so do its messages).
    pub fn open_path_with(&mut self, path: &Path, messages: Messages) {
        self.stop_recording();
        self.autosave_now();
        self.confirm_outside = None;
        match LoadedLesson::load_with_settings(path, self.options.settings_file.as_deref()) {
            Ok(loaded) => {
                if messages == Messages::Clear {
                    self.notices.clear();
                }
                self.open_loaded(loaded)
            }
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
    ///
    /// (The offer of an earlier session's edits is [`RESTORE_OFFER`].)
    fn open_loaded(&mut self, loaded: LoadedLesson) {
        self.pending_restore =
            match pending_autosave(&loaded, self.options.settings_file.as_deref()) {
                Some(Ok(lesson)) => {
                    // The path is in the status bar; the message stays the same wherever the
                    // lesson lives.
                    self.notices.warn(RESTORE_OFFER);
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

    fn set_document(&mut self, doc: Document) {
        // Work on the previous lesson must not land in this one.
        if let Some(job) = self.generation.take() {
            job.job.cancel();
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
        self.audio = None;
        self.sound_from = None;
        self.waveform.clear();
        self.media_generation += 1;
        let loaded = self.doc.loaded.clone();
        let lesson = &loaded.lesson;
        if let Some(rel) = &lesson.video {
            let path = loaded.resolve(rel);
            match crate::media::probe(&path) {
                Ok(probe) => {
                    if probe.audio.is_some() && lesson.audio.is_none() {
                        self.set_sound(path.clone());
                    }
                    self.video = Some(VideoInfo { path, probe });
                }
                Err(e) => self.notices.error(format!("cannot play the video: {e}")),
            }
        }
        if let Some(rel) = &lesson.audio {
            self.set_sound(loaded.resolve(rel));
        }
        self.attach_workbench();
        let duration = self.duration_secs();
        self.clock = Clock::new(duration);
    }

    /// Loads the workbench of the lesson's scene (else the default scene), each failure a
    /// message; the rehearsal starts again.
    pub(crate) fn attach_workbench(&mut self) {
        let loaded = &self.doc.loaded;
        let scene = loaded
            .scene_path()
            .or_else(|| self.options.default_scene.clone());
        self.workbench = match scene {
            Some(path) => match Workbench::load(&path, Arc::clone(&self.vocab), None) {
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
        self.rehearsal = Rehearsal::default();
    }

    /// The selected segment, if one is.
    pub fn selected_segment(&self) -> Option<&crate::lesson::Segment> {
        self.selected
            .and_then(|i| self.doc.lesson().segments.get(i))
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
        let sound = self.waveform.len() as f64 / clock::waveform_rate();
        seg.max(cue).max(sound).max(1.0)
    }

    /// The duration of a video frame (the snapping step of the timeline).
    pub fn frame_step_secs(&self) -> f64 {
        self.video
            .as_ref()
            .map_or(1.0 / 30.0, VideoInfo::frame_secs)
    }

    /// `t` snapped to the nearest frame.
    pub fn snap(&self, t: f64) -> f64 {
        let step = self.frame_step_secs();
        ((t / step).round() * step).clamp(0.0, self.duration_secs())
    }

    // ---- generation --------------------------------------------------------------------

    /// Starts generating the steps of one segment (`Some`, replacing its steps) or of all
    /// (keeping segments a person wrote or edited), reading `streams` of the lesson.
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
        let (segments, keep) = match segment {
            Some(i) => (vec![i], Keep::Nothing),
            None => (
                (0..self.doc.lesson().segments.len()).collect(),
                Keep::PersonSteps,
            ),
        };
        self.generation = Some(GenJob::start(
            GenRequest {
                model_dir: model,
                lesson: self.doc.loaded.clone(),
                cues: self.doc.cues().cloned(),
                segments,
                keep,
                streams,
            },
            Arc::clone(&self.vocab),
        ));
    }

    /// Applies what the generation job has finished (`Wait::UntilDone`: all of it).
    pub fn poll_generation(&mut self, wait: Wait) {
        let Some(job) = &mut self.generation else {
            return;
        };
        for event in job.job.poll(wait) {
            match event {
                Event::Message(GenMessage::Segment { index, steps }) => {
                    if let Some(job) = &mut self.generation {
                        job.generated += 1;
                    }
                    self.edit("generate steps", |l| {
                        if let Some(s) = l.segments.get_mut(index) {
                            s.steps = steps;
                        }
                    });
                }
                Event::Message(GenMessage::Fallback(why)) => {
                    self.notices.warn(format!(
                        "{why}. The steps are the dictionary parser's reading of the subtitles."
                    ));
                }
                Event::Message(GenMessage::Kept { .. }) => {
                    if let Some(job) = &mut self.generation {
                        job.kept += 1;
                    }
                }
                Event::Message(GenMessage::Ended(Ok(Ended::Finished))) => {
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
                }
                Event::Message(GenMessage::Ended(Ok(Ended::Cancelled))) => {
                    self.notices.info("generation cancelled");
                }
                Event::Message(GenMessage::Ended(Err(e))) => {
                    self.notices.error(format!("generation failed: {e}"));
                }
                Event::Done => {}
                Event::Lost(why) => self.notices.error(format!("generation failed: {why}")),
            }
        }
        if self.generation.as_ref().is_some_and(|j| j.job.has_ended()) {
            self.generation = None;
        }
    }

    /// The steps the preview should play, and the task that decides success.
    fn preview_steps(&self) -> (String, Option<String>) {
        let lesson = self.doc.lesson();
        match (self.rehearsal.scope, self.selected) {
            (Scope::Segment, Some(i)) => (
                lesson
                    .segments
                    .get(i)
                    .map(Segment::steps_text)
                    .unwrap_or_default(),
                None,
            ),
            (Scope::Segment, None) => (String::new(), None),
            (Scope::Lesson, _) => (lesson.steps_text(), lesson.task().map(str::to_string)),
        }
    }

    /// The steps of each segment before the selected one (segment scope): the preview starts
    /// where they leave the kitchen.
    fn preview_before(&self) -> Vec<String> {
        match (self.rehearsal.scope, self.selected) {
            (Scope::Segment, Some(i)) => self.doc.lesson().segments
                [..i.min(self.doc.lesson().segments.len())]
                .iter()
                .map(Segment::steps_text)
                .collect(),
            _ => Vec::new(),
        }
    }

    pub fn request_preview(&mut self) {
        let (steps, task) = self.preview_steps();
        let before = self.preview_before();
        if let Some(wb) = &self.workbench {
            let wb = Arc::clone(wb);
            self.rehearsal.request(&wb, &steps, task, &before);
        }
    }

    /// The models the Model menu offers: the one the studio was started with, and those
    /// fine-tuned into `models_dir`, each with its summary.
    pub fn model_choices(&self) -> Vec<(String, PathBuf)> {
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

    /// Does what a command asks. Problems become messages; nothing here panics or loses
    /// the lesson.
    pub fn apply(&mut self, command: Command) {
        match command {
            Command::Open(path) => self.open_path_with(&path, Messages::Clear),
            Command::Save => self.save(),
            Command::SaveAs(path) => self.save_as(&path),
            Command::NewLesson { video, folder } => self.new_lesson(&video, &folder),
            Command::UseSceneFile(path) => self.use_scene_file(&path),
            Command::UseBundledScene(name) => self.use_bundled_scene(&name),
            Command::Import(path, format) => self.import_segments(&path, format),
            Command::ExportSteps(path, format) => self.export_steps(&path, format),
            Command::ExportPlan(path, PlanFormat::Csv) => self.export_plan(&path),
            Command::ExportPlan(dir, PlanFormat::Robot) => self.export_plan_for_robot(&dir, false),
            Command::ExportPlan(dir, PlanFormat::RobotSegment) => {
                self.export_plan_for_robot(&dir, true)
            }
            Command::Dropped(path) => self.open_dropped(&path),
            Command::AnswerOutside(open) => self.answer_outside(open),
            Command::RestoreAutosave => {
                if let Some(restore) = self.pending_restore.take() {
                    self.doc.restore(restore);
                    self.notices.remove(RESTORE_OFFER);
                    self.notices
                        .info("Restored the unsaved edits (Ctrl+Z undoes it)");
                }
            }
            Command::DiscardAutosave => {
                if self.pending_restore.take().is_some() {
                    self.doc.discard_autosave();
                    self.notices.remove(RESTORE_OFFER);
                }
            }
            Command::Undo => self.undo(),
            Command::Redo => self.redo(),
            Command::AddSegment => self.add_segment(),
            Command::SplitSegment => self.split_segment(),
            Command::MergeSegment => self.merge_segment(),
            Command::DeleteSegment => self.delete_segment(),
            Command::Select(i) => self.select(i),
            Command::SelectNext => self.select_next(true),
            Command::SelectPrevious => self.select_next(false),
            Command::SetCaption { segment, caption } => {
                if segment < self.doc.lesson().segments.len() {
                    self.text_edit("edit caption", segment, |l| {
                        l.segments[segment].caption = caption
                    });
                }
            }
            Command::DragEdge(drag) => self.drag_edge(drag),
            Command::SetSegmentSpan {
                segment,
                start,
                end,
            } => self.set_segment_span(segment, start, end),
            Command::EdgeToPlayhead(edge) => self.edge_to_playhead(edge),
            Command::NudgeEdge { edge, frames } => self.nudge_edge(edge, frames),
            Command::SetSteps { segment, steps } => self.set_steps(segment, steps),
            Command::SetStep {
                segment,
                index,
                text,
            } => self.set_step(segment, index, text),
            Command::AddStep { segment, text } => self.add_step(segment, &text),
            Command::SetAuthor(name) => self.set_author(name),
            Command::ChooseAlternative {
                segment,
                index,
                alternative,
            } => self.choose_alternative(segment, index, alternative),
            Command::DeleteStep { segment, index } => self.delete_step(segment, index),
            Command::MoveStep { segment, from, to } => self.move_step(segment, from, to),
            Command::SetPlaying(playing) => self.clock.set_playing(playing),
            Command::TogglePlaying => {
                let playing = !self.clock.playing;
                self.clock.set_playing(playing);
            }
            Command::Faster => {
                if self.clock.playing {
                    self.clock.step_speed(true);
                } else {
                    self.clock.set_speed(1.0);
                    self.clock.set_playing(true);
                }
            }
            Command::Slower => {
                if self.clock.playing && self.clock.speed > 1.0 {
                    self.clock.step_speed(false);
                } else {
                    // Shuttle back: two seconds at a press.
                    let t = self.clock.position_secs();
                    self.clock.seek(t - 2.0);
                }
            }
            Command::StepFrames(n) => {
                self.clock.set_playing(false);
                let t = self.snap(self.clock.position_secs());
                self.clock.seek(t + f64::from(n) * self.frame_step_secs());
            }
            Command::Seek(t) => self.clock.seek(t),
            Command::SetSpeed(speed) => self.clock.set_speed(speed),
            Command::SeekSegmentStart | Command::SeekSegmentEnd => {
                if let Some(s) = self.selected_segment() {
                    let t = if command == Command::SeekSegmentStart {
                        s.start_secs
                    } else {
                        s.end_secs
                    };
                    self.clock.seek(t);
                }
            }
            Command::PlaySegment => self.play_segment(false),
            Command::LoopSegment => self.play_segment(true),
            Command::VideoFailed(message) => {
                self.notices.error(message);
                self.video = None;
            }
            Command::SetScope(scope) => self.rehearsal.scope = scope,
            Command::TogglePreviewPlaying => {
                if self.rehearsal.plan.is_some() {
                    self.rehearsal.toggle_playing();
                }
            }
            Command::PreviewSeek(t) => {
                // Past the end shows the end (the plan's last state).
                self.rehearsal.time_secs = if t.is_finite() { t.max(0.0) } else { 0.0 };
                self.rehearsal.playing = false;
            }
            Command::PreviewSpeed(speed) => {
                self.rehearsal.speed = speed.clamp(clock::SPEEDS[0], clock::SPEEDS[5]);
            }
            Command::Generate { segment, streams } => self.generate_streams(segment, streams),
            Command::CancelGeneration => {
                if let Some(job) = &self.generation {
                    job.job.cancel();
                }
            }
            Command::SetModel(dir) => {
                if self.model_dir.as_ref() != Some(&dir) {
                    self.notices
                        .info(format!("now generating with {}", dir.display()));
                    self.set_model(dir);
                }
            }
            Command::StartRecording => self.start_recording(),
            Command::StopRecording => self.stop_recording(),
            Command::Retake => self.retake(),
            Command::AddCue => self.add_cue(),
            Command::SplitCue => self.split_cue(),
            Command::DeleteCue => self.delete_cue(),
            Command::SelectCue(i) => {
                self.teacher.selected_cue = Some(i);
                self.end_text_merge();
            }
            Command::SetCueText { index, text } => self.set_cue_text(index, text),
            Command::SegmentsFromCues => self.segments_from_cues(),
            Command::Transcribe => self.transcribe(),
            Command::CancelTranscription => self.cancel_transcription(),
            Command::SetWhisperDir(dir) => self.set_whisper_dir(dir),
            Command::OpenFineTune => self.finetune.open = true,
            Command::LocateObjects(photo) => self.locate_objects(&photo),
            Command::CloseLocated => self.located = None,
            Command::CloseFineTune => {
                if let Some(job) = &self.finetune.job {
                    job.cancel();
                }
                self.finetune.open = false;
            }
            Command::StartFineTune => self.start_fine_tune(),
            Command::CancelFineTune => {
                if let Some(job) = &self.finetune.job {
                    job.cancel();
                }
            }
            Command::AcceptFineTune => self.accept_fine_tune(),
            Command::DiscardFineTune => self.discard_fine_tune(),
            Command::DismissNotice(i) => self.notices.dismiss(i),
        }
    }

    /// The start of a frame: background work taken in, the clocks advanced by `dt` seconds.
    pub fn begin_frame(&mut self, dt: f64) {
        self.poll_background(Wait::No);
        if let Some(e) = self.clock.take_sound_error() {
            self.notices
                .warn(format!("the sound stopped: {e}; playing on without it"));
        }
        self.clock.tick(dt);
        self.rehearsal.tick(dt);
        self.notices.tick(dt);
        self.request_preview();
    }

    /// The end of a frame, after its commands: the preview asked to plan what is selected
    /// now, the autosave written when due. Returns whether something is still playing or
    /// running (the UI keeps drawing then).
    pub fn end_frame(&mut self) -> bool {
        self.request_preview();
        // While an earlier session's autosave is on offer, it is not written over.
        if self.pending_restore.is_none()
            && let Err(e) = self.doc.autosave(When::Due)
        {
            self.notices.error(format!("autosave failed: {e}"));
        }
        self.is_busy()
    }

    /// Whether anything is playing or running in the background.
    pub fn is_busy(&self) -> bool {
        self.clock.playing
            || self.rehearsal.playing
            || self.rehearsal.simulating
            || self.generation.is_some()
            || self.teacher_busy()
            || self.finetune.job.is_some()
            || self.audio.is_some()
            || self.doc.autosave_pending()
    }

    /// Background work: decoded sound, the preview's plan and simulation, generation,
    /// teacher mode, fine-tuning (`Wait::UntilDone`: waits for all of it).
    pub fn poll_background(&mut self, wait: Wait) {
        if self.options.audio
            && wait == Wait::No
            && let Some(path) = self.sound_from.take()
        {
            let duration = crate::media::audio_duration(&path)
                .ok()
                .filter(|d| *d > 0.0)
                .unwrap_or(self.clock.duration_secs);
            match AudioOut::open(&path, duration) {
                Ok(out) => self.clock.attach_audio(Box::new(out)),
                Err(e) => self.notices.warn(e.to_string()),
            }
        }
        if let Some(job) = &mut self.audio {
            let mut decoded = None;
            for event in job.poll(wait) {
                match event {
                    Event::Message(d) => decoded = Some(d),
                    Event::Done => {}
                    Event::Lost(why) => self.notices.warn(format!("no sound: {why}")),
                }
            }
            if job.has_ended() {
                self.audio = None;
            }
            match decoded {
                Some(Ok(audio)) => {
                    self.waveform = audio.waveform;
                    // A narration may be longer than the video or the cues.
                    self.clock.duration_secs = self.duration_secs();
                }
                Some(Err(e)) => {
                    self.notices.warn(format!("no sound: {e}"));
                    self.clock.detach_audio();
                }
                None => {}
            }
        }
        if wait == Wait::UntilDone {
            self.request_preview();
        }
        if let Some(wb) = &self.workbench {
            let wb = Arc::clone(wb);
            self.rehearsal.poll(&wb, wait);
        }
        self.poll_generation(wait);
        self.poll_recording();
        self.poll_transcription(wait);
        self.poll_fine_tune(wait);
    }

    /// Waits for all background work (screenshots, tests).
    pub fn wait_background(&mut self) {
        self.poll_background(Wait::UntilDone);
    }

    /// Plays and draws the sound of `path` (the video's, or a narration): the waveform is
    /// read in the background, the sound streams from the file from the next frame.
    pub(crate) fn set_sound(&mut self, path: PathBuf) {
        self.clock.detach_audio();
        self.waveform.clear();
        self.audio = Some(decode_audio(path.clone()));
        self.sound_from = Some(path);
    }
}
