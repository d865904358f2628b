//! Completion of typed steps (`pour milk bo|`): the word at the cursor is a verb when it is
//! the first of its step (steps are separated by commas), a noun after it. Classes are found
//! by key or by an instance synonym, ranked by how they match (the key starts with the word,
//! an instance does, the key holds it, an instance does) and then by frequency: EPIC-100
//! numbers its classes from the most frequent in its training set down.

use super::{VocabClass, Vocabulary, WordKind};

/// One class offered for the word being typed.
#[derive(Debug, Clone, PartialEq)]
pub struct Completion<'a> {
    pub class: &'a VocabClass,
    /// The synonym the word matched, when not the key.
    pub via: Option<&'a str>,
}

/// How a class matched: lower is better.
fn rank<'a>(class: &'a VocabClass, word: &str) -> Option<(u8, Option<&'a str>)> {
    if class.key.starts_with(word) {
        return Some((0, None));
    }
    if let Some(i) = class.instances.iter().find(|i| i.starts_with(word)) {
        return Some((1, Some(i.as_str())));
    }
    if class.key.contains(word) {
        return Some((2, None));
    }
    class
        .instances
        .iter()
        .find(|i| i.contains(word))
        .map(|i| (3, Some(i.as_str())))
}

/// Whether the word ending at byte `start` of `text` is the first of its step (a verb).
pub fn kind_at(text: &str, start: usize) -> WordKind {
    let before = &text[..start.min(text.len())];
    let step = before.rsplit(',').next().unwrap_or("");
    if step.split_whitespace().next().is_none() {
        WordKind::Verb
    } else {
        WordKind::Noun
    }
}

/// The classes of `kind` for `word` (as typed; any case), best first, at most `max`. An
/// empty word has none.
pub fn complete<'a>(
    vocab: &'a Vocabulary,
    kind: WordKind,
    word: &str,
    max: usize,
) -> Vec<Completion<'a>> {
    let word = word.trim().to_lowercase();
    if word.is_empty() {
        return Vec::new();
    }
    let mut found: Vec<(u8, u32, Completion<'a>)> = vocab
        .classes(kind)
        .classes()
        .iter()
        .filter_map(|class| {
            rank(class, &word).map(|(r, via)| (r, class.id, Completion { class, via }))
        })
        .collect();
    found.sort_by_key(|&(r, id, _)| (r, id));
    found.into_iter().take(max).map(|(_, _, c)| c).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(found: &[Completion]) -> Vec<String> {
        found.iter().map(|c| c.class.key.clone()).collect()
    }

    #[test]
    fn the_first_word_of_a_step_is_a_verb_the_rest_are_nouns() {
        assert_eq!(kind_at("po", 0), WordKind::Verb);
        assert_eq!(kind_at("pour mi", 5), WordKind::Noun);
        assert_eq!(kind_at("pour milk bowl, pu", 16), WordKind::Verb);
        assert_eq!(kind_at("pour milk bowl,pu", 15), WordKind::Verb);
        assert_eq!(kind_at("take bowl,  put bo", 16), WordKind::Noun);
    }

    #[test]
    fn keys_that_start_with_the_word_come_first_then_synonyms_then_the_rest_by_frequency() {
        let vocab = Vocabulary::epic100();
        let verbs = complete(&vocab, WordKind::Verb, "p", 5);
        // put (1) and pour (9) start with p; EPIC lists put as the more frequent.
        assert_eq!(keys(&verbs)[..2], ["put", "pour"]);
        assert!(verbs.iter().all(|c| c.class.key.starts_with('p')));
        // "pick" is an instance of take: a synonym match comes after the keys.
        let pick = complete(&vocab, WordKind::Verb, "pick", 10);
        let take = pick.iter().find(|c| c.class.key == "take").unwrap();
        assert_eq!(
            take.via,
            Some("pick"),
            "the first synonym that starts with the word"
        );
        assert!(
            pick.iter()
                .position(|c| c.class.key == "take")
                .is_some_and(|i| pick[..i].iter().all(|c| c.class.key.starts_with("pick"))),
            "{:?}",
            keys(&pick)
        );
        let milk = complete(&vocab, WordKind::Noun, "MIL", 3);
        assert_eq!(keys(&milk)[0], "milk");
        assert!(complete(&vocab, WordKind::Noun, "", 3).is_empty());
        assert!(complete(&vocab, WordKind::Noun, "zzzq", 3).is_empty());
        assert_eq!(complete(&vocab, WordKind::Noun, "a", 4).len(), 4);
    }
}
