//! Plan -> simulate -> render from the command line, headless: the simulator reports the
//! task's success, the renderer writes PNGs and an MP4; bad input gets a clear error.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use serde_json::Value;

fn sous() -> Command {
    Command::cargo_bin("sous").unwrap()
}

fn kitchen() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/scenes/kitchen.json")
        .display()
        .to_string()
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn plan(dir: &Path, task: &str) -> PathBuf {
    let out = dir.join(format!("{task}.json"));
    sous()
        .args([
            "plan",
            "--scene",
            &kitchen(),
            "--task",
            task,
            "--out",
            &s(&out),
        ])
        .assert()
        .success();
    out
}

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn drinks_plan_simulate_and_render_from_the_record() {
    let dir = tempfile::tempdir().unwrap();
    let plan = plan(dir.path(), "drinks");
    let states = dir.path().join("states.jsonl");
    let out = sous()
        .args([
            "simulate",
            "--scene",
            &kitchen(),
            "--plan",
            &s(&plan),
            "--task",
            "drinks",
            "--json",
            "--record",
            &s(&states),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["success"], true, "{report:#}");
    assert_eq!(report["task"], "drinks");
    assert_eq!(report["steps"].as_array().unwrap().len(), 2);
    assert!(report["particles"]["juice:orange"]["count"].as_u64() == Some(100));

    let frame = dir.path().join("frame.png");
    sous()
        .args([
            "render",
            "--scene",
            &kitchen(),
            "--sim",
            &s(&states),
            "--at",
            "12",
            "--camera",
            "top",
            "--size",
            "320x180",
            "--out",
            &s(&frame),
        ])
        .assert()
        .success();
    assert_eq!(png_size(&frame), (320, 180));
    let orbit = dir.path().join("orbit.png");
    sous()
        .args([
            "render",
            "--scene",
            &kitchen(),
            "--camera",
            "30,25,1.8",
            "--size",
            "160x120",
            "--out",
            &s(&orbit),
        ])
        .assert()
        .success();
    assert_eq!(png_size(&orbit), (160, 120));
}

#[test]
fn cereal_renders_as_stills_and_an_mp4_headless() {
    let dir = tempfile::tempdir().unwrap();
    let plan = plan(dir.path(), "cereal");
    for camera in ["front", "head"] {
        let frame = dir.path().join(format!("{camera}.png"));
        sous()
            .args([
                "render",
                "--scene",
                &kitchen(),
                "--plan",
                &s(&plan),
                "--at",
                "19",
                "--camera",
                camera,
                "--size",
                "320x180",
                "--out",
                &s(&frame),
            ])
            .assert()
            .success();
        assert_eq!(png_size(&frame), (320, 180));
    }
    let video = dir.path().join("cereal.mp4");
    let out = sous()
        .args([
            "render",
            "--scene",
            &kitchen(),
            "--plan",
            &s(&plan),
            "--camera",
            "side",
            "--size",
            "160x90",
            "--video",
            &s(&video),
            "--fps",
            "4",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    let frames = summary["frames"].as_u64().unwrap();
    // The whole plan (about 45 s) at 4 frames a second.
    assert!((150..=220).contains(&frames), "{summary:#}");
    let bytes = std::fs::read(&video).unwrap();
    assert_eq!(&bytes[4..8], b"ftyp", "not an MP4");
    if let Ok(probe) = std::process::Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=width,height,nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(&video)
        .output()
    {
        let text = String::from_utf8_lossy(&probe.stdout);
        assert_eq!(text.trim(), format!("160,90,{frames}"));
    }
}

/// The error is the last line of stderr (Mesa may print its own notes before it).
fn fails_with(args: &[&str], env: &[(&str, &str)], expect: &[&str]) {
    let mut cmd = sous();
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    let last = stderr.trim().lines().last().unwrap_or("");
    assert!(last.starts_with("error: "), "{args:?}: {stderr}");
    for e in expect {
        assert!(last.contains(e), "{args:?}: {last:?} lacks {e:?}");
    }
}

#[test]
fn bad_input_to_simulate_and_render_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let k = kitchen();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        s(&p)
    };
    let missing = s(&d.join("none.json"));
    fails_with(
        &["simulate", "--scene", &k, "--plan", &missing],
        &[],
        &["none.json", "cannot read"],
    );
    let corrupt = write("corrupt.json", "{\"success\": true, \"steps\": [");
    fails_with(
        &["simulate", "--scene", &k, "--plan", &corrupt],
        &[],
        &["corrupt.json", "not a plan"],
    );
    let plan = r#"{"success": true, "steps": [], "skill_calls": [], "joints": ["a", "b"], "warnings": [],
        "trajectory": [{"t": 0, "q": [0, 0], "gripper": 0.04}, {"t": 1, "q": [0, NaN], "gripper": 0.04}]}"#;
    let nan = write("nan.json", plan);
    fails_with(
        &["simulate", "--scene", &k, "--plan", &nan],
        &[],
        &["nan.json"],
    );
    let wrong = write("wrong.json", &plan.replace("NaN", "1"));
    fails_with(
        &["simulate", "--scene", &k, "--plan", &wrong],
        &[],
        &["the plan moves joints [a, b]", "joint1"],
    );
    let backwards = write(
        "back.json",
        &plan.replace("NaN", "1").replace("\"t\": 1", "\"t\": -1"),
    );
    fails_with(
        &["simulate", "--scene", &k, "--plan", &backwards],
        &[],
        &["back.json", "trajectory[1]", "backwards"],
    );
    let states = write(
        "states.jsonl",
        "{\"format\": \"sous.states/1\", \"scene\": \"k\", \"joints\": [], \"hz\": 30}\n{\"t\": 0, \"q\": [], \"gripper\": 0, \"objects\": [], \"particles\": []}\nnot json\n",
    );
    fails_with(
        &[
            "render",
            "--scene",
            &k,
            "--sim",
            &states,
            "--out",
            &s(&d.join("f.png")),
        ],
        &[],
        &["states.jsonl:3"],
    );
    let png = s(&d.join("f.png"));
    fails_with(
        &["render", "--scene", &k, "--size", "640by480", "--out", &png],
        &[],
        &["--size '640by480'", "WIDTHxHEIGHT"],
    );
    fails_with(
        &["render", "--scene", &k, "--camera", "under", "--out", &png],
        &[],
        &["under", "front"],
    );
    fails_with(
        &["render", "--scene", &k, "--size", "9000x10", "--out", &png],
        &[],
        &["9000"],
    );
    fails_with(
        &[
            "render",
            "--scene",
            &k,
            "--size",
            "161x90",
            "--to",
            "1",
            "--video",
            &s(&d.join("v.mp4")),
        ],
        &[],
        &["161"],
    );
    // No adapter at all (no backend that exists on this machine).
    fails_with(
        &["render", "--scene", &k, "--out", &png],
        &[("WGPU_BACKEND", "metal")],
        &["no GPU adapter", "mesa-vulkan-drivers"],
    );
    assert!(!d.join("f.png").exists(), "no image is written on error");
}

