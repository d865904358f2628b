//! Datasets: the clip manifest that training and evaluation read, and its producers
//! (EPIC-KITCHENS-100 annotations, YouCookII annotations, lessons).

mod epic;
mod import;
mod lessons;
mod manifest;
pub mod spoken;
mod youcook;

pub use epic::{
    ClipText, EpicOptions, EpicRow, SousColumns, UnknownClasses, epic_clips, read_epic_rows,
};
pub use import::{
    Annotations, check_rows_within, of_video, segments_from_clips, segments_from_rows,
    segments_of_video,
};
pub use lessons::{LessonSegments, find_lessons, lesson_clips};
pub use manifest::{Clip, DataError, FeaturePaths, read_manifest, write_manifest};
pub use youcook::youcook_clips;
