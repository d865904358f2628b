//! The narration memory: the class sequence of each narration seen in training (its most
//! frequent one), kept beside a checkpoint (`memory.json`). Where a subtitle's parts are
//! narrations the memory holds, their remembered steps replace what the network wrote for
//! them, as a translation memory does for a machine translation. Annotators write the same
//! short narrations again and again (`take plate`, `open tap`) with conventions the words do
//! not give (`close tap` is `turn-off tap`); the memory keeps those exactly, and the network
//! reads everything else.
//!
//! It also keeps templates: narrations with the phrases that name a noun left open and the
//! other words stemmed (`take # from #`), and the steps their narrations were annotated with,
//! each noun written as the phrase it came from (`take $0 $1`). A template is kept only when
//! enough training narrations agree on it (`TEMPLATE_MIN_COUNT`, `TEMPLATE_MIN_SHARE`), and it
//! reads a part that is not remembered whole: `taking knife from drawer`, never seen, as
//! `take knife drawer`.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use rust_stemmers::{Algorithm, Stemmer};
use serde::{Deserialize, Serialize};

use super::DecodeOptions;
use super::vocab::ActionVocab;
use crate::fsutil::{self, AtomicOptions, FileError};
use crate::steps::narration::words;
use crate::steps::{Lexicon, format_class_steps};

/// The file name of the memory inside a checkpoint folder.
pub const MEMORY_FILE: &str = "memory.json";

const FORMAT: &str = "sous.narration-memory/2";
/// The format before templates; read as a memory without them.
const FORMAT_V1: &str = "sous.narration-memory/1";

/// Training narrations a template needs before it is kept.
pub const TEMPLATE_MIN_COUNT: usize = 2;
/// The share of a template's training narrations that must agree on its steps.
pub const TEMPLATE_MIN_SHARE: f64 = 0.8;

/// Narrations and their steps (class keys, `turn-off tap`), and templates of narrations.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NarrationMemory {
    format: String,
    entries: BTreeMap<String, String>,
    /// `take # from #` -> `take $0 $1`: each `#` a phrase that names a noun, each `$i` the
    /// noun of the i-th phrase.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    templates: BTreeMap<String, String>,
    /// When the memory's steps replace the network's.
    #[serde(default, skip_serializing_if = "MemoryRule::is_parts")]
    rule: MemoryRule,
    /// Below this probability of the network's verb, a part neither remembered nor templated
    /// takes the dictionary parser's verb (chosen on validation clips); `VERB_CONFIDENCE`
    /// when not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    verb_below: Option<f32>,
    /// Whether a step written again is kept (chosen on validation clips with the rule).
    #[serde(default, skip_serializing_if = "Repeats::is_kept")]
    repeats: Repeats,
}

/// When a memory's steps replace the network's (chosen on validation clips).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MemoryRule {
    /// Part by part, as [`NarrationMemory::apply`] says: right for narrations joined by
    /// punctuation, one step a part.
    #[default]
    Parts,
    /// Only where every part of the subtitle is recalled; otherwise the network's steps
    /// stand. Speech, whose punctuation falls anywhere, is then left to the network.
    Whole,
    /// Where every part is recalled, as `Whole`; where the network wrote one step a part, each
    /// part recalled replaces its step and the others keep the network's; nothing else (no
    /// dictionary parser: on speech its nouns take in quantities and durations, `pour oil
    /// for a minute` -> `pour oil alarm`).
    Recalled,
}

impl MemoryRule {
    pub const ALL: [MemoryRule; 3] = [MemoryRule::Parts, MemoryRule::Whole, MemoryRule::Recalled];

    fn is_parts(&self) -> bool {
        *self == MemoryRule::Parts
    }

    pub fn name(self) -> &'static str {
        match self {
            MemoryRule::Parts => "parts",
            MemoryRule::Whole => "whole",
            MemoryRule::Recalled => "recalled",
        }
    }
}

/// Whether a step the model writes again is kept (chosen on validation clips).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Repeats {
    /// Every step as written.
    #[default]
    Kept,
    /// A step the clip already holds is dropped while the clip has more steps than its
    /// subtitle says verbs (at least one): `alright, move the glass` is one `move glass`,
    /// where a decoder trained on comma-joined narrations writes one step a comma, and a long
    /// run of speech is not stuttered (`wash carrot, peel carrot, wash carrot` for "wash the
    /// carrots and then peel them"); `take plate, take plate` stays two. Verbs are counted,
    /// not matched to the steps', as annotators' conventions differ from the words (`open
    /// tap` is `turn-on tap`). Steps unlike each other always stay.
    AsSaid,
}

impl Repeats {
    pub const ALL: [Repeats; 2] = [Repeats::Kept, Repeats::AsSaid];

