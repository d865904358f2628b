//! The command line: argument parsing (clap), logging, exit codes and output.
//!
//! Exit codes: 0 ok, 1 bad data or a failed job, 2 usage error.

mod bench;
mod data;
mod desktop;
mod dmp;
mod export;
mod features;
mod lesson;
mod media;
mod metrics;
mod model;
mod plan;
mod render;
mod robot;
mod scene;
mod simulate;
mod studio;
mod subtitles;
mod tags;
mod transcribe;
mod vocab;

use std::io::Write;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use serde::Serialize;

/// sous turns cooking instruction videos into robot action sequences.
#[derive(Debug, Parser)]
#[command(
    name = "sous",
    version,
    about,
    long_about = None,
    propagate_version = true,
    after_help = "Without a command, sous opens the studio on the bundled sample lesson.\n\n\
Segments and steps are numbered from 1 in what sous prints and in --segment, as the studio\n\
numbers them; in JSON output, `index` and `segment` fields are positions from 0."
)]
pub struct Cli {
    /// More log output (-v info, -vv debug, -vvv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// No progress bars, and no progress lines off a terminal.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Let lessons name files outside their folder (only for lessons you trust: a lesson
    /// could name any file of yours).
    #[arg(long, global = true)]
    allow_outside: bool,
    /// The pretrained text encoder's folder (all-MiniLM-L6-v2 in the Hugging Face layout)
    /// for models that read one; default SOUS_TEXT_ENCODER, else the data folder's
    /// text-encoder/all-MiniLM-L6-v2, where scripts/setup installs it (`sous paths`).
    #[arg(long, global = true, value_name = "DIR")]
    text_encoder: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect the verb and noun vocabulary (EPIC-KITCHENS-100 or the built-in one).
    #[command(subcommand)]
    Vocab(vocab::VocabCommand),
    /// Check a lesson and summarise it.
    #[command(subcommand)]
    Lesson(lesson::LessonCommand),
    /// Probe video files, and take frames and audio out of them.
    #[command(subcommand)]
    Media(media::MediaCommand),
    /// Extract the model's visual, audio and text features from videos and lessons.
    #[command(subcommand)]
    Features(features::FeaturesCommand),
    /// List the cues of an SRT or WebVTT file, or convert between the two.
    Subtitles(subtitles::SubtitlesArgs),
    /// Transcribe speech (a recording, a video's sound) into subtitle cues with Whisper.
    Transcribe(transcribe::TranscribeArgs),
    /// Build clip manifests (JSONL) from annotations and lessons.
    #[command(subcommand)]
    Data(data::DataCommand),
    /// Score hypotheses against references: BLEU-1/2, METEOR, WER, action error, task success.
    Metrics(metrics::MetricsArgs),
    /// Train the action-sequence model (baseline, multitask or weak supervision).
    Train(model::TrainArgs),
    /// Train a model's semantic classifier (for the weak mode).
    TrainClassifier(model::TrainClassifierArgs),
    /// Score a model on clips: BLEU-1/2, METEOR, WER, action error, task success.
    Eval(model::EvalArgs),
    /// Generate the steps of a lesson's segments with a model.
    Generate(model::GenerateArgs),
    /// Learn Dynamic Movement Primitives from demonstrations and run them.
    #[command(subcommand)]
    Dmp(dmp::DmpCommand),
    /// Inspect a robot (URDF): joints and links, forward and inverse kinematics.
    #[command(subcommand)]
    Robot(robot::RobotCommand),
    /// Check and list a workbench scene: objects, regions, the robot and the tasks.
    #[command(subcommand)]
    Scene(scene::SceneCommand),
    /// Find AprilTags in a photo (ids, corners, poses), and draw tags for printing.
    #[command(subcommand)]
    Tags(tags::TagsCommand),
    /// Plan steps in a scene: skill calls and a joint trajectory for the robot.
    Plan(plan::PlanArgs),
    /// Export a plan for the robot: ROS 2 JointTrajectory (YAML, JSON, MCAP) and CSV.
    #[command(subcommand)]
    Export(export::ExportCommand),
    /// Draw the kitchen (robot, objects, particles) to a PNG or an MP4, headless.
    Render(render::RenderArgs),
    /// Play a plan in the physics simulator and check whether its steps and task succeed.
    Simulate(simulate::SimulateArgs),
    /// Reproduce the paper's experiments: the text branch on EPIC-100 narrations.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Make kitchen-bench, the instruction videos the benchmarks train and test on.
    #[command(subcommand)]
    BenchData(bench::BenchDataCommand),
    /// Open the studio (the desktop app) on a lesson.
    Studio(studio::StudioArgs),
    /// Draw the whole studio to a PNG, offscreen (no window).
    Screenshot(studio::ScreenshotArgs),
    /// Add sous to the desktop's applications menu, as the opener of lesson files.
    #[command(subcommand)]
    Desktop(desktop::DesktopCommand),
    /// Where sous finds its bundled lessons and model, and where it keeps its own files.
    Paths(desktop::PathsArgs),
    /// Print a shell's completion script for sous (bash, zsh, fish, elvish, powershell).
    #[command(after_help = "Examples:
  sous completions bash > ~/.local/share/bash-completion/completions/sous
  sous completions zsh > ~/.zfunc/_sous
  sous completions fish > ~/.config/fish/completions/sous.fish")]
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Write sous's manual pages (roff): sous.1 and one a command, sous-plan.1, ...
    #[command(after_help = "Example:\n  sous man --out ~/.local/share/man/man1 && man sous")]
    Man {
        /// The folder to write them into (made if needed).
        #[arg(long)]
        out: std::path::PathBuf,
    },
}