#[test]
fn scenes_with_overlapping_or_unreachable_objects_warn_and_name_them() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(kitchen()).unwrap();
    let bad = text
        .replace(
            "\"class\": \"milk\", \"pose\": { \"xyz\": [0.46, 0.275, 0.1] }",
            "\"class\": \"milk\", \"pose\": { \"xyz\": [0.36, 0.14, 0.1] }",
        )
        .replace(
            "\"instance\": \"juice:apple\", \"pose\": { \"xyz\": [0.68, 0.2, 0.1] }",
            "\"instance\": \"juice:apple\", \"pose\": { \"xyz\": [1.6, 0.2, 0.1] }",
        )
        .replace("\"../robots/sous_arm.urdf\"", "\"builtin\"");
    assert_ne!(bad, text);
    let path = dir.path().join("crowded.json");
    std::fs::write(&path, bad).unwrap();
    let out = sous()
        .args(["scene", "info", &s(&path), "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let warnings: Vec<&str> = report["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(
        warnings[0].starts_with("objects 'milk' and 'cup' overlap by"),
        "{warnings:?}"
    );
    assert!(
        warnings[1].starts_with("object 'juice:apple' is")
            && warnings[1].contains("beyond its reach"),
        "{warnings:?}"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("crowded.json: objects 'milk' and 'cup' overlap"),
        "{stderr}"
    );
    // An unknown class is an error that names the object.
    let unknown = dir.path().join("unknown.json");
    std::fs::write(
        &unknown,
        text.replace("\"class\": \"tray\"", "\"class\": \"trey\""),
    )
    .unwrap();
    fails_with(
        &["scene", "info", &s(&unknown)],
        &[],
        &["unknown.json", "objects[5].class", "unknown noun 'trey'"],
    );
}
