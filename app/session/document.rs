//! The lesson being edited: undo and redo of every edit, saving, and the autosave beside it.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::fsutil::{AtomicOptions, write_atomic};
use crate::lesson::{Lesson, LessonError, LoadedLesson};
use crate::media::subtitles::{self, Cue, SubtitleFormat, SubtitleTrack};

/// The subtitle file a lesson gets when its first cue is added.
pub const NEW_SUBTITLES_FILE: &str = "subtitles.srt";

/// How many edits undo remembers.
const UNDO_DEPTH: usize = 500;
/// How long after an edit the autosave is written.
pub const AUTOSAVE_DELAY: Duration = Duration::from_secs(2);

/// One state of the document: the lesson and its subtitle cues.
type Snapshot = (Lesson, Option<SubtitleTrack>);

/// An open lesson with its edit history.
///
/// The subtitle cues are part of the document: they are edited, undone and autosaved with
/// the lesson, and written to the lesson's subtitle file when it is saved.
pub struct Document {
    pub loaded: LoadedLesson,
    /// The subtitle cues (None: the lesson names no subtitle file).
    cues: Option<SubtitleTrack>,
    /// Why the lesson's subtitle file cannot be read; its cues cannot be edited then (saving
    /// them would overwrite the file).
    cues_error: Option<String>,
    /// The subtitle file the cues were read from or last written to: the one file saving may
    /// replace (a file of that name made by something else is not overwritten).
    cues_file: Option<PathBuf>,
    undo: Vec<(String, Snapshot)>,
    redo: Vec<(String, Snapshot)>,
    /// The lesson and cues as last saved (dirty when different).
    saved: Snapshot,
    /// When the first unsaved-to-autosave edit happened.
    autosave_due: Option<Instant>,
}

/// The cues cannot be edited: the lesson's subtitle file could not be read (why).
#[derive(Debug, Clone, thiserror::Error)]
#[error("the subtitles cannot be edited: {0}")]
pub struct CuesLocked(pub String);

/// When the autosave is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum When {
    /// Once the oldest unsaved edit is [`AUTOSAVE_DELAY`] old.
    Due,
    /// Now (before anything risky).
    Now,
}

/// The autosave file of a lesson: `lesson.json` -> `lesson.json.autosave`.
pub fn autosave_path(lesson: &Path) -> PathBuf {
    let mut name = lesson.file_name().unwrap_or_default().to_os_string();
    name.push(".autosave");
    lesson.with_file_name(name)
}

impl Document {
    pub fn new(loaded: LoadedLesson) -> Self {
        let (cues, cues_error) = match loaded.subtitle_track() {
            Ok(t) => (t, None),
            Err(e) => (None, Some(e.to_string())),
        };
        let cues_file = cues
            .as_ref()
            .and_then(|_| loaded.lesson.subtitles.as_ref().map(|s| loaded.resolve(s)));
        let saved = (loaded.lesson.clone(), cues.clone());
        Self {
            loaded,
            cues,
            cues_error,
            cues_file,
            undo: Vec::new(),
            redo: Vec::new(),
            saved,
            autosave_due: None,
        }
    }

    pub fn lesson(&self) -> &Lesson {
        &self.loaded.lesson
    }

    pub fn path(&self) -> &Path {
        &self.loaded.path
    }

    /// The subtitle cues, if the lesson has a subtitle file (or cues were added).
    pub fn cues(&self) -> Option<&SubtitleTrack> {
        self.cues.as_ref()
    }

    /// Why the subtitle file cannot be read (its cues cannot be edited).
    pub fn cues_error(&self) -> Option<&str> {
        self.cues_error.as_deref()
    }

    fn snapshot(&self) -> Snapshot {
        (self.loaded.lesson.clone(), self.cues.clone())
    }

    fn is(&self, s: &Snapshot) -> bool {
        self.loaded.lesson == s.0 && self.cues == s.1
    }

    /// Whether there are edits that are not saved.
    pub fn is_dirty(&self) -> bool {
        !self.is(&self.saved)
    }

    /// Whether the cues differ from the subtitle file.
    pub fn cues_dirty(&self) -> bool {
        self.cues != self.saved.1
    }

    /// Applies an edit named `label`; it can be undone. An edit that changes nothing is not
    /// remembered.
    pub fn edit(&mut self, label: &str, f: impl FnOnce(&mut Lesson)) {
        let before = self.snapshot();
        f(&mut self.loaded.lesson);
        if !self.is(&before) {
            self.push_undo(label, before);
        }
    }

