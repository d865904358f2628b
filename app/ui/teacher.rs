//! Teacher mode: record a spoken instruction as the lesson's narration, edit the subtitle
//! cues, make segments from them, and generate steps from speech alone.

use std::path::PathBuf;

use egui::RichText;

use super::studio::Studio;
use crate::media::record::{Microphone, Recorder, SystemMicrophone, Take, fresh_wav_path};
use crate::media::subtitles::Cue;
use crate::model::lesson_gen::Streams;

/// The file names of recordings: `narration.wav`, `narration-2.wav`, ...
pub const NARRATION_STEM: &str = "narration";

/// A cue edge being dragged on the timeline.
#[derive(Debug, Clone, Copy)]
pub struct CueDrag {
    pub cue: usize,
    pub end: bool,
}

/// What teacher mode holds.
pub struct Teacher {
    /// Teacher mode is on: the right panel shows the teacher's tools and the timeline the cues.
    pub enabled: bool,
    pub microphone: Box<dyn Microphone>,
    pub recorder: Option<Recorder>,
    /// The last take of this session and the narration the lesson had before it (retake
    /// puts that back and deletes the take).
    pub last_take: Option<(Take, Option<String>)>,
    pub selected_cue: Option<usize>,
    pub drag: Option<CueDrag>,
    /// The last problem with the microphone, shown beside the record button.
    pub message: Option<String>,
    /// The folder of the Whisper weights used for speech to text.
    pub whisper_dir: Option<PathBuf>,
    pub transcription: Option<super::transcribe::TranscribeJob>,
}

impl Default for Teacher {
    fn default() -> Self {
        Self {
            enabled: false,
            microphone: Box::new(SystemMicrophone),
            recorder: None,
            last_take: None,
            selected_cue: None,
            drag: None,
            message: None,
            whisper_dir: None,
            transcription: None,
        }
    }
}

impl Studio {
    // ---- recording -----------------------------------------------------------------------

    /// Starts recording a narration beside the lesson (a new file; nothing is overwritten).
    pub fn start_recording(&mut self) {
        if self.teacher.recorder.is_some() {
            return;
        }
        self.clock.set_playing(false);
        let path = fresh_wav_path(&self.doc.loaded.dir(), NARRATION_STEM);
        match Recorder::start(self.teacher.microphone.as_mut(), &path) {
            Ok(r) => {
                self.teacher.message = None;
                self.teacher.recorder = Some(r);
            }
            Err(e) => {
                self.teacher.message = Some(e.to_string());
                self.notices.error(format!("cannot record: {e}"));
            }
        }
    }

