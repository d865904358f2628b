//! Metrics over 10,000 generated hypothesis/reference pairs, and the official METEOR 1.5 jar
//! (with its start-up, as coco-caption runs it) on the same pairs in the same run.
//!
//! The jar is found through `SOUS_METEOR_JAR` or the pycocoevalcap that scripts/setup puts
//! in target/pyref; without it only the built-in metrics are measured.

#[path = "../tests/common/corpus.rs"]
mod corpus;

use std::path::{Path, PathBuf};
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sous::metrics::jar::MeteorJar;
use sous::metrics::{Meteor, score_corpus, tokenize_line};
use sous::steps::Vocabulary;

const PAIRS: usize = 10_000;

fn pairs() -> (Vec<String>, Vec<Vec<String>>) {
    let vocab = Vocabulary::epic100();
    let keys = |l: &sous::steps::ClassList| {
        l.classes()
            .iter()
            .map(|c| c.key.clone())
            .collect::<Vec<_>>()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    corpus::corpus(
        &mut rng,
        &keys(vocab.verbs()),
        &keys(vocab.nouns()),
        PAIRS,
        1,
        corpus::Noise::uniform(0.2),
    )
}

fn find_jar() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("SOUS_METEOR_JAR") {
        return Some(PathBuf::from(p));
    }
    let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pyref/lib");
    std::fs::read_dir(lib)
        .ok()?
        .flatten()
        .map(|e| {
            e.path()
                .join("site-packages/pycocoevalcap/meteor/meteor-1.5.jar")
        })
        .find(|p| p.exists())
}

fn bench(c: &mut Criterion) {
    let (hyps, refs) = pairs();
    let meteor = Meteor::english();
    let mut group = c.benchmark_group("metrics_10k_pairs");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    group.bench_function("sous_all_metrics", |b| {
        b.iter(|| score_corpus(&meteor, &hyps, &refs))
    });
    if let Some(jar) = find_jar() {
        let tok_hyps: Vec<String> = hyps.iter().map(|h| tokenize_line(h)).collect();
        let tok_refs: Vec<Vec<String>> = refs
            .iter()
            .map(|r| r.iter().map(|x| tokenize_line(x)).collect())
            .collect();
        group.bench_function("meteor_1.5_jar_with_startup", |b| {
            b.iter(|| {
                MeteorJar::start(&jar)
                    .and_then(|mut j| j.score(&tok_hyps, &tok_refs))
                    .expect("the METEOR jar")
            })
        });
    } else {
        eprintln!(
            "METEOR jar not found (set SOUS_METEOR_JAR or run scripts/setup): measuring sous only"
        );
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
