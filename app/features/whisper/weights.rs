//! Whisper weights in the two layouts users have: a Hugging Face checkpoint
//! (`model.safetensors` with `config.json`) and a CTranslate2 model (`model.bin`, as
//! faster-whisper's converter writes it). Both become one [`Model`]; the sizes come from the
//! tensors' shapes (and the head counts from the config or the file), checked against each
//! other before any weight is read.

use std::path::{Path, PathBuf};

use candle_core::safetensors::MmapedSafetensors;
use candle_core::{Device, Tensor};

use super::ct2::Ct2File;
use super::model::{
    Conv, CrossAttention, DecoderLayer, Dims, EncoderLayer, Linear, Mlp, Model, Norm, SelfAttention,
};
use super::{WhisperError, invalid};

/// Which layout a Whisper folder holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Layout {
    /// `config.json`, `model.safetensors`, `tokenizer.json` (e.g. openai/whisper-tiny.en).
    HuggingFace,
    /// `model.bin`, `config.json`, `tokenizer.json` (faster-whisper's CTranslate2 models).
    CTranslate2,
}

impl Layout {
    pub fn name(self) -> &'static str {
        match self {
            Self::HuggingFace => "Hugging Face",
            Self::CTranslate2 => "CTranslate2",
        }
    }

    /// The layout of `dir`, or an error saying what a Whisper folder holds.
    pub fn of(dir: &Path) -> Result<Self, WhisperError> {
        if !dir.is_dir() {
            return Err(invalid(dir, "no such Whisper folder"));
        }
        let layout = if dir.join("model.bin").is_file() {
            Self::CTranslate2
        } else if dir.join("model.safetensors").is_file() {
            Self::HuggingFace
        } else {
            return Err(invalid(
                dir,
                format!("missing the weights: {}", super::FOLDER_HELP),
            ));
        };
        for f in ["config.json", "tokenizer.json"] {
            if !dir.join(f).is_file() {
                return Err(invalid(
                    &dir.join(f),
                    format!(
                        "missing: this {} Whisper folder needs it ({})",
                        layout.name(),
                        super::FOLDER_HELP
                    ),
                ));
            }
        }
        Ok(layout)
    }
}

/// The token lists a layout's config gives.
#[derive(Debug, Default, Clone)]
pub struct Suppress {
    /// Never sampled.
    pub always: Vec<u32>,
    /// Not sampled as the first token.
    pub begin: Vec<u32>,
}

/// What the weights file and its config say.
pub struct Loaded {
    pub model: Model,
    pub suppress: Suppress,
    pub weights: PathBuf,
}

fn ids(value: Option<&serde_json::Value>) -> Vec<u32> {
    value
        .and_then(|v| v.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_i64())
                .filter_map(|x| u32::try_from(x).ok())
                .collect()
        })
        .unwrap_or_default()
}

fn read_config(dir: &Path) -> Result<serde_json::Value, WhisperError> {
    let path = dir.join("config.json");
    let text = crate::fsutil::read_text(&path, crate::limits::CONFIG)
        .map_err(|e| invalid(&path, e.to_string()))?;
    let value: serde_json::Value = crate::fsutil::parse_json(&text)
        .map_err(|e| invalid(&path, format!("not a Whisper config: {e}")))?;
    if !value.is_object() {
        return Err(invalid(&path, "not a Whisper config: not a JSON object"));
    }
    Ok(value)
}

/// Loads the weights of `dir` in `layout`.
pub fn load(dir: &Path, layout: Layout, device: &Device) -> Result<Loaded, WhisperError> {
    let config = read_config(dir)?;
    match layout {
        Layout::HuggingFace => load_hf(dir, &config, device),
        Layout::CTranslate2 => load_ct2(dir, &config, device),
    }
}

/// A source of named tensors with their shapes.
trait Store {
    fn path(&self) -> &Path;
    fn shape(&self, name: &str) -> Option<Vec<usize>>;
    fn tensor(&self, name: &str) -> Result<Tensor, WhisperError>;

