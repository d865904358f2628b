//! Decoding as OpenAI's `transcribe` does it (whisper/transcribe.py and decoding.py):
//!
//! - per 30 s window, tokens are sampled under the timestamp rules (timestamps in pairs and
//!   never decreasing, the first one within `max_initial_timestamp`, a timestamp forced when
//!   timestamps together are likelier than any text token), with blank and non-speech
//!   tokens suppressed;
//! - greedy at temperature 0; when the text compresses too well (a loop: zlib ratio above
//!   2.4) or the mean log-probability is under -1, again at 0.2, 0.4, ... 1.0, best of 5
//!   samples each;
//! - a window whose no-speech probability is above 0.6 (and whose text is unlikely) is
//!   silence and skipped;
//! - the next window starts at the last complete segment's end, so no word is cut at a
//!   window's edge, and it is conditioned on the text so far (`<|startofprev|>`), unless the
//!   last window needed a temperature above 0.5.

use std::io::Write;

use candle_core::Tensor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::WhisperError;
use super::mel::{HOP, N_FRAMES, SAMPLE_RATE, normalise};
use super::model::{DecoderState, Model};
use crate::media::subtitles::Cue;

/// The decoding options (OpenAI's defaults).
#[derive(Debug, Clone)]
pub struct Options {
    pub temperatures: Vec<f32>,
    /// Samples per temperature above 0.
    pub best_of: usize,
    pub compression_ratio_threshold: Option<f32>,
    pub logprob_threshold: Option<f32>,
    pub no_speech_threshold: Option<f32>,
    pub condition_on_previous_text: bool,
    /// Seconds.
    pub max_initial_timestamp: f32,
    /// The sampling seed (temperatures above 0).
    pub seed: u64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            temperatures: vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0],
            best_of: 5,
            compression_ratio_threshold: Some(2.4),
            logprob_threshold: Some(-1.0),
            no_speech_threshold: Some(0.6),
            condition_on_previous_text: true,
            max_initial_timestamp: 1.0,
            seed: 0,
        }
    }
}

/// The special tokens decoding needs.
#[derive(Debug, Clone)]
pub struct Specials {
    pub eot: u32,
    pub sot_prev: u32,
    pub no_speech: Option<u32>,
    pub no_timestamps: u32,
    pub timestamp_begin: u32,
    /// `<|startoftranscript|>` and, for multilingual models, `<|en|><|transcribe|>`.
    pub sot_sequence: Vec<u32>,
}

/// Seconds per timestamp token.
pub const TIME_PRECISION: f64 = 0.02;

/// One window's decoding.
#[derive(Debug, Clone)]
pub struct Decoded {
    /// Sampled tokens, without the end of text.
    pub tokens: Vec<u32>,
    pub sum_logprob: f64,
    pub avg_logprob: f64,
    pub no_speech_prob: f64,
    pub temperature: f32,
    pub compression_ratio: f64,
}

/// `len(text) / len(zlib(text))`, OpenAI's loop detector.
pub fn compression_ratio(text: &str) -> f64 {
    if text.is_empty() {
        return 0.0;
    }
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    let compressed = z
        .write_all(text.as_bytes())
        .and_then(|_| z.finish())
        .map(|v| v.len())
        .unwrap_or(text.len());
    text.len() as f64 / compressed.max(1) as f64
}

fn log_softmax(logits: &[f32]) -> Vec<f32> {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if !max.is_finite() {
        return vec![f32::NEG_INFINITY; logits.len()];
    }
    let sum: f64 = logits.iter().map(|&l| f64::from(l - max).exp()).sum();
    let lse = max + sum.ln() as f32;
    logits.iter().map(|&l| l - lse).collect()
}

fn logsumexp(v: &[f32]) -> f32 {
    let max = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if !max.is_finite() {
        return f32::NEG_INFINITY;
    }
    max + v
        .iter()
        .map(|&x| f64::from(x - max).exp())
        .sum::<f64>()
        .ln() as f32
}

