//! A tiny Whisper with seeded random weights and a word-level tokenizer laid out like
//! Whisper's, in either layout: its transcriptions are noise. It exercises the loading and
//! decoding code (the tests) and the studio's speech-to-text flow without real weights.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use tokenizers::models::wordlevel::WordLevel;
use tokenizers::{AddedToken, Tokenizer};

use super::weights::Layout;
use super::{WhisperError, invalid};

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

const WORDS: [&str; 6] = ["[UNK]", "take", "the", "bowl", "pour", "milk"];

/// The Hugging Face config of the tiny model.
pub fn tiny_config(vocab_size: usize, d_model: usize) -> serde_json::Value {
    serde_json::json!({
        "model_type": "whisper",
        "num_mel_bins": 80,
        "max_source_positions": 1500,
        "d_model": d_model,
        "encoder_attention_heads": 2,
        "encoder_layers": 1,
        "vocab_size": vocab_size,
        "max_target_positions": 64,
        "decoder_attention_heads": 2,
        "decoder_layers": 1,
        "suppress_tokens": [],
        "begin_suppress_tokens": []
    })
}

/// The weights of the tiny model in Hugging Face names, seeded.
fn tensors(vocab: usize, d: usize) -> Result<Vec<(String, Tensor)>, WhisperError> {
    let mut shapes: Vec<(String, Vec<usize>)> = vec![
        ("model.encoder.conv1.weight".into(), vec![d, 80, 3]),
        ("model.encoder.conv1.bias".into(), vec![d]),
        ("model.encoder.conv2.weight".into(), vec![d, d, 3]),
        ("model.encoder.conv2.bias".into(), vec![d]),
        ("model.encoder.embed_positions.weight".into(), vec![1500, d]),
        ("model.encoder.layer_norm.weight".into(), vec![d]),
        ("model.encoder.layer_norm.bias".into(), vec![d]),
        ("model.decoder.embed_tokens.weight".into(), vec![vocab, d]),
        ("model.decoder.embed_positions.weight".into(), vec![64, d]),
        ("model.decoder.layer_norm.weight".into(), vec![d]),
        ("model.decoder.layer_norm.bias".into(), vec![d]),
    ];
    let attn = |shapes: &mut Vec<(String, Vec<usize>)>, p: &str| {
        for part in ["q", "k", "v", "out"] {
            shapes.push((format!("{p}.{part}_proj.weight"), vec![d, d]));
            if part != "k" {
                shapes.push((format!("{p}.{part}_proj.bias"), vec![d]));
            }
        }
    };
    let norm = |shapes: &mut Vec<(String, Vec<usize>)>, p: &str| {
        shapes.push((format!("{p}.weight"), vec![d]));
        shapes.push((format!("{p}.bias"), vec![d]));
    };
    for side in ["encoder", "decoder"] {
        let l = format!("model.{side}.layers.0");
        attn(&mut shapes, &format!("{l}.self_attn"));
        norm(&mut shapes, &format!("{l}.self_attn_layer_norm"));
        if side == "decoder" {
            attn(&mut shapes, &format!("{l}.encoder_attn"));
            norm(&mut shapes, &format!("{l}.encoder_attn_layer_norm"));
        }
        norm(&mut shapes, &format!("{l}.final_layer_norm"));
        shapes.push((format!("{l}.fc1.weight"), vec![4 * d, d]));
        shapes.push((format!("{l}.fc1.bias"), vec![4 * d]));
        shapes.push((format!("{l}.fc2.weight"), vec![d, 4 * d]));
        shapes.push((format!("{l}.fc2.bias"), vec![d]));
    }
    shapes.sort();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    shapes
        .into_iter()
        .map(|(name, shape)| {
            let n: usize = shape.iter().product();
            let norm_weight = name.ends_with("norm.weight");
            let values: Vec<f32> = (0..n)
                .map(|_| {
                    let v = rng.random_range(-0.3f32..0.3);
                    let v = if norm_weight { 1.0 + v } else { v };
                    // Values a float16 holds exactly: both layouts hold the same model.
                    half::f16::from_f32(v).to_f32()
                })
                .collect();
            Ok((name, Tensor::from_vec(values, shape, &Device::Cpu)?))
        })
        .collect()
}

/// Writes a Whisper folder with the tiny model in `layout`, its tokenizer laid out like
/// Whisper's (words, then `specials`, then 1,501 timestamps). Returns the vocabulary size.
pub fn tiny_whisper(dir: &Path, specials: &[&str], layout: Layout) -> Result<usize, WhisperError> {
    tiny_whisper_as(dir, specials, layout, false)
}

