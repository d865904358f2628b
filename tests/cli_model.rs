//! The model from the command line: EPIC-100 narrations as text-only clips through `sous data
//! epic`, training in all three modes, evaluation with and without task knowledge, generating
//! a lesson's steps, cross-validation, and bad input.

mod common;

use std::path::{Path, PathBuf};

use assert_cmd::cargo::cargo_bin_cmd;
use predicates::prelude::PredicateBooleanExt;
use predicates::str::contains;
use serde_json::{Value, json};

/// The class lists sous ships (passed with --epic-dir, as a user's own copy would be).
fn epic_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/vocab/epic100")
}

/// 400 rows of EPIC_100_validation.csv, 20 videos (tests/data/epic100, CC BY-NC 4.0).
fn epic_excerpt() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/epic100/EPIC_100_validation.csv")
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn sous() -> assert_cmd::Command {
    cargo_bin_cmd!("sous")
}

fn json_of(out: &[u8]) -> Value {
    serde_json::from_slice(out).expect("a JSON report")
}

#[test]
fn epic_narrations_train_evaluate_and_cross_validate_as_text_only_clips() {
    let dir = tempfile::tempdir().unwrap();
    let epic = epic_dir();
    let all = dir.path().join("all.jsonl");
    sous()
        .args(["data", "epic", "--csv", &s(&epic_excerpt())])
        .args([
            "--epic-dir",
            &s(&epic),
            "--clip-steps",
            "2",
            "--jsonl",
            &s(&all),
        ])
        .assert()
        .success();
    let text = std::fs::read_to_string(&all).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let train = dir.path().join("train.jsonl");
    let val = dir.path().join("val.jsonl");
    std::fs::write(&train, lines[..48].join("\n")).unwrap();
    std::fs::write(&val, lines[48..60].join("\n")).unwrap();
    let out = dir.path().join("model");
    let report = json_of(
        &sous()
            .args([
                "train",
                "--data",
                &s(&train),
                "--val",
                &s(&val),
                "--mode",
                "baseline",
            ])
            .args([
                "--config",
                "tiny",
                "--epochs",
                "3",
                "--batch-size",
                "8",
                "--lr",
                "1e-3",
            ])
            // The text path's additions: the lexicon input, the copy head, clause positions
            // (found at the verbs, as for speech).
            .args([
                "--lexicon",
                "--copy",
                "--clauses",
                "--clause-split",
                "verbs",
            ])
            .args(["--warmup", "2", "--cosine"])
            .args(["--epic-dir", &s(&epic), "--out", &s(&out), "--json"])
            .assert()
            .success()
            // Off a terminal, one progress line an epoch on stderr (for batch schedulers).
            .stderr(predicates::str::contains("epoch 1/3: loss "))
            .stderr(predicates::str::contains("epoch 3/3: loss "))
            .stderr(predicates::str::contains("validation METEOR"))
            .get_output()
            .stdout,
    );
    assert_eq!(report["epochs"], 3);
    let config = json_of(&std::fs::read(out.join("config.json")).unwrap());
    for flag in ["text_lexicon", "copy_lexicon", "clause_positions"] {
        assert_eq!(config["config"][flag], true, "{flag}");
    }
    assert_eq!(config["config"]["clause_split"], "verbs");
    assert!(report["val"]["meteor"].as_f64().unwrap() >= 0.0);
    for f in [
        "model.safetensors",
        "config.json",
        "vocab.json",
        "train.jsonl",
        "loss.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let rates: Vec<f64> = std::fs::read_to_string(out.join("train.jsonl"))
        .unwrap()
        .lines()
        .map(|l| json_of(l.as_bytes())["lr"].as_f64().unwrap())
        .collect();
    assert_eq!(rates.len(), 3);
    // The cosine falls over the epochs, to nearly zero at the last batch.
    assert!(
        rates[0] <= 1e-3 && rates[0] > rates[1] && rates[1] > rates[2] && rates[2] < 1e-4,
        "{rates:?}"
    );

    // Evaluation, with task knowledge from a noun list: both sets of metrics.
    let nouns = dir.path().join("nouns.txt");
    std::fs::write(&nouns, "plate\ncup\nknife, tap\n").unwrap();
    let eval = json_of(
        &sous()
            .args([
                "eval",
                "--model",
                &s(&out),
                "--data",
                &s(&val),
                "--epic-dir",
                &s(&epic),
            ])
            .args(["--task-knowledge", &s(&nouns), "--beam", "2", "--json"])
            .assert()
            .success()
            .get_output()
            .stdout,
    );
    assert_eq!(eval["metrics"]["n"], 12);
    assert!(eval["metrics_without_task_knowledge"]["bleu1"].is_number());
    for clip in eval["clips"].as_array().unwrap() {
        for step in clip["hypothesis"]
            .as_str()
            .unwrap()
            .split(", ")
            .filter(|s| !s.is_empty())
        {
            for noun in step.split(' ').skip(1) {
                assert!(["plate", "cup", "knife", "tap"].contains(&noun), "{step}");
            }
        }
    }
    // Dropping the only stream the clips have leaves nothing to decode from, but still runs.
    sous()
        .args([
            "eval",
            "--model",
            &s(&out),
            "--data",
            &s(&val),
            "--epic-dir",
            &s(&epic),
        ])
        .args(["--drop", "audio,video"])
        .assert()
        .success()
        .stdout(contains("METEOR"));

    let cv = json_of(
        &sous()
            .args([
                "train",
                "--data",
                &s(&train),
                "--mode",
                "multitask",
                "--config",
                "tiny",
            ])
            .args([
                "--epochs",
                "1",
                "--batch-size",
                "16",
                "--lr",
                "1e-3",
                "--folds",
                "3",
            ])
            .args([
                "--epic-dir",
                &s(&epic),
                "--out",
                &s(&dir.path().join("cv")),
                "--json",
                "-q",
            ])
            .assert()
            .success()
            // -q: no progress lines.
            .stderr(predicates::str::contains("epoch ").not())
            .get_output()
            .stdout,
    );
    assert_eq!(cv["folds"].as_array().unwrap().len(), 3);
    // The copy head copies the lexicon's classes: without it, a usage error.
    sous()
        .args([
            "train",
            "--data",
            &s(&train),
            "--mode",
            "baseline",
            "--copy",
        ])
        .args(["--out", &s(&dir.path().join("no-lexicon"))])
        .assert()
        .failure()
        .stderr(contains("--lexicon"));
    assert!(cv["mean"]["meteor"].is_number());
    assert!(dir.path().join("cv/fold-2/model.safetensors").is_file());
}

fn clip(id: &str, actions: Option<&str>, caption: Option<&str>, subtitle: &str) -> String {
    let mut v = json!({"id": id, "video_id": "v", "start_secs": 0.0, "end_secs": 2.0, "subtitle": subtitle, "domain": "lesson"});
    if let Some(a) = actions {
        v["actions"] = json!(a);
    }
    if let Some(c) = caption {
        v["caption"] = json!(c);
    }
    v.to_string()
}

#[test]
fn the_weak_mode_fine_tunes_through_a_trained_classifier_and_generate_fills_a_lesson() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("clips.jsonl");
    let lines = [
        clip(
            "a",
            Some("take cup, pour milk cup"),
            Some("pour milk into the cup"),
            "now the milk",
        ),
        clip(
            "b",
            Some("take bowl, put bowl"),
            Some("put the bowl down"),
            "the bowl",
        ),
        clip(
            "c",
            Some("pour cereal bowl"),
            Some("pour cereal in the bowl"),
            "cereal time",
        ),
        clip(
            "d",
            Some("wash plate"),
            Some("wash the plate"),
            "a dirty plate",
        ),
        clip("e", None, Some("pour the coffee into the cup"), "coffee"),
        clip("f", None, Some("take the bowl"), "bowl please"),
    ];
    std::fs::write(&data, lines.join("\n")).unwrap();
    let mt = dir.path().join("mt");
    sous()
        .args([
            "train",
            "--data",
            &s(&data),
            "--mode",
            "multitask",
            "--config",
            "tiny",
        ])
        .args([
            "--epochs",
            "2",
            "--batch-size",
            "3",
            "--lr",
            "1e-3",
            "--out",
            &s(&mt),
        ])
        .assert()
        .success();
    // The weak mode refuses a model whose classifier was never trained.
    sous()
        .args([
            "train",
            "--data",
            &s(&data),
            "--mode",
            "weak",
            "--init",
            &s(&mt),
            "--epochs",
            "1",
        ])
        .args(["--out", &s(&dir.path().join("nope"))])
        .assert()
        .failure()
        .stderr(contains("train-classifier"));
    let with_s = dir.path().join("mt-s");
    sous()
        .args([
            "train-classifier",
            "--data",
            &s(&data),
            "--model",
            &s(&mt),
            "--epochs",
            "3",
            "--out",
            &s(&with_s),
        ])
        .assert()
        .success();
    let weak = dir.path().join("weak");
    let report = json_of(
        &sous()
            .args([
                "train",
                "--data",
                &s(&data),
                "--mode",
                "weak",
                "--init",
                &s(&with_s),
            ])
            .args([
                "--epochs",
                "2",
                "--batch-size",
                "6",
                "--lr",
                "1e-3",
                "--out",
                &s(&weak),
                "--json",
            ])
            .assert()
            .success()
            .get_output()
            .stdout,
    );
    assert_eq!(report["mode"], "weak");
    let log = std::fs::read_to_string(weak.join("train.jsonl")).unwrap();
    let first: Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert!(first["loss_weak"].as_f64().unwrap() > 0.0, "{first}");

    // Generate: segments with a person's steps are kept, the rest are filled in.
    let lesson = dir.path().join("lesson");
    std::fs::create_dir(&lesson).unwrap();
    std::fs::write(
        lesson.join("lesson.json"),
        json!({"format": "sous.lesson/1", "segments": [
            {"start_secs": 0.0, "end_secs": 2.0, "steps": [{"step": "take cup"}], "subtitle": "now the milk"},
            {"start_secs": 2.0, "end_secs": 4.0, "steps": [], "subtitle": "the bowl"}
        ]})
        .to_string(),
    )
    .unwrap();
    let out = json_of(
        &sous()
            .args([
                "generate",
                "--model",
                &s(&weak),
                "--lesson",
                &s(&lesson),
                "--json",
            ])
            .assert()
            .success()
            .get_output()
            .stdout,
    );
    assert_eq!(out["segments"][0]["kept"], true);
    assert_eq!(out["segments"][1]["kept"], false);
    let saved: Value =
        serde_json::from_str(&std::fs::read_to_string(lesson.join("lesson.json")).unwrap())
            .unwrap();
    assert_eq!(saved["segments"][0]["steps"][0]["step"], "take cup");
    for step in saved["segments"][1]["steps"].as_array().unwrap() {
        assert_eq!(step["provenance"], "generated");
        assert_eq!(step["model"], "sous-tiny-multitask");
    }
    assert!(lesson.join("lesson.json.bak").is_file());

    // A lesson with a video: this model reads subtitles alone, so the video's streams are
    // left out rather than refused.
    let with_video = dir.path().join("with-video");
    std::fs::create_dir(&with_video).unwrap();
    let cereal = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/lessons/cereal");
    std::fs::copy(cereal.join("cereal.mp4"), with_video.join("cereal.mp4")).unwrap();
    std::fs::write(
        with_video.join("lesson.json"),
        json!({"format": "sous.lesson/1", "video": "cereal.mp4", "segments": [
            {"start_secs": 0.0, "end_secs": 4.0, "steps": [], "subtitle": "the bowl"}
        ]})
        .to_string(),
    )
    .unwrap();
    let out = json_of(
        &sous()
            .args([
                "generate",
                "--model",
                &s(&weak),
                "--lesson",
                &s(&with_video),
                "--json",
            ])
            .assert()
            .success()
            .get_output()
            .stdout,
    );
    assert_eq!(out["segments"][0]["kept"], false);
}