    fn expect(&self, name: &str, shape: &[usize]) -> Result<Tensor, WhisperError> {
        match self.shape(name) {
            None => Err(invalid(
                self.path(),
                format!("has no tensor {name}: not a Whisper model, or a damaged one"),
            )),
            Some(s) if s != shape => Err(invalid(
                self.path(),
                format!("{name} has shape {s:?}, where this model's sizes need {shape:?}"),
            )),
            Some(_) => self.tensor(name),
        }
    }
}

struct Hf {
    st: MmapedSafetensors,
    path: PathBuf,
    device: Device,
}

impl Store for Hf {
    fn path(&self) -> &Path {
        &self.path
    }
    fn shape(&self, name: &str) -> Option<Vec<usize>> {
        self.st.get(name).ok().map(|v| v.shape().to_vec())
    }
    fn tensor(&self, name: &str) -> Result<Tensor, WhisperError> {
        let t = self
            .st
            .load(name, &self.device)
            .map_err(|e| invalid(&self.path, format!("cannot read {name}: {e}")))?;
        Ok(t.to_dtype(candle_core::DType::F32)?)
    }
}

struct Ct2 {
    file: Ct2File,
    path: PathBuf,
    device: Device,
}

impl Store for Ct2 {
    fn path(&self) -> &Path {
        &self.path
    }
    fn shape(&self, name: &str) -> Option<Vec<usize>> {
        self.file.variable(name).map(|v| v.shape.clone())
    }
    fn tensor(&self, name: &str) -> Result<Tensor, WhisperError> {
        self.file.tensor(name, &self.device)
    }
}

fn check_heads(path: &Path, what: &str, d: usize, heads: usize) -> Result<(), WhisperError> {
    if heads == 0 || !d.is_multiple_of(heads) {
        return Err(invalid(
            path,
            format!("{what} is {heads}, which does not divide the width {d}"),
        ));
    }
    Ok(())
}

fn count_layers(store: &dyn Store, name: impl Fn(usize) -> String) -> usize {
    (0..)
        .take_while(|&i| store.shape(&name(i)).is_some())
        .count()
}

fn shape_of(store: &dyn Store, name: &str) -> Result<Vec<usize>, WhisperError> {
    store.shape(name).ok_or_else(|| {
        invalid(
            store.path(),
            format!("has no tensor {name}: not a Whisper model, or a damaged one"),
        )
    })
}

fn dims2(store: &dyn Store, name: &str) -> Result<(usize, usize), WhisperError> {
    match shape_of(store, name)?.as_slice() {
        &[a, b] => Ok((a, b)),
        s => Err(invalid(
            store.path(),
            format!("{name} has shape {s:?}, not a matrix"),
        )),
    }
}