    /// Stops recording and makes the take the lesson's narration (an undoable edit).
    pub fn stop_recording(&mut self) {
        let Some(recorder) = self.teacher.recorder.take() else {
            return;
        };
        let take = recorder.stop();
        if let Some(e) = &take.error {
            self.teacher.message = Some(e.to_string());
            self.notices.error(e.to_string());
        }
        if take.samples == 0 {
            let _ = std::fs::remove_file(&take.path);
            self.notices
                .warn("nothing was recorded: the microphone sent no sound");
            return;
        }
        let name = take
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned());
        let before = self.doc.lesson().audio.clone();
        self.edit("record narration", |l| l.audio = name);
        self.notices.info(format!(
            "recorded {:.1} s of narration into {}",
            take.duration_secs(),
            take.path.display()
        ));
        self.reattach_sound();
        self.teacher.last_take = Some((take, before));
    }

    /// Records again: a take in progress is thrown away (its file deleted: nothing names
    /// it yet); a finished take stops being the narration (its file stays, since a saved
    /// lesson or the undo history may still name it) and the new take replaces it.
    pub fn retake(&mut self) {
        if let Some(recorder) = self.teacher.recorder.take() {
            let take = recorder.stop();
            let _ = std::fs::remove_file(&take.path);
        } else if let Some((take, before)) = self.teacher.last_take.take() {
            let name = take
                .path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned());
            if self.doc.lesson().audio == name {
                self.edit("retake narration", |l| l.audio = before);
                self.reattach_sound();
            }
        }
        self.start_recording();
    }

    /// Stops a recording that failed on its own (device lost, disk full), keeping its take.
    pub fn poll_recording(&mut self) {
        if self
            .teacher
            .recorder
            .as_ref()
            .is_some_and(|r| r.failure().is_some())
        {
            self.stop_recording();
        }
    }

    // ---- cues ----------------------------------------------------------------------------

    fn cue_edit(&mut self, label: &str, f: impl FnOnce(&mut Vec<Cue>)) -> bool {
        self.end_text_merge();
        match self.doc.edit_cues(label, f) {
            Ok(()) => true,
            Err(e) => {
                self.notices.warn(e);
                false
            }
        }
    }

    /// Adds a cue at the playhead: up to 2 s, before the next cue.
    pub fn add_cue(&mut self) {
        let spans: Vec<(f64, f64)> = self.doc.cues().map_or_else(Vec::new, |c| {
            c.cues()
                .iter()
                .map(|c| (c.start_secs, c.end_secs))
                .collect()
        });
        let (t, end) = match self.room_at_playhead(&spans, 2.0) {
            Ok(room) => room,
            Err(Some(i)) => {
                self.notices.info(format!(
                    "the playhead is inside cue {}: split it or move the playhead",
                    i + 1
                ));
                return;
            }
            Err(None) => {
                self.notices.info("no room for a cue at the playhead");
                return;
            }
        };
        let cue = Cue {
            start_secs: t,
            end_secs: end,
            text: String::new(),
        };
        if self.cue_edit("add cue", |c| c.push(cue)) {
            self.teacher.selected_cue = self
                .doc
                .cues()
                .and_then(|c| c.cues().iter().position(|c| c.start_secs == t));
        }
    }

    /// Splits the selected cue at the playhead; the words are shared out in proportion.
    pub fn split_cue(&mut self) {
        let Some(i) = self.teacher.selected_cue else {
            self.notices.info("select a cue to split it");
            return;
        };
        let t = self.snap(self.clock.position_secs());
        let Some(cue) = self.doc.cues().and_then(|c| c.cues().get(i)).cloned() else {
            return;
        };
        if !(t > cue.start_secs && t < cue.end_secs) {
            self.notices
                .info("move the playhead inside the selected cue to split it");
            return;
        }
        let words: Vec<&str> = cue.text.split_whitespace().collect();
        let share = (t - cue.start_secs) / (cue.end_secs - cue.start_secs);
        let k = ((words.len() as f64) * share).round() as usize;
        let (a, b) = words.split_at(k.min(words.len()));
        let (a, b) = (a.join(" "), b.join(" "));
        self.cue_edit("split cue", |c| {
            c[i].end_secs = t;
            c[i].text = a;
            c.insert(
                i + 1,
                Cue {
                    start_secs: t,
                    end_secs: cue.end_secs,
                    text: b,
                },
            );
        });
    }

    pub fn delete_cue(&mut self) {
        let Some(i) = self.teacher.selected_cue else {
            return;
        };
        if self.cue_edit("delete cue", |c| {
            if i < c.len() {
                c.remove(i);
            }
        }) {
            let n = self.doc.cues().map_or(0, |c| c.cues().len());
            self.teacher.selected_cue = (n > 0).then(|| i.min(n - 1));
        }
    }

    /// Sets the text of cue `i`; keystrokes in a row are one undo step.
    pub fn set_cue_text(&mut self, i: usize, text: String) {
        let merge =
            self.merges_text_edit("edit cue", i) && self.doc.undo_label() == Some("edit cue");
        if merge {
            if let Some(c) = self.doc.cues_mut_untracked().and_then(|c| c.get_mut(i)) {
                c.text = text;
            }
        } else if let Err(e) = self.doc.edit_cues("edit cue", |c| {
            if let Some(c) = c.get_mut(i) {
                c.text = text;
            }
        }) {
            self.notices.warn(e);
        }
        self.note_text_edit("edit cue", i);
    }

    /// Adds a segment for every cue that no segment overlaps (a teacher's sentence becomes
    /// a segment to generate steps for).
    pub fn segments_from_cues(&mut self) {
        let Some(cues) = self.doc.cues().map(|c| c.cues().to_vec()) else {
            self.notices.info("there are no cues to make segments from");
            return;
        };
        let mut added = 0;
        self.edit("segments from cues", |l| {
            for segment in crate::lesson::segments_from_cues(&cues) {
                let taken = l
                    .segments
                    .iter()
                    .any(|s| s.start_secs < segment.end_secs && s.end_secs > segment.start_secs);
                if taken {
                    continue;
                }
                l.segments.push(segment);
                added += 1;
            }
            l.segments
                .sort_by(|a, b| a.start_secs.total_cmp(&b.start_secs));
        });
        if self.selected.is_none() && !self.doc.lesson().segments.is_empty() {
            self.selected = Some(0);
        }
        self.notices.info(if added == 0 {
            "every cue already has a segment".to_string()
        } else {
            format!("added {added} segment(s), one per cue")
        });
    }

    /// Generates every segment's steps from speech alone: the narration (or the video's
    /// sound) and the subtitles, without the video's pictures.
    pub fn generate_from_speech(&mut self) {
        self.generate_streams(None, Streams::Speech);
    }

    /// The frames' share of teacher mode: stop a failed recording, apply a transcription.
    pub(super) fn poll_teacher(&mut self) {
        self.poll_recording();
        self.poll_transcription(false);
    }

    pub(super) fn teacher_busy(&self) -> bool {
        self.teacher.recorder.is_some() || self.teacher.transcription.is_some()
    }
}