#[test]
fn bad_model_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = s(&dir.path().join("m"));
    let empty = dir.path().join("empty.jsonl");
    std::fs::write(&empty, "\n").unwrap();
    let missing_features = dir.path().join("missing.jsonl");
    std::fs::write(&missing_features, r#"{"id":"a","video_id":"v","start_secs":0,"end_secs":1,"actions":"take cup","domain":"x","features":{"visual":"nowhere.npy"}}"#).unwrap();
    let unknown = dir.path().join("unknown.jsonl");
    std::fs::write(&unknown, r#"{"id":"a","video_id":"v","start_secs":0,"end_secs":1,"actions":"levitate cup","domain":"x"}"#).unwrap();
    let captions_only = dir.path().join("captions.jsonl");
    std::fs::write(
        &captions_only,
        r#"{"id":"a","video_id":"v","start_secs":0,"end_secs":1,"caption":"a cup","domain":"x"}"#,
    )
    .unwrap();
    let wide = dir.path().join("wide.npy");
    let narrow = dir.path().join("narrow.npy");
    sous::features::npy::write_matrix(&wide, &sous::features::npy::Matrix::zeros(3, 5)).unwrap();
    sous::features::npy::write_matrix(&narrow, &sous::features::npy::Matrix::zeros(3, 4)).unwrap();
    let mismatch = dir.path().join("mismatch.jsonl");
    std::fs::write(
        &mismatch,
        format!(
            "{}\n{}\n",
            r#"{"id":"a","video_id":"v","start_secs":0,"end_secs":1,"actions":"take cup","domain":"x","features":{"visual":"wide.npy"}}"#,
            r#"{"id":"b","video_id":"v","start_secs":0,"end_secs":1,"actions":"take cup","domain":"x","features":{"visual":"narrow.npy"}}"#
        ),
    )
    .unwrap();
    let train = |data: &Path, extra: &[&str]| {
        let a = sous()
            .args([
                "train",
                "--data",
                &s(data),
                "--config",
                "tiny",
                "--epochs",
                "1",
                "--out",
                &out,
            ])
            .args(extra)
            .assert()
            .failure();
        String::from_utf8_lossy(&a.get_output().stderr).into_owned()
    };
    assert!(train(&empty, &[]).contains("empty.jsonl: holds no clips"));
    assert!(train(&missing_features, &[]).contains("nowhere.npy"));
    assert!(train(&unknown, &[]).contains("levitate"));
    assert!(
        train(&captions_only, &["--mode", "baseline"]).contains("no training clip has actions")
    );
    assert!(train(&mismatch, &[]).contains("clip 'b'"));
    // Clause positions index the words of a learned table; text feature files have none.
    let text_features = dir.path().join("text-features.jsonl");
    std::fs::write(
        &text_features,
        r#"{"id":"a","video_id":"v","start_secs":0,"end_secs":1,"actions":"take cup","subtitle":"take the cup","domain":"x","features":{"text":"narrow.npy"}}"#,
    )
    .unwrap();
    let err = train(&text_features, &["--clauses"]);
    assert!(
        err.contains("text-features.jsonl")
            && err.contains("clause_positions")
            && err.contains("text feature files"),
        "{err}"
    );
    assert!(train(&captions_only, &["--config", "huge"]).contains("--config"));
    assert!(train(&captions_only, &["--drop", "smell"]).contains("unknown stream 'smell'"));
    // A diverging run stops at the first non-finite loss and keeps the last good epoch.
    let diverged = sous()
        .args([
            "train",
            "--data",
            &s(&captions_only),
            "--config",
            "tiny",
            "--epochs",
            "4",
            "--lr",
            "1e12",
            "--out",
            &out,
        ])
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&diverged.get_output().stderr).into_owned();
    assert!(
        stderr.contains("the loss became") && stderr.contains("last good checkpoint"),
        "{stderr}"
    );
    assert!(Path::new(&out).join("model.safetensors").is_file());

    // Checkpoints: missing, corrupt, NaN weights, a wrong shape.
    let good = dir.path().join("good");
    sous()
        .args([
            "train",
            "--data",
            &s(&captions_only),
            "--config",
            "tiny",
            "--epochs",
            "1",
            "--out",
            &s(&good),
        ])
        .assert()
        .success();
    let eval = |model: &Path| {
        let a = sous()
            .args(["eval", "--model", &s(model), "--data", &s(&captions_only)])
            .assert()
            .failure();
        String::from_utf8_lossy(&a.get_output().stderr).into_owned()
    };
    assert!(eval(&dir.path().join("none")).contains("config.json"));
    assert!(eval(&good).contains("no clip has actions"));
    let weights = good.join("model.safetensors");
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..bytes.len() / 2]).unwrap();
    assert!(eval(&good).contains("model.safetensors: not a readable safetensors file"));
    let mut tensors =
        candle_core::safetensors::load_buffer(&bytes, &candle_core::Device::Cpu).unwrap();
    let name = tensors
        .keys()
        .find(|k| k.ends_with("generator.bias"))
        .unwrap()
        .clone();
    let shape = tensors[&name].dims().to_vec();
    tensors.insert(
        name.clone(),
        candle_core::Tensor::full(f32::NAN, shape, &candle_core::Device::Cpu).unwrap(),
    );
    candle_core::safetensors::save(&tensors, &weights).unwrap();
    assert!(eval(&good).contains("NaN"));
    tensors.insert(
        name,
        candle_core::Tensor::zeros(3, candle_core::DType::F32, &candle_core::Device::Cpu).unwrap(),
    );
    candle_core::safetensors::save(&tensors, &weights).unwrap();
    assert!(eval(&good).contains("has shape [3]"));
}

