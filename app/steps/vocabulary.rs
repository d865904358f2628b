//! The verb and noun classes: the EPIC-KITCHENS-100 class lists (shipped in
//! `assets/vocab/epic100`, the default, or another copy in a folder) or the kitchen list of
//! what the bundled robot's skills and scenes cover.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::py_literal::parse_str_list;
use crate::fsutil::{FileError, read_text};

/// File names of the official class lists inside an EPIC-KITCHENS-100 annotations folder.
pub const EPIC_VERB_FILE: &str = "EPIC_100_verb_classes.csv";
pub const EPIC_NOUN_FILE: &str = "EPIC_100_noun_classes.csv";

/// The environment variable that names another folder of EPIC class lists.
pub const EPIC_DIR_ENV: &str = "SOUS_EPIC_DIR";

const KITCHEN_VERBS: &str = include_str!("../../assets/vocabulary/verbs.csv");
const KITCHEN_NOUNS: &str = include_str!("../../assets/vocabulary/nouns.csv");
const EPIC100_VERBS: &str = include_str!("../../assets/vocab/epic100/EPIC_100_verb_classes.csv");
const EPIC100_NOUNS: &str = include_str!("../../assets/vocab/epic100/EPIC_100_noun_classes.csv");

/// Whether a word is a verb or a noun.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WordKind {
    Verb,
    Noun,
}

impl fmt::Display for WordKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            WordKind::Verb => "verb",
            WordKind::Noun => "noun",
        })
    }
}

/// One verb or noun class: `0,take,"['take', 'pick-up', ...]",retrieve`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VocabClass {
    pub id: u32,
    pub key: String,
    pub instances: Vec<String>,
    pub category: String,
}

/// How a word was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MatchVia {
    Key,
    Id,
    Instance,
}

/// A word resolved to its class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WordMatch<'a> {
    pub kind: WordKind,
    pub class: &'a VocabClass,
    pub via: MatchVia,
}

/// A word that is not in the vocabulary, with the nearest class keys.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown {} '{word}'{scope}{}", kind_text(.kind), suggestion_text(.suggestions))]
pub struct UnknownWord {
    pub word: String,
    pub kind: Option<WordKind>,
    pub suggestions: Vec<String>,
    scope: &'static str,
}

fn kind_text(kind: &Option<WordKind>) -> String {
    kind.map_or_else(|| "word".to_string(), |k| k.to_string())
}

fn suggestion_text(suggestions: &[String]) -> String {
    if suggestions.is_empty() {
        String::new()
    } else {
        format!(" (did you mean {}?)", suggestions.join(", "))
    }
}

/// A failure to load a vocabulary file.
#[derive(Debug, thiserror::Error)]
pub enum VocabError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: line {line}: {message}", path.display())]
    Parse {
        path: PathBuf,
        line: u64,
        message: String,
    },
}

/// The classes of one kind, indexed by id and by every word that names them.
#[derive(Debug, Clone)]
pub struct ClassList {
    kind: WordKind,
    classes: Vec<VocabClass>,
    by_id: HashMap<u32, usize>,
    by_key: HashMap<String, usize>,
    by_instance: HashMap<String, usize>,
}

impl ClassList {
    fn new(kind: WordKind, classes: Vec<VocabClass>) -> Self {
        let mut by_id = HashMap::new();
        let mut by_key = HashMap::new();
        let mut by_instance = HashMap::new();
        for (index, class) in classes.iter().enumerate() {
            by_id.insert(class.id, index);
            by_key.insert(class.key.to_lowercase(), index);
            for instance in &class.instances {
                // The first class that lists a synonym owns it (EPIC repeats a few).
                by_instance.entry(instance.to_lowercase()).or_insert(index);
            }
        }
        Self {
            kind,
            classes,
            by_id,
            by_key,
            by_instance,
        }
    }

