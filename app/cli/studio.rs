use std::path::PathBuf;
use std::time::Instant;

use anyhow::bail;
use clap::Args;

use super::print_json;
use crate::bundle::{Bundle, bundled_model, default_models_dir};
use crate::session::Command;
use crate::session::recent::default_recent_file;
use crate::session::rehearsal::Scope;
use crate::ui::headless::HeadlessRenderer;
use crate::ui::{Studio, StudioOptions};

/// The bundled lessons, scene and model (see [`crate::bundle`]).
pub fn bundle() -> anyhow::Result<&'static Bundle> {
    crate::bundle::get().map_err(|e| crate::bundle::BundleError::again(e).into())
}

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  sous studio assets/lessons/cereal\n  \
sous studio my-lesson/ --model models/mt\n  \
sous studio assets/lessons/cereal --bench-frames 600 --json\n  \
sous studio assets/lessons/cereal --capture window.png\n\n\
Without a display (DISPLAY / WAYLAND_DISPLAY) the window cannot open: use `sous screenshot`.")]
pub struct StudioArgs {
    /// The lesson (its folder or lesson.json); the bundled sample lesson by default.
    lesson: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
    /// Play the video with the preview for N frames, print frame-time percentiles, close.
    #[arg(long)]
    bench_frames: Option<usize>,
    /// Once the lesson is drawn and its background work (planning, simulation) is done,
    /// save the window's own pixels to this PNG and close.
    #[arg(long, value_name = "PNG", conflicts_with = "bench_frames")]
    capture: Option<PathBuf>,
    /// Print the --bench-frames or --capture result as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct CommonArgs {
    /// The model Generate uses (a `sous train` output); models/default when bundled.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Another copy of the EPIC-KITCHENS-100 class lists (a folder with
    /// EPIC_100_verb_classes.csv and EPIC_100_noun_classes.csv); default: the shipped ones.
    #[arg(long, value_name = "DIR", env = crate::steps::EPIC_DIR_ENV)]
    epic_dir: Option<PathBuf>,
    /// No sound output.
    #[arg(long)]
    mute: bool,
    /// Whisper weights for speech to text in teacher mode: a folder with config.json,
    /// model.safetensors and tokenizer.json (e.g. openai/whisper-tiny.en).
    #[arg(long)]
    whisper: Option<PathBuf>,
    /// Where "Fine-tune on my corrections" writes its models (default: sous's data folder).
    #[arg(long)]
    models_dir: Option<PathBuf>,
}

impl CommonArgs {
    fn options(&self, lesson: Option<PathBuf>, recent: bool) -> anyhow::Result<StudioOptions> {
        let lesson = match lesson {
            Some(l) => l,
            None => bundle()?.sample_lesson(),
        };
        Ok(StudioOptions {
            lesson,
            // `--model`, else the model the studio last switched to, else the bundled one.
            model: self
                .model
                .clone()
                .or_else(|| {
                    let root = self.models_dir.clone().or_else(default_models_dir)?;
                    crate::session::finetune::remembered_model(&root)
                })
                .or_else(bundled_model),
            audio: !self.mute,
            epic_dir: self.epic_dir.clone(),
            recent_file: if recent { default_recent_file() } else { None },
            settings_file: if recent {
                crate::settings::default_settings_file()
            } else {
                None
            },
            default_scene: bundle().ok().map(Bundle::kitchen),
            whisper: self.whisper.clone(),
            models_dir: self.models_dir.clone().or_else(default_models_dir),
            bundled_model: bundled_model(),
        })
    }
}

