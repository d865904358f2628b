//! `sous bench-data generate`: kitchen-bench, instruction videos of kitchen tasks made by the
//! planner, the simulator and the renderer, with narration spoken by a TTS engine
//! (espeak-ng), subtitles, and the three data styles of the paper's datasets. The output uses
//! the real layouts (an EPIC-100 CSV, a YouCookII JSON) plus lessons, clip manifests and
//! feature folders:
//!
//! ```text
//! DIR/bench-data.json            what was made, from which seed
//! DIR/scenes/<id>.json           each video's workbench (objects moved from the kitchen's)
//! DIR/robots/                    the robot the scenes name
//! DIR/videos/<id>.mp4            H.264 + AAC; DIR/videos/<id>.srt its subtitles
//! DIR/features/<id>/             visual and audio features (`sous features extract`)
//! DIR/lessons/<id>/lesson.json   one segment per video: the steps and the caption
//! DIR/annotations/EPIC_100_kitchen_bench.csv        ego and in-house steps, EPIC columns
//! DIR/annotations/youcookii_kitchen_bench.json      web and in-house captions, YouCookII
//! DIR/ego.jsonl, web.jsonl, inhouse.jsonl           clip manifests (one clip per video)
//! ```

use std::collections::{BTreeMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use rand::seq::{IndexedRandom, SliceRandom};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::tasks::{Style, TEMPLATES, TaskTemplate, caption, narration};
use crate::data::spoken::SpokenStyle;
use crate::data::{Clip, FeaturePaths, write_manifest};
use crate::features::text::{HASH_DIM, HashEmbedder, TextEmbedder};
use crate::features::{DEFAULT_RATE_HZ, Extractor, write_folder};
use crate::fsutil::{self, AtomicOptions, FileError};
use crate::lesson::export::{epic_noun_lists, epic_timestamp};
use crate::lesson::{LESSON_FORMAT, Lesson, Metadata, Segment, StepEntry};
use crate::media::subtitles::{Cue, SubtitleFormat, SubtitleTrack, write_string};
use crate::motion::planner::{Plan, PlanOptions, plan_text};
use crate::motion::robot::Robot;
use crate::motion::skills::SkillLibrary;
use crate::progress::Progress;
use crate::render::{Camera, CameraPreset, Renderer, RobotVisuals, VideoWriter, frame_for};
use crate::scene::Scene;
use crate::sim::{SimOptions, StateRecord, simulate};
use crate::steps::{Vocabulary, format_class_steps, parse_steps};

/// The TTS engine's sample rate (espeak-ng writes 22.05 kHz mono).
const AUDIO_RATE: u32 = 22_050;

/// What to make.
#[derive(Debug, Clone)]
pub struct GenerateOptions {
    pub out: PathBuf,
    pub seed: u64,
    /// Videos in all; about a third in-house (at most 30), the rest ego and web.
    pub videos: usize,
    /// The kitchen whose objects the scenes move (its robot is copied beside the scenes).
    pub kitchen: PathBuf,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// The espeak-ng program.
    pub espeak: PathBuf,
    /// Physics steps per second, and particles per container, of the simulation.
    pub physics_hz: f64,
    pub particles: u32,
    /// Web and in-house subtitles in spoken style ([`spoken_cue`]) instead of free captions.
    pub spoken: bool,
}

/// A failure to make the data.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{what}: {message}")]
    Stage { what: String, message: String },
    #[error(
        "cannot run the TTS engine '{}': {message} (Debian/Ubuntu: apt-get install espeak-ng)",
        program.display()
    )]
    Tts { program: PathBuf, message: String },
}

fn stage(what: impl Into<String>) -> impl FnOnce(String) -> GenerateError {
    let what = what.into();
    move |message| GenerateError::Stage { what, message }
}

/// Mixed into a video's seed for its spoken-style generator.
const SPOKEN_SEED: u64 = 0x5b0_4e11;

/// A step's subtitle cue as a person says it: its short narration in `speech`, joined to
/// the step before (`previous`, unsaid) as speech runs on. A cue that says nothing keeps the
/// narration.
pub fn spoken_cue(
    speech: &SpokenStyle,
    previous: Option<&str>,
    narration: &str,
    rng: &mut impl Rng,
) -> String {
    let said = match previous {
        Some(p) => speech.speak_last(&[p, narration], rng),
        None => speech.speak(&[narration], rng),
    };
    if said.split_whitespace().next().is_none() {
        narration.to_string()
    } else {
        said
    }
}

/// One generated video, as bench-data.json lists it.
#[derive(Debug, Clone, Serialize)]
pub struct VideoEntry {
    pub id: String,
    pub style: Style,
    pub template: String,
    pub steps: String,
    pub camera: String,
    pub duration_secs: f64,
    /// Attempts with other placements before one planned and simulated to success.
    pub attempts: usize,
}

/// bench-data.json.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub format: &'static str,
    pub seed: u64,
    pub videos: Vec<VideoEntry>,
    pub counts: BTreeMap<String, usize>,
    /// Templates given up on after every placement failed.
    pub skipped: Vec<String>,
    pub templates: usize,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// Whether web and in-house subtitles were said in spoken style (`--spoken`).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub spoken: bool,
}