    /// Parses a class list in the EPIC CSV layout `id,key,instances,category`.
    pub fn from_csv(kind: WordKind, path: &Path, text: &str) -> Result<Self, VocabError> {
        let parse_err = |line: u64, message: String| VocabError::Parse {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_reader(text.as_bytes());
        let headers = reader
            .headers()
            .map_err(|e| parse_err(1, e.to_string()))?
            .clone();
        let column = |name: &str| {
            headers
                .iter()
                .position(|h| h.trim() == name)
                .ok_or_else(|| parse_err(1, format!("missing column '{name}' in the header")))
        };
        let (id_col, key_col, inst_col, cat_col) = (
            column("id")?,
            column("key")?,
            column("instances")?,
            column("category")?,
        );
        let mut classes: Vec<VocabClass> = Vec::new();
        let mut seen_ids = HashMap::new();
        let mut seen_keys = HashMap::new();
        for record in reader.records() {
            let record = record.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                parse_err(line, e.to_string())
            })?;
            let line = record.position().map_or(0, |p| p.line());
            let field = |col: usize, name: &str| {
                record
                    .get(col)
                    .map(str::trim)
                    .ok_or_else(|| parse_err(line, format!("missing field '{name}'")))
            };
            let id_text = field(id_col, "id")?;
            let id: u32 = id_text
                .parse()
                .map_err(|_| parse_err(line, format!("id {id_text:?} is not a whole number")))?;
            let key = field(key_col, "key")?.to_string();
            if key.is_empty() || key.contains(char::is_whitespace) || key.contains(',') {
                return Err(parse_err(
                    line,
                    format!("key {key:?} must be one word without spaces or commas"),
                ));
            }
            let instances = parse_str_list(field(inst_col, "instances")?)
                .map_err(|m| parse_err(line, format!("instances: {m}")))?;
            let category = field(cat_col, "category")?.to_string();
            if let Some(first) = seen_ids.insert(id, line) {
                return Err(parse_err(
                    line,
                    format!("id: {kind} id {id} is already used on line {first}"),
                ));
            }
            if let Some(first) = seen_keys.insert(key.to_lowercase(), line) {
                return Err(parse_err(
                    line,
                    format!("key: {kind} key '{key}' is already used on line {first}"),
                ));
            }
            classes.push(VocabClass {
                id,
                key,
                instances,
                category,
            });
        }
        if classes.is_empty() {
            return Err(parse_err(1, format!("no {kind} classes in the file")));
        }
        Ok(Self::new(kind, classes))
    }

    pub fn kind(&self) -> WordKind {
        self.kind
    }

    /// The classes in file order.
    pub fn classes(&self) -> &[VocabClass] {
        &self.classes
    }

    pub fn len(&self) -> usize {
        self.classes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.classes.is_empty()
    }

    pub fn by_id(&self, id: u32) -> Option<&VocabClass> {
        self.by_id.get(&id).map(|&i| &self.classes[i])
    }

    pub fn by_key(&self, key: &str) -> Option<&VocabClass> {
        self.by_key
            .get(&key.to_lowercase())
            .map(|&i| &self.classes[i])
    }

    /// Finds a class by key or by any of its instance synonyms.
    pub fn find(&self, word: &str) -> Option<WordMatch<'_>> {
        let lower = word.trim().to_lowercase();
        if let Some(&i) = self.by_key.get(&lower) {
            return Some(self.matched(i, MatchVia::Key));
        }
        self.by_instance
            .get(&lower)
            .map(|&i| self.matched(i, MatchVia::Instance))
    }

    fn matched(&self, index: usize, via: MatchVia) -> WordMatch<'_> {
        WordMatch {
            kind: self.kind,
            class: &self.classes[index],
            via,
        }
    }

    /// The keys nearest to `word` by edit distance over keys and synonyms, best first.
    pub fn nearest_keys(&self, word: &str, count: usize) -> Vec<(usize, String)> {
        let lower = word.to_lowercase();
        let mut best: HashMap<usize, usize> = HashMap::new();
        let names = self
            .by_key
            .iter()
            .chain(self.by_instance.iter())
            .map(|(name, &i)| (name, i));
        for (name, index) in names {
            let d = strsim::levenshtein(&lower, name);
            best.entry(index)
                .and_modify(|old| *old = (*old).min(d))
                .or_insert(d);
        }
        let mut ranked: Vec<(usize, String)> = best
            .into_iter()
            .map(|(i, d)| (d, self.classes[i].key.clone()))
            .collect();
        ranked.sort();
        ranked.truncate(count);
        ranked
    }

    /// [`Self::nearest_keys`] that are only a slip of the keys away (about one edit in four
    /// letters, at least one): a word like no class gets no suggestion rather than three
    /// unrelated ones.
    pub fn near_keys(&self, word: &str, count: usize) -> Vec<(usize, String)> {
        let near = ((word.chars().count() + 2) / 4).max(1);
        let mut keys = self.nearest_keys(word, count);
        keys.retain(|(d, _)| *d <= near);
        keys
    }

    /// Counts of classes per category, sorted by category name.
    pub fn category_counts(&self) -> BTreeMap<String, usize> {
        let mut counts = BTreeMap::new();
        for class in &self.classes {
            *counts.entry(class.category.clone()).or_default() += 1;
        }
        counts
    }

    /// The number of instance synonyms over all classes.
    pub fn instance_count(&self) -> usize {
        self.classes.iter().map(|c| c.instances.len()).sum()
    }
}