/// `sous generate` on a subtitle-only lesson, read as speech, with the text encoder.
fn generate_speech(lesson: &Path, extra: &[&str]) -> assert_cmd::Command {
    let mut cmd = sous();
    cmd.args(["generate", "-q", "--streams", "speech", "--text-encoder"])
        .arg(common::text_encoder())
        .arg("--lesson")
        .arg(lesson)
        .args(extra);
    cmd
}

/// `--dry-run --json` of [`generate_speech`]: the model's id and each segment's steps.
fn dry_run_steps(lesson: &Path, extra: &[&str]) -> (String, Vec<Vec<String>>) {
    let out = generate_speech(lesson, &[&["--dry-run", "--json"], extra].concat())
        .assert()
        .success();
    let report = json_of(&out.get_output().stdout);
    let segments = report["segments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            s["steps"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_str().unwrap().to_string())
                .collect()
        })
        .collect();
    (
        report["model"].as_str().unwrap_or_default().to_string(),
        segments,
    )
}

/// `models/spoken`, trained on speech, on what a teacher says (issue 37's sentences): a filler
/// before a comma does not double a step, and a sentence of two or three actions gives each
/// once, where the bundled comma-trained model writes `grate cheese, grate cheese` and `remove
/// milk fridge`.
#[test]
fn the_spoken_model_reads_a_teachers_sentences_without_doubling_steps() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let said = [
        ("right, now grate cheese", "grate cheese"),
        ("alright, move bread", "move bread"),
        ("um, pick up the bag of breadsticks", "take bag"),
        ("alright, move the glass", "move glass"),
        ("okay, so, open the fridge", "open fridge"),
        (
            "you want to open the fridge and take out the milk",
            "open fridge, remove milk fridge",
        ),
        (
            "put the chicken in the oven for twenty minutes",
            "insert chicken oven",
        ),
        // A sentence of several clauses, as many steps as it says.
        (
            "okay so first you wanna grab a bowl and set it down right here",
            "take bowl, put bowl",
        ),
        (
            "okay next we wash the carrots and then peel them",
            "wash carrot, peel carrot",
        ),
        (
            "okay so first you turn on the tap and wash the celery then turn it off",
            "turn-on tap, wash celery, turn-off tap",
        ),
    ];
    let srt: String = said
        .iter()
        .enumerate()
        .map(|(i, (text, _))| {
            format!(
                "{}\n00:00:{:02},000 --> 00:00:{:02},000\n{text}\n\n",
                i + 1,
                i * 5,
                i * 5 + 4
            )
        })
        .collect();
    let lesson = dir.path().join("lesson");
    std::fs::create_dir_all(&lesson).unwrap();
    std::fs::write(lesson.join("said.srt"), srt).unwrap();
    sous()
        .args(["lesson", "import", "-q", "--format", "cues"])
        .arg(lesson.join("said.srt"))
        .arg("--out")
        .arg(&lesson)
        .assert()
        .success();
    let (model, segments) = dry_run_steps(
        &lesson,
        &["--model", root.join("models/spoken").to_str().unwrap()],
    );
    assert_eq!(model, "sous-spoken");
    let written: Vec<String> = segments.iter().map(|s| s.join(", ")).collect();
    let want: Vec<&str> = said.iter().map(|(_, steps)| *steps).collect();
    assert_eq!(written, want);
}

