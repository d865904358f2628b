//! Speech to text with user-supplied Whisper weights: a teacher's recorded narration, or any
//! recording, becomes subtitle cues.
//!
//! The weights are not shipped. A Whisper folder holds either layout:
//! - Hugging Face (e.g. `openai/whisper-tiny.en`): `config.json`, `model.safetensors`,
//!   `tokenizer.json`;
//! - CTranslate2, as faster-whisper's converter writes it: `model.bin` (float32, float16,
//!   bfloat16, int8 or int16 weights), `config.json`, `tokenizer.json`.
//!
//! The model ([`model`]) has its decoder's key/value caches; decoding ([`decode`]) follows
//! OpenAI's `transcribe`; the log-mel spectrogram ([`mel`]) is computed once, as the audio
//! arrives. The mel filter banks are shipped with sous (`whisper_mel_80.bytes`,
//! `whisper_mel_128.bytes`: `librosa.filters.mel(sr=16000, n_fft=400, n_mels=N)`, the
//! matrices of OpenAI's `mel_filters.npz`, as little-endian f32).
//!
//! English only: multilingual models are told `<|en|><|transcribe|>`.

pub mod ct2;
pub mod decode;
pub mod mel;
pub mod model;
mod tiny;
pub mod weights;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use candle_core::{Device, Tensor};
use tokenizers::Tokenizer;

pub use decode::Options;
pub use weights::Layout;

use crate::media::MediaError;
use crate::media::subtitles::Cue;
use decode::{Decoder, Specials, Transcription};
use mel::{MelStream, SAMPLE_RATE};

/// What a Whisper folder holds, for messages.
pub const FOLDER_HELP: &str = "a Whisper folder holds config.json, model.safetensors and tokenizer.json (a Hugging Face checkpoint such as openai/whisper-tiny.en), or model.bin, config.json and tokenizer.json (a CTranslate2 model as faster-whisper writes it)";

const MEL_80: &[u8] = include_bytes!("../data/whisper_mel_80.bytes");
const MEL_128: &[u8] = include_bytes!("../data/whisper_mel_128.bytes");

