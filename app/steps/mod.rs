//! Vocabulary (EPIC-KITCHENS-100 verb and noun classes) and action steps.

pub mod complete;
pub mod narration;
pub mod py_literal;
mod step;
mod vocabulary;

pub use narration::Lexicon;
pub use step::{
    NounRef, Step, StepError, StepText, VerbRef, format_class_steps, format_steps, parse_steps,
};
pub use vocabulary::{
    ClassList, EPIC_DIR_ENV, EPIC_NOUN_FILE, EPIC_VERB_FILE, MatchVia, UnknownWord, VocabClass,
    VocabError, VocabSource, Vocabulary, WordKind, WordMatch,
};
