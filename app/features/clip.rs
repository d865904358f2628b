//! CLIP image embeddings (candle-transformers' CLIP vision transformer) from the user's own
//! weights: a safetensors file in the Hugging Face layout (`vision_model.*`,
//! `visual_projection.weight`, as openai/clip-vit-base-patch32 ships it) or in OpenAI's
//! original layout (`visual.*`). The architecture is read off the tensor shapes; the head
//! count comes from a `config.json` beside the weights, else one head per 64 channels
//! (ViT-B/32 has 12).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::{Module, VarBuilder};
use candle_transformers::models::clip::text_model::Activation;
use candle_transformers::models::clip::vision_model::{ClipVisionConfig, ClipVisionTransformer};
use image::RgbImage;

const MEAN: [f32; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];
const STD: [f32; 3] = [0.268_629_54, 0.261_302_6, 0.275_777_1];

/// CLIP weights that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct ClipError {
    pub path: PathBuf,
    pub message: String,
}

/// A loaded CLIP image encoder.
pub struct ClipImageEncoder {
    model: ClipVisionTransformer,
    projection: candle_nn::Linear,
    config: ClipVisionConfig,
    dim: usize,
    device: Device,
    path: PathBuf,
    /// What features.json calls this extractor.
    pub id: String,
}

fn take(tensors: &HashMap<String, Tensor>, key: &str, path: &Path) -> Result<Tensor, ClipError> {
    tensors.get(key).cloned().ok_or_else(|| ClipError {
        path: path.to_path_buf(),
        message: format!("has no tensor '{key}' (expected CLIP vision weights)"),
    })
}

/// Renames OpenAI's original keys to the Hugging Face ones candle reads.
fn from_openai_layout(
    t: &HashMap<String, Tensor>,
    path: &Path,
) -> Result<HashMap<String, Tensor>, ClipError> {
    let fail = |e: candle_core::Error| ClipError {
        path: path.to_path_buf(),
        message: format!("cannot convert the OpenAI layout: {e}"),
    };
    let mut out = HashMap::new();
    let v = "vision_model";
    out.insert(
        format!("{v}.embeddings.class_embedding"),
        take(t, "visual.class_embedding", path)?,
    );
    out.insert(
        format!("{v}.embeddings.position_embedding.weight"),
        take(t, "visual.positional_embedding", path)?,
    );
    out.insert(
        format!("{v}.embeddings.patch_embedding.weight"),
        take(t, "visual.conv1.weight", path)?,
    );
    for (from, to) in [("ln_pre", "pre_layrnorm"), ("ln_post", "post_layernorm")] {
        for p in ["weight", "bias"] {
            out.insert(
                format!("{v}.{to}.{p}"),
                take(t, &format!("visual.{from}.{p}"), path)?,
            );
        }
    }
    let proj = take(t, "visual.proj", path)?;
    out.insert(
        "visual_projection.weight".into(),
        proj.t().map_err(fail)?.contiguous().map_err(fail)?,
    );
    let mut layer = 0;
    while t.contains_key(&format!("visual.transformer.resblocks.{layer}.ln_1.weight")) {
        let from = format!("visual.transformer.resblocks.{layer}");
        let to = format!("{v}.encoder.layers.{layer}");
        for (a, b) in [
            ("ln_1", "layer_norm1"),
            ("ln_2", "layer_norm2"),
            ("attn.out_proj", "self_attn.out_proj"),
            ("mlp.c_fc", "mlp.fc1"),
            ("mlp.c_proj", "mlp.fc2"),
        ] {
            for p in ["weight", "bias"] {
                out.insert(
                    format!("{to}.{b}.{p}"),
                    take(t, &format!("{from}.{a}.{p}"), path)?,
                );
            }
        }
        let w = take(t, &format!("{from}.attn.in_proj_weight"), path)?;
        let b = take(t, &format!("{from}.attn.in_proj_bias"), path)?;
        let width = w.dim(1).map_err(fail)?;
        for (i, name) in ["q_proj", "k_proj", "v_proj"].iter().enumerate() {
            out.insert(
                format!("{to}.self_attn.{name}.weight"),
                w.narrow(0, i * width, width)
                    .map_err(fail)?
                    .contiguous()
                    .map_err(fail)?,
            );
            out.insert(
                format!("{to}.self_attn.{name}.bias"),
                b.narrow(0, i * width, width)
                    .map_err(fail)?
                    .contiguous()
                    .map_err(fail)?,
            );
        }
        layer += 1;
    }
    Ok(out)
}

fn heads_from_config(path: &Path) -> Option<usize> {
    let config = path.parent()?.join("config.json");
    let text = crate::fsutil::read_text(&config, crate::limits::CONFIG).ok()?;
    let json: serde_json::Value = serde_json::from_str(&text).ok()?;
    let vision = json.get("vision_config").unwrap_or(&json);
    vision
        .get("num_attention_heads")?
        .as_u64()
        .map(|h| h as usize)
}

