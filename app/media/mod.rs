//! Media: subtitles now; video and audio decoding join here.

pub mod subtitles;
