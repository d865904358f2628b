//! The model's token vocabularies: actions (specials, then the verb classes, then the noun
//! classes of the step vocabulary: 402 tokens for EPIC-100), and word vocabularies for
//! captions and subtitles built from training text.

use std::collections::{BTreeMap, HashMap};

use serde::{Deserialize, Serialize};

use crate::features::text::tokenize;
use crate::steps::{Lexicon, Step, Vocabulary, format_class_steps, parse_steps};

pub const UNK: u32 = 0;
pub const PAD: u32 = 1;
pub const BOS: u32 = 2;
pub const EOS: u32 = 3;
pub const SEP: u32 = 4;
pub const SPECIALS: [&str; 5] = ["<unk>", "<blank>", "<s>", "</s>", "<sep>"];

/// What an action token stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionToken {
    Special(u32),
    Verb(usize),
    Noun(usize),
}

/// Action tokens: `<unk> <blank> <s> </s> <sep>`, the verb keys, the noun keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionVocab {
    pub verbs: Vec<String>,
    pub nouns: Vec<String>,
}

impl ActionVocab {
    pub fn from_vocabulary(vocab: &Vocabulary) -> Self {
        Self {
            verbs: vocab
                .verbs()
                .classes()
                .iter()
                .map(|c| c.key.clone())
                .collect(),
            nouns: vocab
                .nouns()
                .classes()
                .iter()
                .map(|c| c.key.clone())
                .collect(),
        }
    }

    pub fn len(&self) -> usize {
        SPECIALS.len() + self.verbs.len() + self.nouns.len()
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    pub fn verb_token(&self, i: usize) -> u32 {
        (SPECIALS.len() + i) as u32
    }

    pub fn noun_token(&self, i: usize) -> u32 {
        (SPECIALS.len() + self.verbs.len() + i) as u32
    }

    pub fn kind(&self, token: u32) -> ActionToken {
        let t = token as usize;
        if t < SPECIALS.len() {
            ActionToken::Special(token)
        } else if t < SPECIALS.len() + self.verbs.len() {
            ActionToken::Verb(t - SPECIALS.len())
        } else {
            ActionToken::Noun(t - SPECIALS.len() - self.verbs.len())
        }
    }

    /// The position of each verb key and of each noun key.
    /// The tokens of steps given as (verb key, noun keys), `<sep>` between steps and no
    /// `</s>`; a key this vocabulary lacks is `<unk>`.
    fn key_tokens<'a>(&self, steps: impl Iterator<Item = (&'a str, Vec<&'a str>)>) -> Vec<u32> {
        fn index(keys: &[String]) -> HashMap<&str, usize> {
            keys.iter()
                .enumerate()
                .map(|(i, k)| (k.as_str(), i))
                .collect()
        }
        let (verbs, nouns) = (index(&self.verbs), index(&self.nouns));
        let mut out = Vec::new();
        for (i, (verb, step_nouns)) in steps.enumerate() {
            if i > 0 {
                out.push(SEP);
            }
            out.push(verbs.get(verb).map_or(UNK, |&v| self.verb_token(v)));
            for noun in step_nouns {
                out.push(nouns.get(noun).map_or(UNK, |&n| self.noun_token(n)));
            }
        }
        out
    }

    /// `take plate, put plate` -> `take plate <sep> put plate </s>` (class keys; the
    /// steps must be checked against the same vocabulary first).
    pub fn encode(&self, steps: &[Step]) -> Vec<u32> {
        let mut out = self.key_tokens(steps.iter().map(|s| {
            (
                s.verb.key.as_str(),
                s.nouns.iter().map(|n| n.key.as_str()).collect(),
            )
        }));
        out.push(EOS);
        out
    }

    /// The tokens of action text in this vocabulary's class keys (as [`ActionVocab::decode`]
    /// writes it), `<sep>` between steps and no `</s>`; a word that is no key is `<unk>`.
    pub fn tokens_of(&self, text: &str) -> Vec<u32> {
        self.key_tokens(text.split(',').filter_map(|step| {
            let mut words = step.split_whitespace();
            Some((words.next()?, words.collect()))
        }))
    }

