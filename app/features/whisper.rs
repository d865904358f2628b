//! Speech to text with user-supplied Whisper weights (candle-transformers' Whisper): a
//! teacher's recorded narration becomes subtitle cues.
//!
//! The weights are not shipped. A Whisper folder holds the files of a Hugging Face Whisper
//! checkpoint (e.g. `openai/whisper-tiny.en`): `config.json`, `model.safetensors` and
//! `tokenizer.json`. The log-mel filter banks are shipped with sous (`whisper_mel_80.bytes`,
//! `whisper_mel_128.bytes`: `librosa.filters.mel(sr=16000, n_fft=400, n_mels=N)`, the
//! matrices of OpenAI's `mel_filters.npz`, as little-endian f32).

use std::path::{Path, PathBuf};

use candle_core::{D, DType, Device, IndexOp, Tensor};
use candle_nn::VarBuilder;
use candle_transformers::models::whisper::{self as m, Config};
use tokenizers::Tokenizer;

use crate::media::subtitles::Cue;

/// The files a Whisper folder must hold.
pub const WHISPER_FILES: [&str; 3] = ["config.json", "model.safetensors", "tokenizer.json"];

const MEL_80: &[u8] = include_bytes!("data/whisper_mel_80.bytes");
const MEL_128: &[u8] = include_bytes!("data/whisper_mel_128.bytes");

/// Seconds per timestamp token.
const TIMESTAMP_SECS: f64 = 0.02;

/// Why Whisper could not be loaded or run. Every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum WhisperError {
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("speech to text: {0}")]
    Model(#[from] candle_core::Error),
}

fn invalid(path: &Path, message: impl Into<String>) -> WhisperError {
    WhisperError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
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
    model: m::model::Whisper,
    pub config: Config,
    tokenizer: Tokenizer,
    /// The folder the model came from (named in errors).
    dir: PathBuf,
    filters: Vec<f32>,
    device: Device,
    /// The tokens every transcription starts with.
    prompt: Vec<u32>,
    eot: u32,
    timestamp_begin: u32,
    suppress: Vec<u32>,
}

