//! The command line on real and bundled data.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use serde_json::Value;

fn sous() -> Command {
    Command::cargo_bin("sous").unwrap()
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The official class lists sous ships.
fn epic_dir() -> PathBuf {
    root().join("assets/vocab/epic100")
}

/// 400 rows of EPIC_100_validation.csv (20 videos), with their licence.
fn epic_excerpt() -> PathBuf {
    root().join("tests/data/epic100/EPIC_100_validation.csv")
}

fn json(args: &[&str]) -> Value {
    let out = sous().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

#[test]
fn help_lists_commands_and_every_command_has_an_example() {
    let out = sous().arg("--help").output().unwrap();
    let help = String::from_utf8(out.stdout).unwrap();
    for cmd in ["vocab", "lesson", "subtitles", "data", "metrics"] {
        assert!(help.contains(cmd), "{cmd} missing from --help");
    }
    for cmd in [
        vec!["vocab", "stats"],
        vec!["vocab", "lookup"],
        vec!["lesson", "info"],
        vec!["subtitles"],
        vec!["data", "epic"],
        vec!["data", "youcook"],
        vec!["data", "lessons"],
        vec!["metrics"],
        vec!["dmp", "fit"],
        vec!["dmp", "rollout"],
        vec!["robot", "info"],
        vec!["robot", "fk"],
        vec!["robot", "ik"],
        vec!["scene", "info"],
        vec!["plan"],
        vec!["simulate"],
        vec!["media", "probe"],
        vec!["media", "frame"],
        vec!["media", "audio"],
        vec!["render"],
        vec!["features", "extract"],
        vec!["train"],
        vec!["train-classifier"],
        vec!["eval"],
        vec!["generate"],
    ] {
        let out = sous().args(&cmd).arg("--help").output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8(out.stdout).unwrap();
        assert!(text.contains("Example"), "{cmd:?} --help has no example");
    }
    assert_eq!(
        sous().arg("nonsense").output().unwrap().status.code(),
        Some(2)
    );
}

#[test]
fn vocab_on_the_official_epic_lists() {
    let epic = epic_dir();
    let e = epic.to_str().unwrap();
    // The shipped EPIC-100 lists are the default; --epic-dir names another copy.
    let default = json(&["vocab", "stats", "--json"]);
    assert_eq!(
        (default["verbs"].as_u64(), default["nouns"].as_u64()),
        (Some(97), Some(300))
    );
    let stats = json(&["vocab", "stats", "--epic-dir", e, "--json"]);
    assert_eq!(stats["verbs"], 97);
    assert_eq!(stats["nouns"], 300);
    assert_eq!(
        stats["verb_categories"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum::<u64>(),
        97
    );
    assert_eq!(default["verb_categories"], stats["verb_categories"]);
    let take = json(&["vocab", "lookup", "pick-up", "--epic-dir", e, "--json"]);
    assert_eq!(
        (
            take["kind"].as_str(),
            take["key"].as_str(),
            take["id"].as_u64()
        ),
        (Some("verb"), Some("take"), Some(0))
    );
    let spoon = json(&["vocab", "lookup", "spoon:wooden", "--epic-dir", e, "--json"]);
    assert_eq!(spoon["key"], "spoon");
    let plate = json(&["vocab", "lookup", "saucer", "--epic-dir", e, "--json"]);
    assert_eq!(
        (plate["kind"].as_str(), plate["key"].as_str()),
        (Some("noun"), Some("plate"))
    );
    let by_id = json(&[
        "vocab",
        "lookup",
        "7",
        "--kind",
        "noun",
        "--epic-dir",
        e,
        "--json",
    ]);
    assert_eq!(by_id["key"], "bowl");
    let out = sous()
        .args(["vocab", "lookup", "pick-upp", "--epic-dir", e])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("did you mean take"));
}

#[test]
fn sous_epic_dir_names_another_copy_of_the_class_lists_for_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let lists = dir.path().join("lists");
    std::fs::create_dir(&lists).unwrap();
    std::fs::copy(
        epic_dir().join("EPIC_100_verb_classes.csv"),
        lists.join("EPIC_100_verb_classes.csv"),
    )
    .unwrap();
    // A copy with the first ten noun classes only.
    let nouns = std::fs::read_to_string(epic_dir().join("EPIC_100_noun_classes.csv")).unwrap();
    let few: Vec<&str> = nouns.lines().take(11).collect();
    std::fs::write(lists.join("EPIC_100_noun_classes.csv"), few.join("\n")).unwrap();
    let out = sous()
        .env("SOUS_EPIC_DIR", &lists)
        .args(["vocab", "stats", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stats: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (stats["verbs"].as_u64(), stats["nouns"].as_u64()),
        (Some(97), Some(10))
    );
    // A class the copy lacks is unknown to the commands that read steps.
    let hyp = dir.path().join("hyp.txt");
    std::fs::write(&hyp, "take celery\n").unwrap();
    let out = sous()
        .env("SOUS_EPIC_DIR", &lists)
        .args([
            "metrics",
            "--hyp",
            hyp.to_str().unwrap(),
            "--ref",
            hyp.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("celery"));
    // Without it, EPIC steps are scored by default.
    let out = sous()
        .env_remove("SOUS_EPIC_DIR")
        .args([
            "metrics",
            "--hyp",
            hyp.to_str().unwrap(),
            "--ref",
            hyp.to_str().unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A folder without the lists: one line naming the file.
    let out = sous()
        .env("SOUS_EPIC_DIR", dir.path().join("nowhere"))
        .args(["vocab", "stats"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("nowhere") && err.contains("EPIC_100_verb_classes.csv"),
        "{err}"
    );
}

#[test]
fn epic_validation_becomes_clips_of_every_video() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("clips.jsonl");
    let summary = json(&[
        "data",
        "epic",
        "--csv",
        epic_excerpt().to_str().unwrap(),
        "--clip-steps",
        "5",
        "--jsonl",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(summary["videos"], 20);
    let clips = sous::data::read_manifest(&out).unwrap();
    assert_eq!(clips.len(), summary["clips"].as_u64().unwrap() as usize);
    // 20 actions of each video in chunks of five.
    assert_eq!(clips.len(), 80);
    let videos: BTreeSet<_> = clips.iter().map(|c| c.video_id.as_str()).collect();
    assert_eq!(videos.len(), 20);
    let steps: usize = clips
        .iter()
        .map(|c| c.actions.as_ref().unwrap().split(", ").count())
        .sum();
    assert_eq!(steps, 400);
    assert!(
        clips
            .iter()
            .all(|c| c.split.as_deref() == Some("validation") && c.end_secs >= c.start_secs)
    );
    // Clips follow the video's time line, not narration ids.
    let p01_11: Vec<_> = clips.iter().filter(|c| c.video_id == "P01_11").collect();
    assert!(
        p01_11
            .windows(2)
            .all(|w| w[0].start_secs <= w[1].start_secs)
    );
    assert!(
        p01_11[0]
            .actions
            .as_deref()
            .unwrap()
            .starts_with("take plate, put plate")
    );
}

#[test]
fn epic_clips_can_be_said_as_speech_with_the_same_steps() {
    let dir = tempfile::tempdir().unwrap();
    let excerpt = epic_excerpt();
    let excerpt = excerpt.to_str().unwrap();
    let bad_out = dir.path().join("bad.jsonl");
    let bad_out = bad_out.to_str().unwrap();
    let clips_with = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "data",
            "epic",
            "--csv",
            excerpt,
            "--clip-steps",
            "5",
            "--jsonl",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        run_ok(&args);
        sous::data::read_manifest(&out).unwrap()
    };
    let plain = clips_with("plain.jsonl", &[]);
    let run_on = clips_with("run-on.jsonl", &["--spoken", "none"]);
    let spoken = clips_with(
        "spoken.jsonl",
        &["--spoken", "training", "--spoken-seed", "4"],
    );
    let again = clips_with(
        "again.jsonl",
        &["--spoken", "training", "--spoken-seed", "4"],
    );
    let other = clips_with(
        "other.jsonl",
        &["--spoken", "training", "--spoken-seed", "5"],
    );
    assert_eq!(spoken, again, "the same seed says the same");
    assert_ne!(spoken, other);
    for (a, b) in plain.iter().zip(&spoken) {
        assert_eq!((&a.id, &a.actions), (&b.id, &b.actions), "the steps stay");
    }
    assert!(
        plain
            .iter()
            .all(|c| c.subtitle.as_deref().unwrap().contains(", "))
    );
    // Run-on speech: no step punctuation, lower case.
    for c in &run_on {
        let t = c.subtitle.as_deref().unwrap();
        assert!(!t.contains(',') && t == t.to_lowercase(), "{t}");
    }
    // The held-out family is not in the training style.
    for c in &spoken {
        let t = c.subtitle.as_deref().unwrap().to_lowercase();
        assert!(
            !t.contains("going to") && !t.contains("go ahead and"),
            "{t}"
        );
    }
    let changed = plain
        .iter()
        .zip(&spoken)
        .filter(|(a, b)| {
            a.subtitle.as_deref().unwrap().replace(", ", " and ") != b.subtitle.as_deref().unwrap()
        })
        .count();
    assert!(changed >= 70, "{changed} of 80 reworded");

    for (args, wanted) in [
        (
            vec!["--spoken", "mumbling"],
            "'mumbling' is not a spoken-style family",
        ),
        (
            vec!["--spoken", "fillers", "--spoken-rate", "2"],
            "'2' is not a probability",
        ),
        (vec!["--spoken-seed", "3"], "--spoken"),
    ] {
        let mut all = vec!["data", "epic", "--csv", excerpt, "--jsonl", bad_out];
        all.extend(args);
        let out = sous().args(&all).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(wanted), "{err}");
        assert!(!dir.path().join("bad.jsonl").exists());
    }
}

#[test]
fn sample_lessons_are_the_kitchen_tasks_with_the_bundled_models_steps_and_become_clips() {
    let lessons = root().join("assets/lessons");
    let vocab = sous::steps::Vocabulary::epic100();
    let kitchen = root()
        .join("assets/scenes/kitchen.json")
        .canonicalize()
        .unwrap();
    let model_id = serde_json::from_str::<Value>(
        &std::fs::read_to_string(root().join("models/default/config.json")).unwrap(),
    )
    .unwrap()["id"]
        .clone();
    let mut segments = 0;
    for (name, steps) in [("cereal", 3), ("coffee", 2), ("drinks", 2)] {
        let info = json(&[
            "lesson",
            "info",
            lessons.join(name).to_str().unwrap(),
            "--json",
        ]);
        let segs = info["segments"].as_array().unwrap();
        assert_eq!(
            segs.len(),
            steps,
            "{name}: a segment per step of the kitchen's task"
        );
        assert!(
            segs.iter().all(|s| s["subtitle"].is_string()),
            "{name}: every segment has its narration"
        );
        segments += segs.len();
        let lesson = sous::lesson::LoadedLesson::load(&lessons.join(name)).unwrap();
        let l = &lesson.lesson;
        let video = lesson.resolve(l.video.as_deref().unwrap());
        let probe = sous::media::probe(&video).unwrap();
        assert!(probe.audio.is_some(), "{name}: the video speaks");
        assert_eq!(l.scene.as_deref(), Some("sous:kitchen"), "{name}");
        let scene = lesson.scene_path().unwrap();
        assert_eq!(scene.canonicalize().unwrap(), kitchen, "{name}");
        for (k, seg) in l.segments.iter().enumerate() {
            assert!(seg.caption.is_some(), "{name} {k}");
            assert!(!seg.steps.is_empty(), "{name} {k}: generated steps");
            for st in &seg.steps {
                assert_eq!(
                    st.provenance,
                    sous::lesson::Provenance::Generated,
                    "{name} {k}"
                );
                assert_eq!(Some(st.model.clone().unwrap().as_str()), model_id.as_str());
            }
            lesson.steps(k, &vocab).unwrap();
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lessons.jsonl");
    let summary = json(&[
        "data",
        "lessons",
        lessons.to_str().unwrap(),
        "--jsonl",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(summary["videos"], 3);
    let clips = sous::data::read_manifest(&out).unwrap();
    assert_eq!(clips.len(), segments);
    assert!(
        clips
            .iter()
            .all(|c| c.caption.is_some() && c.actions.is_some() && c.domain == "lesson")
    );
    // The samples' steps are the bundled model's, unchanged: no corrections to learn from.
    let corrected = dir.path().join("corrected.jsonl");
    let summary = json(&[
        "data",
        "lessons",
        lessons.to_str().unwrap(),
        "--jsonl",
        corrected.to_str().unwrap(),
        "--corrected-only",
        "--json",
    ]);
    assert_eq!(summary["clips"], 0);
    // A lesson a person wrote and edited: every segment with steps is a correction.
    let summary = json(&[
        "data",
        "lessons",
        root().join("tests/data/lessons/cereal").to_str().unwrap(),
        "--jsonl",
        corrected.to_str().unwrap(),
        "--corrected-only",
        "--json",
    ]);
    assert_eq!(summary["clips"], 3);
}

#[test]
fn subtitles_list_and_convert() {
    let dir = tempfile::tempdir().unwrap();
    let vtt = root().join("tests/data/lessons/coffee/subtitles.vtt");
    let listed = json(&["subtitles", vtt.to_str().unwrap(), "--json"]);
    let cues = listed["cues"].as_array().unwrap();
    assert_eq!(cues.len(), 3);
    assert_eq!(cues[0]["start_secs"], 0.5);
    let srt = dir.path().join("c.srt");
    sous()
        .args([
            "subtitles",
            vtt.to_str().unwrap(),
            "--to",
            "srt",
            "--out",
            srt.to_str().unwrap(),
        ])
        .assert()
        .success();
    let again = json(&["subtitles", srt.to_str().unwrap(), "--json"]);
    assert_eq!(again["cues"], listed["cues"]);
}

#[test]
fn youcook_annotations_become_caption_clips() {
    let dir = tempfile::tempdir().unwrap();
    let ann = dir.path().join("yc.json");
    std::fs::write(&ann, r#"{"database": {"a1": {"subset": "training", "annotations": [
        {"segment": [3, 9], "id": 0, "sentence": "add oil to a pan"}, {"segment": [10, 20], "id": 1, "sentence": "fry the onions"}]},
        "b2": {"subset": "validation", "annotations": [{"segment": [1, 2], "id": 0, "sentence": "boil water"}]}}}"#).unwrap();
    let out = dir.path().join("yc.jsonl");
    let summary = json(&[
        "data",
        "youcook",
        "--json",
        ann.to_str().unwrap(),
        "--subset",
        "training",
        "--jsonl",
        out.to_str().unwrap(),
        "--summary-json",
    ]);
    assert_eq!(
        (summary["clips"].as_u64(), summary["with_captions"].as_u64()),
        (Some(2), Some(2))
    );
}

#[test]
fn metrics_on_the_bundled_examples() {
    let ex = root().join("assets/examples");
    let scores = json(&[
        "metrics",
        "--hyp",
        ex.join("generated.txt").to_str().unwrap(),
        "--ref",
        ex.join("corrected.txt").to_str().unwrap(),
        "--json",
    ]);
    for key in [
        "bleu1",
        "bleu2",
        "meteor",
        "wer",
        "action_error",
        "task_success",
    ] {
        let v = scores[key].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&v), "{key} = {v}");
    }
    assert_eq!(scores["n"], 7);
    // Four of the seven generated lines equal their corrected line.
    assert!((scores["task_success"].as_f64().unwrap() - 4.0 / 7.0).abs() < 1e-12);
}

#[test]
fn dmp_fit_and_rollout_from_csv() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo.csv");
    let mut text = String::from("t,x,y,z\n");
    for i in 0..=50 {
        let t = i as f64 * 0.02;
        text.push_str(&format!("{t},{},{},{}\n", t * t, (3.0 * t).sin(), 1.0 - t));
    }
    std::fs::write(&demo, text).unwrap();
    let dmp = dir.path().join("dmp.json");
    let fit = json(&[
        "dmp",
        "fit",
        "--demo",
        demo.to_str().unwrap(),
        "--weights",
        "15",
        "--out",
        dmp.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(fit["dims"], 3);
    let traj = dir.path().join("traj.csv");
    let roll = json(&[
        "dmp",
        "rollout",
        "--dmp",
        dmp.to_str().unwrap(),
        "--goal",
        "2,-0.5,0",
        "--time",
        "2",
        "--dt",
        "0.01",
        "--out",
        traj.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(roll["rows"], 201);
    let out = sous::motion::dmp::Trajectory::read_csv(&traj).unwrap();
    assert_eq!(out.names, vec!["x", "y", "z"]);
    assert_eq!(out.times[100], 1.0);
    let end = out.rows.last().unwrap();
    assert!(
        (end[0] - 2.0).abs() < 0.05 && (end[1] + 0.5).abs() < 0.05 && end[2].abs() < 0.05,
        "{end:?}"
    );
    // Defaults: the demonstration's start, goal and duration.
    let roll = json(&[
        "dmp",
        "rollout",
        "--dmp",
        dmp.to_str().unwrap(),
        "--out",
        traj.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(roll["rows"], 101);
    // A negative or zero step is a range error naming the option, not a parse error.
    for (flag, value) in [("--dt", "-0.01"), ("--dt", "0"), ("--time", "-2")] {
        sous()
            .args([
                "dmp",
                "rollout",
                "--dmp",
                dmp.to_str().unwrap(),
                flag,
                value,
            ])
            .args(["--out", traj.to_str().unwrap()])
            .assert()
            .code(1)
            .stderr(predicates::str::contains(format!("{flag} must be")));
    }
}

#[test]
fn cartesian_dmp_fit_and_rollout_from_csv() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("pose.csv");
    let mut text = String::from("t,x,y,z,qw,qx,qy,qz\n");
    for i in 0..=40 {
        let t = i as f64 * 0.025;
        let (s, c) = (0.4 * t).sin_cos();
        text.push_str(&format!(
            "{t},{},{},{},{c},0,0,{s}\n",
            0.3 + 0.2 * t,
            0.1 * t,
            0.5 - 0.1 * t
        ));
    }
    std::fs::write(&demo, text).unwrap();
    let dmp = dir.path().join("pose.json");
    json(&[
        "dmp",
        "fit",
        "--demo",
        demo.to_str().unwrap(),
        "--weights",
        "10",
        "--cartesian",
        "--out",
        dmp.to_str().unwrap(),
        "--json",
    ]);
    let traj = dir.path().join("traj.csv");
    let roll = json(&[
        "dmp",
        "rollout",
        "--dmp",
        dmp.to_str().unwrap(),
        "--goal",
        "0.6,0.2,0.3,0.7071068,0,0,0.7071068",
        "--out",
        traj.to_str().unwrap(),
        "--json",
    ]);
    let end: Vec<f64> = serde_json::from_value(roll["end"].clone()).unwrap();
    assert!(
        (end[0] - 0.6).abs() < 0.02
            && (end[3] - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.02
            && (end[6] - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.02,
        "{end:?}"
    );
    // A pose demonstration must have 7 columns.
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "t,x,y\n0,0,0\n0.5,1,1\n1,2,2\n").unwrap();
    let out = sous()
        .args([
            "dmp",
            "fit",
            "--demo",
            bad.to_str().unwrap(),
            "--weights",
            "5",
            "--cartesian",
            "--out",
            dmp.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("bad.csv: a Cartesian demonstration has 7 columns")
    );
}

#[test]
fn robot_and_scene_commands_on_the_bundled_assets() {
    let urdf = root().join("assets/robots/sous_arm.urdf");
    let u = urdf.to_str().unwrap();
    let info = json(&["robot", "info", "--urdf", u, "--json"]);
    assert_eq!(info["dof"], 8);
    assert_eq!(info["root"], "base");
    let fk = json(&["robot", "fk", "--urdf", u, "--link", "flange", "--json"]);
    let m = &fk["links"]["flange"];
    assert!(
        (m[0][3].as_f64().unwrap() - 0.088).abs() < 1e-9
            && (m[2][3].as_f64().unwrap() - 0.926).abs() < 1e-9
    );
    let ik = json(&[
        "robot",
        "ik",
        "--urdf",
        u,
        "--link",
        "grasp",
        "--pose",
        "0.5,0,0.3,0,1,0,0",
        "--json",
    ]);
    assert_eq!(ik["converged"], true);
    let joints = ik["joints"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| format!("{k}={}", v.as_f64().unwrap()))
        .collect::<Vec<_>>()
        .join(",");
    let back = json(&[
        "robot", "fk", "--urdf", u, "--joints", &joints, "--link", "grasp", "--json",
    ]);
    let g = &back["links"]["grasp"];
    assert!(
        (g[0][3].as_f64().unwrap() - 0.5).abs() < 1e-3
            && (g[2][3].as_f64().unwrap() - 0.3).abs() < 1e-3,
        "{g}"
    );
    let scene = json(&[
        "scene",
        "info",
        root().join("assets/scenes/kitchen.json").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(scene["tasks"].as_array().unwrap().len(), 3);
    assert!(
        scene["objects"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o["name"] == "juice:orange")
    );
}

#[test]
fn plan_the_cereal_task_and_report_what_cannot_be_done() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("assets/scenes/kitchen.json");
    let out = dir.path().join("plan.json");
    let csv = dir.path().join("cereal.csv");
    let summary = json(&[
        "plan",
        "--scene",
        scene.to_str().unwrap(),
        "--task",
        "cereal",
        "--out",
        out.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(summary["success"], true);
    assert!(summary["skill_calls"].as_array().unwrap().len() >= 5);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.starts_with(
            "t,joint1,joint2,joint3,joint4,joint5,joint6,joint7,finger_joint1,gripper\n"
        )
    );
    assert_eq!(
        text.lines().count(),
        summary["samples"].as_u64().unwrap() as usize + 1
    );
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(
        plan["trajectory"].as_array().unwrap().len(),
        summary["samples"].as_u64().unwrap() as usize
    );
    // A step it cannot do fails the command, with the step's index and reason in the plan.
    let out2 = dir.path().join("bad.json");
    let run = sous()
        .args([
            "plan",
            "--scene",
            scene.to_str().unwrap(),
            "--steps",
            "take cup, wash cup",
            "--out",
            out2.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1));
    // Numbered from 1, as the listing numbers steps.
    assert!(String::from_utf8_lossy(&run.stderr).contains("2. 'wash cup'"));
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out2).unwrap()).unwrap();
    assert!(
        plan["steps"][1]["reason"]
            .as_str()
            .unwrap()
            .contains("no skill for the verb 'wash'")
    );
}

#[test]
fn eval_and_generate_use_the_bundled_model_and_say_when_there_is_none() {
    // The bundled model scores the sample lessons' clips without --model.
    let dir = tempfile::tempdir().unwrap();
    let clips = dir.path().join("lessons.jsonl");
    json(&[
        "data",
        "lessons",
        root().join("assets/lessons").to_str().unwrap(),
        "--jsonl",
        clips.to_str().unwrap(),
        "--json",
    ]);
    let report = json(&["eval", "--data", clips.to_str().unwrap(), "--json"]);
    let id = serde_json::from_str::<Value>(
        &std::fs::read_to_string(root().join("models/default/config.json")).unwrap(),
    )
    .unwrap()["id"]
        .clone();
    assert_eq!(report["model"], id);
    // Who wrote each step (the bundled model keeps a narration memory): every step counted.
    let steps: usize = report["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["sources"].as_array().map_or(0, Vec::len))
        .sum();
    let counted: u64 = report["sources"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert!(steps > 0);
    assert_eq!(counted as usize, steps, "{}", report["sources"]);
    // Task success with its interval over the lessons' videos.
    let i = &report["task_success_interval"];
    let (low, value, high) = (
        i["low"].as_f64().unwrap(),
        i["value"].as_f64().unwrap(),
        i["high"].as_f64().unwrap(),
    );
    assert_eq!(value, report["metrics"]["task_success"].as_f64().unwrap());
    assert!(low <= value && value <= high, "{i}");
    // Clips whose steps stutter beyond their reference, counted from the clips themselves.
    let doubled = |text: &str| {
        let steps: Vec<&str> = text.split(',').map(str::trim).collect();
        steps
            .windows(2)
            .filter(|w| w[0] == w[1] && !w[0].is_empty())
            .count()
    };
    let repeated = report["clips"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| {
            doubled(c["hypothesis"].as_str().unwrap()) > doubled(c["reference"].as_str().unwrap())
        })
        .count();
    assert_eq!(report["repeated_clips"].as_u64(), Some(repeated as u64));
    // Assets elsewhere, without a models/default beside them.
    let assets = dir.path().join("elsewhere/assets");
    std::fs::create_dir_all(&assets).unwrap();
    let out = sous()
        .env("SOUS_ASSETS", &assets)
        .args(["eval", "--data", clips.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no --model given and no bundled model at")
            && err.contains("elsewhere/models/default"),
        "{err}"
    );
}

#[test]
fn generated_steps_carry_their_probability_and_eval_chooses_the_unsure_threshold() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("coffee");
    std::fs::create_dir_all(&lesson).unwrap();
    for entry in std::fs::read_dir(root().join("assets/lessons/coffee")).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), lesson.join(entry.file_name())).unwrap();
    }
    let l = lesson.to_str().unwrap();
    let report = json(&["generate", "--lesson", l, "--overwrite", "--json"]);
    for seg in report["segments"].as_array().unwrap() {
        let steps = seg["steps"].as_array().unwrap();
        let probabilities = seg["confidence"].as_array().unwrap();
        assert_eq!(steps.len(), probabilities.len(), "{seg}");
        assert!(
            probabilities
                .iter()
                .all(|p| p.as_f64().is_some_and(|p| p > 0.0 && p <= 1.0)),
            "{seg}"
        );
    }
    let saved = sous::lesson::LoadedLesson::load(&lesson).unwrap();
    assert_eq!(saved.lesson.format, sous::lesson::LESSON_FORMAT);
    for entry in saved.lesson.segments.iter().flat_map(|s| &s.steps) {
        assert!(entry.confidence.is_some(), "{entry:?}");
        assert_eq!(entry.alternatives.len(), 3, "{entry:?}");
        assert!(entry.alternatives.iter().all(|a| a.step != entry.step));
    }
    run_ok(&[
        "generate",
        "--lesson",
        l,
        "--overwrite",
        "--alternatives",
        "0",
    ]);
    let saved = sous::lesson::LoadedLesson::load(&lesson).unwrap();
    assert!(
        saved
            .lesson
            .segments
            .iter()
            .flat_map(|s| &s.steps)
            .all(|e| e.alternatives.is_empty())
    );
    for bad in ["9", "-1"] {
        let out = sous()
            .args(["generate", "--lesson", l, "--alternatives", bad])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "--alternatives {bad}");
    }

    // Clips whose references are partly wrong for their subtitles: some steps are wrong, and
    // the threshold that finds them best is chosen and kept beside the model.
    let clips = dir.path().join("clips.jsonl");
    let rows = [
        ("pour the milk into the bowl", "pour milk bowl"),
        ("take the cup", "take cup"),
        ("open the fridge", "close fridge"),
        ("put the bowl on the table", "wash bowl"),
        ("wash the plate", "wash plate"),
    ];
    let lines: Vec<String> = rows
        .iter()
        .enumerate()
        .map(|(i, (subtitle, actions))| {
            serde_json::json!({
                "id": format!("v{}_{i}", i % 2), "video_id": format!("v{}", i % 2),
                "start_secs": 0.0, "end_secs": 2.0, "subtitle": subtitle, "actions": actions,
                "split": "val", "domain": "epic"
            })
            .to_string()
        })
        .collect();
    std::fs::write(&clips, lines.join("\n") + "\n").unwrap();
    let model = dir.path().join("model");
    std::fs::create_dir(&model).unwrap();
    for entry in std::fs::read_dir(root().join("models/default")).unwrap() {
        let entry = entry.unwrap();
        if entry.file_name() != "confidence.json" {
            std::fs::copy(entry.path(), model.join(entry.file_name())).unwrap();
        }
    }
    let (m, c) = (model.to_str().unwrap(), clips.to_str().unwrap());
    assert_eq!(
        sous::session::unsure_below_for(&model),
        sous::session::DEFAULT_UNSURE_BELOW
    );
    let report = json(&["eval", "--model", m, "--data", c, "--confidence", "--json"]);
    let confidence = &report["confidence"];
    let steps: usize = report["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|clip| clip["confidence"].as_array().unwrap().len())
        .sum();
    assert_eq!(confidence["calibration"]["steps"], steps);
    let binned: u64 = (confidence["calibration"]["bins"].as_array().unwrap().iter())
        .map(|b| b["steps"].as_u64().unwrap())
        .sum();
    assert_eq!(binned as usize, steps);
    assert!(confidence["calibration"]["accuracy"].as_f64().unwrap() < 1.0);
    let chosen = confidence["chosen"].as_f64().unwrap() as f32;
    run_ok(&[
        "eval",
        "--model",
        m,
        "--data",
        c,
        "--confidence",
        "--save-threshold",
    ]);
    assert_eq!(sous::session::unsure_below_for(&model), chosen);
    // The threshold from validation clips, scored on others.
    let at = json(&[
        "eval",
        "--model",
        m,
        "--data",
        c,
        "--confidence",
        "--unsure-below",
        "0.3",
        "--json",
    ]);
    assert_eq!(at["confidence"]["flagging"]["threshold"], 0.3);
    assert!(at["confidence"]["chosen"].is_null());
    for bad in ["1.5", "0", "x"] {
        let out = sous()
            .args([
                "eval",
                "--model",
                m,
                "--data",
                c,
                "--confidence",
                "--unsure-below",
                bad,
            ])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "--unsure-below {bad}");
    }
    // Nothing wrong: no threshold to choose, said so.
    let right = dir.path().join("right.jsonl");
    std::fs::write(&right, lines[0].clone() + "\n").unwrap();
    let out = sous()
        .args([
            "eval",
            "--model",
            m,
            "--data",
            right.to_str().unwrap(),
            "--confidence",
            "--save-threshold",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no step is wrong"));
    // Text output names the steps below the model's threshold, with their alternatives.
    let mut kept: Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("confidence.json")).unwrap())
            .unwrap();
    kept["unsure_below"] = serde_json::json!(0.99);
    std::fs::write(model.join("confidence.json"), kept.to_string()).unwrap();
    let said = run_ok(&[
        "generate",
        "--model",
        m,
        "--lesson",
        l,
        "--overwrite",
        "--dry-run",
    ]);
    assert!(
        said.contains("  unsure: step 1 'pour coffee cup' at ")
            && said.contains("(below 99 %); or "),
        "{said}"
    );
    // A damaged threshold file is left unused, with the default in its place.
    std::fs::write(model.join("confidence.json"), "{").unwrap();
    assert_eq!(
        sous::session::unsure_below_for(&model),
        sous::session::DEFAULT_UNSURE_BELOW
    );
}

#[test]
fn generate_reads_speech_alone_with_streams_speech() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("coffee");
    std::fs::create_dir_all(&lesson).unwrap();
    for entry in std::fs::read_dir(root().join("assets/lessons/coffee")).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), lesson.join(entry.file_name())).unwrap();
    }
    let args = |extra: &[&str]| {
        let mut a = vec![
            "generate",
            "--lesson",
            lesson.to_str().unwrap(),
            "--no-task-knowledge",
            "--overwrite",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    // A dry run prints the steps and leaves the lesson as it was.
    let before = std::fs::read(lesson.join("lesson.json")).unwrap();
    let dry = sous()
        .args(args(&["--streams", "speech", "--dry-run", "--json"]))
        .output()
        .unwrap();
    assert!(
        dry.status.success(),
        "{}",
        String::from_utf8_lossy(&dry.stderr)
    );
    let report: Value = serde_json::from_slice(&dry.stdout).unwrap();
    assert_eq!(report["saved"], false, "{report}");
    assert!(
        report["segments"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| !s["steps"].as_array().unwrap().is_empty()),
        "{report}"
    );
    assert_eq!(std::fs::read(lesson.join("lesson.json")).unwrap(), before);
    assert!(!lesson.join("lesson.json.bak").exists());
    sous()
        .args(args(&["--streams", "speech"]))
        .assert()
        .success();
    let loaded = sous::lesson::LoadedLesson::load(&lesson).unwrap();
    assert!(!loaded.lesson.segments.is_empty());
    for s in &loaded.lesson.segments {
        assert!(!s.steps.is_empty());
        assert!(
            s.steps
                .iter()
                .all(|e| e.provenance == sous::lesson::Provenance::Generated)
        );
    }
    // Speech and precomputed features do not go together.
    let out = sous()
        .args(args(&["--streams", "speech", "--features", "x"]))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn nothing_in_the_product_or_its_tests_reads_the_folder_beside_the_repository() {
    // What the tests need lives in the repository: a clone must pass on its own.
    let needle = concat!("..", "/shared");
    let mut offenders = Vec::new();
    let mut stack: Vec<PathBuf> = ["app", "tests", "benches", "scripts"]
        .iter()
        .map(|d| root().join(d))
        .collect();
    while let Some(path) = stack.pop() {
        if path.is_dir() {
            for entry in std::fs::read_dir(&path).unwrap() {
                stack.push(entry.unwrap().path());
            }
        } else if let Ok(text) = std::fs::read(&path)
            && String::from_utf8_lossy(&text).contains(needle)
        {
            offenders.push(path.strip_prefix(root()).unwrap().display().to_string());
        }
    }
    offenders.sort();
    assert!(offenders.is_empty(), "{needle} is named in {offenders:?}");
}

fn run_ok(args: &[&str]) -> String {
    let out = sous().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn lesson_of(path: &Path) -> sous::lesson::Lesson {
    sous::lesson::LoadedLesson::load(path).unwrap().lesson
}

#[test]
fn an_epic_csv_export_imports_back_to_the_same_lesson() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    // A real EPIC file: one video's rows become a lesson, a segment a row.
    let imported = json(&[
        "lesson",
        "import",
        epic_excerpt().to_str().unwrap(),
        "--format",
        "epic-csv",
        "--video-id",
        "P01_11",
        "--out",
        &p("a"),
        "--json",
    ]);
    assert_eq!(
        (imported["segments"].as_u64(), imported["steps"].as_u64()),
        (Some(20), Some(20))
    );
    let a = lesson_of(&dir.path().join("a"));
    assert_eq!(a.segments[0].steps[0].step, "take plate");
    assert_eq!(a.segments[0].subtitle.as_deref(), Some("take plate"));
    run_ok(&[
        "lesson",
        "export",
        &p("a"),
        "--format",
        "epic-csv",
        "--fps",
        "59.94",
        "--video-id",
        "P01_11",
        "--out",
        &p("a.csv"),
    ]);
    // Every column of EPIC's files, in their order, then sous's own.
    let csv = std::fs::read_to_string(dir.path().join("a.csv")).unwrap();
    let official = std::fs::read_to_string(epic_excerpt()).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.starts_with(official.lines().next().unwrap()),
        "{header}"
    );
    assert_eq!(csv.lines().count(), 21);
    // The first row as EPIC wrote it: participant, video, start and stop times, narration
    // and classes (the narration time is the segment's start; frames come from the times).
    let fields = |line: &str| {
        let f: Vec<&str> = line.split(',').collect();
        [1, 2, 4, 5, 8, 9, 10, 11, 12].map(|i| f[i].to_string())
    };
    let first_official = official.lines().nth(1).unwrap();
    let first_export = csv.lines().nth(1).unwrap();
    assert_eq!(fields(first_export), fields(first_official));
    run_ok(&["lesson", "import", &p("a.csv"), "--out", &p("b")]);
    assert_eq!(lesson_of(&dir.path().join("b")), a);
    // sous data epic reads the export as it reads EPIC's files.
    let summary = json(&[
        "data",
        "epic",
        "--csv",
        &p("a.csv"),
        "--clip-steps",
        "1",
        "--jsonl",
        &p("a.jsonl"),
        "--json",
    ]);
    assert_eq!(summary["clips"], 20);

    // A lesson of sous's own, with generated steps, several steps a segment, a caption: the
    // same segments and steps, times to EPIC's hundredth of a second.
    let mut cereal = lesson_of(&root().join("assets/lessons/cereal"));
    (cereal.video, cereal.subtitles, cereal.scene) = (None, None, None);
    cereal.segments[0].caption = Some("the bowl goes on the mat".into());
    cereal.segments[1].steps.push(sous::lesson::StepEntry::new(
        "open cupboard".into(),
        sous::lesson::Provenance::Manual,
        None,
    ));
    let own = dir.path().join("own");
    std::fs::create_dir(&own).unwrap();
    let mut saved = sous::lesson::LoadedLesson::new(own.join("lesson.json"), cereal.clone());
    saved.save().unwrap();
    run_ok(&[
        "lesson",
        "export",
        &p("own"),
        "--format",
        "epic-csv",
        "--out",
        &p("own.csv"),
    ]);
    run_ok(&["lesson", "import", &p("own.csv"), "--out", &p("own-back")]);
    let back = lesson_of(&dir.path().join("own-back"));
    let with_steps: Vec<_> = cereal
        .segments
        .iter()
        .filter(|s| !s.steps.is_empty())
        .collect();
    assert_eq!(back.segments.len(), with_steps.len());
    for (b, c) in back.segments.iter().zip(with_steps) {
        // The CSV holds the steps and where they came from, not the model's probabilities.
        let plain = |steps: &[sous::lesson::StepEntry]| -> Vec<sous::lesson::StepEntry> {
            steps
                .iter()
                .map(|e| sous::lesson::StepEntry {
                    confidence: None,
                    alternatives: Vec::new(),
                    ..e.clone()
                })
                .collect()
        };
        assert_eq!(b.steps, plain(&c.steps));
        assert_eq!((&b.caption, &b.subtitle), (&c.caption, &c.subtitle));
        assert!(
            (b.start_secs - c.start_secs).abs() <= 0.005,
            "{} {}",
            b.start_secs,
            c.start_secs
        );
        assert!((b.end_secs - c.end_secs).abs() <= 0.005);
    }

    // An existing lesson is never written over.
    let before = std::fs::read(dir.path().join("b/lesson.json")).unwrap();
    let out = sous()
        .args(["lesson", "import", &p("a.csv"), "--out", &p("b")])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not written over"));
    assert_eq!(
        std::fs::read(dir.path().join("b/lesson.json")).unwrap(),
        before
    );

    // The steps as subtitles, one cue a segment.
    for (format, file) in [("srt", "steps.srt"), ("vtt", "steps.vtt")] {
        run_ok(&[
            "lesson",
            "export",
            &p("a"),
            "--format",
            format,
            "--out",
            &p(file),
        ]);
        let track = sous::media::subtitles::read(&dir.path().join(file)).unwrap();
        assert_eq!(track.cues().len(), 20);
        assert_eq!(track.cues()[0].text, "take plate");
    }
}

#[test]
fn the_bundled_model_scores_real_epic_clips_counting_classes_it_lacks_as_errors() {
    let dir = tempfile::tempdir().unwrap();
    let clips = dir.path().join("clips.jsonl");
    run_ok(&[
        "data",
        "epic",
        "--csv",
        epic_excerpt().to_str().unwrap(),
        "--clip-steps",
        "5",
        "--jsonl",
        clips.to_str().unwrap(),
    ]);
    let out = sous()
        .args(["eval", "--data", clips.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["metrics"]["n"], 80);
    let meteor = report["metrics"]["meteor"].as_f64().unwrap();
    assert!(meteor > 0.2 && meteor <= 1.0, "{meteor}");
    // Any reference class the model cannot write is counted, with one warning.
    let outside = report["outside_vocabulary"].as_u64().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        outside > 0,
        stderr.contains("outside the model's action vocabulary"),
        "{stderr}"
    );
    assert!(
        stderr
            .lines()
            .filter(|l| l.contains("outside the model's"))
            .count()
            <= 1
    );
}

#[test]
fn bench_speed_times_the_reference_cases_and_names_an_unknown_one() {
    let report = json(&[
        "bench",
        "speed",
        "--config",
        "tiny",
        "--reps",
        "2",
        "--warmup",
        "0",
        "--only",
        "infer_cached,train_multitask,weak_step",
        "--json",
    ]);
    let results = report["results"].as_object().unwrap();
    let names: BTreeSet<&str> = results.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        BTreeSet::from(["infer_cached", "train_multitask", "weak_step"])
    );
    for (name, t) in results {
        let median = t["median_ms"].as_f64().unwrap();
        assert!(median > 0.0 && median.is_finite(), "{name}: {median}");
        assert_eq!(t["all_ms"].as_array().unwrap().len(), 2, "{name}");
        assert!(t["min_ms"].as_f64().unwrap() <= median);
    }
    assert_eq!(report["config"], "tiny");
    assert!(report["params"].as_u64().unwrap() > 1_000_000);

    let out = sous()
        .args(["bench", "speed", "--only", "infer,nope"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown case 'infer'"), "{err}");
    assert!(err.contains("infer_cached"), "{err}");
}

/// A copy of a sample lesson, written as sous's own assets named their kitchen before
/// (`../../scenes/kitchen.json`) or as they do now (`sous:kitchen`).
fn copied_cereal(dir: &Path, scene: &str) -> PathBuf {
    let lesson = dir.join(format!("copy-{}", scene.len()));
    std::fs::create_dir_all(&lesson).unwrap();
    for entry in std::fs::read_dir(root().join("assets/lessons/cereal")).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), lesson.join(entry.file_name())).unwrap();
    }
    let text = std::fs::read_to_string(lesson.join("lesson.json")).unwrap();
    assert!(text.contains("\"scene\": \"sous:kitchen\""), "{text}");
    std::fs::write(
        lesson.join("lesson.json"),
        text.replace("\"sous:kitchen\"", &format!("\"{scene}\"")),
    )
    .unwrap();
    lesson
}

#[test]
fn a_copied_sample_lesson_keeps_its_kitchen_and_scene_overrides_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for scene in ["sous:kitchen", "../../scenes/kitchen.json"] {
        let lesson = copied_cereal(d, scene);
        let l = s_(&lesson);
        let info = json(&["lesson", "info", &l, "--json"]);
        assert_eq!(info["segments"].as_array().unwrap().len(), 3, "{info}");
        let plan = json(&[
            "plan",
            "--lesson",
            &l,
            "--out",
            &s_(&d.join("p.json")),
            "--json",
        ]);
        assert_eq!(plan["success"], true, "{scene}: {plan}");
        let sim = json(&["simulate", "--lesson", &l, "--segment", "1", "--json"]);
        assert_eq!(sim["success"], true, "{scene}: {sim}");
        run_ok(&["generate", "--lesson", &l, "--dry-run"]);
        // -v says what each stage did.
        let said = sous()
            .args(["-v", "generate", "--lesson", &l, "--dry-run"])
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&said.stderr);
        for stage in [
            "INFO model sous-default",
            "features of 3 segments",
            "task knowledge: ",
            "segment 1: ",
        ] {
            assert!(log.contains(stage), "{stage}: {log}");
        }
        run_ok(&[
            "data",
            "lessons",
            &l,
            "--jsonl",
            &s_(&d.join("clips.jsonl")),
        ]);
        // Saved, the lesson names the bundled kitchen so.
        run_ok(&["generate", "--lesson", &l, "--overwrite"]);
        assert_eq!(lesson_of(&lesson).scene.as_deref(), Some("sous:kitchen"));
    }
    let lesson = s_(&copied_cereal(d, "sous:kitchen"));
    // generate --out writes the lesson elsewhere, naming the same files; the one read stays.
    let before = std::fs::read_to_string(Path::new(&lesson).join("lesson.json")).unwrap();
    let config = d.join("config");
    let other = d.join("generated/cereal");
    let out = sous()
        .env("XDG_CONFIG_HOME", &config)
        .args([
            "generate",
            "--lesson",
            &lesson,
            "--overwrite",
            "--json",
            "--out",
        ])
        .arg(&other)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        report["read"],
        Value::from(format!("{lesson}/lesson.json")),
        "{report}"
    );
    assert_eq!(report["segments"].as_array().unwrap().len(), 3, "{report}");
    assert_eq!(
        std::fs::read_to_string(Path::new(&lesson).join("lesson.json")).unwrap(),
        before
    );
    let written = sous::lesson::LoadedLesson::load_unchecked(&other)
        .unwrap()
        .lesson;
    assert_eq!(written.video.as_deref(), Some("../../copy-12/cereal.mp4"));
    assert_eq!(written.scene.as_deref(), Some("sous:kitchen"));
    let info = sous()
        .env("XDG_CONFIG_HOME", &config)
        .args(["lesson", "info", "--json"])
        .arg(&other)
        .output()
        .unwrap();
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    // Not over another lesson.
    let again = sous()
        .args(["generate", "--lesson", &lesson, "--out"])
        .arg(&other)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&again.stderr).contains("a lesson is there already"));
    // --scene is used instead of the lesson's: a scene that cannot be read is named.
    let bad = d.join("broken.json");
    std::fs::write(&bad, "{ not a scene").unwrap();
    for args in [
        vec!["plan", "--lesson", &lesson, "--out", "x.json"],
        vec!["simulate", "--lesson", &lesson],
        vec!["generate", "--lesson", &lesson, "--dry-run"],
    ] {
        let out = sous()
            .current_dir(d)
            .args(&args)
            .args(["--scene", &s_(&bad)])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains("broken.json"),
            "{args:?}: {err}"
        );
    }
    let plan = json(&[
        "plan",
        "--lesson",
        &lesson,
        "--scene",
        "sous:kitchen",
        "--out",
        &s_(&d.join("p.json")),
        "--json",
    ]);
    assert_eq!(plan["success"], true, "{plan}");
    // A step that does not read is named where it came from, not against the scene.
    let out = sous()
        .args([
            "plan",
            "--scene",
            "sous:kitchen",
            "--steps",
            "take flurb",
            "--out",
        ])
        .arg(d.join("q.json"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("error: --steps: step 1 'take flurb': unknown noun 'flurb'")
            && !err.contains("did you mean"),
        "{err}"
    );
    // A bundled name sous does not ship, on the command line and in a lesson.
    let out = sous()
        .args([
            "plan",
            "--lesson",
            &lesson,
            "--scene",
            "sous:garage",
            "--out",
            "x.json",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no scene 'garage'") && err.contains("sous:kitchen"),
        "{err}"
    );
    let odd = copied_cereal(d, "sous:garage");
    let out = sous().args(["lesson", "info", &s_(&odd)]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("lesson.json: scene:") && err.contains("'garage'"),
        "{err}"
    );
    // A lesson with no scene says how to give one.
    let none = copied_cereal(d, "x");
    let text = std::fs::read_to_string(none.join("lesson.json")).unwrap();
    std::fs::write(
        none.join("lesson.json"),
        text.replace("  \"scene\": \"x\",\n", ""),
    )
    .unwrap();
    let out = sous()
        .args([
            "plan",
            "--lesson",
            &s_(&none),
            "--out",
            &s_(&d.join("p.json")),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("names no scene") && err.contains("--scene"),
        "{err}"
    );
}

#[test]
fn lesson_new_makes_a_folder_every_command_finds() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let video = d.join("pancakes.mp4");
    let status = std::process::Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
        ])
        .args([
            "testsrc2=size=160x90:rate=25:duration=2",
            "-pix_fmt",
            "yuv420p",
        ])
        .arg(&video)
        .status()
        .expect("the ffmpeg program (scripts/setup installs it)");
    assert!(status.success());
    std::fs::write(
        d.join("pancakes.srt"),
        "1\n00:00:00,000 --> 00:00:01,500\nopen the fridge and take out the milk\n",
    )
    .unwrap();
    let out = d.join("lessons/pancakes");
    let made = sous()
        .env("XDG_CONFIG_HOME", d.join("config"))
        .args(["lesson", "new", &s_(&video), "--out", &s_(&out), "--json"])
        .output()
        .unwrap();
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let made: Value = serde_json::from_slice(&made.stdout).unwrap();
    assert_eq!(made["scene"], "sous:kitchen", "{made}");
    assert_eq!(made["video"], "pancakes.mp4");
    assert_eq!(made["subtitles"], "pancakes.srt");
    for f in ["lesson.json", "pancakes.mp4", "pancakes.srt"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // The folder of lessons finds it; a second `new` there is refused.
    let found = json(&[
        "data",
        "lessons",
        &s_(&d.join("lessons")),
        "--jsonl",
        &s_(&d.join("c.jsonl")),
        "--json",
    ]);
    assert_eq!(found["lessons"], 1, "{found}");
    let again = sous()
        .args(["lesson", "new", &s_(&video), "--out", &s_(&out)])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success() && err.contains("already"), "{err}");
    // Not a video: named, and no folder is left.
    let text = d.join("notes.mp4");
    std::fs::write(&text, "not a video").unwrap();
    let bad = sous()
        .args([
            "lesson",
            "new",
            &s_(&text),
            "--out",
            &s_(&d.join("lessons/notes")),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("notes.mp4"), "{err}");
    assert!(!d.join("lessons/notes").exists());
}