/// Where a vocabulary came from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase", tag = "kind", content = "path")]
pub enum VocabSource {
    /// The official EPIC-KITCHENS-100 class lists that sous ships (the default).
    Epic100,
    /// The kitchen list compiled into sous: what the bundled skills and scenes cover.
    Kitchen,
    /// The EPIC-KITCHENS-100 class CSVs in a folder.
    Epic(PathBuf),
}

impl fmt::Display for VocabSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VocabSource::Epic100 => f.write_str("EPIC-KITCHENS-100 (shipped)"),
            VocabSource::Kitchen => f.write_str("kitchen list"),
            VocabSource::Epic(dir) => write!(f, "{}", dir.display()),
        }
    }
}

/// Verb and noun classes, looked up by key, id or synonym.
#[derive(Debug, Clone)]
pub struct Vocabulary {
    source: VocabSource,
    verbs: ClassList,
    nouns: ClassList,
}

impl Vocabulary {
    /// The official EPIC-KITCHENS-100 class lists (97 verbs, 300 nouns) that sous ships in
    /// `assets/vocab/epic100`: the default vocabulary.
    pub fn epic100() -> Self {
        Self::compiled(
            VocabSource::Epic100,
            (
                "assets/vocab/epic100/EPIC_100_verb_classes.csv",
                EPIC100_VERBS,
            ),
            (
                "assets/vocab/epic100/EPIC_100_noun_classes.csv",
                EPIC100_NOUNS,
            ),
        )
    }

    /// The kitchen list: the verbs and nouns of the bundled skills, scenes and kitchen-bench
    /// tasks, with EPIC-KITCHENS-100 class ids and keys (a subset of `epic100`'s classes).
    pub fn kitchen() -> Self {
        Self::compiled(
            VocabSource::Kitchen,
            ("assets/vocabulary/verbs.csv", KITCHEN_VERBS),
            ("assets/vocabulary/nouns.csv", KITCHEN_NOUNS),
        )
    }

    fn compiled(source: VocabSource, verbs: (&str, &str), nouns: (&str, &str)) -> Self {
        let parse = |kind, (name, text): (&str, &str)| {
            ClassList::from_csv(kind, Path::new(name), text)
                .unwrap_or_else(|e| panic!("a class list compiled into sous is malformed: {e}"))
        };
        Self {
            source,
            verbs: parse(WordKind::Verb, verbs),
            nouns: parse(WordKind::Noun, nouns),
        }
    }

