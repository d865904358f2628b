//! What sous remembers between runs, in the user's configuration folder
//! (`$XDG_CONFIG_HOME/sous/settings.json`): the Whisper folder last chosen, and the files
//! outside a lesson's folder that the user allowed it to name.
//!
//! It is only a convenience: a missing or unreadable file is no settings, and a setting that
//! no longer holds (a folder that moved) is ignored.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The remembered settings.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// The Whisper folder chosen last (studio or command line).
    pub whisper_dir: Option<PathBuf>,
    /// Files outside a lesson's folder that the user allowed it to name, by lesson file
    /// (all paths canonical; see `lesson::trust`).
    pub outside_allowed: BTreeMap<PathBuf, BTreeSet<PathBuf>>,
    /// The name a person's step changes are signed with (`by` in the lesson); default their
    /// login name.
    pub author: Option<String>,
}

/// The `author` setting for a name typed in the preferences: trimmed, `None` when blank
/// (the login name then).
pub fn author_setting(name: Option<&str>) -> Option<String> {
    name.map(str::trim)
        .filter(|n| !n.is_empty())
        .map(str::to_string)
}

/// Who a person's changes are signed with: the `author` setting, else the login name
/// (`USER`, `LOGNAME`, `USERNAME`), else "unknown".
pub fn author_name(author: Option<&str>) -> String {
    author_setting(author)
        .or_else(|| {
            ["USER", "LOGNAME", "USERNAME"]
                .iter()
                .find_map(|k| std::env::var(k).ok().filter(|v| !v.trim().is_empty()))
        })
        .unwrap_or_else(|| "unknown".to_string())
}

/// The default place: `$XDG_CONFIG_HOME/sous/settings.json` (or the platform's equivalent).
pub fn default_settings_file() -> Option<PathBuf> {
    directories::ProjectDirs::from("", "", "sous").map(|d| d.config_dir().join("settings.json"))
}

impl Settings {
    /// Reads `file`; anything wrong with it gives the defaults.
    pub fn load(file: Option<&Path>) -> Self {
        file.and_then(|f| crate::fsutil::read_text(f, crate::limits::CONFIG).ok())
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default()
    }

    /// Reads `file` for a change to be saved: the defaults when there is no file yet, `None`
    /// when one exists but cannot be read (writing over it would lose what it holds).
    pub fn load_existing(file: Option<&Path>) -> Option<Self> {
        let Some(f) = file else {
            return Some(Self::default());
        };
        if !f.exists() {
            return Some(Self::default());
        }
        let text = crate::fsutil::read_text(f, crate::limits::CONFIG).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Remembers `dir` (made absolute) as the Whisper folder in `file`, writing it only
    /// when it changed.
    pub fn remember_whisper_dir(file: Option<&Path>, dir: &Path) {
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
        let mut settings = Self::load(file);
        if settings.whisper_dir.as_ref() != Some(&dir) {
            settings.whisper_dir = Some(dir);
            settings.save(file);
        }
    }

    /// Writes `file` atomically; a failure is logged, not fatal.
    pub fn save(&self, file: Option<&Path>) {
        if let Some(file) = file
            && let Err(e) = self.write(file)
        {
            tracing::warn!("settings not remembered: {e}");
        }
    }

    /// Writes `file` atomically (its folder made if need be).
    pub fn write(&self, file: &Path) -> Result<(), String> {
        if let Some(dir) = file.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        let json = serde_json::to_string_pretty(self).map_err(|e| e.to_string())?;
        crate::fsutil::write_atomic(file, json.as_bytes(), Default::default())
            .map_err(|e| e.to_string())
    }

    /// Sets the name a person's step changes are signed with in `file` (`None` or blank:
    /// their login name again). Refused, naming the file, when it exists but cannot be
    /// read: writing over it would lose what it holds.
    pub fn set_author(file: &Path, name: Option<&str>) -> Result<(), String> {
        let Some(mut settings) = Self::load_existing(Some(file)) else {
            return Err(format!(
                "{}: the settings file cannot be read, so it is not written over; mend or remove it",
                file.display()
            ));
        };
        settings.author = author_setting(name);
        settings.write(file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_survive_a_round_trip_and_bad_files_are_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("sub/settings.json");
        assert_eq!(Settings::load(Some(&file)), Settings::default());
        let s = Settings {
            whisper_dir: Some(PathBuf::from("/models/whisper-tiny.en")),
            ..Settings::default()
        };
        s.save(Some(&file));
        assert_eq!(Settings::load(Some(&file)), s);
        std::fs::write(&file, "{ not json").unwrap();
        assert_eq!(Settings::load(Some(&file)), Settings::default());
        assert_eq!(Settings::load(None), Settings::default());
    }
}
