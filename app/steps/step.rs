//! Action steps: one verb class and its noun classes, written `take bowl, pour milk bowl`.

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::vocabulary::{UnknownWord, Vocabulary};

/// A verb class in a step.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct VerbRef {
    pub id: u32,
    pub key: String,
}

/// A noun class in a step, with the instance name it was written as when that differs from
/// the class key (`juice:orange` is class `juice`, instance `juice:orange`), so that a scene
/// can tell two objects of one class apart.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct NounRef {
    pub id: u32,
    pub key: String,
    pub instance: Option<String>,
}

impl NounRef {
    /// The instance name if there is one, else the class key.
    pub fn name(&self) -> &str {
        self.instance.as_deref().unwrap_or(&self.key)
    }
}

/// One action step.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Step {
    pub verb: VerbRef,
    pub nouns: Vec<NounRef>,
}

/// Why a step or a sequence of steps could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("step {index} is empty")]
    Empty { index: usize },
    #[error("step {index} '{text}' has a verb but no noun")]
    NoNoun { index: usize, text: String },
    #[error("step {index} '{text}': {source}")]
    Unknown {
        index: usize,
        text: String,
        #[source]
        source: UnknownWord,
    },
}

impl Step {
    /// Parses one step, `pour milk bowl`, resolving synonyms to their classes.
    pub fn parse(text: &str, vocab: &Vocabulary) -> Result<Self, StepError> {
        Self::parse_at(text, 1, vocab)
    }

    fn parse_at(text: &str, index: usize, vocab: &Vocabulary) -> Result<Self, StepError> {
        let mut words = text.split_whitespace();
        let Some(verb_word) = words.next() else {
            return Err(StepError::Empty { index });
        };
        let unknown = |source| StepError::Unknown {
            index,
            text: text.trim().to_string(),
            source,
        };
        let verb = vocab.verb(verb_word).map_err(unknown)?;
        let nouns = words
            .map(|w| resolve_noun(w, vocab).map_err(unknown))
            .collect::<Result<Vec<_>, _>>()?;
        if nouns.is_empty() {
            return Err(StepError::NoNoun {
                index,
                text: text.trim().to_string(),
            });
        }
        Ok(Step {
            verb: VerbRef {
                id: verb.id,
                key: verb.key.clone(),
            },
            nouns,
        })
    }

    /// The step with class keys only: `pour juice glass` for `pour juice:orange glass`.
    pub fn class_text(&self) -> String {
        let mut out = self.verb.key.clone();
        for noun in &self.nouns {
            out.push(' ');
            out.push_str(&noun.key);
        }
        out
    }
}

/// Resolves a noun as written: a key, a synonym, or `class:qualifier` where the class part
/// resolves (`juice:orange` -> juice). The written form is kept when it is not the key.
fn resolve_noun(word: &str, vocab: &Vocabulary) -> Result<NounRef, UnknownWord> {
    let lower = word.to_lowercase();
    let class = match vocab.noun(&lower) {
        Ok(class) => class,
        Err(err) => match lower.split_once(':') {
            Some((head, _)) if !head.is_empty() => vocab.noun(head).map_err(|_| err)?,
            _ => return Err(err),
        },
    };
    Ok(NounRef {
        id: class.id,
        key: class.key.clone(),
        instance: (class.key != lower).then_some(lower),
    })
}

impl fmt::Display for Step {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.verb.key)?;
        for noun in &self.nouns {
            write!(f, " {}", noun.name())?;
        }
        Ok(())
    }
}

/// Parses `take bowl, pour milk bowl`; an empty or blank text is no steps.
pub fn parse_steps(text: &str, vocab: &Vocabulary) -> Result<Vec<Step>, StepError> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    text.split(',')
        .enumerate()
        .map(|(i, part)| Step::parse_at(part, i + 1, vocab))
        .collect()
}

/// Writes steps as `take bowl, pour milk bowl`.
pub fn format_steps(steps: &[Step]) -> String {
    steps
        .iter()
        .map(Step::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Writes steps with class keys only, the form the metrics and the model use.
pub fn format_class_steps(steps: &[Step]) -> String {
    steps
        .iter()
        .map(Step::class_text)
        .collect::<Vec<_>>()
        .join(", ")
}

/// A step as text in stored files; checked against a vocabulary when a lesson is loaded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StepText(pub String);

impl Serialize for StepText {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.0)
    }
}

impl<'de> Deserialize<'de> for StepText {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d).map(StepText)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_formats_sequences() {
        let v = Vocabulary::epic100();
        let text = "turn-on tap, take celery, wash celery, turn-off tap, pour celery pan";
        let steps = parse_steps(text, &v).unwrap();
        assert_eq!(steps.len(), 5);
        assert_eq!(format_steps(&steps), text);
        assert_eq!(steps[4].nouns.len(), 2);
        assert_eq!(parse_steps("  ", &v).unwrap(), vec![]);
    }

    #[test]
    fn synonyms_become_classes_and_instances_are_kept() {
        let v = Vocabulary::epic100();
        let steps = parse_steps("pick-up Juice:Orange, pour juice:apple glass", &v).unwrap();
        assert_eq!(steps[0].verb.key, "take");
        assert_eq!(steps[0].nouns[0].key, "juice");
        assert_eq!(steps[0].nouns[0].instance.as_deref(), Some("juice:orange"));
        assert_eq!(
            format_steps(&steps),
            "take juice:orange, pour juice:apple glass"
        );
        assert_eq!(format_class_steps(&steps), "take juice, pour juice glass");
        // A qualifier on a known class is kept even when the instance is not listed.
        let step = Step::parse("take bowl:blue", &v).unwrap();
        assert_eq!(step.nouns[0].key, "bowl");
        assert_eq!(step.to_string(), "take bowl:blue");
        // A synonym is kept as the instance it was written as.
        assert_eq!(
            Step::parse("take saucer", &v).unwrap().nouns[0].key,
            "plate"
        );
    }

    #[test]
    fn bad_steps_say_which_and_why() {
        let v = Vocabulary::epic100();
        let err = parse_steps("take bowl,, pour milk bowl", &v).unwrap_err();
        assert_eq!(err, StepError::Empty { index: 2 });
        let err = parse_steps("take bowl, pour", &v).unwrap_err();
        assert!(matches!(err, StepError::NoNoun { index: 2, .. }), "{err}");
        let err = parse_steps("take bowel", &v).unwrap_err().to_string();
        assert!(
            err.contains("unknown noun") && err.contains("bowl"),
            "{err}"
        );
        let err = parse_steps("grabb bowl", &v).unwrap_err().to_string();
        assert!(
            err.contains("unknown verb") && err.contains("grab"),
            "{err}"
        );
    }
}