    /// Loads `EPIC_100_verb_classes.csv` and `EPIC_100_noun_classes.csv` from a folder.
    pub fn load_epic(dir: &Path) -> Result<Self, VocabError> {
        let load = |kind, name: &str| -> Result<ClassList, VocabError> {
            let path = dir.join(name);
            let text = read_text(&path, crate::limits::VOCABULARY)?;
            ClassList::from_csv(kind, &path, &text)
        };
        Ok(Self {
            source: VocabSource::Epic(dir.to_path_buf()),
            verbs: load(WordKind::Verb, EPIC_VERB_FILE)?,
            nouns: load(WordKind::Noun, EPIC_NOUN_FILE)?,
        })
    }

    /// The class lists in `epic_dir` if one is given, else the shipped EPIC-KITCHENS-100
    /// lists. Commands take `epic_dir` from `--epic-dir` or `SOUS_EPIC_DIR`.
    pub fn load_or_default(epic_dir: Option<&Path>) -> Result<Self, VocabError> {
        match epic_dir {
            Some(dir) => Self::load_epic(dir),
            None => Ok(Self::epic100()),
        }
    }

    /// The folder `SOUS_EPIC_DIR` names, if it is set and not empty.
    pub fn env_dir() -> Option<PathBuf> {
        std::env::var_os(EPIC_DIR_ENV)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    }

    pub fn source(&self) -> &VocabSource {
        &self.source
    }

    pub fn verbs(&self) -> &ClassList {
        &self.verbs
    }

    pub fn nouns(&self) -> &ClassList {
        &self.nouns
    }

    pub fn classes(&self, kind: WordKind) -> &ClassList {
        match kind {
            WordKind::Verb => &self.verbs,
            WordKind::Noun => &self.nouns,
        }
    }

    /// Resolves a verb by key or synonym.
    pub fn verb(&self, word: &str) -> Result<&VocabClass, UnknownWord> {
        self.word(WordKind::Verb, word).map(|m| m.class)
    }

    /// Resolves a noun by key or synonym.
    pub fn noun(&self, word: &str) -> Result<&VocabClass, UnknownWord> {
        self.word(WordKind::Noun, word).map(|m| m.class)
    }