    fn is_kept(&self) -> bool {
        *self == Repeats::Kept
    }

    pub fn name(self) -> &'static str {
        match self {
            Repeats::Kept => "kept",
            Repeats::AsSaid => "as-said",
        }
    }
}

/// `steps` with the steps written again dropped, first to last, while there are more steps
/// than verbs `subtitle` says (at least one): [`Repeats::AsSaid`].
fn as_said(
    steps: Vec<(String, StepSource)>,
    subtitle: &str,
    lexicon: &Lexicon,
) -> Vec<(String, StepSource)> {
    let said = lexicon.verbs_said(&words(subtitle)).len().max(1);
    let mut excess = steps.len().saturating_sub(said);
    let mut kept: Vec<(String, StepSource)> = Vec::with_capacity(steps.len());
    for (step, source) in steps {
        if excess > 0 && kept.iter().any(|(s, _)| *s == step) {
            excess -= 1;
            continue;
        }
        kept.push((step, source));
    }
    kept
}

/// What the network wrote for a clip: its steps, and with greedy decoding the probability of
/// each step's verb (empty when not known).
#[derive(Debug, Clone, Copy)]
pub struct Written<'a> {
    pub steps: &'a str,
    pub verb_confidence: &'a [f32],
}

impl<'a> Written<'a> {
    /// Steps without confidences.
    pub fn plain(steps: &'a str) -> Self {
        Self {
            steps,
            verb_confidence: &[],
        }
    }
}

/// Below this probability of the network's verb, a part that neither the memory nor a
/// template reads takes the dictionary parser's verb, unless the memory was given its own
/// ([`NarrationMemory::with_verb_below`]; measured on the validation clips of the bundled
/// model of 2026-12-18).
pub const VERB_CONFIDENCE: f32 = 0.8;

/// The verb thresholds a memory's validation may choose from (0: the network's verb always
/// stands, above 1: the parser's verb always).
pub const VERB_THRESHOLDS: [f32; 8] = [0.0, 0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 1.01];

/// Where a step the model wrote came from (`NarrationMemory::apply_traced`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StepSource {
    /// The network's own step.
    Network,
    /// A training narration remembered whole.
    Remembered,
    /// A template of training narrations.
    Template,
    /// The dictionary parser's step.
    Parser,
    /// The network's verb with the dictionary parser's nouns.
    ParserNouns,
}

impl StepSource {
    pub const ALL: [StepSource; 5] = [
        StepSource::Network,
        StepSource::Remembered,
        StepSource::Template,
        StepSource::Parser,
        StepSource::ParserNouns,
    ];

    pub fn name(self) -> &'static str {
        match self {
            StepSource::Network => "network",
            StepSource::Remembered => "remembered",
            StepSource::Template => "template",
            StepSource::Parser => "parser",
            StepSource::ParserNouns => "parser-nouns",
        }
    }
}

