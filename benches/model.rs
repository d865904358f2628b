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

criterion_group!(benches, bench);
// criterion_main!, with the thread and memory settings of the sous binary first.
fn main() {
    sous::model::cpu::configure_threads();
    sous::model::cpu::keep_freed_memory();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
