//! METEOR as METEOR 1.5 scores it with `-l en -norm` (the coco-caption setting), with the
//! exact, stem and synonym modules.
//!
//! This follows the jar step by step so that, with the same modules (`-m "exact stem
//! synonym"`), its statistics lines are the jar's: the `-norm` normaliser, equality
//! by Java's `String.hashCode`, the candidate order, "definite" matches, the beam search (40
//! paths, integer-truncated search weights, a stable sort on (matched words, chunks,
//! distance), including the way the jar accumulates distance on the parent path), chunks,
//! function-word weighting, the best reference by strictly greater score, and the pooled
//! corpus score (a perfect segment's single chunk is left out of the pooled chunks).
//! The paraphrase module (a 62 MB phrase table) is not included: see docs/metrics.md.

use std::cell::RefCell;
use std::collections::{HashMap, HashSet};
use std::fmt;
use std::ops::AddAssign;

use regex::Regex;
use rust_stemmers::{Algorithm, Stemmer};
use rustc_hash::FxHashMap;

use super::synonyms::{SynonymDictionary, share_any};

/// METEOR 1.5's English function words (`function/english.words` in the jar).
const FUNCTION_WORDS: &str = include_str!("data/function-words-en.txt");

/// The English nonbreaking prefixes of the normaliser; `#` marks "only before a number".
const NONBREAKING_PREFIXES: &[&str] = &[
    "A", "B", "C", "D", "E", "F", "G", "H", "I", "J", "K", "L", "M", "N", "O", "P", "Q", "R", "S",
    "T", "U", "V", "W", "X", "Y", "Z", "Adj", "Adm", "Adv", "Asst", "Bart", "Bldg", "Brig", "Bros",
    "Capt", "Cmdr", "Col", "Comdr", "Con", "Corp", "Cpl", "DR", "Dr", "Drs", "Ens", "Gen", "Gov",
    "Hon", "Hr", "Hosp", "Insp", "Lt", "MM", "MR", "MRS", "MS", "Maj", "Messrs", "Mlle", "Mme",
    "Mr", "Mrs", "Ms", "Msgr", "Op", "Ord", "Pfc", "Ph", "Prof", "Pvt", "Rep", "Reps", "Res",
    "Rev", "Rt", "Sen", "Sens", "Sfc", "Sgt", "Sr", "St", "Supt", "Surg", "v", "vs", "i.e", "rev",
    "e.g", "#No", "Nos", "#Art", "Nr", "#pp",
];

/// The number of module stages in a statistics line (exact, stem, synonym, paraphrase).
pub const STAGES: usize = 4;
const EXACT: usize = 0;
const STEM: usize = 1;
const SYNONYM: usize = 2;
const BEAM: usize = 40;

/// METEOR's parameters: alpha, beta, gamma, delta and the scoring weight of each module.
#[derive(Debug, Clone, PartialEq)]
pub struct MeteorParams {
    pub alpha: f64,
    pub beta: f64,
    pub gamma: f64,
    pub delta: f64,
    /// Scoring weights of the exact, stem and synonym modules.
    pub weights: [f64; 3],
}

impl MeteorParams {
    /// The `rank` task parameters for English, METEOR 1.5's default.
    pub fn english_rank() -> Self {
        Self {
            alpha: 0.85,
            beta: 0.2,
            gamma: 0.6,
            delta: 0.75,
            weights: [1.0, 0.6, 0.8],
        }
    }
}

/// The statistics of one aligned segment, or their sum over a corpus; the fields and their
/// order are those of METEOR 1.5's statistics line.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MeteorStats {
    pub test_len: f64,
    pub ref_len: f64,
    pub test_function_words: f64,
    pub ref_function_words: f64,
    /// Per module: test content, reference content, test function, reference function words
    /// matched.
    pub stages: [[f64; 4]; STAGES],
    pub chunks: f64,
    pub test_word_matches: f64,
    pub ref_word_matches: f64,
}

impl MeteorStats {
    fn test_total_matches(&self) -> f64 {
        self.stages.iter().map(|s| s[0] + s[2]).sum()
    }

    fn ref_total_matches(&self) -> f64 {
        self.stages.iter().map(|s| s[1] + s[3]).sum()
    }

    /// Every word aligned, in one chunk.
    fn is_perfect(&self) -> bool {
        self.test_total_matches() == self.test_len
            && self.ref_total_matches() == self.ref_len
            && self.chunks == 1.0
    }

