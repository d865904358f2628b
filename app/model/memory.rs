//! The narration memory: the class sequence of each narration seen in training (its most
//! frequent one), kept beside a checkpoint (`memory.json`). Where a subtitle's parts are
//! narrations the memory holds, their remembered steps replace what the network wrote for
//! them, as a translation memory does for a machine translation. Annotators write the same
//! short narrations again and again (`take plate`, `open tap`) with conventions the words do
//! not give (`close tap` is `turn-off tap`); the memory keeps those exactly, and the network
//! reads everything else.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::DecodeOptions;
use super::vocab::ActionVocab;
use crate::fsutil::{self, AtomicOptions, FileError};
use crate::steps::narration::words;
use crate::steps::{Lexicon, format_class_steps};

/// The file name of the memory inside a checkpoint folder.
pub const MEMORY_FILE: &str = "memory.json";

const FORMAT: &str = "sous.narration-memory/1";

/// Narrations and their steps (class keys, `turn-off tap`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NarrationMemory {
    format: String,
    entries: BTreeMap<String, String>,
}

/// A memory that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum MemoryError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: {message}", path.display())]
    Invalid {
        path: std::path::PathBuf,
        message: String,
    },
}

/// A subtitle's parts: split at punctuation (not at `and` or `then`, which a narration may
/// hold), each as its lower-case words joined by one space.
pub fn parts(text: &str) -> Vec<String> {
    text.split([',', ';', '.', '!', '?', '\n'])
        .map(|p| words(p).join(" "))
        .filter(|p| !p.is_empty())
        .collect()
}

/// The key of one narration: its only part, or none when it splits into several.
fn key(narration: &str) -> Option<String> {
    let [key] = parts(narration).try_into().ok()?;
    Some(key)
}

