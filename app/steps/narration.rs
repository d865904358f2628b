//! Narrations and subtitles read through the vocabulary's instance lists: the class each word
//! names (the model's lexicon input) and a dictionary parser that turns free text into steps
//! (the baseline a learned model has to beat).

use std::collections::HashMap;

use rust_stemmers::{Algorithm, Stemmer};

use super::step::{NounRef, Step, VerbRef};
use super::vocabulary::{VocabClass, Vocabulary};

/// Words that never name an object in a narration, even where a class lists them as an
/// instance (EPIC lists `top`, `side`, `back` ... as parts of objects).
const NOT_NOUNS: &[&str] = &[
    "a", "an", "the", "some", "of", "on", "onto", "in", "into", "to", "from", "with", "and",
    "then", "now", "it", "them", "up", "down", "off", "out", "over", "under", "back", "away", "at",
    "for", "by", "inside", "top", "side", "first", "next", "finally", "again", "all", "is", "are",
    "this", "that", "its", "their", "my", "your", "little", "bit",
];

/// Particles that join a verb to make a phrasal verb instance (`turn on` -> `turn-on`).
const PARTICLES: &[&str] = &[
    "on", "off", "up", "down", "in", "out", "into", "onto", "over", "back", "away", "from",
    "around", "under", "through", "with",
];

/// Words after which a verb's name is a noun (`the tap`, `your peeler`).
const DETERMINERS: &[&str] = &[
    "a", "an", "the", "some", "this", "that", "these", "those", "my", "your", "his", "her", "its",
    "our", "their",
];

/// The verb and noun classes words and phrases name, from a vocabulary's keys and instances.
#[derive(Debug, Clone)]
pub struct Lexicon {
    verbs: HashMap<String, VerbRef>,
    nouns: HashMap<String, NounRef>,
    /// The one-word verb names by their Snowball stem (`stirring` is `stir`'s), for
    /// counting the verbs a text says in any inflection ([`Lexicon::verbs_said`]).
    verb_stems: HashMap<String, VerbRef>,
}

/// Lower-case words of a text: letters, digits, hyphens and apostrophes; anything else splits.
pub fn words(text: &str) -> Vec<String> {
    text.split(|c: char| !(c.is_alphanumeric() || c == '-' || c == '\''))
        .map(|w| w.trim_matches(|c| c == '-' || c == '\'').to_lowercase())
        .filter(|w| !w.is_empty())
        .collect()
}

/// Splits a narration or subtitle into clauses: at punctuation and at `and` / `then` between
/// actions.
pub fn clauses(text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for part in text.split([',', ';', '.', '!', '?', '\n']) {
        let mut clause = Vec::new();
        for w in words(part) {
            if w == "and" || w == "then" {
                if !clause.is_empty() {
                    out.push(std::mem::take(&mut clause));
                }
            } else {
                clause.push(w);
            }
        }
        if !clause.is_empty() {
            out.push(clause);
        }
    }
    out
}

fn singular(word: &str) -> Option<&str> {
    word.strip_suffix("es")
        .filter(|s| s.ends_with("ch") || s.ends_with("sh") || s.ends_with('o'))
        .or_else(|| word.strip_suffix('s').filter(|s| !s.ends_with('s')))
}