#[test]
fn only_the_verbs_the_robot_has_skills_for_are_written_when_asked() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("lesson");
    std::fs::create_dir_all(&lesson).unwrap();
    std::fs::write(
        lesson.join("said.srt"),
        "1\n00:00:00,000 --> 00:00:04,000\nwash the cup under the tap\n\n\
         2\n00:00:05,000 --> 00:00:09,000\nput the bowl on the tray\n",
    )
    .unwrap();
    sous()
        .args(["lesson", "import", "-q", "--format", "cues"])
        .arg(lesson.join("said.srt"))
        .arg("--scene")
        .arg(root.join("assets/scenes/kitchen.json"))
        .arg("--out")
        .arg(&lesson)
        .assert()
        .success();
    let generate = |extra: &[&str]| dry_run_steps(&lesson, extra).1;
    let verb = |step: &str| step.split(' ').next().unwrap().to_string();
    let skill_verbs: Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("assets/skills/verbs.json")).unwrap(),
    )
    .unwrap();
    let can = |step: &str| skill_verbs["verbs"].get(verb(step)).is_some();
    // As said, the wash is written though the arm has no skill for it.
    let free = generate(&[]);
    assert_eq!(free[0], ["wash cup"], "{free:?}");
    let only = generate(&["--only-skill-verbs"]);
    assert!(only.iter().flatten().all(|s| can(s)), "{only:?}");
    assert_eq!(only[1], free[1], "a step the arm can do stays as it was");
    // Another library's verb table: here only pouring.
    let skills = dir.path().join("skills");
    common::copy_dir(&root.join("assets/skills"), &skills);
    let table = |verbs: &str| {
        std::fs::write(
            skills.join("verbs.json"),
            format!("{{\"format\": \"sous.verbs/1\", \"verbs\": {{{verbs}}}}}"),
        )
        .unwrap();
    };
    table("\"pour\": \"pour\"");
    let skills_arg = skills.to_str().unwrap();
    let pour = generate(&["--only-skill-verbs", "--skills", skills_arg]);
    assert!(pour.iter().flatten().all(|s| verb(s) == "pour"), "{pour:?}");
    // A table with no verb the model writes: a clear error naming the file, the lesson kept.
    table("\"levitate\": \"pick\"");
    let before = std::fs::read(lesson.join("lesson.json")).unwrap();
    let out = generate_speech(&lesson, &["--only-skill-verbs", "--skills", skills_arg])
        .assert()
        .failure()
        .code(1);
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(
        err.contains("verbs.json") && err.contains("names no verb the model writes"),
        "{err}"
    );
    assert_eq!(std::fs::read(lesson.join("lesson.json")).unwrap(), before);
}