/// The styles of the videos, in order: in-house first (about a third, at most 30), then
/// ego and web alternating.
pub fn styles(videos: usize) -> Vec<Style> {
    let inhouse = (videos / 3).min(30);
    let mut out = vec![Style::Inhouse; inhouse];
    out.extend((0..videos - inhouse).map(|i| if i % 2 == 0 { Style::Ego } else { Style::Web }));
    out
}

/// The share of the objects a task does not use that are left off its workbench, so that
/// task knowledge (the nouns of the objects present) narrows what a model may write.
const UNUSED_DROP: f64 = 0.6;

/// The workbench of a video: the kitchen without some of the objects whose class is not in
/// `used` (seeded) and without its tasks (they name objects that may be gone).
fn workbench_scene(
    kitchen: &serde_json::Value,
    used: &HashSet<String>,
    rng: &mut impl Rng,
) -> serde_json::Value {
    let mut scene = kitchen.clone();
    if let Some(objects) = scene.get_mut("objects").and_then(|o| o.as_array_mut()) {
        objects.retain(|object| {
            let class = object.get("class").and_then(|c| c.as_str()).unwrap_or("");
            used.contains(class) || !rng.random_bool(UNUSED_DROP)
        });
    }
    if let Some(tasks) = scene.get_mut("tasks") {
        *tasks = serde_json::json!([]);
    }
    scene
}

/// The scene with each object moved by up to `jitter_m` along x and y (seeded).
fn placed_scene(
    kitchen: &serde_json::Value,
    jitter_m: f64,
    rng: &mut impl Rng,
) -> serde_json::Value {
    let mut scene = kitchen.clone();
    if let Some(objects) = scene.get_mut("objects").and_then(|o| o.as_array_mut()) {
        for object in objects {
            if let Some(xyz) = object
                .pointer_mut("/pose/xyz")
                .and_then(|v| v.as_array_mut())
            {
                for axis in 0..2 {
                    if let Some(v) = xyz.get(axis).and_then(|v| v.as_f64()) {
                        xyz[axis] = serde_json::json!(v + rng.random_range(-jitter_m..=jitter_m));
                    }
                }
            }
        }
    }
    scene
}

/// Speaks `text` with espeak-ng into 22.05 kHz mono samples.
fn speak(
    espeak: &Path,
    text: &str,
    voice: &str,
    speed_wpm: u32,
) -> Result<Vec<f32>, GenerateError> {
    let tts = |message: String| GenerateError::Tts {
        program: espeak.to_path_buf(),
        message,
    };
    // A file, not --stdout: the streamed WAV header carries no length.
    let wav = tempfile::Builder::new()
        .suffix(".wav")
        .tempfile()
        .map_err(|e| tts(format!("cannot make a temporary file: {e}")))?
        .into_temp_path();
    let out = Command::new(espeak)
        .args(["-v", voice, "-s", &speed_wpm.to_string(), "-w"])
        .arg(&*wav)
        .arg("--")
        .arg(text)
        .output()
        .map_err(|e| tts(e.to_string()))?;
    if !out.status.success() {
        return Err(tts(String::from_utf8_lossy(&out.stderr).trim().to_string()));
    }
    let reader = hound::WavReader::open(&*wav)
        .map_err(|e| tts(format!("its output is not a WAV file: {e}")))?;
    let spec = reader.spec();
    if spec.channels != 1 || spec.sample_rate != AUDIO_RATE || spec.bits_per_sample != 16 {
        return Err(tts(format!(
            "wrote {} channels at {} Hz, {} bits; expected mono 16-bit at {AUDIO_RATE} Hz",
            spec.channels, spec.sample_rate, spec.bits_per_sample
        )));
    }
    reader
        .into_samples::<i16>()
        .map(|s| s.map(|v| f32::from(v) / 32768.0))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| tts(format!("a broken WAV stream: {e}")))
}

fn write_wav(path: &Path, samples: &[f32]) -> Result<(), GenerateError> {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: AUDIO_RATE,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let fail = |e: hound::Error| {
        GenerateError::File(FileError::new(
            path,
            "cannot write",
            std::io::Error::other(e),
        ))
    };
    let mut w = hound::WavWriter::create(path, spec).map_err(fail)?;
    for &s in samples {
        w.write_sample((s.clamp(-1.0, 1.0) * 32767.0) as i16)
            .map_err(fail)?;
    }
    w.finalize().map_err(fail)
}

/// When each step runs in a plan: from its first skill call's start to its last's end.
pub fn step_spans(plan: &Plan, steps: usize) -> Vec<(f64, f64)> {
    (0..steps)
        .map(|i| {
            let calls = plan.skill_calls.iter().filter(|c| c.step_index == i);
            let (s, e) = calls.fold((f64::INFINITY, 0.0f64), |(s, e), c| {
                (s.min(c.start_secs), e.max(c.end_secs))
            });
            if s.is_finite() {
                (s, e.max(s))
            } else {
                (0.0, 0.0)
            }
        })
        .collect()
}

/// The camera of a style: the head camera for ego videos, a third-person view from one of
/// several angles (seeded) otherwise.
fn camera_for(style: Style, scene: &Scene, rng: &mut impl Rng) -> (String, Camera) {
    let preset = match style {
        Style::Ego => CameraPreset::Head,
        _ => *[CameraPreset::Front, CameraPreset::Side, CameraPreset::Top]
            .choose(rng)
            .unwrap_or(&CameraPreset::Front),
    };
    let mut camera = preset.camera(scene);
    camera.yaw_deg += rng.random_range(-8.0..8.0);
    camera.pitch_deg = (camera.pitch_deg + rng.random_range(-4.0..4.0)).clamp(-89.0, 89.0);
    camera.distance_m *= rng.random_range(0.92..1.08);
    (preset.name().to_string(), camera)
}

