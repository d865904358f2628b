//! Hostile and huge input: every limit of docs/limits.md answered with a short error that
//! names the file and the limit, fast (no unbounded work, no blocking on a pipe); lessons
//! that name files outside their folder get them neither read nor quoted; saves leave the
//! old or the new file and no temporary files.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use assert_cmd::Command;

mod common;

fn sous() -> Command {
    let mut cmd = Command::cargo_bin("sous").unwrap();
    // Nothing waits: a command that would block on a FIFO fails the test instead of hanging.
    cmd.timeout(Duration::from_secs(60));
    cmd
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Runs `args`; it must fail with exit 1, quickly, with a short stderr holding `expect`.
#[track_caller]
fn refused(args: &[String], expect: &[&str], home: &Path) -> String {
    let started = Instant::now();
    let out = sous()
        .args(args)
        .env("XDG_CONFIG_HOME", home.join("config"))
        .output()
        .unwrap();
    let secs = started.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    assert!(
        stderr.len() < 2_000,
        "{args:?}: {} bytes of stderr",
        stderr.len()
    );
    for e in expect {
        assert!(
            stderr.contains(e),
            "{args:?}: stderr lacks {e:?}:\n{stderr}"
        );
    }
    // Generous for a loaded CI machine; without the limits these took minutes or forever.
    assert!(secs < 20.0, "{args:?} took {secs:.1} s");
    stderr
}

fn args(list: &[&str]) -> Vec<String> {
    list.iter().map(|a| a.to_string()).collect()
}

#[cfg(unix)]
fn mkfifo(path: &Path) {
    let status = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap();
    assert!(status.success());
}

#[cfg(unix)]
#[test]
fn pipes_and_devices_are_refused_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path();
    for (name, ext) in [
        ("subs", "srt"),
        ("video", "mp4"),
        ("robot", "urdf"),
        ("demo", "csv"),
        ("scene", "json"),
    ] {
        mkfifo(&dir.path().join(format!("{name}.{ext}")));
    }
    let p = |n: &str| s(&dir.path().join(n));
    let cases: Vec<(Vec<String>, String)> = vec![
        (args(&["subtitles", &p("subs.srt")]), p("subs.srt")),
        (args(&["media", "probe", &p("video.mp4")]), p("video.mp4")),
        (
            args(&["robot", "info", "--urdf", &p("robot.urdf")]),
            p("robot.urdf"),
        ),
        (
            args(&[
                "dmp",
                "fit",
                "--demo",
                &p("demo.csv"),
                "--weights",
                "4",
                "--out",
                &p("d.json"),
            ]),
            p("demo.csv"),
        ),
        (args(&["scene", "info", &p("scene.json")]), p("scene.json")),
        // A device: reading it would never end.
        (args(&["subtitles", "/dev/zero"]), "/dev/zero".into()),
        (
            args(&["robot", "info", "--urdf", "/dev/zero"]),
            "/dev/zero".into(),
        ),
        (
            args(&[
                "dmp",
                "fit",
                "--demo",
                "/dev/zero",
                "--weights",
                "4",
                "--out",
                &p("d.json"),
            ]),
            "/dev/zero".into(),
        ),
    ];
    for (a, file) in cases {
        refused(&a, &[&file, "not a regular file"], home);
    }
}

#[test]
fn files_over_their_size_limit_are_refused_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    // A sparse file: 20 MB as far as its size says, nothing on disk.
    let big = dir.path().join("big.srt");
    fs::File::create(&big).unwrap().set_len(20 << 20).unwrap();
    refused(
        &args(&["subtitles", &s(&big)]),
        &[&s(&big), "more than a subtitle file may have"],
        dir.path(),
    );
    let urdf = dir.path().join("big.urdf");
    fs::File::create(&urdf).unwrap().set_len(40 << 20).unwrap();
    refused(
        &args(&["robot", "info", "--urdf", &s(&urdf)]),
        &[&s(&urdf), "more than a URDF may have"],
        dir.path(),
    );
}

#[test]
fn a_huge_line_is_quoted_as_a_short_excerpt() {
    let dir = tempfile::tempdir().unwrap();
    let srt = dir.path().join("long.srt");
    // 10 MB without a newline, with terminal escapes in it.
    let mut text = String::from("1\n00:00:01,000 --> 00:00:02,000\nok\n\n\x1b[31m");
    text.push_str(&"x".repeat(10 << 20));
    fs::write(&srt, text).unwrap();
    let stderr = refused(
        &args(&["subtitles", &s(&srt)]),
        &[
            &s(&srt),
            "line 5",
            "expected a cue number or a timing line",
            "...",
        ],
        dir.path(),
    );
    assert!(
        !stderr.contains('\x1b'),
        "a raw escape reached the terminal: {stderr:?}"
    );
    assert!(stderr.contains("\\u{1b}"), "{stderr}");
}

/// A robot of `links` links in one chain of revolute joints.
fn snake_urdf(links: usize) -> String {
    let mut text = String::from("<robot name=\"snake\">\n");
    for i in 0..links {
        text.push_str(&format!("<link name=\"l{i}\"/>\n"));
    }
    for i in 1..links {
        text.push_str(&format!(
            "<joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/>\
             <axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\n",
            i - 1
        ));
    }
    text.push_str("</robot>\n");
    text
}

#[test]
fn deep_xml_and_huge_robots_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let deep = dir.path().join("deep.urdf");
    let mut text = String::from("<robot name=\"r\"><link name=\"a\">");
    text.push_str(&"<visual>".repeat(30_000));
    text.push_str(&"</visual>".repeat(30_000));
    text.push_str("</link></robot>");
    fs::write(&deep, text).unwrap();
    refused(
        &args(&["robot", "info", "--urdf", &s(&deep)]),
        &[&s(&deep), "nested more than 64 deep"],
        dir.path(),
    );
    // A chain of 5,000 links: IK would build a 5,000-wide Jacobian each iteration.
    let chain = dir.path().join("chain.urdf");
    fs::write(&chain, snake_urdf(5_000)).unwrap();
    refused(
        &args(&["robot", "info", "--urdf", &s(&chain)]),
        &[&s(&chain), "5000 links, more than sous plans for (1000)"],
        dir.path(),
    );
    // 200 links in one chain: under the link limit, over the joints a chain may have.
    let long = dir.path().join("long.urdf");
    fs::write(&long, snake_urdf(200)).unwrap();
    refused(
        &args(&["robot", "info", "--urdf", &s(&long)]),
        &[&s(&long), "link 'l65'", "more than 64 moving joints"],
        dir.path(),
    );
}

