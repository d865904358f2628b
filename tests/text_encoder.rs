//! The pretrained text encoder (all-MiniLM-L6-v2, installed by scripts/setup) through candle,
//! against a numpy BERT written from the paper (tests/reference/minilm.py), and its bad
//! inputs.

mod common;

use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use sous::features::minilm::TextEncoder;

/// The encoder scripts/setup installs.
fn installed() -> PathBuf {
    common::text_encoder()
}

fn words(text: &str) -> Vec<String> {
    sous::features::text::tokenize(text)
}

fn max_diff(a: &[f32], b: &[Value]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - y.as_f64().unwrap()).abs())
        .fold(0.0, f64::max)
}

#[test]
fn minilm_matches_a_numpy_bert_on_narrations_speech_and_other_scripts() {
    let dir = installed();
    let enc = TextEncoder::load(&dir).unwrap();
    assert_eq!(enc.dim(), 384);
    // BERT uncased's own ids for these words.
    assert_eq!(
        enc.token_ids("hello world").unwrap(),
        [101, 7592, 2088, 102]
    );
    let texts = [
        "pour celery into pan",
        "okay so now we're going to add two cups of flour into the bowl",
        "Right, now grate the cheese... and then, um, put it on the pizza!",
        "把鸡蛋打进碗里 🍳 dann Milch dazu",
    ];
    let inputs: Vec<Vec<u32>> = texts.iter().map(|t| enc.token_ids(t).unwrap()).collect();
    let reference =
        common::python::run_reference("minilm.py", &json!({ "dir": dir, "inputs": inputs }));
    for (text, want) in texts.iter().zip(reference.as_array().unwrap()) {
        let got = enc.sentence(text).unwrap();
        let d = max_diff(&got, want["sentence"].as_array().unwrap());
        assert!(d < 1e-4, "{text}: {d}");
    }
    // Per word: the mean of its pieces' states, as the numpy states give them.
    let w = words(texts[1]);
    let (ids, word_ids) = enc.pieces(&w).unwrap();
    let reference =
        common::python::run_reference("minilm.py", &json!({ "dir": dir, "inputs": [ids] }));
    let states = reference[0]["states"].as_array().unwrap();
    let got = enc.word_states(&w).unwrap();
    assert_eq!((got.rows, got.cols), (w.len(), 384));
    for (k, _) in w.iter().enumerate() {
        let pieces: Vec<usize> = (0..word_ids.len())
            .filter(|&p| word_ids[p] == Some(k as u32))
            .collect();
        assert!(!pieces.is_empty());
        let mean: Vec<Value> = (0..384)
            .map(|c| {
                json!(
                    pieces
                        .iter()
                        .map(|&p| states[p][c].as_f64().unwrap())
                        .sum::<f64>()
                        / pieces.len() as f64
                )
            })
            .collect();
        let row = &got.data[k * 384..(k + 1) * 384];
        assert!(max_diff(row, &mean) < 1e-4, "word {k} ({})", w[k]);
    }
    // It reads meaning: a paraphrase is nearer than another action.
    let cos = |a: &str, b: &str| {
        let (a, b) = (enc.sentence(a).unwrap(), enc.sentence(b).unwrap());
        a.iter().zip(&b).map(|(x, y)| x * y).sum::<f32>()
    };
    assert!(cos("take the cup", "grab the mug") > cos("take the cup", "turn on the oven"));
}

#[test]
fn long_texts_are_read_in_windows_and_empty_words_are_zeros() {
    let enc = TextEncoder::load(&installed()).unwrap();
    let long: Vec<String> = (0..1000)
        .map(|i| ["take", "the", "cup", "and", "wash", "it"][i % 6].to_string())
        .collect();
    let m = enc.word_states(&long).unwrap();
    assert_eq!(m.rows, 1000);
    assert!(m.data.iter().all(|v| v.is_finite()));
    let none = enc.word_states(&[]).unwrap();
    assert_eq!(none.rows, 0);
}

fn copy_encoder(to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for f in ["config.json", "tokenizer.json"] {
        std::fs::copy(installed().join(f), to.join(f)).unwrap();
    }
}

#[test]
fn broken_encoder_folders_are_named_with_the_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let src = installed();
    // Truncated weights.
    let dir = tmp.path().join("truncated");
    copy_encoder(&dir);
    let weights = std::fs::read(src.join("model.safetensors")).unwrap();
    std::fs::write(dir.join("model.safetensors"), &weights[..weights.len() / 2]).unwrap();
    let err = TextEncoder::load(&dir).unwrap_err().to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("safetensors"),
        "{err}"
    );
    // A tokenizer with more tokens than the weights have rows.
    let dir = tmp.path().join("mismatch");
    copy_encoder(&dir);
    std::fs::write(dir.join("model.safetensors"), &weights).unwrap();
    let config = std::fs::read_to_string(dir.join("config.json")).unwrap();
    std::fs::write(dir.join("config.json"), config.replace("30522", "1000")).unwrap();
    let err = TextEncoder::load(&dir).unwrap_err().to_string();
    assert!(
        err.contains("tokenizer.json") && err.contains("do not belong together"),
        "{err}"
    );
    // Weights of another width than config.json says.
    std::fs::write(
        dir.join("config.json"),
        config.replace("\"hidden_size\": 384", "\"hidden_size\": 768"),
    )
    .unwrap();
    let err = TextEncoder::load(&dir).unwrap_err().to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("does not fit config.json"),
        "{err}"
    );
    // A corrupt tokenizer.
    std::fs::write(dir.join("config.json"), &config).unwrap();
    std::fs::write(dir.join("tokenizer.json"), "{\"model\": 5}").unwrap();
    let err = TextEncoder::load(&dir).unwrap_err().to_string();
    assert!(
        err.contains("tokenizer.json") && err.contains("not a tokenizer file"),
        "{err}"
    );
    // The CLI names the folder when a command needs it.
    let out = assert_cmd::Command::cargo_bin("sous")
        .unwrap()
        .args([
            "--text-encoder",
            tmp.path().join("nowhere").to_str().unwrap(),
            "paths",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("nowhere") && text.contains("not installed"),
        "{text}"
    );
}