fn s_(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

#[test]
fn completions_and_manual_pages_cover_every_command_and_every_option_has_help() {
    let dir = tempfile::tempdir().unwrap();
    for (shell, mark) in [
        ("bash", "complete -F _sous"),
        ("zsh", "#compdef sous"),
        ("fish", "complete -c sous"),
    ] {
        let script = run_ok(&["completions", shell]);
        assert!(script.contains(mark), "{shell}");
        assert!(
            script.contains("lesson") && script.contains("scene"),
            "{shell}"
        );
        if shell == "bash" {
            let file = dir.path().join("sous.bash");
            std::fs::write(&file, &script).unwrap();
            let ok = std::process::Command::new("bash")
                .arg("-n")
                .arg(&file)
                .status()
                .unwrap();
            assert!(ok.success(), "the bash completion parses");
        }
    }
    let out = dir.path().join("man1");
    let said = run_ok(&["man", "--out", &s_(&out)]);
    assert!(said.contains("manual pages"), "{said}");
    let page = std::fs::read_to_string(out.join("sous-plan.1")).unwrap();
    assert!(
        page.starts_with(".ie") || page.contains(".TH sous-plan 1"),
        "{}",
        &page[..200]
    );
    assert!(
        page.contains("sous plan") && page.contains("\\-\\-lesson"),
        "{page}"
    );
    // Every command has its page, every option its help text.
    let mut stack = vec![<sous::cli::Cli as clap::CommandFactory>::command()];
    let mut pages = 0;
    let mut blank = Vec::new();
    while let Some(cmd) = stack.pop() {
        pages += 1;
        for arg in cmd.get_arguments() {
            let id = arg.get_id().as_str();
            if id != "help" && id != "version" && arg.get_help().is_none() {
                blank.push(format!("{} {id}", cmd.get_name()));
            }
        }
        stack.extend(
            cmd.get_subcommands()
                .filter(|s| s.get_name() != "help")
                .cloned(),
        );
    }
    assert!(blank.is_empty(), "options without help: {blank:?}");
    let written = std::fs::read_dir(&out).unwrap().count();
    assert_eq!(written, pages, "a page a command");
}