#[test]
fn skill_durations_and_demo_sizes_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let skills = dir.path().join("skills");
    common::copy_dir(&root().join("assets/skills"), &skills);
    let path = skills.join("skills.json");
    let text = fs::read_to_string(&path).unwrap();
    fs::write(
        &path,
        text.replacen("\"duration_secs\": 2.0", "\"duration_secs\": 1e9", 1),
    )
    .unwrap();
    let scene = root().join("assets/scenes/kitchen.json");
    refused(
        &args(&[
            "plan",
            "--scene",
            &s(&scene),
            "--steps",
            "take bowl",
            "--skills",
            &s(&skills),
            "--out",
            &s(&dir.path().join("p.json")),
        ]),
        &[
            &s(&path),
            "skills[0].phases[0]",
            "duration_secs must be > 0 and at most 600",
        ],
        dir.path(),
    );
    // A plan sampled so finely that it would have millions of samples.
    let out = dir.path().join("plan.json");
    refused(
        &args(&[
            "plan",
            "--scene",
            &s(&scene),
            "--steps",
            "take bowl",
            "--dt",
            "0.000001",
            "--out",
            &s(&out),
        ]),
        &["steps the robot cannot do: 1. 'take bowl'"],
        dir.path(),
    );
    let plan = fs::read_to_string(&out).unwrap();
    assert!(plan.contains("more than 360000 samples"), "{plan}");
    let demo = dir.path().join("demo.csv");
    let mut text = String::from("t,x\n");
    for i in 0..100_001 {
        text.push_str(&format!("{i},0\n"));
    }
    fs::write(&demo, text).unwrap();
    refused(
        &args(&[
            "dmp",
            "fit",
            "--demo",
            &s(&demo),
            "--weights",
            "4",
            "--out",
            &s(&dir.path().join("d.json")),
        ]),
        &[&s(&demo), "more than 100000 samples"],
        dir.path(),
    );
    // A skill library's demonstration must lie in its folder: one elsewhere is neither read
    // nor quoted.
    let secret = dir.path().join("secret.csv");
    fs::write(&secret, "root:SECRET-HASH\n").unwrap();
    let text = fs::read_to_string(root().join("assets/skills/skills.json")).unwrap();
    fs::write(&path, text.replace("demos/reach.csv", "../secret.csv")).unwrap();
    let stderr = refused(
        &args(&[
            "plan",
            "--scene",
            &s(&scene),
            "--steps",
            "take bowl",
            "--skills",
            &s(&skills),
            "--out",
            &s(&dir.path().join("p.json")),
        ]),
        &[
            &s(&path),
            "demos.reach.file",
            "is not a path inside the skill library's folder",
        ],
        dir.path(),
    );
    assert!(!stderr.contains("SECRET"), "{stderr}");
    let small = dir.path().join("small.csv");
    fs::write(&small, "t,x\n0,0\n0.5,1\n1,0\n").unwrap();
    refused(
        &args(&[
            "dmp",
            "fit",
            "--demo",
            &s(&small),
            "--weights",
            "100000",
            "--out",
            &s(&dir.path().join("d.json")),
        ]),
        &["100000 weights per dimension, more than a DMP may have (500)"],
        dir.path(),
    );
}

#[test]
fn a_model_configuration_is_checked_before_anything_is_allocated() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model");
    common::copy_dir(&root().join("models/default"), &model);
    let config = model.join("config.json");
    let text = fs::read_to_string(&config).unwrap();
    // Far too wide: refused by name.
    fs::write(
        &config,
        text.replace("\"d_att\": 64", "\"d_att\": 100000000"),
    )
    .unwrap();
    let started = Instant::now();
    let err = sous::model::checkpoint::load(&model, &candle_core::Device::Cpu)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains("d_att is 100000000, more than any model sous builds may have"),
        "{err}"
    );
    // Plausible, but not what the weights hold: the first parameter that differs is named,
    // before the rest of the model is built.
    fs::write(&config, text.replace("\"d_att\": 64", "\"d_att\": 128")).unwrap();
    let err = sous::model::checkpoint::load(&model, &candle_core::Device::Cpu)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains("model.safetensors")
            && err.contains("in the weight file, the configuration asks for"),
        "{err}"
    );
    assert!(started.elapsed() < Duration::from_secs(20));
    // Unchanged, it loads.
    fs::write(&config, &text).unwrap();
    sous::model::checkpoint::load(&model, &candle_core::Device::Cpu).unwrap();
}

/// A lesson folder holding a copy of the cereal lesson's subtitles, with `lesson.json`.
fn lesson_with_subtitles(dir: &Path, subtitles: &str) -> PathBuf {
    let lesson = dir.join("lesson");
    fs::create_dir_all(&lesson).unwrap();
    fs::copy(
        root().join("assets/lessons/cereal/subtitles.srt"),
        lesson.join("subtitles.srt"),
    )
    .unwrap();
    let json = serde_json::json!({
        "format": "sous.lesson/1",
        "subtitles": subtitles,
        "segments": [{"start_secs": 0.0, "end_secs": 2.0, "steps": [{"step": "take bowl"}]}],
    });
    fs::write(lesson.join("lesson.json"), json.to_string()).unwrap();
    lesson
}

