//! Spoken style: EPIC-100's terse narrations (`pour celery into pan`) re-said the way a
//! person talks in a cooking video (`okay so now i'm pouring the celery into the pan and then
//! um wash it`), for training and scoring a model on speech rather than on annotations.
//!
//! Each [`Family`] is a generator of its own, with its own word lists, applied to a step
//! with a probability; a [`SpokenStyle`] is the families in use. Whatever the families, the
//! steps of a clip are joined as speech runs on: lower case, no step punctuation, a plain
//! connective (`and`, `then`) or none. One family can be held out of training
//! ([`SpokenStyle::without`]) to score a model on a style it never saw (docs/results.md).
//!
//! A narration is read as EPIC's are written: a verb, its particle (`pick up`, `turn on`),
//! then noun phrases separated by prepositions. What is added around them never changes the
//! step the narration names.

use std::fmt;
use std::str::FromStr;

use rand::Rng;
use rand::seq::IndexedRandom;

/// One way people's speech differs from a narration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// `um`, `uh`, `okay`, `so`, `alright` before a step or after its verb.
    Fillers,
    /// What frames an instruction: `we're going to`, `you want to`, `let's`, `go ahead and`.
    Frames,
    /// Tense and person: `i'm taking`, `you take`, `she takes`, `taking`.
    TensePerson,
    /// Articles and possessives before nouns: `the`, `a`, `some`, `your`, `my`, `this`.
    Articles,
    /// Quantities and durations: `two cups of`, `a handful of`, `for about a minute`.
    Quantities,
    /// Run-on joins between steps: `and then`, `after that`, `once that's done`.
    Joins,
    /// Restarts: `take the uh take the cup`, `pour the sorry pour the milk`.
    Restarts,
    /// A noun said in the step before becomes `it` or `them`: `take the cup and wash it`.
    Pronouns,
    /// What follows a step: `just like that`, `there we go`, `nice and slowly`.
    Afterthoughts,
    /// Punctuation as a transcriber puts it: commas and full stops anywhere (after fillers,
    /// inside a step, sometimes between steps), capitals after a full stop.
    Punctuation,
}

impl Family {
    pub const ALL: [Family; 10] = [
        Family::Fillers,
        Family::Frames,
        Family::TensePerson,
        Family::Articles,
        Family::Quantities,
        Family::Joins,
        Family::Restarts,
        Family::Pronouns,
        Family::Afterthoughts,
        Family::Punctuation,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Family::Fillers => "fillers",
            Family::Frames => "frames",
            Family::TensePerson => "tense-person",
            Family::Articles => "articles",
            Family::Quantities => "quantities",
            Family::Joins => "joins",
            Family::Restarts => "restarts",
            Family::Pronouns => "pronouns",
            Family::Afterthoughts => "afterthoughts",
            Family::Punctuation => "punctuation",
        }
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Family {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Family::ALL
            .into_iter()
            .find(|f| f.name() == s.trim())
            .ok_or_else(|| {
                let names: Vec<&str> = Family::ALL.iter().map(|f| f.name()).collect();
                format!(
                    "'{}' is not a spoken-style family (one of: {})",
                    s.trim(),
                    names.join(", ")
                )
            })
    }
}

/// Families named in a list: comma-separated names, or `training` (every family but
/// [`HELD_OUT`]), `all`, `none` (run-on joins only).
pub fn parse_families(list: &str) -> Result<Vec<Family>, String> {
    match list.trim() {
        "training" => Ok(SpokenStyle::training().families),
        "all" => Ok(Family::ALL.to_vec()),
        "none" | "" => Ok(Vec::new()),
        names => names.split(',').map(str::parse).collect(),
    }
}

/// How often a family changes a step by default: with the nine training families, about
/// three changes a step.
pub const DEFAULT_RATE: f64 = 0.3;

/// The family held out of the bundled model's training and of kitchen-bench's subtitles,
/// so that scores on it measure a style no training text had.
pub const HELD_OUT: Family = Family::Frames;

