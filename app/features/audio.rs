//! Audio features: Kaldi-compatible log-mel filterbanks as the Audio Spectrogram Transformer
//! (AST) computes them (`torchaudio.compliance.kaldi.fbank` with 128 mel bins, a 25 ms Hanning
//! window every 10 ms, no dither, the clip's mean removed first), normalised with AST's
//! AudioSet mean and deviation, then pooled per feature step (mean and standard deviation).

use std::sync::Arc;

use realfft::{RealFftPlanner, RealToComplex};

use super::npy::Matrix;

/// The sample rate features are computed at (AST's).
pub const SAMPLE_RATE: u32 = 16_000;
/// Mel bins per frame.
pub const MEL_BINS: usize = 128;
/// 25 ms at 16 kHz.
pub const FRAME_LENGTH: usize = 400;
/// 10 ms at 16 kHz.
pub const FRAME_SHIFT: usize = 160;
const FFT_SIZE: usize = 512;
const PREEMPHASIS: f32 = 0.97;
const LOW_FREQ_HZ: f32 = 20.0;
/// AST's AudioSet statistics of the filterbank values.
pub const AST_MEAN: f32 = -4.267_739_3;
pub const AST_STD: f32 = 4.568_997_4;
/// The width of a pooled audio feature row: the mean, then the deviation, of each bin.
pub const AUDIO_DIM: usize = 2 * MEL_BINS;
/// What features.json calls this extractor.
pub const AUDIO_EXTRACTOR: &str =
    "sous-fbank/1 (kaldi fbank 128, 25 ms / 10 ms, AST norm; mean+std per step)";

/// A filterbank computer (window, mel weights and FFT plan made once).
pub struct Fbank {
    window: Vec<f32>,
    /// Per mel bin: the first FFT bin it weights, and the weights from there.
    banks: Vec<(usize, Vec<f32>)>,
    fft: Arc<dyn RealToComplex<f32>>,
}

/// Log-mel frames, `bins` values each, frame after frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    pub bins: usize,
    pub values: Vec<f32>,
}

impl Frames {
    pub fn len(&self) -> usize {
        self.values.len() / self.bins.max(1)
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Frame `i`.
    pub fn frame(&self, i: usize) -> &[f32] {
        &self.values[i * self.bins..(i + 1) * self.bins]
    }
}

impl Default for Fbank {
    fn default() -> Self {
        Self::new()
    }
}

fn mel(hz: f32) -> f32 {
    1127.0 * (1.0 + hz / 700.0).ln()
}

impl Fbank {
    /// AST's filterbank: [`MEL_BINS`] bins.
    pub fn new() -> Self {
        Self::with_bins(MEL_BINS)
    }

    /// A filterbank with `bins` mel bins (at least 1).
    pub fn with_bins(bins: usize) -> Self {
        let bins = bins.max(1);
        let n = FRAME_LENGTH;
        let window = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos())
            .map(|w| w as f32)
            .collect();
        // Kaldi's triangular filters, equally spaced on its mel scale from 20 Hz to Nyquist;
        // the Nyquist bin itself gets no weight.
        let fft_bins = FFT_SIZE / 2;
        let bin_hz = SAMPLE_RATE as f32 / FFT_SIZE as f32;
        let (mel_low, mel_high) = (mel(LOW_FREQ_HZ), mel(SAMPLE_RATE as f32 / 2.0));
        let delta = (mel_high - mel_low) / (bins + 1) as f32;
        let banks = (0..bins)
            .map(|b| {
                let left = mel_low + b as f32 * delta;
                let centre = left + delta;
                let right = centre + delta;
                let weights: Vec<(usize, f32)> = (0..fft_bins)
                    .filter_map(|i| {
                        let m = mel(bin_hz * i as f32);
                        (m > left && m < right).then(|| {
                            let w = if m <= centre {
                                (m - left) / (centre - left)
                            } else {
                                (right - m) / (right - centre)
                            };
                            (i, w)
                        })
                    })
                    .collect();
                let first = weights.first().map_or(0, |w| w.0);
                (first, weights.into_iter().map(|w| w.1).collect())
            })
            .collect();
        let fft = RealFftPlanner::<f32>::new().plan_fft_forward(FFT_SIZE);
        Self { window, banks, fft }
    }

