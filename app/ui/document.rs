//! The lesson being edited: undo and redo of every edit, saving, and the autosave beside it.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::fsutil::{AtomicOptions, write_atomic};
use crate::lesson::{Lesson, LessonError, LoadedLesson};

/// How many edits undo remembers.
const UNDO_DEPTH: usize = 500;
/// How long after an edit the autosave is written.
pub const AUTOSAVE_DELAY: Duration = Duration::from_secs(2);

/// An open lesson with its edit history.
pub struct Document {
    pub loaded: LoadedLesson,
    undo: Vec<(String, Lesson)>,
    redo: Vec<(String, Lesson)>,
    /// The lesson as last saved (dirty when different).
    saved: Lesson,
    /// When the first unsaved-to-autosave edit happened.
    autosave_due: Option<Instant>,
}

/// The autosave file of a lesson: `lesson.json` -> `lesson.json.autosave`.
pub fn autosave_path(lesson: &Path) -> PathBuf {
    let mut name = lesson.file_name().unwrap_or_default().to_os_string();
    name.push(".autosave");
    lesson.with_file_name(name)
}

impl Document {
    pub fn new(loaded: LoadedLesson) -> Self {
        let saved = loaded.lesson.clone();
        Self {
            loaded,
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

    /// Whether there are edits that are not saved.
    pub fn is_dirty(&self) -> bool {
        self.loaded.lesson != self.saved
    }

    /// Applies an edit named `label`; it can be undone. An edit that changes nothing is not
    /// remembered.
    pub fn edit(&mut self, label: &str, f: impl FnOnce(&mut Lesson)) {
        let before = self.loaded.lesson.clone();
        f(&mut self.loaded.lesson);
        if self.loaded.lesson != before {
            self.push_undo(label, before);
        }
    }

    /// Remembers the lesson as it is now for undo, before a gesture (a drag) that changes it
    /// frame by frame through [`Self::lesson_mut_untracked`].
    pub fn checkpoint(&mut self, label: &str) {
        let before = self.loaded.lesson.clone();
        self.push_undo(label, before);
    }

    /// Drops the last checkpoint if the gesture after it changed nothing.
    pub fn end_gesture(&mut self) {
        if self
            .undo
            .last()
            .is_some_and(|(_, l)| *l == self.loaded.lesson)
        {
            self.undo.pop();
        }
    }

    /// The lesson, for changes that a [`Self::checkpoint`] already covers.
    pub fn lesson_mut_untracked(&mut self) -> &mut Lesson {
        self.autosave_due.get_or_insert_with(Instant::now);
        &mut self.loaded.lesson
    }

    fn push_undo(&mut self, label: &str, before: Lesson) {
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

    pub fn undo(&mut self) -> bool {
        let Some((label, lesson)) = self.undo.pop() else {
            return false;
        };
        let now = std::mem::replace(&mut self.loaded.lesson, lesson);
        self.redo.push((label, now));
        self.autosave_due.get_or_insert_with(Instant::now);
        true
    }

    pub fn redo(&mut self) -> bool {
        let Some((label, lesson)) = self.redo.pop() else {
            return false;
        };
        let now = std::mem::replace(&mut self.loaded.lesson, lesson);
        self.undo.push((label, now));
        self.autosave_due.get_or_insert_with(Instant::now);
        true
    }

    /// Saves the lesson (atomically, keeping a `.bak`) and removes the autosave.
    pub fn save(&mut self) -> Result<(), LessonError> {
        self.loaded.save()?;
        self.saved = self.loaded.lesson.clone();
        self.autosave_due = None;
        let _ = std::fs::remove_file(autosave_path(&self.loaded.path));
        Ok(())
    }

    /// Saves the lesson under a new path. Relative media paths are rewritten so that they
    /// still name the same files.
    pub fn save_as(&mut self, path: &Path) -> Result<(), LessonError> {
        let old_dir = self.loaded.dir();
        let new_dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let rebase = |p: &mut Option<String>| {
            if let Some(rel) = p.as_mut() {
                let abs = old_dir.join(&*rel);
                *rel = relative_to(&abs, &new_dir).to_string_lossy().into_owned();
            }
        };
        let lesson = &mut self.loaded.lesson;
        rebase(&mut lesson.video);
        rebase(&mut lesson.audio);
        rebase(&mut lesson.subtitles);
        rebase(&mut lesson.scene);
        let old = std::mem::replace(&mut self.loaded.path, path.to_path_buf());
        let _ = std::fs::remove_file(autosave_path(&old));
        self.save()
    }

    /// Writes the autosave if an edit is older than [`AUTOSAVE_DELAY`] (or `force`).
    /// Returns whether it wrote.
    pub fn autosave(&mut self, force: bool) -> Result<bool, LessonError> {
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
        Ok(true)
    }

    /// Whether an autosave is waiting to be written.
    pub fn autosave_pending(&self) -> bool {
        self.autosave_due.is_some()
    }

    /// Replaces the lesson by the autosave found beside it (an undoable edit).
    pub fn restore(&mut self, autosaved: Lesson) {
        self.edit("restore autosave", |l| *l = autosaved);
    }
}

/// The autosave of a lesson when there is one that differs from the lesson: the edits of a
/// session that ended without saving.
pub fn pending_autosave(loaded: &LoadedLesson) -> Option<Result<Lesson, LessonError>> {
    let path = autosave_path(&loaded.path);
    if !path.is_file() {
        return None;
    }
    let read = crate::fsutil::read_text(&path)
        .map_err(LessonError::from)
        .and_then(|text| Lesson::from_json(&text, &path));
    match read {
        Ok(lesson) if lesson == loaded.lesson => {
            let _ = std::fs::remove_file(&path);
            None
        }
        other => Some(other),
    }
}

/// `path` relative to `base` when they share a root, else `path` itself.
pub fn relative_to(path: &Path, base: &Path) -> PathBuf {
    let abs = |p: &Path| {
        std::path::absolute(p)
            .map(|p| normalise(&p))
            .unwrap_or_else(|_| p.to_path_buf())
    };
    let (path, base) = (abs(path), abs(base));
    let p: Vec<_> = path.components().collect();
    let b: Vec<_> = base.components().collect();
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return path;
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c);
    }
    out
}

/// Removes `.` and folds `..` without touching the file system.
fn normalise(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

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
