//! Fuzzing every parser sous has, on stable Rust: each target mutates real files (the bundled
//! lessons, subtitles, scene, skills, robot, model, class lists; excerpts of EPIC-KITCHENS
//! annotations) with structure-aware changes (numbers swapped for extremes, lines duplicated
//! or dropped, nesting deepened, strings made huge, bytes flipped) and checks that the parser
//! answers with a value or an error that names the file, and never panics.
//!
//! Each target runs a fixed list of seeds (deterministic; `arbtest` reports a failing seed,
//! which `arbtest::arbtest(..).seed(S)` replays). `SOUS_FUZZ_CASES` sets how many (default
//! 150) and `SOUS_FUZZ_OFFSET` moves to new seeds, for longer runs. Inputs that once broke a
//! parser are kept under `tests/fuzz/<target>/` and run first, every time; `SOUS_FUZZ_DUMP=DIR`
//! writes each case's input there before it runs (for a case that hangs).

use std::fs;
use std::path::{Path, PathBuf};

use arbtest::arbitrary::{Result as ArbResult, Unstructured};

mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Values that break careless parsers, put in place of a number.
const EXTREMES: &[&str] = &[
    "0",
    "-1",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-320",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "1e999",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "100000000",
    "0.000001",
    "1.5",
    "00:00:00,000",
    "99:99:99,999",
    "",
];

/// Text put in place of a string, or inserted.
const STRINGS: &[&str] = &[
    "",
    " ",
    "\u{0}",
    "\u{feff}",
    "é",
    "\u{1b}[31m",
    "-->",
    "<",
    "</",
    "\"",
    "\\",
    "\n\n",
    "'",
    "[",
    "{",
    "${",
    "../../../etc/passwd",
    "/dev/zero",
];

/// One mutation of `data`, chosen by `u`.
fn mutate_once(data: &mut Vec<u8>, u: &mut Unstructured<'_>) -> ArbResult<()> {
    let len = data.len();
    let at = |u: &mut Unstructured<'_>| -> ArbResult<usize> { u.int_in_range(0..=len) };
    match u.int_in_range(0..=11)? {
        // A number replaced by an extreme value.
        0 | 1 => {
            let starts: Vec<usize> = (0..len)
                .filter(|&i| {
                    data[i].is_ascii_digit() && (i == 0 || !data[i - 1].is_ascii_alphanumeric())
                })
                .collect();
            if let Ok(&start) = u.choose(&starts) {
                let end = (start..len)
                    .find(|&i| !(data[i].is_ascii_digit() || b".eE+-".contains(&data[i])))
                    .unwrap_or(len);
                let value = u.choose(EXTREMES)?;
                data.splice(start..end, value.bytes());
            }
        }
        // A line duplicated many times, or dropped.
        2 | 3 => {
            let lines: Vec<usize> = std::iter::once(0)
                .chain((0..len).filter(|&i| data[i] == b'\n').map(|i| i + 1))
                .filter(|&i| i < len)
                .collect();
            if let Ok(&start) = u.choose(&lines) {
                let end = (start..len)
                    .find(|&i| data[i] == b'\n')
                    .map_or(len, |i| i + 1);
                let line = data[start..end].to_vec();
                if u.arbitrary()? {
                    let times = u.int_in_range(2..=200)?;
                    let copies: Vec<u8> = line
                        .iter()
                        .copied()
                        .cycle()
                        .take(line.len() * times)
                        .collect();
                    data.splice(start..end, copies);
                } else {
                    data.drain(start..end);
                }
            }
        }
        // Nesting deepened: the bracket or tag at a place repeated.
        4 => {
            let opens: Vec<usize> = (0..len).filter(|&i| b"[{<".contains(&data[i])).collect();
            if let Ok(&i) = u.choose(&opens) {
                let end = if data[i] == b'<' {
                    (i..len).find(|&j| data[j] == b'>').map_or(i + 1, |j| j + 1)
                } else {
                    i + 1
                };
                let open = data[i..end].to_vec();
                let times = u.int_in_range(2..=3000)?;
                let deep: Vec<u8> = open
                    .iter()
                    .copied()
                    .cycle()
                    .take(open.len() * times)
                    .collect();
                data.splice(i..i, deep);
            }
        }
        // A string made huge.
        5 => {
            let quotes: Vec<usize> = (0..len).filter(|&i| data[i] == b'"').collect();
            if let Ok(&i) = u.choose(&quotes) {
                let n = u.int_in_range(1_000..=200_000)?;
                data.splice(i + 1..i + 1, std::iter::repeat_n(b'x', n));
            }
        }
        // Odd text inserted.
        6 | 7 => {
            let i = at(u)?;
            let s = u.choose(STRINGS)?;
            data.splice(i..i, s.bytes());
        }
        // Bytes flipped.
        8 => {
            for _ in 0..u.int_in_range(1..=8)? {
                if !data.is_empty() {
                    let i = u.int_in_range(0..=data.len() - 1)?;
                    data[i] = u.arbitrary()?;
                }
            }
        }
        // Cut short.
        9 => data.truncate(at(u)?),
        // A piece moved elsewhere.
        10 => {
            let (a, b) = (at(u)?, at(u)?);
            let (a, b) = (a.min(b), a.max(b).min(a.min(b) + 4096));
            let piece = data[a..b].to_vec();
            let i = at(u)?.min(data.len());
            data.splice(i..i, piece);
        }
        // Random bytes.
        _ => {
            let i = at(u)?;
            let bytes: Vec<u8> = u.arbitrary()?;
            data.splice(i..i, bytes);
        }
    }
    Ok(())
}