    /// Edits the cues (kept sorted by start); the first cue of a lesson without subtitles
    /// gives it `subtitles.srt`. Refused, with the reason, when the subtitle file cannot be
    /// read.
    pub fn edit_cues(
        &mut self,
        label: &str,
        f: impl FnOnce(&mut Vec<Cue>),
    ) -> Result<(), CuesLocked> {
        if let Some(e) = &self.cues_error {
            return Err(CuesLocked(e.clone()));
        }
        let before = self.snapshot();
        let track = self.cues.get_or_insert_with(SubtitleTrack::default);
        f(track.cues_mut());
        track.sort();
        if before.1.is_none() && self.cues.as_ref().is_some_and(SubtitleTrack::is_empty) {
            // Nothing was added: no empty track either.
            self.cues = None;
        }
        if self.loaded.lesson.subtitles.is_none() && self.cues.is_some() {
            self.loaded.lesson.subtitles = Some(self.new_subtitles_name());
        }
        if !self.is(&before) {
            self.push_undo(label, before);
        }
        Ok(())
    }

    /// The lesson's subtitles become the file at `path` (named `name` in the lesson) with
    /// its cues `track`, as one undo step.
    pub fn use_subtitles(&mut self, name: String, path: PathBuf, track: SubtitleTrack) {
        let before = self.snapshot();
        self.loaded.lesson.subtitles = Some(name);
        self.cues = Some(track);
        self.cues_file = Some(path);
        self.cues_error = None;
        if !self.is(&before) {
            self.push_undo("use subtitles", before);
        }
    }

    /// A subtitle file name for a lesson that has none: `subtitles.srt` beside `lesson.json`,
    /// `<name>.srt` beside `<name>.lesson.json`, numbered when taken.
    fn new_subtitles_name(&self) -> String {
        let file = self
            .loaded
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let stem = match file.strip_suffix(".lesson.json") {
            Some(stem) if !stem.is_empty() => stem.to_string(),
            _ => NEW_SUBTITLES_FILE.trim_end_matches(".srt").to_string(),
        };
        let dir = self.loaded.dir();
        (1..)
            .map(|i| match i {
                1 => format!("{stem}.srt"),
                i => format!("{stem}-{i}.srt"),
            })
            .find(|n| !dir.join(n).exists())
            .unwrap_or_else(|| format!("{stem}.srt"))
    }

    /// Sorts the cues by start after a drag; returns where cue `index` went.
    pub fn sort_cues_untracked(&mut self, index: usize) -> Option<usize> {
        let track = self.cues.as_mut()?;
        let moved = track.cues().get(index).cloned();
        track.sort();
        let moved = moved?;
        track.cues().iter().position(|c| *c == moved)
    }

    /// Remembers the document as it is now for undo, before a gesture (a drag) that changes it
    /// frame by frame through [`Self::lesson_mut_untracked`] or [`Self::cues_mut_untracked`].
    pub fn checkpoint(&mut self, label: &str) {
        let before = self.snapshot();
        self.push_undo(label, before);
    }

    /// Drops the last checkpoint if the gesture after it changed nothing.
    pub fn end_gesture(&mut self) {
        if self.undo.last().is_some_and(|(_, s)| self.is(s)) {
            self.undo.pop();
        }
    }

    /// The lesson, for changes that a [`Self::checkpoint`] already covers.
    pub fn lesson_mut_untracked(&mut self) -> &mut Lesson {
        self.autosave_due.get_or_insert_with(Instant::now);
        &mut self.loaded.lesson
    }

    /// The cues, for changes that a [`Self::checkpoint`] already covers (None when there
    /// are none or they cannot be edited).
    pub fn cues_mut_untracked(&mut self) -> Option<&mut Vec<Cue>> {
        if self.cues_error.is_some() {
            return None;
        }
        self.autosave_due.get_or_insert_with(Instant::now);
        self.cues.as_mut().map(SubtitleTrack::cues_mut)
    }

    fn push_undo(&mut self, label: &str, before: Snapshot) {
        self.undo.push((label.to_string(), before));
        if self.undo.len() > UNDO_DEPTH {
            self.undo.remove(0);
        }
        self.redo.clear();
        self.autosave_due.get_or_insert_with(Instant::now);
    }