/// Why Whisper could not be loaded or run. Every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum WhisperError {
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("speech to text: {0}")]
    Model(#[from] candle_core::Error),
    #[error(transparent)]
    Media(#[from] MediaError),
    #[error("speech to text: {0}")]
    Failed(String),
    #[error("speech to text was cancelled")]
    Cancelled,
}

fn invalid(path: &Path, message: impl Into<String>) -> WhisperError {
    WhisperError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// `path` is a regular file within `limit` (a pipe would block, a device never end).
fn regular_file(path: &Path, limit: crate::fsutil::Limit) -> Result<(), WhisperError> {
    crate::fsutil::check_input(path, limit)
        .map(|_| ())
        .map_err(|e| invalid(path, e.source.to_string()))
}

/// The shipped mel filter bank for `n_mels` bins: `n_mels` rows of `N_FFT / 2 + 1` weights.
pub fn mel_filters(n_mels: usize) -> Option<Vec<f32>> {
    let bytes = match n_mels {
        80 => MEL_80,
        128 => MEL_128,
        _ => return None,
    };
    Some(
        bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
    )
}

/// A loaded Whisper model with its tokenizer.
pub struct Whisper {
    model: model::Model,
    tokenizer: Tokenizer,
    layout: Layout,
    /// The folder the model came from (named in errors).
    dir: PathBuf,
    filters: Vec<f32>,
    specials: Specials,
    suppress: Vec<u32>,
    suppress_begin: Vec<u32>,
    /// How to decode (OpenAI's defaults).
    pub options: Options,
    /// The most spectrogram frames the last transcription held at once.
    pub peak_frames: usize,
    /// Set from elsewhere to stop a transcription between two 30 s windows.
    stop: Option<Arc<AtomicBool>>,
}

impl Whisper {
    /// Loads a Whisper folder of either layout.
    pub fn load(dir: &Path, device: &Device) -> Result<Self, WhisperError> {
        let layout = Layout::of(dir)?;
        let tok_path = dir.join("tokenizer.json");
        regular_file(&tok_path, crate::limits::VOCABULARY)?;
        let tokenizer = Tokenizer::from_file(&tok_path)
            .map_err(|e| invalid(&tok_path, format!("not a tokenizer: {e}")))?;
        let id = |token: &str| {
            tokenizer.token_to_id(token).ok_or_else(|| {
                invalid(
                    &tok_path,
                    format!("has no {token} token: not a Whisper tokenizer"),
                )
            })
        };
        let sot = id("<|startoftranscript|>")?;
        let transcribe = id("<|transcribe|>")?;
        let eot = id("<|endoftext|>")?;
        let no_timestamps = id("<|notimestamps|>")?;
        let sot_prev = id("<|startofprev|>")?;
        let no_speech = tokenizer
            .token_to_id("<|nospeech|>")
            .or_else(|| tokenizer.token_to_id("<|nocaptions|>"));
        let loaded = weights::load(dir, layout, device)?;
        let model = loaded.model;
        let dims = model.dims.clone();
        let filters = mel_filters(dims.n_mels).ok_or_else(|| {
            invalid(
                &loaded.weights,
                format!(
                    "num_mel_bins is {} (the weights' mel bins); sous has mel filters for 80 and 128",
                    dims.n_mels
                ),
            )
        })?;
        if 2 * dims.n_audio_ctx > mel::N_FRAMES {
            return Err(invalid(
                &loaded.weights,
                format!(
                    "an audio context of {} positions, more than a 30 s window's {}",
                    dims.n_audio_ctx,
                    mel::N_FRAMES / 2
                ),
            ));
        }
        // OpenAI's layout: the timestamps follow <|notimestamps|>. Multilingual models
        // (51,865 tokens and more) are told the language and the task; English-only ones
        // start from <|startoftranscript|> alone.
        let timestamp_begin = no_timestamps + 1;
        let mut sot_sequence = vec![sot];
        if dims.n_vocab >= 51_865 {
            if let Some(en) = tokenizer.token_to_id("<|en|>") {
                sot_sequence.push(en);
            }
            sot_sequence.push(transcribe);
        }
        for t in sot_sequence.iter().chain([&eot, &no_timestamps, &sot_prev]) {
            if *t as usize >= dims.n_vocab {
                return Err(invalid(
                    &tok_path,
                    format!(
                        "token {t} is outside the model's {} tokens: the tokenizer is not this model's",
                        dims.n_vocab
                    ),
                ));
            }
        }
        let mut suppress = loaded.suppress.always;
        suppress.extend([transcribe, sot, sot_prev]);
        for t in ["<|translate|>", "<|startoflm|>"] {
            suppress.extend(tokenizer.token_to_id(t));
        }
        suppress.extend(no_speech);
        suppress.sort_unstable();
        suppress.dedup();
        let mut suppress_begin = loaded.suppress.begin;
        if suppress_begin.is_empty() {
            // OpenAI's SuppressBlank: no blank and no end of text first.
            suppress_begin.push(eot);
            if let Ok(enc) = tokenizer.encode(" ", false)
                && let [space] = enc.get_ids()
            {
                suppress_begin.push(*space);
            }
        }
        Ok(Self {
            model,
            tokenizer,
            layout,
            dir: dir.to_path_buf(),
            filters,
            specials: Specials {
                eot,
                sot_prev,
                no_speech,
                no_timestamps,
                timestamp_begin,
                sot_sequence,
            },
            suppress,
            suppress_begin,
            stop: None,
            options: Options::default(),
            peak_frames: 0,
        })
    }

    /// The model's sizes.
    pub fn dims(&self) -> &model::Dims {
        &self.model.dims
    }

    /// The folder's layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The normalised log-mel spectrogram of 16 kHz mono samples, `(1, n_mels, frames)`,
    /// frames `samples / 160` (OpenAI's, without the 30 s of padding).
    pub fn mel(&self, pcm: &[f32]) -> Result<Tensor, WhisperError> {
        let n = self.model.dims.n_mels;
        let (mut frames, content, max) = mel::spectrogram(&self.filters, n, pcm);
        frames.truncate(content * n);
        mel::normalise(&mut frames, max);
        let t = Tensor::from_vec(frames, (content, n), &self.model.device)?;
        Ok(t.t()?.contiguous()?.unsqueeze(0)?)
    }

    /// The encoder's output for a window of the spectrogram, `(1, frames / 2, d_model)`.
    pub fn encode(&self, mel: &Tensor) -> Result<Tensor, WhisperError> {
        Ok(self.model.encode(mel)?)
    }

    /// The logits after `tokens` for the window `mel` (tests and tools).
    pub fn logits(&self, mel: &Tensor, tokens: &[u32]) -> Result<Vec<f32>, WhisperError> {
        let audio = self.model.encode(mel)?;
        let mut state = self.model.start(&audio)?;
        let t = self.model.step(&mut state, tokens, &[tokens.len() - 1])?;
        Ok(t.get(0)?.to_vec1()?)
    }

    fn decoder_text(&self) -> impl Fn(&[u32]) -> Result<String, WhisperError> + '_ {
        let tok_path = self.dir.join("tokenizer.json");
        move |ids: &[u32]| {
            self.tokenizer
                .decode(ids, true)
                .map_err(|e| invalid(&tok_path, e.to_string()))
        }
    }

    /// Transcriptions stop (with [`WhisperError::Cancelled`]) once `flag` is set: before the
    /// next 30 s window, or while the audio is read.
    pub fn stop_when(&mut self, flag: Arc<AtomicBool>) {
        self.stop = Some(flag);
    }

    fn stopped(&self) -> bool {
        self.stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
    }

    fn run(
        &self,
        t: &mut Transcription,
        content: Option<usize>,
        progress: &mut dyn FnMut(f64),
    ) -> Result<(), WhisperError> {
        if self.stopped() {
            return Err(WhisperError::Cancelled);
        }
        let text = self.decoder_text();
        let decoder = Decoder {
            model: &self.model,
            specials: &self.specials,
            suppress: &self.suppress,
            suppress_begin: &self.suppress_begin,
            options: &self.options,
            text: &text,
            stop: self.stop.as_deref(),
        };
        t.run(&decoder, content, progress)
    }

    /// Transcribes 16 kHz mono samples into cues.
    pub fn transcribe(&mut self, pcm: &[f32]) -> Result<Vec<Cue>, WhisperError> {
        self.transcribe_with(pcm, &mut |_| {})
    }

    /// Transcribes 16 kHz mono samples; `progress` gets the seconds done after each window.
    pub fn transcribe_with(
        &mut self,
        pcm: &[f32],
        progress: &mut dyn FnMut(f64),
    ) -> Result<Vec<Cue>, WhisperError> {
        if pcm.iter().any(|v| !v.is_finite()) {
            return Err(WhisperError::Failed(
                "the audio has samples that are not finite numbers".into(),
            ));
        }
        let n = self.model.dims.n_mels;
        let (frames, content, max) = mel::spectrogram(&self.filters, n, pcm);
        let mut t = Transcription::new(n, max, self.options.seed);
        t.push(&frames);
        self.run(&mut t, Some(content), progress)?;
        self.peak_frames = t.peak_frames;
        let mut loudness = Loudness::default();
        loudness.push(pcm);
        Ok(finish_cues(t.cues, pcm.len(), &loudness))
    }

    /// Transcribes the audio of any file FFmpeg reads, in 30 s windows as it is decoded:
    /// the memory used does not grow with the file's length (the file is read twice: the
    /// first pass finds the spectrogram's maximum, which OpenAI's normalisation needs).
    /// `progress` gets the seconds done after each window.
    pub fn transcribe_file(
        &mut self,
        path: &Path,
        progress: &mut dyn FnMut(f64),
    ) -> Result<Vec<Cue>, WhisperError> {
        let n = self.model.dims.n_mels;
        let mut first = MelStream::new(&self.filters, n);
        crate::media::audio_stream(path, SAMPLE_RATE as u32, 1, &mut |chunk| {
            if self.stopped() {
                return Err(MediaError::Argument("speech to text was cancelled".into()));
            }
            first.push(chunk, &mut |_| {});
            Ok(())
        })
        .map_err(|e| {
            if self.stopped() {
                WhisperError::Cancelled
            } else {
                e.into()
            }
        })?;
        first.finish(&mut |_| {});
        let mut stream = MelStream::new(&self.filters, n);
        let mut t = Transcription::new(n, first.max, self.options.seed);
        let mut samples = 0usize;
        let mut loudness = Loudness::default();
        // A window that fails stops the decoding; its own error is the one reported.
        let mut failed: Option<WhisperError> = None;
        let decoded = crate::media::audio_stream(path, SAMPLE_RATE as u32, 1, &mut |chunk| {
            samples += chunk.len();
            loudness.push(chunk);
            stream.push(chunk, &mut |f| t.push(f));
            self.run(&mut t, None, progress).map_err(|e| {
                failed = Some(e);
                MediaError::Argument("speech to text stopped".into())
            })
        });
        if let Some(e) = failed {
            return Err(e);
        }
        decoded?;
        let content = stream.finish(&mut |f| t.push(f));
        self.run(&mut t, Some(content), progress)?;
        self.peak_frames = t.peak_frames;
        Ok(finish_cues(t.cues, samples, &loudness))
    }
}

/// The audio's loudness in 10 ms frames (dB of the RMS, full scale 0), for trimming cues to
/// the speech in them: Whisper's segment timestamps often run on over the silence after the
/// words (0-10 s for 1.9 s of speech).
#[derive(Debug, Default)]
struct Loudness {
    db: Vec<f32>,
    sum: f64,
    count: usize,
}

/// Samples a loudness frame (10 ms at 16 kHz).
const LOUDNESS_FRAME: usize = SAMPLE_RATE / 100;
/// A frame is speech when it is within this many dB of the loudest frame of the audio...
const SPEECH_BELOW_PEAK_DB: f32 = 35.0;
/// ...and louder than this (dBFS): near-silent audio has no speech to trim to.
const SPEECH_FLOOR_DB: f32 = -55.0;
/// Kept around the speech a cue is trimmed to (seconds).
const SPEECH_PAD_SECS: f64 = 0.2;

impl Loudness {
    fn push(&mut self, samples: &[f32]) {
        for &s in samples {
            self.sum += f64::from(s) * f64::from(s);
            self.count += 1;
            if self.count == LOUDNESS_FRAME {
                let rms = (self.sum / self.count as f64).sqrt();
                self.db.push((20.0 * rms.max(1e-10).log10()) as f32);
                self.sum = 0.0;
                self.count = 0;
            }
        }
    }

    /// The first and last speech frame's times within `[start, end]`, if any.
    fn speech_within(&self, start: f64, end: f64) -> Option<(f64, f64)> {
        let peak = self.db.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let threshold = (peak - SPEECH_BELOW_PEAK_DB).max(SPEECH_FLOOR_DB);
        let frame_secs = LOUDNESS_FRAME as f64 / SAMPLE_RATE as f64;
        let from = ((start / frame_secs).floor().max(0.0) as usize).min(self.db.len());
        let to = ((end / frame_secs).ceil().max(0.0) as usize).min(self.db.len());
        let loud = |i: &usize| self.db[*i] >= threshold;
        let first = (from..to).find(loud)?;
        let last = (from..to).rev().find(loud)?;
        Some((first as f64 * frame_secs, (last + 1) as f64 * frame_secs))
    }
}

/// Cues end within the audio, are trimmed to the speech in them (with a little room), and
/// empty ones go. A cue with no loud frame at all keeps its times (its words are kept).
fn finish_cues(mut cues: Vec<Cue>, samples: usize, loudness: &Loudness) -> Vec<Cue> {
    let end = samples as f64 / SAMPLE_RATE as f64;
    for c in &mut cues {
        c.end_secs = c.end_secs.min(end);
        if let Some((first, last)) = loudness.speech_within(c.start_secs, c.end_secs) {
            c.start_secs = c.start_secs.max(first - SPEECH_PAD_SECS);
            c.end_secs = c.end_secs.min(last + SPEECH_PAD_SECS);
        }
    }
    cues.retain(|c| c.end_secs > c.start_secs && !c.text.is_empty());
    cues
}

/// The Whisper folder and the audio file a transcription failed on, with why.
pub fn transcribe_error(dir: &Path, audio: &Path, e: &WhisperError) -> String {
    match e {
        WhisperError::Invalid { .. } | WhisperError::Media(_) => e.to_string(),
        WhisperError::Model(m) => format!(
            "transcribing {} with the Whisper weights in {} failed: {m}",
            audio.display(),
            dir.display()
        ),
        WhisperError::Failed(m) => format!(
            "transcribing {} with the Whisper weights in {} failed: {m}",
            audio.display(),
            dir.display()
        ),
        WhisperError::Cancelled => {
            format!("the transcription of {} was cancelled", audio.display())
        }
    }
}

/// A tiny Whisper with seeded random weights and a word-level tokenizer laid out like
/// Whisper's, written to `dir` in the Hugging Face layout: its transcriptions are noise. It
/// exercises the loading and decoding code (the tests) and the studio's speech-to-text flow
/// without real weights.
pub fn write_tiny_random(dir: &Path) -> Result<(), WhisperError> {
    tiny::tiny_whisper(dir, &tiny::SPECIALS, Layout::HuggingFace).map(|_| ())
}

/// The same tiny model in the CTranslate2 layout.
pub fn write_tiny_random_ct2(dir: &Path) -> Result<(), WhisperError> {
    tiny::tiny_whisper(dir, &tiny::SPECIALS, Layout::CTranslate2).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::tiny::{SPECIALS, tiny_config, tiny_whisper};
    use super::*;

    fn tone(secs: f64) -> Vec<f32> {
        (0..(secs * 16_000.0) as usize)
            .map(|i| 0.3 * (i as f32 * 300.0 * std::f32::consts::TAU / 16_000.0).sin())
            .collect()
    }

    fn load(dir: &Path) -> Result<Whisper, String> {
        Whisper::load(dir, &Device::Cpu).map_err(|e| e.to_string())
    }

    #[test]
    fn a_stopped_transcription_ends_as_cancelled() {
        let dir = tempfile::tempdir().unwrap();
        write_tiny_random(dir.path()).unwrap();
        let mut w = load(dir.path()).unwrap();
        let stop = Arc::new(AtomicBool::new(true));
        w.stop_when(Arc::clone(&stop));
        assert!(matches!(
            w.transcribe(&tone(2.0)),
            Err(WhisperError::Cancelled)
        ));
        stop.store(false, Ordering::Relaxed);
        assert!(w.transcribe(&tone(2.0)).is_ok());
    }

    #[test]
    fn cues_are_trimmed_to_the_speech_in_them() {
        // 1.9 s of sound after 0.5 s of quiet, then quiet to 10 s; Whisper said 0-10 s.
        let mut pcm = vec![0.0005f32; 8_000];
        pcm.extend(tone(1.9));
        pcm.resize(160_000, 0.0005);
        let mut loudness = Loudness::default();
        loudness.push(&pcm);
        let cue = |a: f64, b: f64, text: &str| Cue {
            start_secs: a,
            end_secs: b,
            text: text.into(),
        };
        let cues = finish_cues(
            vec![cue(0.0, 10.0, "take the bowl"), cue(8.0, 12.0, "um")],
            pcm.len(),
            &loudness,
        );
        assert!((cues[0].start_secs - 0.3).abs() < 0.011, "{cues:?}");
        assert!((cues[0].end_secs - 2.6).abs() < 0.011, "{cues:?}");
        // A cue over quiet alone keeps its times (its words are not thrown away), within
        // the audio.
        assert_eq!((cues[1].start_secs, cues[1].end_secs), (8.0, 10.0));
        // Silence throughout: nothing is speech, nothing is trimmed.
        let mut quiet = Loudness::default();
        quiet.push(&vec![0.0; 32_000]);
        let kept = finish_cues(vec![cue(0.0, 2.0, "hello")], 32_000, &quiet);
        assert_eq!((kept[0].start_secs, kept[0].end_secs), (0.0, 2.0));
    }

    fn max_diff(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    }

    /// Both models' logits after the same tokens for a window holding 2 s of a tone.
    fn both_logits(a: &Whisper, b: &Whisper) -> (Vec<f32>, Vec<f32>) {
        let mel = a.mel(&tone(2.0)).unwrap();
        let window = Tensor::zeros((1, 80, 3000), candle_core::DType::F32, &Device::Cpu)
            .unwrap()
            .slice_assign(&[0..1, 0..80, 0..200], &mel)
            .unwrap();
        let tokens = [a.specials.sot_sequence[0], 1, 2, 3];
        (
            a.logits(&window, &tokens).unwrap(),
            b.logits(&window, &tokens).unwrap(),
        )
    }

    fn load_err(dir: &Path) -> String {
        match Whisper::load(dir, &Device::Cpu) {
            Ok(_) => panic!("{} loaded", dir.display()),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_tiny_random_whisper_loads_and_runs_with_the_right_shapes() {
        let dir = tempfile::tempdir().unwrap();
        write_tiny_random(dir.path()).unwrap();
        let mut w = load(dir.path()).unwrap();
        assert_eq!(w.layout(), Layout::HuggingFace);
        assert_eq!(w.dims().n_audio_state, 16);
        let pcm = tone(1.0);
        let mel = w.mel(&pcm).unwrap();
        assert_eq!(mel.dims3().unwrap(), (1, 80, 100));
        let out = w.encode(&mel).unwrap();
        assert_eq!(out.dims3().unwrap(), (1, 50, 16));
        let cues = w.transcribe(&pcm).unwrap();
        for c in &cues {
            assert!(
                0.0 <= c.start_secs && c.start_secs < c.end_secs && c.end_secs <= 1.0 + 1e-9,
                "{c:?}"
            );
            assert!(!c.text.contains("<|"), "special tokens are not text: {c:?}");
        }
        // Seeded weights and sampling: the same transcription twice.
        assert_eq!(w.transcribe(&pcm).unwrap(), cues);
        // Silence and nothing are no text, not an error.
        assert!(w.transcribe(&[]).unwrap().is_empty());
        assert!(w.transcribe(&[f32::NAN; 10]).is_err());
    }

    #[test]
    fn both_layouts_of_the_same_weights_give_the_same_logits() {
        let hf = tempfile::tempdir().unwrap();
        let ct = tempfile::tempdir().unwrap();
        write_tiny_random(hf.path()).unwrap();
        write_tiny_random_ct2(ct.path()).unwrap();
        let a = load(hf.path()).unwrap();
        let b = load(ct.path()).unwrap();
        assert_eq!(b.layout(), Layout::CTranslate2);
        assert_eq!(a.dims(), b.dims());
        let (la, lb) = both_logits(&a, &b);
        let diff = max_diff(&la, &lb);
        assert!(diff < 1e-4, "{diff}");
    }

    #[test]
    fn int8_ctranslate2_weights_are_scaled_back_close_to_the_float_ones() {
        let f = tempfile::tempdir().unwrap();
        let q = tempfile::tempdir().unwrap();
        write_tiny_random_ct2(f.path()).unwrap();
        tiny::tiny_whisper_as(q.path(), &SPECIALS, Layout::CTranslate2, true).unwrap();
        let file = ct2::Ct2File::open(&q.path().join("model.bin")).unwrap();
        let w = file.variable("encoder/conv1/weight").unwrap();
        assert_eq!(w.dtype, ct2::Ct2Type::I8);
        let a = load(f.path()).unwrap();
        let b = load(q.path()).unwrap();
        let (la, lb) = both_logits(&a, &b);
        let top = la.iter().fold(0f32, |m, v| m.max(v.abs()));
        let diff = max_diff(&la, &lb);
        assert!(diff > 0.0 && diff < 0.05 * top, "{diff} of {top}");
    }

    #[test]
    fn the_decoder_cache_gives_the_logits_of_the_whole_sequence() {
        let dir = tempfile::tempdir().unwrap();
        write_tiny_random(dir.path()).unwrap();
        let w = load(dir.path()).unwrap();
        let mel = Tensor::zeros((1, 80, 3000), candle_core::DType::F32, &Device::Cpu).unwrap();
        let audio = w.model.encode(&mel).unwrap();
        let tokens = [w.specials.sot_sequence[0], 1, 4, 2, 5, 3];
        let mut all = w.model.start(&audio).unwrap();
        let whole: Vec<f32> = w
            .model
            .step(&mut all, &tokens, &[tokens.len() - 1])
            .unwrap()
            .get(0)
            .unwrap()
            .to_vec1()
            .unwrap();
        let mut one = w.model.start(&audio).unwrap();
        w.model.step(&mut one, &tokens[..2], &[1]).unwrap();
        let mut last = Vec::new();
        for &t in &tokens[2..] {
            last = w
                .model
                .step(&mut one, &[t], &[0])
                .unwrap()
                .get(0)
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
        }
        let diff = max_diff(&whole, &last);
        assert!(diff < 1e-4, "{diff}");
    }

    #[test]
    fn a_file_is_transcribed_as_its_samples_are() {
        let dir = tempfile::tempdir().unwrap();
        write_tiny_random(dir.path()).unwrap();
        let mut w = load(dir.path()).unwrap();
        let pcm: Vec<f32> = tone(3.0)
            .iter()
            .enumerate()
            .map(|(i, v)| v * (1.0 + (i as f32 / 4000.0).sin()) * 0.5)
            .collect();
        let wav = dir.path().join("speech.wav");
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: 16_000,
            bits_per_sample: 32,
            sample_format: hound::SampleFormat::Float,
        };
        let mut writer = hound::WavWriter::create(&wav, spec).unwrap();
        for v in &pcm {
            writer.write_sample(*v).unwrap();
        }
        writer.finalize().unwrap();
        let mut seen = Vec::new();
        let from_file = w.transcribe_file(&wav, &mut |s| seen.push(s)).unwrap();
        assert_eq!(from_file, w.transcribe(&pcm).unwrap());
        assert_eq!(seen.last().copied(), Some(3.0));
        let missing = w
            .transcribe_file(&dir.path().join("nothing.wav"), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(missing.contains("nothing.wav"), "{missing}");
    }

    #[test]
    fn a_long_file_is_transcribed_in_windows_with_bounded_memory() {
        let dir = tempfile::tempdir().unwrap();
        write_tiny_random(dir.path()).unwrap();
        let mut w = load(dir.path()).unwrap();
        w.options.temperatures = vec![0.0];
        // Ten minutes: a quiet hum with a louder tone every ten seconds.
        let wav = dir.path().join("long.wav");
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: 16_000,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let mut writer = hound::WavWriter::create(&wav, spec).unwrap();
        for i in 0..600 * 16_000u32 {
            let loud = (i / 16_000) % 10 < 3;
            let a = if loud { 0.3 } else { 0.01 };
            let v = a * (i as f32 * 440.0 * std::f32::consts::TAU / 16_000.0).sin();
            writer.write_sample((v * 32767.0) as i16).unwrap();
        }
        writer.finalize().unwrap();
        let mut last = 0.0;
        let cues = w
            .transcribe_file(&wav, &mut |s| {
                assert!(s >= last);
                last = s;
            })
            .unwrap();
        assert_eq!(last, 600.0);
        assert!(cues.iter().all(|c| c.end_secs <= 600.0));
        // At most a window and a second of audio (the decoder's piece) at a time, not the
        // 60,000 frames of the whole file.
        assert!(w.peak_frames <= 3_000 + 2 * 100 + 200, "{}", w.peak_frames);
    }

    #[test]
    fn whisper_folders_of_the_wrong_layout_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let e = load_err(&dir.path().join("nope"));
        assert!(e.contains("no such Whisper folder"), "{e}");
        let e = load_err(dir.path());
        assert!(
            e.contains("model.safetensors") && e.contains("model.bin"),
            "{e}"
        );

        let vocab_size = tiny_whisper(dir.path(), &SPECIALS, Layout::HuggingFace).unwrap();
        // The config disagrees with the weights.
        std::fs::write(
            dir.path().join("config.json"),
            tiny_config(vocab_size, 32).to_string(),
        )
        .unwrap();
        let e = load_err(dir.path());
        assert!(
            e.contains("model.safetensors") && e.contains("layout") && e.contains("d_model"),
            "{e}"
        );
        // Heads that do not divide the width.
        let mut c = tiny_config(vocab_size, 16);
        c["encoder_attention_heads"] = 3.into();
        std::fs::write(dir.path().join("config.json"), c.to_string()).unwrap();
        let e = load_err(dir.path());
        assert!(e.contains("config.json") && e.contains("head count"), "{e}");

        // A tokenizer that is not Whisper's.
        let other = tempfile::tempdir().unwrap();
        tiny_whisper(other.path(), &SPECIALS[..4], Layout::HuggingFace).unwrap();
        let e = load_err(other.path());
        assert!(
            e.contains("tokenizer.json") && e.contains("<|transcribe|>"),
            "{e}"
        );

        // Weights that are not safetensors.
        std::fs::write(
            dir.path().join("config.json"),
            tiny_config(vocab_size, 16).to_string(),
        )
        .unwrap();
        std::fs::write(dir.path().join("model.safetensors"), b"not weights").unwrap();
        let e = load_err(dir.path());
        assert!(e.contains("model.safetensors"), "{e}");
        std::fs::remove_file(dir.path().join("config.json")).unwrap();
        let e = load_err(dir.path());
        assert!(e.contains("config.json") && e.contains("missing"), "{e}");
    }

    #[test]
    fn damaged_ctranslate2_models_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        write_tiny_random_ct2(dir.path()).unwrap();
        let bin = dir.path().join("model.bin");
        let good = std::fs::read(&bin).unwrap();
        // Truncated.
        std::fs::write(&bin, &good[..good.len() / 2]).unwrap();
        let e = load_err(dir.path());
        assert!(e.contains("model.bin") && e.contains("truncated"), "{e}");
        // Another spec.
        let mut other = good.clone();
        let at = other.windows(11).position(|w| w == b"WhisperSpec").unwrap();
        other[at..at + 11].copy_from_slice(b"TransformrS");
        std::fs::write(&bin, &other).unwrap();
        let e = load_err(dir.path());
        assert!(
            e.contains("TransformrS") && e.contains("not WhisperSpec"),
            "{e}"
        );
        // Another binary version.
        let mut v = good.clone();
        v[0] = 9;
        std::fs::write(&bin, &v).unwrap();
        let e = load_err(dir.path());
        assert!(e.contains("binary version 9"), "{e}");
        // Not a model at all.
        std::fs::write(&bin, b"\x06\0\0\0garbage").unwrap();
        assert!(load_err(dir.path()).contains("model.bin"));
        // A folder named model.bin is not the weights.
        std::fs::remove_file(&bin).unwrap();
        std::fs::create_dir(&bin).unwrap();
        let e = load_err(dir.path());
        assert!(
            e.contains("model.safetensors") && e.contains("model.bin"),
            "{e}"
        );
    }

    #[test]
    fn the_shipped_mel_filters_have_whispers_shape() {
        for n in [80, 128] {
            let f = mel_filters(n).unwrap();
            assert_eq!(f.len(), n * (mel::N_FFT / 2 + 1));
            assert!(f.iter().all(|w| w.is_finite() && *w >= 0.0));
            // Every bank has weight, and the banks rise in frequency.
            let peak = |row: usize| {
                let r = &f[row * 201..(row + 1) * 201];
                r.iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .unwrap()
                    .0
            };
            assert!((0..n).all(|r| f[r * 201..(r + 1) * 201].iter().sum::<f32>() > 0.0));
            assert!(peak(n - 1) > peak(n / 2) && peak(n / 2) > peak(0));
        }
        assert!(mel_filters(64).is_none());
    }
}