impl Whisper {
    /// Loads the folder's `config.json`, `model.safetensors` and `tokenizer.json`.
    pub fn load(dir: &Path, device: &Device) -> Result<Self, WhisperError> {
        if !dir.is_dir() {
            return Err(invalid(dir, "no such Whisper folder"));
        }
        for f in WHISPER_FILES {
            if !dir.join(f).is_file() {
                return Err(invalid(
                    &dir.join(f),
                    format!(
                        "missing: a Whisper folder holds {} (the files of a Hugging Face Whisper checkpoint such as openai/whisper-tiny.en)",
                        WHISPER_FILES.join(", ")
                    ),
                ));
            }
        }
        let config_path = dir.join("config.json");
        let text = crate::fsutil::read_text(&config_path)
            .map_err(|e| invalid(&config_path, e.to_string()))?;
        let config: Config = serde_json::from_str(&text)
            .map_err(|e| invalid(&config_path, format!("not a Whisper config: {e}")))?;
        let filters = mel_filters(config.num_mel_bins).ok_or_else(|| {
            invalid(
                &config_path,
                format!(
                    "num_mel_bins is {}; sous has mel filters for 80 and 128",
                    config.num_mel_bins
                ),
            )
        })?;
        if config.d_model == 0
            || config.encoder_attention_heads == 0
            || config.decoder_attention_heads == 0
            || !config
                .d_model
                .is_multiple_of(config.encoder_attention_heads)
            || !config
                .d_model
                .is_multiple_of(config.decoder_attention_heads)
        {
            return Err(invalid(
                &config_path,
                "d_model must be a positive multiple of the attention heads",
            ));
        }
        let tok_path = dir.join("tokenizer.json");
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
        let sot = id(m::SOT_TOKEN)?;
        let transcribe = id(m::TRANSCRIBE_TOKEN)?;
        let eot = id(m::EOT_TOKEN)?;
        let no_timestamps = id(m::NO_TIMESTAMPS_TOKEN)?;
        // OpenAI's layout: the timestamps follow <|notimestamps|>. Multilingual models
        // (51,865 tokens and more) are told the language and the task; English-only ones
        // start from <|startoftranscript|> alone.
        let timestamp_begin = no_timestamps + 1;
        let mut prompt = vec![sot];
        if config.vocab_size >= 51_865 {
            if let Some(en) = tokenizer.token_to_id("<|en|>") {
                prompt.push(en);
            }
            prompt.push(transcribe);
        }
        if let Some(&t) = prompt.iter().find(|&&t| t as usize >= config.vocab_size) {
            return Err(invalid(
                &tok_path,
                format!(
                    "token {t} is outside the model's {} tokens: the tokenizer is not this model's",
                    config.vocab_size
                ),
            ));
        }
        let weights = dir.join("model.safetensors");
        // SAFETY: the file is mapped read-only; sous does not change it while it is mapped.
        let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[&weights], m::DTYPE, device) }
            .map_err(|e| invalid(&weights, format!("cannot read the weights: {e}")))?;
        let model = m::model::Whisper::load(&vb, config.clone()).map_err(|e| {
            invalid(
                &weights,
                format!("the weights do not have the layout config.json describes: {e}"),
            )
        })?;
        let mut suppress = config.suppress_tokens.clone();
        suppress.push(no_timestamps);
        suppress.push(sot);
        suppress.push(transcribe);
        Ok(Self {
            model,
            config,
            tokenizer,
            dir: dir.to_path_buf(),
            filters,
            device: device.clone(),
            prompt,
            eot,
            timestamp_begin,
            suppress,
        })
    }

    /// The log-mel spectrogram of 16 kHz mono samples, `(1, n_mels, frames)`.
    pub fn mel(&self, pcm: &[f32]) -> Result<Tensor, WhisperError> {
        let mel = m::audio::pcm_to_mel(&self.config, pcm, &self.filters);
        let n_mels = self.config.num_mel_bins;
        let frames = mel.len() / n_mels;
        Ok(Tensor::from_vec(mel, (1, n_mels, frames), &self.device)?)
    }

    /// The encoder's output for one window of the spectrogram, `(1, frames / 2, d_model)`.
    pub fn encode(&mut self, mel: &Tensor) -> Result<Tensor, WhisperError> {
        Ok(self.model.encoder.forward(mel, true)?)
    }

    /// Transcribes 16 kHz mono samples into cues (greedy decoding with timestamps, in
    /// windows of 30 s).
    pub fn transcribe(&mut self, pcm: &[f32]) -> Result<Vec<Cue>, WhisperError> {
        let mel = self.mel(pcm)?;
        let content_frames = pcm.len() / m::HOP_LENGTH;
        let mut cues = Vec::new();
        let mut seek = 0;
        while seek < content_frames {
            let size = (content_frames - seek).min(m::N_FRAMES);
            let window = mel.narrow(2, seek, size)?;
            let offset = (seek * m::HOP_LENGTH) as f64 / m::SAMPLE_RATE as f64;
            let window_secs = (size * m::HOP_LENGTH) as f64 / m::SAMPLE_RATE as f64;
            let tokens = self.decode_window(&window)?;
            cues.extend(self.cues_of(&tokens, offset, window_secs)?);
            seek += size;
        }
        Ok(cues)
    }

    fn decode_window(&mut self, mel: &Tensor) -> Result<Vec<u32>, WhisperError> {
        let audio = self.model.encoder.forward(mel, true)?;
        let mut tokens = self.prompt.clone();
        let budget = self.config.max_target_positions / 2;
        let vocab = self.config.vocab_size;
        let mut mask = vec![0f32; vocab];
        for &t in &self.suppress {
            if (t as usize) < vocab {
                mask[t as usize] = f32::NEG_INFINITY;
            }
        }
        // The first token is a timestamp within the first second (OpenAI's
        // max_initial_timestamp).
        let first: Vec<f32> = (0..vocab as u32)
            .map(|t| {
                let initial = t >= self.timestamp_begin && t <= self.timestamp_begin + 50;
                if initial { 0.0 } else { f32::NEG_INFINITY }
            })
            .collect();
        let has_initial = first.contains(&0.0);
        let first = Tensor::from_vec(first, vocab, &self.device)?;
        let mask = Tensor::from_vec(mask, vocab, &self.device)?;
        for i in 0..budget {
            let mask = if i == 0 && has_initial { &first } else { &mask };
            let input = Tensor::new(tokens.as_slice(), &self.device)?.unsqueeze(0)?;
            let ys = self.model.decoder.forward(&input, &audio, i == 0)?;
            let (_, len, _) = ys.dims3()?;
            let logits = self
                .model
                .decoder
                .final_linear(&ys.i((..1, len - 1..))?)?
                .i(0)?
                .i(0)?
                .to_dtype(DType::F32)?
                .broadcast_add(mask)?;
            let next = logits.argmax(D::Minus1)?.to_scalar::<u32>()?;
            if next == self.eot {
                break;
            }
            tokens.push(next);
        }
        Ok(tokens[self.prompt.len()..].to_vec())
    }

    /// Text between timestamp tokens becomes a cue, from the last timestamp before it to
    /// the next; text after the last timestamp runs to the end of the window.
    fn cues_of(
        &self,
        tokens: &[u32],
        offset: f64,
        window_secs: f64,
    ) -> Result<Vec<Cue>, WhisperError> {
        let tok_path = self.dir.join("tokenizer.json");
        let decode = |ids: &[u32]| -> Result<String, WhisperError> {
            self.tokenizer
                .decode(ids, true)
                .map(|s| s.trim().to_string())
                .map_err(|e| invalid(&tok_path, e.to_string()))
        };
        let at = |secs: f64| offset + secs.clamp(0.0, window_secs);
        let mut cues = Vec::new();
        let mut last: Option<f64> = None;
        let mut text: Vec<u32> = Vec::new();
        let mut flush = |text: &mut Vec<u32>, start: f64, end: f64| -> Result<(), WhisperError> {
            let words = decode(text)?;
            text.clear();
            if !words.is_empty() && end > start {
                cues.push(Cue {
                    start_secs: start,
                    end_secs: end,
                    text: words,
                });
            }
            Ok(())
        };
        for &t in tokens {
            if t >= self.timestamp_begin {
                let secs = f64::from(t - self.timestamp_begin) * TIMESTAMP_SECS;
                if !text.is_empty() {
                    flush(&mut text, at(last.unwrap_or(0.0)), at(secs))?;
                }
                last = Some(secs);
            } else {
                text.push(t);
            }
        }
        if !text.is_empty() {
            flush(&mut text, at(last.unwrap_or(0.0)), offset + window_secs)?;
        }
        Ok(cues)
    }
}

