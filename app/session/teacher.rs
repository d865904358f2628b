//! Teacher mode: record a spoken instruction as the lesson's narration, edit the subtitle
//! cues, make segments from them, transcribe the narration with Whisper in the background,
//! and generate steps from speech alone.

use std::path::PathBuf;

use super::Session;
use super::job::{Event, Handle, Job, Wait};
use crate::features::whisper::{Layout, Whisper, transcribe_error};
use crate::media::record::{Microphone, Recorder, SystemMicrophone, Take, fresh_wav_path};
use crate::media::subtitles::Cue;

/// The file names of recordings: `narration.wav`, `narration-2.wav`, ...
pub const NARRATION_STEM: &str = "narration";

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
    /// The last problem with the microphone, shown beside the record button.
    pub message: Option<String>,
    /// The folder of the Whisper weights used for speech to text.
    pub whisper_dir: Option<PathBuf>,
    pub transcription: Option<TranscribeJob>,
}

impl Default for Teacher {
    fn default() -> Self {
        Self {
            enabled: false,
            microphone: Box::new(SystemMicrophone),
            recorder: None,
            last_take: None,
            selected_cue: None,
            message: None,
            whisper_dir: None,
            transcription: None,
        }
    }
}

impl Session {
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
                self.notices.warn(e.to_string());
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
            self.notices.warn(e.to_string());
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

    pub fn teacher_busy(&self) -> bool {
        self.teacher.recorder.is_some() || self.teacher.transcription.is_some()
    }
}

/// A running transcription.
pub struct TranscribeJob {
    job: Job<Result<Vec<Cue>, String>>,
    pub audio: PathBuf,
    /// The audio's length in seconds (0: unknown).
    pub total_secs: f64,
}

impl TranscribeJob {
    /// Transcribes `audio` (any file FFmpeg reads) with the weights in `whisper_dir`.
    pub fn start(whisper_dir: PathBuf, audio: PathBuf) -> Self {
        let source = audio.clone();
        let total_secs = crate::media::audio_duration(&audio).unwrap_or(0.0);
        let total_ms = (total_secs * 1000.0) as usize;
        let job = Job::spawn(
            "speech to text",
            move |h: &Handle<Result<Vec<Cue>, String>>| {
                let device = candle_core::Device::Cpu;
                let result = Whisper::load(&whisper_dir, &device)
                    .map_err(|e| transcribe_error(&whisper_dir, &source, &e))
                    .and_then(|mut model| {
                        model.stop_when(h.cancel_flag());
                        model
                            .transcribe_file(&source, &mut |secs| {
                                h.progress((secs * 1000.0) as usize, total_ms, "transcribing");
                            })
                            .map_err(|e| transcribe_error(&whisper_dir, &source, &e))
                    });
                h.send(result);
            },
        );
        Self {
            job,
            audio,
            total_secs,
        }
    }

    /// Asks the transcription to stop (before its next 30 s window).
    pub fn cancel(&self) {
        self.job.cancel();
    }

    /// Seconds of audio transcribed so far.
    pub fn done_secs(&self) -> f64 {
        self.job.progress().done as f64 / 1000.0
    }

    /// The result, once there is one.
    fn poll(&mut self, wait: Wait) -> Option<Result<Vec<Cue>, String>> {
        let mut result = None;
        for event in self.job.poll(wait) {
            match event {
                Event::Message(r) => result = Some(r),
                Event::Done => {}
                Event::Lost(why) => result = Some(Err(why)),
            }
        }
        if result.is_none() && self.job.has_ended() {
            result = Some(Err("the transcription stopped unexpectedly".into()));
        }
        result
    }
}

impl Session {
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

    /// Stops the running transcription; the cues stay as they are.
    pub fn cancel_transcription(&mut self) {
        if let Some(job) = self.teacher.transcription.take() {
            job.cancel();
            self.notices.info(format!(
                "stopped transcribing {}; the cues are unchanged",
                job.audio.display()
            ));
        }
    }

    /// Applies a finished transcription (an undoable edit of the cues).
    pub fn poll_transcription(&mut self, wait: Wait) {
        let Some(result) = self
            .teacher
            .transcription
            .as_mut()
            .and_then(|j| j.poll(wait))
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
                    self.notices.warn(e.to_string());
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
