//! The recently opened lessons, remembered in the user's configuration folder.

use std::path::{Path, PathBuf};

const KEEP: usize = 10;

/// Recent lesson paths, newest first.
#[derive(Debug, Default)]
pub struct Recent {
    file: Option<PathBuf>,
    paths: Vec<PathBuf>,
}

/// The default place: `$XDG_CONFIG_HOME/sous/recent.json` (or the platform's equivalent).
pub fn default_recent_file() -> Option<PathBuf> {
    directories::ProjectDirs::from("", "", "sous").map(|d| d.config_dir().join("recent.json"))
}

impl Recent {
    /// Reads the list; a missing or unreadable file is an empty list (it is only a
    /// convenience, and is rewritten on the next open).
    pub fn load(file: Option<PathBuf>) -> Self {
        let paths = file
            .as_deref()
            .and_then(|f| crate::fsutil::read_text(f, crate::limits::CONFIG).ok())
            .and_then(|t| serde_json::from_str::<Vec<PathBuf>>(&t).ok())
            .unwrap_or_default();
        Self { file, paths }
    }

    pub fn paths(&self) -> &[PathBuf] {
        &self.paths
    }

    /// Puts `path` first and writes the list.
    pub fn add(&mut self, path: &Path) {
        let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        self.paths.retain(|p| *p != path);
        self.paths.insert(0, path);
        self.paths.truncate(KEEP);
        let Some(file) = &self.file else { return };
        if let Some(dir) = file.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        if let Ok(json) = serde_json::to_string_pretty(&self.paths)
            && let Err(e) = crate::fsutil::write_atomic(file, json.as_bytes(), Default::default())
        {
            tracing::warn!("recent lessons not remembered: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recent_lessons_are_newest_first_without_repeats() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("sub/recent.json");
        let mut r = Recent::load(Some(file.clone()));
        r.add(Path::new("/a/lesson.json"));
        r.add(Path::new("/b/lesson.json"));
        r.add(Path::new("/a/lesson.json"));
        let again = Recent::load(Some(file));
        assert_eq!(
            again.paths(),
            &[
                PathBuf::from("/a/lesson.json"),
                PathBuf::from("/b/lesson.json")
            ]
        );
    }
}