/// Other rooms for the web style: backgrounds and a tint of the light.
const BACKGROUNDS: &[[f32; 4]] = &[
    [0.78, 0.82, 0.88, 1.0],
    [0.93, 0.88, 0.78, 1.0],
    [0.55, 0.6, 0.52, 1.0],
    [0.35, 0.33, 0.4, 1.0],
    [0.96, 0.96, 0.96, 1.0],
];

/// What one video is made of and where it goes.
struct VideoJob<'t> {
    id: String,
    /// The task's name and its steps (a template's, or a scene task's).
    task: &'t str,
    steps: &'t [&'t str],
    style: Style,
    /// The placements tried in turn: each object moved by up to this much (m).
    jitters: &'t [f64],
    /// Leave some objects the task does not use off the workbench.
    drop_unused: bool,
    /// The camera; by default the style's.
    camera: Option<CameraPreset>,
    video: PathBuf,
    srt: PathBuf,
    /// Where the video's scene is written.
    scene: Option<PathBuf>,
    /// The features folder, and the video's path as its manifest names it.
    features: Option<(PathBuf, String)>,
}

/// A video made: its steps, their spans, words and speech.
struct MadeVideo {
    attempts: usize,
    steps: Vec<crate::steps::Step>,
    spans: Vec<(f64, f64)>,
    narrations: Vec<String>,
    captions: Vec<String>,
    duration: f64,
    camera_name: String,
    subtitle_text: String,
}

/// What every video is made with: the kitchen, its robot, the renderer and the extractor.
struct Maker<'v> {
    vocab: &'v Vocabulary,
    /// The kitchen scene, its robot named relative to where the scenes are written.
    kitchen: serde_json::Value,
    robot: Robot,
    visuals: RobotVisuals,
    renderer: Renderer,
    extractor: Extractor,
    skills: SkillLibrary,
    width: u32,
    height: u32,
    fps: f64,
    espeak: PathBuf,
    physics_hz: f64,
    /// Particles per container (`None`: the scene's own).
    particles: Option<u32>,
    /// Web and in-house videos speak in this style ([`spoken_cue`]); else their captions.
    speech: Option<SpokenStyle>,
}

impl<'v> Maker<'v> {
    /// Reads the kitchen and starts the renderer; the TTS engine is checked first.
    #[allow(clippy::too_many_arguments)]
    fn new(
        vocab: &'v Vocabulary,
        kitchen_path: &Path,
        kitchen: serde_json::Value,
        width: u32,
        height: u32,
        fps: f64,
        espeak: &Path,
        physics_hz: f64,
        particles: Option<u32>,
    ) -> Result<Self, GenerateError> {
        let kitchen_scene = Scene::load(kitchen_path, vocab)
            .map_err(|e| stage(kitchen_path.display().to_string())(e.to_string()))?;
        let skills =
            SkillLibrary::bundled().map_err(|e| stage("the bundled skills")(e.to_string()))?;
        let robot = crate::motion::workbench::load_robot(&kitchen_scene, kitchen_path)
            .map_err(|e| stage(kitchen_path.display().to_string())(e.to_string()))?;
        let visuals = RobotVisuals::new(&robot);
        let renderer =
            Renderer::new_headless().map_err(|e| stage("the renderer")(e.to_string()))?;
        let extractor = Extractor::new(
            DEFAULT_RATE_HZ,
            TextEmbedder::Hash(HashEmbedder { dim: HASH_DIM }),
        );
        Ok(Self {
            vocab,
            kitchen,
            robot,
            visuals,
            renderer,
            extractor,
            skills,
            width,
            height,
            fps,
            espeak: espeak.to_path_buf(),
            physics_hz,
            particles,
            speech: None,
        })
    }

