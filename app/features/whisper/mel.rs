//! Whisper's log-mel spectrogram (OpenAI's `log_mel_spectrogram`), computed as the audio
//! arrives: a 400-sample periodic Hann window every 160 samples, centred (the start
//! reflected), power spectrum, mel filter bank, `log10` clamped at 1e-10.
//!
//! OpenAI's version pads the audio with 30 s of silence and then clamps every value to at
//! least `max - 8`, where `max` is the largest value of the whole spectrogram, and scales by
//! `(x + 4) / 4`. [`MelStream`] gives the frames before that step and their running maximum;
//! [`normalise`] applies it once the maximum is known.

use std::sync::Arc;

use realfft::{RealFftPlanner, RealToComplex};

pub const SAMPLE_RATE: usize = 16_000;
pub const N_FFT: usize = 400;
pub const HOP: usize = 160;
/// Frames in a 30 s window.
pub const N_FRAMES: usize = 3_000;
/// `log10` of the floor every mel value is clamped to.
const FLOOR: f32 = -10.0;

/// Frames of `log10` mel energies from samples pushed in any pieces.
pub struct MelStream {
    n_mels: usize,
    /// Each filter's first non-zero bin and its weights from there (the triangles are
    /// narrow: a few bins each).
    filters: Vec<(usize, Vec<f32>)>,
    fft: Arc<dyn RealToComplex<f32>>,
    window: Vec<f32>,
    /// Samples from `first` on (of the audio, not the reflected start).
    samples: Vec<f32>,
    first: usize,
    /// The audio's first 201 samples, for the reflected start.
    head: Vec<f32>,
    /// Samples pushed so far.
    pushed: usize,
    /// Frames given out so far.
    pub frames: usize,
    /// The largest value given out so far.
    pub max: f32,
    scratch_in: Vec<f32>,
    scratch_out: Vec<realfft::num_complex::Complex<f32>>,
}

impl MelStream {
    /// `filters`: `n_mels` rows of `N_FFT / 2 + 1` weights.
    pub fn new(filters: &[f32], n_mels: usize) -> Self {
        let fft = RealFftPlanner::<f32>::new().plan_fft_forward(N_FFT);
        let window = (0..N_FFT)
            .map(|n| 0.5 - 0.5 * (std::f32::consts::TAU * n as f32 / N_FFT as f32).cos())
            .collect();
        let scratch_in = fft.make_input_vec();
        let scratch_out = fft.make_output_vec();
        let bins = N_FFT / 2 + 1;
        let filters = filters
            .chunks(bins)
            .take(n_mels)
            .map(|row| {
                let first = row.iter().position(|&w| w != 0.0).unwrap_or(0);
                let last = row.iter().rposition(|&w| w != 0.0).map_or(first, |l| l + 1);
                (first, row[first..last].to_vec())
            })
            .collect();
        Self {
            n_mels,
            filters,
            fft,
            window,
            samples: Vec::new(),
            first: 0,
            head: Vec::with_capacity(N_FFT / 2 + 1),
            pushed: 0,
            frames: 0,
            max: FLOOR,
            scratch_in,
            scratch_out,
        }
    }

    pub fn n_mels(&self) -> usize {
        self.n_mels
    }

    /// The audio sample at `i` (`i` may be before the start: reflected; past what was
    /// pushed: silence, as after the audio's end).
    fn at(&self, i: isize) -> f32 {
        let i = if i < 0 { (-i) as usize } else { i as usize };
        if i < self.head.len() && i < self.first {
            return self.head[i];
        }
        i.checked_sub(self.first)
            .and_then(|j| self.samples.get(j))
            .copied()
            .unwrap_or(0.0)
    }

    /// Adds samples; `out` gets each frame that they complete (`n_mels` values).
    pub fn push(&mut self, pcm: &[f32], out: &mut impl FnMut(&[f32])) {
        let room = (N_FFT / 2 + 1).saturating_sub(self.head.len());
        self.head.extend(pcm.iter().take(room));
        self.samples.extend_from_slice(pcm);
        self.pushed += pcm.len();
        // Frame f covers samples f * HOP - 200 .. f * HOP + 200, and the start needs the
        // first 201 samples for its reflection.
        while self.head.len() > N_FFT / 2 && self.frames * HOP + N_FFT / 2 <= self.pushed {
            self.frame(out);
        }
        self.trim();
    }

    /// The audio has ended: `out` gets the frames that still touch it, and the function
    /// returns the number of content frames (`samples / HOP`), as OpenAI counts them.
    pub fn finish(&mut self, out: &mut impl FnMut(&[f32])) -> usize {
        // Frames past these see only the 30 s of padding: the floor.
        while self.frames * HOP < self.pushed + N_FFT / 2 {
            self.frame(out);
        }
        self.pushed / HOP
    }

