//! Feature extraction (offline, deterministic): visual, audio and text sequences per video,
//! at a fixed rate, written as `.npy` matrices with a `features.json` manifest. See
//! docs/features.md for the extractors and the layout.

pub mod audio;
pub mod batch;
pub mod clip;
mod extract;
mod folder;
mod manifest;
pub mod minilm;
pub mod npy;
pub mod text;
pub mod visual;
pub mod whisper;

pub use extract::{Extractor, FeatureError, StreamFeatures, VideoFeatures, segment_rows};
pub use folder::{SegmentSpec, segment_features, write_folder};
pub use manifest::{
    FEATURES_FORMAT, LoadedFeatures, MANIFEST_FILE, Manifest, SegmentEntry, StreamEntry, TextEntry,
};

/// The default feature rate: one visual and one audio row per half second.
pub const DEFAULT_RATE_HZ: f64 = 2.0;
