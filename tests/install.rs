//! sous installed: a binary away from its checkout finds its lessons and model (unpacked from
//! the copy inside it), and its desktop entry and lesson file type pass the freedesktop.org
//! tools.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `sous` with a home of its own: nothing of this machine's data or config folders.
fn sous_at(bin: &Path, home: &Path) -> Command {
    let mut cmd = Command::new(bin);
    cmd.env("HOME", home.join("home"))
        .env("XDG_DATA_HOME", home.join("data"))
        .env("XDG_CONFIG_HOME", home.join("config"))
        // The text encoder as scripts/setup installed it on this machine.
        .env("SOUS_TEXT_ENCODER", common::text_encoder())
        .env_remove("SOUS_ASSETS")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .current_dir(home);
    cmd
}

fn run_json(cmd: &mut Command) -> Value {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn a_sous_outside_its_checkout_unpacks_its_lessons_and_model_and_uses_them() {
    // A folder outside the checkout, as ~/.cargo/bin is after `cargo install`.
    let dir = tempfile::Builder::new()
        .prefix("sous-installed-")
        .tempdir_in(std::env::temp_dir())
        .unwrap();
    assert!(!dir.path().starts_with(root()));
    let bin = dir.path().join("bin/sous");
    std::fs::create_dir_all(bin.parent().unwrap()).unwrap();
    let built = assert_cmd::cargo::cargo_bin!("sous");
    if std::fs::hard_link(built, &bin).is_err() {
        std::fs::copy(built, &bin).unwrap();
    }
    let paths = run_json(sous_at(&bin, dir.path()).args(["paths", "--json"]));
    assert_eq!(paths["bundle"]["origin"], "unpacked", "{paths}");
    let data = dir.path().join("data/sous");
    let lesson = PathBuf::from(paths["sample_lesson"].as_str().unwrap());
    assert!(lesson.starts_with(&data), "{paths}");
    assert_eq!(
        std::fs::read(lesson.join("lesson.json")).unwrap(),
        std::fs::read(root().join("assets/lessons/cereal/lesson.json")).unwrap()
    );
    // The sample lesson, its scene and the bundled model work from there.
    let info = run_json(
        sous_at(&bin, dir.path())
            .args(["lesson", "info"])
            .arg(&lesson)
            .arg("--json"),
    );
    assert_eq!(info["title"], "Cereal with milk", "{info}");
    let shot = dir.path().join("studio.png");
    let report = run_json(
        sous_at(&bin, dir.path())
            .args(["screenshot", "--at", "12", "--json", "--out"])
            .arg(&shot),
    );
    let messages = report["messages"].to_string();
    assert!(!messages.contains("no model"), "{messages}");
    assert!(!messages.contains("cannot"), "{messages}");
    assert!(shot.is_file());
    // The steps of a copy of the sample lesson, written by the bundled model.
    let copy = dir.path().join("my-lesson");
    std::fs::create_dir_all(&copy).unwrap();
    for f in ["lesson.json", "cereal.mp4", "subtitles.srt"] {
        std::fs::copy(lesson.join(f), copy.join(f)).unwrap();
    }
    let generated = run_json(
        sous_at(&bin, dir.path())
            .args([
                "generate",
                "--no-task-knowledge",
                "--overwrite",
                "--json",
                "--lesson",
            ])
            .arg(&copy),
    );
    assert_eq!(generated["model"], "sous-default", "{generated}");
    // A second start finds the same folder and unpacks nothing.
    let again = run_json(sous_at(&bin, dir.path()).args(["paths", "--json"]));
    assert_eq!(again["bundle"], paths["bundle"]);
    assert_eq!(std::fs::read_dir(&data).unwrap().count(), 1);
}

#[test]
fn the_desktop_entry_and_the_lesson_file_type_pass_the_freedesktop_tools() {
    let dir = tempfile::tempdir().unwrap();
    let data_home = dir.path().join("share");
    let sous = assert_cmd::cargo::cargo_bin!("sous");
    let installed = run_json(
        Command::new(sous)
            .args([
                "desktop",
                "install",
                "--json",
                "--exe",
                "/opt/my apps/sous",
                "--data-home",
            ])
            .arg(&data_home),
    );
    let refreshed = installed["refreshed"].to_string();
    // scripts/setup installs desktop-file-utils and shared-mime-info.
    assert!(
        refreshed.contains("update-mime-database") && refreshed.contains("update-desktop-database"),
        "{installed}"
    );
    let entry = data_home.join("applications/sous.desktop");
    let text = std::fs::read_to_string(&entry).unwrap();
    assert!(
        text.contains("Exec=\"/opt/my apps/sous\" studio %f\n"),
        "{text}"
    );
    let check = Command::new("desktop-file-validate")
        .arg(&entry)
        .output()
        .expect("desktop-file-validate (scripts/setup installs desktop-file-utils)");
    let said = String::from_utf8_lossy(&check.stdout).to_string()
        + &String::from_utf8_lossy(&check.stderr);
    assert!(check.status.success() && said.trim().is_empty(), "{said}");
    // The MIME database knows lesson.json, and the menu knows sous opens it.
    let globs = std::fs::read_to_string(data_home.join("mime/globs2")).unwrap();
    assert!(
        globs.contains("application/x-sous-lesson:lesson.json"),
        "{globs}"
    );
    let cache = std::fs::read_to_string(data_home.join("applications/mimeinfo.cache")).unwrap();
    assert!(
        cache.contains("application/x-sous-lesson=sous.desktop;"),
        "{cache}"
    );
    assert!(
        data_home
            .join("icons/hicolor/scalable/apps/sous.svg")
            .is_file()
    );
    let png = image::open(data_home.join("icons/hicolor/256x256/apps/sous.png")).unwrap();
    assert_eq!((png.width(), png.height()), (256, 256));
    // Uninstalling removes the four files.
    let removed = run_json(
        Command::new(sous)
            .args(["desktop", "uninstall", "--json", "--data-home"])
            .arg(&data_home),
    );
    assert_eq!(removed["files"].as_array().unwrap().len(), 4, "{removed}");
    assert!(!entry.exists());
}

#[test]
fn each_bundled_lesson_segment_holds_exactly_its_own_cues_at_the_subtitle_files_times() {
    let mut lessons = 0;
    for entry in std::fs::read_dir(root().join("assets/lessons")).unwrap() {
        let dir = entry.unwrap().path();
        let lesson = sous::lesson::LoadedLesson::load(&dir).unwrap();
        let track = lesson
            .subtitle_track()
            .unwrap()
            .expect("a sample lesson has subtitles");
        let segments = &lesson.lesson.segments;
        let name = dir.display();
        // Times are on the subtitle file's milliseconds.
        for s in segments {
            for t in [s.start_secs, s.end_secs] {
                assert!(
                    ((t * 1000.0).round() - t * 1000.0).abs() < 1e-6,
                    "{name}: {t}"
                );
            }
        }
        let texts = lesson.segment_subtitles().unwrap();
        for (k, s) in segments.iter().enumerate() {
            let own: Vec<&str> = track
                .cues()
                .iter()
                .filter(|c| c.start_secs >= s.start_secs && c.end_secs <= s.end_secs)
                .map(|c| c.text.as_str())
                .collect();
            assert!(!own.is_empty(), "{name}: segment {} has no cue", k + 1);
            assert_eq!(
                texts[k].as_deref(),
                Some(own.join(" ").as_str()),
                "{name}: segment {}",
                k + 1
            );
        }
        // Every cue lies inside exactly one segment.
        for c in track.cues() {
            let holders = segments
                .iter()
                .filter(|s| c.start_secs >= s.start_secs && c.end_secs <= s.end_secs)
                .count();
            assert_eq!(
                holders, 1,
                "{name}: the cue '{}' at {} s",
                c.text, c.start_secs
            );
        }
        lessons += 1;
    }
    assert_eq!(lessons, 3);
}

#[test]
fn the_readme_states_the_model_cards_figures_and_the_licences_agree() {
    let card: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("models/default/card.json")).unwrap(),
    )
    .unwrap();
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let params = card["parameters"].as_f64().unwrap() / 1e6;
    let stated = format!("{params:.1} M parameters");
    assert!(readme.contains(&stated), "README should say {stated}");
    let n = card["memory_narrations"].as_u64().unwrap();
    let stated = format!("{},{:03} training narrations", n / 1000, n % 1000);
    assert!(readme.contains(&stated), "README should say {stated}");
    let stated = format!("{} templates", card["memory_templates"].as_u64().unwrap());
    assert!(readme.contains(&stated), "README should say {stated}");
    // Code MIT; the EPIC class lists and the weights learned from EPIC CC BY-NC 4.0.
    let licence = std::fs::read_to_string(root().join("LICENSE")).unwrap();
    let model = std::fs::read_to_string(root().join("models/default/MODEL.md")).unwrap();
    assert!(licence.starts_with("MIT License"));
    for (name, text) in [
        ("README.md", &readme),
        ("LICENSE", &licence),
        ("MODEL.md", &model),
    ] {
        assert!(text.contains("CC BY-NC 4.0"), "{name}");
        assert!(
            text.contains("models/default") || name == "MODEL.md",
            "{name}"
        );
    }
    assert!(readme.contains("code is MIT") && model.contains("code is MIT"));
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    assert!(manifest.contains("license = \"MIT AND CC-BY-NC-4.0\""));
}