#[test]
fn a_lesson_cannot_get_a_file_outside_its_folder_read() {
    let dir = tempfile::tempdir().unwrap();
    let secret = dir.path().join("secret.txt");
    fs::write(&secret, "root:SECRET-HASH:19000:0:99999:7:::\n").unwrap();
    let cases = [
        ("absolute", s(&secret)),
        ("climbing", "../secret.txt".to_string()),
    ];
    for (name, subtitles) in cases {
        let case = dir.path().join(name);
        let lesson = lesson_with_subtitles(&case, &subtitles);
        if name == "climbing" {
            fs::copy(&secret, case.join("secret.txt")).unwrap();
        }
        let stderr = refused(
            &args(&["lesson", "info", &s(&lesson)]),
            &[
                "names a file outside its folder",
                "subtitles",
                "secret.txt",
                "--allow-outside",
            ],
            dir.path(),
        );
        assert!(
            !stderr.contains("SECRET"),
            "{name}: the file's content leaked: {stderr}"
        );
        // The user's explicit choice: then it is read (and is no subtitle file).
        let out = sous()
            .args(["lesson", "info", &s(&lesson), "--allow-outside"])
            .env("XDG_CONFIG_HOME", dir.path().join("config"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(
            stderr.contains("expected a cue number or a timing line"),
            "{stderr}"
        );
    }
    // A symbolic link inside the folder that points out of it counts as outside.
    #[cfg(unix)]
    {
        let case = dir.path().join("linked");
        let lesson = lesson_with_subtitles(&case, "link.srt");
        std::os::unix::fs::symlink(&secret, lesson.join("link.srt")).unwrap();
        let stderr = refused(
            &args(&["lesson", "info", &s(&lesson)]),
            &["names a file outside its folder", "secret.txt"],
            dir.path(),
        );
        assert!(!stderr.contains("SECRET"), "{stderr}");
    }
    // Files inside the folder, and sous's own scenes, need no permission.
    let case = dir.path().join("inside");
    let lesson = lesson_with_subtitles(&case, "subtitles.srt");
    sous()
        .args(["lesson", "info", &s(&lesson)])
        .env("XDG_CONFIG_HOME", dir.path().join("config"))
        .assert()
        .success();
    sous()
        .args(["lesson", "info", &s(&root().join("assets/lessons/cereal"))])
        .env("XDG_CONFIG_HOME", dir.path().join("config"))
        .assert()
        .success();
}

#[test]
fn files_named_when_a_lesson_is_made_are_allowed_for_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("config");
    let subs = dir.path().join("elsewhere/cues.srt");
    fs::create_dir_all(subs.parent().unwrap()).unwrap();
    fs::copy(root().join("assets/lessons/cereal/subtitles.srt"), &subs).unwrap();
    let out = dir.path().join("made");
    sous()
        .args([
            "lesson",
            "import",
            &s(&subs),
            "--format",
            "cues",
            "--out",
            &s(&out),
        ])
        .env("XDG_CONFIG_HOME", &config)
        .assert()
        .success();
    // The same user opens it: allowed, as the file was named on the command line.
    sous()
        .args(["lesson", "info", &s(&out)])
        .env("XDG_CONFIG_HOME", &config)
        .assert()
        .success();
    // Someone else (other settings) who is handed the lesson is asked first.
    refused(
        &args(&["lesson", "info", &s(&out)]),
        &["names a file outside its folder", "cues.srt"],
        &dir.path().join("other"),
    );
}

#[test]
fn saves_keep_an_atomic_backup_clean_up_leftovers_and_write_through_links() {
    use sous::lesson::LoadedLesson;
    let dir = tempfile::tempdir().unwrap();
    let lesson = lesson_with_subtitles(dir.path(), "subtitles.srt");
    let file = lesson.join("lesson.json");
    let original = fs::read_to_string(&file).unwrap();
    // What a killed save leaves: a temporary file that nobody holds.
    let stale = lesson.join(".lesson.json.AbC123.tmp");
    fs::write(&stale, "half a lesson").unwrap();
    // One that a running save holds locked is not touched.
    let busy = lesson.join(".lesson.json.XyZ789.tmp");
    let held = fs::File::create(&busy).unwrap();
    held.lock().unwrap();
    let loaded = LoadedLesson::load_with_settings(&lesson, None).unwrap();
    assert!(!stale.exists(), "a leftover survived opening the lesson");
    assert!(busy.exists(), "a running save's file was removed");
    fs::write(&stale, "half a lesson").unwrap();
    let mut edited = loaded.clone();
    edited.lesson.metadata.title = Some("edited".into());
    edited.save().unwrap();
    assert!(!stale.exists(), "a leftover survived the save");
    assert!(busy.exists());
    drop(held);
    let bak = lesson.join("lesson.json.bak");
    assert_eq!(fs::read_to_string(&bak).unwrap(), original);
    assert!(fs::read_to_string(&file).unwrap().contains("edited"));
    let names: Vec<String> = fs::read_dir(&lesson)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert_eq!(names, vec![".lesson.json.XyZ789.tmp".to_string()]);
    // Saving through a symbolic link writes the file it names; the link stays a link.
    #[cfg(unix)]
    {
        let elsewhere = dir.path().join("linked");
        fs::create_dir_all(&elsewhere).unwrap();
        let link = elsewhere.join("lesson.json");
        std::os::unix::fs::symlink(&file, &link).unwrap();
        let mut through = LoadedLesson::load_with_settings(&link, None)
            .unwrap()
            .lesson;
        through.metadata.title = Some("through the link".into());
        LoadedLesson::new(link.clone(), through).save().unwrap();
        assert!(
            fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert!(
            fs::read_to_string(&file)
                .unwrap()
                .contains("through the link")
        );
        assert!(!elsewhere.join("lesson.json.bak").exists());
        assert!(fs::read_to_string(&bak).unwrap().contains("edited"));
    }
}

#[test]
fn playlists_named_as_videos_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let secret = dir.path().join("secret.txt");
    fs::write(&secret, "SECRET").unwrap();
    for (name, text, kind) in [
        (
            "list.m3u8",
            format!("#EXTM3U\n#EXTINF:1.0,\n{}\n", secret.display()),
            "an HLS or M3U playlist",
        ),
        (
            "list.mp4",
            format!("ffconcat version 1.0\nfile '{}'\n", secret.display()),
            "an FFmpeg concat list",
        ),
    ] {
        let path = dir.path().join(name);
        fs::write(&path, text).unwrap();
        let stderr = refused(
            &args(&["media", "probe", &s(&path)]),
            &[
                &s(&path),
                kind,
                "sous reads only plain video and audio files",
            ],
            dir.path(),
        );
        assert!(!stderr.contains("SECRET"), "{stderr}");
    }
}

#[test]
fn a_scene_names_its_robot_inside_its_own_trees() {
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("elsewhere/arm.urdf");
    fs::create_dir_all(robot.parent().unwrap()).unwrap();
    fs::copy(root().join("assets/robots/sous_arm.urdf"), &robot).unwrap();
    let scene = dir.path().join("mine/kitchen.json");
    fs::create_dir_all(scene.parent().unwrap()).unwrap();
    let text = fs::read_to_string(root().join("assets/scenes/kitchen.json")).unwrap();
    fs::write(&scene, text.replace("../robots/sous_arm.urdf", &s(&robot))).unwrap();
    refused(
        &args(&["scene", "info", &s(&scene)]),
        &[&s(&scene), "robot.urdf", "lies outside the scene's folder"],
        dir.path(),
    );
    sous()
        .args(["scene", "info", &s(&scene), "--allow-outside"])
        .env("XDG_CONFIG_HOME", dir.path().join("config"))
        .assert()
        .success();
    // Beside the scene, it needs no permission.
    fs::copy(&robot, dir.path().join("mine/arm.urdf")).unwrap();
    fs::write(&scene, text.replace("../robots/sous_arm.urdf", "arm.urdf")).unwrap();
    sous()
        .args(["scene", "info", &s(&scene)])
        .env("XDG_CONFIG_HOME", dir.path().join("config"))
        .assert()
        .success();
}

#[test]
fn a_project_lends_its_media_folders_never_itself() {
    let dir = tempfile::tempdir().unwrap();
    let project = dir.path().join("downloads");
    fs::create_dir_all(project.join("videos")).unwrap();
    fs::copy(
        root().join("assets/lessons/cereal/subtitles.srt"),
        project.join("videos/cues.srt"),
    )
    .unwrap();
    fs::write(project.join("private.srt"), "SECRET").unwrap();
    for (subtitles, ok) in [
        ("../../videos/cues.srt", true),
        ("../../private.srt", false),
    ] {
        let lesson = project.join("lessons/l");
        fs::create_dir_all(&lesson).unwrap();
        let json = serde_json::json!({
            "format": "sous.lesson/1",
            "subtitles": subtitles,
            "segments": [{"start_secs": 0.0, "end_secs": 2.0, "steps": [{"step": "take bowl"}]}],
        });
        fs::write(lesson.join("lesson.json"), json.to_string()).unwrap();
        if ok {
            sous()
                .args(["lesson", "info", &s(&lesson)])
                .env("XDG_CONFIG_HOME", dir.path().join("config"))
                .assert()
                .success();
        } else {
            let stderr = refused(
                &args(&["lesson", "info", &s(&lesson)]),
                &["names a file outside its folder", "private.srt"],
                dir.path(),
            );
            assert!(!stderr.contains("SECRET"), "{stderr}");
        }
    }
}

#[cfg(unix)]
#[test]
fn an_autosave_that_is_a_link_or_names_other_files_is_not_offered() {
    use sous::lesson::LoadedLesson;
    use sous::session::document::{autosave_path, pending_autosave};
    let dir = tempfile::tempdir().unwrap();
    let lesson = lesson_with_subtitles(dir.path(), "subtitles.srt");
    let loaded = LoadedLesson::load_with_settings(&lesson, None).unwrap();
    let autosave = autosave_path(&loaded.path);
    // A link planted where the autosave goes: not read.
    let secret = dir.path().join("secret.json");
    fs::write(&secret, "{}").unwrap();
    std::os::unix::fs::symlink(&secret, &autosave).unwrap();
    let err = pending_autosave(&loaded, None)
        .unwrap()
        .unwrap_err()
        .to_string();
    assert!(err.contains("symbolic link"), "{err}");
    fs::remove_file(&autosave).unwrap();
    // An autosave that names a file outside the lesson's folder: not offered.
    let mut other = loaded.lesson.clone();
    other.subtitles = Some(s(&secret));
    fs::write(&autosave, other.to_json().unwrap()).unwrap();
    let err = pending_autosave(&loaded, None)
        .unwrap()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("outside its folder") && err.contains("secret.json"),
        "{err}"
    );
    // An ordinary one is.
    let mut edited = loaded.lesson.clone();
    edited.metadata.title = Some("edited".into());
    fs::write(&autosave, edited.to_json().unwrap()).unwrap();
    let offered = pending_autosave(&loaded, None).unwrap().unwrap();
    assert_eq!(offered.lesson.metadata.title.as_deref(), Some("edited"));
}