    /// Parses the jar's statistics line (23 numbers).
    pub fn parse(line: &str) -> Result<Self, String> {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| {
                x.parse::<f64>()
                    .map_err(|_| format!("'{x}' is not a number"))
            })
            .collect::<Result<_, _>>()?;
        if v.len() != 7 + 4 * STAGES {
            return Err(format!(
                "expected {} numbers, found {}",
                7 + 4 * STAGES,
                v.len()
            ));
        }
        let mut stages = [[0.0; 4]; STAGES];
        for (k, stage) in stages.iter_mut().enumerate() {
            stage.copy_from_slice(&v[4 + 4 * k..8 + 4 * k]);
        }
        Ok(Self {
            test_len: v[0],
            ref_len: v[1],
            test_function_words: v[2],
            ref_function_words: v[3],
            stages,
            chunks: v[20],
            test_word_matches: v[21],
            ref_word_matches: v[22],
        })
    }
}

/// The jar's statistics line, numbers as Java prints whole doubles (`7.0`).
impl fmt::Display for MeteorStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut values = vec![
            self.test_len,
            self.ref_len,
            self.test_function_words,
            self.ref_function_words,
        ];
        values.extend(self.stages.iter().flatten());
        values.extend([self.chunks, self.test_word_matches, self.ref_word_matches]);
        let text: Vec<String> = values.iter().map(|v| format!("{v:?}")).collect();
        f.write_str(&text.join(" "))
    }
}

impl MeteorStats {
    /// Adds another pool of statistics (all fields, chunks included).
    pub fn merge(&mut self, other: &MeteorStats) {
        self.test_len += other.test_len;
        self.ref_len += other.ref_len;
        self.test_function_words += other.test_function_words;
        self.ref_function_words += other.ref_function_words;
        for (a, b) in self.stages.iter_mut().zip(other.stages) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        self.chunks += other.chunks;
        self.test_word_matches += other.test_word_matches;
        self.ref_word_matches += other.ref_word_matches;
    }
}

/// Adds one segment to a pool as the jar's EVAL does: a perfectly matched segment's single
/// chunk is left out.
impl AddAssign for MeteorStats {
    fn add_assign(&mut self, segment: Self) {
        let chunks = self.chunks;
        self.merge(&segment);
        if segment.is_perfect() {
            self.chunks = chunks;
        }
    }
}

/// A candidate match: reference words `start..start+length` with test words
/// `match_start..match_start+match_length`, found by `module`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Match {
    start: usize,
    length: usize,
    match_start: usize,
    match_length: usize,
    module: usize,
}

/// A bit set over word positions: a single `u128` for sentences of up to 128 words.
#[derive(Debug, Clone)]
enum Bits {
    Small(u128),
    Large(Vec<u64>),
}

impl Bits {
    fn new(len: usize) -> Self {
        if len <= 128 {
            Bits::Small(0)
        } else {
            Bits::Large(vec![0; len.div_ceil(64)])
        }
    }

    fn get(&self, i: usize) -> bool {
        match self {
            Bits::Small(b) => b & (1 << i) != 0,
            Bits::Large(v) => v[i / 64] & (1 << (i % 64)) != 0,
        }
    }

    fn set(&mut self, i: usize) {
        match self {
            Bits::Small(b) => *b |= 1 << i,
            Bits::Large(v) => v[i / 64] |= 1 << (i % 64),
        }
    }

    fn any_in(&self, start: usize, len: usize) -> bool {
        (start..start + len).any(|i| self.get(i))
    }

    fn set_range(&mut self, start: usize, len: usize) {
        (start..start + len).for_each(|i| self.set(i));
    }
}

/// No earlier match on a path.
const NO_MATCH: u32 = u32::MAX;

/// A path of the beam search over reference positions. The matches a path chose live in a
/// shared arena (`Search::chosen`) as a linked list, so copying a path is cheap.
#[derive(Debug, Clone)]
struct Partial {
    /// The last match this path chose, an index into the arena.
    tail: u32,
    /// Weighted matched words, test side plus reference side (integers, as in the jar).
    weighted: i64,
    chunks: i64,
    idx: usize,
    last_match_end: Option<usize>,
    distance: i64,
    used_test: Bits,
    used_ref: Bits,
}

impl Partial {
    fn is_used(&self, m: &Match) -> bool {
        self.used_ref.any_in(m.start, m.length)
            || self.used_test.any_in(m.match_start, m.match_length)
    }

    fn mark(&mut self, m: &Match) {
        self.used_ref.set_range(m.start, m.length);
        self.used_test.set_range(m.match_start, m.match_length);
    }