/// The Whisper folder and the audio file a transcription failed on, with why.
pub fn transcribe_error(dir: &Path, audio: &Path, e: &WhisperError) -> String {
    match e {
        WhisperError::Invalid { .. } => e.to_string(),
        WhisperError::Model(m) => format!(
            "transcribing {} with the Whisper weights in {} failed: {m}",
            audio.display(),
            dir.display()
        ),
    }
}

/// A tiny Whisper with seeded random weights and a word-level tokenizer laid out like
/// Whisper's, written to `dir`: its transcriptions are noise. It exercises the loading and
/// decoding code (the tests) and the studio's speech-to-text flow without real weights.
pub fn write_tiny_random(dir: &Path) -> Result<(), WhisperError> {
    std::fs::create_dir_all(dir).map_err(|e| invalid(dir, e.to_string()))?;
    tiny::tiny_whisper(dir, &tiny::SPECIALS).map(|_| ())
}

mod tiny {
    use super::*;
    use candle_nn::VarMap;
    use rand::{Rng, SeedableRng};
    use std::collections::HashMap;
    use tokenizers::AddedToken;
    use tokenizers::models::wordlevel::WordLevel;

    pub const SPECIALS: [&str; 9] = [
        "<|endoftext|>",
        "<|startoftranscript|>",
        "<|en|>",
        "<|translate|>",
        "<|transcribe|>",
        "<|startoflm|>",
        "<|startofprev|>",
        "<|nocaptions|>",
        "<|notimestamps|>",
    ];

    pub fn tiny_config(vocab_size: usize, d_model: usize) -> serde_json::Value {
        serde_json::json!({
            "num_mel_bins": 80,
            "max_source_positions": 1500,
            "d_model": d_model,
            "encoder_attention_heads": 2,
            "encoder_layers": 1,
            "vocab_size": vocab_size,
            "max_target_positions": 64,
            "decoder_attention_heads": 2,
            "decoder_layers": 1,
            "suppress_tokens": []
        })
    }

