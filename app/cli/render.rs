use std::path::PathBuf;

use clap::Args;

use super::print_json;
use super::vocab::VocabArgs;
use crate::motion::planner::Plan;
use crate::render::{Camera, Renderer, RobotVisuals, VideoWriter, frame_for, initial_state};
use crate::scene::Scene;
use crate::sim::{StateRecord, WorldState, replay};

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  sous render --scene assets/scenes/kitchen.json --camera front --size 1280x720 --out kitchen.png\n  \
sous render --scene assets/scenes/kitchen.json --plan plan.json --at 12.5 --camera head --out frame.png\n  \
sous render --scene assets/scenes/kitchen.json --camera workbench --size 1920x1080 --out photo.png --camera-out cam.json\n  \
sous render --scene assets/scenes/kitchen.json --sim states.jsonl --camera side --size 640x360 --video cereal.mp4 --fps 30\n\n\
Without --plan or --sim the robot stands at its home configuration. Headless machines render on\n\
Mesa's software Vulkan (Debian: mesa-vulkan-drivers); WGPU_BACKEND=vulkan|gl picks the backend."
)]
pub struct RenderArgs {
    /// The scene (sous.scene/1), or `sous:kitchen` for the bundled kitchen.
    #[arg(long, value_parser = super::scene_arg)]
    scene: PathBuf,
    /// Show a plan (`sous plan --out`) replayed without physics.
    #[arg(long, conflicts_with = "sim")]
    plan: Option<PathBuf>,
    /// Show a simulation record (`sous simulate --record`).
    #[arg(long)]
    sim: Option<PathBuf>,
    /// The time shown in a still (seconds).
    #[arg(long, default_value_t = 0.0, conflicts_with = "video")]
    at: f64,
    /// A preset (front, side, top, head, or workbench: the robot's camera above the table's
    /// far edge, looking down at it) or an orbit `YAW,PITCH,DIST` (degrees, degrees, metres).
    #[arg(long, default_value = "front", allow_hyphen_values = true)]
    camera: String,
    /// Image size, `WIDTHxHEIGHT`.
    #[arg(long, default_value = "1280x720")]
    size: String,
    /// Write a still image (PNG).
    #[arg(long, required_unless_present = "video", conflicts_with = "video")]
    out: Option<PathBuf>,
    /// Also write the camera (`sous.camera/1`: intrinsics for the image size, and the
    /// camera's pose), for `sous tags detect` and `sous scene locate`.
    #[arg(long, value_name = "CAM.json")]
    camera_out: Option<PathBuf>,
    /// Write a video (MP4, H.264 through the ffmpeg program).
    #[arg(long)]
    video: Option<PathBuf>,
    /// Frames per second of the video.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Start of the video (seconds).
    #[arg(long = "from", default_value_t = 0.0)]
    from_secs: f64,
    /// End of the video (seconds; default: the end of the plan or record).
    #[arg(long = "to")]
    to_secs: Option<f64>,
    #[command(flatten)]
    vocab: VocabArgs,
    /// Print what was written as JSON.
    #[arg(long)]
    json: bool,
}

enum Source {
    Home(WorldState),
    Plan(Box<Plan>),
    Record(StateRecord),
}