    /// Takes `m` as the next match: weights, chunk boundary, position.
    fn extend(&mut self, m: &Match, search_weights: &[f64]) {
        let w = search_weights[m.module];
        self.weighted += (m.match_length as f64 * w) as i64 + (m.length as f64 * w) as i64;
        if self.last_match_end.is_some_and(|end| end != m.match_start) {
            self.chunks += 1;
        }
        self.idx = m.start + m.length;
        self.last_match_end = Some(m.match_start + m.match_length);
    }

    /// The jar's order (more weighted matches, then fewer chunks, then less distance), with the
    /// path's position as the last key so that an unstable sort keeps equal paths in order.
    fn key(&self, position: usize) -> u128 {
        let field = |v: i64| u128::from(u32::try_from(v.max(0)).unwrap_or(u32::MAX));
        ((u128::from(u32::MAX) - field(self.weighted)) << 96)
            | (field(self.chunks) << 64)
            | (field(self.distance) << 32)
            | field(position as i64)
    }
}

/// The paths a beam keeps, best first, as a stable sort followed by taking `BEAM` would.
fn beam(paths: &[Partial]) -> Vec<usize> {
    let mut keys: Vec<u128> = paths.iter().enumerate().map(|(i, p)| p.key(i)).collect();
    if keys.len() > BEAM {
        keys.select_nth_unstable(BEAM - 1);
        keys.truncate(BEAM);
    }
    keys.sort_unstable();
    keys.iter()
        .map(|k| (k & u128::from(u32::MAX)) as usize)
        .collect()
}

/// What the aligner needs of a token, computed once per distinct word.
#[derive(Debug, Clone, Copy)]
struct Word {
    /// A number unique to the word's text within the cache; also its synsets' index there.
    id: u32,
    hash: i32,
    stem_hash: i32,
    has_synsets: bool,
    function: bool,
}

/// Java's `String.hashCode`: METEOR compares words by it.
fn java_hash(s: &str) -> i32 {
    s.encode_utf16()
        .fold(0i32, |h, u| h.wrapping_mul(31).wrapping_add(i32::from(u)))
}