// ---- The campaign of 2026-12-24: each class of its findings as a case, every child's peak
// memory measured (an address-space cap would also kill wgpu's and mimalloc's reservations,
// which are not memory in use).

/// How a child run ended.
#[cfg(unix)]
struct Measured {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    secs: f64,
    /// Peak resident memory, MB.
    peak_mb: f64,
}

/// Runs sous with `args` (in `dir`, with its own settings), waits for it with `wait4` to
/// read its peak resident memory, and kills it after `limit` seconds.
#[cfg(unix)]
fn measured(args: &[String], dir: &Path, limit: f64) -> Measured {
    use std::os::unix::process::ExitStatusExt;
    let out = tempfile::tempdir().unwrap();
    let (o, e) = (out.path().join("out"), out.path().join("err"));
    let started = Instant::now();
    // Waited for below with wait4, which gives its rusage (Child::wait does not).
    #[allow(clippy::zombie_processes)]
    let child = std::process::Command::new(assert_cmd::cargo::cargo_bin("sous"))
        .args(args)
        .current_dir(root())
        .env("XDG_CONFIG_HOME", dir.join("config"))
        .env("XDG_DATA_HOME", dir.join("data"))
        .env("SOUS_TEXT_ENCODER", common::text_encoder())
        .stdin(std::process::Stdio::null())
        .stdout(fs::File::create(&o).unwrap())
        .stderr(fs::File::create(&e).unwrap())
        .spawn()
        .unwrap();
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: rusage is plain data that wait4 fills in.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: waiting for our own child, with valid pointers.
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        if r == pid {
            break;
        }
        assert!(r == 0, "wait4 failed");
        if started.elapsed().as_secs_f64() > limit {
            // SAFETY: a signal to our own child.
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = std::process::ExitStatus::from_raw(status);
    Measured {
        code: status.code(),
        stdout: fs::read_to_string(&o).unwrap_or_default(),
        stderr: fs::read_to_string(&e).unwrap_or_default(),
        secs: started.elapsed().as_secs_f64(),
        // Linux gives kilobytes.
        peak_mb: usage.ru_maxrss as f64 / 1024.0,
    }
}

/// Runs `args`: it must end (exit 0 or 1, never a signal or a panic) within the time a
/// loaded debug build needs, under 1 GB of memory, with a short stderr holding `expect`.
#[cfg(unix)]
#[track_caller]
fn bounded(args: &[String], expect: &[&str], dir: &Path) -> Measured {
    let m = measured(args, dir, 120.0);
    let what = format!("{args:.200?}");
    assert!(
        matches!(m.code, Some(0 | 1)),
        "{what}: ended with {:?} after {:.1} s, {:.0} MB:\n{}",
        m.code,
        m.secs,
        m.peak_mb,
        m.stderr
    );
    assert!(!m.stderr.contains("panicked"), "{what}: {}", m.stderr);
    assert!(
        m.stderr.len() < 4_000,
        "{what}: {} bytes of stderr",
        m.stderr.len()
    );
    assert!(
        m.peak_mb < 1024.0,
        "{what}: {:.0} MB at its peak",
        m.peak_mb
    );
    // Release builds take well under 10 s (docs/limits.md); a debug build on a loaded CI
    // machine is allowed more.
    assert!(m.secs < 60.0, "{what}: {:.1} s", m.secs);
    for e in expect {
        assert!(
            m.stderr.contains(e),
            "{what}: stderr lacks {e:?}:\n{}",
            m.stderr
        );
    }
    m
}

/// The cereal task planned in the bundled kitchen, written to `dir/plan.json`.
fn cereal_plan(dir: &Path) -> PathBuf {
    let plan = dir.join("plan.json");
    sous()
        .args([
            "plan",
            "--scene",
            "assets/scenes/kitchen.json",
            "--task",
            "cereal",
        ])
        .arg("--out")
        .arg(&plan)
        .current_dir(root())
        .assert()
        .success();
    plan
}

/// A one-dimensional demonstration of 101 samples (`t,x`), `dir/demo.csv`.
fn demo_csv(dir: &Path) -> PathBuf {
    let demo = dir.join("demo.csv");
    let rows: String = (0..=100)
        .map(|i| format!("{},{}\n", i as f64 / 100.0, (i * i) as f64 / 10_000.0))
        .collect();
    fs::write(&demo, format!("t,x\n{rows}")).unwrap();
    demo
}

/// A DMP of 10 weights fitted to `demo`, `dir/dmp.json`.
fn fitted_dmp(dir: &Path, demo: &Path) -> PathBuf {
    let dmp = dir.join("dmp.json");
    sous()
        .args(["dmp", "fit", "--weights", "10", "--demo"])
        .arg(demo)
        .arg("--out")
        .arg(&dmp)
        .assert()
        .success();
    dmp
}

/// A lesson folder with `lesson.json` made of `json`.
fn lesson_dir(dir: &Path, name: &str, json: serde_json::Value) -> PathBuf {
    let lesson = dir.join(name);
    fs::create_dir_all(&lesson).unwrap();
    fs::write(lesson.join("lesson.json"), json.to_string()).unwrap();
    lesson
}

fn one_segment(extra: serde_json::Value) -> serde_json::Value {
    let mut segment =
        serde_json::json!({"start_secs": 0.0, "end_secs": 10.0, "steps": [{"step": "put bowl"}]});
    for (k, v) in extra.as_object().unwrap() {
        segment[k] = v.clone();
    }
    serde_json::json!({"format": "sous.lesson/1", "segments": [segment]})
}

/// The cereal video with its `mvhd` duration rewritten to 2^32 - 1 s (timescale 1).
fn video_claiming_136_years(path: &Path) {
    let mut bytes = fs::read(root().join("assets/lessons/cereal/cereal.mp4")).unwrap();
    let at = bytes.windows(4).position(|w| w == b"mvhd").unwrap();
    bytes[at + 16..at + 20].copy_from_slice(&1u32.to_be_bytes());
    bytes[at + 20..at + 24].copy_from_slice(&u32::MAX.to_be_bytes());
    fs::write(path, bytes).unwrap();
}

#[cfg(unix)]
#[test]
fn lessons_within_the_limits_end_with_a_message_not_out_of_memory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // One 15 MB cue (the subtitle file is within its size limit).
    let big = lesson_dir(
        d,
        "big-cue",
        serde_json::json!({"format": "sous.lesson/1", "subtitles": "subtitles.srt",
            "segments": [{"start_secs": 0.0, "end_secs": 10.0}]}),
    );
    fs::write(
        big.join("subtitles.srt"),
        format!(
            "1\n00:00:00,000 --> 00:00:10,000\n{}\n",
            "pour milk ".repeat(1_500_000)
        ),
    )
    .unwrap();
    bounded(
        &args(&["generate", "--lesson", &s(&big), "--no-task-knowledge"]),
        &[
            "subtitles.srt",
            "line 3",
            "more than a cue may have (16384)",
        ],
        d,
    );
    bounded(
        &args(&[
            "screenshot",
            &s(&big),
            "--size",
            "800x500",
            "--out",
            &s(&d.join("a.png")),
        ]),
        &[],
        d,
    );
    // The same through a segment's own subtitle, and a 10 MB caption (once a panic in wgpu).
    for (name, field, chars) in [
        ("subtitle", "subtitle", 15_000_000),
        ("caption", "caption", 10_000_000),
    ] {
        let lesson = lesson_dir(
            d,
            name,
            one_segment(serde_json::json!({ field: "a".repeat(chars) })),
        );
        bounded(
            &args(&["lesson", "info", &s(&lesson)]),
            &[
                &format!("segments[0].{field}"),
                "more than a lesson's text may have",
            ],
            d,
        );
        let m = bounded(
            &args(&["screenshot", &s(&lesson), "--out", &s(&d.join("b.png"))]),
            &["more than a lesson's text may have"],
            d,
        );
        assert_eq!(m.code, Some(1));
    }
    // Segment times of a billion seconds, and of 1e300.
    for (name, start, end) in [("late", 0.0, 1e9), ("later", 1e299, 1e300)] {
        let lesson = lesson_dir(
            d,
            name,
            serde_json::json!({"format": "sous.lesson/1",
                "segments": [{"start_secs": start, "end_secs": end, "steps": [{"step": "put bowl"}]}]}),
        );
        let m = bounded(
            &args(&["lesson", "info", &s(&lesson)]),
            &["later than a lesson's times may be"],
            d,
        );
        assert_eq!(m.code, Some(1));
        bounded(
            &args(&["screenshot", &s(&lesson), "--out", &s(&d.join("c.png"))]),
            &["later than a lesson's times may be"],
            d,
        );
    }
    // An MP4 whose header says it lasts 2^32 - 1 s, alone and as a lesson's video.
    let video = d.join("forever.mp4");
    video_claiming_136_years(&video);
    let out = d.join("features");
    bounded(
        &args(&[
            "features",
            "extract",
            "--video",
            &s(&video),
            "--out",
            &s(&out),
        ]),
        &["forever.mp4", "a damaged header"],
        d,
    );
    assert!(!out.exists(), "a failed extraction left its folder");
    let lesson = lesson_dir(
        d,
        "forever",
        serde_json::json!({"format": "sous.lesson/1", "video": "forever.mp4",
            "segments": [{"start_secs": 0.0, "end_secs": 10.0}]}),
    );
    fs::copy(&video, lesson.join("forever.mp4")).unwrap();
    bounded(
        &args(&["generate", "--lesson", &s(&lesson), "--no-task-knowledge"]),
        &["a damaged header"],
        d,
    );
    bounded(
        &args(&["screenshot", &s(&lesson), "--out", &s(&d.join("d.png"))]),
        &[],
        d,
    );
    // A billion particles: refused before anything is reserved for them.
    let scenes = d.join("project/scenes");
    fs::create_dir_all(&scenes).unwrap();
    let mut scene: serde_json::Value = serde_json::from_str(
        &fs::read_to_string(root().join("assets/scenes/kitchen.json")).unwrap(),
    )
    .unwrap();
    for o in scene["objects"].as_array_mut().unwrap() {
        if o.get("contents").is_some() {
            o["contents"]["particles"] = serde_json::json!(1_000_000_000u32);
        }
    }
    scene["robot"]["urdf"] = serde_json::json!(s(&root().join("assets/robots/sous_arm.urdf")));
    let crowded = scenes.join("crowded.json");
    fs::write(&crowded, scene.to_string()).unwrap();
    let plan = cereal_plan(d);
    bounded(
        &args(&[
            "simulate",
            "--scene",
            &s(&crowded),
            "--plan",
            &s(&plan),
            "--allow-outside",
        ]),
        &["1000000000 particles, more than the simulator takes in one container (20000)"],
        d,
    );
    bounded(
        &args(&[
            "simulate",
            "--scene",
            "assets/scenes/kitchen.json",
            "--plan",
            &s(&plan),
            "--particles",
            "1000000000",
        ]),
        &["--particles 1000000000: the simulator takes at most 20000"],
        d,
    );
    // Within that bound, more than the container holds: refused from its capacity.
    bounded(
        &args(&[
            "simulate",
            "--scene",
            "assets/scenes/kitchen.json",
            "--plan",
            &s(&plan),
            "--particles",
            "20000",
        ]),
        &["cannot hold 20000 particles"],
        d,
    );
    // A 100 MB EPIC-KITCHENS CSV (sparse: its size alone is refused) and a lesson of 12 MB of
    // numbers in its metadata (parsed, within the memory bound).
    let csv = d.join("EPIC_100_train.csv");
    fs::File::create(&csv).unwrap().set_len(100 << 20).unwrap();
    bounded(
        &args(&[
            "data",
            "epic",
            "--csv",
            &s(&csv),
            "--jsonl",
            &s(&d.join("clips.jsonl")),
        ]),
        &[
            "EPIC_100_train.csv",
            "more than an annotation file may have",
        ],
        d,
    );
    let numbers: Vec<u32> = (0..1_500_000).collect();
    let lesson = lesson_dir(
        d,
        "numbers",
        serde_json::json!({"format": "sous.lesson/1", "metadata": {"numbers": numbers},
            "segments": [{"start_secs": 0, "end_secs": 1}]}),
    );
    let m = bounded(&args(&["lesson", "info", &s(&lesson)]), &[], d);
    assert_eq!(m.code, Some(0), "{}", m.stderr);
    // A caption file with one 4 MB line.
    let captions = d.join("captions.txt");
    fs::write(&captions, format!("{}\n", "the ".repeat(1_000_000))).unwrap();
    bounded(
        &args(&[
            "metrics",
            "--captions",
            "--hyp",
            &s(&captions),
            "--ref",
            &s(&captions),
        ]),
        &["captions.txt", "line 1", "more than a line may have"],
        d,
    );
    // A window larger than any texture.
    bounded(
        &args(&[
            "screenshot",
            "assets/lessons/cereal",
            "--size",
            "100000x100000",
            "--out",
            &s(&d.join("e.png")),
        ]),
        &["at most 8192 pixels"],
        d,
    );
}