    /// Parses action text against the step vocabulary and encodes it.
    pub fn encode_text(&self, text: &str, vocab: &Vocabulary) -> Result<Vec<u32>, String> {
        let steps = parse_steps(text, vocab).map_err(|e| e.to_string())?;
        Ok(self.encode(&steps))
    }

    /// Tokens (up to `</s>`) back to `verb noun, verb noun` text; malformed parts are dropped.
    pub fn decode(&self, tokens: &[u32]) -> String {
        let mut steps: Vec<Vec<&str>> = vec![Vec::new()];
        for &t in tokens {
            match self.kind(t) {
                ActionToken::Special(EOS) => break,
                ActionToken::Special(SEP) => steps.push(Vec::new()),
                ActionToken::Special(_) => {}
                ActionToken::Verb(v) => {
                    let current = steps.last_mut().expect("one step at least");
                    if current.is_empty() {
                        current.push(&self.verbs[v]);
                    }
                }
                ActionToken::Noun(n) => {
                    let current = steps.last_mut().expect("one step at least");
                    if !current.is_empty() {
                        current.push(&self.nouns[n]);
                    }
                }
            }
        }
        steps
            .into_iter()
            .filter(|s| s.len() >= 2)
            .map(|s| s.join(" "))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Normalises action text to class keys (`pick-up cup` -> `take cup`).
    pub fn normalise(text: &str, vocab: &Vocabulary) -> Result<String, String> {
        parse_steps(text, vocab)
            .map(|s| format_class_steps(&s))
            .map_err(|e| e.to_string())
    }
}

/// The action tokens of the classes subtitle words name, through a step vocabulary's
/// instance lists (the model's lexicon input, `ModelConfig::text_lexicon`). It is built from
/// the vocabulary in use, not stored with a checkpoint.
#[derive(Debug, Clone)]
pub struct TokenLexicon {
    lexicon: Lexicon,
    verbs: HashMap<String, u32>,
    nouns: HashMap<String, u32>,
}

impl TokenLexicon {
    /// The step vocabulary's reading of free text (the dictionary parser).
    pub fn parser(&self) -> &Lexicon {
        &self.lexicon
    }

    pub fn new(vocab: &Vocabulary, actions: &ActionVocab) -> Self {
        let verbs = (actions.verbs.iter().enumerate())
            .map(|(i, k)| (k.clone(), actions.verb_token(i)))
            .collect();
        let nouns = (actions.nouns.iter().enumerate())
            .map(|(i, k)| (k.clone(), actions.noun_token(i)))
            .collect();
        Self {
            lexicon: Lexicon::new(vocab),
            verbs,
            nouns,
        }
    }

    /// Per subtitle word (as `WordVocab::encode` splits the text), the step it belongs to as
    /// the words say it, punctuation left aside (`Lexicon::step_indices`).
    pub fn step_indices(&self, text: &str) -> Vec<usize> {
        self.lexicon.step_indices(&tokenize(text))
    }

    /// Per subtitle word (as `WordVocab::encode` splits the text), the verb and the noun
    /// token it names in its context (`Lexicon::read_words`: `pick up`, `slow cooker`),
    /// `PAD` for none.
    pub fn encode(&self, text: &str) -> Vec<[u32; 2]> {
        self.lexicon
            .read_words(&tokenize(text))
            .into_iter()
            .map(|(verb, noun)| {
                let verb = verb.and_then(|v| self.verbs.get(&v.key));
                let noun = noun.and_then(|n| self.nouns.get(&n.key));
                [verb.copied().unwrap_or(PAD), noun.copied().unwrap_or(PAD)]
            })
            .collect()
    }
}

/// A word vocabulary (captions or subtitles): the specials, then the most frequent training
/// words (ties in alphabetical order), up to a size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WordVocab {
    pub words: Vec<String>,
    #[serde(skip)]
    index: HashMap<String, u32>,
}