/// METEOR 1.5's `-norm` tokeniser for English (before lower-casing).
struct Normalizer {
    rules: Vec<(Regex, &'static str)>,
    rules_after_dashes: Vec<(Regex, &'static str)>,
    multi_dot: Regex,
    multi_dot_loop: Regex,
    alpha: Regex,
    whitespace: Regex,
    prefixes: HashMap<&'static str, u8>,
}

const ALPHA: &str = r"A-Za-z\x{0160}\x{017d}\x{0161}\x{017e}\x{0178}\x{00c0}-\x{00d6}\x{00d8}-\x{00f6}\x{00f8}-\x{017e}\x{0400}-\x{04ff}\x{0500}-\x{0527}\x{a640}-\x{a66e}\x{a67e}-\x{a697}\x{1d00}-\x{1d7f}";
const JAVA_WS: &str = r" \t\n\x0B\x0C\r";

impl Normalizer {
    fn new() -> Self {
        let re =
            |p: String| Regex::new(&p).unwrap_or_else(|e| panic!("normaliser pattern {p}: {e}"));
        let alnum = format!("0-9{ALPHA}");
        Self {
            rules: vec![(
                re(format!(r"([^{alnum}{JAVA_WS}\.'`,\-\x{{2018}}\x{{2019}}])")),
                " ${1} ",
            )],
            multi_dot: re(r"\.([\.]+)".into()),
            multi_dot_loop: re(r"DOTMULTI\.([^\.])".into()),
            rules_after_dashes: vec![
                (re(format!("([{alnum}\\.])[\\-]([{alnum}])")), "${1} ${2}"),
                (re(format!("([^{ALPHA}])[']([^{ALPHA}])")), "${1} ' ${2}"),
                (re(format!("([^{ALPHA}0-9])[']([{ALPHA}])")), "${1} ' ${2}"),
                (re(format!("([{ALPHA}])[']([^{ALPHA}])")), "${1} ' ${2}"),
                (re(format!("([{ALPHA}])[']([{ALPHA}])")), "${1} '${2}"),
                (re("([0-9])[']([s])".into()), "${1} '${2}"),
            ],
            alpha: re(format!("[{ALPHA}]")),
            whitespace: re(r"[ \x{2000}-\x{200a}\x{202f}\x{205f}\x{3000}\x{00a0}]+".into()),
            prefixes: NONBREAKING_PREFIXES
                .iter()
                .map(|p| match p.strip_prefix('#') {
                    Some(numeric_only) => (numeric_only, 2),
                    None => (*p, 1),
                })
                .collect(),
        }
    }

    fn replace_all(re: &Regex, s: String, with: &str) -> String {
        match re.replace_all(&s, with) {
            std::borrow::Cow::Borrowed(_) => s,
            std::borrow::Cow::Owned(o) => o,
        }
    }

    /// The normalised text: tokens separated by whitespace.
    fn normalize(&self, line: &str) -> String {
        let simple = line
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b' ' || b == b'-');
        if simple {
            Self::normalize_simple(line)
        } else {
            self.normalize_full(line)
        }
    }

    /// The normaliser on text of lower-case ASCII letters, digits, spaces and hyphens (what
    /// tokenised action sequences are): of all its rules only the dash rules change such text.
    fn normalize_simple(line: &str) -> String {
        let s: std::borrow::Cow<str> = if line.contains("--") {
            line.replace("--", "-").into()
        } else {
            line.into()
        };
        // `([ALNUM.])-([ALNUM])` -> "$1 $2", one non-overlapping pass.
        let b = s.as_bytes();
        let alnum = |c: u8| c.is_ascii_alphanumeric();
        let mut out = String::with_capacity(s.len());
        let mut i = 0;
        while i < b.len() {
            if i + 2 < b.len() && alnum(b[i]) && b[i + 1] == b'-' && alnum(b[i + 2]) {
                out.push(b[i] as char);
                out.push(' ');
                out.push(b[i + 2] as char);
                i += 3;
            } else {
                out.push(b[i] as char);
                i += 1;
            }
        }
        out
    }

    fn normalize_full(&self, line: &str) -> String {
        let mut s = format!(" {line} ");
        for (re, with) in &self.rules {
            s = Self::replace_all(re, s, with);
        }
        s = Self::replace_all(&self.multi_dot, s, " DOTMULTI${1}");
        while s.contains("DOTMULTI.") {
            s = Self::replace_all(&self.multi_dot_loop, s, "DOTDOTMULTI ${1}");
            s = s.replace("DOTMULTI.", "DOTDOTMULTI");
        }
        s = comma_rules(&s);
        s = s.replace(['`', '\u{2018}', '\u{2019}'], "'");
        s = s
            .replace(['\u{201c}', '\u{201d}'], " \" ")
            .replace("''", " \" ");
        s = s.replace('\u{2013}', "-").replace("--", "-");
        for (re, with) in &self.rules_after_dashes {
            s = Self::replace_all(re, s, with);
        }
        let words: Vec<&str> = java_tokens(&s).collect();
        let mut out = String::with_capacity(s.len() + 8);
        for (j, tok) in words.iter().enumerate() {
            let next = words.get(j + 1);
            match tok.strip_suffix('.').filter(|_| tok.chars().count() > 1) {
                Some(pre) => {
                    let kind = self.prefixes.get(pre).copied();
                    if pre.contains('.') && self.alpha.is_match(pre) {
                        out.push_str(&tok.replace('.', ""));
                    } else if kind == Some(1)
                        || next.is_some_and(|n| n.starts_with(|c: char| c.is_ascii_lowercase()))
                        || (kind == Some(2)
                            && next.is_some_and(|n| n.starts_with(|c: char| c.is_ascii_digit())))
                    {
                        out.push_str(tok);
                    } else {
                        out.push_str(pre);
                        out.push_str(" .");
                    }
                }
                None => out.push_str(tok),
            }
            out.push(' ');
        }
        while out.contains("DOTDOTMULTI") {
            out = out.replace("DOTDOTMULTI", "DOTMULTI.");
        }
        out = out.replace("DOTMULTI", ".");
        let out = Self::replace_all(&self.whitespace, out, " ");
        out.trim_matches(|c: char| c <= '\u{20}').to_string()
    }
}

/// The three comma rules of the normaliser: a comma gets spaces unless digits are on both
/// sides. Each rule is one non-overlapping left-to-right pass, as Java's `replaceAll` does.
fn comma_rules(s: &str) -> String {
    let digit = |c: char| c.is_ascii_digit();
    let passes: [fn(bool, bool) -> bool; 3] = [|a, b| !a && !b, |a, b| a && !b, |a, b| !a && b];
    let mut s = s.to_string();
    for applies in passes {
        let chars: Vec<char> = s.chars().collect();
        let mut out = String::with_capacity(s.len() + 8);
        let mut i = 0;
        while i < chars.len() {
            if i + 2 < chars.len()
                && chars[i + 1] == ','
                && applies(digit(chars[i]), digit(chars[i + 2]))
            {
                out.push(chars[i]);
                out.push_str(" , ");
                out.push(chars[i + 2]);
                i += 3;
            } else {
                out.push(chars[i]);
                i += 1;
            }
        }
        s = out;
    }
    s
}

/// `java.util.StringTokenizer` with its default delimiters.
fn java_tokens(s: &str) -> impl Iterator<Item = &str> {
    s.split([' ', '\t', '\n', '\r', '\x0C'])
        .filter(|t| !t.is_empty())
}

/// Which matching modules a scorer uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeteorModules {
    /// Exact and stem (the jar's `-m "exact stem"`).
    ExactStem,
    /// Exact, stem and WordNet synonyms (the jar's `-m "exact stem synonym"`).
    ExactStemSynonym,
}

