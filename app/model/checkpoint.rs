//! Checkpoints: a folder with `model.safetensors` (every parameter by name), `config.json`
//! and `vocab.json`. Loading checks the shapes against the configuration and refuses NaN or
//! infinite weights.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::layers::all_finite;
use super::memory::{MEMORY_FILE, MemoryError, NarrationMemory};
use super::net::{FeatureStats, InputStats};
use super::{Model, ModelConfig, Vocabularies};
use crate::fsutil::{self, AtomicOptions, FileError};

pub const WEIGHTS_FILE: &str = "model.safetensors";
pub const CONFIG_FILE: &str = "config.json";
pub const VOCAB_FILE: &str = "vocab.json";

/// A checkpoint that cannot be written or used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

impl From<MemoryError> for CheckpointError {
    fn from(e: MemoryError) -> Self {
        match e {
            MemoryError::File(f) => CheckpointError::File(f),
            MemoryError::Invalid { path, message } => CheckpointError::Invalid { path, message },
        }
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> CheckpointError {
    CheckpointError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    format: String,
    id: String,
    #[serde(default)]
    classifier_trained: bool,
    config: ModelConfig,
}

const FORMAT: &str = "sous.model/1";

/// Tensors under this prefix are the input standardisation (`InputStats`), not parameters.
const STATS_PREFIX: &str = "stats.";

/// Writes the model to `dir` (each file atomically).
pub fn save(model: &Model, dir: &Path) -> Result<(), CheckpointError> {
    std::fs::create_dir_all(dir).map_err(|e| FileError::new(dir, "cannot create the folder", e))?;
    let mut tensors: std::collections::HashMap<String, Tensor> = model
        .params
        .named()
        .into_iter()
        .map(|(k, v)| (k, v.as_tensor().clone()))
        .collect();
    let stats = model.input_stats();
    for (stream, s) in [("visual", &stats.visual), ("audio", &stats.audio)] {
        if let Some(s) = s {
            for (what, values) in [("mean", &s.mean), ("std", &s.std)] {
                let t = Tensor::from_slice(values, values.len(), &Device::Cpu)
                    .map_err(|e| invalid(dir, format!("cannot store the {stream} {what}: {e}")))?;
                tensors.insert(format!("{STATS_PREFIX}{stream}.{what}"), t);
            }
        }
    }
    let weights = dir.join(WEIGHTS_FILE);
    let bytes = safetensors::serialize(tensors.iter().map(|(k, t)| (k.as_str(), t)), None)
        .map_err(|e| invalid(&weights, format!("cannot serialise the weights: {e}")))?;
    fsutil::write_atomic(&weights, &bytes, AtomicOptions::default())?;
    let config = ConfigFile {
        format: FORMAT.into(),
        id: model.id.clone(),
        classifier_trained: model.classifier_trained,
        config: model.config.clone(),
    };
    write_json(&dir.join(CONFIG_FILE), &config)?;
    write_json(&dir.join(VOCAB_FILE), &model.vocab)?;
    // The narration memory belongs to these weights: none is left from an earlier model.
    let memory_path = dir.join(MEMORY_FILE);
    match &model.memory {
        Some(memory) => memory.save(dir)?,
        None if memory_path.exists() => std::fs::remove_file(&memory_path)
            .map_err(|e| FileError::new(&memory_path, "cannot remove", e))?,
        None => {}
    }
    Ok(())
}

/// Writes a value as pretty JSON, atomically.
fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), CheckpointError> {
    let mut text = serde_json::to_string_pretty(value)
        .map_err(|e| invalid(path, format!("cannot serialise: {e}")))?;
    text.push('\n');
    fsutil::write_atomic(path, text.as_bytes(), AtomicOptions::default())?;
    Ok(())
}

/// The file beside a model's weights that says below which probability the studio marks a
/// generated step as unsure (`sous eval --confidence --save-threshold`).
pub const CONFIDENCE_FILE: &str = "confidence.json";

/// The probability below which a generated step is marked as unsure when its model has no
/// threshold chosen on validation clips (`sous eval --confidence --save-threshold`).
pub const DEFAULT_UNSURE_BELOW: f32 = 0.5;

/// The unsure threshold of the model in `dir`: the one chosen for it, else the default.
pub fn unsure_below_for(dir: &Path) -> f32 {
    unsure_below(dir).unwrap_or(DEFAULT_UNSURE_BELOW)
}

/// Keeps `threshold` beside the model in `dir` (its `confidence.json`, written atomically).
pub fn save_unsure_below(
    dir: &Path,
    threshold: &crate::metrics::calibration::ConfidenceThreshold,
) -> Result<PathBuf, CheckpointError> {
    let path = dir.join(CONFIDENCE_FILE);
    write_json(&path, threshold)?;
    Ok(path)
}

/// The threshold kept beside the model in `dir`, if one was chosen for it.
pub fn unsure_below(dir: &Path) -> Option<f32> {
    let path = dir.join(CONFIDENCE_FILE);
    if !path.is_file() {
        return None;
    }
    let read = crate::fsutil::read_text(&path, crate::limits::CONFIG)
        .map_err(|e| e.to_string())
        .and_then(|text| {
            serde_json::from_str::<crate::metrics::calibration::ConfidenceThreshold>(&text)
                .map_err(|e| format!("{}: {e}", path.display()))
        });
    match read {
        Ok(t) if t.unsure_below.is_finite() && (0.0..=1.0).contains(&t.unsure_below) => {
            Some(t.unsure_below)
        }
        Ok(t) => {
            tracing::warn!(
                "{}: unsure_below {} is no probability; not used",
                path.display(),
                t.unsure_below
            );
            None
        }
        Err(e) => {
            tracing::warn!("{e}; steps are not marked as unsure");
            None
        }
    }
}

/// Loads a checkpoint to run with a step vocabulary: subtitle words are read through its
/// instance lists where the model was trained so (`text_lexicon`).
pub fn load_for(
    dir: &Path,
    device: &Device,
    vocab: &crate::steps::Vocabulary,
) -> Result<Model, CheckpointError> {
    let started = std::time::Instant::now();
    let mut model = load(dir, device)?;
    model.vocab.attach_lexicon(vocab);
    tracing::info!(
        "model {} from {} ({}, {} action tokens{}), loaded in {:.0} ms",
        model.id,
        dir.display(),
        model.config.name,
        model.config.v_act,
        if model.config.text_states.is_some() {
            ", reads the pretrained text encoder"
        } else {
            ""
        },
        started.elapsed().as_secs_f64() * 1e3
    );
    // A model that reads a pretrained text encoder gets the one installed; without it the
    // model loads, reading a subtitle says how to install it, and generating a lesson falls
    // back to the dictionary parser (`Model::missing_text_encoder`).
    if model.config.text_states.is_some() {
        match crate::features::minilm::shared() {
            Ok(states) => model.vocab.attach_text_encoder(states),
            Err(e) => {
                tracing::info!("{}: {e}", dir.display());
                model.text_encoder_error = Some(e.to_string());
            }
        }
    }
    Ok(model)
}

/// Loads a checkpoint folder onto `device` (without a lexicon: see `load_for`).
pub fn load(dir: &Path, device: &Device) -> Result<Model, CheckpointError> {
    let config_path = dir.join(CONFIG_FILE);
    let text = fsutil::read_text(&config_path, crate::limits::CONFIG)?;
    let file: ConfigFile =
        fsutil::parse_json(&text).map_err(|e| invalid(&config_path, e.to_string()))?;
    if file.format != FORMAT {
        return Err(invalid(
            &config_path,
            format!("format is '{}', this sous reads '{FORMAT}'", file.format),
        ));
    }
    file.config.check().map_err(|e| invalid(&config_path, e))?;
    let vocab_path = dir.join(VOCAB_FILE);
    let text = fsutil::read_text(&vocab_path, crate::limits::VOCABULARY)?;
    let vocab: Vocabularies = fsutil::parse_json::<Vocabularies>(&text)
        .map_err(|e| invalid(&vocab_path, e.to_string()))?
        .reindex();
    let c = &file.config;
    if vocab.actions.len() != c.v_act || vocab.captions.len() != c.v_cap {
        return Err(invalid(
            &vocab_path,
            format!(
                "has {} action and {} caption tokens, the configuration says {} and {}",
                vocab.actions.len(),
                vocab.captions.len(),
                c.v_act,
                c.v_cap
            ),
        ));
    }
    let weights = dir.join(WEIGHTS_FILE);
    fsutil::check_input(&weights, crate::limits::CHECKPOINT)?;
    let raw = candle_core::safetensors::load(&weights, device)
        .map_err(|e| invalid(&weights, format!("not a readable safetensors file: {e}")))?;
    let mut tensors = BTreeMap::new();
    let mut stats = BTreeMap::new();
    for (name, t) in raw {
        let finite =
            all_finite(&t).map_err(|e| invalid(&weights, format!("tensor '{name}': {e}")))?;
        if !finite {
            return Err(invalid(
                &weights,
                format!("tensor '{name}' holds NaN or infinite values"),
            ));
        }
        match name.strip_prefix(STATS_PREFIX) {
            Some(key) => {
                let values = t
                    .flatten_all()
                    .and_then(|t| t.to_dtype(candle_core::DType::F32))
                    .and_then(|t| t.to_vec1::<f32>())
                    .map_err(|e| invalid(&weights, format!("tensor '{name}': {e}")))?;
                stats.insert(key.to_string(), values);
            }
            None => {
                tensors.insert(name, t);
            }
        }
    }
    let mut input_stats = InputStats::default();
    for (stream, slot) in [
        ("visual", &mut input_stats.visual),
        ("audio", &mut input_stats.audio),
    ] {
        let mean = stats.remove(&format!("{stream}.mean"));
        let std = stats.remove(&format!("{stream}.std"));
        match (mean, std) {
            (Some(mean), Some(std)) => {
                if std.iter().any(|&s| s <= 0.0) {
                    return Err(invalid(
                        &weights,
                        format!(
                            "tensor '{STATS_PREFIX}{stream}.std' holds a std that is not positive"
                        ),
                    ));
                }
                *slot = Some(FeatureStats { mean, std });
            }
            (None, None) => {}
            _ => {
                return Err(invalid(
                    &weights,
                    format!(
                        "has only one of '{STATS_PREFIX}{stream}.mean' and '{STATS_PREFIX}{stream}.std'"
                    ),
                ));
            }
        }
    }
    if let Some(key) = stats.keys().next() {
        return Err(invalid(
            &weights,
            format!("has an unknown tensor '{STATS_PREFIX}{key}'"),
        ));
    }
    let mut model = Model::for_loading(file.config, vocab, tensors, device)
        .map_err(|e| invalid(&weights, format!("does not fit {CONFIG_FILE}: {e}")))?;
    model
        .set_input_stats(input_stats)
        .map_err(|e| invalid(&weights, e.to_string()))?;
    model.id = file.id;
    model.classifier_trained = file.classifier_trained;
    model.memory = NarrationMemory::load(dir)?.map(std::sync::Arc::new);
    Ok(model)
}