/// What a decoder needs besides the model: the tokens and the suppression lists.
pub struct Decoder<'a> {
    pub model: &'a Model,
    pub specials: &'a Specials,
    /// Tokens never sampled.
    pub suppress: &'a [u32],
    /// Tokens not sampled first.
    pub suppress_begin: &'a [u32],
    pub options: &'a Options,
    pub text: &'a dyn Fn(&[u32]) -> Result<String, WhisperError>,
    /// Set: stop before the next window.
    pub stop: Option<&'a std::sync::atomic::AtomicBool>,
}

impl Decoder<'_> {
    fn filter(&self, logits: &mut [f32], sampled: &[u32]) {
        let s = self.specials;
        let vocab = logits.len();
        let tb = (s.timestamp_begin as usize).min(vocab);
        let eot = (s.eot as usize).min(vocab);
        let clear = |logits: &mut [f32], range: std::ops::Range<usize>| {
            let (a, b) = (range.start.min(vocab), range.end.min(vocab));
            if a < b {
                logits[a..b].fill(f32::NEG_INFINITY);
            }
        };
        if sampled.is_empty() {
            for &t in self.suppress_begin {
                clear(logits, t as usize..t as usize + 1);
            }
        }
        for &t in self.suppress {
            clear(logits, t as usize..t as usize + 1);
        }
        // The timestamp rules.
        clear(
            logits,
            s.no_timestamps as usize..s.no_timestamps as usize + 1,
        );
        let n = sampled.len();
        let last_ts = n >= 1 && sampled[n - 1] >= s.timestamp_begin;
        let penultimate_ts = n < 2 || sampled[n - 2] >= s.timestamp_begin;
        if last_ts {
            if penultimate_ts {
                clear(logits, tb..vocab);
            } else {
                clear(logits, 0..eot);
            }
        }
        if let Some(&last) = sampled.iter().rev().find(|&&t| t >= s.timestamp_begin) {
            let upto = if last_ts && !penultimate_ts {
                last
            } else {
                last + 1
            };
            clear(logits, tb..upto as usize);
        }
        if sampled.is_empty() {
            clear(logits, 0..tb);
            let initial = (f64::from(self.options.max_initial_timestamp) / TIME_PRECISION).round();
            clear(logits, tb + initial as usize + 1..vocab);
        }
        let logprobs = log_softmax(logits);
        if tb < vocab {
            let ts = logsumexp(&logprobs[tb..]);
            let text = logprobs[..tb]
                .iter()
                .copied()
                .fold(f32::NEG_INFINITY, f32::max);
            if ts > text {
                clear(logits, 0..tb);
            }
        }
    }

    /// The tokens a window's decoding starts from: the previous text, then the start of
    /// transcript. Returns them and the position of `<|startoftranscript|>`.
    fn initial(&self, prompt: &[u32]) -> (Vec<u32>, usize) {
        let mut tokens = Vec::new();
        if !prompt.is_empty() {
            let keep = (self.model.dims.n_text_ctx / 2).saturating_sub(1);
            tokens.push(self.specials.sot_prev);
            tokens.extend_from_slice(&prompt[prompt.len().saturating_sub(keep)..]);
        }
        let sot_index = tokens.len();
        tokens.extend_from_slice(&self.specials.sot_sequence);
        (tokens, sot_index)
    }

    /// One sampled sequence at `temperature` (0: greedy).
    fn sample(
        &self,
        state: &mut DecoderState,
        initial: &[u32],
        sot_index: usize,
        temperature: f32,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Vec<u32>, f64, f64), WhisperError> {
        state.reset();
        let n_ctx = self.model.dims.n_text_ctx;
        let sample_len = n_ctx / 2;
        let first = self
            .model
            .step(state, initial, &[sot_index, initial.len() - 1])?;
        let at_sot: Vec<f32> = first.get(0)?.to_vec1()?;
        let no_speech_prob = match self.specials.no_speech {
            Some(t) if (t as usize) < at_sot.len() => {
                f64::from(log_softmax(&at_sot)[t as usize]).exp()
            }
            _ => 0.0,
        };
        let mut logits: Vec<f32> = first.get(1)?.to_vec1()?;
        let mut sampled: Vec<u32> = Vec::new();
        let mut sum_logprob = 0f64;
        for _ in 0..sample_len {
            if logits.iter().any(|v| v.is_nan()) {
                return Err(WhisperError::Failed(
                    "the weights give NaN: they are damaged".into(),
                ));
            }
            self.filter(&mut logits, &sampled);
            let logprobs = log_softmax(&logits);
            let next = if temperature <= 0.0 {
                logits
                    .iter()
                    .enumerate()
                    .fold((0usize, f32::NEG_INFINITY), |best, (i, &v)| {
                        if v > best.1 { (i, v) } else { best }
                    })
                    .0 as u32
            } else {
                let probs: Vec<f64> = logits.iter().map(|&l| f64::from(l / temperature)).collect();
                let max = probs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let weights: Vec<f64> = probs.iter().map(|&p| (p - max).exp()).collect();
                let total: f64 = weights.iter().sum();
                let mut r = rng.random::<f64>() * total;
                let mut pick = weights.len() - 1;
                for (i, w) in weights.iter().enumerate() {
                    if r < *w {
                        pick = i;
                        break;
                    }
                    r -= w;
                }
                pick as u32
            };
            sum_logprob += f64::from(logprobs[next as usize]);
            if next == self.specials.eot {
                break;
            }
            sampled.push(next);
            if initial.len() + sampled.len() >= n_ctx {
                break;
            }
            logits = self.model.step(state, &[next], &[0])?.get(0)?.to_vec1()?;
        }
        Ok((sampled, sum_logprob, no_speech_prob))
    }

    fn decode_at(
        &self,
        state: &mut DecoderState,
        prompt: &[u32],
        temperature: f32,
        rng: &mut ChaCha8Rng,
    ) -> Result<Decoded, WhisperError> {
        let (initial, sot_index) = self.initial(prompt);
        let n = if temperature > 0.0 {
            self.options.best_of.max(1)
        } else {
            1
        };
        let mut best: Option<(f64, Vec<u32>, f64, f64)> = None;
        for _ in 0..n {
            let (tokens, sum, no_speech) =
                self.sample(state, &initial, sot_index, temperature, rng)?;
            let score = sum / tokens.len().max(1) as f64;
            if best.as_ref().is_none_or(|b| score > b.0) {
                best = Some((score, tokens, sum, no_speech));
            }
        }
        let (_, tokens, sum_logprob, no_speech_prob) =
            best.ok_or_else(|| WhisperError::Failed("nothing decoded".into()))?;
        let text_tokens: Vec<u32> = tokens
            .iter()
            .copied()
            .filter(|&t| t < self.specials.eot)
            .collect();
        let text = (self.text)(&text_tokens)?;
        Ok(Decoded {
            avg_logprob: sum_logprob / (tokens.len() + 1) as f64,
            compression_ratio: compression_ratio(&text),
            tokens,
            sum_logprob,
            no_speech_prob,
            temperature,
        })
    }

    /// Decodes a window, falling back to higher temperatures as OpenAI's
    /// `decode_with_fallback` does; when every temperature fails, the likeliest result
    /// that does not loop is kept (as faster-whisper does).
    pub fn decode(
        &self,
        state: &mut DecoderState,
        prompt: &[u32],
        rng: &mut ChaCha8Rng,
    ) -> Result<Decoded, WhisperError> {
        let o = self.options;
        let mut all: Vec<Decoded> = Vec::new();
        let mut not_looping: Vec<usize> = Vec::new();
        for &t in &o.temperatures {
            let r = self.decode_at(state, prompt, t, rng)?;
            let mut fallback = false;
            if o.compression_ratio_threshold
                .is_some_and(|th| r.compression_ratio > f64::from(th))
            {
                fallback = true;
            } else {
                not_looping.push(all.len());
            }
            let unlikely = o
                .logprob_threshold
                .is_some_and(|th| r.avg_logprob < f64::from(th));
            if unlikely {
                fallback = true;
            }
            // Silence: unlikely text where no one speaks needs no other temperature.
            if unlikely
                && o.no_speech_threshold
                    .is_some_and(|th| r.no_speech_prob > f64::from(th))
            {
                fallback = false;
            }
            if !fallback {
                return Ok(r);
            }
            all.push(r);
        }
        let last = o.temperatures.last().copied().unwrap_or(0.0);
        let candidates: Vec<usize> = if not_looping.is_empty() {
            (0..all.len()).collect()
        } else {
            not_looping
        };
        let best = candidates
            .into_iter()
            .max_by(|&a, &b| all[a].avg_logprob.total_cmp(&all[b].avg_logprob))
            .ok_or_else(|| WhisperError::Failed("no temperatures to decode at".into()))?;
        let mut r = all.swap_remove(best);
        r.temperature = last;
        Ok(r)
    }
}