/// A METEOR scorer: parameters, function words, stemmer, synonyms and normaliser, built once.
pub struct Meteor {
    params: MeteorParams,
    search_weights: [f64; 3],
    synonyms: Option<&'static SynonymDictionary>,
    function_words: HashSet<&'static str>,
    stemmer: Stemmer,
    normalizer: Normalizer,
    /// Per-word facts (hashes, stem, synsets), shared by every call.
    /// One per thread, so that scoring in parallel does not contend.
    cache: thread_local::ThreadLocal<RefCell<WordCache>>,
}

/// Facts about words and word pairs, kept across calls (corpora repeat their words).
#[derive(Default)]
struct WordCache {
    words: FxHashMap<String, Word>,
    /// The synsets of each word, by word id.
    synsets: Vec<Box<[u32]>>,
    /// Whether two words (by id) share a WordNet synset.
    synonym_pairs: FxHashMap<(u32, u32), bool>,
}

/// Past this many distinct words the word cache starts afresh.
const WORD_CACHE_LIMIT: usize = 200_000;

impl Meteor {
    /// METEOR 1.5 for English as coco-caption runs it (`-l en -norm`), with the exact, stem
    /// and synonym modules.
    pub fn english() -> Self {
        Self::english_with(MeteorModules::ExactStemSynonym)
    }

    /// METEOR 1.5 for English with a chosen set of modules.
    pub fn english_with(modules: MeteorModules) -> Self {
        Self {
            params: MeteorParams::english_rank(),
            search_weights: [1.0, 0.5, 0.5],
            synonyms: match modules {
                MeteorModules::ExactStem => None,
                MeteorModules::ExactStemSynonym => Some(SynonymDictionary::english()),
            },
            function_words: FUNCTION_WORDS.lines().collect(),
            stemmer: Stemmer::create(Algorithm::English),
            normalizer: Normalizer::new(),
            cache: thread_local::ThreadLocal::new(),
        }
    }

    pub fn params(&self) -> &MeteorParams {
        &self.params
    }

    fn module_count(&self) -> usize {
        if self.synonyms.is_some() { 3 } else { 2 }
    }

    /// The tokens METEOR scores: normalised (`-norm`), then lower-cased.
    pub fn tokens(&self, text: &str) -> Vec<String> {
        java_tokens(&self.normalizer.normalize(text).to_lowercase())
            .map(str::to_string)
            .collect()
    }

    /// The aligner's view of a text's tokens.
    fn words(&self, text: &str, cache: &mut WordCache) -> Vec<Word> {
        let mut normalized = self.normalizer.normalize(text);
        if normalized
            .bytes()
            .any(|b| !b.is_ascii() || b.is_ascii_uppercase())
        {
            normalized = normalized.to_lowercase();
        }
        java_tokens(&normalized)
            .map(|t| {
                if let Some(w) = cache.words.get(t) {
                    return *w;
                }
                let synsets = self.synonyms.map_or_else(Vec::new, |d| d.synsets_of(t));
                let word = Word {
                    id: cache.synsets.len() as u32,
                    hash: java_hash(t),
                    stem_hash: java_hash(&self.stemmer.stem(t)),
                    has_synsets: !synsets.is_empty(),
                    function: self.function_words.contains(t),
                };
                cache.synsets.push(synsets.into_boxed_slice());
                cache.words.insert(t.to_string(), word);
                word
            })
            .collect()
    }

    /// The statistics of the best reference for a hypothesis (by score; the first wins ties).
    pub fn best_stats(&self, hyp: &str, refs: &[&str]) -> MeteorStats {
        let mut cache = self.cache.get_or_default().borrow_mut();
        if cache.words.len() > WORD_CACHE_LIMIT || cache.synonym_pairs.len() > WORD_CACHE_LIMIT * 4
        {
            *cache = WordCache::default();
        }
        let test = self.words(hyp, &mut cache);
        let mut best: Option<(f64, MeteorStats)> = None;
        for r in refs {
            let reference = self.words(r, &mut cache);
            let stats = self.align(&test, &reference, &mut cache);
            let score = self.score(&stats);
            if best.as_ref().is_none_or(|(s, _)| score > *s) {
                best = Some((score, stats));
            }
        }
        best.map(|(_, s)| s).unwrap_or_default()
    }

