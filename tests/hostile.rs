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
        &["steps the robot cannot do: 0 'take bowl'"],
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