#[test]
fn a_model_reads_subtitles_through_the_encoder_and_says_when_it_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let sous = || assert_cmd::Command::cargo_bin("sous").unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let clips = tmp.path().join("clips.jsonl");
    let ok = |args: &[&str]| {
        let out = sous().args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        out
    };
    ok(&[
        "data",
        "epic",
        "--csv",
        root.join("tests/data/epic100/EPIC_100_validation.csv")
            .to_str()
            .unwrap(),
        "--clip-steps",
        "5",
        "--spoken",
        "training",
        "--jsonl",
        clips.to_str().unwrap(),
    ]);
    let model = tmp.path().join("model");
    ok(&[
        "train",
        "--data",
        clips.to_str().unwrap(),
        "--config",
        "tiny",
        "--mode",
        "baseline",
        "--lexicon",
        "--text-states",
        "--epochs",
        "1",
        "--batch-size",
        "8",
        "--lr",
        "1e-3",
        "--out",
        model.to_str().unwrap(),
    ]);
    let config: Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["config"]["text_states"], 384, "{config}");
    let out = ok(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--data",
        clips.to_str().unwrap(),
        "--json",
    ]);
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["metrics"]["n"], 80, "{report}");
    assert!(report["metrics"]["meteor"].as_f64().is_some(), "{report}");
    // Without the encoder the model says how to install it.
    let out = sous()
        .args([
            "--text-encoder",
            tmp.path().join("nowhere").to_str().unwrap(),
            "eval",
            "--model",
            model.to_str().unwrap(),
            "--data",
            clips.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("scripts/setup") && err.contains("text encoder"),
        "{err}"
    );
    // Generating a lesson's steps without it still gives steps: the dictionary parser's
    // reading of each segment's subtitle, marked as the parser's, with a message that says
    // how to install the encoder.
    let (_lessons, lesson) = common::lesson_copy("cereal");
    let out = sous()
        .args([
            "--text-encoder",
            tmp.path().join("nowhere").to_str().unwrap(),
            "generate",
            "--model",
            model.to_str().unwrap(),
            "--lesson",
            lesson.to_str().unwrap(),
            "--overwrite",
            "--json",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("scripts/setup") && err.contains("dictionary parser"),
        "{err}"
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["model"], "dictionary-parser", "{report}");
    let loaded = sous::lesson::LoadedLesson::load(&lesson.join("lesson.json")).unwrap();
    let vocab = sous::steps::Vocabulary::epic100();
    let parser = sous::steps::Lexicon::new(&vocab);
    let subtitles = loaded.segment_subtitles().unwrap();
    // Each segment's steps against the parser's reading of its subtitle.
    let parsed = |segments: &[sous::lesson::Segment]| {
        segments
            .iter()
            .zip(&subtitles)
            .map(|(segment, subtitle)| {
                let want: Vec<String> =
                    sous::model::lesson_gen::parser_steps(&parser, &vocab, subtitle.as_deref())
                        .unwrap()
                        .iter()
                        .map(|s| s.to_string())
                        .collect();
                let got: Vec<String> = segment.steps.iter().map(|s| s.step.clone()).collect();
                (got, want)
            })
            .collect::<Vec<_>>()
    };
    let mut written = 0;
    for (segment, (got, want)) in loaded
        .lesson
        .segments
        .iter()
        .zip(parsed(&loaded.lesson.segments))
    {
        assert_eq!(got, want, "{:?}", segment.steps);
        assert!(
            segment
                .steps
                .iter()
                .all(|s| s.model.as_deref() == Some("dictionary-parser")),
            "{:?}",
            segment.steps
        );
        written += got.len();
    }
    assert!(written > 0, "the parser read no step of {subtitles:?}");
    // The studio's Generate: the same steps, and a warning that says how to install it.
    sous::features::minilm::set_dir(Some(tmp.path().join("nowhere")));
    let (_studio_lesson, lesson) = common::lesson_copy("cereal");
    // Without steps of a person's, which generating keeps.
    let file = lesson.join("lesson.json");
    let mut json: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    for segment in json["segments"].as_array_mut().unwrap() {
        segment["steps"] = json!([]);
    }
    std::fs::write(&file, json.to_string()).unwrap();
    let mut session =
        sous::session::Session::new(common::studio_options(&lesson, Some(model.clone())));
    session.apply(sous::session::Command::Generate {
        segment: None,
        streams: Default::default(),
    });
    session.poll_generation(sous::session::job::Wait::UntilDone);
    let notices = session.notices.texts();
    assert!(
        notices
            .iter()
            .any(|n| n.contains("scripts/setup") && n.contains("dictionary parser")),
        "{notices:?}"
    );
    for (got, want) in parsed(&session.doc.lesson().segments) {
        assert_eq!(got, want, "{notices:?}");
    }
}