    /// The score of one segment's statistics or of pooled corpus statistics.
    pub fn score(&self, s: &MeteorStats) -> f64 {
        let MeteorParams {
            alpha,
            beta,
            gamma,
            delta,
            ref weights,
        } = self.params;
        let weights = &weights[..self.module_count()];
        let test_weighted_len =
            delta * (s.test_len - s.test_function_words) + (1.0 - delta) * s.test_function_words;
        let ref_weighted_len =
            delta * (s.ref_len - s.ref_function_words) + (1.0 - delta) * s.ref_function_words;
        let (mut test_matches, mut ref_matches) = (0.0, 0.0);
        for (k, w) in weights.iter().enumerate() {
            test_matches += s.stages[k][0] * w * delta;
        }
        for (k, w) in weights.iter().enumerate() {
            ref_matches += s.stages[k][1] * w * delta;
        }
        for (k, w) in weights.iter().enumerate() {
            test_matches += s.stages[k][2] * w * (1.0 - delta);
        }
        for (k, w) in weights.iter().enumerate() {
            ref_matches += s.stages[k][3] * w * (1.0 - delta);
        }
        let precision = test_matches / test_weighted_len;
        let recall = ref_matches / ref_weighted_len;
        let fmean = 1.0 / ((1.0 - alpha) / precision + alpha / recall);
        let frag = if s.is_perfect() {
            0.0
        } else {
            s.chunks / ((s.test_word_matches + s.ref_word_matches) / 2.0)
        };
        let score = fmean * (1.0 - gamma * frag.powf(beta));
        if score.is_nan() { 0.0 } else { score.max(0.0) }
    }

    /// Aligns test (hypothesis) and reference words and counts the statistics.
    fn align(&self, test: &[Word], reference: &[Word], cache: &mut WordCache) -> MeteorStats {
        // Candidates of each reference word, in the jar's order: module, then test position.
        let mut candidates: Vec<Match> = Vec::with_capacity(reference.len() * 2);
        let mut starts: Vec<usize> = Vec::with_capacity(reference.len() + 1);
        let mut cover_test = vec![0u32; test.len()];
        let mut cover_ref = vec![0u32; reference.len()];
        // Identical sentences are aligned by the exact module alone.
        let identical = test.len() == reference.len()
            && test.iter().zip(reference).all(|(t, r)| t.hash == r.hash);
        let modules = if identical { 1 } else { self.module_count() };
        let WordCache {
            synsets,
            synonym_pairs,
            ..
        } = cache;
        for (j, (r, cov_r)) in reference.iter().zip(cover_ref.iter_mut()).enumerate() {
            starts.push(candidates.len());
            for module in 0..modules {
                for (i, (t, cov_t)) in test.iter().zip(cover_test.iter_mut()).enumerate() {
                    let matched = match module {
                        EXACT => t.hash == r.hash,
                        STEM => t.stem_hash == r.stem_hash && t.hash != r.hash,
                        SYNONYM => {
                            t.hash != r.hash
                                && t.has_synsets
                                && r.has_synsets
                                && *synonym_pairs.entry((t.id, r.id)).or_insert_with(|| {
                                    share_any(&synsets[t.id as usize], &synsets[r.id as usize])
                                })
                        }
                        _ => false,
                    };
                    if matched {
                        candidates.push(Match {
                            start: j,
                            length: 1,
                            match_start: i,
                            match_length: 1,
                            module,
                        });
                        *cov_t += 1;
                        *cov_r += 1;
                    }
                }
            }
        }
        starts.push(candidates.len());
        let candidates: Vec<&[Match]> =
            starts.windows(2).map(|w| &candidates[w[0]..w[1]]).collect();
        let matches = self.resolve(
            &candidates,
            &cover_test,
            &cover_ref,
            test.len(),
            reference.len(),
        );
        self.count(test, reference, &matches)
    }