impl WordVocab {
    pub fn build<'a>(texts: impl IntoIterator<Item = &'a str>, max_size: usize) -> Self {
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        for text in texts {
            for word in tokenize(text) {
                *counts.entry(word).or_insert(0) += 1;
            }
        }
        let mut by_count: Vec<(String, usize)> = counts.into_iter().collect();
        by_count.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        let mut words: Vec<String> = SPECIALS.iter().map(|s| s.to_string()).collect();
        words.extend(
            by_count
                .into_iter()
                .map(|(w, _)| w)
                .filter(|w| !SPECIALS.contains(&w.as_str()))
                .take(max_size.saturating_sub(SPECIALS.len())),
        );
        Self::from_words(words)
    }

    pub fn from_words(words: Vec<String>) -> Self {
        let index = words
            .iter()
            .enumerate()
            .map(|(i, w)| (w.clone(), i as u32))
            .collect();
        Self { words, index }
    }

    /// Rebuilds the index after deserialising.
    pub fn reindex(self) -> Self {
        Self::from_words(self.words)
    }

    pub fn len(&self) -> usize {
        self.words.len()
    }

    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    /// Words to ids (unknown words are `<unk>`), ending with `</s>` when `eos`.
    pub fn encode(&self, text: &str, eos: bool) -> Vec<u32> {
        self.encode_words(&tokenize(text), eos)
    }

    /// [`Self::encode`] of words already cut by `tokenize`.
    pub fn encode_words(&self, words: &[String], eos: bool) -> Vec<u32> {
        let mut out: Vec<u32> = words
            .iter()
            .map(|w| self.index.get(w).copied().unwrap_or(UNK))
            .collect();
        if eos {
            out.push(EOS);
        }
        out
    }

    /// Ids (up to `</s>`) to text, specials dropped.
    pub fn decode(&self, tokens: &[u32]) -> String {
        tokens
            .iter()
            .take_while(|&&t| t != EOS)
            .filter(|&&t| t as usize >= SPECIALS.len())
            .filter_map(|&t| self.words.get(t as usize).map(String::as_str))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actions_round_trip_through_tokens() {
        let vocab = Vocabulary::epic100();
        let actions = ActionVocab::from_vocabulary(&vocab);
        let tokens = actions
            .encode_text("take cup, pour milk cup", &vocab)
            .unwrap();
        assert_eq!(tokens.len(), 7);
        assert_eq!(tokens[2], SEP);
        assert_eq!(*tokens.last().unwrap(), EOS);
        assert_eq!(actions.decode(&tokens), "take cup, pour milk cup");
        // A verb without a noun is dropped, as is anything after </s>.
        let take = tokens[0];
        assert_eq!(
            actions.decode(&[take, SEP, tokens[0], tokens[1], EOS, take]),
            "take cup"
        );
    }

    #[test]
    fn subtitle_words_name_classes_through_the_instances() {
        let vocab = Vocabulary::epic100();
        let actions = ActionVocab::from_vocabulary(&vocab);
        let lexicon = TokenLexicon::new(&vocab, &actions);
        let take = actions.verb_token(actions.verbs.iter().position(|v| v == "take").unwrap());
        let bowl = actions.noun_token(actions.nouns.iter().position(|n| n == "bowl").unwrap());
        assert_eq!(
            lexicon.encode("Grab the bowls"),
            [[take, PAD], [PAD, PAD], [PAD, bowl]]
        );
        assert_eq!(
            lexicon.encode("grab the bowls").len(),
            tokenize("grab the bowls").len()
        );
    }

    #[test]
    fn word_vocabularies_keep_the_most_frequent_words() {
        let v = WordVocab::build(["pour the milk", "pour the tea", "the end"], 7);
        assert_eq!(v.words[5..], ["the", "pour"]);
        assert_eq!(v.encode("pour milk", true), [6, UNK, EOS]);
        assert_eq!(v.decode(&[5, 6, EOS, 5]), "the pour");
    }
}
