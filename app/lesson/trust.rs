//! Which files a lesson may name. A lesson is a file people pass around; one that names
//! `/etc/shadow` or `~/.ssh/id_rsa` as its subtitles must not get that file read, quoted in
//! an error or exported. So a lesson's files must lie in its own folder tree, unless the
//! user chose otherwise:
//!
//! - the lesson's folder, and, for a lesson in a `lessons/` folder (`PROJECT/lessons/NAME/`,
//!   as sous's bundled lessons and kitchen-bench data sets are laid out), the project's media
//!   folders ([`PROJECT_FOLDERS`]: `PROJECT/videos`, `PROJECT/scenes`, ...), never the
//!   project folder itself (which may be a home or downloads folder);
//! - sous's own assets folder (the bundled scenes and robots);
//! - files the user allowed for this lesson: named on the command line when the lesson was
//!   made (`sous lesson import`), chosen in the studio, or confirmed when it asked. These are
//!   kept in the user's settings, never in the lesson, so a lesson cannot allow itself;
//! - anything, for one run, with `--allow-outside`.
//!
//! Paths are compared after symbolic links are resolved, so a link inside the folder that
//! points out of it counts as outside.

use std::path::{Path, PathBuf};

use super::LoadedLesson;
use crate::paths::{
    PROJECT_FOLDERS, allow_outside, assets_root, canonical, canonical_folder, placed,
};
use crate::settings::Settings;

/// The folder trees a lesson's files must lie in: its folder, for
/// `PROJECT/lessons/NAME/lesson.json` the [`PROJECT_FOLDERS`] of `PROJECT`, and sous's
/// assets.
pub fn lesson_roots(lesson_file: &Path) -> Vec<PathBuf> {
    let dir = canonical_folder(lesson_file);
    let project = dir
        .parent()
        .filter(|lessons| lessons.file_name().is_some_and(|n| n == "lessons"))
        .and_then(Path::parent)
        .map(Path::to_path_buf);
    let mut roots = vec![dir];
    if let Some(project) = project {
        roots.extend(PROJECT_FOLDERS.iter().map(|f| project.join(f)));
    }
    roots.extend(assets_root());
    roots
}

/// A file a lesson names outside the trees it may use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outside {
    /// The lesson's field: "video", "audio", "subtitles" or "scene".
    pub field: &'static str,
    /// The path as resolved (symbolic links followed).
    pub path: PathBuf,
}

/// The files `loaded` names that lie outside its trees and that `settings` does not allow.
/// Empty with `--allow-outside`.
pub fn outside_files(loaded: &LoadedLesson, settings: &Settings) -> Vec<Outside> {
    if allow_outside() {
        return Vec::new();
    }
    outside_trees(loaded, settings)
}

/// [`outside_files`], `--allow-outside` or not.
fn outside_trees(loaded: &LoadedLesson, settings: &Settings) -> Vec<Outside> {
    let roots = lesson_roots(&loaded.path);
    let allowed = canonical(&loaded.path)
        .and_then(|p| settings.outside_allowed.get(&p))
        .cloned()
        .unwrap_or_default();
    loaded
        .lesson
        .files()
        .into_iter()
        .filter_map(|(field, rel)| {
            let path = placed(&loaded.resolve_field(field, rel?))?;
            let inside = roots.iter().any(|r| path.starts_with(r)) || allowed.contains(&path);
            (!inside).then_some(Outside { field, path })
        })
        .collect()
}

/// Records that the user allowed `files` for the lesson at `lesson_file`, in the settings
/// file (nothing is kept without one).
pub fn allow(settings_file: Option<&Path>, lesson_file: &Path, files: &[PathBuf]) {
    let Some(lesson) = canonical(lesson_file) else {
        return;
    };
    let files: Vec<PathBuf> = files.iter().filter_map(|f| placed(f)).collect();
    if files.is_empty() {
        return;
    }
    // A settings file that exists but cannot be read is not written over: that would lose
    // what it holds.
    let Some(mut settings) = Settings::load_existing(settings_file) else {
        tracing::warn!("the allowance is not remembered: the settings file cannot be read");
        return;
    };
    // Allowances of lessons that are gone are dropped, so the list does not only grow.
    settings.outside_allowed.retain(|l, _| l.is_file());
    let entry = settings.outside_allowed.entry(lesson).or_default();
    let before = entry.len();
    entry.extend(files);
    if entry.len() != before {
        settings.save(settings_file);
    }
}

/// Records, for a lesson just written, that its files outside its trees were the user's
/// choice (they were named on the command line or picked in the studio).
pub fn allow_its_files(settings_file: Option<&Path>, loaded: &LoadedLesson) {
    let outside: Vec<PathBuf> = outside_trees(loaded, &Settings::load(settings_file))
        .into_iter()
        .map(|o| o.path)
        .collect();
    allow(settings_file, &loaded.path, &outside);
}
