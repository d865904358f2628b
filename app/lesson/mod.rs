//! Lesson files (`sous.lesson/2`, and `/1`): a video with its segments and their steps.
//!
//! The format is documented in docs/lesson-format.md.

pub mod export;
mod format;
pub mod new;
pub mod trust;

pub use format::{
    Alternative, Fingerprint, LESSON_FILE, LESSON_FORMAT, Lesson, LessonError, LoadedLesson,
    MAX_ALTERNATIVES, Metadata, Provenance, Segment, StepEntry, resolve_lesson_path,
    segments_from_cues,
};