/// The families in use and how often each is applied to a step.
#[derive(Debug, Clone, PartialEq)]
pub struct SpokenStyle {
    families: Vec<Family>,
    /// The probability that a family in use changes a given step.
    pub rate: f64,
}

impl SpokenStyle {
    /// The families given (each once), each applied to a step with probability `rate`.
    pub fn new(families: &[Family], rate: f64) -> Self {
        let mut families = families.to_vec();
        families.sort();
        families.dedup();
        Self {
            families,
            rate: rate.clamp(0.0, 1.0),
        }
    }

    /// Every family but [`HELD_OUT`]: what training text is made with.
    pub fn training() -> Self {
        Self::new(&Family::ALL, DEFAULT_RATE).without(HELD_OUT)
    }

    /// This style without `family`.
    pub fn without(mut self, family: Family) -> Self {
        self.families.retain(|f| *f != family);
        self
    }

    pub fn families(&self) -> &[Family] {
        &self.families
    }

    pub fn has(&self, family: Family) -> bool {
        self.families.contains(&family)
    }

    /// The narrations of consecutive steps said as one run of speech.
    pub fn speak(&self, narrations: &[&str], rng: &mut impl Rng) -> String {
        self.speak_from(narrations, 0, rng)
    }

    /// The last of `narrations` said as it follows the others in a run of speech (joined
    /// to them, its pronouns referring back to them), the others left unsaid: a step's own
    /// subtitle cue.
    pub fn speak_last(&self, narrations: &[&str], rng: &mut impl Rng) -> String {
        self.speak_from(narrations, narrations.len().saturating_sub(1), rng)
    }

    /// `narrations` from the one at `from` said as one run of speech, the ones before only
    /// heard (for the join and what pronouns refer to).
    fn speak_from(&self, narrations: &[&str], from: usize, rng: &mut impl Rng) -> String {
        let mut said: Vec<String> = Vec::new();
        let mut previous_nouns: Vec<String> = Vec::new();
        for (k, narration) in narrations.iter().enumerate() {
            let mut phrase = Phrase::parse(narration);
            let nouns = phrase.head_nouns();
            if k < from {
                previous_nouns = nouns;
                continue;
            }
            let words = self.say(&mut phrase, k, &previous_nouns, rng);
            previous_nouns = nouns;
            if words.is_empty() {
                continue;
            }
            let text = words.join(" ");
            let joined_to_unsaid = said.is_empty() && k == from && from > 0;
            if said.is_empty() && !joined_to_unsaid {
                said.push(text);
            } else {
                said.push(self.join(rng));
                said.push(text);
            }
        }
        let text = said.join(" ");
        let text = text.split_whitespace().collect::<Vec<_>>().join(" ");
        if self.has(Family::Punctuation) {
            punctuate(&text, rng)
        } else {
            text
        }
    }

    fn on(&self, family: Family, rng: &mut impl Rng) -> bool {
        self.has(family) && rng.random_bool(self.rate)
    }