fn load_hf(
    dir: &Path,
    config: &serde_json::Value,
    device: &Device,
) -> Result<Loaded, WhisperError> {
    let path = dir.join("model.safetensors");
    let config_path = dir.join("config.json");
    super::regular_file(&path, crate::limits::WEIGHTS)?;
    // SAFETY: the file is mapped read-only; sous does not change it while it is mapped.
    let st = unsafe { MmapedSafetensors::new(&path) }
        .map_err(|e| invalid(&path, format!("cannot read the weights: {e}")))?;
    let store = Hf {
        st,
        path: path.clone(),
        device: device.clone(),
    };
    let p = if store.shape("model.encoder.conv1.weight").is_some() {
        "model."
    } else {
        ""
    };
    let conv1 = shape_of(&store, &format!("{p}encoder.conv1.weight"))?;
    let &[d_audio, n_mels, 3] = conv1.as_slice() else {
        return Err(invalid(
            &path,
            format!("{p}encoder.conv1.weight has shape {conv1:?}, not (width, mels, 3)"),
        ));
    };
    let (n_audio_ctx, _) = dims2(&store, &format!("{p}encoder.embed_positions.weight"))?;
    let (n_vocab, d_text) = dims2(&store, &format!("{p}decoder.embed_tokens.weight"))?;
    let (n_text_ctx, _) = dims2(&store, &format!("{p}decoder.embed_positions.weight"))?;
    let head = |key: &str| -> Result<usize, WhisperError> {
        config
            .get(key)
            .and_then(|v| v.as_u64())
            .map(|v| v as usize)
            .ok_or_else(|| invalid(&config_path, format!("has no {key}: not a Whisper config")))
    };
    let dims = Dims {
        n_mels,
        n_audio_ctx,
        n_audio_state: d_audio,
        n_audio_head: head("encoder_attention_heads")?,
        n_audio_layer: count_layers(&store, |i| {
            format!("{p}encoder.layers.{i}.self_attn.q_proj.weight")
        }),
        n_vocab,
        n_text_ctx,
        n_text_state: d_text,
        n_text_head: head("decoder_attention_heads")?,
        n_text_layer: count_layers(&store, |i| {
            format!("{p}decoder.layers.{i}.self_attn.q_proj.weight")
        }),
    };
    // The config must describe these weights.
    for (key, value) in [
        ("d_model", dims.n_audio_state),
        ("num_mel_bins", dims.n_mels),
        ("vocab_size", dims.n_vocab),
        ("encoder_layers", dims.n_audio_layer),
        ("decoder_layers", dims.n_text_layer),
    ] {
        if let Some(c) = config.get(key).and_then(|v| v.as_u64())
            && c as usize != value
        {
            return Err(invalid(
                &path,
                format!(
                    "the weights do not have the layout config.json describes: {key} is {c} there, {value} in the weights"
                ),
            ));
        }
    }
    check_dims(&config_path, &dims)?;
    let norm = |name: &str, d: usize| -> Result<Norm, WhisperError> {
        Ok(Norm {
            gamma: store.expect(&format!("{name}.weight"), &[d])?,
            beta: store.expect(&format!("{name}.bias"), &[d])?,
        })
    };
    let linear = |name: &str, out: usize, inp: usize, bias: bool| -> Result<Linear, WhisperError> {
        Ok(Linear {
            w: store.expect(&format!("{name}.weight"), &[out, inp])?,
            b: if bias {
                Some(store.expect(&format!("{name}.bias"), &[out])?)
            } else {
                None
            },
        })
    };
    let zeros = |d: usize| Tensor::zeros(d, candle_core::DType::F32, device);
    let fused = |name: &str, parts: &[&str], d: usize| -> Result<Linear, WhisperError> {
        let mut ws = Vec::new();
        let mut bs = Vec::new();
        for part in parts {
            let key = format!("{name}.{part}_proj");
            let l = linear(&key, d, d, *part != "k")?;
            ws.push(l.w);
            bs.push(match l.b {
                Some(b) => b,
                None => zeros(d)?,
            });
        }
        Ok(Linear {
            w: Tensor::cat(&ws, 0)?,
            b: Some(Tensor::cat(&bs, 0)?),
        })
    };
    let mlp = |name: &str, d: usize| -> Result<Mlp, WhisperError> {
        Ok(Mlp {
            ln: norm(&format!("{name}.final_layer_norm"), d)?,
            fc1: linear(&format!("{name}.fc1"), 4 * d, d, true)?,
            fc2: linear(&format!("{name}.fc2"), d, 4 * d, true)?,
        })
    };
    let da = dims.n_audio_state;
    let dt = dims.n_text_state;
    let mut encoder = Vec::new();
    for i in 0..dims.n_audio_layer {
        let l = format!("{p}encoder.layers.{i}");
        encoder.push(EncoderLayer {
            attn: SelfAttention {
                ln: norm(&format!("{l}.self_attn_layer_norm"), da)?,
                qkv: fused(&format!("{l}.self_attn"), &["q", "k", "v"], da)?,
                out: linear(&format!("{l}.self_attn.out_proj"), da, da, true)?,
            },
            mlp: mlp(&l, da)?,
        });
    }
    let mut decoder = Vec::new();
    for i in 0..dims.n_text_layer {
        let l = format!("{p}decoder.layers.{i}");
        decoder.push(DecoderLayer {
            attn: SelfAttention {
                ln: norm(&format!("{l}.self_attn_layer_norm"), dt)?,
                qkv: fused(&format!("{l}.self_attn"), &["q", "k", "v"], dt)?,
                out: linear(&format!("{l}.self_attn.out_proj"), dt, dt, true)?,
            },
            cross: CrossAttention {
                ln: norm(&format!("{l}.encoder_attn_layer_norm"), dt)?,
                q: linear(&format!("{l}.encoder_attn.q_proj"), dt, dt, true)?,
                kv: fused(&format!("{l}.encoder_attn"), &["k", "v"], dt)?,
                out: linear(&format!("{l}.encoder_attn.out_proj"), dt, dt, true)?,
            },
            mlp: mlp(&l, dt)?,
        });
    }
    let model = Model {
        conv1: Conv {
            w: store.expect(&format!("{p}encoder.conv1.weight"), &[da, n_mels, 3])?,
            b: store.expect(&format!("{p}encoder.conv1.bias"), &[da])?,
        },
        conv2: Conv {
            w: store.expect(&format!("{p}encoder.conv2.weight"), &[da, da, 3])?,
            b: store.expect(&format!("{p}encoder.conv2.bias"), &[da])?,
        },
        audio_positions: store.expect(
            &format!("{p}encoder.embed_positions.weight"),
            &[dims.n_audio_ctx, da],
        )?,
        encoder,
        encoder_ln: norm(&format!("{p}encoder.layer_norm"), da)?,
        tokens: store.expect(
            &format!("{p}decoder.embed_tokens.weight"),
            &[dims.n_vocab, dt],
        )?,
        text_positions: store.expect(
            &format!("{p}decoder.embed_positions.weight"),
            &[dims.n_text_ctx, dt],
        )?,
        decoder,
        decoder_ln: norm(&format!("{p}decoder.layer_norm"), dt)?,
        dims,
        device: device.clone(),
    };
    Ok(Loaded {
        model,
        suppress: Suppress {
            always: ids(config.get("suppress_tokens")),
            begin: ids(config.get("begin_suppress_tokens")),
        },
        weights: path,
    })
}