    /// The beam search over reference positions, as the jar's `Aligner.resolve`.
    fn resolve(
        &self,
        candidates: &[&[Match]],
        cover_test: &[u32],
        cover_ref: &[u32],
        test_len: usize,
        ref_len: usize,
    ) -> Vec<Option<Match>> {
        let mut init = Partial {
            tail: NO_MATCH,
            weighted: 0,
            chunks: 0,
            idx: 0,
            last_match_end: None,
            distance: 0,
            used_test: Bits::new(test_len),
            used_ref: Bits::new(ref_len),
        };
        // A match that is the only candidate of all its words is fixed before the search.
        let mut definite: Vec<Option<Match>> = vec![None; ref_len];
        for (j, cands) in candidates.iter().enumerate() {
            if let [m] = cands {
                let alone = cover_ref[j..j + m.length].iter().all(|&c| c == 1)
                    && cover_test[m.match_start..m.match_start + m.match_length]
                        .iter()
                        .all(|&c| c == 1);
                if alone {
                    definite[j] = Some(*m);
                    init.mark(m);
                }
            }
        }
        // Matches chosen by some path: (match, the path's previous choice).
        let mut chosen: Vec<(Match, u32)> = Vec::new();
        let mut next = vec![init];
        for cur in 0..=ref_len {
            let paths = std::mem::take(&mut next);
            let order = beam(&paths);
            let first = paths[order[0]].clone();
            for mut p in order.into_iter().map(|i| paths[i].clone()) {
                if cur == ref_len {
                    if p.last_match_end.is_some() {
                        p.chunks += 1;
                    }
                    next.push(p);
                    continue;
                }
                if p.used_ref.get(cur) {
                    if cur < p.idx {
                        next.push(p);
                    } else if let Some(m) = definite.get(p.idx).copied().flatten() {
                        p.extend(&m, &self.search_weights);
                        p.distance += (m.start as i64 - m.match_start as i64).abs();
                        next.push(p);
                    }
                    continue;
                }
                for m in candidates.get(cur).copied().unwrap_or_default() {
                    if p.is_used(m) {
                        continue;
                    }
                    let mut q = p.clone();
                    q.mark(m);
                    chosen.push((*m, q.tail));
                    q.tail = (chosen.len() - 1) as u32;
                    q.extend(m, &self.search_weights);
                    // The jar adds the distance to the parent path, not to the new one.
                    p.distance += (m.start as i64 - m.match_start as i64).abs();
                    next.push(q);
                }
                if p.last_match_end.take().is_some() {
                    p.chunks += 1;
                }
                p.idx += 1;
                next.push(p);
            }
            if next.is_empty() {
                next.push(first);
            }
        }
        let mut matches = definite;
        let mut at = next[beam(&next)[0]].tail;
        while at != NO_MATCH {
            let (m, prev) = chosen[at as usize];
            matches[m.start] = Some(m);
            at = prev;
        }
        matches
    }