pub(super) fn parse_size(text: &str) -> anyhow::Result<(u32, u32)> {
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse::<u32>().ok()?, h.trim().parse::<u32>().ok()?)));
    match parsed {
        Some((w, h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => anyhow::bail!("--size '{text}': write WIDTHxHEIGHT in pixels, like 1280x720"),
    }
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let (width, height) = parse_size(&args.size)?;
    let vocab = args.vocab.load()?;
    let scene = Scene::load(&args.scene, &vocab)?;
    let robot = crate::motion::workbench::load_robot(&scene, &args.scene)?;
    let camera = Camera::parse(&args.camera, &scene)?;
    let source = match (&args.plan, &args.sim) {
        (Some(p), _) => Source::Plan(Box::new(Plan::load(p)?)),
        (None, Some(r)) => Source::Record(StateRecord::load(r)?),
        (None, None) => Source::Home(initial_state(&scene, &robot)?),
    };
    let state_at = |t: f64| -> anyhow::Result<WorldState> {
        Ok(match &source {
            Source::Home(s) => s.clone(),
            Source::Plan(plan) => replay::state_at(&scene, &robot, plan, t, 7)
                .map_err(|e| anyhow::anyhow!("{}: {e}", args.scene.display()))?,
            Source::Record(record) => record.at(t).clone(),
        })
    };
    if let Some(path) = &args.camera_out {
        camera.model(width, height).save(path)?;
    }
    let visuals = RobotVisuals::new(&robot);
    for w in visuals.warnings() {
        eprintln!("warning: {w}");
    }
    let mut renderer = Renderer::new_headless()?;
    tracing::info!("rendering on {}", renderer.adapter_info());

    if let Some(out) = &args.out {
        let (frame, warnings) = frame_for(&scene, &robot, &visuals, &state_at(args.at)?, camera);
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        let image = renderer.render_rgba(&frame, width, height)?;
        super::write_png(out, &image)?;
        if args.json {
            print_json(&serde_json::json!({
                "out": out, "width": width, "height": height, "at_secs": args.at,
                "adapter": renderer.adapter_info(),
            }))?;
        } else {
            println!(
                "wrote {} ({width}x{height}, t = {} s)",
                out.display(),
                args.at
            );
        }
        return Ok(());
    }

    let Some(video) = &args.video else {
        anyhow::bail!("give --out or --video");
    };
    /// How long a clip may go on past the end of what it shows.
    const HOLD_SECS: f64 = 60.0;
    if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 240.0) {
        anyhow::bail!("--fps must be in (0, 240], got {}", args.fps);
    }
    let end = match &source {
        Source::Home(_) => 0.0,
        Source::Plan(plan) => plan.duration_secs(),
        Source::Record(record) => record.duration_secs(),
    };
    let to = args.to_secs.unwrap_or(end);
    if !(args.from_secs.is_finite()
        && to.is_finite()
        && args.from_secs >= 0.0
        && to > args.from_secs)
    {
        anyhow::bail!(
            "--from {} --to {to}: the clip needs 0 <= from < to (the source lasts {end:.2} s)",
            args.from_secs
        );
    }
    // Past its end the source holds still: a minute of that is the most a clip may add, so
    // a mistyped --to cannot start hours of rendering.
    let latest = end + HOLD_SECS;
    if to > latest {
        anyhow::bail!(
            "--to {to}: the source lasts {end:.2} s, and a clip may go on at most {HOLD_SECS} s past its end"
        );
    }
    let frames = ((to - args.from_secs) * args.fps).round().max(1.0) as u64;
    let started = std::time::Instant::now();
    let mut writer = VideoWriter::create(video, width, height, args.fps)?;
    let mut warned = false;
    let progress = crate::progress::Progress::new("rendering", frames, "frames");
    for i in 0..frames {
        let t = args.from_secs + i as f64 / args.fps;
        let (frame, warnings) = frame_for(&scene, &robot, &visuals, &state_at(t)?, camera);
        if !warned {
            for w in &warnings {
                eprintln!("warning: {w}");
            }
            warned = true;
        }
        writer.write_frame(&renderer.render_rgba(&frame, width, height)?)?;
        progress.inc(1);
    }
    progress.finish();
    let path = writer.finish()?;
    let secs = started.elapsed().as_secs_f64();
    if args.json {
        print_json(&serde_json::json!({
            "video": path, "width": width, "height": height, "fps": args.fps, "frames": frames,
            "from_secs": args.from_secs, "to_secs": to, "render_fps": frames as f64 / secs,
            "adapter": renderer.adapter_info(),
        }))?;
    } else {
        println!(
            "wrote {} ({frames} frames, {width}x{height} at {} fps; {:.1} frames/s)",
            path.display(),
            args.fps,
            frames as f64 / secs
        );
    }
    Ok(())
}
