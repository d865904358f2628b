//! Media: subtitles, and video and audio decoding.

pub mod subtitles;
pub mod video;