pub fn run_studio(args: Option<StudioArgs>, started: Instant) -> anyhow::Result<()> {
    let args = args.unwrap_or(StudioArgs {
        lesson: None,
        common: CommonArgs {
            model: None,
            epic_dir: crate::steps::Vocabulary::env_dir(),
            mute: false,
            whisper: None,
            models_dir: None,
        },
        bench_frames: None,
        capture: None,
        json: false,
    });
    if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        bail!(
            "no display (DISPLAY and WAYLAND_DISPLAY are unset): the studio needs a desktop session; \
`sous screenshot` draws it without one, and `xvfb-run sous studio` runs it on a virtual display"
        );
    }
    if args.bench_frames == Some(0) {
        bail!("--bench-frames must be at least 1");
    }
    let options = args.common.options(args.lesson, true)?;
    let outcome = crate::ui::run_window(options, args.bench_frames, args.capture, started)
        .map_err(anyhow::Error::msg)?;
    if let Some(c) = outcome.capture {
        if args.json {
            print_json(&c)?;
        } else {
            println!(
                "wrote {} ({}x{}, the window drawn on {})",
                c.out.display(),
                c.width,
                c.height,
                c.adapter
            );
        }
    }
    if let Some(s) = outcome.frames {
        if args.json {
            print_json(&s)?;
        } else {
            println!(
                "{} frames on {}: p50 {:.1} ms, p90 {:.1} ms, p99 {:.1} ms, max {:.1} ms ({:.1} fps); first frame after {:.0} ms; the preview played {:.2}x real time",
                s.frames,
                s.adapter,
                s.p50_ms,
                s.p90_ms,
                s.p99_ms,
                s.max_ms,
                s.fps_mean,
                s.startup_to_first_frame_ms,
                s.preview_real_time
            );
        }
    }
    Ok(())
}

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  sous screenshot --out studio.png\n  \
sous screenshot assets/lessons/cereal --at 5.5 --segment 2 --size 1600x1000 --out shot.png\n\n\
Draws the whole studio offscreen (no window, no display needed) after its background work\n\
(planning, simulation) has finished. Headless machines draw on Mesa's software Vulkan.")]
pub struct ScreenshotArgs {
    /// The lesson; the bundled sample lesson by default.
    lesson: Option<PathBuf>,
    /// The video time shown (seconds).
    #[arg(long, default_value_t = 0.0)]
    at: f64,
    /// The segment selected (1-based); the one at --at by default.
    #[arg(long)]
    segment: Option<usize>,
    /// Preview the whole lesson instead of the selected segment.
    #[arg(long)]
    whole_lesson: bool,
    /// The preview's time (seconds into the plan).
    #[arg(long, default_value_t = 0.0)]
    preview_at: f64,
    /// Show the keyboard help overlay.
    #[arg(long)]
    help_overlay: bool,
    /// Window size, `WIDTHxHEIGHT` in logical pixels.
    #[arg(long, default_value = "1440x900")]
    size: String,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    common: CommonArgs,
    /// Print what was written as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run_screenshot(args: ScreenshotArgs) -> anyhow::Result<()> {
    let (width, height) = super::render::parse_size(&args.size)?;
    let max = crate::render::MAX_FRAME_SIZE;
    if width > max || height > max {
        bail!("--size {width}x{height}: the window may be at most {max} pixels on a side");
    }
    if !(args.at.is_finite() && args.at >= 0.0) {
        bail!("--at must be a time in seconds >= 0, got {}", args.at);
    }
    let mut options = args.common.options(args.lesson, false)?;
    options.audio = false;
    let mut studio = Studio::new(options);
    let segments = studio.session.doc.lesson().segments.len();
    if let (Some(e), Some(_)) = (&studio.session.open_error, args.segment) {
        bail!("{e}");
    }
    let selected = match args.segment {
        Some(0) => bail!("--segment counts from 1"),
        Some(n) if n > segments => bail!("--segment {n}: the lesson has {segments} segments"),
        Some(n) => Some(n - 1),
        None => studio
            .session
            .doc
            .lesson()
            .segments
            .iter()
            .position(|s| args.at >= s.start_secs && args.at < s.end_secs)
            .or(studio.session.selected),
    };
    if let Some(i) = selected {
        studio.session.apply(Command::Select(i));
    }
    studio.session.apply(Command::Seek(args.at));
    studio.view.show_help = args.help_overlay;
    if args.whole_lesson {
        studio.session.apply(Command::SetScope(Scope::Lesson));
    }
    let mut renderer = HeadlessRenderer::new().map_err(anyhow::Error::msg)?;
    // A first pass starts the background work; the preview time is set once it is planned.
    renderer
        .screenshot(&mut studio, width, height, 2)
        .map_err(anyhow::Error::msg)?;
    studio.wait_background();
    studio.session.apply(Command::PreviewSeek(args.preview_at));
    let image = renderer
        .screenshot(&mut studio, width, height, 3)
        .map_err(anyhow::Error::msg)?;
    super::write_png(&args.out, &image)?;
    // The picture shows the studio's message; a script must still be able to tell.
    if let Some(e) = &studio.session.open_error {
        bail!(
            "{e} (the lesson could not be opened; {} shows the studio's message)",
            args.out.display()
        );
    }
    if args.json {
        print_json(&serde_json::json!({
            "out": args.out, "width": image.width(), "height": image.height(),
            "at_secs": args.at, "segment": selected.map(|s| s + 1),
            "messages": studio.session.notices.texts(),
        }))?;
    } else {
        println!(
            "wrote {} ({}x{})",
            args.out.display(),
            image.width(),
            image.height()
        );
    }
    Ok(())
}