    /// Places the objects, plans and simulates the task (another placement when the robot
    /// fails), speaks the narration, renders the MP4 with its sound and writes the SRT and
    /// the features. `None` when no placement planned and simulated to success.
    fn make(
        &mut self,
        job: &VideoJob,
        vrng: &mut ChaCha8Rng,
    ) -> Result<Option<MadeVideo>, GenerateError> {
        let id = job.id.as_str();
        let style = job.style;
        let steps_text = job.steps.join(", ");
        let steps =
            parse_steps(&steps_text, self.vocab).map_err(|e| stage(job.task)(e.to_string()))?;
        let scene_name = job
            .scene
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("{id}.json")));
        let workbench = if job.drop_unused {
            let used: HashSet<String> = steps
                .iter()
                .flat_map(|s| s.nouns.iter().map(|n| n.key.clone()))
                .collect();
            workbench_scene(&self.kitchen, &used, vrng)
        } else {
            self.kitchen.clone()
        };
        let mut found = None;
        for (attempt, &jitter) in job.jitters.iter().enumerate() {
            let attempt = attempt + 1;
            let placed = placed_scene(&workbench, jitter, vrng);
            let text =
                serde_json::to_string_pretty(&placed).map_err(|e| stage(id)(e.to_string()))? + "\n";
            let scene = Scene::from_json(&text, &scene_name, self.vocab)
                .map_err(|e| stage(id)(e.to_string()))?;
            let Ok(plan) = plan_text(
                &self.robot,
                &scene,
                &self.skills,
                self.vocab,
                &steps_text,
                PlanOptions::default(),
            ) else {
                continue;
            };
            if !plan.success {
                continue;
            }
            let mut record = Vec::new();
            let sim = simulate(
                &scene,
                &self.robot,
                &plan,
                None,
                &SimOptions {
                    seed: vrng.random(),
                    record_hz: self.fps,
                    hz: self.physics_hz,
                    particles: self.particles,
                    ..SimOptions::default()
                },
                Some(&mut record as &mut dyn Write),
            )
            .map_err(|e| stage(id)(e.to_string()))?;
            if sim.success && sim.steps.iter().all(|s| s.success) {
                found = Some((attempt, text, scene, plan, record));
                break;
            }
        }
        let Some((attempts, scene_text, scene, plan, record)) = found else {
            tracing::warn!(
                task = job.task,
                "no placement planned and simulated to success"
            );
            return Ok(None);
        };
        if let Some(path) = &job.scene {
            fsutil::write_atomic(path, scene_text.as_bytes(), AtomicOptions::default())?;
        }
        let record = String::from_utf8(record)
            .map_err(|e| e.to_string())
            .and_then(|text| {
                StateRecord::parse(&text, Path::new(&format!("{id} (simulation record)")))
                    .map_err(|e| e.to_string())
            })
            .map_err(stage(id))?;

        // Words and speech: a cue per step at its start, never overlapping the previous one.
        let spans = step_spans(&plan, steps.len());
        let voice = *["en-us", "en", "en-gb-x-rp", "en-us+m3", "en-us+f2"]
            .choose(vrng)
            .unwrap_or(&"en-us");
        let wpm = vrng.random_range(150..190);
        let mut cues = Vec::new();
        let mut speech: Vec<(usize, Vec<f32>)> = Vec::new();
        let (mut narrations, mut captions) = (Vec::new(), Vec::new());
        let mut free_for = 0.0f64;
        // Spoken style draws from a generator of its own, so the rest of the video (and any
        // video made without it) is as it would be.
        let mut srng = ChaCha8Rng::seed_from_u64(vrng.clone().random::<u64>() ^ SPOKEN_SEED);
        let mut previous: Option<String> = None;
        for (k, step) in job.steps.iter().enumerate() {
            let short = narration(step, vrng);
            let free = caption(step, k.checked_sub(1).map(|p| job.steps[p]), vrng);
            let spoken = match (style, &self.speech) {
                (Style::Ego, _) => short.clone(),
                (Style::Web | Style::Inhouse, None) => free.clone(),
                (Style::Web | Style::Inhouse, Some(speech)) => {
                    spoken_cue(speech, previous.as_deref(), &short, &mut srng)
                }
            };
            previous = Some(short.clone());
            let samples = speak(&self.espeak, &spoken, voice, wpm)?;
            let start = spans[k].0.max(free_for);
            let end = start + samples.len() as f64 / f64::from(AUDIO_RATE);
            free_for = end + 0.15;
            cues.push(Cue {
                start_secs: start,
                end_secs: end,
                text: spoken,
            });
            speech.push(((start * f64::from(AUDIO_RATE)) as usize, samples));
            narrations.push(short);
            captions.push(free);
        }
        let duration = (record.duration_secs().max(free_for) + 0.5).max(1.0);
        // The room's sound: low noise under the voice, seeded.
        let mut audio: Vec<f32> = (0..(duration * f64::from(AUDIO_RATE)) as usize)
            .map(|_| vrng.random_range(-0.004..0.004))
            .collect();
        for (at, samples) in &speech {
            for (i, s) in samples.iter().enumerate() {
                if let Some(slot) = audio.get_mut(at + i) {
                    *slot += 0.9 * s;
                }
            }
        }
        let wav = job.video.with_extension("wav");
        write_wav(&wav, &audio)?;

        // Pictures.
        let (camera_name, camera) = match job.camera {
            Some(preset) => (preset.name().to_string(), preset.camera(&scene)),
            None => camera_for(style, &scene, vrng),
        };
        // The sample lessons' fixed camera sees the kitchen as it is; the web style has other
        // rooms and light.
        let plain = style == Style::Ego || job.camera.is_some();
        let background = if plain {
            [0.82, 0.85, 0.9, 1.0]
        } else {
            *BACKGROUNDS.choose(vrng).unwrap_or(&BACKGROUNDS[0])
        };
        let tint: [f32; 3] = if plain {
            [1.0, 1.0, 1.0]
        } else {
            [
                vrng.random_range(0.85..1.1),
                vrng.random_range(0.85..1.1),
                vrng.random_range(0.85..1.1),
            ]
        };
        let mut writer = VideoWriter::create_with_audio(
            &job.video,
            self.width,
            self.height,
            self.fps,
            Some(&wav),
        )
        .map_err(|e| stage(id)(e.to_string()))?;
        let frames = (duration * self.fps).round() as u64;
        for f in 0..frames {
            let t = f as f64 / self.fps;
            let (mut frame, _) =
                frame_for(&scene, &self.robot, &self.visuals, record.at(t), camera);
            frame.background = background;
            for item in &mut frame.items {
                for (c, t) in item.rgba.iter_mut().zip(tint) {
                    *c = (*c * t).min(1.0);
                }
            }
            let image = self
                .renderer
                .render_rgba(&frame, self.width, self.height)
                .map_err(|e| stage(id)(e.to_string()))?;
            writer
                .write_frame(&image)
                .map_err(|e| stage(id)(e.to_string()))?;
        }
        writer.finish().map_err(|e| stage(id)(e.to_string()))?;
        let _ = std::fs::remove_file(&wav);
        let track = SubtitleTrack::new(cues.clone());
        fsutil::write_atomic(
            &job.srt,
            write_string(&track, SubtitleFormat::Srt).as_bytes(),
            AtomicOptions::default(),
        )?;

        let subtitle_text = cues
            .iter()
            .map(|c| c.text.as_str())
            .collect::<Vec<_>>()
            .join(" ");
        if let Some((dir, video_name)) = &job.features {
            let features = self
                .extractor
                .video(&job.video)
                .map_err(|e| stage(id)(e.to_string()))?;
            write_folder(
                dir,
                video_name,
                &features,
                &self.extractor,
                Some(&subtitle_text),
                &[],
            )
            .map_err(|e| stage(id)(e.to_string()))?;
        }
        Ok(Some(MadeVideo {
            attempts,
            steps,
            spans,
            narrations,
            captions,
            duration,
            camera_name,
            subtitle_text,
        }))
    }
}

