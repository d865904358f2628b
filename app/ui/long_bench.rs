//! `sous bench studio`: the studio on a long lesson, drawn offscreen frame by frame at the
//! pace of a 60 Hz display: the time to open, the frame times while playing (the whole
//! video on the timeline, and 10 s on screen), the latency of seeks to random times, and the
//! peak memory of the process.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::headless::HeadlessRenderer;
use super::studio::Studio;
use crate::lesson::{Lesson, LoadedLesson, Provenance, Segment, StepEntry};
use crate::session::{Command, StudioOptions};

/// What to measure.
#[derive(Debug, Clone)]
pub struct LongBenchOptions {
    pub lesson: PathBuf,
    /// Frames played in each view.
    pub frames: usize,
    pub seeks: usize,
    pub width: u32,
    pub height: u32,
    pub seed: u64,
    /// The bundled kitchen (the arm preview).
    pub scene: Option<PathBuf>,
}

/// Percentiles of a set of times, in milliseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Times {
    pub count: usize,
    pub p50_ms: f64,
    pub p90_ms: f64,
    pub max_ms: f64,
}

impl Times {
    fn of(secs: &[f64]) -> Self {
        let v = super::sorted_ms(secs);
        let pick = |q: f64| super::quantile(&v, q);
        Self {
            count: v.len(),
            p50_ms: pick(0.5),
            p90_ms: pick(0.9),
            max_ms: pick(1.0),
        }
    }
}

/// What `sous bench studio` measured.
#[derive(Debug, Clone, Serialize)]
pub struct LongBench {
    pub lesson: PathBuf,
    pub video: Option<String>,
    pub duration_secs: f64,
    pub segments: usize,
    pub adapter: String,
    /// From nothing to the first frame drawn with the video's first picture.
    pub open_ms: f64,
    /// Until the waveform of the whole sound track was read (in the background).
    pub waveform_ms: Option<f64>,
    /// Frame times while playing, the whole video on the timeline.
    pub playing: Times,
    /// Video frames shown while playing, of those due.
    pub video_frames_shown: u64,
    pub video_frames_due: u64,
    /// Frame times while playing at 10 s per screen.
    pub zoomed: Times,
    /// From a seek to a random time to the frame at that time on screen.
    pub seek: Times,
    /// The process's peak resident memory (VmHWM), MB.
    pub peak_rss_mb: Option<f64>,
}

/// A lesson for the benchmark: `segments` segments of 4 s spread over the video's length,
/// two steps each, beside the video as `<video>.bench.lesson.json`.
pub fn write_long_lesson(video: &Path, segments: usize) -> anyhow::Result<PathBuf> {
    let probe = crate::media::probe(video)?;
    let every = probe.duration_secs / segments.max(1) as f64;
    let mut lesson = Lesson::new();
    lesson.video = video.file_name().map(|n| n.to_string_lossy().into_owned());
    lesson.metadata.title = Some(format!(
        "{segments} segments over {:.0} s",
        probe.duration_secs
    ));
    let step = |s: &str| StepEntry::new(s.into(), Provenance::Manual, None);
    lesson.segments = (0..segments)
        .map(|k| Segment {
            start_secs: k as f64 * every,
            end_secs: (k as f64 * every + every.min(4.0)).min(probe.duration_secs),
            steps: vec![step("take bowl"), step("put bowl top")],
            caption: None,
            subtitle: None,
        })
        .collect();
    let stem = video.file_stem().unwrap_or_default().to_string_lossy();
    let path = video.with_file_name(format!("{stem}.bench.lesson.json"));
    LoadedLesson::new(path.clone(), lesson).save()?;
    Ok(path)
}

/// Runs the benchmark.
pub fn run(opts: &LongBenchOptions) -> anyhow::Result<LongBench> {
    const DT: f64 = 1.0 / 60.0;
    let started = Instant::now();
    let options = StudioOptions {
        lesson: opts.lesson.clone(),
        model: None,
        audio: false,
        epic_dir: None,
        recent_file: None,
        settings_file: None,
        default_scene: opts.scene.clone(),
        whisper: None,
        models_dir: None,
        bundled_model: None,
    };
    let mut studio = Studio::new(options);
    let mut renderer = HeadlessRenderer::new().map_err(anyhow::Error::msg)?;
    let (w, h) = (opts.width, opts.height);
    renderer
        .frame(&mut studio, w, h, DT)
        .map_err(anyhow::Error::msg)?;
    studio.wait_video();
    renderer
        .frame(&mut studio, w, h, DT)
        .map_err(anyhow::Error::msg)?;
    let open_ms = started.elapsed().as_secs_f64() * 1e3;
    let duration = studio.session.duration_secs();

    // Playing, at the pace of the display: each frame's work is timed, then the rest of
    // its 1/60 s is waited out.
    let play = |studio: &mut Studio, renderer: &mut HeadlessRenderer| -> anyhow::Result<Vec<f64>> {
        let mut times = Vec::with_capacity(opts.frames);
        for _ in 0..opts.frames {
            let t = Instant::now();
            renderer
                .frame(studio, w, h, DT)
                .map_err(anyhow::Error::msg)?;
            let took = t.elapsed();
            times.push(took.as_secs_f64());
            if let Some(rest) = Duration::from_secs_f64(DT).checked_sub(took) {
                std::thread::sleep(rest);
            }
        }
        Ok(times)
    };
    let start_at = duration * 0.3;
    studio.session.apply(Command::Seek(start_at));
    studio.wait_video();
    let shown_before = studio.video.as_ref().map_or(0, |v| v.frames_shown);
    studio.session.apply(Command::SetPlaying(true));
    let playing = play(&mut studio, &mut renderer)?;
    let played = studio.session.clock.position_secs() - start_at;
    let shown = studio.video.as_ref().map_or(0, |v| v.frames_shown) - shown_before;
    let fps = studio.session.video.as_ref().map_or(0.0, |v| v.probe.fps);
    let t = studio.session.clock.position_secs();
    // 10 s on screen: fit adds a tenth on each side.
    studio.timeline.fit(t, t + 10.0 / 1.2, duration);
    let zoomed = play(&mut studio, &mut renderer)?;
    studio.session.apply(Command::SetPlaying(false));

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
    let mut seeks = Vec::with_capacity(opts.seeks);
    for _ in 0..opts.seeks {
        let target = rng.random_range(0.0..duration);
        let t = Instant::now();
        studio.session.apply(Command::Seek(target));
        studio.wait_video();
        renderer
            .frame(&mut studio, w, h, DT)
            .map_err(anyhow::Error::msg)?;
        seeks.push(t.elapsed().as_secs_f64());
    }
    let waveform_ms = {
        studio.session.wait_background();
        Some(started.elapsed().as_secs_f64() * 1e3)
    };
    Ok(LongBench {
        lesson: opts.lesson.clone(),
        video: studio.session.video.as_ref().map(|v| {
            format!(
                "{}x{} {:.3} fps {} ({})",
                v.probe.width,
                v.probe.height,
                v.probe.fps,
                v.probe.video_codec,
                v.path.display()
            )
        }),
        duration_secs: duration,
        segments: studio.session.doc.lesson().segments.len(),
        adapter: renderer.adapter(),
        open_ms,
        waveform_ms,
        playing: Times::of(&playing),
        video_frames_shown: shown,
        video_frames_due: (played * fps).round() as u64,
        zoomed: Times::of(&zoomed),
        seek: Times::of(&seeks),
        peak_rss_mb: crate::progress::peak_rss_mb(),
    })
}