    /// Counts matched content and function words per module, and chunks.
    fn count(&self, test: &[Word], reference: &[Word], matches: &[Option<Match>]) -> MeteorStats {
        let fw_test: Vec<bool> = test.iter().map(|w| w.function).collect();
        let fw_ref: Vec<bool> = reference.iter().map(|w| w.function).collect();
        let mut s = MeteorStats {
            test_len: test.len() as f64,
            ref_len: reference.len() as f64,
            test_function_words: fw_test.iter().filter(|&&f| f).count() as f64,
            ref_function_words: fw_ref.iter().filter(|&&f| f).count() as f64,
            ..MeteorStats::default()
        };
        for m in matches.iter().flatten() {
            for &fw in &fw_test[m.match_start..m.match_start + m.match_length] {
                s.stages[m.module][if fw { 2 } else { 0 }] += 1.0;
                s.test_word_matches += 1.0;
            }
            for &fw in &fw_ref[m.start..m.start + m.length] {
                s.stages[m.module][if fw { 3 } else { 1 }] += 1.0;
                s.ref_word_matches += 1.0;
            }
        }
        // Chunks: runs of matches adjacent in the reference whose test spans follow each other.
        let (mut chunks, mut idx, mut last) = (0.0, 0, None::<usize>);
        while idx < reference.len() {
            match matches[idx] {
                None => {
                    if last.take().is_some() {
                        chunks += 1.0;
                    }
                    idx += 1;
                }
                Some(m) => {
                    if last.is_some_and(|l| l != m.match_start) {
                        chunks += 1.0;
                    }
                    idx = m.start + m.length;
                    last = Some(m.match_start + m.match_length);
                }
            }
        }
        if last.is_some() {
            chunks += 1.0;
        }
        s.chunks = chunks;
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(m: &Meteor, hyp: &str, refs: &[&str]) -> MeteorStats {
        m.best_stats(hyp, refs)
    }

    #[test]
    fn java_hash_matches_string_hashcode() {
        assert_eq!(java_hash(""), 0);
        assert_eq!(java_hash("an"), 3117);
        assert_eq!(java_hash("c0"), 3117);
        assert_eq!(java_hash("hello"), 99162322);
        assert_eq!(java_hash("the quick brown fox"), 1_302_335_171);
    }

    #[test]
    fn normaliser_matches_the_jar() {
        // Outputs of `java -cp meteor-1.5.jar edu.cmu.meteor.util.Normalizer en true`, lower-cased.
        let m = Meteor::english();
        let n = |s: &str| m.tokens(s).join(" ");
        assert_eq!(n("a,b,c 1,000 x,1 1,x"), "a , b,c 1,000 x , 1 1 , x");
        assert_eq!(
            n("well-known a-b-c a--b a---b"),
            "well known a b-c a b a--b"
        );
        assert_eq!(
            n("Mr. Smith D.C. Jan. 5. U.S. e.g. No. 5 and No. The end."),
            "mr. smith dc jan . 5 . us eg no. 5 and no . the end ."
        );
        assert_eq!(
            n("wait... ok.... $5.00 50% a/b #tag"),
            "wait ... ok .... $ 5.00 50 % a / b # tag"
        );
        assert_eq!(
            n("A. B. end. a. lowercase next. Dr. who?"),
            "a. b. end. a. lowercase next . dr. who ?"
        );
        assert_eq!(
            n("turn-on tap board:chopping"),
            "turn on tap board : chopping"
        );
    }

    #[test]
    fn simple_normaliser_path_equals_the_full_one() {
        use rand::{Rng, SeedableRng};
        let n = Normalizer::new();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let alphabet = b"ab1 -";
        for _ in 0..20_000 {
            let len = rng.random_range(0..12);
            let text: String = (0..len)
                .map(|_| alphabet[rng.random_range(0..alphabet.len())] as char)
                .collect();
            let simple = Normalizer::normalize_simple(&text);
            assert_eq!(
                java_tokens(&simple).collect::<Vec<_>>().join(" "),
                n.normalize_full(&text),
                "{text:?}"
            );
        }
    }

    #[test]
    fn scores_of_the_jar() {
        let m = Meteor::english();
        // The jar: `a cat sat on the mat` against `the cats sat on a mat`.
        let s = stats(&m, "a cat sat on the mat", &["the cats sat on a mat"]);
        assert_eq!(
            s.to_string(),
            "6.0 6.0 3.0 3.0 2.0 2.0 3.0 3.0 1.0 1.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 4.0 6.0 6.0"
        );
        assert!((m.score(&s) - 0.40206172779986704).abs() < 1e-15);
        assert_eq!(m.score(&stats(&m, "take bowl", &["take bowl"])), 1.0);
        assert_eq!(m.score(&stats(&m, "wash plate", &["take bowl"])), 0.0);
        assert_eq!(m.score(&stats(&m, "", &["take bowl"])), 0.0);
        // An isolated inflection is a stem match with exact and stem only; with synonyms it
        // has two candidates and the jar's search drops it.
        let es = Meteor::english_with(MeteorModules::ExactStem);
        assert!((es.score(&stats(&es, "dogs", &["dog"])) - 0.6).abs() < 1e-12);
        assert_eq!(m.score(&stats(&m, "dogs", &["dog"])), 0.0);
        // Synonyms: take ~ remove, put ~ place.
        assert!((m.score(&stats(&m, "remove", &["take"])) - 0.8).abs() < 1e-12);
        assert_eq!(stats(&m, "put pan", &["place pot"]).stages[SYNONYM][0], 1.0);
    }

    #[test]
    fn pooling_leaves_out_perfect_segments_chunks() {
        // The jar's EVAL over four segments: 1.0, 0.409431138876279, 0.0, 0.4; pooled 0.3682265327704949.
        let m = Meteor::english();
        let segments = [
            ("the cat", "The Cat"),
            ("a cat sat", "the cat sat"),
            ("", "a man"),
            ("sat cat the", "the cat sat"),
        ];
        let mut pooled = MeteorStats::default();
        let expected = [1.0, 0.409431138876279, 0.0, 0.4];
        for ((hyp, r), want) in segments.iter().zip(expected) {
            let s = stats(&m, hyp, &[r]);
            assert!((m.score(&s) - want).abs() < 1e-12, "{hyp}: {}", m.score(&s));
            pooled += s;
        }
        assert_eq!(pooled.chunks, 4.0);
        assert!((m.score(&pooled) - 0.3682265327704949).abs() < 1e-12);
    }

    #[test]
    fn best_reference_wins_and_stats_lines_round_trip() {
        let m = Meteor::english();
        let s = stats(&m, "take bowl", &["wash plate", "take bowl"]);
        assert_eq!(m.score(&s), 1.0);
        assert_eq!(MeteorStats::parse(&s.to_string()).unwrap(), s);
        assert!(MeteorStats::parse("1 2 3").is_err());
    }
}