#[cfg(unix)]
#[test]
fn links_out_of_a_library_or_lesson_folder_get_nothing_read_or_quoted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let secret = d.join("credentials");
    fs::write(&secret, "https://user:TOKEN-1234567890@example.com\n").unwrap();
    // A demonstration that is a link to a file outside the skill library, and a demos/
    // folder that is a link.
    for case in ["file", "folder"] {
        let skills = d.join(format!("skills-{case}"));
        common::copy_dir(&root().join("assets/skills"), &skills);
        if case == "file" {
            fs::remove_file(skills.join("demos/reach.csv")).unwrap();
            std::os::unix::fs::symlink(&secret, skills.join("demos/reach.csv")).unwrap();
        } else {
            let outside = d.join("outside-demos");
            fs::rename(skills.join("demos"), &outside).unwrap();
            fs::remove_file(outside.join("reach.csv")).unwrap();
            fs::copy(&secret, outside.join("reach.csv")).unwrap();
            std::os::unix::fs::symlink(&outside, skills.join("demos")).unwrap();
        }
        let m = bounded(
            &args(&[
                "plan",
                "--scene",
                "assets/scenes/kitchen.json",
                "--skills",
                &s(&skills),
                "--task",
                "cereal",
                "--out",
                &s(&d.join("p.json")),
            ]),
            &["reach.csv", "outside the skill library's folder"],
            d,
        );
        assert_eq!(m.code, Some(1));
        assert!(!m.stderr.contains("TOKEN"), "{case}: {}", m.stderr);
    }
    // A lesson folder whose lesson.json is a link to a JSON file elsewhere: its values are
    // not quoted.
    let other = d.join("other.json");
    fs::write(
        &other,
        r#"{"format": "sous.lesson/1", "segments": "TOKEN-1234567890"}"#,
    )
    .unwrap();
    let lesson = d.join("linked-lesson");
    fs::create_dir_all(&lesson).unwrap();
    std::os::unix::fs::symlink(&other, lesson.join("lesson.json")).unwrap();
    let m = bounded(
        &args(&["lesson", "info", &s(&lesson)]),
        &["lesson.json", "outside the lesson's folder"],
        d,
    );
    assert_eq!(m.code, Some(1));
    assert!(!m.stderr.contains("TOKEN"), "{}", m.stderr);
    // A mesh named by an absolute path outside the robot's folder is not opened.
    let robot = d.join("robot");
    fs::create_dir_all(&robot).unwrap();
    let urdf = fs::read_to_string(root().join("assets/robots/sous_arm.urdf")).unwrap();
    let with_mesh = urdf.replacen(
        "<geometry>",
        &format!(
            "<geometry><mesh filename=\"{}\"/></geometry><geometry>",
            s(&secret)
        ),
        1,
    );
    // Only the first visual gets the mesh; the rest of the robot is as it was.
    let with_mesh = with_mesh.replacen(
        "</geometry><geometry>",
        "</geometry></visual><visual><geometry>",
        1,
    );
    fs::write(robot.join("arm.urdf"), with_mesh).unwrap();
    let m = measured(
        &args(&["robot", "info", "--urdf", &s(&robot.join("arm.urdf"))]),
        d,
        60.0,
    );
    assert_eq!(m.code, Some(0), "{}", m.stderr);
    assert!(
        m.stderr
            .contains("lies outside the robot's folder and is not read"),
        "{}",
        m.stderr
    );
    assert!(
        !m.stderr.contains("TOKEN") && !m.stdout.contains("TOKEN"),
        "{}",
        m.stderr
    );
}