    /// One step's words, the families applied.
    fn say(
        &self,
        phrase: &mut Phrase,
        k: usize,
        previous_nouns: &[String],
        rng: &mut impl Rng,
    ) -> Vec<String> {
        if self.on(Family::Pronouns, rng) && k > 0 {
            phrase.refer_back(previous_nouns);
        }
        if self.on(Family::Articles, rng) {
            for np in phrase.noun_phrases_mut() {
                if np.det.is_none() && np.pronoun.is_none() {
                    let det = *["the", "the", "a", "some", "your", "my", "this", "that"]
                        .choose(rng)
                        .unwrap();
                    np.det = Some(article(det, &np.words).to_string());
                }
            }
        }
        if self.on(Family::Quantities, rng) {
            if rng.random_bool(0.6) {
                if let Some(np) = phrase.noun_phrases_mut().next()
                    && np.pronoun.is_none()
                {
                    let q = *[
                        "two cups of",
                        "a bit of",
                        "a handful of",
                        "a little bit of",
                        "a couple of",
                        "some more",
                        "half of the",
                        "a few",
                        "three",
                        "a tablespoon of",
                    ]
                    .choose(rng)
                    .unwrap();
                    np.quant = Some(q.to_string());
                    np.det = None;
                }
            } else {
                let d = *[
                    "for a minute",
                    "for about thirty seconds",
                    "for twenty minutes",
                    "for a bit",
                    "until it's golden",
                    "for five minutes or so",
                    "until it's done",
                    "for a few seconds",
                ]
                .choose(rng)
                .unwrap();
                phrase.post.push(d.to_string());
            }
        }
        // A step has one frame or one tense, not both.
        let framed = self.on(Family::Frames, rng);
        if framed {
            let f = *[
                "we're going to",
                "i'm going to",
                "you want to",
                "let's",
                "go ahead and",
                "we need to",
                "you're gonna",
                "i'll",
                "you can",
                "make sure you",
                "we'll",
                "you'll want to",
            ]
            .choose(rng)
            .unwrap();
            phrase.pre.push(f.to_string());
        } else if self.on(Family::TensePerson, rng) {
            let (subject, form) = *[
                ("i'm", Form::Ing),
                ("we're", Form::Ing),
                ("you're", Form::Ing),
                ("", Form::Ing),
                ("i", Form::Base),
                ("you", Form::Base),
                ("we", Form::Base),
                ("she", Form::S),
                ("he", Form::S),
                ("now i'm", Form::Ing),
            ]
            .choose(rng)
            .unwrap();
            if !subject.is_empty() {
                phrase.pre.push(subject.to_string());
            }
            phrase.verb = inflect(&phrase.verb, form);
        }
        if self.on(Family::Afterthoughts, rng) {
            let a = *[
                "just like that",
                "there we go",
                "nice and slowly",
                "like this",
                "perfect",
                "as well",
                "real quick",
                "carefully",
                "see",
                "that's it",
            ]
            .choose(rng)
            .unwrap();
            phrase.post.push(a.to_string());
        }
        if self.on(Family::Fillers, rng) {
            let f = *[
                "um", "uh", "okay", "so", "alright", "right", "okay so", "and um", "so now", "like",
            ]
            .choose(rng)
            .unwrap();
            if rng.random_bool(0.7) {
                phrase.pre.insert(0, f.to_string());
            } else {
                phrase.after_verb = Some(f.to_string());
            }
        }
        let mut words = phrase.words();
        if self.on(Family::Restarts, rng) {
            // Skip what comes before the verb: the restart repeats the instruction's start.
            let start = phrase.pre_words();
            let rest = words.len().saturating_sub(start);
            if rest >= 2 {
                let n = rng.random_range(1..=rest.min(3) - 1);
                let marker = *["uh", "sorry", "i mean", "no wait", "um", "or actually"]
                    .choose(rng)
                    .unwrap();
                let again: Vec<String> = words[start..start + n].to_vec();
                let mut out = words[..start + n].to_vec();
                out.extend(marker.split(' ').map(String::from));
                out.extend(again);
                out.extend(words[start + n..].iter().cloned());
                words = out;
            }
        }
        words
    }

    fn join(&self, rng: &mut impl Rng) -> String {
        if self.on(Family::Joins, rng) {
            JOINS.choose(rng).unwrap().to_string()
        } else {
            ["and", "then", "", "and"].choose(rng).unwrap().to_string()
        }
    }
}

/// What the joins family says between two steps.
const JOINS: &[&str] = &[
    "and then",
    "after that",
    "next",
    "now",
    "okay now",
    "so then",
    "once that's done",
    "and now",
    "and once you've done that",
    "then what we do is",
];

/// The verb forms [`inflect`] makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Form {
    Base,
    Ing,
    S,
}