    /// The label of the edit undo would take back.
    pub fn undo_label(&self) -> Option<&str> {
        self.undo.last().map(|(l, _)| l.as_str())
    }

    pub fn redo_label(&self) -> Option<&str> {
        self.redo.last().map(|(l, _)| l.as_str())
    }

    fn set_snapshot(&mut self, s: Snapshot) -> Snapshot {
        let now = self.snapshot();
        self.loaded.lesson = s.0;
        self.cues = s.1;
        now
    }

    pub fn undo(&mut self) -> bool {
        let Some((label, snapshot)) = self.undo.pop() else {
            return false;
        };
        let now = self.set_snapshot(snapshot);
        self.redo.push((label, now));
        self.autosave_due.get_or_insert_with(Instant::now);
        true
    }

    pub fn redo(&mut self) -> bool {
        let Some((label, snapshot)) = self.redo.pop() else {
            return false;
        };
        let now = self.set_snapshot(snapshot);
        self.undo.push((label, now));
        self.autosave_due.get_or_insert_with(Instant::now);
        true
    }

    /// The subtitle file the cues are written to.
    pub fn subtitles_path(&self) -> Option<PathBuf> {
        self.loaded
            .lesson
            .subtitles
            .as_ref()
            .map(|s| self.loaded.resolve(s))
    }

    /// Saves the lesson (atomically, keeping a `.bak`) and removes the autosave. Edited
    /// cues are written to the subtitle file first (atomically too).
    /// Returns where another program's version was kept, if the file had changed since it
    /// was read ([`LoadedLesson::save`]).
    pub fn save(&mut self) -> Result<Option<PathBuf>, LessonError> {
        // The lesson is checked before anything is written.
        self.loaded.lesson.check_structure(&self.loaded.path)?;
        if self.cues_dirty()
            && let (Some(track), Some(path)) = (&self.cues, self.subtitles_path())
        {
            if path.exists() && self.cues_file.as_deref() != Some(path.as_path()) {
                return Err(LessonError::Invalid {
                    path: path.clone(),
                    json_path: String::new(),
                    message: "exists and is not the subtitle file these cues came from; not overwritten (rename it, or point the lesson's subtitles elsewhere)".into(),
                });
            }
            write_atomic(
                &path,
                cue_text(track, &path).as_bytes(),
                AtomicOptions {
                    keep_backup: true,
                    ..AtomicOptions::default()
                },
            )?;
            self.cues_file = Some(path.clone());
            let _ = std::fs::remove_file(autosave_path(&path));
        }
        let kept = self.loaded.save()?;
        self.saved = self.snapshot();
        self.autosave_due = None;
        let _ = std::fs::remove_file(autosave_path(&self.loaded.path));
        Ok(kept)
    }

    /// Saves the lesson under a new path. Relative media paths are rewritten so that they
    /// still name the same files.
    pub fn save_as(&mut self, path: &Path) -> Result<Option<PathBuf>, LessonError> {
        let old = self.loaded.path.clone();
        // The file at the new path (if any) is what the user chose to replace.
        self.loaded.relocate(path);
        let _ = std::fs::remove_file(autosave_path(&old));
        self.save()
    }

    /// Writes the autosave if an edit is older than [`AUTOSAVE_DELAY`] (or now, with
    /// [`When::Now`]). Returns whether it wrote.
    pub fn autosave(&mut self, when: When) -> Result<bool, LessonError> {
        let force = when == When::Now;
        let Some(since) = self.autosave_due else {
            return Ok(false);
        };
        if !force && since.elapsed() < AUTOSAVE_DELAY {
            return Ok(false);
        }
        self.autosave_due = None;
        let path = autosave_path(&self.loaded.path);
        if !self.is_dirty() {
            let _ = std::fs::remove_file(&path);
            return Ok(false);
        }
        let json = self
            .loaded
            .lesson
            .to_json()
            .map_err(|e| LessonError::Invalid {
                path: path.clone(),
                json_path: String::new(),
                message: e.to_string(),
            })?;
        write_atomic(&path, json.as_bytes(), AtomicOptions::default())?;
        if let Some(subs) = self.subtitles_path() {
            let cue_path = autosave_path(&subs);
            match &self.cues {
                Some(track) if self.cues_dirty() => write_atomic(
                    &cue_path,
                    cue_text(track, &subs).as_bytes(),
                    AtomicOptions::default(),
                )?,
                _ => {
                    let _ = std::fs::remove_file(&cue_path);
                }
            }
        }
        Ok(true)
    }