/// Makes the whole dataset.
pub fn generate(vocab: &Vocabulary, opts: &GenerateOptions) -> Result<Summary, GenerateError> {
    if opts.videos == 0 {
        return Err(stage("--videos")("at least one video is needed".into()));
    }
    // The TTS engine is checked before anything is rendered.
    speak(&opts.espeak, "ready", "en-us", 170)?;
    let kitchen_text = fsutil::read_text(&opts.kitchen, crate::limits::SCENE)?;
    let kitchen: serde_json::Value = fsutil::parse_json(&kitchen_text)
        .map_err(|e| stage(opts.kitchen.display().to_string())(e.to_string()))?;
    let dirs = [
        "scenes",
        "robots",
        "videos",
        "features",
        "lessons",
        "annotations",
    ];
    for d in dirs {
        let dir = opts.out.join(d);
        std::fs::create_dir_all(&dir)
            .map_err(|e| FileError::new(&dir, "cannot create the folder", e))?;
    }
    // The scenes name their robot relative to themselves, as the kitchen does.
    let mut scene_json = kitchen.clone();
    let urdf_rel = kitchen
        .pointer("/robot/urdf")
        .and_then(|u| u.as_str())
        .ok_or_else(|| stage(opts.kitchen.display().to_string())("names no robot URDF".into()))?;
    let urdf_src = opts
        .kitchen
        .parent()
        .unwrap_or(Path::new("."))
        .join(urdf_rel);
    let urdf_name = urdf_src
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "robot.urdf".into());
    let urdf_dst = opts.out.join("robots").join(&urdf_name);
    let urdf_text = fsutil::read_text(&urdf_src, crate::limits::URDF)?;
    fsutil::write_atomic(&urdf_dst, urdf_text.as_bytes(), AtomicOptions::default())?;
    if let Some(r) = scene_json.pointer_mut("/robot/urdf") {
        *r = serde_json::json!(format!("../robots/{urdf_name}"));
    }
    let mut maker = Maker::new(
        vocab,
        &opts.kitchen,
        scene_json,
        opts.width,
        opts.height,
        opts.fps,
        &opts.espeak,
        opts.physics_hz,
        Some(opts.particles),
    )?;
    maker.speech = opts.spoken.then(SpokenStyle::training);

    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    // Every template in turn, in a seeded order, so a small set still covers them all.
    let mut order: Vec<&TaskTemplate> = Vec::new();
    let styles = styles(opts.videos);
    let mut videos = Vec::new();
    let mut skipped = Vec::new();
    let mut epic_rows = Vec::new();
    let mut youcook = serde_json::Map::new();
    let mut manifests: BTreeMap<&'static str, Vec<Clip>> = BTreeMap::new();
    let progress = Progress::new("making kitchen-bench", styles.len() as u64, "videos");
    for (index, &style) in styles.iter().enumerate() {
        if order.is_empty() {
            order = TEMPLATES.iter().collect();
            order.shuffle(&mut rng);
        }
        let template = order.pop().expect("refilled above");
        let id = format!("kb_{}_{index:03}", style.name());
        let mut vrng =
            ChaCha8Rng::seed_from_u64(opts.seed.wrapping_mul(1_000_003).wrapping_add(index as u64));
        let job = VideoJob {
            id: id.clone(),
            task: template.name,
            steps: template.steps,
            style,
            // The robot's reach is tight at some objects: smaller moves on each retry, the
            // kitchen's own placement last.
            jitters: &[0.012, 0.008, 0.005, 0.003, 0.0],
            drop_unused: true,
            camera: None,
            video: opts.out.join("videos").join(format!("{id}.mp4")),
            srt: opts.out.join("videos").join(format!("{id}.srt")),
            scene: Some(opts.out.join("scenes").join(format!("{id}.json"))),
            features: Some((
                opts.out.join("features").join(&id),
                format!("videos/{id}.mp4"),
            )),
        };
        let Some(made) = maker.make(&job, &mut vrng)? else {
            skipped.push(template.name.to_string());
            progress.inc(1);
            continue;
        };
        let MadeVideo {
            attempts,
            steps,
            spans,
            narrations,
            captions,
            duration,
            camera_name,
            subtitle_text,
            ..
        } = made;

        // Labels in each style's own layout.
        let class_steps = format_class_steps(&steps);
        let caption_text = captions.join(", ");
        let labelled = matches!(style, Style::Ego | Style::Inhouse);
        let captioned = matches!(style, Style::Web | Style::Inhouse);
        if labelled {
            for (k, step) in steps.iter().enumerate() {
                let (s, e) = spans[k];
                epic_rows.push(EpicRow {
                    video_id: id.clone(),
                    index: k,
                    start_secs: s,
                    stop_secs: e,
                    fps: opts.fps,
                    narration: narrations[k].clone(),
                    step: step.clone(),
                });
            }
        }
        if captioned {
            let annotations: Vec<serde_json::Value> = captions
                .iter()
                .enumerate()
                .map(|(k, c)| serde_json::json!({"segment": [spans[k].0, spans[k].1], "id": k, "sentence": c}))
                .collect();
            youcook.insert(
                id.clone(),
                serde_json::json!({
                    "duration": duration,
                    "subset": if style == Style::Web { "training" } else { "validation" },
                    "recipe_type": template.name,
                    "url": format!("videos/{id}.mp4"),
                    "annotations": annotations,
                }),
            );
        }
        let clip = Clip {
            id: id.clone(),
            video_id: id.clone(),
            start_secs: 0.0,
            end_secs: duration,
            features: Some(FeaturePaths {
                dir: Some(format!("features/{id}")),
                ..FeaturePaths::default()
            }),
            subtitle: Some(subtitle_text.clone()),
            actions: labelled.then(|| class_steps.clone()),
            caption: captioned.then(|| caption_text.clone()),
            split: Some(style.name().into()),
            domain: format!("kitchen-bench-{}", style.name()),
        };
        manifests.entry(style.name()).or_default().push(clip);

        // The lesson: the video, its subtitles and scene, and one segment of the whole task.
        let lesson_dir = opts.out.join("lessons").join(&id);
        std::fs::create_dir_all(&lesson_dir)
            .map_err(|e| FileError::new(&lesson_dir, "cannot create the folder", e))?;
        let lesson = Lesson {
            format: LESSON_FORMAT.into(),
            video: Some(format!("../../videos/{id}.mp4")),
            audio: None,
            subtitles: Some(format!("../../videos/{id}.srt")),
            scene: Some(format!("../../scenes/{id}.json")),
            segments: vec![Segment {
                start_secs: 0.0,
                end_secs: duration,
                steps: steps.iter().map(StepEntry::manual).collect(),
                caption: Some(caption_text.clone()),
                subtitle: None,
            }],
            metadata: Metadata {
                title: Some(format!("{} ({})", template.name, style.name())),
                author: Some("sous kitchen-bench".into()),
                language: Some("en".into()),
                created: None,
                extra: BTreeMap::from([
                    ("task".to_string(), serde_json::json!(template.name)),
                    ("style".to_string(), serde_json::json!(style.name())),
                ]),
            },
        };
        let json = lesson.to_json().map_err(|e| stage(&id)(e.to_string()))?;
        fsutil::write_atomic(
            &lesson_dir.join("lesson.json"),
            json.as_bytes(),
            AtomicOptions::default(),
        )?;

        tracing::info!(id, template = template.name, duration, "made");
        progress.inc(1);
        videos.push(VideoEntry {
            id,
            style,
            template: template.name.into(),
            steps: class_steps,
            camera: camera_name,
            duration_secs: duration,
            attempts,
        });
    }

    write_epic_csv(
        &opts.out.join("annotations/EPIC_100_kitchen_bench.csv"),
        &epic_rows,
    )?;
    let yc = serde_json::json!({ "database": youcook });
    let yc_text =
        serde_json::to_string_pretty(&yc).map_err(|e| stage("youcookii")(e.to_string()))? + "\n";
    fsutil::write_atomic(
        &opts.out.join("annotations/youcookii_kitchen_bench.json"),
        yc_text.as_bytes(),
        AtomicOptions::default(),
    )?;
    let mut counts = BTreeMap::new();
    for style in [Style::Ego, Style::Web, Style::Inhouse] {
        let clips = manifests.remove(style.name()).unwrap_or_default();
        counts.insert(style.name().to_string(), clips.len());
        write_manifest(&opts.out.join(format!("{}.jsonl", style.name())), &clips)
            .map_err(|e| stage(style.name())(e.to_string()))?;
    }
    let summary = Summary {
        format: "sous.bench-data/1",
        seed: opts.seed,
        videos,
        counts,
        skipped,
        templates: TEMPLATES.len(),
        width: opts.width,
        height: opts.height,
        fps: opts.fps,
        spoken: opts.spoken,
    };
    let text = serde_json::to_string_pretty(&summary)
        .map_err(|e| stage("bench-data.json")(e.to_string()))?
        + "\n";
    fsutil::write_atomic(
        &opts.out.join("bench-data.json"),
        text.as_bytes(),
        AtomicOptions::default(),
    )?;
    Ok(summary)
}