/// A character device like /dev/null (1, 3) at `path`, made inside a temporary folder;
/// `false` where the container does not allow it (not root, or no CAP_MKNOD).
#[cfg(unix)]
fn mknod_null(path: &Path) -> bool {
    std::process::Command::new("mknod")
        .arg(path)
        .args(["c", "1", "3"])
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[cfg(unix)]
#[test]
fn writers_never_replace_a_pipe_or_a_device() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fifo = d.join("fifo");
    mkfifo(&fifo);
    let device = d.join("null");
    let have_device = mknod_null(&device);
    if !have_device {
        eprintln!("skipped the device cases: mknod is not allowed here");
    }
    let plan = cereal_plan(d);
    let demo = demo_csv(d);
    let dmp = fitted_dmp(d, &demo);
    // A link to a FIFO, as /dev/stdout is a link to the process's output.
    let stdout_like = d.join("stdout");
    std::os::unix::fs::symlink(&fifo, &stdout_like).unwrap();
    let mut targets = vec![fifo.clone(), stdout_like.clone()];
    if have_device {
        targets.push(device.clone());
    }
    for target in &targets {
        let t = s(target);
        let writers: Vec<Vec<String>> = vec![
            args(&[
                "subtitles",
                "assets/lessons/cereal/subtitles.srt",
                "--to",
                "vtt",
                "--out",
                &t,
            ]),
            args(&["lesson", "export", "assets/lessons/cereal", "--out", &t]),
            args(&[
                "plan",
                "--scene",
                "assets/scenes/kitchen.json",
                "--task",
                "cereal",
                "--out",
                &t,
            ]),
            args(&[
                "render",
                "--scene",
                "assets/scenes/kitchen.json",
                "--size",
                "64x64",
                "--out",
                &t,
            ]),
            args(&[
                "render",
                "--scene",
                "assets/scenes/kitchen.json",
                "--plan",
                &s(&plan),
                "--size",
                "64x64",
                "--fps",
                "5",
                "--to",
                "0.4",
                "--video",
                &t,
            ]),
            args(&[
                "media",
                "frame",
                "assets/lessons/cereal/cereal.mp4",
                "--at",
                "1",
                "--out",
                &t,
            ]),
            args(&["dmp", "rollout", "--dmp", &s(&dmp), "--out", &t]),
        ];
        for w in writers {
            let m = bounded(&w, &["not a regular file"], d);
            assert_eq!(m.code, Some(1), "{w:?}");
            let kind = fs::symlink_metadata(target).unwrap().file_type();
            assert!(
                kind.is_fifo() || kind.is_char_device() || kind.is_symlink(),
                "{w:?} replaced {t} with a regular file"
            );
        }
    }
}

#[cfg(unix)]
#[test]
fn work_that_no_input_can_finish_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let steps = vec!["put bowl"; 1000].join(", ");
    bounded(
        &args(&[
            "plan",
            "--scene",
            "assets/scenes/kitchen.json",
            "--steps",
            &steps,
            "--out",
            &s(&d.join("x.json")),
        ]),
        &["1000 steps, more than one plan may hold (500"],
        d,
    );
    // A lesson of 10,000 segments, and one of 1,000 steps in a segment.
    let project = d.join("project");
    common::copy_dir(&root().join("assets/scenes"), &project.join("scenes"));
    common::copy_dir(&root().join("assets/robots"), &project.join("robots"));
    let many: Vec<serde_json::Value> = (0..10_000)
        .map(|i| serde_json::json!({"start_secs": i, "end_secs": i + 1, "steps": [{"step": "put bowl"}]}))
        .collect();
    let lesson = lesson_dir(
        &project.join("lessons"),
        "many",
        serde_json::json!({"format": "sous.lesson/1", "scene": "../../scenes/kitchen.json", "segments": many}),
    );
    bounded(
        &args(&[
            "plan",
            "--lesson",
            &s(&lesson),
            "--out",
            &s(&d.join("y.json")),
        ]),
        &["10000 segments, more than a lesson may have"],
        d,
    );
    bounded(
        &args(&[
            "screenshot",
            &s(&lesson),
            "--segment",
            "5000",
            "--out",
            &s(&d.join("y.png")),
        ]),
        &["more than a lesson may have"],
        d,
    );
    let steps: Vec<serde_json::Value> = (0..1000)
        .map(|_| serde_json::json!({"step": "put bowl"}))
        .collect();
    let lesson = lesson_dir(
        &project.join("lessons"),
        "long",
        serde_json::json!({"format": "sous.lesson/1", "scene": "../../scenes/kitchen.json",
            "segments": [{"start_secs": 0, "end_secs": 60, "steps": steps}]}),
    );
    bounded(
        &args(&["screenshot", &s(&lesson), "--out", &s(&d.join("z.png"))]),
        &["1000 steps, more than a segment may have"],
        d,
    );
    // A NaN regularisation (the solver never settled), and a clip to 1e9 s.
    let demo = demo_csv(d);
    bounded(
        &args(&[
            "dmp",
            "fit",
            "--demo",
            &s(&demo),
            "--weights",
            "10",
            "--regularization",
            "NaN",
            "--out",
            &s(&d.join("o.json")),
        ]),
        &["regularization must be a finite number"],
        d,
    );
    let plan = cereal_plan(d);
    bounded(
        &args(&[
            "render",
            "--scene",
            "assets/scenes/kitchen.json",
            "--plan",
            &s(&plan),
            "--size",
            "64x64",
            "--fps",
            "240",
            "--to",
            "1e9",
            "--video",
            &s(&d.join("v.mp4")),
        ]),
        &["a clip may go on at most 60 s past its end"],
        d,
    );
}