impl Lexicon {
    /// Every key and instance of the vocabulary (the first class that lists a name owns it).
    pub fn new(vocab: &Vocabulary) -> Self {
        fn names(class: &VocabClass) -> impl Iterator<Item = String> + '_ {
            std::iter::once(class.key.to_lowercase())
                .chain(class.instances.iter().map(|i| i.to_lowercase()))
        }
        let mut verbs = HashMap::new();
        for class in vocab.verbs().classes() {
            for name in names(class) {
                verbs.entry(name).or_insert_with(|| VerbRef {
                    id: class.id,
                    key: class.key.clone(),
                });
            }
        }
        let mut nouns = HashMap::new();
        for class in vocab.nouns().classes() {
            for name in names(class) {
                nouns.entry(name).or_insert_with(|| NounRef {
                    id: class.id,
                    key: class.key.clone(),
                    instance: None,
                });
            }
        }
        let stemmer = Stemmer::create(Algorithm::English);
        let mut verb_stems = HashMap::new();
        for class in vocab.verbs().classes() {
            for name in names(class).filter(|n| !n.contains(['-', ' ', ':'])) {
                verb_stems
                    .entry(stemmer.stem(&name).into_owned())
                    .or_insert_with(|| VerbRef {
                        id: class.id,
                        key: class.key.clone(),
                    });
            }
        }
        Self {
            verbs,
            nouns,
            verb_stems,
        }
    }

    /// The verb class a single word names.
    pub fn verb(&self, word: &str) -> Option<&VerbRef> {
        self.verbs.get(word)
    }

    /// The noun class a single word names (plurals too), unless it is a function word.
    pub fn noun(&self, word: &str) -> Option<&NounRef> {
        if NOT_NOUNS.contains(&word) {
            return None;
        }
        self.nouns
            .get(word)
            .or_else(|| singular(word).and_then(|s| self.nouns.get(s)))
    }

    /// The noun class a phrase of words names: `chopping board` as `board:chopping` or
    /// `chopping:board`, a single word as itself.
    fn noun_phrase(&self, phrase: &[String]) -> Option<&NounRef> {
        match phrase {
            [] => None,
            [w] => self.noun(w),
            _ => {
                let mut reversed: Vec<&str> = phrase.iter().map(String::as_str).collect();
                let forward = reversed.join(":");
                reversed.reverse();
                self.nouns
                    .get(&reversed.join(":"))
                    .or_else(|| self.nouns.get(&forward))
            }
        }
    }

    /// Per word of `words`, the verb and the noun class it names in its context: a two-word
    /// phrasal verb (`pick up`, `turn on`) names its verb on both words; a phrase of two or
    /// three words that names a noun (`chopping board`, `slow cooker`), longest first, names
    /// it on each of its words; any other word names what it names alone.
    pub fn read_words(&self, words: &[String]) -> Vec<(Option<&VerbRef>, Option<&NounRef>)> {
        let n = words.len();
        let mut verbs: Vec<Option<&VerbRef>> = words.iter().map(|w| self.verb(w)).collect();
        let mut phrasal = vec![false; n];
        for i in 1..n {
            if let Some(v) = self.verb(&format!("{}-{}", words[i - 1], words[i])) {
                verbs[i - 1] = Some(v);
                verbs[i] = Some(v);
                phrasal[i - 1] = true;
                phrasal[i] = true;
            }
        }
        // A particle a few words later, before the next verb, as `parse_clause` reads it
        // (`turn tap off`, `put potatoes in cupboard`).
        for i in 0..n {
            if phrasal[i] || verbs[i].is_none() {
                continue;
            }
            for j in i + 1..n.min(i + 5) {
                let particle = PARTICLES.contains(&words[j].as_str());
                if let Some(v) = particle
                    .then(|| self.verb(&format!("{}-{}", words[i], words[j])))
                    .flatten()
                {
                    verbs[i] = Some(v);
                    verbs[j] = Some(v);
                    break;
                }
                if !particle && self.verb(&words[j]).is_some() {
                    break;
                }
            }
        }
        let mut nouns: Vec<Option<&NounRef>> = vec![None; n];
        for (span, noun) in self.noun_spans(words) {
            nouns[span].fill(Some(noun));
        }
        verbs.into_iter().zip(nouns).collect()
    }

    /// Per word of `words`, the step it belongs to as the words alone say it, punctuation
    /// left aside: a step begins at a word that names a verb on its own (not a particle, not
    /// a word of a noun) once the step before has named a verb and a noun. `open the fridge
    /// and take out the milk` -> `[0, 0, 0, 0, 1, 1, 1, 1]`; a frame's verb before the real
    /// one (`go ahead and fill the mug`) starts no step of its own.
    pub fn step_indices(&self, words: &[String]) -> Vec<usize> {
        let read = self.read_words(words);
        let mut out = Vec::with_capacity(words.len());
        let (mut step, mut verb, mut noun) = (0usize, false, false);
        for (word, (_, n)) in words.iter().zip(&read) {
            let starts_verb =
                n.is_none() && !PARTICLES.contains(&word.as_str()) && self.verb(word).is_some();
            if starts_verb && verb && noun {
                step += 1;
                noun = false;
            }
            verb |= starts_verb;
            noun |= n.is_some();
            out.push(step);
        }
        out
    }

    /// The verbs `words` say, in order, once each: a phrasal verb (`pick up`, `turn the tap
    /// off`) at its first word; a verb inside a phrase that names a noun counts too (`close
    /// drawer` is EPIC's noun `drawer:close`, and `peel` a noun of its own), and so does a
    /// verb in another inflection (`continue stirring`), but not a word after an article or a
    /// possessive (`the tap` is no `pat`, `the cutting board` no `cut`), and a verb said again
    /// before a noun is named is a restart, said once (`open um, open the cupboard`). For
    /// counting, not parsing.
    /// `okay so turn on the tap and wash it then turn it off` -> `turn-on, wash, turn-off`.
    pub fn verbs_said(&self, words: &[String]) -> Vec<&VerbRef> {
        let stemmer = Stemmer::create(Algorithm::English);
        let mut said: Vec<&VerbRef> = Vec::new();
        // Whether a noun was named since the last verb: a verb said again before one is a
        // restart (`open um, open the cupboard`), said once.
        let mut noun_since = true;
        let read = self.read_words(words);
        for (i, ((verb, noun), word)) in read.into_iter().zip(words).enumerate() {
            if PARTICLES.contains(&word.as_str()) {
                continue;
            }
            let after_determiner = i > 0 && DETERMINERS.contains(&words[i - 1].as_str());
            // Another inflection of a verb's name (`stirring`).
            let verb = verb
                .or_else(|| self.verb_stems.get(stemmer.stem(word).as_ref()))
                .filter(|_| !after_determiner);
            match verb {
                Some(v) if noun_since || said.last().is_none_or(|last| last.id != v.id) => {
                    said.push(v);
                    noun_since = false;
                }
                Some(_) => {}
                None => noun_since |= noun.is_some(),
            }
        }
        said
    }

    /// The phrases of `words` that name a noun, in order: from each word, the longest phrase
    /// of three, two or one words that names one (`chopping board`, `slow cooker`, `cup`).
    pub fn noun_spans(&self, words: &[String]) -> Vec<(std::ops::Range<usize>, &NounRef)> {
        let n = words.len();
        let mut spans = Vec::new();
        let mut i = 0;
        while i < n {
            match (1..=3.min(n - i))
                .rev()
                .find_map(|k| self.noun_phrase(&words[i..i + k]).map(|noun| (k, noun)))
            {
                Some((k, noun)) => {
                    spans.push((i..i + k, noun));
                    i += k;
                }
                None => i += 1,
            }
        }
        spans
    }

    /// Reads one clause as a step: the first word (or hyphenated phrase) that names a verb,
    /// joined with a later particle where that names a phrasal verb, then the nouns after it,
    /// longest phrases first. `None` when there is no verb or no noun.
    pub fn parse_clause(&self, clause: &[String]) -> Option<Step> {
        let (at, len, mut verb) = clause.iter().enumerate().find_map(|(i, w)| {
            let two = clause.get(i + 1).map(|n| format!("{w}-{n}"));
            two.as_deref()
                .and_then(|t| self.verb(t))
                .map(|v| (i, 2, v))
                .or_else(|| self.verb(w).map(|v| (i, 1, v)))
        })?;
        let start = at + len;
        // A later particle makes a phrasal verb where the instances list one (`turn tap off`
        // -> turn-off, `put potatoes in cupboard` -> put-in, an insert).
        if len == 1 {
            let head = &clause[at];
            for w in &clause[start..] {
                if PARTICLES.contains(&w.as_str())
                    && let Some(v) = self.verb(&format!("{head}-{w}"))
                {
                    verb = v;
                    break;
                }
            }
        }
        let rest = &clause[start..];
        let mut nouns: Vec<NounRef> = Vec::new();
        let mut i = 0;
        while i < rest.len() {
            let found = (1..=3.min(rest.len() - i))
                .rev()
                .find_map(|n| self.noun_phrase(&rest[i..i + n]).map(|noun| (n, noun)));
            match found {
                Some((n, noun)) => {
                    if nouns.last().is_none_or(|last| last.id != noun.id) {
                        nouns.push(noun.clone());
                    }
                    i += n;
                }
                None => i += 1,
            }
        }
        (!nouns.is_empty()).then(|| Step {
            verb: verb.clone(),
            nouns,
        })
    }

    /// The dictionary parser: every clause of a text that reads as a step, in order.
    pub fn parse(&self, text: &str) -> Vec<Step> {
        clauses(text)
            .iter()
            .filter_map(|c| self.parse_clause(c))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::steps::format_class_steps;

    #[test]
    fn narrations_read_as_steps_through_the_instances() {
        let vocab = Vocabulary::epic100();
        let lexicon = Lexicon::new(&vocab);
        let steps =
            lexicon.parse("First, grab a bowl and put it down. Pour some milk into the bowl");
        assert_eq!(
            format_class_steps(&steps),
            "take bowl, pour milk bowl",
            "'put it down' names no object and is not a step"
        );
        assert_eq!(lexicon.verb("grab").unwrap().key, "take");
        assert_eq!(lexicon.noun("bowls").unwrap().key, "bowl");
        assert!(lexicon.noun("the").is_none());
        assert!(lexicon.parse("").is_empty());
    }

    #[test]
    fn steps_are_found_at_verbs_whatever_the_punctuation() {
        let vocab = Vocabulary::epic100();
        let lexicon = Lexicon::new(&vocab);
        let steps = |t: &str| lexicon.step_indices(&words(t));
        assert_eq!(
            steps("open the fridge and take out the milk"),
            [0, 0, 0, 0, 1, 1, 1, 1]
        );
        // Commas neither make nor need a step: a transcriber's fall anywhere.
        assert_eq!(steps("take cup wash cup"), [0, 0, 1, 1]);
        assert_eq!(steps("take cup, wash cup"), steps("take cup wash cup"));
        assert_eq!(steps("right, now grate cheese"), [0, 0, 0, 0]);
        // A particle, a later particle and a second noun stay in their step.
        assert_eq!(steps("turn on tap"), [0, 0, 0]);
        assert_eq!(steps("put potatoes in cupboard"), [0, 0, 0, 0]);
        assert_eq!(steps("pour water from kettle into pan"), [0; 6]);
        // A frame's verb before the step's own starts nothing.
        assert_eq!(steps("go ahead and fill the mug"), [0; 6]);
        assert!(steps("").is_empty());
    }

    #[test]
    fn each_verb_said_counts_once_however_it_is_split() {
        let vocab = Vocabulary::epic100();
        let lexicon = Lexicon::new(&vocab);
        let said = |t: &str| {
            lexicon
                .verbs_said(&words(t))
                .iter()
                .map(|v| v.key.as_str())
                .collect::<Vec<_>>()
                .join(" ")
        };
        assert_eq!(
            said("okay so turn on the tap and wash the celery then turn it off"),
            "turn-on wash turn-off"
        );
        assert_eq!(said("pick up the plate, pick up the plate"), "take take");
        assert_eq!(said("right, now grate cheese"), "grate");
        assert_eq!(
            said("close drawer, peel potato, peel potato"),
            "close peel peel"
        );
        assert_eq!(said("stir food, continue stirring food"), "mix mix");
        // A restart says its verb once; the same verb after a noun is said again.
        assert_eq!(said("open um, open the cupboard"), "open");
        assert_eq!(said("close cereal sorry close cereal"), "close close");
        assert_eq!(said("the cheese"), "");
        // A verb's name after an article or a possessive is a noun.
        assert_eq!(said("put the peel in your bin"), "put");
        assert_eq!(said("wipe the cutting board"), "wash");
    }

    #[test]
    fn phrasal_verbs_and_compound_nouns_use_the_epic_instances() {
        let vocab = Vocabulary::epic100();
        let lexicon = Lexicon::new(&vocab);
        let text = |t: &str| format_class_steps(&lexicon.parse(t));
        assert_eq!(text("turn on tap"), "turn-on tap");
        assert_eq!(text("turn tap off"), "turn-off tap");
        assert_eq!(text("put down plate"), "put plate");
        assert_eq!(text("put pizza onto plate"), "put pizza plate");
        assert_eq!(text("take chopping board"), "take board:chopping");
        assert_eq!(text("put potatoes in cupboard"), "insert potato cupboard");
        assert_eq!(text("take lid off pan"), "remove lid pan");

        // Word by word, in context (the model's lexicon input).
        let read = |t: &str| -> Vec<(Option<String>, Option<String>)> {
            lexicon
                .read_words(&words(t))
                .into_iter()
                .map(|(v, n)| (v.map(|v| v.key.clone()), n.map(|n| n.key.clone())))
                .collect()
        };
        let s = |k: &str| Some(k.to_string());
        assert_eq!(
            read("pick up slow cooker"),
            [
                (s("take"), None),
                (s("take"), None),
                (None, s("cooker:slow")),
                (None, s("cooker:slow"))
            ]
        );
        assert_eq!(
            read("wash chopping board"),
            [
                (s("wash"), None),
                (None, s("board:chopping")),
                (None, s("board:chopping"))
            ]
        );
        assert_eq!(read("cup"), [(None, s("cup"))]);
        assert_eq!(
            read("put potatoes in cupboard"),
            [
                (s("insert"), None),
                (None, s("potato")),
                (s("insert"), None),
                (None, s("cupboard"))
            ]
        );
        // Not past the next verb.
        assert_eq!(read("put cup wash in sink")[0].0, s("put"));
    }
}