/// The transcription loop over a spectrogram that may still be arriving.
pub struct Transcription {
    n_mels: usize,
    /// Frames from `base` on, `n_mels` raw log10 values each.
    frames: Vec<f32>,
    base: usize,
    /// The spectrogram's maximum (known before the first window).
    max: f32,
    pub seek: usize,
    all_tokens: Vec<u32>,
    prompt_reset_since: usize,
    pub cues: Vec<Cue>,
    rng: ChaCha8Rng,
    /// The most frames held at once (the memory a long file needs).
    pub peak_frames: usize,
}

impl Transcription {
    pub fn new(n_mels: usize, max: f32, seed: u64) -> Self {
        Self {
            n_mels,
            frames: Vec::new(),
            base: 0,
            max,
            seek: 0,
            all_tokens: Vec::new(),
            prompt_reset_since: 0,
            cues: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            peak_frames: 0,
        }
    }

    /// Appends spectrogram frames (raw `log10` values).
    pub fn push(&mut self, frames: &[f32]) {
        self.frames.extend_from_slice(frames);
        self.peak_frames = self.peak_frames.max(self.frames.len() / self.n_mels);
    }

    fn available(&self) -> usize {
        self.base + self.frames.len() / self.n_mels
    }

    /// Decodes every window that is ready: with `content` (the number of content frames,
    /// once the audio has ended) all that remain, else those whose 30 s have all arrived.
    pub fn run(
        &mut self,
        decoder: &Decoder,
        content: Option<usize>,
        progress: &mut dyn FnMut(f64),
    ) -> Result<(), WhisperError> {
        loop {
            if decoder
                .stop
                .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
            {
                return Err(WhisperError::Cancelled);
            }
            let size = match content {
                None if self.seek + N_FRAMES <= self.available() => N_FRAMES,
                None => break,
                Some(c) if self.seek < c => (c - self.seek).min(N_FRAMES),
                Some(_) => break,
            };
            self.window(decoder, size)?;
            progress(self.seek as f64 * HOP as f64 / SAMPLE_RATE as f64);
            // Forget the frames before the next window.
            let drop = self
                .seek
                .saturating_sub(self.base)
                .min(self.available() - self.base);
            self.frames.drain(..drop * self.n_mels);
            self.base += drop;
        }
        Ok(())
    }

