//! Saves survive `kill -9`: 100 kills of processes that are writing a lesson (`sous
//! generate`, and the studio's save of an edited document), at times spread over their
//! work. After each, `lesson.json` and its `.bak` are each a whole lesson, the old one or the
//! new one, never a torn file; and the next save leaves no temporary file behind.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sous::lesson::{Lesson, LoadedLesson};

mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn temps(dir: &Path) -> Vec<String> {
    fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect()
}

/// The lesson at `path` parses whole; its text is one of `versions` when they are given.
#[track_caller]
fn whole(path: &Path, versions: Option<&[String]>, what: &str) -> Lesson {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{what}: {e}"));
    let lesson = Lesson::from_json(&text, path).unwrap_or_else(|e| panic!("{what}: torn: {e}"));
    if let Some(versions) = versions {
        assert!(
            versions.contains(&text),
            "{what}: neither the old nor a new version"
        );
    }
    lesson
}

/// Kills `child` after `delay` (at once when it already ended) and waits for it.
fn kill_after(mut child: Child, delay: Duration) {
    let started = Instant::now();
    while started.elapsed() < delay {
        if child.try_wait().unwrap().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// The next save of the lesson (as the studio opens and saves it) leaves nothing behind.
#[track_caller]
fn next_save_cleans_up(dir: &Path) {
    let mut loaded = LoadedLesson::load_with_settings(dir, None).unwrap();
    loaded.save().unwrap();
    assert_eq!(
        temps(dir),
        Vec::<String>::new(),
        "temporary files survived a save"
    );
}

#[test]
fn kills_during_sous_generate_leave_the_old_or_the_new_lesson() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("cereal");
    common::copy_dir(&root().join("assets/lessons/cereal"), &lesson);
    // The bundled lesson names the bundled kitchen as `sous:kitchen`, which holds wherever
    // it is copied. Its steps are replaced by a person's, which generate --overwrite writes
    // over.
    let text = fs::read_to_string(lesson.join("lesson.json")).unwrap();
    assert!(text.contains("\"sous:kitchen\""), "{text}");
    let text = text.replace("\"put bowl\"", "\"take spoon\"");
    fs::write(lesson.join("lesson.json"), text).unwrap();
    let old = fs::read_to_string(lesson.join("lesson.json")).unwrap();
    let sous = assert_cmd::cargo::cargo_bin("sous");
    let generate = || {
        Command::new(&sous)
            .args(["generate", "--overwrite", "--lesson"])
            .arg(&lesson)
            .env("XDG_CONFIG_HOME", dir.path().join("config"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    // One run to the end: the new version, and how long a run takes.
    let started = Instant::now();
    let status = generate().wait().unwrap();
    let full = started.elapsed();
    assert!(status.success());
    let new = fs::read_to_string(lesson.join("lesson.json")).unwrap();
    assert_ne!(new, old);
    let versions = [old.clone(), new.clone()];
    const KILLS: u32 = 40;
    for k in 0..KILLS {
        fs::write(lesson.join("lesson.json"), &old).unwrap();
        // Spread over the run, most of them near its end, where the lesson is written.
        let share = 0.6 + 0.45 * f64::from(k) / f64::from(KILLS - 1);
        kill_after(generate(), full.mul_f64(share));
        whole(
            &lesson.join("lesson.json"),
            Some(&versions),
            &format!("kill {k}"),
        );
        if lesson.join("lesson.json.bak").exists() {
            whole(
                &lesson.join("lesson.json.bak"),
                Some(&versions),
                &format!("kill {k}: .bak"),
            );
        }
        next_save_cleans_up(&lesson);
    }
}

/// Run by the test below as its child: saves the lesson at `SOUS_KILL_LESSON` through the
/// studio's document, one numbered version after another, until it is killed.
#[test]
#[ignore = "the child process of kills_during_studio_saves_leave_the_old_or_the_new_lesson"]
fn studio_save_loop() {
    let Some(path) = std::env::var_os("SOUS_KILL_LESSON") else {
        return;
    };
    let loaded = LoadedLesson::load_with_settings(Path::new(&path), None).unwrap();
    let mut doc = sous::session::document::Document::new(loaded);
    for version in 1.. {
        doc.edit("retitle", |l| {
            l.metadata.title = Some(format!("version {version}"))
        });
        doc.save().unwrap();
    }
}

#[test]
fn kills_during_studio_saves_leave_the_old_or_the_new_lesson() {
    let dir = tempfile::tempdir().unwrap();
    let lesson = dir.path().join("big");
    fs::create_dir_all(&lesson).unwrap();
    // A lesson of some megabytes, so that a kill lands inside a write.
    let mut big = Lesson::new();
    big.metadata.title = Some("version 0".into());
    for i in 0..4_000 {
        big.segments.push(sous::lesson::Segment {
            start_secs: f64::from(i),
            end_secs: f64::from(i) + 1.0,
            steps: vec![sous::lesson::StepEntry::manual(
                &sous::steps::Step::parse("take bowl", &sous::steps::Vocabulary::epic100())
                    .unwrap(),
            )],
            caption: Some(format!(
                "segment {i}: {}",
                "take the bowl from the shelf ".repeat(20)
            )),
            subtitle: None,
        });
    }
    let file = lesson.join("lesson.json");
    fs::write(&file, big.to_json().unwrap()).unwrap();
    let me = std::env::current_exe().unwrap();
    const KILLS: u64 = 60;
    // How many kills came after at least one save had finished (the rest came before any).
    let mut after_saves = 0;
    for k in 0..KILLS {
        let child = Command::new(&me)
            .args(["--exact", "studio_save_loop", "--ignored", "--nocapture"])
            .env("SOUS_KILL_LESSON", &file)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // From before the first save to several saves in.
        kill_after(child, Duration::from_millis(20 + 20 * k));
        let title = whole(&file, None, &format!("kill {k}")).metadata.title;
        if title.as_deref() != Some("version 0") {
            after_saves += 1;
        }
        for (path, what) in [
            (&file, "lesson.json"),
            (&lesson.join("lesson.json.bak"), ".bak"),
        ] {
            if path.exists() {
                let l = whole(path, None, &format!("kill {k}: {what}"));
                let title = l.metadata.title.unwrap_or_default();
                assert!(title.starts_with("version "), "kill {k}: {what}: {title}");
                assert_eq!(l.segments.len(), 4_000, "kill {k}: {what}");
            }
        }
        next_save_cleans_up(&lesson);
        // The next child starts from the first version again.
        let mut first = LoadedLesson::load_with_settings(&lesson, None).unwrap();
        first.lesson.metadata.title = Some("version 0".into());
        first.save().unwrap();
    }
    // Kills land while the child saves, one version after another (here most of them).
    assert!(
        after_saves >= 10,
        "only {after_saves} of {KILLS} kills came after a save"
    );
}
