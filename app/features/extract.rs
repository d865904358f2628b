//! Whole-video extraction: frames and audio decoded once, rows at the feature rate.

use std::ops::Range;
use std::path::{Path, PathBuf};

use super::audio::{self, Fbank};
use super::clip::{ClipError, ClipImageEncoder};
use super::npy::{self, Matrix, NpyError};
use super::text::{TextEmbedder, TextError};
use super::visual;
use crate::fsutil::FileError;
use crate::media::{self, MediaError};

/// Why features could not be extracted or loaded.
#[derive(Debug, thiserror::Error)]
pub enum FeatureError {
    #[error(transparent)]
    Media(#[from] MediaError),
    #[error(transparent)]
    Npy(#[from] NpyError),
    #[error(transparent)]
    Clip(#[from] ClipError),
    #[error(transparent)]
    Text(#[from] TextError),
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

/// One stream's rows and where they came from.
#[derive(Debug, Clone)]
pub struct StreamFeatures {
    pub matrix: Matrix,
    pub extractor: String,
    /// Rows per second of the source.
    pub rate_hz: f64,
    /// Anything the user should know (e.g. that a silent track stands in for missing audio).
    pub note: Option<String>,
}

/// The visual and audio features of a whole video (or audio file).
#[derive(Debug, Clone)]
pub struct VideoFeatures {
    pub duration_secs: f64,
    /// `None` for an audio file.
    pub visual: Option<StreamFeatures>,
    pub audio: StreamFeatures,
}

/// The rows of a segment in a feature matrix of a whole video, as BMT cuts them
/// (`crop_a_segment`): the rows in proportion to the segment's place in the video, and at
/// least one row.
pub fn segment_rows(
    rows: usize,
    duration_secs: f64,
    start_secs: f64,
    end_secs: f64,
) -> Range<usize> {
    if rows == 0 || duration_secs <= 0.0 {
        return 0..0;
    }
    let at = |t: f64| ((rows as f64 * (t / duration_secs)).floor().max(0.0) as usize).min(rows);
    let (mut start, mut end) = (at(start_secs), at(end_secs));
    if end < start {
        end = start;
    }
    if start == end {
        if start == rows {
            start -= 1;
        } else {
            end += 1;
        }
    }
    start..end
}

/// Extracts features with fixed settings; reusable across videos.
pub struct Extractor {
    /// Rows per second of the visual and audio streams.
    pub rate_hz: f64,
    pub text: TextEmbedder,
    pub clip: Option<ClipImageEncoder>,
    /// Precomputed per-video matrices used instead of the built-in extractors.
    pub visual_npy: Option<PathBuf>,
    pub audio_npy: Option<PathBuf>,
    fbank: Fbank,
}

/// How many CLIP images are embedded at once.
const CLIP_BATCH: usize = 16;

impl Extractor {
    pub fn new(rate_hz: f64, text: TextEmbedder) -> Self {
        Self {
            rate_hz,
            text,
            clip: None,
            visual_npy: None,
            audio_npy: None,
            fbank: Fbank::new(),
        }
    }

    fn step_secs(&self) -> f64 {
        1.0 / self.rate_hz
    }

    fn steps(&self, duration_secs: f64) -> usize {
        ((duration_secs * self.rate_hz - 1e-9).ceil() as usize).max(1)
    }

    /// Features of a video file: visual and audio rows for every step of its duration.
    pub fn video(&self, path: &Path) -> Result<VideoFeatures, FeatureError> {
        let probe = media::probe(path)?;
        let mut duration_secs = probe.duration_secs;
        if duration_secs <= 0.0 && probe.fps > 0.0 {
            duration_secs = probe.frames as f64 / probe.fps;
        }
        if duration_secs <= 0.0 || !duration_secs.is_finite() {
            return Err(FeatureError::Invalid {
                path: path.to_path_buf(),
                message: "the video's duration is unknown (an empty or damaged file?)".into(),
            });
        }
        let steps = self.steps(duration_secs);
        let (visual, audio) = rayon::join(
            || self.visual(path, duration_secs, steps),
            || self.audio(path, duration_secs, steps, probe.audio.is_some()),
        );
        Ok(VideoFeatures {
            duration_secs,
            visual: Some(visual?),
            audio: audio?,
        })
    }

    /// Features of an audio-only file (a teacher's spoken instruction): no visual stream.
    pub fn audio_file(&self, path: &Path) -> Result<VideoFeatures, FeatureError> {
        let samples = media::audio(path, audio::SAMPLE_RATE, 1)?;
        let duration_secs = samples.len() as f64 / f64::from(audio::SAMPLE_RATE);
        if samples.is_empty() {
            return Err(FeatureError::Invalid {
                path: path.to_path_buf(),
                message: "the audio track is empty".into(),
            });
        }
        let steps = self.steps(duration_secs);
        let audio = match &self.audio_npy {
            Some(npy_path) => precomputed(npy_path, duration_secs)?,
            None => StreamFeatures {
                matrix: audio::pooled_features(&self.fbank, &samples, self.step_secs(), steps),
                extractor: audio::AUDIO_EXTRACTOR.into(),
                rate_hz: self.rate_hz,
                note: None,
            },
        };
        Ok(VideoFeatures {
            duration_secs,
            visual: None,
            audio,
        })
    }

    fn visual(
        &self,
        path: &Path,
        duration_secs: f64,
        steps: usize,
    ) -> Result<StreamFeatures, FeatureError> {
        if let Some(npy_path) = &self.visual_npy {
            return precomputed(npy_path, duration_secs);
        }
        let step_secs = self.step_secs();
        let times: Vec<f64> = (0..steps)
            .flat_map(|k| visual::sample_times(k, step_secs))
            .collect();
        let mut sizes = vec![Some((visual::DESCRIPTOR_WIDTH, visual::DESCRIPTOR_HEIGHT))];
        if self.clip.is_some() {
            sizes.push(None);
        }
        let mut reader = media::VideoReader::open(path)?;
        let mut accumulator = visual::StepAccumulator::default();
        let mut rows = Vec::with_capacity(steps);
        let mut clip_rows = Vec::new();
        let mut clip_batch = Vec::new();
        // The CLIP frame of a step is its middle sample.
        let clip_sample = visual::SAMPLES_PER_STEP / 2;
        reader.sample::<FeatureError>(&times, &sizes, |i, mut images| {
            let j = i % visual::SAMPLES_PER_STEP;
            if let Some(clip) = &self.clip
                && j == clip_sample
            {
                clip_batch.push(images.remove(1));
                if clip_batch.len() == CLIP_BATCH {
                    clip_rows.extend(clip.embed(&clip_batch)?);
                    clip_batch.clear();
                }
            }
            accumulator.add(visual::describe(&images[0]));
            if j + 1 == visual::SAMPLES_PER_STEP {
                rows.push(accumulator.finish_step());
            }
            Ok(())
        })?;
        let mut matrix = Matrix::from_rows(&rows, visual::VISUAL_DIM);
        let mut extractor = visual::VISUAL_EXTRACTOR.to_string();
        if let Some(clip) = &self.clip {
            clip_rows.extend(clip.embed(&clip_batch)?);
            let clip_matrix = Matrix::from_rows(&clip_rows, clip.dim());
            matrix = Matrix::hstack(&[&matrix, &clip_matrix]);
            extractor = format!("{extractor} + {}", clip.id);
        }
        Ok(StreamFeatures {
            matrix,
            extractor,
            rate_hz: self.rate_hz,
            note: None,
        })
    }

    fn audio(
        &self,
        path: &Path,
        duration_secs: f64,
        steps: usize,
        has_audio: bool,
    ) -> Result<StreamFeatures, FeatureError> {
        if let Some(npy_path) = &self.audio_npy {
            return precomputed(npy_path, duration_secs);
        }
        let (samples, note) = if has_audio {
            (media::audio(path, audio::SAMPLE_RATE, 1)?, None)
        } else {
            tracing::warn!(
                "{}: no audio stream; its audio features are silence",
                path.display()
            );
            (
                Vec::new(),
                Some("the video has no audio stream: these rows are silence".to_string()),
            )
        };
        Ok(StreamFeatures {
            matrix: audio::pooled_features(&self.fbank, &samples, self.step_secs(), steps),
            extractor: audio::AUDIO_EXTRACTOR.into(),
            rate_hz: self.rate_hz,
            note,
        })
    }
}

/// A user's precomputed per-video matrix; its rate is its row count over the duration.
fn precomputed(path: &Path, duration_secs: f64) -> Result<StreamFeatures, FeatureError> {
    let matrix = npy::read_matrix(path)?;
    if matrix.rows == 0 || matrix.cols == 0 {
        return Err(FeatureError::Invalid {
            path: path.to_path_buf(),
            message: format!("is empty (shape {} x {})", matrix.rows, matrix.cols),
        });
    }
    Ok(StreamFeatures {
        rate_hz: matrix.rows as f64 / duration_secs,
        extractor: format!(
            "precomputed ({})",
            path.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        ),
        matrix,
        note: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_are_cut_as_bmt_cuts_them() {
        assert_eq!(segment_rows(20, 10.0, 2.0, 4.0), 4..8);
        // A segment shorter than a row still gets one; one at the very end gets the last.
        assert_eq!(segment_rows(20, 10.0, 3.01, 3.02), 6..7);
        assert_eq!(segment_rows(20, 10.0, 10.0, 10.0), 19..20);
        // Past the end is clamped.
        assert_eq!(segment_rows(20, 10.0, 8.0, 12.0), 16..20);
        assert_eq!(segment_rows(0, 10.0, 1.0, 2.0), 0..0);
    }
}