    /// Log-mel frames (not normalised) of 16 kHz mono samples. Frames lie wholly inside the
    /// signal (Kaldi's `snip_edges`), so there are `1 + (n - 400) / 160`. A filter that
    /// covers no FFT bin gives the log floor, as torchaudio's does.
    pub fn frames(&self, samples: &[f32]) -> Frames {
        let bins = self.banks.len();
        if samples.len() < FRAME_LENGTH {
            return Frames {
                bins,
                values: Vec::new(),
            };
        }
        let count = 1 + (samples.len() - FRAME_LENGTH) / FRAME_SHIFT;
        let mut input = self.fft.make_input_vec();
        let mut spectrum = self.fft.make_output_vec();
        let mut scratch = self.fft.make_scratch_vec();
        let mut power = vec![0.0f32; FFT_SIZE / 2 + 1];
        let mut frame = [0.0f32; FRAME_LENGTH];
        let mut out = Vec::with_capacity(count * bins);
        for f in 0..count {
            frame.copy_from_slice(&samples[f * FRAME_SHIFT..f * FRAME_SHIFT + FRAME_LENGTH]);
            let mean = frame.iter().sum::<f32>() / FRAME_LENGTH as f32;
            for v in &mut frame {
                *v -= mean;
            }
            for i in (1..FRAME_LENGTH).rev() {
                frame[i] -= PREEMPHASIS * frame[i - 1];
            }
            frame[0] -= PREEMPHASIS * frame[0];
            input.fill(0.0);
            for ((x, v), w) in input.iter_mut().zip(&frame).zip(&self.window) {
                *x = v * w;
            }
            // The plan matches the buffers it made, so this cannot fail.
            let _ = self
                .fft
                .process_with_scratch(&mut input, &mut spectrum, &mut scratch);
            for (p, c) in power.iter_mut().zip(&spectrum) {
                *p = c.norm_sqr();
            }
            for (first, weights) in &self.banks {
                let sum: f32 = weights
                    .iter()
                    .zip(&power[*first..])
                    .map(|(w, p)| w * p)
                    .sum();
                out.push(sum.max(f32::EPSILON).ln());
            }
        }
        Frames { bins, values: out }
    }
}

/// AST's normalisation of a filterbank value.
pub fn ast_normalise(v: f32) -> f32 {
    (v - AST_MEAN) / (AST_STD * 2.0)
}

/// Audio features of 16 kHz mono samples: `steps` rows of twice the filterbank's bins (the
/// [`AUDIO_DIM`] of AST's), one per `step_secs`.
/// Row k pools the frames whose centre lies in `[k, k+1) * step_secs`; a step with no frame
/// (past the end of the audio) holds silence.
pub fn pooled_features(fbank: &Fbank, samples: &[f32], step_secs: f64, steps: usize) -> Matrix {
    let mean = samples.iter().map(|&s| f64::from(s)).sum::<f64>() / samples.len().max(1) as f64;
    let centred: Vec<f32> = samples.iter().map(|&s| s - mean as f32).collect();
    let frames = fbank.frames(&centred);
    let bins = frames.bins;
    let silence = ast_normalise(f32::EPSILON.ln());
    let mut out = Matrix::zeros(steps, 2 * bins);
    let frame_secs = FRAME_SHIFT as f64 / f64::from(SAMPLE_RATE);
    let half_secs = FRAME_LENGTH as f64 / f64::from(SAMPLE_RATE) / 2.0;
    let mut f = 0;
    for k in 0..steps {
        let end = (k + 1) as f64 * step_secs;
        let mut sum = vec![0.0f64; bins];
        let mut sq = vec![0.0f64; bins];
        let mut n = 0usize;
        while f < frames.len() && f as f64 * frame_secs + half_secs < end {
            for (b, &v) in frames.frame(f).iter().enumerate() {
                let v = f64::from(ast_normalise(v));
                sum[b] += v;
                sq[b] += v * v;
            }
            n += 1;
            f += 1;
        }
        let row = &mut out.data[k * 2 * bins..(k + 1) * 2 * bins];
        for b in 0..bins {
            if n == 0 {
                row[b] = silence;
                row[bins + b] = 0.0;
            } else {
                let m = sum[b] / n as f64;
                row[b] = m as f32;
                row[bins + b] = (sq[b] / n as f64 - m * m).max(0.0).sqrt() as f32;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tone_lights_its_mel_bin() {
        let fbank = Fbank::new();
        let samples: Vec<f32> = (0..16_000)
            .map(|i| (2.0 * std::f32::consts::PI * 1000.0 * i as f32 / 16_000.0).sin() * 0.5)
            .collect();
        let frames = fbank.frames(&samples);
        assert_eq!(frames.len(), 1 + (16_000 - 400) / 160);
        let loudest = frames
            .frame(10)
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i)
            .unwrap();
        // 1 kHz on Kaldi's mel scale between 20 Hz and 8 kHz.
        let expected = ((mel(1000.0) - mel(20.0)) / ((mel(8000.0) - mel(20.0)) / 129.0)) - 1.0;
        assert!(
            (loudest as f32 - expected).abs() <= 1.0,
            "{loudest} vs {expected}"
        );
    }

    #[test]
    fn pooling_covers_every_step_and_pads_with_silence() {
        let fbank = Fbank::new();
        let samples = vec![0.1f32; 16_000];
        let m = pooled_features(&fbank, &samples, 0.5, 3);
        assert_eq!(m.shape(), [3, AUDIO_DIM]);
        assert_eq!(m.row(2)[0], ast_normalise(f32::EPSILON.ln()));
        assert!(m.data.iter().all(|v| v.is_finite()));
    }
}