impl NarrationMemory {
    /// Builds the memory from (narration, steps) pairs, one annotated action each. Each
    /// narration keeps its most frequent steps (ties: the first seen). A narration that splits
    /// into several parts, or steps that are not one step, are left out.
    pub fn from_pairs<'a>(pairs: impl IntoIterator<Item = (&'a str, &'a str)>) -> Self {
        let mut counts: HashMap<String, Vec<(String, usize)>> = HashMap::new();
        for (narration, steps) in pairs {
            let steps = steps.trim();
            let Some(key) = key(narration).filter(|_| !steps.is_empty() && !steps.contains(','))
            else {
                continue;
            };
            let seen = counts.entry(key).or_default();
            match seen.iter_mut().find(|(s, _)| s == steps) {
                Some((_, n)) => *n += 1,
                None => seen.push((steps.to_string(), 1)),
            }
        }
        let entries = counts
            .into_iter()
            .filter_map(|(key, seen)| {
                // max_by_key keeps the last of equals: walk in reverse for the first seen.
                let best = seen.iter().rev().max_by_key(|(_, n)| *n)?.0.clone();
                Some((key, best))
            })
            .collect();
        Self {
            format: FORMAT.into(),
            entries,
        }
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// The remembered steps of one narration (a single part), whatever decoding allows.
    pub fn get(&self, narration: &str) -> Option<&str> {
        self.entries.get(&key(narration)?).map(String::as_str)
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Whether decoding may write `steps` (class keys, `take plate, put plate`): the classes
    /// are the model's and pass task knowledge.
    fn allowed(steps: &str, actions: &ActionVocab, opts: &DecodeOptions) -> bool {
        steps.split(',').all(|step| {
            let mut words = step.split_whitespace();
            let Some(first) = words.next() else {
                return true;
            };
            let Some(verb) = actions.verbs.iter().position(|v| v == first) else {
                return false;
            };
            if opts
                .allowed_verbs
                .as_ref()
                .is_some_and(|a| !a.contains(&verb))
            {
                return false;
            }
            words.all(|noun| {
                actions
                    .nouns
                    .iter()
                    .position(|k| k == noun)
                    .is_some_and(|n| opts.allowed_nouns.as_ref().is_none_or(|a| a.contains(&n)))
            })
        })
    }

    /// The remembered steps of one part, if decoding may write them.
    fn recall(&self, part: &str, actions: &ActionVocab, opts: &DecodeOptions) -> Option<&str> {
        let steps = self.entries.get(part)?;
        Self::allowed(steps, actions, opts).then_some(steps.as_str())
    }

    /// The steps for a subtitle, given what the network wrote for it:
    /// - every part of the subtitle remembered: the remembered steps;
    /// - the network wrote one step a part: each remembered part's step in place of the
    ///   network's;
    /// - some part remembered (the subtitle reads as narrations) but the network wrote another
    ///   number of steps, so it lost its place: each part from the memory, else from the
    ///   dictionary `parser` (when given, and when decoding may write what it reads);
    /// - otherwise the network's.
    pub fn apply(
        &self,
        subtitle: Option<&str>,
        written: &str,
        actions: &ActionVocab,
        opts: &DecodeOptions,
        parser: Option<&Lexicon>,
    ) -> String {
        let Some(subtitle) = subtitle else {
            return written.to_string();
        };
        let parts = parts(subtitle);
        if parts.is_empty() {
            return written.to_string();
        }
        let recalled: Vec<Option<&str>> = parts
            .iter()
            .map(|p| self.recall(p, actions, opts))
            .collect();
        if recalled.iter().all(Option::is_some) {
            return recalled
                .into_iter()
                .flatten()
                .collect::<Vec<_>>()
                .join(", ");
        }
        let steps: Vec<&str> = written
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .collect();
        if steps.len() == parts.len() {
            return steps
                .iter()
                .zip(&recalled)
                .map(|(step, r)| r.unwrap_or(step))
                .collect::<Vec<_>>()
                .join(", ");
        }
        if let Some(parser) = parser.filter(|_| recalled.iter().any(Option::is_some)) {
            let read: Vec<String> = parts
                .iter()
                .zip(&recalled)
                .map(|(part, r)| match r {
                    Some(steps) => steps.to_string(),
                    None => format_class_steps(&parser.parse(part)),
                })
                .filter(|s| !s.is_empty())
                .collect();
            let read = read.join(", ");
            if !read.is_empty() && Self::allowed(&read, actions, opts) {
                return read;
            }
        }
        written.to_string()
    }

    /// Reads `memory.json` from a checkpoint folder; `None` when there is none.
    pub fn load(dir: &Path) -> Result<Option<Self>, MemoryError> {
        let path = dir.join(MEMORY_FILE);
        if !path.exists() {
            return Ok(None);
        }
        let text = fsutil::read_text(&path, crate::limits::DATA)?;
        let memory: Self = fsutil::parse_json(&text).map_err(|e| MemoryError::Invalid {
            path: path.clone(),
            message: e.to_string(),
        })?;
        if memory.format != FORMAT {
            return Err(MemoryError::Invalid {
                path,
                message: format!("format is '{}', this sous reads '{FORMAT}'", memory.format),
            });
        }
        Ok(Some(memory))
    }

    /// Writes `memory.json` into a checkpoint folder (atomically).
    pub fn save(&self, dir: &Path) -> Result<(), MemoryError> {
        let path = dir.join(MEMORY_FILE);
        let text = serde_json::to_string_pretty(self).map_err(|e| MemoryError::Invalid {
            path: path.clone(),
            message: e.to_string(),
        })?;
        fsutil::write_atomic(&path, text.as_bytes(), AtomicOptions::default())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::steps::Vocabulary;

    fn memory() -> NarrationMemory {
        NarrationMemory::from_pairs([
            ("close tap", "turn-off tap"),
            ("Close tap", "turn-off tap"),
            ("close tap", "close tap"),
            ("take plate", "take plate"),
            ("put plate, take cup", "put plate"),
        ])
    }

    #[test]
    fn each_narration_keeps_its_most_frequent_steps() {
        let m = memory();
        assert_eq!(m.len(), 2, "{m:?}");
        assert_eq!(m.entries["close tap"], "turn-off tap");
        assert_eq!(m.get("Close  tap"), Some("turn-off tap"));
        assert_eq!(m.get("close tap, take plate"), None);
        assert_eq!(
            parts("Put the plate, then; take cup!"),
            ["put the plate", "then", "take cup"]
        );
    }

    #[test]
    fn remembered_parts_replace_the_networks_steps() {
        let vocab = Vocabulary::epic100();
        let actions = ActionVocab::from_vocabulary(&vocab);
        let opts = DecodeOptions::within(&vocab, &actions, None);
        let m = memory();
        let apply = |sub: &str, written: &str| m.apply(Some(sub), written, &actions, &opts, None);
        // Every part remembered.
        assert_eq!(
            apply("close tap, take plate", "close tap"),
            "turn-off tap, take plate"
        );
        // One step a part: the remembered one replaced.
        assert_eq!(
            apply("close tap, wash cup", "close tap, wash cup"),
            "turn-off tap, wash cup"
        );
        // Otherwise the network's.
        assert_eq!(apply("close tap, wash cup", "wash cup"), "wash cup");
        assert_eq!(m.apply(None, "wash cup", &actions, &opts, None), "wash cup");
        // A remembered part, and the network lost its place: the memory, else the parser.
        let parser = Lexicon::new(&vocab);
        assert_eq!(
            m.apply(
                Some("close tap, wash cup"),
                "wash cup",
                &actions,
                &opts,
                Some(&parser)
            ),
            "turn-off tap, wash cup"
        );
        // Nothing remembered: the network's, whatever its count.
        assert_eq!(
            m.apply(
                Some("rinse cup, wash cup"),
                "wash cup",
                &actions,
                &opts,
                Some(&parser)
            ),
            "wash cup"
        );
        // Task knowledge: a remembered noun that is not on the workbench is not recalled.
        let plate = actions.nouns.iter().position(|n| n == "plate").unwrap();
        let cup = actions.nouns.iter().position(|n| n == "cup").unwrap();
        let tk = DecodeOptions::within(&vocab, &actions, Some([cup].into()));
        assert_eq!(
            m.apply(Some("take plate"), "take cup", &actions, &tk, None),
            "take cup"
        );
        let tk = DecodeOptions::within(&vocab, &actions, Some([plate].into()));
        assert_eq!(
            m.apply(Some("take plate"), "take cup", &actions, &tk, None),
            "take plate"
        );
    }

    #[test]
    fn the_memory_round_trips_through_its_file_and_bad_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        assert!(NarrationMemory::load(dir.path()).unwrap().is_none());
        let m = memory();
        m.save(dir.path()).unwrap();
        assert_eq!(NarrationMemory::load(dir.path()).unwrap(), Some(m));
        std::fs::write(dir.path().join(MEMORY_FILE), "{\"format\": 3}").unwrap();
        let err = NarrationMemory::load(dir.path()).unwrap_err().to_string();
        assert!(err.contains(MEMORY_FILE), "{err}");
    }
}