impl ClipImageEncoder {
    /// Loads and checks weights (shapes, finite values) from a safetensors file, on the CPU.
    pub fn load(path: &Path) -> Result<Self, ClipError> {
        let fail = |message: String| ClipError {
            path: path.to_path_buf(),
            message,
        };
        crate::fsutil::check_input(path, crate::limits::CHECKPOINT)
            .map_err(|e| fail(e.source.to_string()))?;
        let device = Device::Cpu;
        let raw = candle_core::safetensors::load(path, &device)
            .map_err(|e| fail(format!("not a readable safetensors file: {e}")))?;
        let mut tensors = if raw.contains_key("visual.class_embedding") {
            from_openai_layout(&raw, path)?
        } else {
            raw
        };
        for (name, t) in tensors.iter_mut() {
            let as_f32 = t
                .to_dtype(DType::F32)
                .map_err(|e| fail(format!("tensor '{name}': {e}")))?;
            let values = as_f32
                .flatten_all()
                .and_then(|f| f.to_vec1::<f32>())
                .map_err(|e| fail(format!("tensor '{name}': {e}")))?;
            if values.iter().any(|v| !v.is_finite()) {
                return Err(fail(format!(
                    "tensor '{name}' holds NaN or infinite values"
                )));
            }
            *t = as_f32;
        }
        let dims = |key: &str| -> Result<Vec<usize>, ClipError> {
            Ok(take(&tensors, key, path)?.dims().to_vec())
        };
        let class = dims("vision_model.embeddings.class_embedding")?;
        let patch = dims("vision_model.embeddings.patch_embedding.weight")?;
        let positions = dims("vision_model.embeddings.position_embedding.weight")?;
        let projection = dims("visual_projection.weight")?;
        let fc1 = dims("vision_model.encoder.layers.0.mlp.fc1.weight")?;
        let (
            &[embed_dim],
            &[_, channels, patch_size, _],
            &[num_positions, _],
            &[projection_dim, _],
            &[intermediate_size, _],
        ) = (
            &class[..],
            &patch[..],
            &positions[..],
            &projection[..],
            &fc1[..],
        )
        else {
            return Err(fail(
                "tensor shapes do not fit a CLIP vision transformer".into(),
            ));
        };
        let side = ((num_positions.saturating_sub(1)) as f64).sqrt().round() as usize;
        if side * side + 1 != num_positions || channels != 3 || patch_size == 0 {
            return Err(fail(format!(
                "{num_positions} position embeddings and {channels}-channel {patch_size}-pixel patches do not fit a square RGB image"
            )));
        }
        let num_hidden_layers = (0..)
            .take_while(|i| {
                tensors.contains_key(&format!("vision_model.encoder.layers.{i}.mlp.fc1.weight"))
            })
            .count();
        let num_attention_heads = heads_from_config(path).unwrap_or((embed_dim / 64).max(1));
        if embed_dim % num_attention_heads != 0 {
            return Err(fail(format!(
                "{embed_dim} channels cannot be split into {num_attention_heads} heads"
            )));
        }
        let config = ClipVisionConfig {
            embed_dim,
            activation: Activation::QuickGelu,
            intermediate_size,
            num_hidden_layers,
            num_attention_heads,
            projection_dim,
            num_channels: 3,
            image_size: side * patch_size,
            patch_size,
        };
        let vb = VarBuilder::from_tensors(tensors, DType::F32, &device);
        let model = ClipVisionTransformer::new(vb.pp("vision_model"), &config)
            .map_err(|e| fail(format!("the vision weights do not fit: {e}")))?;
        let projection =
            candle_nn::linear_no_bias(embed_dim, projection_dim, vb.pp("visual_projection"))
                .map_err(|e| fail(format!("the projection does not fit: {e}")))?;
        let id = format!(
            "clip ({}, {}px/{} {} layers, {} d)",
            path.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            config.image_size,
            patch_size,
            num_hidden_layers,
            projection_dim
        );
        Ok(Self {
            model,
            projection,
            config,
            dim: projection_dim,
            device,
            path: path.to_path_buf(),
            id,
        })
    }

    /// The embedding width.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// CLIP's preprocessing: the short side scaled to the input size (bicubic), a centre
    /// crop, then the channel normalisation; returned as CHW.
    pub fn preprocess(&self, image: &RgbImage) -> Vec<f32> {
        let size = self.config.image_size as u32;
        let (w, h) = (image.width().max(1), image.height().max(1));
        let scale = size as f32 / w.min(h) as f32;
        let (sw, sh) = (
            ((w as f32 * scale).round() as u32).max(size),
            ((h as f32 * scale).round() as u32).max(size),
        );
        let resized =
            image::imageops::resize(image, sw, sh, image::imageops::FilterType::CatmullRom);
        let (x0, y0) = ((sw - size) / 2, (sh - size) / 2);
        let n = (size * size) as usize;
        let mut chw = vec![0.0f32; 3 * n];
        for y in 0..size {
            for x in 0..size {
                let p = resized.get_pixel(x0 + x, y0 + y).0;
                for c in 0..3 {
                    chw[c * n + (y * size + x) as usize] =
                        (f32::from(p[c]) / 255.0 - MEAN[c]) / STD[c];
                }
            }
        }
        chw
    }

    /// L2-normalised embeddings of images, one row each.
    pub fn embed(&self, images: &[RgbImage]) -> Result<Vec<Vec<f32>>, ClipError> {
        if images.is_empty() {
            return Ok(Vec::new());
        }
        let fail = |e: candle_core::Error| ClipError {
            path: self.path.clone(),
            message: format!("cannot run the image encoder: {e}"),
        };
        let size = self.config.image_size;
        let pixels: Vec<f32> = images.iter().flat_map(|i| self.preprocess(i)).collect();
        let input =
            Tensor::from_vec(pixels, (images.len(), 3, size, size), &self.device).map_err(fail)?;
        let pooled = self.model.forward(&input).map_err(fail)?;
        let embeds = self.projection.forward(&pooled).map_err(fail)?;
        let norm = embeds
            .sqr()
            .and_then(|s| s.sum_keepdim(1))
            .and_then(|s| s.sqrt())
            .and_then(|s| s.clamp(1e-12, f64::MAX))
            .map_err(fail)?;
        let unit = embeds.broadcast_div(&norm).map_err(fail)?;
        unit.to_vec2::<f32>().map_err(fail)
    }
}
