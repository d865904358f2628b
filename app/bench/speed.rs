//! The model's speed in the reference's setting (model-spec.md), timed the way the PyTorch
//! reference times itself (`torch_avt.py bench`): warm-up runs, then the median of timed
//! repetitions of each case, so that `scripts/bench-peer` can set the two side by side.
//!
//! The cases: a 768x768 matrix multiply (the machine's rate), one segment of the paper
//! configuration encoded and decoded greedily for 30 tokens with the KV cache, the encoder
//! alone, one multi-task training step at batch 32 and one weak-supervision step at batch 32
//! (each forward, backward and Adam).

use std::collections::HashSet;
use std::time::Instant;

use candle_core::{D, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::features::npy::Matrix;
use crate::model::data::{Example, batch_inputs};
use crate::model::layers::Ctx;
use crate::model::train::{Mode, batch_loss_for_tests, weak_loss_for_tests};
use crate::model::vocab::{ActionVocab, BOS, EOS, SPECIALS, WordVocab};
use crate::model::{Model, ModelConfig, Vocabularies, flops};

/// The cases, by the names the reference's JSON uses.
pub const CASES: [&str; 5] = [
    "matmul_768",
    "infer_cached",
    "encode_only",
    "train_multitask",
    "weak_step",
];

/// What to time.
#[derive(Debug, Clone)]
pub struct SpeedOptions {
    pub config: String,
    pub reps: usize,
    pub warmup: usize,
    /// Cases to run (all when empty).
    pub only: Vec<String>,
    pub seed: u64,
}

/// One case's timings, in milliseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    pub reps: usize,
    pub warmup: usize,
    pub all_ms: Vec<f64>,
    /// Analytic GFLOP (matrix multiplies, 2mnk), where known.
    pub gflop: Option<f64>,
    pub gflops_median: Option<f64>,
}

/// The whole run.
#[derive(Debug, Clone, Serialize)]
pub struct SpeedReport {
    pub config: String,
    pub threads: usize,
    pub features: Vec<&'static str>,
    pub params: usize,
    pub results: std::collections::BTreeMap<String, Timing>,
    /// The process's peak resident memory (VmHWM) after the run, MB.
    pub peak_rss_mb: Option<f64>,
}

/// The cargo features of this build that change the model's speed.
pub fn build_features() -> Vec<&'static str> {
    let mut f = Vec::new();
    if cfg!(feature = "mkl") {
        f.push("mkl");
    }
    if cfg!(feature = "cuda") {
        f.push("cuda");
    }
    f
}

/// A model of configuration `config` with the reference's vocabularies: 97 + 300 action
/// tokens and 5,000 caption words, initialised from `seed`.
pub fn reference_model(config: &str, seed: u64, dev: &Device) -> Result<Model, super::BenchError> {
    let c = ModelConfig::preset(config).ok_or_else(|| {
        super::BenchError::Invalid(format!(
            "no configuration '{config}': the presets are paper, small and tiny"
        ))
    })?;
    let vocab = Vocabularies {
        actions: ActionVocab {
            verbs: (0..97).map(|i| format!("v{i}")).collect(),
            nouns: (0..300).map(|i| format!("n{i}")).collect(),
        },
        captions: WordVocab::from_words(
            SPECIALS
                .iter()
                .map(|s| s.to_string())
                .chain((SPECIALS.len()..5000).map(|i| format!("w{i}")))
                .collect(),
        ),
        subtitles: WordVocab::from_words(vec![]),
        lexicon: None,
        text_states: None,
    };
    Ok(Model::new(c, vocab, seed, dev)?)
}

fn matrix(rng: &mut impl Rng, rows: usize, cols: usize) -> Matrix {
    Matrix {
        rows,
        cols,
        data: (0..rows * cols)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect(),
    }
}

/// Example `i` of the reference's shapes: 32 visual rows of 1024, 32 audio rows of 768, 20
/// subtitle vectors of 300, 29 actions and `</s>`, a caption of 19 words; `actions: false`
/// leaves the actions out (a video with a caption only, for the weak step).
pub fn reference_example(rng: &mut impl Rng, i: usize, actions: bool) -> Example {
    let mut seq: Vec<u32> = (0..29)
        .map(|k| 5 + ((i * 7 + k * 13) % 397) as u32)
        .collect();
    seq.push(EOS);
    let caption: Vec<String> = (0..19)
        .map(|k| format!("w{}", 5 + (i * 31 + k * 17) % 4995))
        .collect();
    Example {
        id: format!("clip{i}"),
        visual: Some(matrix(rng, 32, 1024)),
        audio: Some(matrix(rng, 32, 768)),
        text_vectors: Some(matrix(rng, 20, 300)),
        subtitle: None,
        actions: actions.then_some(seq),
        action_text: None,
        caption: Some(caption.join(" ")),
    }
}

/// Greedy decoding of one segment for `tokens` tokens with the KV cache: no early stop, the
/// argmax over the whole vocabulary (the reference's `infer_cached`).
pub fn infer_greedy(
    model: &Model,
    inputs: &crate::model::net::Inputs,
    tokens: usize,
) -> candle_core::Result<u32> {
    let dev = model.device();
    let ctx = Ctx::eval();
    let memories = model.net.encode(inputs, &ctx)?;
    let mut cache = model.net.actions.start(&memories)?;
    let mut token = BOS;
    for _ in 0..tokens {
        let ids = Tensor::from_vec(vec![token], (1, 1), dev)?;
        let logp = model
            .net
            .actions
            .step_logits(&ids, &mut cache, &memories, &ctx)?;
        token = logp.argmax(D::Minus1)?.to_vec1::<u32>()?[0];
    }
    Ok(token)
}

