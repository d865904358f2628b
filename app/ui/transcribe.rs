//! Speech to text in the studio: the narration transcribed into cues by Whisper, off the UI
//! thread.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, TryRecvError, channel};

use egui::RichText;

use super::studio::{Pick, Studio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::features::whisper::{FOLDER_HELP, Layout, Whisper, transcribe_error};
use crate::media::subtitles::Cue;

/// A running transcription.
pub struct TranscribeJob {
    rx: Receiver<Result<Vec<Cue>, String>>,
    pub audio: PathBuf,
    /// Milliseconds of audio transcribed so far.
    done_ms: Arc<AtomicU64>,
    /// The audio's length in seconds (0: unknown).
    pub total_secs: f64,
}

impl TranscribeJob {
    /// Transcribes `audio` (any file FFmpeg reads) with the weights in `whisper_dir`.
    pub fn start(whisper_dir: PathBuf, audio: PathBuf) -> Self {
        let (tx, rx) = channel();
        let source = audio.clone();
        let done_ms = Arc::new(AtomicU64::new(0));
        let done = done_ms.clone();
        let total_secs = crate::media::audio_duration(&audio).unwrap_or(0.0);
        let run = move || -> Result<Vec<Cue>, String> {
            let device = candle_core::Device::Cpu;
            let mut model = Whisper::load(&whisper_dir, &device)
                .map_err(|e| transcribe_error(&whisper_dir, &source, &e))?;
            model
                .transcribe_file(&source, &mut |secs| {
                    done.store((secs * 1000.0) as u64, Ordering::Relaxed);
                })
                .map_err(|e| transcribe_error(&whisper_dir, &source, &e))
        };
        let spawned = std::thread::Builder::new()
            .name("transcribe".into())
            .spawn(move || {
                let _ = tx.send(run());
            });
        if let Err(e) = spawned {
            let (tx, rx) = channel();
            let _ = tx.send(Err(format!("cannot start transcribing: {e}")));
            return Self {
                rx,
                audio,
                done_ms: Arc::new(AtomicU64::new(0)),
                total_secs,
            };
        }
        Self {
            rx,
            audio,
            done_ms,
            total_secs,
        }
    }

    /// Seconds of audio transcribed so far.
    pub fn done_secs(&self) -> f64 {
        self.done_ms.load(Ordering::Relaxed) as f64 / 1000.0
    }

    /// The result, once there is one (`block` waits for it).
    pub fn poll(&self, block: bool) -> Option<Result<Vec<Cue>, String>> {
        if block {
            return Some(
                self.rx
                    .recv()
                    .unwrap_or_else(|_| Err("the transcription stopped unexpectedly".into())),
            );
        }
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                Some(Err("the transcription stopped unexpectedly".into()))
            }
        }
    }
}

impl Studio {
    /// Uses the Whisper weights in `dir` for speech to text (checked when transcribing).
    pub fn set_whisper_dir(&mut self, dir: PathBuf) {
        if let Err(e) = Layout::of(&dir) {
            self.notices.warn(format!("not a Whisper folder: {e}"));
            return;
        }
        let dir = std::path::absolute(&dir).unwrap_or(dir);
        // Remembered for the next run (and for `sous transcribe`).
        crate::settings::Settings::remember_whisper_dir(
            self.options.settings_file.as_deref(),
            &dir,
        );
        self.teacher.whisper_dir = Some(dir);
    }

    /// Transcribes the narration (else the video's sound) into cues, replacing the cues.
    pub fn transcribe(&mut self) {
        if self.teacher.transcription.is_some() {
            return;
        }
        let Some(dir) = self.teacher.whisper_dir.clone() else {
            self.notices
                .warn("speech to text needs Whisper weights: choose a Whisper folder first");
            return;
        };
        let lesson = self.doc.lesson();
        let Some(source) = lesson.audio.as_ref().or(lesson.video.as_ref()) else {
            self.notices
                .info("there is nothing to transcribe: record a narration first");
            return;
        };
        let audio = self.doc.loaded.resolve(source);
        self.teacher.transcription = Some(TranscribeJob::start(dir, audio));
    }

    /// Applies a finished transcription (an undoable edit of the cues).
    pub fn poll_transcription(&mut self, block: bool) {
        let Some(result) = self
            .teacher
            .transcription
            .as_ref()
            .and_then(|j| j.poll(block))
        else {
            return;
        };
        let job = self.teacher.transcription.take();
        match result {
            Ok(cues) if cues.is_empty() => self
                .notices
                .info("the transcription found no speech; the cues are unchanged"),
            Ok(cues) => {
                let n = cues.len();
                let old = self.doc.cues().map_or(0, |c| c.cues().len());
                if let Err(e) = self.doc.edit_cues("transcribe", |c| *c = cues) {
                    self.notices.warn(e);
                    return;
                }
                self.teacher.selected_cue = Some(0);
                self.notices.info(format!(
                    "transcribed {} into {n} cue(s){}",
                    job.map(|j| j.audio.display().to_string())
                        .unwrap_or_default(),
                    if old > 0 {
                        format!(", replacing {old} (undo brings them back)")
                    } else {
                        String::new()
                    }
                ));
            }
            Err(e) => self.notices.error(format!("speech to text failed: {e}")),
        }
    }
}

/// The speech-to-text part of the teacher panel.
pub fn transcribe_ui(studio: &mut Studio, ui: &mut egui::Ui) {
    match studio.teacher.whisper_dir.clone() {
        None => {
            ui.label(
                RichText::new(format!(
                    "Needs Whisper weights, which sous does not ship: {FOLDER_HELP}."
                ))
                .weak(),
            );
        }
        Some(dir) => {
            ui.label(RichText::new(format!("Whisper: {}", dir.display())).weak());
        }
    }
    ui.horizontal(|ui| {
        if ui.button("Choose Whisper folder…").clicked() {
            studio.pick(Pick::WhisperFolder);
        }
        let ready = studio.teacher.whisper_dir.is_some() && studio.teacher.transcription.is_none();
        if ui
            .add_enabled(ready, egui::Button::new("Transcribe"))
            .on_hover_text("Turn the narration into subtitle cues")
            .clicked()
        {
            studio.transcribe();
        }
        if let Some(job) = &studio.teacher.transcription {
            ui.spinner();
            if job.total_secs > 0.0 {
                ui.label(format!(
                    "{:.0} s of {:.0} s",
                    job.done_secs().min(job.total_secs),
                    job.total_secs
                ));
            }
        }
    });
}
