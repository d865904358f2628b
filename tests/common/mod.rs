//! Helpers shared by the integration tests; each test crate uses a part of them.
#![allow(dead_code)]

pub mod corpus;
pub mod kittest;
pub mod media;
pub mod python;

use std::fs;
use std::path::Path;

/// The text encoder scripts/setup installs (where this machine's sous finds it), for a
/// `sous` run with a data folder of its own (`SOUS_TEXT_ENCODER`).
pub fn text_encoder() -> std::path::PathBuf {
    let dir = sous::features::minilm::default_dir(None).expect("a data folder");
    assert!(
        dir.join("model.safetensors").is_file(),
        "{} is missing: run scripts/setup to install the text encoder",
        dir.display()
    );
    dir
}

/// Copies a folder with everything in it.
pub fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// The project's folder.
pub fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A copy of a hand-written test lesson (`tests/data/lessons/NAME`) in a temporary folder, so
/// that edits and saves stay there.
pub fn lesson_copy(name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join(name);
    copy_dir(&root().join("tests/data/lessons").join(name), &lesson);
    (dir, lesson)
}

/// What the studio's tests open a lesson with: no sound, nothing remembered between runs,
/// the bundled kitchen as the scene of lessons that name none.
pub fn studio_options(
    lesson: &Path,
    model: Option<std::path::PathBuf>,
) -> sous::session::StudioOptions {
    sous::session::StudioOptions {
        lesson: lesson.to_path_buf(),
        model,
        audio: false,
        epic_dir: None,
        recent_file: None,
        settings_file: None,
        default_scene: Some(root().join("assets/scenes/kitchen.json")),
        whisper: None,
        models_dir: None,
        bundled_model: None,
    }
}

/// The bundled kitchen (as JSON) with the bowl, the cereal and the milk moved and turned: the
/// truth the AprilTag tests render and locate.
pub fn moved_kitchen() -> serde_json::Value {
    let text = fs::read_to_string(root().join("assets/scenes/kitchen.json")).unwrap();
    let mut scene: serde_json::Value = serde_json::from_str(&text).unwrap();
    for o in scene["objects"].as_array_mut().unwrap() {
        let pose = match o["class"].as_str().unwrap() {
            "bowl" => serde_json::json!({ "xyz": [0.42, -0.17, 0.03], "rpy": [0.0, 0.0, 0.4] }),
            "cereal" => serde_json::json!({ "xyz": [0.5, -0.38, 0.125], "rpy": [0.0, 0.0, 0.15] }),
            "milk" => serde_json::json!({ "xyz": [0.5, 0.19, 0.1], "rpy": [0.0, 0.0, -0.3] }),
            _ => continue,
        };
        o["pose"] = pose;
    }
    scene
}

/// The workbench camera's 1920x1080 picture of `scene` (`sous render`), and its camera file.
pub fn render_workbench_photo(scene: &Path, png: &Path, camera: &Path) {
    assert_cmd::Command::cargo_bin("sous")
        .unwrap()
        .args([
            "render",
            "--camera",
            "workbench",
            "--size",
            "1920x1080",
            "--scene",
        ])
        .arg(scene)
        .arg("--out")
        .arg(png)
        .arg("--camera-out")
        .arg(camera)
        .assert()
        .success();
}