/// Steps as one text (`take cup, wash cup`), whoever wrote them.
pub fn join_steps(steps: &[(String, StepSource)]) -> String {
    steps
        .iter()
        .map(|(step, _)| step.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The steps of a text (`take cup, wash cup`), trimmed, empty ones left out.
pub fn split_steps(steps: &str) -> impl Iterator<Item = &str> {
    steps.split(',').map(str::trim).filter(|s| !s.is_empty())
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

/// Words a template leaves out (`take the cup` reads as `take cup`).
const DETERMINERS: &[&str] = &[
    "a", "an", "the", "some", "my", "your", "this", "that", "its", "their",
];

/// A part with each phrase that names a noun replaced by `#`, its other words stemmed and
/// its determiners left out (`taking the cups` reads as `take #`), and those nouns' class
/// keys in order; `None` when no phrase names a noun.
fn template_of<'l>(part: &str, lexicon: &'l Lexicon) -> Option<(String, Vec<&'l str>)> {
    let words = words(part);
    let spans = lexicon.noun_spans(&words);
    if spans.is_empty() {
        return None;
    }
    let stemmer = Stemmer::create(Algorithm::English);
    let kept = |range: std::ops::Range<usize>| {
        words[range]
            .iter()
            .filter(|w| !DETERMINERS.contains(&w.as_str()))
            .map(|w| stemmer.stem(w))
    };
    let mut key: Vec<Cow<str>> = Vec::new();
    let mut at = 0;
    for (span, _) in &spans {
        key.extend(kept(at..span.start));
        key.push(Cow::Borrowed("#"));
        at = span.end;
    }
    key.extend(kept(at..words.len()));
    let nouns = spans.into_iter().map(|(_, n)| n.key.as_str()).collect();
    Some((key.join(" "), nouns))
}

/// One step (`take plate drawer`) with each noun that one of `nouns` names written as its
/// slot (`take $0 $1`); other nouns stay as they are.
fn generalise(step: &str, nouns: &[&str]) -> String {
    let mut words = step.split_whitespace();
    let verb = words.next().unwrap_or_default();
    std::iter::once(verb.to_string())
        .chain(
            words.map(|noun| match nouns.iter().position(|n| *n == noun) {
                Some(i) => format!("${i}"),
                None => noun.to_string(),
            }),
        )
        .collect::<Vec<_>>()
        .join(" ")
}

/// A template's steps with its slots filled by `nouns`; `None` when a slot has no noun.
fn fill(steps: &str, nouns: &[&str]) -> Option<String> {
    steps
        .split_whitespace()
        .map(|w| match w.strip_prefix('$') {
            Some(i) => nouns.get(i.parse::<usize>().ok()?).map(|n| n.to_string()),
            None => Some(w.to_string()),
        })
        .collect::<Option<Vec<_>>>()
        .map(|w| w.join(" "))
}

/// Counts of each key's values, in the order first seen.
#[derive(Default)]
struct Counts(HashMap<String, Vec<(String, usize)>>);

impl Counts {
    fn add(&mut self, key: String, value: String) {
        let seen = self.0.entry(key).or_default();
        match seen.iter_mut().find(|(s, _)| *s == value) {
            Some((_, n)) => *n += 1,
            None => seen.push((value, 1)),
        }
    }

    /// Each key's most frequent value (ties: the first seen), where `keep(best, total)`.
    fn most_frequent(self, keep: impl Fn(usize, usize) -> bool) -> BTreeMap<String, String> {
        self.0
            .into_iter()
            .filter_map(|(key, seen)| {
                let total = seen.iter().map(|(_, n)| n).sum();
                // max_by_key keeps the last of equals: walk in reverse for the first seen.
                let (best, n) = seen.into_iter().rev().max_by_key(|(_, n)| *n)?;
                keep(n, total).then_some((key, best))
            })
            .collect()
    }
}

impl NarrationMemory {
    /// Builds the memory from (narration, steps) pairs, one annotated action each. Each
    /// narration keeps its most frequent steps (ties: the first seen). A narration that splits
    /// into several parts, or steps that are not one step, are left out. With a `lexicon`,
    /// the templates the pairs agree on are kept too.
    pub fn from_pairs<'a>(
        pairs: impl IntoIterator<Item = (&'a str, &'a str)>,
        lexicon: Option<&Lexicon>,
    ) -> Self {
        let mut entries = Counts::default();
        let mut templates = Counts::default();
        for (narration, steps) in pairs {
            let steps = steps.trim();
            let Some(key) = key(narration).filter(|_| !steps.is_empty() && !steps.contains(','))
            else {
                continue;
            };
            if let Some((template, nouns)) = lexicon.and_then(|l| template_of(&key, l)) {
                templates.add(template, generalise(steps, &nouns));
            }
            entries.add(key, steps.to_string());
        }
        Self {
            format: FORMAT.into(),
            entries: entries.most_frequent(|_, _| true),
            templates: templates.most_frequent(|best, total| {
                total >= TEMPLATE_MIN_COUNT && best as f64 >= TEMPLATE_MIN_SHARE * total as f64
            }),
            rule: MemoryRule::Parts,
            verb_below: None,
            repeats: Repeats::Kept,
        }
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// This memory applied by `rule`.
    pub fn with_rule(mut self, rule: MemoryRule) -> Self {
        self.rule = rule;
        self
    }

    pub fn rule(&self) -> MemoryRule {
        self.rule
    }

    /// This memory with its own verb threshold (see [`VERB_CONFIDENCE`]).
    pub fn with_verb_below(mut self, p: f32) -> Self {
        self.verb_below = Some(p);
        self
    }

    /// Below this probability of the network's verb the parser's verb is taken.
    pub fn verb_below(&self) -> f32 {
        self.verb_below.unwrap_or(VERB_CONFIDENCE)
    }

    /// This memory with `repeats` for the steps written again.
    pub fn with_repeats(mut self, repeats: Repeats) -> Self {
        self.repeats = repeats;
        self
    }

    pub fn repeats(&self) -> Repeats {
        self.repeats
    }

    /// The remembered steps of one narration (a single part), whatever decoding allows.
    pub fn get(&self, narration: &str) -> Option<&str> {
        self.entries.get(&key(narration)?).map(String::as_str)
    }

    /// How many templates the memory keeps.
    pub fn templates(&self) -> usize {
        self.templates.len()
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

    /// The steps of one part, if decoding may write them: remembered whole, else (with a
    /// `lexicon`) read through a template.
    fn recall(
        &self,
        part: &str,
        actions: &ActionVocab,
        opts: &DecodeOptions,
        lexicon: Option<&Lexicon>,
    ) -> Option<(String, StepSource)> {
        let (steps, source) = match self.entries.get(part) {
            Some(steps) => (steps.clone(), StepSource::Remembered),
            None => {
                let (template, nouns) = template_of(part, lexicon?)?;
                let steps = fill(self.templates.get(&template)?, &nouns)?;
                (steps, StepSource::Template)
            }
        };
        Self::allowed(&steps, actions, opts).then_some((steps, source))
    }

    /// The steps for a subtitle with no network: each part (split at punctuation) as the
    /// memory or a template reads it, else as the dictionary parser does. The strongest
    /// reading of a subtitle that learns nothing beyond a lookup.
    pub fn read_without_network(
        &self,
        subtitle: &str,
        actions: &ActionVocab,
        opts: &DecodeOptions,
        lexicon: &Lexicon,
    ) -> String {
        parts(subtitle)
            .iter()
            .map(|part| {
                self.recall(part, actions, opts, Some(lexicon))
                    .map_or_else(|| format_class_steps(&lexicon.parse(part)), |(s, _)| s)
            })
            .filter(|s| !s.is_empty())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The steps for a subtitle, given what the network wrote for it. A part is recalled when
    /// it is remembered whole or (with the `lexicon`) a template reads it:
    /// - every part of the subtitle recalled: the recalled steps;
    /// - the network wrote one step a part: each recalled part's step in place of the
    ///   network's;
    /// - some part recalled (the subtitle reads as narrations) but the network wrote another
    ///   number of steps, so it lost its place: each part from the memory, else from the
    ///   lexicon's dictionary parser (when decoding may write what it reads);
    /// - otherwise the network's.
    pub fn apply(
        &self,
        subtitle: Option<&str>,
        written: &Written,
        actions: &ActionVocab,
        opts: &DecodeOptions,
        lexicon: Option<&Lexicon>,
    ) -> String {
        join_steps(&self.apply_traced(subtitle, written, actions, opts, lexicon))
    }

    /// [`NarrationMemory::apply`], step by step, with where each step came from; then the
    /// steps written again, as the memory's [`Repeats`] says.
    pub fn apply_traced(
        &self,
        subtitle: Option<&str>,
        written: &Written,
        actions: &ActionVocab,
        opts: &DecodeOptions,
        lexicon: Option<&Lexicon>,
    ) -> Vec<(String, StepSource)> {
        let steps = self.read_traced(subtitle, written, actions, opts, lexicon);
        match (self.repeats, subtitle, lexicon) {
            (Repeats::AsSaid, Some(subtitle), Some(lexicon)) => as_said(steps, subtitle, lexicon),
            _ => steps,
        }
    }

    /// The memory's steps for a clip, before [`Repeats`].
    fn read_traced(
        &self,
        subtitle: Option<&str>,
        written: &Written,
        actions: &ActionVocab,
        opts: &DecodeOptions,
        lexicon: Option<&Lexicon>,
    ) -> Vec<(String, StepSource)> {
        let network = || -> Vec<(String, StepSource)> {
            split_steps(written.steps)
                .map(|s| (s.to_string(), StepSource::Network))
                .collect()
        };
        let Some(subtitle) = subtitle else {
            return network();
        };
        let parts = parts(subtitle);
        if parts.is_empty() {
            return network();
        }
        let recalled: Vec<Option<(String, StepSource)>> = parts
            .iter()
            .map(|p| self.recall(p, actions, opts, lexicon))
            .collect();
        if recalled.iter().all(Option::is_some) {
            return recalled.into_iter().flatten().collect();
        }
        if self.rule == MemoryRule::Whole {
            return network();
        }
        let steps: Vec<&str> = split_steps(written.steps).collect();
        if steps.len() == parts.len() {
            return steps
                .iter()
                .zip(&recalled)
                .zip(&parts)
                .enumerate()
                .map(|(i, ((step, r), part))| match r {
                    Some(r) => r.clone(),
                    None if self.rule == MemoryRule::Recalled => {
                        (step.to_string(), StepSource::Network)
                    }
                    None => {
                        let sure = written.verb_confidence.get(i).copied();
                        let sure = sure.map(|p| p >= self.verb_below());
                        Self::read_or(part, step, sure, actions, opts, lexicon)
                    }
                })
                .collect();
        }
        if self.rule == MemoryRule::Recalled {
            return network();
        }
        if let Some(parser) = lexicon.filter(|_| recalled.iter().any(Option::is_some)) {
            let read: Vec<(String, StepSource)> = parts
                .iter()
                .zip(recalled)
                .flat_map(|(part, r)| match r {
                    Some(step) => vec![step],
                    None => parser
                        .parse(part)
                        .iter()
                        .map(|s| {
                            (
                                format_class_steps(std::slice::from_ref(s)),
                                StepSource::Parser,
                            )
                        })
                        .collect(),
                })
                .filter(|(s, _)| !s.is_empty())
                .collect();
            let text = read
                .iter()
                .map(|(s, _)| s.as_str())
                .collect::<Vec<_>>()
                .join(", ");
            if !read.is_empty() && Self::allowed(&text, actions, opts) {
                return read;
            }
        }
        network()
    }

    /// A part neither remembered nor templated, for which the network wrote `step`, where the
    /// dictionary parser reads the part as one step that names every noun the network wrote
    /// (else the network's step: the parts the parser cannot read, and nouns the words do not
    /// name, as `fill a bowl with the milk carton` stays `pour milk bowl`):
    /// - the network was not `sure` of its verb (its probability below the memory's
    ///   threshold): the parser's step;
    /// - the parser's nouns hold the network's in the same order: the network's verb with the
    ///   parser's nouns (the network tends to drop a narration's later nouns: `cut lettuce
    ///   into colander` -> `cut lettuce`);
    /// - otherwise the network's step (`pour cereal bowl` beside the parser's `fill bowl
    ///   cereal`: the order of the nouns belongs to the verb).
    ///
    /// A sure network keeps its verb: it knows conventions the instance lists do not (`set
    /// the juice onto the tray` is a `put`). Measured on the validation clips
    /// (docs/results.md).
    fn read_or(
        part: &str,
        step: &str,
        sure: Option<bool>,
        actions: &ActionVocab,
        opts: &DecodeOptions,
        lexicon: Option<&Lexicon>,
    ) -> (String, StepSource) {
        let network = || (step.to_string(), StepSource::Network);
        let mut written = step.split_whitespace();
        let (Some(lexicon), Some(verb)) = (lexicon, written.next()) else {
            return network();
        };
        let written: Vec<&str> = written.collect();
        let parsed = lexicon.parse(part);
        let [read] = parsed.as_slice() else {
            return network();
        };
        let nouns: Vec<&str> = read.nouns.iter().map(|n| n.key.as_str()).collect();
        if !written.iter().all(|n| nouns.contains(n)) {
            return network();
        }
        let parser_verb = sure == Some(false);
        let verb = if parser_verb {
            read.verb.key.as_str()
        } else {
            // The network's nouns as a subsequence of the parser's.
            let mut rest = nouns.iter();
            if !written.iter().all(|n| rest.any(|m| m == n)) {
                return network();
            }
            verb
        };
        let read = std::iter::once(verb)
            .chain(nouns)
            .collect::<Vec<_>>()
            .join(" ");
        if read == step || !Self::allowed(&read, actions, opts) {
            network()
        } else if parser_verb {
            (read, StepSource::Parser)
        } else {
            (read, StepSource::ParserNouns)
        }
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
        if memory.format != FORMAT && memory.format != FORMAT_V1 {
            return Err(MemoryError::Invalid {
                path,
                message: format!(
                    "format is '{}', this sous reads '{FORMAT}' and '{FORMAT_V1}'",
                    memory.format
                ),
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
        NarrationMemory::from_pairs(
            [
                ("close tap", "turn-off tap"),
                ("Close tap", "turn-off tap"),
                ("close tap", "close tap"),
                ("take plate", "take plate"),
                ("put plate, take cup", "put plate"),
            ],
            None,
        )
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
    fn the_whole_rule_replaces_only_a_subtitle_remembered_in_every_part() {
        let vocab = Vocabulary::epic100();
        let actions = ActionVocab::from_vocabulary(&vocab);
        let opts = DecodeOptions::within(&vocab, &actions, None);
        let m = memory().with_rule(MemoryRule::Whole);
        let apply = |sub: &str, written: &str| {
            m.apply(Some(sub), &Written::plain(written), &actions, &opts, None)
        };
        assert_eq!(
            apply("close tap, take plate", "close tap"),
            "turn-off tap, take plate"
        );
        // A transcriber's comma inside speech: the network's steps stand.
        assert_eq!(
            apply(
                "okay, close tap and, um, wash cup",
                "turn-off tap, wash cup"
            ),
            "turn-off tap, wash cup"
        );
        assert_eq!(
            apply("close tap, wash cup", "close tap, wash cup"),
            "close tap, wash cup"
        );
        // The rule is kept in memory.json.
        let dir = tempfile::tempdir().unwrap();
        m.save(dir.path()).unwrap();
        let back = NarrationMemory::load(dir.path()).unwrap().unwrap();
        assert_eq!(back.rule(), MemoryRule::Whole);
        memory().save(dir.path()).unwrap();
        let text = std::fs::read_to_string(dir.path().join("memory.json")).unwrap();
        assert!(!text.contains("rule"), "the default is not written");
    }

    #[test]
    fn the_recalled_rule_replaces_the_parts_recalled_and_leaves_the_rest_to_the_network() {
        let vocab = Vocabulary::epic100();
        let actions = ActionVocab::from_vocabulary(&vocab);
        let lexicon = Lexicon::new(&vocab);
        let opts = DecodeOptions::within(&vocab, &actions, None);
        let apply = |rule: MemoryRule, sub: &str, written: &str| {
            memory().with_rule(rule).apply(
                Some(sub),
                &Written::plain(written),
                &actions,
                &opts,
                Some(&lexicon),
            )
        };
        // Every part recalled: the memory's steps, whatever the rule.
        for rule in MemoryRule::ALL {
            assert_eq!(
                apply(rule, "close tap, take plate", "close tap"),
                "turn-off tap, take plate"
            );
        }
        // One step a part: the part recalled replaces its step; the parser reads the other
        // only under `parts`, and takes in the speaker's duration.
        let said = "close tap, pour the olive oil for a minute";
        assert_eq!(
            apply(MemoryRule::Recalled, said, "close tap, pour oil"),
            "turn-off tap, pour oil"
        );
        assert_eq!(
            apply(MemoryRule::Parts, said, "close tap, pour oil"),
            "turn-off tap, pour oil alarm"
        );
        assert_eq!(
            apply(MemoryRule::Whole, said, "close tap, pour oil"),
            "close tap, pour oil"
        );
        // Another number of steps than parts: the network's steps.
        assert_eq!(
            apply(MemoryRule::Recalled, "close tap, wash cup", "turn-off tap"),
            "turn-off tap"
        );
        assert_eq!(
            apply(MemoryRule::Parts, "close tap, wash cup", "turn-off tap"),
            "turn-off tap, wash cup"
        );
        let dir = tempfile::tempdir().unwrap();
        memory()
            .with_rule(MemoryRule::Recalled)
            .save(dir.path())
            .unwrap();
        let back = NarrationMemory::load(dir.path()).unwrap().unwrap();
        assert_eq!(back.rule(), MemoryRule::Recalled);
    }

    #[test]
    fn a_step_written_again_is_kept_only_as_often_as_its_verb_is_said() {
        let vocab = Vocabulary::epic100();
        let actions = ActionVocab::from_vocabulary(&vocab);
        let lexicon = Lexicon::new(&vocab);
        let opts = DecodeOptions::within(&vocab, &actions, None);
        let empty = NarrationMemory::from_pairs([], None);
        let apply = |m: &NarrationMemory, sub: &str, written: &str| {
            m.apply(
                Some(sub),
                &Written::plain(written),
                &actions,
                &opts,
                Some(&lexicon),
            )
        };
        let said = empty.clone().with_repeats(Repeats::AsSaid);
        // A filler before a comma read as a step of its own.
        assert_eq!(
            apply(&said, "alright, move the glass", "move glass, move glass"),
            "move glass"
        );
        assert_eq!(
            apply(&empty, "alright, move the glass", "move glass, move glass"),
            "move glass, move glass",
            "kept by default"
        );
        // Said twice, written twice; said with another verb than the step's (EPIC's
        // convention), still counted.
        assert_eq!(
            apply(&said, "take plate, take plate", "take plate, take plate"),
            "take plate, take plate"
        );
        assert_eq!(
            apply(
                &said,
                "open tap, wash knife, open tap",
                "turn-on tap, wash knife, turn-on tap"
            ),
            "turn-on tap, wash knife, turn-on tap"
        );
        assert_eq!(
            apply(
                &said,
                "close drawer, close drawer",
                "close drawer, close drawer"
            ),
            "close drawer, close drawer"
        );
        // A decoder's stutter on speech; steps unlike each other all stay.
        assert_eq!(
            apply(
                &said,
                "okay next we wash the carrots and then peel them",
                "wash carrot, peel carrot, wash carrot, peel carrot, peel carrot"
            ),
            "wash carrot, peel carrot"
        );
        assert_eq!(
            apply(
                &said,
                "um, pick up the bag of breadsticks",
                "take bag, take bag breadstick"
            ),
            "take bag, take bag breadstick"
        );
        // A verb the words do not say (a pronoun's step) is still written once.
        assert_eq!(
            apply(&said, "and the lid", "close lid, close lid"),
            "close lid"
        );
        // Without a subtitle nothing is said, and nothing is dropped.
        assert_eq!(
            said.apply(
                None,
                &Written::plain("take cup, take cup"),
                &actions,
                &opts,
                Some(&lexicon)
            ),
            "take cup, take cup"
        );
        // Kept in memory.json; the default is not written.
        let dir = tempfile::tempdir().unwrap();
        said.save(dir.path()).unwrap();
        let text = std::fs::read_to_string(dir.path().join(MEMORY_FILE)).unwrap();
        assert!(text.contains("\"repeats\": \"as-said\""), "{text}");
        let back = NarrationMemory::load(dir.path()).unwrap().unwrap();
        assert_eq!(back.repeats(), Repeats::AsSaid);
        empty.save(dir.path()).unwrap();
        let text = std::fs::read_to_string(dir.path().join(MEMORY_FILE)).unwrap();
        assert!(!text.contains("repeats"), "{text}");
    }

    #[test]
    fn remembered_parts_replace_the_networks_steps() {
        let vocab = Vocabulary::epic100();
        let actions = ActionVocab::from_vocabulary(&vocab);
        let opts = DecodeOptions::within(&vocab, &actions, None);
        let m = memory();
        let apply = |sub: &str, written: &str| {
            m.apply(Some(sub), &Written::plain(written), &actions, &opts, None)
        };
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
        assert_eq!(
            m.apply(None, &Written::plain("wash cup"), &actions, &opts, None),
            "wash cup"
        );
        // A remembered part, and the network lost its place: the memory, else the parser.
        let parser = Lexicon::new(&vocab);
        assert_eq!(
            m.apply(
                Some("close tap, wash cup"),
                &Written::plain("wash cup"),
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
                &Written::plain("wash cup"),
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
            m.apply(
                Some("take plate"),
                &Written::plain("take cup"),
                &actions,
                &tk,
                None
            ),
            "take cup"
        );
        let tk = DecodeOptions::within(&vocab, &actions, Some([plate].into()));
        assert_eq!(
            m.apply(
                Some("take plate"),
                &Written::plain("take cup"),
                &actions,
                &tk,
                None
            ),
            "take plate"
        );
    }

    #[test]
    fn templates_read_parts_the_memory_does_not_hold_whole() {
        let vocab = Vocabulary::epic100();
        let lexicon = Lexicon::new(&vocab);
        let actions = ActionVocab::from_vocabulary(&vocab);
        let opts = DecodeOptions::within(&vocab, &actions, None);
        let m = NarrationMemory::from_pairs(
            [
                ("take spoon from drawer", "take spoon drawer"),
                ("take fork from drawer", "take fork drawer"),
                ("take plates from cupboard", "take plate cupboard"),
                // Three narrations of `close #`, one of them another way: 2 of 3 < 0.8.
                ("close tap", "turn-off tap"),
                ("close drawer", "close drawer"),
                ("close fridge", "close fridge"),
                // A noun that the steps keep though the words do not name it.
                ("turn on hob", "turn-on hob"),
                ("turn on oven", "turn-on oven"),
                ("turn on tap", "turn-on tap"),
                ("wash up", "wash plate"),
            ],
            Some(&lexicon),
        );
        assert_eq!(m.templates(), 2, "{:?}", m.templates);
        assert_eq!(m.templates["take # from #"], "take $0 $1");
        assert_eq!(m.templates["turn on #"], "turn-on $0");
        // Where each step came from.
        let traced = |sub: &str, written: &str, verbs: &[f32]| {
            m.apply_traced(
                Some(sub),
                &Written {
                    steps: written,
                    verb_confidence: verbs,
                },
                &actions,
                &opts,
                Some(&lexicon),
            )
        };
        let own = |s: &str, source| (s.to_string(), source);
        assert_eq!(
            traced(
                "turn on hob, take the knife from the drawer, cut lettuce into colander, wash up, stir pan",
                "turn-on hob, take knife, cut lettuce, wash plate, mix pan",
                &[0.95, 0.95, 0.95, 0.95, 0.2]
            ),
            [
                own("turn-on hob", StepSource::Remembered),
                own("take knife drawer", StepSource::Template),
                own("cut lettuce colander", StepSource::ParserNouns),
                own("wash plate", StepSource::Remembered),
                // The parser agrees with the network (`stir` is a `mix`): the network's step.
                own("mix pan", StepSource::Network),
            ]
        );
        // The parser's verb where the network was unsure; the parser's steps where the
        // network lost its place.
        assert_eq!(
            traced("move the juice over to the tray", "put juice", &[0.5]),
            [own("move juice tray", StepSource::Parser)]
        );
        assert_eq!(
            traced("turn on tap, cut lettuce", "turn-on tap", &[]),
            [
                own("turn-on tap", StepSource::Remembered),
                own("cut lettuce", StepSource::Parser)
            ]
        );
        assert_eq!(
            traced("stir pan, cut lettuce", "", &[]),
            Vec::<(String, StepSource)>::new()
        );
        let apply = |sub: &str, written: &str, lexicon: Option<&Lexicon>| {
            m.apply(
                Some(sub),
                &Written::plain(written),
                &actions,
                &opts,
                lexicon,
            )
        };
        // Never seen whole: read through a template (determiners left out), the chopping
        // board as one phrase.
        assert_eq!(
            apply(
                "Take the knife from the drawer",
                "wash knife",
                Some(&lexicon)
            ),
            "take knife drawer"
        );
        assert_eq!(
            apply("taking knife from drawer", "wash knife", Some(&lexicon)),
            "take knife drawer",
            "the template's words are stemmed"
        );
        assert_eq!(
            apply("take knife out of drawer", "take", Some(&lexicon)),
            "take knife drawer",
            "another template, none kept: the parser's nouns"
        );
        assert_eq!(
            apply(
                "take knife from drawer, turn on kettle",
                "x",
                Some(&lexicon)
            ),
            "take knife drawer, turn-on kettle"
        );
        assert_eq!(
            apply(
                "take chopping board from cupboard",
                "take board:chopping",
                Some(&lexicon)
            ),
            "take board:chopping cupboard"
        );
        // Neither remembered nor templated: the parser's nouns where it reads one step with
        // as many nouns as the network's, else the network's step; the network's verb.
        assert_eq!(
            apply("cut lettuce into colander", "cut lettuce", Some(&lexicon)),
            "cut lettuce colander"
        );
        assert_eq!(apply("stir it", "mix pan", Some(&lexicon)), "mix pan");
        assert_eq!(
            apply(
                "move the juice over to the tray",
                "put juice",
                Some(&lexicon)
            ),
            "put juice tray"
        );
        assert_eq!(
            apply(
                "put onion there",
                "put onion board:chopping",
                Some(&lexicon)
            ),
            "put onion board:chopping"
        );
        assert_eq!(
            apply("cut lettuce into colander", "cut lettuce", None),
            "cut lettuce"
        );
        assert_eq!(
            apply(
                "fill a bowl with the milk carton",
                "pour milk bowl",
                Some(&lexicon)
            ),
            "pour milk bowl",
            "the parser reads `package bowl`, without the network's milk"
        );
        // The parser's verb where the network was unsure of its own.
        let unsure = |p: f32| {
            m.apply(
                Some("move the juice over to the tray"),
                &Written {
                    steps: "put juice",
                    verb_confidence: &[p],
                },
                &actions,
                &opts,
                Some(&lexicon),
            )
        };
        assert_eq!(unsure(0.5), "move juice tray");
        assert_eq!(unsure(0.95), "put juice tray");
        // A memory's own threshold, chosen on validation, and kept when saved.
        let sure_at_half = m.clone().with_verb_below(0.4);
        assert_eq!(
            sure_at_half.apply(
                Some("move the juice over to the tray"),
                &Written {
                    steps: "put juice",
                    verb_confidence: &[0.5],
                },
                &actions,
                &opts,
                Some(&lexicon),
            ),
            "put juice tray"
        );
        let dir = tempfile::tempdir().unwrap();
        sure_at_half.save(dir.path()).unwrap();
        let back = NarrationMemory::load(dir.path()).unwrap().unwrap();
        assert_eq!(back.verb_below(), 0.4);
        assert_eq!(m.verb_below(), VERB_CONFIDENCE);
        // The order of the nouns belongs to the verb.
        assert_eq!(
            apply(
                "now fill a bowl with some cereal",
                "pour cereal bowl",
                Some(&lexicon)
            ),
            "pour cereal bowl"
        );
        // A template the narrations do not agree on is not kept, nor one without a lexicon.
        assert!(!m.templates.contains_key("close #"), "{:?}", m.templates);
        assert_eq!(
            apply("take knife from drawer", "take knife", None),
            "take knife"
        );
        // The whole narration before its template; task knowledge holds for templates too.
        assert_eq!(apply("close tap", "x", Some(&lexicon)), "turn-off tap");
        let knife = actions.nouns.iter().position(|n| n == "knife").unwrap();
        let tk = DecodeOptions::within(&vocab, &actions, Some([knife].into()));
        assert_eq!(
            m.apply(
                Some("take knife from drawer"),
                &Written::plain("take knife"),
                &actions,
                &tk,
                Some(&lexicon)
            ),
            "take knife"
        );
        // Through the file, and a first-format memory reads without templates.
        let dir = tempfile::tempdir().unwrap();
        m.save(dir.path()).unwrap();
        assert_eq!(NarrationMemory::load(dir.path()).unwrap(), Some(m.clone()));
        std::fs::write(
            dir.path().join(MEMORY_FILE),
            r#"{"format": "sous.narration-memory/1", "entries": {"take plate": "take plate"}}"#,
        )
        .unwrap();
        let old = NarrationMemory::load(dir.path()).unwrap().unwrap();
        assert_eq!((old.len(), old.templates()), (1, 0));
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
