//! METEOR 1.5's synonym module: two words match when their WordNet synsets meet, looking
//! through irregular inflections (`english.exceptions`) and METEOR's suffix rules.

use std::collections::HashMap;
use std::io::Read;
use std::sync::OnceLock;

const SYNSETS_GZ: &[u8] = include_bytes!("data/wordnet-synsets.gz");
const EXCEPTIONS_GZ: &[u8] = include_bytes!("data/wordnet-exceptions.gz");

/// METEOR's suffix rules, tried in order: (suffix, replacement).
const MORPH_RULES: &[(&str, &str)] = &[
    ("s", ""),
    ("ses", "s"),
    ("xes", "x"),
    ("zes", "z"),
    ("ches", "ch"),
    ("shes", "sh"),
    ("men", "man"),
    ("ies", "y"),
    ("s", ""),
    ("ies", "y"),
    ("es", "e"),
    ("es", ""),
    ("ed", "e"),
    ("ed", ""),
    ("ing", "e"),
    ("ing", ""),
    ("er", ""),
    ("est", ""),
    ("er", "e"),
    ("est", "e"),
];

/// WordNet synsets by word, and base forms by irregular inflection.
pub struct SynonymDictionary {
    synsets: HashMap<String, Box<[u32]>>,
    bases: HashMap<String, Vec<String>>,
}

fn gunzip(bytes: &[u8]) -> String {
    let mut text = String::new();
    flate2::read::GzDecoder::new(bytes)
        .read_to_string(&mut text)
        .unwrap_or_else(|e| panic!("the bundled WordNet data is corrupt: {e}"));
    text
}

/// Pairs of lines: a key line, then a value line.
fn line_pairs(text: &str) -> impl Iterator<Item = (&str, &str)> {
    let mut lines = text.split('\n');
    std::iter::from_fn(move || Some((lines.next()?, lines.next()?)))
}

fn tokens(s: &str) -> impl Iterator<Item = &str> {
    s.split([' ', '\t', '\n', '\r', '\x0C'])
        .filter(|t| !t.is_empty())
}

impl SynonymDictionary {
    /// The English dictionary bundled with sous, loaded once.
    pub fn english() -> &'static SynonymDictionary {
        static DICT: OnceLock<SynonymDictionary> = OnceLock::new();
        DICT.get_or_init(|| Self::from_text(&gunzip(SYNSETS_GZ), &gunzip(EXCEPTIONS_GZ)))
    }

    fn from_text(synsets: &str, exceptions: &str) -> Self {
        let mut bases: HashMap<String, Vec<String>> = HashMap::new();
        for (base, inflections) in line_pairs(exceptions) {
            for w in tokens(inflections) {
                bases
                    .entry(w.to_string())
                    .or_default()
                    .push(base.to_string());
            }
        }
        let synsets = line_pairs(synsets)
            .map(|(word, ids)| {
                let mut ids: Vec<u32> = tokens(ids).filter_map(|t| t.parse().ok()).collect();
                ids.sort_unstable();
                ids.dedup();
                (word.to_string(), ids.into_boxed_slice())
            })
            .collect();
        Self { synsets, bases }
    }

    fn direct(&self, word: &str) -> &[u32] {
        self.synsets.get(word).map_or(&[], |s| s)
    }

    /// The dictionary form METEOR's rules give a word, if it has synsets.
    fn morph<'a>(&self, word: &'a str) -> Option<std::borrow::Cow<'a, str>> {
        if word.ends_with("ss") || word.chars().count() <= 2 {
            return Some(word.into());
        }
        MORPH_RULES.iter().find_map(|(suffix, with)| {
            let stem = word.strip_suffix(suffix)?;
            let candidate = format!("{stem}{with}");
            self.synsets
                .contains_key(&candidate)
                .then_some(candidate.into())
        })
    }

    /// Every synset of a word: its own and those of its base forms, sorted.
    pub fn synsets_of(&self, word: &str) -> Vec<u32> {
        let mut out: Vec<u32> = self.direct(word).to_vec();
        match self.bases.get(word) {
            Some(bases) => {
                for b in bases {
                    out.extend_from_slice(self.direct(b));
                }
            }
            None => {
                if let Some(base) = self.morph(word) {
                    out.extend_from_slice(self.direct(&base));
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }
}

/// Whether two sorted id lists share an id.
pub fn share_any(a: &[u32], b: &[u32]) -> bool {
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => return true,
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synonyms_inflections_and_non_synonyms() {
        let d = SynonymDictionary::english();
        let syn = |a: &str, b: &str| share_any(&d.synsets_of(a), &d.synsets_of(b));
        assert!(syn("take", "remove"));
        assert!(syn("put", "place"));
        assert!(syn("rinse", "wash"));
        assert!(syn("dogs", "dog"));
        assert!(
            syn("geese", "goose"),
            "irregular inflections go through the exceptions"
        );
        assert!(!syn("bowl", "tap"));
        assert!(d.synsets_of("qwertyuiop").is_empty());
    }
}