/// Verbs whose last consonant doubles before `-ing` (`put` -> `putting`).
const DOUBLING: &[&str] = &[
    "put", "cut", "stir", "chop", "wrap", "grab", "dip", "pat", "shut", "get", "set", "scrub",
    "drop", "plug", "pop", "rub", "slip", "spin", "stop", "tap", "trim", "whip", "pin", "hug",
    "sip", "flip", "drip", "strip", "snap", "skim", "dab", "swap", "tip", "mop", "sit", "hit",
    "let",
];

/// `verb` in `form` (`take` -> `taking`, `wash` -> `washes`).
fn inflect(verb: &str, form: Form) -> String {
    let v = verb;
    match form {
        Form::Base => v.to_string(),
        Form::Ing => {
            if DOUBLING.contains(&v) {
                let last = &v[v.len() - 1..];
                format!("{v}{last}ing")
            } else if let Some(stem) = v.strip_suffix("ie") {
                format!("{stem}ying")
            } else if v.len() > 2
                && v.ends_with('e')
                && !v.ends_with("ee")
                && !v.ends_with("ye")
                && !v.ends_with("oe")
            {
                format!("{}ing", &v[..v.len() - 1])
            } else {
                format!("{v}ing")
            }
        }
        Form::S => {
            if ["s", "sh", "ch", "x", "z", "o"]
                .iter()
                .any(|e| v.ends_with(e))
            {
                format!("{v}es")
            } else if v.len() > 1
                && v.ends_with('y')
                && !matches!(v.as_bytes()[v.len() - 2], b'a' | b'e' | b'i' | b'o' | b'u')
            {
                format!("{}ies", &v[..v.len() - 1])
            } else {
                format!("{v}s")
            }
        }
    }
}

/// `a` before a vowel is `an`; the others as they are.
fn article<'a>(det: &'a str, words: &[String]) -> &'a str {
    let vowel = words
        .first()
        .and_then(|w| w.chars().next())
        .is_some_and(|c| "aeiou".contains(c));
    if det == "a" && vowel { "an" } else { det }
}

/// Words after a verb that belong to it (`pick up`, `turn on`, `put down`).
const PARTICLES: &[&str] = &[
    "up", "down", "on", "off", "out", "away", "back", "in", "over", "around",
];

/// Words that separate noun phrases.
const PREPOSITIONS: &[&str] = &[
    "in",
    "into",
    "on",
    "onto",
    "from",
    "to",
    "with",
    "under",
    "inside",
    "over",
    "at",
    "for",
    "using",
    "off",
    "through",
    "across",
    "towards",
    "around",
    "between",
    "near",
    "by",
    "underneath",
    "out",
    "of",
    "and",
    "back",
    "up",
    "down",
    "away",
    "until",
    "then",
    "while",
];

/// Words that already determine a noun phrase.
const DETERMINERS: &[&str] = &[
    "the", "a", "an", "some", "my", "your", "this", "that", "these", "those", "his", "her", "its",
    "their", "all", "more", "one", "two", "three", "few", "it", "them",
];