fn check_dims(path: &Path, dims: &Dims) -> Result<(), WhisperError> {
    check_heads(
        path,
        "the encoder's head count",
        dims.n_audio_state,
        dims.n_audio_head,
    )?;
    check_heads(
        path,
        "the decoder's head count",
        dims.n_text_state,
        dims.n_text_head,
    )?;
    if dims.n_audio_state != dims.n_text_state {
        return Err(invalid(
            path,
            format!(
                "the encoder is {} wide and the decoder {}: Whisper's are the same",
                dims.n_audio_state, dims.n_text_state
            ),
        ));
    }
    if dims.n_audio_layer == 0 || dims.n_text_layer == 0 {
        return Err(invalid(
            path,
            "the model has no encoder or no decoder layers",
        ));
    }
    if dims.n_text_ctx < 8 || dims.n_audio_ctx == 0 {
        return Err(invalid(
            path,
            format!(
                "a text context of {} and an audio context of {}: too small for Whisper",
                dims.n_text_ctx, dims.n_audio_ctx
            ),
        ));
    }
    Ok(())
}

fn load_ct2(
    dir: &Path,
    config: &serde_json::Value,
    device: &Device,
) -> Result<Loaded, WhisperError> {
    let path = dir.join("model.bin");
    let file = Ct2File::open(&path)?;
    if file.spec != "WhisperSpec" {
        return Err(invalid(
            &path,
            format!(
                "a CTranslate2 model of the spec {}, not WhisperSpec: not a Whisper model",
                if file.spec.is_empty() {
                    "(none)"
                } else {
                    &file.spec
                }
            ),
        ));
    }
    let head = |name: &str| -> Result<usize, WhisperError> {
        let v = file.scalar(name)?;
        usize::try_from(v).map_err(|_| invalid(&path, format!("{name} is {v}")))
    };
    let n_audio_head = head("encoder/num_heads")?;
    let n_text_head = head("decoder/num_heads")?;
    let store = Ct2 {
        file,
        path: path.clone(),
        device: device.clone(),
    };
    let conv1 = shape_of(&store, "encoder/conv1/weight")?;
    let &[da, n_mels, 3] = conv1.as_slice() else {
        return Err(invalid(
            &path,
            format!("encoder/conv1/weight has shape {conv1:?}, not (width, mels, 3)"),
        ));
    };
    let (n_audio_ctx, _) = dims2(&store, "encoder/position_encodings/encodings")?;
    let (n_vocab, dt) = dims2(&store, "decoder/embeddings/weight")?;
    let (n_text_ctx, _) = dims2(&store, "decoder/position_encodings/encodings")?;
    let dims = Dims {
        n_mels,
        n_audio_ctx,
        n_audio_state: da,
        n_audio_head,
        n_audio_layer: count_layers(&store, |i| {
            format!("encoder/layer_{i}/self_attention/linear_0/weight")
        }),
        n_vocab,
        n_text_ctx,
        n_text_state: dt,
        n_text_head,
        n_text_layer: count_layers(&store, |i| {
            format!("decoder/layer_{i}/self_attention/linear_0/weight")
        }),
    };
    check_dims(&path, &dims)?;
    let norm = |name: &str, d: usize| -> Result<Norm, WhisperError> {
        Ok(Norm {
            gamma: store.expect(&format!("{name}/gamma"), &[d])?,
            beta: store.expect(&format!("{name}/beta"), &[d])?,
        })
    };
    let linear = |name: &str, out: usize, inp: usize| -> Result<Linear, WhisperError> {
        let bias = format!("{name}/bias");
        Ok(Linear {
            w: store.expect(&format!("{name}/weight"), &[out, inp])?,
            b: match store.shape(&bias) {
                Some(_) => Some(store.expect(&bias, &[out])?),
                None => None,
            },
        })
    };
    let mlp = |name: &str, d: usize| -> Result<Mlp, WhisperError> {
        Ok(Mlp {
            ln: norm(&format!("{name}/ffn/layer_norm"), d)?,
            fc1: linear(&format!("{name}/ffn/linear_0"), 4 * d, d)?,
            fc2: linear(&format!("{name}/ffn/linear_1"), d, 4 * d)?,
        })
    };
    let self_attention = |name: &str, d: usize| -> Result<SelfAttention, WhisperError> {
        Ok(SelfAttention {
            ln: norm(&format!("{name}/self_attention/layer_norm"), d)?,
            qkv: linear(&format!("{name}/self_attention/linear_0"), 3 * d, d)?,
            out: linear(&format!("{name}/self_attention/linear_1"), d, d)?,
        })
    };
    let mut encoder = Vec::new();
    for i in 0..dims.n_audio_layer {
        let l = format!("encoder/layer_{i}");
        encoder.push(EncoderLayer {
            attn: self_attention(&l, da)?,
            mlp: mlp(&l, da)?,
        });
    }
    let mut decoder = Vec::new();
    for i in 0..dims.n_text_layer {
        let l = format!("decoder/layer_{i}");
        decoder.push(DecoderLayer {
            attn: self_attention(&l, dt)?,
            cross: CrossAttention {
                ln: norm(&format!("{l}/attention/layer_norm"), dt)?,
                q: linear(&format!("{l}/attention/linear_0"), dt, dt)?,
                kv: linear(&format!("{l}/attention/linear_1"), 2 * dt, dt)?,
                out: linear(&format!("{l}/attention/linear_2"), dt, dt)?,
            },
            mlp: mlp(&l, dt)?,
        });
    }
    let model = Model {
        conv1: Conv {
            w: store.expect("encoder/conv1/weight", &[da, n_mels, 3])?,
            b: store.expect("encoder/conv1/bias", &[da])?,
        },
        conv2: Conv {
            w: store.expect("encoder/conv2/weight", &[da, da, 3])?,
            b: store.expect("encoder/conv2/bias", &[da])?,
        },
        audio_positions: store.expect(
            "encoder/position_encodings/encodings",
            &[dims.n_audio_ctx, da],
        )?,
        encoder,
        encoder_ln: norm("encoder/layer_norm", da)?,
        tokens: store.expect("decoder/embeddings/weight", &[dims.n_vocab, dt])?,
        text_positions: store.expect(
            "decoder/position_encodings/encodings",
            &[dims.n_text_ctx, dt],
        )?,
        decoder,
        decoder_ln: norm("decoder/layer_norm", dt)?,
        dims,
        device: device.clone(),
    };
    Ok(Loaded {
        model,
        suppress: Suppress {
            always: ids(config.get("suppress_ids")),
            begin: ids(config.get("suppress_ids_begin")),
        },
        weights: path,
    })
}
