//! Media: subtitles, video and audio decoding, and recording from a microphone.

pub mod record;
pub mod subtitles;
pub mod video;

pub use video::{AudioInfo, Frame, MediaError, Probe, VideoReader, audio, frame_at, probe};
