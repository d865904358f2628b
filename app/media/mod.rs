//! Media: subtitles, and video and audio decoding.

pub mod subtitles;
pub mod video;

pub use video::{AudioInfo, Frame, MediaError, Probe, VideoReader, audio, frame_at, probe};