fn section(ui: &mut egui::Ui, title: &str) {
    ui.add_space(6.0);
    ui.label(RichText::new(title).strong());
}

/// The teacher panel (right side, in teacher mode).
pub fn teacher_ui(studio: &mut Studio, ui: &mut egui::Ui) {
    section(ui, "Spoken instruction");
    ui.horizontal(|ui| match &studio.teacher.recorder {
        Some(r) => {
            let secs = r.secs();
            let level = r.level();
            if ui
                .button("⏹ Stop")
                .on_hover_text("Stop and use the take as the lesson's narration")
                .clicked()
            {
                studio.stop_recording();
            }
            if ui
                .button("↺ Retake")
                .on_hover_text("Throw this take away and record again")
                .clicked()
            {
                studio.retake();
            }
            ui.label(
                RichText::new(format!("⏺ {}", super::clock_text(secs)))
                    .color(egui::Color32::from_rgb(220, 60, 50)),
            );
            ui.add(
                egui::ProgressBar::new(level)
                    .desired_width(90.0)
                    .desired_height(10.0),
            )
            .on_hover_text("input level");
        }
        None => {
            if ui
                .button("⏺ Record")
                .on_hover_text("Record a spoken instruction from the microphone")
                .clicked()
            {
                studio.start_recording();
            }
            if studio.teacher.last_take.is_some()
                && ui
                    .button("↺ Retake")
                    .on_hover_text("Throw the last take away and record again")
                    .clicked()
            {
                studio.retake();
            }
        }
    });
    if let Some(m) = &studio.teacher.message {
        ui.label(RichText::new(m).color(ui.visuals().warn_fg_color));
    }
    let lesson = studio.doc.lesson();
    ui.label(
        RichText::new(match (&lesson.audio, &lesson.video) {
            (Some(a), _) => format!("Narration: {a}"),
            (None, Some(_)) => "No narration: the video's own sound is used".into(),
            (None, None) => "No narration yet".into(),
        })
        .weak(),
    );

    section(ui, "Subtitle cues");
    if let Some(e) = studio.doc.cues_error() {
        ui.label(RichText::new(format!("cannot be edited: {e}")).color(ui.visuals().warn_fg_color));
    }
    ui.horizontal(|ui| {
        if ui
            .button("➕ Cue")
            .on_hover_text("Add a cue at the playhead")
            .clicked()
        {
            studio.add_cue();
        }
        if ui
            .button("✂ Split cue")
            .on_hover_text("Split the selected cue at the playhead")
            .clicked()
        {
            studio.split_cue();
        }
        if ui.button("🗑 Delete cue").clicked() {
            studio.delete_cue();
        }
        let n = studio.doc.cues().map_or(0, |c| c.cues().len());
        ui.label(RichText::new(format!("{n} cues")).weak());
    });
    // The cues as the buttons above left them.
    let cues: Vec<Cue> = studio
        .doc
        .cues()
        .map(|c| c.cues().to_vec())
        .unwrap_or_default();
    match studio
        .teacher
        .selected_cue
        .and_then(|i| cues.get(i).map(|c| (i, c)))
    {
        Some((i, cue)) => {
            ui.label(
                RichText::new(format!(
                    "Cue {} of {}: {} – {}",
                    i + 1,
                    cues.len(),
                    super::clock_text(cue.start_secs),
                    super::clock_text(cue.end_secs)
                ))
                .weak(),
            );
            let mut text = cue.text.clone();
            let edit = ui.add(
                egui::TextEdit::multiline(&mut text)
                    .hint_text("what is said")
                    .desired_rows(2)
                    .desired_width(f32::INFINITY),
            );
            edit.widget_info(|| egui::WidgetInfo::labeled(egui::Role::TextInput, true, "cue text"));
            if edit.changed() {
                studio.set_cue_text(i, text);
            }
        }
        None => {
            ui.label(RichText::new("Click a cue on the timeline to edit its text").weak());
        }
    }
    if ui
        .button("Segments from cues")
        .on_hover_text("Add a segment for every cue no segment covers")
        .clicked()
    {
        studio.segments_from_cues();
    }

    section(ui, "Steps from speech");
    ui.label(
        RichText::new(
            "The paper's no-camera path: the narration (or the video's sound) and the subtitles, without the pictures.",
        )
        .weak(),
    );
    let busy = studio.generation.is_some();
    if ui
        .add_enabled(!busy, egui::Button::new("✨ Generate from speech"))
        .on_hover_text("Generate the steps of every segment a person has not written")
        .clicked()
    {
        studio.generate_from_speech();
    }

    section(ui, "Speech to text");
    super::transcribe::transcribe_ui(studio, ui);
    if studio.teacher_busy() {
        ui.ctx().request_repaint();
    }
}