    /// A Whisper folder with a tiny, randomly initialised model (seeded) and a word-level
    /// tokenizer laid out like Whisper's: words, then the special tokens, then timestamps.
    /// Returns the vocabulary size.
    pub fn tiny_whisper(dir: &Path, specials: &[&str]) -> Result<usize, WhisperError> {
        let fail = |file: &str, e: &dyn std::fmt::Display| invalid(&dir.join(file), e.to_string());
        let words = ["[UNK]", "take", "the", "bowl", "pour", "milk"];
        let mut vocab: HashMap<String, u32> = HashMap::new();
        for (i, w) in words.iter().chain(specials).enumerate() {
            vocab.insert(w.to_string(), i as u32);
        }
        let n = vocab.len();
        let model = WordLevel::builder()
            .vocab(vocab.into_iter().collect())
            .unk_token("[UNK]".into())
            .build()
            .map_err(|e| fail("tokenizer.json", &e))?;
        let mut tokenizer = Tokenizer::new(model);
        let added: Vec<AddedToken> = specials
            .iter()
            .map(|t| AddedToken::from(t.to_string(), true))
            .collect();
        tokenizer
            .add_special_tokens(added)
            .map_err(|e| fail("tokenizer.json", &e))?;
        tokenizer
            .save(dir.join("tokenizer.json"), false)
            .map_err(|e| fail("tokenizer.json", &e))?;
        let vocab_size = n + 1501;
        let config = tiny_config(vocab_size, 16);
        std::fs::write(dir.join("config.json"), config.to_string())
            .map_err(|e| fail("config.json", &e))?;
        let cfg: Config = serde_json::from_value(config).map_err(|e| fail("config.json", &e))?;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        m::model::Whisper::load(&vb, cfg)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        {
            let data = varmap
                .data()
                .lock()
                .map_err(|e| fail("model.safetensors", &e))?;
            let mut names: Vec<&String> = data.keys().collect();
            names.sort();
            for name in names {
                let var = &data[name];
                let values: Vec<f32> = (0..var.elem_count())
                    .map(|_| rng.random_range(-0.3f32..0.3))
                    .collect();
                var.set(&Tensor::from_vec(values, var.shape(), &Device::Cpu)?)?;
            }
        }
        varmap
            .save(dir.join("model.safetensors"))
            .map_err(|e| fail("model.safetensors", &e))?;
        Ok(vocab_size)
    }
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

    #[test]
    fn a_tiny_random_whisper_loads_and_runs_with_the_right_shapes() {
        let dir = tempfile::tempdir().unwrap();
        tiny_whisper(dir.path(), &SPECIALS).unwrap();
        let mut w = Whisper::load(dir.path(), &Device::Cpu).unwrap();
        let pcm = tone(1.0);
        let mel = w.mel(&pcm).unwrap();
        let (b, n_mels, frames) = mel.dims3().unwrap();
        assert_eq!((b, n_mels), (1, 80));
        assert!(frames >= 100, "{frames}");
        let out = w.encode(&mel.narrow(2, 0, 100).unwrap()).unwrap();
        assert_eq!(out.dims3().unwrap(), (1, 50, 16));
        let cues = w.transcribe(&pcm).unwrap();
        for c in &cues {
            assert!(
                0.0 <= c.start_secs && c.start_secs < c.end_secs && c.end_secs <= 1.0 + 1e-9,
                "{c:?}"
            );
            assert!(!c.text.contains("<|"), "special tokens are not text: {c:?}");
        }
        // Seeded weights: the same transcription twice.
        assert_eq!(w.transcribe(&pcm).unwrap(), cues);
    }

    #[test]
    fn whisper_folders_of_the_wrong_layout_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let missing = Whisper::load(dir.path(), &Device::Cpu)
            .err()
            .unwrap()
            .to_string();
        assert!(
            missing.contains("config.json") && missing.contains("missing"),
            "{missing}"
        );

        let vocab_size = tiny_whisper(dir.path(), &SPECIALS).unwrap();
        // The config disagrees with the weights.
        std::fs::write(
            dir.path().join("config.json"),
            tiny_config(vocab_size, 32).to_string(),
        )
        .unwrap();
        let e = Whisper::load(dir.path(), &Device::Cpu)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("model.safetensors") && e.contains("layout"),
            "{e}"
        );

        // Filters for an unusual mel count are not shipped.
        let mut c = tiny_config(vocab_size, 16);
        c["num_mel_bins"] = 64.into();
        std::fs::write(dir.path().join("config.json"), c.to_string()).unwrap();
        let e = Whisper::load(dir.path(), &Device::Cpu)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("config.json") && e.contains("num_mel_bins is 64"),
            "{e}"
        );

        // A tokenizer that is not Whisper's.
        let other = tempfile::tempdir().unwrap();
        tiny_whisper(other.path(), &SPECIALS[..4]).unwrap();
        let e = Whisper::load(other.path(), &Device::Cpu)
            .err()
            .unwrap()
            .to_string();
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
        let e = Whisper::load(dir.path(), &Device::Cpu)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("model.safetensors"), "{e}");
    }

    #[test]
    fn the_shipped_mel_filters_have_whispers_shape() {
        for n in [80, 128] {
            let f = mel_filters(n).unwrap();
            assert_eq!(f.len(), n * (m::N_FFT / 2 + 1));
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
