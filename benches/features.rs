//! Feature extraction benchmarks: the whole built-in pipeline on a 10 s 640x360 H.264 + AAC
//! clip (decode, visual descriptor, filterbanks; its time over 10 s is the real-time factor),
//! the parts on their own, and CLIP ViT-B/32 image embeddings with random weights of the
//! real size (the cost does not depend on the values).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use candle_core::{Device, Tensor};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sous::features::audio::{Fbank, pooled_features};
use sous::features::clip::ClipImageEncoder;
use sous::features::text::{HashEmbedder, TextEmbedder};
use sous::features::{DEFAULT_RATE_HZ, Extractor, visual};

fn make_clip(dir: &Path) -> Option<PathBuf> {
    let out = dir.join("clip_640x360_10s.mp4");
    let status = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-y"])
        .args(["-f", "lavfi", "-i", "testsrc2=size=640x360:rate=30"])
        .args(["-f", "lavfi", "-i", "sine=frequency=440:sample_rate=44100"])
        .args([
            "-t", "10", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-g", "60",
        ])
        .args(["-c:a", "aac", "-shortest"])
        .arg(&out)
        .status()
        .ok()?;
    status.success().then_some(out)
}

/// Random weights with the shapes of OpenAI's CLIP ViT-B/32 vision tower.
fn vit_b32(dir: &Path) -> PathBuf {
    let mut t = HashMap::new();
    let dev = Device::Cpu;
    let mut put = |name: String, shape: &[usize]| {
        let tensor = Tensor::randn(0f32, 0.02, shape, &dev).expect("random weights");
        t.insert(name, tensor);
    };
    let v = "vision_model";
    put(format!("{v}.embeddings.class_embedding"), &[768]);
    put(
        format!("{v}.embeddings.patch_embedding.weight"),
        &[768, 3, 32, 32],
    );
    put(
        format!("{v}.embeddings.position_embedding.weight"),
        &[50, 768],
    );
    for ln in ["pre_layrnorm", "post_layernorm"] {
        put(format!("{v}.{ln}.weight"), &[768]);
        put(format!("{v}.{ln}.bias"), &[768]);
    }
    for i in 0..12 {
        let l = format!("{v}.encoder.layers.{i}");
        for p in ["q_proj", "k_proj", "v_proj", "out_proj"] {
            put(format!("{l}.self_attn.{p}.weight"), &[768, 768]);
            put(format!("{l}.self_attn.{p}.bias"), &[768]);
        }
        for ln in ["layer_norm1", "layer_norm2"] {
            put(format!("{l}.{ln}.weight"), &[768]);
            put(format!("{l}.{ln}.bias"), &[768]);
        }
        put(format!("{l}.mlp.fc1.weight"), &[3072, 768]);
        put(format!("{l}.mlp.fc1.bias"), &[3072]);
        put(format!("{l}.mlp.fc2.weight"), &[768, 3072]);
        put(format!("{l}.mlp.fc2.bias"), &[768]);
    }
    put("visual_projection.weight".into(), &[512, 768]);
    let path = dir.join("vit_b32.safetensors");
    candle_core::safetensors::save(&t, &path).expect("write the weights");
    path
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let mut g = c.benchmark_group("features");
    g.sample_size(10);
    let extractor = Extractor::new(
        DEFAULT_RATE_HZ,
        TextEmbedder::Hash(HashEmbedder { dim: 300 }),
    );
    match make_clip(dir.path()) {
        Some(clip) => {
            g.bench_function("video_640x360_10s", |b| {
                b.iter(|| extractor.video(&clip).expect("features"))
            });
        }
        None => eprintln!("video benchmark skipped: no ffmpeg program to make the clip"),
    }
    let samples: Vec<f32> = (0..160_000)
        .map(|i| (i as f32 * 0.173).sin() * 0.3)
        .collect();
    let fbank = Fbank::new();
    g.bench_function("audio_fbank_10s", |b| {
        b.iter(|| pooled_features(&fbank, &samples, 0.5, 20))
    });
    let frame = image::RgbImage::from_fn(
        visual::DESCRIPTOR_WIDTH,
        visual::DESCRIPTOR_HEIGHT,
        |x, y| image::Rgb([(x * 3) as u8, (y * 5) as u8, ((x + y) * 2) as u8]),
    );
    g.throughput(Throughput::Elements(1));
    g.bench_function("visual_describe_frame", |b| {
        b.iter(|| visual::describe(&frame))
    });
    let clip = ClipImageEncoder::load(&vit_b32(dir.path())).expect("the weights load");
    let images: Vec<image::RgbImage> = (0..16)
        .map(|k| {
            image::RgbImage::from_fn(640, 360, |x, y| image::Rgb([(x + k) as u8, y as u8, 90]))
        })
        .collect();
    g.throughput(Throughput::Elements(16));
    g.bench_function("clip_vit_b32_16_frames", |b| {
        b.iter(|| clip.embed(&images).expect("embeddings"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
