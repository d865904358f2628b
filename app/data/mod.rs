//! Datasets: the clip manifest that training and evaluation read, and its producers
//! (EPIC-KITCHENS-100 annotations, YouCookII annotations, lessons).

mod epic;
mod lessons;
mod manifest;
mod youcook;

pub use epic::{EpicOptions, epic_clips};
pub use lessons::{LessonSegments, find_lessons, lesson_clips};
pub use manifest::{Clip, DataError, FeaturePaths, read_manifest, write_manifest};
pub use youcook::youcook_clips;
