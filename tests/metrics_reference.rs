//! `sous metrics` against coco-caption (pycocoevalcap 1.2: Stanford PTBTokenizer, BLEU,
//! METEOR 1.5 jar) on generated action-sequence corpora over the EPIC-100 keys.
//! Needs the reference tools that scripts/setup installs (Java and target/pyref).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use sous::metrics::jar::MeteorJar;
use sous::metrics::{Meteor, score_corpus, tokenize_line};
use sous::steps::Vocabulary;

use common::corpus::{Noise, corpus};

use common::python::{reference_python, run_reference};

/// The METEOR 1.5 jar that pycocoevalcap ships.
fn meteor_jar() -> PathBuf {
    let out = Command::new(reference_python())
        .args([
            "-c",
            "import os, pycocoevalcap.meteor.meteor as m; print(os.path.dirname(m.__file__))",
        ])
        .output()
        .expect("run the reference python");
    assert!(
        out.status.success(),
        "pycocoevalcap is not installed: run scripts/setup"
    );
    let dir = String::from_utf8(out.stdout).unwrap();
    Path::new(dir.trim()).join("meteor-1.5.jar")
}

fn epic_keys() -> (Vec<String>, Vec<String>) {
    let vocab = Vocabulary::epic100();
    let keys =
        |list: &sous::steps::ClassList| list.classes().iter().map(|c| c.key.clone()).collect();
    (keys(vocab.verbs()), keys(vocab.nouns()))
}

struct Case {
    name: String,
    hyps: Vec<String>,
    refs: Vec<Vec<String>>,
}

fn cases() -> Vec<Case> {
    let (verbs, nouns) = epic_keys();
    let mut rng = ChaCha8Rng::seed_from_u64(2023);
    let mut out = Vec::new();
    for (i, (p, refs, lines)) in [
        (0.0, 1, 50),
        (0.05, 1, 300),
        (0.15, 1, 300),
        (0.3, 2, 300),
        (0.5, 3, 300),
        (0.8, 1, 200),
    ]
    .into_iter()
    .enumerate()
    {
        let (hyps, refs) = corpus(&mut rng, &verbs, &nouns, lines, refs, Noise::uniform(p));
        out.push(Case {
            name: format!("noise{p}-refs{}-{i}", refs[0].len()),
            hyps,
            refs,
        });
    }
    // Reordering only: every step right, in the wrong order.
    let (hyps, refs) = corpus(
        &mut rng,
        &verbs,
        &nouns,
        300,
        1,
        Noise {
            substitute: 0.0,
            delete: 0.0,
            insert: 0.0,
            swap: 0.5,
        },
    );
    out.push(Case {
        name: "reorder".into(),
        hyps,
        refs,
    });
    out
}

fn coco_reference(cases: &[Case]) -> Vec<Value> {
    let request = json!({
        "corpora": cases.iter().map(|c| json!({"name": c.name, "hyps": c.hyps, "refs": c.refs})).collect::<Vec<_>>()
    });
    run_reference("coco_metrics.py", &request)["results"]
        .as_array()
        .unwrap()
        .clone()
}

#[test]
fn bleu_and_meteor_agree_with_coco_caption() {
    let cases = cases();
    let reference = coco_reference(&cases);
    let meteor = Meteor::english();
    let mut report = Vec::new();
    for (case, expected) in cases.iter().zip(&reference) {
        // The tokeniser agrees with Stanford's PTBTokenizer line by line.
        for (h, tok) in case
            .hyps
            .iter()
            .zip(expected["hyps_tok"].as_array().unwrap())
        {
            assert_eq!(
                tokenize_line(h),
                tok.as_str().unwrap(),
                "{}: tokenising {h:?}",
                case.name
            );
        }
        let ours = score_corpus(&meteor, &case.hyps, &case.refs);
        let (b1, b2, m) = (
            expected["bleu1"].as_f64().unwrap(),
            expected["bleu2"].as_f64().unwrap(),
            expected["meteor"].as_f64().unwrap(),
        );
        report.push(format!(
            "{:<22} bleu1 {:.6}/{:.6} bleu2 {:.6}/{:.6} meteor {:.6}/{:.6}",
            case.name, ours.bleu1, b1, ours.bleu2, b2, ours.meteor, m
        ));
        assert!(
            (ours.bleu1 - b1).abs() < 1e-6,
            "{}: BLEU-1 {} vs coco {}",
            case.name,
            ours.bleu1,
            b1
        );
        assert!(
            (ours.bleu2 - b2).abs() < 1e-6,
            "{}: BLEU-2 {} vs coco {}",
            case.name,
            ours.bleu2,
            b2
        );
        assert!(
            (ours.meteor - m).abs() < 0.005,
            "{}: METEOR {} vs jar {}\n{}",
            case.name,
            ours.meteor,
            m,
            report.join("\n")
        );
    }
    println!("{}", report.join("\n"));
}

/// With the same modules (`-m "exact stem synonym"`), the statistics of every segment are the
/// jar's, number for number, and so are the pooled scores.
#[test]
fn meteor_statistics_equal_the_jar_with_the_same_modules() {
    let meteor = Meteor::english();
    let mut jar = MeteorJar::start_with_args(&meteor_jar(), &["-m", "exact stem synonym"])
        .expect("start the METEOR jar");
    for case in cases() {
        let hyps: Vec<String> = case.hyps.iter().map(|h| tokenize_line(h)).collect();
        let refs: Vec<Vec<String>> = case
            .refs
            .iter()
            .map(|r| r.iter().map(|x| tokenize_line(x)).collect())
            .collect();
        for (h, r) in hyps.iter().zip(&refs) {
            let r: Vec<&str> = r.iter().map(String::as_str).collect();
            assert_eq!(
                meteor.best_stats(h, &r).to_string(),
                jar.stats(h, &r).unwrap(),
                "{}: {h:?} vs {r:?}",
                case.name
            );
        }
        let (pooled, _) = jar.score(&hyps, &refs).unwrap();
        let ours = score_corpus(&meteor, &case.hyps, &case.refs).meteor;
        assert!(
            (ours - pooled).abs() < 1e-12,
            "{}: {ours} vs {pooled}",
            case.name
        );
    }
}