/// Adam as the reference steps it (lr 1e-4, betas 0.9 and 0.999, eps 1e-8, no weight decay)
/// over the parameters whose names start with one of `prefixes`.
pub fn adam(model: &Model, prefixes: &[&str]) -> candle_core::Result<AdamW> {
    AdamW::new(
        model.params.vars(prefixes),
        ParamsAdamW {
            lr: 1e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        },
    )
}

fn time(
    warmup: usize,
    reps: usize,
    gflop: Option<f64>,
    mut f: impl FnMut() -> candle_core::Result<()>,
) -> candle_core::Result<Timing> {
    for _ in 0..warmup {
        f()?;
    }
    let mut all = Vec::with_capacity(reps);
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        f()?;
        all.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let mut sorted = all.clone();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let median = if n % 2 == 1 {
        sorted[n / 2]
    } else {
        (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0
    };
    Ok(Timing {
        median_ms: median,
        min_ms: sorted[0],
        max_ms: sorted[n - 1],
        reps: n,
        warmup,
        all_ms: all,
        gflop,
        gflops_median: gflop.map(|g| g / (median / 1e3)),
    })
}

/// Runs the cases and reports each one as it finishes through `progress`.
pub fn run(
    opts: &SpeedOptions,
    mut progress: impl FnMut(&str, &Timing),
) -> Result<SpeedReport, super::BenchError> {
    for o in &opts.only {
        if !CASES.contains(&o.as_str()) {
            return Err(super::BenchError::Invalid(format!(
                "unknown case '{o}'; the cases are {}",
                CASES.join(", ")
            )));
        }
    }
    let wanted = |c: &str| opts.only.is_empty() || opts.only.iter().any(|o| o == c);
    let dev = Device::Cpu;
    let mut results = std::collections::BTreeMap::new();
    let mut record = |name: &str, t: Timing| {
        progress(name, &t);
        results.insert(name.to_string(), t);
    };
    if wanted("matmul_768") {
        let a = Tensor::randn(0f32, 1.0, (768, 768), &dev)?;
        let b = Tensor::randn(0f32, 1.0, (768, 768), &dev)?;
        let g = 2.0 * 768f64.powi(3) / 1e9;
        record(
            "matmul_768",
            time(opts.warmup, opts.reps, Some(g), || a.matmul(&b).map(drop))?,
        );
    }
    let model = reference_model(&opts.config, opts.seed, &dev)?;
    let c = &model.config;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let one = reference_example(&mut rng, 0, true);
    let inputs = batch_inputs(&[&one], c, &model.vocab, &HashSet::new(), &dev)?;
    if wanted("infer_cached") {
        let g = flops::inference(c, 32, 32, 20, 30) / 1e9;
        record(
            "infer_cached",
            time(opts.warmup, opts.reps, Some(g), || {
                infer_greedy(&model, &inputs, 30).map(drop)
            })?,
        );
    }
    if wanted("encode_only") {
        record(
            "encode_only",
            time(opts.warmup, opts.reps, None, || {
                model.net.encode(&inputs, &Ctx::eval()).map(drop)
            })?,
        );
    }
    if wanted("train_multitask") {
        let batch: Vec<Example> = (0..32)
            .map(|i| reference_example(&mut rng, i, true))
            .collect();
        let refs: Vec<&Example> = batch.iter().collect();
        let mut adam = adam(&model, &["E.", "T.", "Dact.", "Dcap."])?;
        let mut step = 0u64;
        let g = flops::train_step(c, 32, 32, 32, 20, 30, 20) / 1e9;
        record(
            "train_multitask",
            time(opts.warmup, opts.reps, Some(g), || {
                step += 1;
                let ctx = Ctx::train(c.dropout, step);
                let mut rng = ChaCha8Rng::seed_from_u64(step);
                let loss = batch_loss_for_tests(&model, &refs, Mode::Multitask, &ctx, &mut rng)?;
                adam.backward_step(&loss)
            })?,
        );
    }
    if wanted("weak_step") {
        let batch: Vec<Example> = (0..32)
            .map(|i| reference_example(&mut rng, i, false))
            .collect();
        let refs: Vec<&Example> = batch.iter().collect();
        let mut adam = adam(&model, &["E.", "T.", "Dact."])?;
        let mut step = 0u64;
        record(
            "weak_step",
            time(opts.warmup, opts.reps, None, || {
                step += 1;
                let ctx = Ctx::train(c.dropout, step);
                let mut rng = ChaCha8Rng::seed_from_u64(step);
                let loss = weak_loss_for_tests(&model, &refs, &ctx, &mut rng)?;
                adam.backward_step(&loss)
            })?,
        );
    }
    Ok(SpeedReport {
        config: opts.config.clone(),
        threads: candle_core::utils::get_num_threads(),
        features: build_features(),
        params: model.params.count(),
        results,
        peak_rss_mb: crate::progress::peak_rss_mb(),
    })
}