#[derive(Debug, Clone, PartialEq)]
struct NounPhrase {
    det: Option<String>,
    quant: Option<String>,
    words: Vec<String>,
    pronoun: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
enum Part {
    Prep(String),
    Np(NounPhrase),
}

/// A narration read as verb, particle, noun phrases and what the families add around them.
#[derive(Debug, Clone, PartialEq)]
struct Phrase {
    pre: Vec<String>,
    verb: String,
    particle: Option<String>,
    after_verb: Option<String>,
    parts: Vec<Part>,
    post: Vec<String>,
}

impl Phrase {
    fn parse(narration: &str) -> Self {
        let lower = narration.to_lowercase();
        let words: Vec<String> = lower
            .split(|c: char| c.is_whitespace() || c == ',' || c == ';')
            .filter(|w| !w.is_empty())
            .map(String::from)
            .collect();
        let mut it = words.into_iter().peekable();
        let verb = it.next().unwrap_or_default();
        let particle = it.next_if(|w| PARTICLES.contains(&w.as_str()));
        let mut parts: Vec<Part> = Vec::new();
        for w in it {
            if PREPOSITIONS.contains(&w.as_str()) {
                parts.push(Part::Prep(w));
            } else if let Some(Part::Np(np)) = parts.last_mut() {
                np.words.push(w);
            } else {
                let determined = DETERMINERS.contains(&w.as_str());
                parts.push(Part::Np(NounPhrase {
                    det: None,
                    quant: None,
                    words: vec![w],
                    pronoun: None,
                }));
                if determined && let Some(Part::Np(np)) = parts.last_mut() {
                    // `the knife`: the phrase keeps its own determiner.
                    np.det = Some(np.words.remove(0));
                }
            }
        }
        Self {
            pre: Vec::new(),
            verb,
            particle,
            after_verb: None,
            parts,
            post: Vec::new(),
        }
    }

    fn noun_phrases_mut(&mut self) -> impl Iterator<Item = &mut NounPhrase> {
        self.parts.iter_mut().filter_map(|p| match p {
            Part::Np(np) if !np.words.is_empty() => Some(np),
            _ => None,
        })
    }

    /// The last word of each noun phrase (`dish cover` -> `cover`).
    fn head_nouns(&self) -> Vec<String> {
        self.parts
            .iter()
            .filter_map(|p| match p {
                Part::Np(np) => np.words.last().cloned(),
                Part::Prep(_) => None,
            })
            .collect()
    }

    /// A noun phrase whose head was said in the step before becomes `it` or `them`.
    fn refer_back(&mut self, previous: &[String]) {
        for np in self.noun_phrases_mut() {
            if let Some(head) = np.words.last()
                && previous.contains(head)
            {
                let plural = head.ends_with('s') && !head.ends_with("ss");
                np.pronoun = Some(if plural { "them" } else { "it" }.into());
                return;
            }
        }
    }

    fn pre_words(&self) -> usize {
        self.pre.iter().map(|p| p.split(' ').count()).sum()
    }