    /// Resolves a word of one kind by key or synonym.
    pub fn word(&self, kind: WordKind, word: &str) -> Result<WordMatch<'_>, UnknownWord> {
        let list = self.classes(kind);
        list.find(word)
            .ok_or_else(|| self.unknown(word, Some(kind), list.near_keys(word, 3)))
    }

    /// Looks a word up as a verb and as a noun, by key, numeric id or synonym; verbs first.
    /// `kind` restricts the search to one kind.
    pub fn lookup(
        &self,
        word: &str,
        kind: Option<WordKind>,
    ) -> Result<Vec<WordMatch<'_>>, UnknownWord> {
        let kinds: &[WordKind] = match kind {
            Some(WordKind::Verb) => &[WordKind::Verb],
            Some(WordKind::Noun) => &[WordKind::Noun],
            None => &[WordKind::Verb, WordKind::Noun],
        };
        let trimmed = word.trim();
        let mut found = Vec::new();
        for &k in kinds {
            let list = self.classes(k);
            if let Ok(id) = trimmed.parse::<u32>() {
                if let Some(class) = list.by_id(id) {
                    found.push(WordMatch {
                        kind: k,
                        class,
                        via: MatchVia::Id,
                    });
                }
            } else if let Some(m) = list.find(trimmed) {
                found.push(m);
            }
        }
        if found.is_empty() {
            let mut suggestions: Vec<(usize, String)> = kinds
                .iter()
                .flat_map(|&k| self.classes(k).near_keys(trimmed, 3))
                .collect();
            suggestions.sort();
            suggestions.dedup_by(|a, b| a.1 == b.1);
            suggestions.truncate(3);
            return Err(self.unknown(trimmed, kind, suggestions));
        }
        Ok(found)
    }

    fn unknown(
        &self,
        word: &str,
        kind: Option<WordKind>,
        suggestions: Vec<(usize, String)>,
    ) -> UnknownWord {
        UnknownWord {
            word: word.to_string(),
            kind,
            suggestions: suggestions.into_iter().map(|(_, key)| key).collect(),
            scope: match self.source {
                VocabSource::Kitchen => " in the kitchen list",
                VocabSource::Epic100 | VocabSource::Epic(_) => "",
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kitchen_list_resolves_keys_ids_and_synonyms() {
        let v = Vocabulary::kitchen();
        assert_eq!(v.verb("pick-up").unwrap().key, "take");
        assert_eq!(v.verb("TAKE").unwrap().id, 0);
        assert_eq!(v.noun("saucer").unwrap().key, "plate");
        assert_eq!(v.noun("spoon:wooden").unwrap().key, "spoon");
        let by_id = v.lookup("7", Some(WordKind::Noun)).unwrap();
        assert_eq!(by_id[0].class.key, "bowl");
        assert_eq!(by_id[0].via, MatchVia::Id);
    }

    #[test]
    fn the_shipped_epic_lists_hold_97_verbs_and_300_nouns() {
        let v = Vocabulary::epic100();
        assert_eq!((v.verbs().len(), v.nouns().len()), (97, 300));
        assert_eq!(v.source(), &VocabSource::Epic100);
        // Every id from 0 up, in file order.
        for kind in [WordKind::Verb, WordKind::Noun] {
            for (i, class) in v.classes(kind).classes().iter().enumerate() {
                assert_eq!(class.id as usize, i, "{kind} {}", class.key);
            }
        }
        assert_eq!(v.noun("cutlery").unwrap().key, "cutlery");
        assert_eq!(v.verb("pick-up").unwrap().key, "take");
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/vocab/epic100");
        let loaded = Vocabulary::load_epic(&dir).unwrap();
        assert_eq!(loaded.nouns().classes(), v.nouns().classes());
    }

    #[test]
    fn kitchen_ids_agree_with_epic_where_both_name_a_class() {
        let epic = Vocabulary::epic100();
        let kitchen = Vocabulary::kitchen();
        for kind in [WordKind::Verb, WordKind::Noun] {
            for class in kitchen.classes(kind).classes() {
                let official = epic.classes(kind).by_id(class.id).unwrap();
                assert_eq!(official.key, class.key, "{kind} id {}", class.id);
                assert_eq!(official.category, class.category, "{kind} {}", class.key);
            }
        }
    }

    #[test]
    fn unknown_words_suggest_nearest_keys() {
        let v = Vocabulary::epic100();
        let err = v.noun("bowel").unwrap_err();
        assert_eq!(err.suggestions[0], "bowl");
        assert!(err.to_string().contains("did you mean bowl"), "{err}");
        let err = v.lookup("takke", None).unwrap_err();
        assert_eq!(err.suggestions[0], "take");
        let err = v.noun("kettel").unwrap_err();
        assert_eq!(err.suggestions[0], "kettle");
        // A word far from every name gets no suggestion.
        let err = v.lookup("flurb", None).unwrap_err();
        assert!(err.suggestions.is_empty(), "{err}");
        let err = v.noun("flurb").unwrap_err();
        assert!(err.suggestions.is_empty(), "{err}");
        assert!(!err.to_string().contains("did you mean"), "{err}");
    }

    #[test]
    fn malformed_csv_names_file_and_line() {
        let path = Path::new("verbs.csv");
        let cases = [
            (
                "id,key,category\n0,take,retrieve\n",
                "missing column 'instances'",
            ),
            (
                "id,key,instances,category\nx,take,\"['take']\",r\n",
                "line 2",
            ),
            (
                "id,key,instances,category\n0,take,\"['take'\",r\n",
                "not closed",
            ),
            (
                "id,key,instances,category\n0,take,\"['a']\",r\n0,put,\"['b']\",r\n",
                "already used on line 2",
            ),
            ("id,key,instances,category\n", "no verb classes"),
            ("id,key,instances,category\n0,take,\"['a']\"\n", "line 2"),
        ];
        for (text, expected) in cases {
            let err = ClassList::from_csv(WordKind::Verb, path, text)
                .unwrap_err()
                .to_string();
            assert!(err.starts_with("verbs.csv"), "{err}");
            assert!(err.contains(expected), "{err} should contain {expected}");
        }
    }
}