/// `seed` changed one to eight times. Inputs stay under four times the seed's size (and
/// 1 MB): repeated duplication would otherwise make gigabytes, which tests the machine rather
/// than the parser (the size limits have tests of their own, in tests/hostile.rs).
fn mutate(seed: &[u8], u: &mut Unstructured<'_>) -> ArbResult<Vec<u8>> {
    let max = (seed.len() * 4).max(1 << 20);
    let mut data = seed.to_vec();
    for _ in 0..u.int_in_range(1..=8)? {
        mutate_once(&mut data, u)?;
        data.truncate(max);
    }
    Ok(data)
}

/// A parser under test: it gets the mutated bytes and the path they are (or would be) at, and
/// returns the error text, if any.
type Check<'a> = &'a dyn Fn(&[u8], &Path) -> Option<String>;

/// Runs the kept regression inputs of `name`, then the seeds of this run.
fn fuzz(name: &str, seeds: &[Vec<u8>], path: &Path, check: Check<'_>) {
    assert!(!seeds.is_empty(), "{name}: no seed inputs");
    let run = |data: &[u8]| {
        if let Some(message) = check(data, path) {
            // Whatever went wrong, the file is named.
            let file = path.file_name().unwrap().to_string_lossy();
            assert!(
                message.contains(&*file),
                "{name}: the error does not name {file}: {}",
                sous::fsutil::printable_message(&message)
            );
        }
    };
    let kept = root().join("tests/fuzz").join(name);
    if let Ok(entries) = fs::read_dir(&kept) {
        for entry in entries {
            let path = entry.unwrap().path();
            let data = fs::read(&path).unwrap();
            // Some of these once took minutes: each must now be answered quickly (a bound
            // generous enough for a loaded CI machine).
            let started = std::time::Instant::now();
            run(&data);
            let secs = started.elapsed().as_secs_f64();
            assert!(secs < 10.0, "{}: {secs:.1} s", path.display());
        }
    }
    for seed in seeds {
        run(seed);
    }
    let cases = env_u64("SOUS_FUZZ_CASES", 150);
    let offset = env_u64("SOUS_FUZZ_OFFSET", 0);
    for i in offset..offset + cases {
        // arbtest's seed: the random part above, the entropy's size below.
        let random = (i.wrapping_add(1).wrapping_mul(0x9e37_79b9) as u32).max(1);
        let size = 64 + (i % 64) as u32 * 64;
        let seed = (u64::from(random) << 32) | u64::from(size);
        arbtest::arbtest(|u| {
            let input = u.choose(seeds)?;
            let data = mutate(input, u)?;
            // A case that hangs reports nothing: SOUS_FUZZ_DUMP=DIR keeps each input first.
            if let Some(dir) = std::env::var_os("SOUS_FUZZ_DUMP") {
                let _ = fs::write(Path::new(&dir).join(format!("{name}-{i}.bin")), &data);
            }
            run(&data);
            Ok(())
        })
        .seed(seed)
        .run();
    }
}

