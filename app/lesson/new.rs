//! A new lesson of a video, laid out as every command expects: a folder of its own with
//! `lesson.json`, the video and its subtitles, and a scene that survives copying.

use std::fs;
use std::path::{Path, PathBuf};

use super::{LESSON_FILE, Lesson, LessonError, LoadedLesson};
use crate::fsutil::{FileError, OutputDir};

/// What [`make_lesson_folder`] made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MadeLesson {
    /// The `lesson.json` file.
    pub lesson: PathBuf,
    /// A lesson was there already: nothing was written, this is it.
    pub existed: bool,
    /// What was put beside it, in words ("the video clip.mp4", "the subtitles clip.srt").
    pub copied: Vec<String>,
}

/// The lesson folder a new lesson of `video` gets inside `parent`: `parent/STEM`, or the
/// first of `STEM-2`, `STEM-3`, ... that is free, unless `parent/STEM` already holds a lesson
/// (which is then the answer, to be opened rather than made again).
pub fn lesson_folder_for(video: &Path, parent: &Path) -> PathBuf {
    let stem = video.file_stem().map_or_else(
        || "lesson".to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    let first = parent.join(&stem);
    if first.join(LESSON_FILE).is_file() || fs::symlink_metadata(&first).is_err() {
        return first;
    }
    (2..)
        .map(|k| parent.join(format!("{stem}-{k}")))
        .find(|d| fs::symlink_metadata(d).is_err() || d.join(LESSON_FILE).is_file())
        .unwrap_or(first)
}

/// The subtitles that belong to `video`: `STEM.srt` or `STEM.vtt` beside it.
pub fn subtitles_beside(video: &Path) -> Option<PathBuf> {
    ["srt", "vtt"]
        .iter()
        .map(|ext| video.with_extension(ext))
        .find(|p| p.is_file())
}

/// Makes the lesson folder `dir` for `video`: the video and the subtitles beside it
/// ([`subtitles_beside`]) are put in it (hard-linked where the file system allows, else
/// copied; files already in `dir` are used as they are), and `lesson.json` names them, with
/// `scene` as its scene (`sous:kitchen`, or a path) and the video's name as its title. A
/// `dir` that already holds a lesson is left alone ([`MadeLesson::existed`]). On failure
/// nothing that was made stays.
pub fn make_lesson_folder(
    video: &Path,
    dir: &Path,
    scene: Option<&str>,
) -> Result<MadeLesson, LessonError> {
    let lesson_file = dir.join(LESSON_FILE);
    if lesson_file.is_file() {
        return Ok(MadeLesson {
            lesson: lesson_file,
            existed: true,
            copied: Vec::new(),
        });
    }
    let meta =
        fs::metadata(video).map_err(|e| FileError::new(video, "cannot read the video", e))?;
    if !meta.is_file() {
        return Err(LessonError::NotFound {
            path: video.to_path_buf(),
            message: "not a video file".into(),
        });
    }
    let output = OutputDir::create(dir)?;
    let mut lesson = Lesson::new();
    let mut copied = Vec::new();
    let video_name = put_in(video, dir)?;
    copied.push(format!("the video {video_name}"));
    lesson.video = Some(video_name);
    if let Some(subs) = subtitles_beside(video) {
        let name = put_in(&subs, dir)?;
        copied.push(format!("the subtitles {name}"));
        lesson.subtitles = Some(name);
    }
    lesson.scene = scene.map(str::to_string);
    lesson.metadata.title = video.file_stem().map(|s| s.to_string_lossy().into_owned());
    let mut loaded = LoadedLesson::new(lesson_file, lesson);
    loaded.save()?;
    output.keep();
    Ok(MadeLesson {
        lesson: loaded.path,
        existed: false,
        copied,
    })
}

/// Puts `file` into `dir` under its own name (a hard link, else a copy) and gives the name;
/// a file of that name already in `dir` is taken as it is.
fn put_in(file: &Path, dir: &Path) -> Result<String, LessonError> {
    let name = file
        .file_name()
        .ok_or_else(|| LessonError::NotFound {
            path: file.to_path_buf(),
            message: "not a file name".into(),
        })?
        .to_string_lossy()
        .into_owned();
    let target = dir.join(&name);
    let same = |a: &Path, b: &Path| matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y);
    if target.exists() {
        if same(file, &target) || target.is_file() {
            return Ok(name);
        }
        return Err(LessonError::NotFound {
            path: target,
            message: "is in the way and is not a file".into(),
        });
    }
    if fs::hard_link(file, &target).is_err() {
        fs::copy(file, &target)
            .map_err(|e| FileError::new(&target, "cannot copy the file here", e))?;
    }
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_with_the_video_its_subtitles_and_the_scene() {
        let dir = tempfile::tempdir().unwrap();
        let video = dir.path().join("clip.mp4");
        fs::write(&video, b"not really a video").unwrap();
        fs::write(
            dir.path().join("clip.srt"),
            "1\n00:00:00,000 --> 00:00:01,000\nhi\n",
        )
        .unwrap();
        let out = dir.path().join("lessons");
        let folder = lesson_folder_for(&video, &out);
        assert_eq!(folder, out.join("clip"));
        let made = make_lesson_folder(&video, &folder, Some("sous:kitchen")).unwrap();
        assert!(!made.existed);
        assert_eq!(made.lesson, folder.join("lesson.json"));
        assert_eq!(
            made.copied,
            ["the video clip.mp4", "the subtitles clip.srt"]
        );
        let loaded = LoadedLesson::load(&folder).unwrap();
        assert_eq!(loaded.lesson.video.as_deref(), Some("clip.mp4"));
        assert_eq!(loaded.lesson.subtitles.as_deref(), Some("clip.srt"));
        assert_eq!(loaded.lesson.scene.as_deref(), Some("sous:kitchen"));
        assert_eq!(loaded.lesson.metadata.title.as_deref(), Some("clip"));
        assert!(
            loaded.missing_files().is_empty(),
            "{:?}",
            loaded.missing_files()
        );
        // Again: the lesson is there, nothing is written.
        let again = make_lesson_folder(&video, &lesson_folder_for(&video, &out), None).unwrap();
        assert!(again.existed);
        // A folder of that name that is not a lesson is not used.
        fs::create_dir_all(dir.path().join("taken/clip")).unwrap();
        assert_eq!(
            lesson_folder_for(&video, &dir.path().join("taken")),
            dir.path().join("taken/clip-2")
        );
    }

    #[test]
    fn a_missing_video_names_it_and_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("new/clip");
        let err = make_lesson_folder(&dir.path().join("gone.mp4"), &folder, None).unwrap_err();
        assert!(err.to_string().contains("gone.mp4"), "{err}");
        assert!(!dir.path().join("new").exists());
    }
}