/// What `sous bench-data lessons` makes.
#[derive(Debug, Clone)]
pub struct SampleOptions {
    /// The folder the lessons go in, one folder each (assets/lessons).
    pub out: PathBuf,
    /// The kitchen whose own tasks and placement the lessons show.
    pub kitchen: PathBuf,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub espeak: PathBuf,
}

/// The sample lessons: the kitchen's own tasks.
const SAMPLE_TASKS: &[(&str, &str)] = &[
    ("cereal", "Cereal with milk"),
    ("coffee", "Coffee with milk"),
    ("drinks", "Juices on the tray"),
];

/// The path of `to` as seen from the folder `from`, both made absolute.
fn relative_path(from: &Path, to: &Path) -> Option<String> {
    let from = from.canonicalize().ok()?;
    let to = to.canonicalize().ok()?;
    let a: Vec<_> = from.components().collect();
    let b: Vec<_> = to.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut parts: Vec<String> = vec!["..".into(); a.len() - common];
    parts.extend(
        b[common..]
            .iter()
            .map(|c| c.as_os_str().to_string_lossy().into_owned()),
    );
    Some(parts.join("/"))
}

/// Makes the kitchen's own tasks into lessons, made the way kitchen-bench's videos are
/// (planned, simulated, rendered from the front camera, narrated by espeak-ng with free
/// captions): `out/<task>/` holds `<task>.mp4` (with its sound), `subtitles.srt` and
/// `lesson.json`, a segment per step with its caption and its step as written by a person,
/// the kitchen's scene named `sous:kitchen` (another kitchen relative to the lesson). `sous generate` then writes the model's
/// steps. Returns the lesson folders.
pub fn sample_lessons(
    vocab: &Vocabulary,
    opts: &SampleOptions,
) -> Result<Vec<PathBuf>, GenerateError> {
    speak(&opts.espeak, "ready", "en-us", 170)?;
    let kitchen_text = fsutil::read_text(&opts.kitchen, crate::limits::SCENE)?;
    let kitchen: serde_json::Value = fsutil::parse_json(&kitchen_text)
        .map_err(|e| stage(opts.kitchen.display().to_string())(e.to_string()))?;
    let kitchen_scene = Scene::load(&opts.kitchen, vocab)
        .map_err(|e| stage(opts.kitchen.display().to_string())(e.to_string()))?;
    let mut maker = Maker::new(
        vocab,
        &opts.kitchen,
        kitchen,
        opts.width,
        opts.height,
        opts.fps,
        &opts.espeak,
        SimOptions::default().hz,
        None,
    )?;
    let mut made = Vec::new();
    let progress = Progress::new(
        "making the sample lessons",
        SAMPLE_TASKS.len() as u64,
        "lessons",
    );
    for (index, &(name, title)) in SAMPLE_TASKS.iter().enumerate() {
        let task = kitchen_scene.task(name).ok_or_else(|| {
            stage(opts.kitchen.display().to_string())(format!("has no task '{name}'"))
        })?;
        let steps: Vec<&str> = task.steps.split(',').map(str::trim).collect();
        let dir = opts.out.join(name);
        std::fs::create_dir_all(&dir)
            .map_err(|e| FileError::new(&dir, "cannot create the folder", e))?;
        let job = VideoJob {
            id: name.to_string(),
            task: name,
            steps: &steps,
            style: Style::Inhouse,
            jitters: &[0.0],
            drop_unused: false,
            camera: Some(CameraPreset::Front),
            video: dir.join(format!("{name}.mp4")),
            srt: dir.join("subtitles.srt"),
            scene: None,
            features: None,
        };
        let mut vrng =
            ChaCha8Rng::seed_from_u64(opts.seed.wrapping_mul(1_000_003).wrapping_add(index as u64));
        let video = maker.make(&job, &mut vrng)?.ok_or_else(|| {
            stage(name)(format!(
                "the robot cannot do '{}' in {}",
                task.steps,
                opts.kitchen.display()
            ))
        })?;
        // A segment per step, from its cue's start to the next one's, at the times the
        // subtitle file holds (milliseconds): every cue lies in exactly one segment.
        let cues = crate::media::subtitles::read(&job.srt)
            .map_err(|e| stage(job.srt.display().to_string())(e.to_string()))?;
        let cues = cues.cues();
        let n = video.steps.len();
        if cues.len() != n {
            return Err(stage(job.srt.display().to_string())(format!(
                "{} cues for {n} steps",
                cues.len()
            )));
        }
        let duration = (video.duration * 1000.0).round() / 1000.0;
        let segments = (0..n)
            .map(|k| Segment {
                start_secs: if k == 0 { 0.0 } else { cues[k].start_secs },
                end_secs: if k + 1 == n {
                    duration.max(cues[k].end_secs)
                } else {
                    cues[k + 1].start_secs
                },
                steps: vec![StepEntry::manual(&video.steps[k])],
                caption: Some(video.captions[k].clone()),
                subtitle: None,
            })
            .collect();
        // sous's own kitchen by its name (`sous:kitchen`), which holds wherever the lesson is
        // copied; another kitchen relative to the lesson.
        let scene = crate::paths::bundled_reference(&opts.kitchen)
            .map_or_else(|| relative_path(&dir, &opts.kitchen), Some)
            .ok_or_else(|| {
                stage(dir.display().to_string())(format!(
                    "cannot name {} relative to the lesson",
                    opts.kitchen.display()
                ))
            })?;
        let lesson = Lesson {
            format: LESSON_FORMAT.into(),
            video: Some(format!("{name}.mp4")),
            audio: None,
            subtitles: Some("subtitles.srt".into()),
            scene: Some(scene),
            segments,
            metadata: Metadata {
                title: Some(title.into()),
                author: Some("sous sample lessons".into()),
                language: Some("en".into()),
                created: None,
                extra: BTreeMap::from([("task".to_string(), serde_json::json!(name))]),
            },
        };
        let json = lesson.to_json().map_err(|e| stage(name)(e.to_string()))?;
        fsutil::write_atomic(
            &dir.join("lesson.json"),
            json.as_bytes(),
            AtomicOptions::default(),
        )?;
        tracing::info!(name, duration = video.duration, "made");
        progress.inc(1);
        made.push(dir);
    }
    Ok(made)
}