    /// Whether an autosave is waiting to be written.
    pub fn autosave_pending(&self) -> bool {
        self.autosave_due.is_some()
    }

    /// Removes the autosave files (the lesson's and its cues').
    pub fn discard_autosave(&mut self) {
        let _ = std::fs::remove_file(autosave_path(&self.loaded.path));
        if let Some(subs) = self.subtitles_path() {
            let _ = std::fs::remove_file(autosave_path(&subs));
        }
    }

    /// Replaces the lesson (and the cues, when they were autosaved too) by the autosave
    /// found beside it (an undoable edit).
    pub fn restore(&mut self, autosaved: Autosaved) {
        let before = self.snapshot();
        self.loaded.lesson = autosaved.lesson;
        if let Some(track) = autosaved.cues {
            self.cues = Some(track);
            self.cues_error = None;
        }
        if !self.is(&before) {
            self.push_undo("restore autosave", before);
        }
    }
}

/// The cues as the text of a subtitle file at `path` (its format from the extension).
fn cue_text(track: &SubtitleTrack, path: &Path) -> String {
    subtitles::write_string(track, SubtitleFormat::detect(path, ""))
}

/// What an autosave holds: the lesson, and its cues when they were edited too.
#[derive(Debug, Clone, PartialEq)]
pub struct Autosaved {
    pub lesson: Lesson,
    pub cues: Option<SubtitleTrack>,
}

/// The autosave of a lesson when there is one that differs from the lesson: the edits of a
/// session that ended without saving (the cues' autosave is read now, so later autosaves
/// cannot change what is offered back). An autosave may name no file outside the lesson's
/// trees that the lesson itself (as opened, or allowed in `settings_file`) does not.
pub fn pending_autosave(
    loaded: &LoadedLesson,
    settings_file: Option<&Path>,
) -> Option<Result<Autosaved, LessonError>> {
    let path = autosave_path(&loaded.path);
    if !path.is_file() {
        return None;
    }
    // sous writes autosaves as plain files; a link in their place was put there by someone.
    if std::fs::symlink_metadata(&path).is_ok_and(|m| m.file_type().is_symlink()) {
        return Some(Err(LessonError::Invalid {
            path,
            json_path: String::new(),
            message: "is a symbolic link, which no autosave is; it is not read".into(),
        }));
    }
    let settings = crate::settings::Settings::load(settings_file);
    let read = crate::fsutil::read_text(&path, crate::limits::LESSON)
        .map_err(LessonError::from)
        .and_then(|text| Lesson::from_json(&text, &path))
        .and_then(|lesson| {
            use crate::lesson::trust::outside_files;
            let accepted = outside_files(loaded, &settings);
            let candidate = LoadedLesson::new(loaded.path.clone(), lesson);
            let files: Vec<_> = outside_files(&candidate, &settings)
                .into_iter()
                .filter(|o| !accepted.iter().any(|a| a.path == o.path))
                .collect();
            if files.is_empty() {
                Ok(candidate.lesson)
            } else {
                Err(LessonError::Outside {
                    path: path.clone(),
                    files,
                })
            }
        });
    // Edited cues are autosaved beside the subtitle file the autosaved lesson names.
    let with_cues = read.and_then(|lesson| {
        let cue_path = lesson
            .subtitles
            .as_ref()
            .map(|s| autosave_path(&loaded.resolve(s)))
            .filter(|p| p.is_file());
        let cues = match cue_path {
            Some(p) => Some(
                subtitles::read(&p).map_err(|source| LessonError::Subtitles {
                    path: p.clone(),
                    source,
                })?,
            ),
            None => None,
        };
        Ok(Autosaved { lesson, cues })
    });
    match with_cues {
        Ok(a) if a.lesson == loaded.lesson && a.cues.is_none() => {
            let _ = std::fs::remove_file(&path);
            None
        }
        other => Some(other),
    }
}

pub use crate::paths::relative_to;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_climb_out_of_the_base() {
        assert_eq!(
            relative_to(Path::new("/a/b/video.mp4"), Path::new("/a/c")),
            PathBuf::from("../b/video.mp4")
        );
        assert_eq!(
            relative_to(Path::new("/a/b/./x/../v.mp4"), Path::new("/a/b")),
            PathBuf::from("v.mp4")
        );
    }
}