    fn window(&mut self, decoder: &Decoder, size: usize) -> Result<(), WhisperError> {
        let model = decoder.model;
        let n_mels = self.n_mels;
        let time_offset = self.seek as f64 * HOP as f64 / SAMPLE_RATE as f64;
        let segment_duration = size as f64 * HOP as f64 / SAMPLE_RATE as f64;
        // (n_mels, 3000), the frames of the window and zeros after them (OpenAI's
        // pad_or_trim).
        let mut mel = vec![0f32; n_mels * N_FRAMES];
        let from = self.seek - self.base;
        let mut frame = vec![0f32; n_mels];
        for f in 0..size.min(self.available() - self.seek) {
            let src = (from + f) * n_mels;
            frame.copy_from_slice(&self.frames[src..src + n_mels]);
            normalise(&mut frame, self.max);
            for (m, v) in frame.iter().enumerate() {
                mel[m * N_FRAMES + f] = *v;
            }
        }
        let frames = 2 * model.dims.n_audio_ctx;
        let mel = Tensor::from_vec(mel, (1, n_mels, N_FRAMES), &model.device)?.narrow(
            2,
            0,
            frames.min(N_FRAMES),
        )?;
        let started = std::time::Instant::now();
        let audio = model.encode(&mel)?;
        let mut state = model.start(&audio)?;
        let encoded = started.elapsed();
        let prompt = self.all_tokens[self.prompt_reset_since..].to_vec();
        let result = decoder.decode(&mut state, &prompt, &mut self.rng)?;
        tracing::debug!(
            "window at {time_offset:.2} s: encoder {:.0} ms, decoder {:.0} ms ({} tokens at temperature {}, prompt {}, compression {:.2}, log-probability {:.2}, no speech {:.2})",
            encoded.as_secs_f64() * 1e3,
            (started.elapsed() - encoded).as_secs_f64() * 1e3,
            result.tokens.len(),
            result.temperature,
            prompt.len(),
            result.compression_ratio,
            result.avg_logprob,
            result.no_speech_prob
        );
        let o = decoder.options;
        if let Some(th) = o.no_speech_threshold {
            let mut skip = result.no_speech_prob > f64::from(th);
            if o.logprob_threshold
                .is_some_and(|lt| result.avg_logprob > f64::from(lt))
            {
                skip = false;
            }
            if skip {
                self.seek += size;
                return Ok(());
            }
        }
        let tb = decoder.specials.timestamp_begin;
        let tokens = &result.tokens;
        let is_ts: Vec<bool> = tokens.iter().map(|&t| t >= tb).collect();
        let n = tokens.len();
        let single_timestamp_ending = n >= 2 && !is_ts[n - 2] && is_ts[n - 1];
        let consecutive: Vec<usize> = (1..n).filter(|&i| is_ts[i - 1] && is_ts[i]).collect();
        let at = |t: u32| time_offset + f64::from(t.saturating_sub(tb)) * TIME_PRECISION;
        let mut segments: Vec<(f64, f64, Vec<u32>)> = Vec::new();
        if !consecutive.is_empty() {
            let mut slices = consecutive.clone();
            if single_timestamp_ending {
                slices.push(n);
            }
            let mut last_slice = 0;
            for &current in &slices {
                let s = &tokens[last_slice..current];
                segments.push((at(s[0]), at(s[s.len() - 1]), s.to_vec()));
                last_slice = current;
            }
            if single_timestamp_ending {
                self.seek += size;
            } else {
                let last_pos = (tokens[last_slice - 1] - tb) as usize;
                let stride = N_FRAMES / model.dims.n_audio_ctx.max(1);
                self.seek += last_pos * stride;
            }
        } else {
            let mut duration = segment_duration;
            if let Some(&last) = tokens.iter().rev().find(|&&t| t >= tb)
                && last != tb
            {
                duration = f64::from(last - tb) * TIME_PRECISION;
            }
            segments.push((time_offset, time_offset + duration, tokens.clone()));
            self.seek += size;
        }
        for (start, end, toks) in segments {
            let text_tokens: Vec<u32> = toks
                .iter()
                .copied()
                .filter(|&t| t < decoder.specials.eot)
                .collect();
            let text = (decoder.text)(&text_tokens)?;
            let text = text.trim();
            if start == end || text.is_empty() {
                continue;
            }
            self.all_tokens.extend_from_slice(&toks);
            self.cues.push(Cue {
                start_secs: start,
                end_secs: end,
                text: text.to_string(),
            });
        }
        if !o.condition_on_previous_text || result.temperature > 0.5 {
            self.prompt_reset_since = self.all_tokens.len();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeated_phrase_compresses_far_better_than_a_sentence() {
        let once = "Take the cup from the shelf and put it next to the coffee machine.";
        assert!(compression_ratio(once) < 2.0, "{}", compression_ratio(once));
        let looped = once.repeat(6);
        assert!(
            compression_ratio(&looped) > 2.4,
            "{}",
            compression_ratio(&looped)
        );
        assert_eq!(compression_ratio(""), 0.0);
    }

    #[test]
    fn log_softmax_sums_to_one_and_survives_minus_infinity() {
        let l = log_softmax(&[1.0, 2.0, f32::NEG_INFINITY, 0.5]);
        let total: f32 = l.iter().map(|v| v.exp()).sum();
        assert!((total - 1.0).abs() < 1e-6);
        assert_eq!(l[2], f32::NEG_INFINITY);
        assert!(
            log_softmax(&[f32::NEG_INFINITY; 3])
                .iter()
                .all(|v| *v == f32::NEG_INFINITY)
        );
    }
}