#[cfg(unix)]
#[test]
fn two_writers_of_one_lesson_keep_the_lesson_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lesson = d.join("cereal");
    common::copy_dir(&root().join("assets/lessons/cereal"), &lesson);
    // Without its scene (outside this copy's folder); generating needs only the media.
    let file = lesson.join("lesson.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&file).unwrap()).unwrap();
    json.as_object_mut().unwrap().remove("scene");
    let original = serde_json::to_string_pretty(&json).unwrap();
    for round in 0..3 {
        fs::write(&file, &original).unwrap();
        for entry in fs::read_dir(&lesson).unwrap() {
            let name = entry.unwrap().file_name().to_string_lossy().into_owned();
            if name.ends_with(".bak") || name.contains(".conflict-") {
                fs::remove_file(lesson.join(name)).unwrap();
            }
        }
        let runs: Vec<_> = [
            args(&[
                "generate",
                "--lesson",
                &s(&lesson),
                "--overwrite",
                "--no-task-knowledge",
                "-q",
            ]),
            args(&[
                "generate",
                "--lesson",
                &s(&lesson),
                "--overwrite",
                "--beam",
                "4",
                "-q",
            ]),
        ]
        .into_iter()
        .map(|a| {
            let d = d.to_path_buf();
            std::thread::spawn(move || measured(&a, &d, 300.0))
        })
        .collect();
        for run in runs {
            let m = run.join().unwrap();
            assert_eq!(m.code, Some(0), "round {round}: {}", m.stderr);
        }
        // The lesson as it was is in one of the files beside it, whichever save came first.
        let kept: Vec<String> = fs::read_dir(&lesson)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| fs::read_to_string(p).is_ok_and(|t| t == original))
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert!(
            !kept.is_empty(),
            "round {round}: the original lesson is in no file"
        );
        sous::lesson::LoadedLesson::load_with_settings(&lesson, None).unwrap();
    }
}

#[cfg(unix)]
#[test]
fn renders_and_failed_outputs_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let plan = cereal_plan(d);
    // What a killed render left: its part file, which nobody holds any more.
    let video = d.join("out.mp4");
    let stale = d.join(".out.mp4.AbC123.part");
    fs::write(&stale, b"half a video").unwrap();
    let render = args(&[
        "render",
        "--scene",
        "assets/scenes/kitchen.json",
        "--plan",
        &s(&plan),
        "--size",
        "64x64",
        "--fps",
        "5",
        "--to",
        "0.4",
        "--video",
        &s(&video),
    ]);
    let m = bounded(&render, &[], d);
    assert_eq!(m.code, Some(0), "{}", m.stderr);
    assert!(video.is_file());
    assert!(
        !stale.exists(),
        "a killed render's part file survived the next render"
    );
    // A full disk is reported as soon as ffmpeg cannot write, not after every frame: a
    // small tmpfs, where this machine lets root mount one.
    let tiny = d.join("tiny");
    fs::create_dir(&tiny).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=8k", "tmpfs"])
        .arg(&tiny)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if mounted {
        let full = args(&[
            "render",
            "--scene",
            "assets/scenes/kitchen.json",
            "--plan",
            &s(&plan),
            "--size",
            "320x180",
            "--fps",
            "30",
            "--to",
            "3",
            "--video",
            &s(&tiny.join("v.mp4")),
        ]);
        let m = measured(&full, d, 300.0);
        let left: Vec<_> = fs::read_dir(&tiny)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        let _ = std::process::Command::new("umount").arg(&tiny).status();
        assert_eq!(m.code, Some(1), "{}", m.stderr);
        assert!(m.stderr.contains("No space left on device"), "{}", m.stderr);
        assert!(left.is_empty(), "a failed render left {left:?}");
    } else {
        eprintln!("skipped the full-disk case: mounting a tmpfs is not allowed here");
    }
}

#[cfg(unix)]
#[test]
fn what_files_say_is_printed_escaped_and_quoted_short() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Terminal escapes in a title, a subtitle and a cue are printed escaped.
    let lesson = lesson_dir(
        d,
        "escapes",
        serde_json::json!({"format": "sous.lesson/1", "subtitles": "s.srt",
            "metadata": {"title": "Cereal\u{1b}]0;owned\u{7}\u{1b}[2J"},
            "segments": [{"start_secs": 0, "end_secs": 2, "subtitle": "take\u{9b}31m the bowl\r"}]}),
    );
    fs::write(
        lesson.join("s.srt"),
        "1\n00:00:00,000 --> 00:00:02,000\nhi\u{1b}[31m there\n",
    )
    .unwrap();
    let m = bounded(&args(&["lesson", "info", &s(&lesson)]), &[], d);
    assert_eq!(m.code, Some(0), "{}", m.stderr);
    assert!(
        !m.stdout.contains('\u{1b}') && !m.stdout.contains('\u{9b}') && !m.stdout.contains('\r')
    );
    assert!(m.stdout.contains("\\u{1b}[2J"), "{}", m.stdout);
    let m = bounded(&args(&["subtitles", &s(&lesson.join("s.srt"))]), &[], d);
    assert!(
        !m.stdout.contains('\u{1b}') && m.stdout.contains("\\u{1b}[31m"),
        "{}",
        m.stdout
    );
    // serde's messages quote at most an excerpt of a value.
    let long = "x".repeat(500);
    let lesson = lesson_dir(
        d,
        "quoted",
        serde_json::json!({"format": "sous.lesson/1", "segments": long}),
    );
    let m = bounded(&args(&["lesson", "info", &s(&lesson)]), &["segments"], d);
    assert!(!m.stderr.contains(&"x".repeat(81)), "{}", m.stderr);
    // A lesson.json that is a FIFO, or a link to itself, says what it is.
    let fifo_lesson = d.join("fifo-lesson");
    fs::create_dir(&fifo_lesson).unwrap();
    mkfifo(&fifo_lesson.join("lesson.json"));
    bounded(
        &args(&["lesson", "info", &s(&fifo_lesson)]),
        &["a pipe, socket or device"],
        d,
    );
    let looping = d.join("loop-lesson");
    fs::create_dir(&looping).unwrap();
    std::os::unix::fs::symlink("lesson.json", looping.join("lesson.json")).unwrap();
    bounded(
        &args(&["lesson", "info", &s(&looping)]),
        &["leads to no file"],
        d,
    );
    // A subtitle longer than the model reads: cut, with a warning naming the segment.
    let words: Vec<&str> = ["pour", "milk"].into_iter().cycle().take(3000).collect();
    let lesson = lesson_dir(
        d,
        "wordy",
        serde_json::json!({"format": "sous.lesson/1",
            "segments": [{"start_secs": 0, "end_secs": 2, "subtitle": words.join(" ")}]}),
    );
    let m = bounded(
        &args(&[
            "generate",
            "--lesson",
            &s(&lesson),
            "--no-task-knowledge",
            "--overwrite",
        ]),
        &["segment 1", "the model reads the first 2048 words"],
        d,
    );
    assert_eq!(m.code, Some(0), "{}", m.stderr);
    // Robots: NaN origins and an empty robot are refused.
    let urdf = fs::read_to_string(root().join("assets/robots/sous_arm.urdf")).unwrap();
    let at = urdf.find("<joint").unwrap();
    let origin = at + urdf[at..].find("<origin").unwrap();
    let end = origin + urdf[origin..].find("/>").unwrap();
    let nan = format!(
        "{}<origin xyz=\"NaN 0 0\" rpy=\"0 0 0\"{}",
        &urdf[..origin],
        &urdf[end..]
    );
    fs::write(d.join("nan.urdf"), nan).unwrap();
    bounded(
        &args(&["robot", "info", "--urdf", &s(&d.join("nan.urdf"))]),
        &["must be finite"],
        d,
    );
    fs::write(d.join("empty.urdf"), "<robot name=\"empty\"/>").unwrap();
    bounded(
        &args(&["robot", "info", "--urdf", &s(&d.join("empty.urdf"))]),
        &["no link"],
        d,
    );
    // DMPs with more weights than a DMP may have, or a gain that makes the rollout NaN.
    let demo = demo_csv(d);
    let dmp = fitted_dmp(d, &demo);
    let fitted: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&dmp).unwrap()).unwrap();
    let mut wide = fitted.clone();
    wide["weights"] = serde_json::json!([vec![0.0; 100_000]]);
    fs::write(d.join("wide.json"), wide.to_string()).unwrap();
    bounded(
        &args(&[
            "dmp",
            "rollout",
            "--dmp",
            &s(&d.join("wide.json")),
            "--out",
            &s(&d.join("r.csv")),
        ]),
        &["more than a DMP may have (500)"],
        d,
    );
    let mut gain = fitted;
    gain["params"]["alpha_z"] = serde_json::json!(-1e308);
    fs::write(d.join("gain.json"), gain.to_string()).unwrap();
    bounded(
        &args(&[
            "dmp",
            "rollout",
            "--dmp",
            &s(&d.join("gain.json")),
            "--out",
            &s(&d.join("r.csv")),
        ]),
        &["alpha_z must be > 0"],
        d,
    );
    assert!(!d.join("r.csv").exists());
}

