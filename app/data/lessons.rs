//! Lessons as in-house clips: each segment with its corrected steps and caption.

use std::path::{Path, PathBuf};

use super::manifest::{Clip, DataError};
use crate::lesson::{LESSON_FILE, LoadedLesson};
use crate::steps::{Vocabulary, format_class_steps};

/// The lesson files under `root`: `root` itself when it is a lesson (file or folder), else
/// every `lesson.json` below it, sorted by path.
pub fn find_lessons(root: &Path) -> Result<Vec<PathBuf>, DataError> {
    if root.is_file() || root.join(LESSON_FILE).is_file() {
        return Ok(vec![crate::lesson::resolve_lesson_path(root)?]);
    }
    if !root.is_dir() {
        return Err(DataError::Invalid {
            path: root.to_path_buf(),
            message: "no such lesson file or folder".into(),
        });
    }
    let mut found = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir)
            .map_err(|e| crate::fsutil::FileError::new(&dir, "cannot list the folder", e))?;
        for entry in entries {
            let entry = entry
                .map_err(|e| crate::fsutil::FileError::new(&dir, "cannot list the folder", e))?;
            let path = entry.path();
            // Symbolic links to folders are not followed, so a link cycle cannot loop.
            let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
            if is_dir {
                stack.push(path);
            } else if path.file_name().is_some_and(|n| {
                // `lesson.json` in a lesson's folder, and the loose `VIDEO.lesson.json` that
                // earlier versions of the studio made beside a video.
                n == LESSON_FILE || n.to_string_lossy().ends_with(".lesson.json")
            }) {
                found.push(path);
            }
        }
    }
    found.sort();
    if found.is_empty() {
        return Err(DataError::Invalid {
            path: root.to_path_buf(),
            message: format!("no {LESSON_FILE} (or NAME.lesson.json) in the folder or below it"),
        });
    }
    Ok(found)
}

/// Which segments of a lesson become clips.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LessonSegments {
    /// Every segment with steps or a caption.
    #[default]
    All,
    /// Only segments whose steps a person wrote or edited: the corrections, not a model's
    /// unchanged output.
    Corrected,
}

/// The clips of one lesson: one per segment that has steps or a caption (or, with
/// [`LessonSegments::Corrected`], one per segment a person corrected).
pub fn lesson_clips(
    lesson: &LoadedLesson,
    vocab: &Vocabulary,
    which: LessonSegments,
) -> Result<Vec<Clip>, DataError> {
    let steps = lesson.check_steps(vocab)?;
    let subtitles = lesson.segment_subtitles()?;
    let name = lesson.name();
    let video_id = lesson.lesson.video_stem().unwrap_or_else(|| name.clone());
    let split = lesson
        .lesson
        .metadata
        .extra
        .get("split")
        .and_then(|v| v.as_str())
        .map(str::to_string);
    Ok(lesson
        .lesson
        .segments
        .iter()
        .zip(steps)
        .zip(subtitles)
        .enumerate()
        .filter(|(_, ((seg, steps), _))| match which {
            LessonSegments::All => !steps.is_empty() || seg.caption.is_some(),
            LessonSegments::Corrected => {
                !steps.is_empty()
                    && seg
                        .steps
                        .iter()
                        .any(|e| e.provenance != crate::lesson::Provenance::Generated)
            }
        })
        .map(|(i, ((seg, steps), subtitle))| Clip {
            id: format!("{name}_s{i:03}"),
            video_id: video_id.clone(),
            start_secs: seg.start_secs,
            end_secs: seg.end_secs,
            features: None,
            subtitle,
            actions: (!steps.is_empty()).then(|| format_class_steps(&steps)),
            caption: seg.caption.clone(),
            split: split.clone(),
            domain: "lesson".into(),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lessons_are_found_in_their_folders_and_as_loose_files() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir_all(d.join("a")).unwrap();
        std::fs::write(d.join("a/lesson.json"), "{}").unwrap();
        std::fs::write(d.join("clip.lesson.json"), "{}").unwrap();
        std::fs::write(d.join("clip.lesson.json.autosave"), "{}").unwrap();
        std::fs::write(d.join("notes.json"), "{}").unwrap();
        assert_eq!(
            find_lessons(d).unwrap(),
            [d.join("a/lesson.json"), d.join("clip.lesson.json")]
        );
        let empty = d.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        let err = find_lessons(&empty).unwrap_err().to_string();
        assert!(err.contains("no lesson.json"), "{err}");
    }
}