/// Parses the arguments, runs the command and maps the outcome to an exit code.
pub fn run() -> ExitCode {
    let started = std::time::Instant::now();
    quiet_device_selection();
    crate::model::cpu::configure_threads();
    crate::render::heap::keep_c_heap();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(err) => {
            let _ = err.print();
            return if err.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    init_logging(cli.verbose);
    crate::progress::set_enabled(!cli.quiet);
    crate::paths::set_allow_outside(cli.allow_outside);
    crate::features::minilm::set_dir(cli.text_encoder.clone());
    let Some(command) = cli.command else {
        return finish(studio::run_studio(None, started));
    };
    if !matches!(command, Command::Studio(_) | Command::Screenshot(_)) {
        // Batch work: the studio runs for hours and should give memory back.
        crate::model::cpu::keep_freed_memory();
    }
    let result = match command {
        Command::Bench(cmd) => bench::run(cmd),
        Command::BenchData(cmd) => bench::run_data(cmd),
        Command::Studio(args) => studio::run_studio(Some(args), started),
        Command::Screenshot(args) => studio::run_screenshot(args),
        Command::Desktop(cmd) => desktop::run(cmd),
        Command::Paths(args) => desktop::run_paths(args),
        Command::Vocab(cmd) => vocab::run(cmd),
        Command::Lesson(cmd) => lesson::run(cmd),
        Command::Subtitles(args) => subtitles::run(args),
        Command::Transcribe(args) => transcribe::run(args),
        Command::Media(cmd) => media::run(cmd),
        Command::Features(cmd) => features::run(cmd),
        Command::Data(cmd) => data::run(cmd),
        Command::Metrics(args) => metrics::run(args),
        Command::Train(args) => model::run_train(args),
        Command::TrainClassifier(args) => model::run_train_classifier(args),
        Command::Eval(args) => model::run_eval(args),
        Command::Generate(args) => model::run_generate(args),
        Command::Dmp(cmd) => dmp::run(cmd),
        Command::Robot(cmd) => robot::run(cmd),
        Command::Scene(cmd) => scene::run(cmd),
        Command::Tags(cmd) => tags::run(cmd),
        Command::Plan(args) => plan::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Render(args) => render::run(args),
        Command::Export(cmd) => export::run(cmd),
        Command::Completions { shell } => {
            let mut cmd = <Cli as clap::CommandFactory>::command();
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut cmd, "sous", &mut script);
            write_stdout(&script)
        }
        Command::Man { out } => write_man_pages(&out),
    };
    finish(result)
}