/// What real users have stays within the limits: an hour-long lesson of 600 segments with
/// captions, subtitles of a two-hour film (2,400 cues), generated and planned a segment at a
/// time.
#[cfg(unix)]
#[test]
fn an_hour_long_lesson_and_a_two_hour_film_stay_within_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let project = d.join("project");
    common::copy_dir(&root().join("assets/scenes"), &project.join("scenes"));
    common::copy_dir(&root().join("assets/robots"), &project.join("robots"));
    let lesson = project.join("lessons/hour");
    fs::create_dir_all(&lesson).unwrap();
    let mut srt = String::new();
    for i in 0..2400u32 {
        let (a, b) = (i * 3, i * 3 + 2);
        let t = |s: u32| format!("{:02}:{:02}:{:02},000", s / 3600, s / 60 % 60, s % 60);
        srt.push_str(&format!(
            "{}\n{} --> {}\nokay so now we take the bowl and put it down by the sink, number {i}\n\n",
            i + 1,
            t(a),
            t(b)
        ));
    }
    fs::write(lesson.join("subtitles.srt"), srt).unwrap();
    let segments: Vec<serde_json::Value> = (0..600)
        .map(|i| {
            serde_json::json!({"start_secs": i * 6, "end_secs": i * 6 + 6,
                "steps": [{"step": "take bowl"}, {"step": "put bowl"}],
                "caption": "the cook takes the bowl and puts it back where it was"})
        })
        .collect();
    let json = serde_json::json!({"format": "sous.lesson/1", "subtitles": "subtitles.srt",
        "scene": "../../scenes/kitchen.json", "metadata": {"title": "An hour of cooking"},
        "segments": segments});
    fs::write(lesson.join("lesson.json"), json.to_string()).unwrap();
    let m = bounded(&args(&["lesson", "info", &s(&lesson)]), &[], d);
    assert_eq!(m.code, Some(0), "{}", m.stderr);
    assert!(
        m.stdout.contains("600 segments, 1200 steps"),
        "{}",
        m.stdout
    );
    let m = bounded(
        &args(&["subtitles", &s(&lesson.join("subtitles.srt"))]),
        &[],
        d,
    );
    assert_eq!(m.code, Some(0), "{}", m.stderr);
    assert_eq!(m.stdout.lines().count(), 2400);
    // One segment of it is planned on its own.
    let m = bounded(
        &args(&[
            "plan",
            "--lesson",
            &s(&lesson),
            "--segment",
            "1",
            "--out",
            &s(&d.join("p.json")),
        ]),
        &[],
        d,
    );
    assert_eq!(m.code, Some(0), "{}", m.stderr);
}

/// A zlib stream of `1 + 258 * matches` zero bytes, written with deflate's fixed codes: a
/// literal 0, then `matches` copies of (length 258, distance 1). 13 bits per 258 bytes, so
/// a gigabyte takes 6 MB and a moment to make.
fn zlib_of_zeros(matches: usize) -> Vec<u8> {
    let mut out = vec![0x78, 0x01];
    let (mut acc, mut n) = (0u64, 0u32);
    let mut put = |value: u32, bits: u32, out: &mut Vec<u8>| {
        acc |= u64::from(value) << n;
        n += bits;
        while n >= 8 {
            out.push(acc as u8);
            acc >>= 8;
            n -= 8;
        }
    };
    // Huffman codes go most significant bit first.
    let code = |c: u32, bits: u32| c.reverse_bits() >> (32 - bits);
    put(1, 1, &mut out); // the last block
    put(1, 2, &mut out); // fixed codes
    put(code(0x30, 8), 8, &mut out); // literal 0
    for _ in 0..matches {
        put(code(0xc5, 8), 8, &mut out); // length 258 (symbol 285)
        put(0, 5, &mut out); // distance 1
    }
    put(0, 7, &mut out); // end of block
    put(0, 7, &mut out); // pad to a byte
    let len = 1 + 258 * matches as u64;
    // Adler-32 of zeros: a stays 1, b counts the bytes.
    let adler = (((len % 65_521) as u32) << 16) | 1;
    out.extend_from_slice(&adler.to_be_bytes());
    out
}

fn png_chunk(kind: &[u8; 4], data: &[u8]) -> Vec<u8> {
    let mut crc = flate2::Crc::new();
    crc.update(kind);
    crc.update(data);
    let mut out = (data.len() as u32).to_be_bytes().to_vec();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    out.extend_from_slice(&crc.sum().to_be_bytes());
    out
}

#[cfg(unix)]
#[test]
fn photos_that_inflate_or_are_tiny_end_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A 64x64 grey PNG whose colour profile inflates to 1.3 GB.
    let (w, h) = (64u32, 64u32);
    let mut header = w.to_be_bytes().to_vec();
    header.extend_from_slice(&h.to_be_bytes());
    header.extend_from_slice(&[8, 0, 0, 0, 0]);
    let mut profile = b"icc\0\0".to_vec();
    profile.extend(zlib_of_zeros(5_000_000));
    let mut rows = Vec::new();
    for _ in 0..h {
        rows.push(0u8);
        rows.extend(std::iter::repeat_n(128u8, w as usize));
    }
    let mut pixels = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    std::io::Write::write_all(&mut pixels, &rows).unwrap();
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(png_chunk(b"IHDR", &header));
    png.extend(png_chunk(b"iCCP", &profile));
    png.extend(png_chunk(b"IDAT", &pixels.finish().unwrap()));
    png.extend(png_chunk(b"IEND", &[]));
    let bomb = d.join("bomb.png");
    fs::write(&bomb, png).unwrap();
    let m = bounded(&args(&["tags", "detect", &s(&bomb)]), &[], d);
    assert!(
        m.stdout.contains("no tags") || m.stderr.contains("no tags"),
        "{}{}",
        m.stdout,
        m.stderr
    );
    // Pictures a few pixels high once crashed AprilTag's detector.
    for (w, h) in [(1, 1), (100, 4), (4, 100)] {
        let tiny = d.join(format!("tiny-{w}x{h}.png"));
        image::GrayImage::from_pixel(w, h, image::Luma([128]))
            .save(&tiny)
            .unwrap();
        let m = bounded(
            &args(&["tags", "detect", &s(&tiny)]),
            &["at least 16 pixels a side"],
            d,
        );
        assert_eq!(m.code, Some(1));
    }
}
