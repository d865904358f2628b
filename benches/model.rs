//! Model benchmarks in the reference's setting (model-spec.md): the paper configuration, one
//! segment (T_v = T_a = 32 rows, T_t = 20 subtitle vectors) decoded greedily for 30 tokens
//! with the KV cache (no early stop, argmax over the whole vocabulary), and one multi-task
//! training step at batch 32 (30 action and 20 caption positions: forward, backward, Adam).
//! Also a 768x768 matrix multiply, the machine's rate that the FLOP shares refer to.

use std::collections::HashSet;

// As in the sous binary: a large tensor per op would otherwise be a fresh mmap and page
// faults each time (and `main` below keeps freed memory, as the binary's batch commands do).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use candle_core::{Device, Tensor};
use candle_nn::Optimizer;
use criterion::{Criterion, criterion_group};
use rand::SeedableRng;
use sous::bench::speed;
use sous::model::data::{Example, batch_inputs};
use sous::model::flops;
use sous::model::layers::Ctx;
use sous::model::train::{Mode, batch_loss_for_tests};

fn bench(c: &mut Criterion) {
    let dev = Device::Cpu;
    let mut g = c.benchmark_group("model");
    g.sample_size(10);

    let a = Tensor::randn(0f32, 1.0, (768, 768), &dev).expect("a matrix");
    let b = Tensor::randn(0f32, 1.0, (768, 768), &dev).expect("a matrix");
    g.bench_function("matmul_768", |bench| {
        bench.iter(|| a.matmul(&b).expect("matmul"))
    });

    let bt = b.t().expect("a view");
    g.bench_function("matmul_768_transposed_rhs", |bench| {
        bench.iter(|| a.matmul(&bt).expect("matmul"))
    });
    let x = Tensor::randn(0f32, 1.0, (32, 768), &dev).expect("rows");
    g.bench_function("linear_32x768x768", |bench| {
        bench.iter(|| x.matmul(&b).expect("matmul"))
    });
    g.bench_function("linear_32x768x768_transposed", |bench| {
        bench.iter(|| x.matmul(&bt).expect("matmul"))
    });
    let one = Tensor::randn(0f32, 1.0, (1, 300), &dev).expect("a row");
    let w = Tensor::randn(0f32, 1.0, (300, 768), &dev).expect("a matrix");
    g.bench_function("linear_1x300x768", |bench| {
        bench.iter(|| one.matmul(&w).expect("matmul"))
    });

    let model = speed::reference_model("paper", 1, &dev).expect("the paper model");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let one = speed::reference_example(&mut rng, 0, true);
    let inputs =
        batch_inputs(&[&one], &model.config, &model.vocab, &HashSet::new(), &dev).expect("inputs");
    eprintln!(
        "paper segment: {:.3} GFLOP; training step: {:.2} GFLOP",
        flops::inference(&model.config, 32, 32, 20, 30) / 1e9,
        flops::train_step(&model.config, 32, 32, 32, 20, 30, 20) / 1e9
    );
    g.bench_function("infer_paper_greedy30_kv", |bench| {
        bench.iter(|| speed::infer_greedy(&model, &inputs, 30).expect("decode"))
    });
    g.bench_function("encode_paper", |bench| {
        bench.iter(|| model.net.encode(&inputs, &Ctx::eval()).expect("encode"))
    });

    let batch: Vec<Example> = (0..32)
        .map(|i| speed::reference_example(&mut rng, i, true))
        .collect();
    let refs: Vec<&Example> = batch.iter().collect();
    let mut adam = speed::adam(&model, &["E.", "T.", "Dact.", "Dcap."]).expect("the optimizer");
    let mut step = 0u64;
    g.bench_function("train_step_paper_b32", |bench| {
        bench.iter(|| {
            step += 1;
            let ctx = Ctx::train(0.1, step);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(step);
            let loss =
                batch_loss_for_tests(&model, &refs, Mode::Multitask, &ctx, &mut rng).expect("loss");
            adam.backward_step(&loss).expect("step");
        })
    });
    g.finish();
}

/// Ten spoken instructions, as a teacher's lesson says them.
const LESSON: [&str; 10] = [
    "okay so first you wanna grab a bowl and set it down right here",
    "then um pour in some of the cereal, not too much",
    "and now the milk goes on top of that",
    "put the chicken in the oven for twenty minutes",
    "you want to open the fridge and take out the milk",
    "right, now grate the cheese over the pasta",
    "take the knife and cut the onion into small pieces",
    "turn on the tap and wash the tomatoes",
    "stir the soup with the wooden spoon",
    "finally put the plate back in the cupboard",
];

/// The bundled model writing the steps of a lesson of ten 20 s segments (40 visual and audio
/// rows each, the built-in extractors' rate), each step scored with 3 alternatives, as `sous
/// generate` and the studio's Generate do once the features are extracted.
fn lesson(c: &mut Criterion) {
    let dev = Device::Cpu;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default");
    let vocab = sous::steps::Vocabulary::epic100();
    let model = sous::model::checkpoint::load_for(&dir, &dev, &vocab).expect("the bundled model");
    if let Some(why) = model.missing_text_encoder() {
        eprintln!("lesson_10_segments_bundled: skipped, {why}");
        return;
    }
    let opts = sous::model::DecodeOptions::within(&vocab, &model.vocab.actions, None);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut matrix = |rows: usize, cols: usize| {
        use rand::Rng;
        sous::features::npy::Matrix {
            rows,
            cols,
            data: (0..rows * cols)
                .map(|_| rng.random_range(-1.0f32..1.0))
                .collect(),
        }
    };
    let features: Vec<sous::features::LoadedFeatures> = (0..LESSON.len())
        .map(|_| sous::features::LoadedFeatures {
            visual: Some(matrix(40, model.config.visual_in)),
            audio: matrix(40, model.config.audio_in),
            text: sous::features::npy::Matrix::zeros(1, 300),
            tokens: Vec::new(),
        })
        .collect();
    let generator = sous::model::lesson_gen::Generator {
        model: &model,
        vocab: &vocab,
        opts: &opts,
        device: &dev,
        source: &dir,
    };
    let mut g = c.benchmark_group("lesson");
    g.sample_size(10);
    g.bench_function("lesson_10_segments_bundled", |bench| {
        bench.iter(|| {
            for (i, (text, f)) in LESSON.iter().zip(&features).enumerate() {
                generator
                    .segment(
                        i,
                        Some(text.to_string()),
                        Some(f),
                        sous::model::lesson_gen::DEFAULT_ALTERNATIVES,
                    )
                    .expect("steps");
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench, lesson);
// criterion_main!, with the thread and memory settings of the sous binary first.
fn main() {
    sous::model::cpu::configure_threads();
    sous::model::cpu::keep_freed_memory();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
