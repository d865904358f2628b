//! Model benchmarks in the reference's setting (model-spec.md): the paper configuration, one
//! segment (T_v = T_a = 32 rows, T_t = 20 subtitle vectors) decoded greedily for 30 tokens
//! with the KV cache (no early stop, argmax over the whole vocabulary), and one multi-task
//! training step at batch 32 (30 action and 20 caption positions: forward, backward, Adam).
//! Also a 768x768 matrix multiply, the machine's rate that the FLOP shares refer to.

use std::collections::HashSet;

// As in the sous binary: a large tensor per op would otherwise be a fresh mmap and page
// faults each time.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use candle_core::{D, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use sous::features::npy::Matrix;
use sous::model::data::{Example, batch_inputs};
use sous::model::layers::Ctx;
use sous::model::train::{Mode, batch_loss_for_tests};
use sous::model::vocab::{ActionVocab, BOS, EOS, WordVocab};
use sous::model::{Model, ModelConfig, Vocabularies, flops};

fn paper_model() -> Model {
    let c = ModelConfig::preset("paper").expect("the paper preset");
    let vocab = Vocabularies {
        actions: ActionVocab {
            verbs: (0..97).map(|i| format!("v{i}")).collect(),
            nouns: (0..300).map(|i| format!("n{i}")).collect(),
        },
        captions: WordVocab::from_words(
            sous::model::vocab::SPECIALS
                .iter()
                .map(|s| s.to_string())
                .chain((5..5000).map(|i| format!("w{i}")))
                .collect(),
        ),
        subtitles: WordVocab::from_words(vec![]),
        lexicon: None,
    };
    Model::new(c, vocab, 1, &Device::Cpu).expect("the model")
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

fn example(rng: &mut impl Rng, i: usize) -> Example {
    let mut actions: Vec<u32> = (0..29)
        .map(|k| 5 + ((i * 7 + k * 13) % 397) as u32)
        .collect();
    actions.push(EOS);
    let caption: Vec<String> = (0..19)
        .map(|k| format!("w{}", 5 + (i * 31 + k * 17) % 4995))
        .collect();
    Example {
        id: format!("clip{i}"),
        visual: Some(matrix(rng, 32, 1024)),
        audio: Some(matrix(rng, 32, 768)),
        text_vectors: Some(matrix(rng, 20, 300)),
        subtitle: None,
        actions: Some(actions),
        action_text: None,
        caption: Some(caption.join(" ")),
    }
}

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

    let model = paper_model();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let one = example(&mut rng, 0);
    let inputs =
        batch_inputs(&[&one], &model.config, &model.vocab, &HashSet::new(), &dev).expect("inputs");
    eprintln!(
        "paper segment: {:.3} GFLOP; training step: {:.2} GFLOP",
        flops::inference(&model.config, 32, 32, 20, 30) / 1e9,
        flops::train_step(&model.config, 32, 32, 32, 20, 30, 20) / 1e9
    );
    g.bench_function("infer_paper_greedy30_kv", |bench| {
        bench.iter(|| {
            let ctx = Ctx::eval();
            let memories = model.net.encode(&inputs, &ctx).expect("encode");
            let mut cache = model.net.actions.start(&memories).expect("cache");
            let mut token = BOS;
            for _ in 0..30 {
                let ids = Tensor::from_vec(vec![token], (1, 1), &dev).expect("ids");
                let logp = model
                    .net
                    .actions
                    .step_logits(&ids, &mut cache, &memories, &ctx)
                    .expect("step");
                token = logp
                    .argmax(D::Minus1)
                    .expect("argmax")
                    .to_vec1::<u32>()
                    .expect("token")[0];
            }
            token
        })
    });
    g.bench_function("encode_paper", |bench| {
        bench.iter(|| model.net.encode(&inputs, &Ctx::eval()).expect("encode"))
    });

    let batch: Vec<Example> = (0..32).map(|i| example(&mut rng, i)).collect();
    let refs: Vec<&Example> = batch.iter().collect();
    let mut adam = AdamW::new(
        model.params.vars(&["E.", "T.", "Dact.", "Dcap."]),
        ParamsAdamW {
            lr: 1e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        },
    )
    .expect("the optimizer");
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

criterion_group!(benches, bench);
criterion_main!(benches);