    fn words(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        let mut push =
            |s: &str| out.extend(s.split(' ').filter(|w| !w.is_empty()).map(String::from));
        for p in &self.pre {
            push(p);
        }
        push(&self.verb);
        // `put it down`, not `put down it`.
        let mut parts = &self.parts[..];
        if let (Some(Part::Np(np)), Some(particle)) = (parts.first(), &self.particle)
            && let Some(pronoun) = &np.pronoun
        {
            push(pronoun);
            push(particle);
            parts = &parts[1..];
        } else if let Some(p) = &self.particle {
            push(p);
        }
        if let Some(f) = &self.after_verb {
            push(f);
        }
        for part in parts {
            match part {
                Part::Prep(p) => push(p),
                Part::Np(np) => {
                    if let Some(p) = &np.pronoun {
                        push(p);
                        continue;
                    }
                    if let Some(q) = &np.quant {
                        push(q);
                    } else if let Some(d) = &np.det {
                        push(d);
                    }
                    for w in &np.words {
                        push(w);
                    }
                }
            }
        }
        for p in &self.post {
            push(p);
        }
        out
    }
}

/// Commas and full stops where a transcriber might put them: after a filler word, and at
/// random word boundaries (between steps or not); a capital after each full stop and at the
/// start.
fn punctuate(text: &str, rng: &mut impl Rng) -> String {
    const AFTER: &[&str] = &["um", "uh", "okay", "so", "alright", "right", "like", "now"];
    let words: Vec<&str> = text.split_whitespace().collect();
    let mut out = String::new();
    let mut capital = true;
    for (i, w) in words.iter().enumerate() {
        if capital {
            let mut c = w.chars();
            if let Some(first) = c.next() {
                out.extend(first.to_uppercase());
                out.push_str(c.as_str());
            }
            capital = false;
        } else {
            out.push_str(w);
        }
        if i + 1 == words.len() {
            if rng.random_bool(0.5) {
                out.push('.');
            }
            break;
        }
        let p = if AFTER.contains(w) { 0.5 } else { 0.04 };
        if rng.random_bool(p) {
            if rng.random_bool(0.7) {
                out.push(',');
            } else {
                out.push('.');
                capital = true;
            }
        }
        out.push(' ');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    #[test]
    fn families_parse_by_name_and_unknown_ones_are_named() {
        for f in Family::ALL {
            assert_eq!(f.name().parse::<Family>().unwrap(), f);
        }
        let err = "mumbling".parse::<Family>().unwrap_err();
        assert!(
            err.contains("'mumbling'") && err.contains("frames"),
            "{err}"
        );
    }

    #[test]
    fn family_lists_name_groups_or_families() {
        assert_eq!(parse_families("none").unwrap(), []);
        assert_eq!(parse_families("all").unwrap().len(), Family::ALL.len());
        assert!(!parse_families("training").unwrap().contains(&HELD_OUT));
        assert_eq!(
            parse_families("fillers, frames").unwrap(),
            [Family::Fillers, Family::Frames]
        );
        assert!(
            parse_families("fillers,mumble")
                .unwrap_err()
                .contains("'mumble'")
        );
    }

    #[test]
    fn verbs_inflect() {
        for (v, ing, s) in [
            ("take", "taking", "takes"),
            ("put", "putting", "puts"),
            ("wash", "washing", "washes"),
            ("stir", "stirring", "stirs"),
            ("open", "opening", "opens"),
            ("tie", "tying", "ties"),
            ("fry", "frying", "fries"),
            ("mix", "mixing", "mixes"),
            ("see", "seeing", "sees"),
        ] {
            assert_eq!(inflect(v, Form::Ing), ing);
            assert_eq!(inflect(v, Form::S), s);
        }
    }

    #[test]
    fn narrations_are_read_as_verb_particle_and_noun_phrases() {
        let p = Phrase::parse("put milk container in refrigerator");
        assert_eq!(p.verb, "put");
        assert_eq!(p.particle, None);
        assert_eq!(p.head_nouns(), ["container", "refrigerator"]);
        let p = Phrase::parse("pick up the bag of breadsticks");
        assert_eq!(p.particle.as_deref(), Some("up"));
        assert_eq!(p.head_nouns(), ["bag", "breadsticks"]);
        assert_eq!(p.words().join(" "), "pick up the bag of breadsticks");
    }

    #[test]
    fn no_family_is_a_run_on_join_in_lower_case() {
        let style = SpokenStyle::new(&[], 1.0);
        let text = style.speak(&["Turn on tap", "take celery", "wash celery"], &mut rng(1));
        assert!(!text.contains(','), "{text}");
        assert_eq!(text, text.to_lowercase());
        for w in ["turn on tap", "take celery", "wash celery"] {
            assert!(text.contains(w), "{text}");
        }
    }

    #[test]
    fn each_family_adds_its_own_words() {
        let steps = ["take cup", "wash cup", "put cup on rack"];
        let cases: [(Family, &[&str]); 9] = [
            (
                Family::Fillers,
                &["um", "uh", "okay", "so", "alright", "right", "like"],
            ),
            (
                Family::Frames,
                &[
                    "going to",
                    "want to",
                    "let's",
                    "go ahead",
                    "need to",
                    "gonna",
                    "i'll",
                    "can",
                    "make sure",
                    "we'll",
                ],
            ),
            (
                Family::TensePerson,
                &[
                    "taking", "takes", "washing", "washes", "putting", "puts", "i ", "you ", "we ",
                ],
            ),
            (
                Family::Articles,
                &["the", " a ", "some", "your", "my", "this", "that"],
            ),
            (
                Family::Quantities,
                &[" of ", "some more", "a few", "three", " for ", "until"],
            ),
            (
                Family::Restarts,
                &["uh", "sorry", "i mean", "no wait", "um", "or actually"],
            ),
            (Family::Pronouns, &[" it"]),
            (
                Family::Afterthoughts,
                &[
                    "just like that",
                    "there we go",
                    "nice and",
                    "like this",
                    "perfect",
                    "as well",
                    "quick",
                    "carefully",
                    "see",
                    "that's it",
                ],
            ),
            // Punctuation, or the capital it puts at the start.
            (Family::Punctuation, &[",", ".", "Take"]),
        ];
        for (family, marks) in cases {
            let style = SpokenStyle::new(&[family], 1.0);
            let plain = SpokenStyle::new(&[], 1.0);
            let mut changed = 0;
            for seed in 0..20 {
                let text = style.speak(&steps, &mut rng(seed));
                let base = plain.speak(&steps, &mut rng(seed));
                if text != base {
                    changed += 1;
                    assert!(marks.iter().any(|m| text.contains(m)), "{family}: {text}");
                }
            }
            assert!(changed >= 15, "{family}: {changed} of 20 changed");
        }
    }

    #[test]
    fn pronouns_refer_back_to_the_step_before() {
        let style = SpokenStyle::new(&[Family::Pronouns], 1.0);
        let text = style.speak(&["take celery", "wash celery"], &mut rng(3));
        assert!(text.ends_with("wash it"), "{text}");
        let text = style.speak(&["take cups", "rinse cups"], &mut rng(3));
        assert!(text.ends_with("rinse them"), "{text}");
        let text = style.speak(&["take knife", "put down knife"], &mut rng(3));
        assert!(text.ends_with("put it down"), "{text}");
    }

    #[test]
    fn the_last_step_alone_is_said_joined_to_the_one_before() {
        let style = SpokenStyle::new(&[Family::Pronouns, Family::Joins], 1.0);
        let joins = JOINS;
        for seed in 0..20 {
            let text = style.speak_last(&["take celery", "wash celery"], &mut rng(seed));
            assert!(
                !text.contains("take"),
                "the step before is not said: {text}"
            );
            assert!(text.ends_with("wash it"), "{text}");
            assert!(joins.iter().any(|j| text.starts_with(j)), "{text}");
        }
        // Without joins a plain connective or none; one narration is said as `speak` says it.
        let plain = SpokenStyle::new(&[], 0.0);
        let text = plain.speak_last(&["take celery", "wash celery"], &mut rng(1));
        assert!(
            text.ends_with("wash celery") && !text.contains("take"),
            "{text}"
        );
        assert_eq!(
            plain.speak_last(&["wash celery"], &mut rng(2)),
            plain.speak(&["wash celery"], &mut rng(2))
        );
    }

    #[test]
    fn the_held_out_family_is_not_in_training_and_the_same_seed_says_the_same() {
        let style = SpokenStyle::training();
        assert!(!style.has(HELD_OUT));
        assert_eq!(style.families().len(), Family::ALL.len() - 1);
        let steps = ["open fridge", "take out milk", "close fridge"];
        assert_eq!(
            style.speak(&steps, &mut rng(9)),
            style.speak(&steps, &mut rng(9))
        );
        for seed in 0..200 {
            let text = style.speak(&steps, &mut rng(seed)).to_lowercase();
            for frame in ["going to", "want to", "let's", "go ahead and", "gonna"] {
                assert!(!text.contains(frame), "{text}");
            }
        }
    }

    #[test]
    fn the_step_words_survive_every_family() {
        let style = SpokenStyle::new(&Family::ALL, 1.0).without(Family::Pronouns);
        for seed in 0..50 {
            let text = style
                .speak(&["pour celery into pan", "turn off tap"], &mut rng(seed))
                .to_lowercase();
            for w in ["celery", "pan", "tap"] {
                assert!(text.contains(w), "{text}");
            }
        }
    }
}