fn read(rel: &str) -> Vec<u8> {
    fs::read(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn text(data: &[u8]) -> String {
    String::from_utf8_lossy(data).into_owned()
}

fn vocab() -> sous::steps::Vocabulary {
    sous::steps::Vocabulary::epic100()
}

fn lessons() -> Vec<String> {
    ["cereal", "coffee", "drinks"]
        .into_iter()
        .map(String::from)
        .collect()
}

#[test]
fn fuzz_subtitles() {
    use sous::media::subtitles::{SubtitleFormat, parse};
    let mut seeds: Vec<Vec<u8>> = lessons()
        .iter()
        .map(|l| read(&format!("assets/lessons/{l}/subtitles.srt")))
        .collect();
    let track = parse(&text(&seeds[0]), SubtitleFormat::Srt, Path::new("s.srt")).unwrap();
    seeds.push(sous::media::subtitles::write_string(&track, SubtitleFormat::Vtt).into_bytes());
    fuzz("subtitles", &seeds, Path::new("cues.srt"), &|data, path| {
        let t = text(data);
        let srt = parse(&t, SubtitleFormat::Srt, path)
            .err()
            .map(|e| e.to_string());
        let vtt = parse(&t, SubtitleFormat::Vtt, path)
            .err()
            .map(|e| e.to_string());
        srt.into_iter()
            .chain(vtt)
            .reduce(|a, b| format!("{a}\n{b}"))
    });
}

#[test]
fn fuzz_lessons() {
    let seeds: Vec<Vec<u8>> = lessons()
        .iter()
        .map(|l| read(&format!("assets/lessons/{l}/lesson.json")))
        .collect();
    let vocab = vocab();
    fuzz(
        "lesson",
        &seeds,
        Path::new("dir/lesson.json"),
        &|data, path| match sous::lesson::Lesson::from_json(&text(data), path) {
            Err(e) => Some(e.to_string()),
            Ok(lesson) => sous::lesson::LoadedLesson::new(path.to_path_buf(), lesson)
                .check_steps(&vocab)
                .err()
                .map(|e| e.to_string()),
        },
    );
}

#[test]
fn fuzz_scenes() {
    let seeds = vec![read("assets/scenes/kitchen.json")];
    let vocab = vocab();
    fuzz("scene", &seeds, Path::new("kitchen.json"), &|data, path| {
        sous::scene::Scene::from_json(&text(data), path, &vocab)
            .err()
            .map(|e| e.to_string())
    });
}

#[test]
fn fuzz_robots() {
    let mut seeds = vec![read("assets/robots/sous_arm.urdf")];
    // A real robot from another source, where one is installed for the reference tests.
    let panda = root().join("target/pyref/lib");
    if let Some(p) = fs::read_dir(&panda).ok().and_then(|mut d| d.next()) {
        let urdf = p
            .unwrap()
            .path()
            .join("site-packages/pybullet_data/franka_panda/panda.urdf");
        if let Ok(bytes) = fs::read(urdf) {
            seeds.push(bytes);
        }
    }
    fuzz("urdf", &seeds, Path::new("robot.urdf"), &|data, path| {
        sous::motion::robot::Robot::from_urdf_str(&text(data), path, Path::new("."), &[])
            .err()
            .map(|e| e.to_string())
    });
}

#[test]
fn fuzz_skills() {
    let scratch = tempfile::tempdir().unwrap();
    let skills = scratch.path().join("skills");
    fs::create_dir_all(skills.join("demos")).unwrap();
    for f in [
        "verbs.json",
        "demos/reach.csv",
        "demos/transport.csv",
        "demos/tilt.csv",
    ] {
        fs::copy(root().join("assets/skills").join(f), skills.join(f)).unwrap();
    }
    let seeds = vec![read("assets/skills/skills.json")];
    fuzz(
        "skills",
        &seeds,
        &skills.join("skills.json"),
        &|data, path| {
            fs::write(path, data).unwrap();
            sous::motion::skills::SkillLibrary::load(path.parent().unwrap())
                .err()
                .map(|e| e.to_string())
        },
    );
}

#[test]
fn fuzz_demonstrations() {
    let seeds: Vec<Vec<u8>> = ["reach", "transport", "tilt"]
        .iter()
        .map(|d| read(&format!("assets/skills/demos/{d}.csv")))
        .collect();
    fuzz("demo", &seeds, Path::new("demo.csv"), &|data, path| {
        sous::motion::dmp::Trajectory::parse_csv(&text(data), path)
            .err()
            .map(|e| e.to_string())
    });
}

#[test]
fn fuzz_epic_csv() {
    let scratch = tempfile::tempdir().unwrap();
    // Excerpts: the test fixture's 400 rows make each case slow to mutate; 60 are kept.
    let full = text(&read("tests/data/epic100/EPIC_100_validation.csv"));
    let seeds = vec![
        full.lines()
            .take(60)
            .collect::<Vec<_>>()
            .join("\n")
            .into_bytes(),
    ];
    let vocab = vocab();
    fuzz(
        "epic_csv",
        &seeds,
        &scratch.path().join("EPIC_100_validation.csv"),
        &|data, path| {
            fs::write(path, data).unwrap();
            sous::data::read_epic_rows(path, &vocab, sous::data::UnknownClasses::Refuse)
                .err()
                .map(|e| e.to_string())
        },
    );
}

#[test]
fn fuzz_youcook_json() {
    let scratch = tempfile::tempdir().unwrap();
    let seed = serde_json::json!({
        "database": {
            "GLd3aX16zBg": {"subset": "training", "duration": 241.62, "recipe_type": "113",
                "annotations": [
                    {"segment": [90, 102], "id": 0, "sentence": "spread margarine on two slices of white bread"},
                    {"segment": [114, 127], "id": 1, "sentence": "place a slice of cheese on the bread"}
                ]},
            "xHr8X2Wpmno": {"subset": "validation", "duration": 182.0, "recipe_type": "101",
                "annotations": [{"segment": [41, 57], "id": 0, "sentence": "crack eggs into a bowl"}]}
        }
    });
    let seeds = vec![serde_json::to_vec_pretty(&seed).unwrap()];
    fuzz(
        "youcook",
        &seeds,
        &scratch.path().join("youcookii_annotations.json"),
        &|data, path| {
            fs::write(path, data).unwrap();
            sous::data::youcook_clips(path, None)
                .err()
                .map(|e| e.to_string())
        },
    );
}

#[test]
fn fuzz_class_lists() {
    use sous::steps::{ClassList, WordKind};
    let seeds = vec![
        read("assets/vocab/epic100/EPIC_100_verb_classes.csv"),
        read("assets/vocab/epic100/EPIC_100_noun_classes.csv")[..6000].to_vec(),
    ];
    fuzz(
        "class_list",
        &seeds,
        Path::new("EPIC_100_noun_classes.csv"),
        &|data, path| {
            ClassList::from_csv(WordKind::Noun, path, &text(data))
                .err()
                .map(|e| e.to_string())
        },
    );
}

#[test]
fn fuzz_npy() {
    let scratch = tempfile::tempdir().unwrap();
    let m = sous::features::npy::Matrix {
        rows: 4,
        cols: 3,
        data: (0..12).map(|v| v as f32 * 0.5).collect(),
    };
    let seeds = vec![sous::features::npy::matrix_bytes(&m)];
    fuzz(
        "npy",
        &seeds,
        &scratch.path().join("features.npy"),
        &|data, path| {
            fs::write(path, data).unwrap();
            sous::features::npy::read_matrix(path)
                .err()
                .map(|e| e.to_string())
        },
    );
}

#[test]
fn fuzz_clip_lists() {
    let scratch = tempfile::tempdir().unwrap();
    let seed_path = scratch.path().join("seed.jsonl");
    let clips: Vec<sous::data::Clip> = (0..3)
        .map(|i| sous::data::Clip {
            id: format!("P01_11_{i}"),
            video_id: "P01_11".into(),
            start_secs: f64::from(i),
            end_secs: f64::from(i) + 1.5,
            features: None,
            subtitle: Some("take the plate".into()),
            actions: Some("take plate, put-down plate".into()),
            caption: Some("take a plate and put it down".into()),
            split: Some("train".into()),
            domain: "epic".into(),
        })
        .collect();
    sous::data::write_manifest(&seed_path, &clips).unwrap();
    let seeds = vec![fs::read(&seed_path).unwrap()];
    fuzz(
        "clips",
        &seeds,
        &scratch.path().join("clips.jsonl"),
        &|data, path| {
            fs::write(path, data).unwrap();
            sous::data::read_manifest(path).err().map(|e| e.to_string())
        },
    );
}

#[test]
fn fuzz_plans() {
    let scratch = tempfile::tempdir().unwrap();
    let seed_path = scratch.path().join("seed.json");
    let status = std::process::Command::new(assert_cmd::cargo::cargo_bin("sous"))
        .args(["plan", "--scene"])
        .arg(root().join("assets/scenes/kitchen.json"))
        .args(["--steps", "take bowl, put bowl table", "--out"])
        .arg(&seed_path)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(seed_path.is_file(), "sous plan wrote no plan ({status})");
    // The trajectory is long; a few hundred samples keep each case quick.
    let mut plan: serde_json::Value =
        serde_json::from_slice(&fs::read(&seed_path).unwrap()).unwrap();
    if let Some(t) = plan.get_mut("trajectory").and_then(|t| t.as_array_mut()) {
        t.truncate(40);
    }
    let seeds = vec![serde_json::to_vec_pretty(&plan).unwrap()];
    fuzz(
        "plan",
        &seeds,
        &scratch.path().join("plan.json"),
        &|data, path| {
            fs::write(path, data).unwrap();
            sous::motion::planner::Plan::load(path)
                .err()
                .map(|e| e.to_string())
        },
    );
}

/// The bundled model's folder in a scratch folder, for its `config.json` or weights to be
/// replaced.
fn model_copy(scratch: &Path) -> PathBuf {
    let dir = scratch.join("model");
    fs::create_dir_all(&dir).unwrap();
    for f in [
        "config.json",
        "vocab.json",
        "model.safetensors",
        "memory.json",
    ] {
        fs::copy(root().join("models/default").join(f), dir.join(f)).unwrap();
    }
    dir
}

#[test]
fn fuzz_model_configs() {
    let scratch = tempfile::tempdir().unwrap();
    let dir = model_copy(scratch.path());
    let seeds = vec![read("models/default/config.json")];
    fuzz(
        "model_config",
        &seeds,
        &dir.join("config.json"),
        &|data, path| {
            fs::write(path, data).unwrap();
            sous::model::checkpoint::load(path.parent().unwrap(), &candle_core::Device::Cpu)
                .err()
                .map(|e| e.to_string())
        },
    );
}

#[test]
fn fuzz_safetensors_headers() {
    let scratch = tempfile::tempdir().unwrap();
    let dir = model_copy(scratch.path());
    let weights = read("models/default/model.safetensors");
    let header_len = u64::from_le_bytes(weights[..8].try_into().unwrap()) as usize;
    let (head, body) = weights.split_at(8 + header_len);
    // The header's JSON is what is mutated; its length prefix follows it (or, a third of the
    // time, is left as it was).
    let seeds = vec![head[8..].to_vec()];
    let body = body.to_vec();
    let path = dir.join("model.safetensors");
    fuzz("safetensors", &seeds, &path, &|data, path| {
        let mut file = Vec::with_capacity(8 + data.len() + body.len());
        let keep_len = data.len() % 3 == 0;
        let len = if keep_len { header_len } else { data.len() } as u64;
        file.extend_from_slice(&len.to_le_bytes());
        file.extend_from_slice(data);
        file.extend_from_slice(&body);
        fs::write(path, file).unwrap();
        sous::model::checkpoint::load(path.parent().unwrap(), &candle_core::Device::Cpu)
            .err()
            .map(|e| e.to_string())
    });
}

/// The studio opening mutated lessons (in a copy of a sample lesson's folder, so its media
/// are there), as `sous studio` and `sous screenshot` open them: no panic, and a lesson that
/// cannot be opened is a message naming it. Every fifth is also drawn, headless, as
/// `sous screenshot` draws it (where the machine has a software or real GPU adapter).
/// `SOUS_FUZZ_STUDIO_CASES` sets how many (default 20: each opens a studio).
#[test]
fn fuzz_studio_lessons_and_screenshots() {
    use sous::ui::Studio;
    use sous::ui::headless::HeadlessRenderer;
    let vocab_lessons = lessons();
    let seeds: Vec<Vec<u8>> = vocab_lessons
        .iter()
        .map(|l| read(&format!("assets/lessons/{l}/lesson.json")))
        .collect();
    let cases = env_u64("SOUS_FUZZ_STUDIO_CASES", 20);
    let mut renderer = HeadlessRenderer::new().ok();
    if renderer.is_none() {
        eprintln!("no adapter: the mutants are opened but not drawn");
    }
    for i in 0..cases {
        let random = (i.wrapping_add(7).wrapping_mul(0x9e37_79b9) as u32).max(1);
        let seed = (u64::from(random) << 32) | u64::from(256 + (i % 16) as u32 * 64);
        let mut mutant = None;
        arbtest::arbtest(|u| {
            let which = u.choose_index(seeds.len())?;
            mutant = Some((which, mutate(&seeds[which], u)?));
            Ok(())
        })
        .seed(seed)
        .run();
        let (which, data) = mutant.unwrap();
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("lessons").join(&vocab_lessons[which]);
        fs::create_dir_all(&folder).unwrap();
        let source = root().join("assets/lessons").join(&vocab_lessons[which]);
        for entry in fs::read_dir(&source).unwrap() {
            let entry = entry.unwrap();
            fs::copy(entry.path(), folder.join(entry.file_name())).unwrap();
        }
        fs::write(folder.join("lesson.json"), &data).unwrap();
        let mut options = common::studio_options(&folder, None);
        options.settings_file = Some(dir.path().join("settings.json"));
        let mut studio = Studio::new(options);
        if let Some(e) = &studio.session.open_error {
            assert!(e.contains("lesson.json"), "case {i}: {e}");
        }
        if i % 5 == 0
            && let Some(r) = renderer.as_mut()
        {
            let shot = r.screenshot(&mut studio, 640, 400, 2);
            assert!(shot.is_ok(), "case {i}: {:?}", shot.err());
        }
    }
}