/// Mesa's Vulkan device-selection layer asks the Wayland compositor which GPU draws the
/// desktop. Outside a desktop session (no `XDG_RUNTIME_DIR`: CI, ssh, a batch job) there is
/// none to ask, and libwayland prints "error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment." for every Vulkan instance. There the layer has nothing to choose by, so it
/// is switched off with its own switch (`NODEVICE_SELECT`); a desktop session keeps it.
fn quiet_device_selection() {
    let no_session =
        std::env::var_os("XDG_RUNTIME_DIR").is_none_or(|dir| !std::path::Path::new(&dir).is_dir());
    if no_session && std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: called first thing in `run`, before sous starts any thread.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

fn finish(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            tracing::debug!("{err:?}");
            eprintln!(
                "error: {}",
                crate::fsutil::printable_message(&err.to_string())
            );
            ExitCode::from(1)
        }
    }
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    // egui-wgpu warns that a software rasteriser is "a loss of performance": on a machine without
    // a GPU that is the expected adapter, so the warnings of wgpu and egui-wgpu need -v.
    let default = if verbose == 0 {
        "warn,wgpu_hal=error,wgpu_core=error,egui_wgpu=error,winit=error"
    } else {
        default
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
}

/// Writes an 8-bit image as a PNG file, atomically.
fn write_png<P>(
    path: &std::path::Path,
    image: &image::ImageBuffer<P, Vec<u8>>,
) -> anyhow::Result<()>
where
    P: image::Pixel<Subpixel = u8> + image::PixelWithColorType,
{
    Ok(crate::fsutil::write_png(path, image)?)
}

/// Prints a value as pretty JSON on stdout.
fn print_json<T: Serialize>(value: &T) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, value)?;
    writeln!(out)?;
    Ok(())
}

/// A `--scene` value: a scene file, or `sous:NAME` for a scene sous ships (`sous:kitchen`).
fn scene_arg(value: &str) -> Result<std::path::PathBuf, String> {
    let Some(name) = crate::paths::bundled_scene_name(value) else {
        return Ok(std::path::PathBuf::from(value));
    };
    crate::paths::bundled_scene(name).ok_or_else(|| crate::paths::no_bundled_scene(name))
}

/// Writes `sous.1` and a page for every command and subcommand (`sous-lesson-info.1`, ...)
/// into `out`, each atomically.
fn write_man_pages(out: &std::path::Path) -> anyhow::Result<()> {
    let output = crate::fsutil::OutputDir::create(out)?;
    let mut written = 0;
    let mut root = <Cli as clap::CommandFactory>::command().display_name("sous");
    // Global options and `sous plan`-style names reach every subcommand.
    root.build();
    let mut pending = vec![("sous".to_string(), root)];
    while let Some((name, cmd)) = pending.pop() {
        for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
            let full = format!("{name}-{}", sub.get_name());
            pending.push((full.clone(), sub.clone().display_name(full)));
        }
        let mut page = Vec::new();
        clap_mangen::Man::new(cmd).render(&mut page)?;
        crate::fsutil::write_atomic(
            &out.join(format!("{name}.1")),
            &page,
            crate::fsutil::AtomicOptions::default(),
        )?;
        written += 1;
    }
    output.keep();
    println!(
        "wrote {} into {}",
        crate::fsutil::counted(written, "manual page"),
        out.display()
    );
    Ok(())
}

/// Writes `bytes` to standard output; a reader that stopped reading (`| head`) is not an error.
fn write_stdout(bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

/// A number counted from 1 (`--segment 1` is the first), given as its position from 0.
fn from_one(value: &str) -> Result<usize, String> {
    match value.parse::<usize>() {
        Ok(0) => Err("segments are numbered from 1, as `sous lesson info` lists them".into()),
        Ok(n) => Ok(n - 1),
        Err(e) => Err(e.to_string()),
    }
}