    fn trim(&mut self) {
        // Keep what the next frame needs.
        let keep_from = (self.frames * HOP).saturating_sub(N_FFT / 2);
        if keep_from > self.first + 4 * N_FFT * 16 {
            self.samples.drain(..keep_from - self.first);
            self.first = keep_from;
        }
    }

    fn frame(&mut self, out: &mut impl FnMut(&[f32])) {
        let start = (self.frames * HOP) as isize - (N_FFT / 2) as isize;
        for n in 0..N_FFT {
            self.scratch_in[n] = self.at(start + n as isize) * self.window[n];
        }
        // The buffers have the plan's lengths, so the transform cannot fail.
        let _ = self
            .fft
            .process(&mut self.scratch_in, &mut self.scratch_out);
        let power: Vec<f32> = self.scratch_out.iter().map(|c| c.norm_sqr()).collect();
        let mut mel = vec![0f32; self.n_mels];
        for (v, (first, row)) in mel.iter_mut().zip(&self.filters) {
            let e: f32 = row.iter().zip(&power[*first..]).map(|(w, p)| w * p).sum();
            *v = e.max(1e-10).log10();
            self.max = self.max.max(*v);
        }
        self.frames += 1;
        out(&mel);
    }
}

/// OpenAI's last step: `(max(x, max - 8) + 4) / 4`.
pub fn normalise(values: &mut [f32], max: f32) {
    let floor = max - 8.0;
    for v in values {
        *v = (v.max(floor) + 4.0) / 4.0;
    }
}

/// The whole spectrogram of `pcm`: `(frames, content frames, max)`, frames in time order,
/// `n_mels` values each, before [`normalise`].
pub fn spectrogram(filters: &[f32], n_mels: usize, pcm: &[f32]) -> (Vec<f32>, usize, f32) {
    let mut stream = MelStream::new(filters, n_mels);
    let mut frames = Vec::new();
    stream.push(pcm, &mut |f| frames.extend_from_slice(f));
    let content = stream.finish(&mut |f| frames.extend_from_slice(f));
    (frames, content, stream.max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filters() -> Vec<f32> {
        super::super::mel_filters(80).unwrap()
    }

    #[test]
    fn pushing_in_pieces_gives_the_same_frames_as_at_once() {
        let pcm: Vec<f32> = (0..40_000)
            .map(|i| (i as f32 * 0.01).sin() * 0.5 + ((i * 7919) % 13) as f32 * 0.01)
            .collect();
        let f = filters();
        let (whole, content, max) = spectrogram(&f, 80, &pcm);
        assert_eq!(content, 40_000 / HOP);
        let mut s = MelStream::new(&f, 80);
        let mut pieces = Vec::new();
        for chunk in pcm.chunks(777) {
            s.push(chunk, &mut |x| pieces.extend_from_slice(x));
        }
        assert_eq!(s.finish(&mut |x| pieces.extend_from_slice(x)), content);
        assert_eq!(pieces, whole);
        assert_eq!(s.max, max);
        // Every frame that touches the audio, and no more.
        assert_eq!(whole.len() / 80, (40_000usize + 200).div_ceil(HOP));
    }

    #[test]
    fn a_sine_peaks_in_the_mel_bin_of_its_frequency() {
        let pcm: Vec<f32> = (0..16_000)
            .map(|i| (i as f32 * 1000.0 * std::f32::consts::TAU / 16_000.0).sin())
            .collect();
        let f = filters();
        let (mut frames, _, max) = spectrogram(&f, 80, &pcm);
        normalise(&mut frames, max);
        let mid = &frames[50 * 80..51 * 80];
        let peak = mid
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap()
            .0;
        // 1 kHz is FFT bin 25 (40 Hz apart): the mel bin weighing it most.
        let expected = (0..80)
            .max_by(|&a, &b| f[a * 201 + 25].total_cmp(&f[b * 201 + 25]))
            .unwrap();
        assert!(peak.abs_diff(expected) <= 1, "{peak} {expected}");
        // Everything within 8 (2 after scaling) of the maximum.
        let top = (max + 4.0) / 4.0;
        assert!(
            frames
                .iter()
                .all(|v| v.is_finite() && *v <= top && *v >= top - 2.0 - 1e-6)
        );
    }

    #[test]
    fn no_audio_has_no_content_frames() {
        let f = filters();
        let (frames, content, _) = spectrogram(&f, 80, &[]);
        assert_eq!(content, 0);
        assert!(frames.len() <= 2 * 80);
    }
}