/// [`tiny_whisper`], with `int8` the CTranslate2 weights quantised to int8.
pub fn tiny_whisper_as(
    dir: &Path,
    specials: &[&str],
    layout: Layout,
    int8: bool,
) -> Result<usize, WhisperError> {
    let fail = |file: &str, e: &dyn std::fmt::Display| invalid(&dir.join(file), e.to_string());
    std::fs::create_dir_all(dir).map_err(|e| invalid(dir, e.to_string()))?;
    let mut vocab: HashMap<String, u32> = HashMap::new();
    for (i, w) in WORDS.iter().chain(specials).enumerate() {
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
    let d = 16;
    let weights = tensors(vocab_size, d)?;
    match layout {
        Layout::HuggingFace => {
            std::fs::write(
                dir.join("config.json"),
                tiny_config(vocab_size, d).to_string(),
            )
            .map_err(|e| fail("config.json", &e))?;
            let map: HashMap<String, Tensor> = weights.into_iter().collect();
            candle_core::safetensors::save(&map, dir.join("model.safetensors"))
                .map_err(|e| fail("model.safetensors", &e))?;
        }
        Layout::CTranslate2 => {
            let config = serde_json::json!({
                "suppress_ids": [],
                "suppress_ids_begin": [],
                "lang_ids": [],
                "alignment_heads": [[0, 0]]
            });
            std::fs::write(dir.join("config.json"), config.to_string())
                .map_err(|e| fail("config.json", &e))?;
            write_ct2(&dir.join("model.bin"), &hf_to_ct2(weights)?, 2, int8)
                .map_err(|e| fail("model.bin", &e))?;
        }
    }
    Ok(vocab_size)
}

/// The same weights under CTranslate2's names, q/k/v fused (the key's bias zero).
fn hf_to_ct2(weights: Vec<(String, Tensor)>) -> Result<Vec<(String, Tensor)>, WhisperError> {
    let hf: HashMap<String, Tensor> = weights.into_iter().collect();
    let get = |n: &str| -> Result<Tensor, WhisperError> {
        hf.get(n)
            .cloned()
            .ok_or_else(|| invalid(Path::new(n), "missing in the tiny model"))
    };
    let mut out: Vec<(String, Tensor)> = Vec::new();
    let mut put = |n: String, t: Tensor| out.push((n, t));
    let fused = |p: &str, parts: &[&str]| -> Result<(Tensor, Tensor), WhisperError> {
        let mut ws = Vec::new();
        let mut bs = Vec::new();
        for part in parts {
            let w = get(&format!("{p}.{part}_proj.weight"))?;
            let b = match hf.get(&format!("{p}.{part}_proj.bias")) {
                Some(b) => b.clone(),
                None => Tensor::zeros(w.dim(0)?, candle_core::DType::F32, &Device::Cpu)?,
            };
            ws.push(w);
            bs.push(b);
        }
        Ok((Tensor::cat(&ws, 0)?, Tensor::cat(&bs, 0)?))
    };
    for side in ["encoder", "decoder"] {
        let hp = format!("model.{side}");
        if side == "encoder" {
            for c in ["conv1", "conv2"] {
                put(
                    format!("encoder/{c}/weight"),
                    get(&format!("{hp}.{c}.weight"))?,
                );
                put(format!("encoder/{c}/bias"), get(&format!("{hp}.{c}.bias"))?);
            }
        } else {
            put(
                "decoder/embeddings/weight".into(),
                get(&format!("{hp}.embed_tokens.weight"))?,
            );
        }
        put(
            format!("{side}/position_encodings/encodings"),
            get(&format!("{hp}.embed_positions.weight"))?,
        );
        put(
            format!("{side}/layer_norm/gamma"),
            get(&format!("{hp}.layer_norm.weight"))?,
        );
        put(
            format!("{side}/layer_norm/beta"),
            get(&format!("{hp}.layer_norm.bias"))?,
        );
        let hl = format!("{hp}.layers.0");
        let cl = format!("{side}/layer_0");
        let (w, b) = fused(&format!("{hl}.self_attn"), &["q", "k", "v"])?;
        put(format!("{cl}/self_attention/linear_0/weight"), w);
        put(format!("{cl}/self_attention/linear_0/bias"), b);
        put(
            format!("{cl}/self_attention/linear_1/weight"),
            get(&format!("{hl}.self_attn.out_proj.weight"))?,
        );
        put(
            format!("{cl}/self_attention/linear_1/bias"),
            get(&format!("{hl}.self_attn.out_proj.bias"))?,
        );
        put(
            format!("{cl}/self_attention/layer_norm/gamma"),
            get(&format!("{hl}.self_attn_layer_norm.weight"))?,
        );
        put(
            format!("{cl}/self_attention/layer_norm/beta"),
            get(&format!("{hl}.self_attn_layer_norm.bias"))?,
        );
        if side == "decoder" {
            let ca = format!("{hl}.encoder_attn");
            put(
                format!("{cl}/attention/linear_0/weight"),
                get(&format!("{ca}.q_proj.weight"))?,
            );
            put(
                format!("{cl}/attention/linear_0/bias"),
                get(&format!("{ca}.q_proj.bias"))?,
            );
            let (w, b) = fused(&ca, &["k", "v"])?;
            put(format!("{cl}/attention/linear_1/weight"), w);
            put(format!("{cl}/attention/linear_1/bias"), b);
            put(
                format!("{cl}/attention/linear_2/weight"),
                get(&format!("{ca}.out_proj.weight"))?,
            );
            put(
                format!("{cl}/attention/linear_2/bias"),
                get(&format!("{ca}.out_proj.bias"))?,
            );
            put(
                format!("{cl}/attention/layer_norm/gamma"),
                get(&format!("{hl}.encoder_attn_layer_norm.weight"))?,
            );
            put(
                format!("{cl}/attention/layer_norm/beta"),
                get(&format!("{hl}.encoder_attn_layer_norm.bias"))?,
            );
        }
        put(
            format!("{cl}/ffn/layer_norm/gamma"),
            get(&format!("{hl}.final_layer_norm.weight"))?,
        );
        put(
            format!("{cl}/ffn/layer_norm/beta"),
            get(&format!("{hl}.final_layer_norm.bias"))?,
        );
        for (i, fc) in ["fc1", "fc2"].iter().enumerate() {
            put(
                format!("{cl}/ffn/linear_{i}/weight"),
                get(&format!("{hl}.{fc}.weight"))?,
            );
            put(
                format!("{cl}/ffn/linear_{i}/bias"),
                get(&format!("{hl}.{fc}.bias"))?,
            );
        }
    }
    Ok(out)
}

/// Writes `weights` as CTranslate2 binary version 6 of WhisperSpec, weights as float16
/// (with `int8`: weight matrices as int8 with a float32 scale per row, as CTranslate2's
/// `quantization="int8"` does), with the head counts and the tied output projection as
/// faster-whisper's converter writes them.
pub fn write_ct2(
    path: &Path,
    weights: &[(String, Tensor)],
    heads: i16,
    int8: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let string = |f: &mut dyn Write, s: &str| -> std::io::Result<()> {
        f.write_all(&((s.len() + 1) as u16).to_le_bytes())?;
        f.write_all(s.as_bytes())?;
        f.write_all(&[0])
    };
    f.write_all(&6u32.to_le_bytes())?;
    string(&mut f, "WhisperSpec")?;
    f.write_all(&3u32.to_le_bytes())?;
    let mut vars: Vec<(String, Vec<usize>, u8, Vec<u8>)> = Vec::new();
    for (name, t) in weights {
        let values: Vec<f32> = t.flatten_all()?.to_vec1()?;
        if int8 && name.ends_with("/weight") && t.rank() >= 2 {
            let rows = t.dim(0)?;
            let per_row = values.len() / rows;
            let mut q = Vec::with_capacity(values.len());
            let mut scales = Vec::with_capacity(rows * 4);
            for row in values.chunks(per_row) {
                let amax = row.iter().fold(0f32, |m, v| m.max(v.abs()));
                let scale = if amax == 0.0 { 1.0 } else { 127.0 / amax };
                q.extend(row.iter().map(|v| (v * scale).round() as i8 as u8));
                scales.extend(scale.to_le_bytes());
            }
            vars.push((name.clone(), t.dims().to_vec(), 1, q));
            vars.push((format!("{name}_scale"), vec![rows], 0, scales));
            continue;
        }
        let bytes: Vec<u8> = values
            .iter()
            .flat_map(|v| half::f16::from_f32(*v).to_le_bytes())
            .collect();
        vars.push((name.clone(), t.dims().to_vec(), 4, bytes));
    }
    for side in ["encoder", "decoder"] {
        vars.push((
            format!("{side}/num_heads"),
            vec![],
            2,
            heads.to_le_bytes().to_vec(),
        ));
    }
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    f.write_all(&(vars.len() as u32).to_le_bytes())?;
    for (name, shape, ty, bytes) in &vars {
        string(&mut f, name)?;
        f.write_all(&[shape.len() as u8])?;
        for d in shape {
            f.write_all(&(*d as u32).to_le_bytes())?;
        }
        f.write_all(&[*ty])?;
        f.write_all(&(bytes.len() as u32).to_le_bytes())?;
        f.write_all(bytes)?;
    }
    f.write_all(&1u32.to_le_bytes())?;
    string(&mut f, "decoder/projection/weight")?;
    string(&mut f, "decoder/embeddings/weight")?;
    f.flush()?;
    Ok(())
}