struct EpicRow {
    video_id: String,
    index: usize,
    start_secs: f64,
    stop_secs: f64,
    fps: f64,
    narration: String,
    step: crate::steps::Step,
}

/// The steps in EPIC-100's annotation columns (`sous data epic` reads them back).
fn write_epic_csv(path: &Path, rows: &[EpicRow]) -> Result<(), GenerateError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let fail = |e: csv::Error| stage(path.display().to_string())(e.to_string());
    w.write_record(crate::lesson::export::EPIC_COLUMNS)
        .map_err(fail)?;
    for r in rows {
        let (nouns, ids) = epic_noun_lists(&r.step);
        let first = &r.step.nouns[0];
        w.write_record([
            format!("{}_{}", r.video_id, r.index),
            "K01".to_string(),
            r.video_id.clone(),
            epic_timestamp(r.start_secs),
            epic_timestamp(r.start_secs),
            epic_timestamp(r.stop_secs),
            ((r.start_secs * r.fps) as u64 + 1).to_string(),
            ((r.stop_secs * r.fps) as u64 + 1).to_string(),
            r.narration.clone(),
            r.step.verb.key.clone(),
            r.step.verb.id.to_string(),
            first.key.clone(),
            first.id.to_string(),
            nouns,
            ids,
        ])
        .map_err(fail)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| stage(path.display().to_string())(e.to_string()))?;
    fsutil::write_atomic(path, &bytes, AtomicOptions::default())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spoken_cues_say_each_step_in_the_training_families_only() {
        use crate::steps::Lexicon;
        let speech = SpokenStyle::training();
        let vocab = Vocabulary::kitchen();
        let lexicon = Lexicon::new(&vocab);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut cues, mut read_back) = (0, 0);
        for t in TEMPLATES {
            let mut previous: Option<String> = None;
            for step in t.steps {
                let short = narration(step, &mut rng);
                let cue = spoken_cue(&speech, previous.as_deref(), &short, &mut rng);
                let plain: String = cue
                    .to_lowercase()
                    .chars()
                    .filter(|c| !matches!(c, ',' | '.'))
                    .collect();
                for frame in ["going to", "want to", "let's", "go ahead and", "gonna"] {
                    assert!(!plain.contains(frame), "the held-out family: {cue}");
                }
                assert!(
                    plain.split_whitespace().next().is_some(),
                    "{step}: an empty cue"
                );
                cues += 1;
                let want = format_class_steps(&parse_steps(step, &vocab).unwrap());
                if format_class_steps(&lexicon.parse(&plain)) == want {
                    read_back += 1;
                }
                previous = Some(short);
            }
        }
        // Pronouns and quantities change some nouns; most cues still read back whole.
        assert!(read_back * 2 > cues, "{read_back} of {cues} cues read back");
        // The same seed says the same.
        let say = |seed| {
            spoken_cue(
                &speech,
                Some("put bowl down"),
                "pour milk into bowl",
                &mut ChaCha8Rng::seed_from_u64(seed),
            )
        };
        assert_eq!(say(4), say(4));
    }

    #[test]
    fn a_lesson_names_the_kitchen_relative_to_itself() {
        let dir = tempfile::tempdir().unwrap();
        let lesson = dir.path().join("assets/lessons/cereal");
        let scenes = dir.path().join("assets/scenes");
        std::fs::create_dir_all(&lesson).unwrap();
        std::fs::create_dir_all(&scenes).unwrap();
        std::fs::write(scenes.join("kitchen.json"), "{}").unwrap();
        assert_eq!(
            relative_path(&lesson, &scenes.join("kitchen.json")).as_deref(),
            Some("../../scenes/kitchen.json")
        );
        assert_eq!(relative_path(&lesson, &scenes.join("none.json")), None);
    }

    #[test]
    fn workbenches_keep_the_objects_a_task_uses() {
        let kitchen = serde_json::json!({
            "objects": [{"class": "bowl"}, {"class": "milk"}, {"class": "cup"}, {"class": "tray"}],
            "tasks": [{"name": "x"}]
        });
        let used: HashSet<String> = ["bowl".to_string()].into();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut dropped = 0;
        for _ in 0..20 {
            let w = workbench_scene(&kitchen, &used, &mut rng);
            let objects = w["objects"].as_array().unwrap();
            assert!(objects.iter().any(|o| o["class"] == "bowl"));
            dropped += 4 - objects.len();
            assert_eq!(w["tasks"], serde_json::json!([]));
        }
        // 3 unused objects, 60 % of them dropped on average.
        assert!((20..=50).contains(&dropped), "{dropped}");
    }

    #[test]
    fn styles_are_a_third_in_house_then_ego_and_web() {
        let s = styles(9);
        assert_eq!(s[..3], [Style::Inhouse; 3]);
        assert_eq!(s[3..5], [Style::Ego, Style::Web]);
        assert_eq!(
            styles(300).iter().filter(|s| **s == Style::Inhouse).count(),
            30
        );
    }
}
