use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Subcommand, ValueEnum};
use serde::Serialize;

use super::print_json;
use super::vocab::VocabArgs;
use crate::fsutil::{AtomicOptions, write_atomic};
use crate::lesson::export::{self, DEFAULT_FPS};
use crate::lesson::{LESSON_FILE, Lesson, LoadedLesson, Provenance};
use crate::media::subtitles::{self, Cue, SubtitleFormat, SubtitleTrack};
use crate::steps::format_steps;

/// What `sous lesson export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// Every column of EPIC-KITCHENS-100's annotation files, one row a step, then sous's
    /// own columns (`sous lesson import` and `sous data epic` read it back).
    EpicCsv,
    /// The segments and their steps with class ids (`sous.steps/1`).
    Json,
    /// The steps as subtitles: one cue a segment (SubRip).
    Srt,
    /// The steps as subtitles: one cue a segment (WebVTT).
    Vtt,
}

/// What `sous lesson import` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ImportFormat {
    /// An EPIC-KITCHENS-100 annotation CSV, or sous's own EPIC CSV export.
    EpicCsv,
    /// YouCookII annotations (youcookii_annotations_trainval.json).
    Youcook,
    /// An SRT or WebVTT file (e.g. `sous transcribe`'s): one segment per cue, the file the
    /// lesson's subtitles and --audio its narration (a lesson from speech alone).
    Cues,
}

#[derive(Debug, Subcommand)]
pub enum LessonCommand {
    /// Check a lesson (format, times, steps against the vocabulary, subtitles, files) and
    /// list its segments.
    #[command(after_help = "Example:\n  sous lesson info assets/lessons/cereal --json")]
    Info {
        /// The lesson.json file or the folder that holds it.
        lesson: PathBuf,
        #[command(flatten)]
        vocab: VocabArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Write a lesson's segments and steps for other tools: EPIC-KITCHENS-100 CSV, JSON,
    /// or the steps as SRT/WebVTT subtitles.
    #[command(after_help = "Examples:
  sous lesson export assets/lessons/cereal --format epic-csv --out cereal.csv
  sous lesson export assets/lessons/cereal --format vtt --out cereal-steps.vtt

EPIC CSV frames are counted at the lesson video's frame rate (--fps when it has none).")]
    Export {
        /// The lesson.json file or the folder that holds it.
        lesson: PathBuf,
        /// What to write.
        #[arg(long, value_enum, default_value = "epic-csv")]
        format: ExportFormat,
        /// The file to write.
        #[arg(long)]
        out: PathBuf,
        /// The frame rate of the EPIC CSV's frames (default: the lesson video's, else 60).
        #[arg(long)]
        fps: Option<f64>,
        /// The EPIC CSV's video_id (default: the video file's name without extension).
        #[arg(long)]
        video_id: Option<String>,
        #[command(flatten)]
        vocab: VocabArgs,
    },
    /// Make a new lesson of a video: a folder with lesson.json, the video and the subtitles
    /// beside it (VIDEO.srt or VIDEO.vtt), and a scene (default the bundled kitchen).
    #[command(after_help = "Examples:
  sous lesson new pancakes.mp4 --out lessons/pancakes
  sous lesson new clip.mp4 --out lessons/clip --scene my-kitchen.json

The video and the subtitles are hard-linked into the folder where the file system allows,
else copied. Segments come next: `sous segment`, the studio, or `sous lesson import`.")]
    New {
        /// The video.
        video: PathBuf,
        /// The new lesson's folder (made; it must not hold a lesson yet).
        #[arg(long)]
        out: PathBuf,
        /// The lesson's workbench scene: a file, or `sous:NAME` for one sous ships.
        #[arg(long, default_value = "sous:kitchen", value_parser = super::scene_arg)]
        scene: PathBuf,
        #[command(flatten)]
        vocab: VocabArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Make a new lesson from annotations: the rows of one video of an EPIC-KITCHENS-100 CSV
    /// (or of sous's own export) or of YouCookII annotations become its segments and steps.
    #[command(after_help = "Examples:
  sous lesson import EPIC_100_validation.csv --format epic-csv --video P01_11.MP4 --out lessons/P01_11
  sous lesson import cereal.csv --format epic-csv --out lessons/cereal-copy
  sous lesson import narration.srt --format cues --audio narration.wav --task cereal --scene kitchen.json --out lessons/spoken

The video is the one whose file name (without extension) is the annotation's video_id, unless
--video-id names another. An existing lesson is never written over.")]
    Import {
        /// The annotation file.
        file: PathBuf,
        /// What the annotation file is.
        #[arg(long, value_enum, default_value = "epic-csv")]
        format: ImportFormat,
        /// The video the annotations are of (its frames bound the rows).
        #[arg(long)]
        video: Option<PathBuf>,
        /// The annotations' video id to import (default: the video's file name, or the only
        /// video of the file).
        #[arg(long)]
        video_id: Option<String>,
        /// The lesson's narration (a recording), e.g. the audio the cues were transcribed from.
        #[arg(long)]
        audio: Option<PathBuf>,
        /// The lesson's workbench scene: a file, or `sous:kitchen` for the bundled kitchen
        /// (which the lesson then names so, wherever it is copied).
        #[arg(long, value_parser = super::scene_arg)]
        scene: Option<PathBuf>,
        /// The lesson's task (its success check in the scene), e.g. cereal.
        #[arg(long)]
        task: Option<String>,
        /// The new lesson: a folder (lesson.json is written in it) or a .json file.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        vocab: VocabArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Serialize)]
struct SegmentOut {
    start_secs: f64,
    end_secs: f64,
    steps: String,
    generated: usize,
    edited: usize,
    manual: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    caption: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    subtitle: Option<String>,
}

#[derive(Serialize)]
struct LessonOut {
    path: PathBuf,
    name: String,
    title: Option<String>,
    segments: Vec<SegmentOut>,
    steps: usize,
    /// Files the lesson names that are missing, as `field: path`.
    missing_files: Vec<String>,
}

/// The steps of each segment as subtitle cues.
fn steps_track(lesson: &Lesson) -> SubtitleTrack {
    SubtitleTrack::new(
        lesson
            .segments
            .iter()
            .filter(|s| !s.steps.is_empty())
            .map(|s| Cue {
                start_secs: s.start_secs,
                end_secs: s.end_secs.max(s.start_secs),
                text: s.steps_text(),
            })
            .collect(),
    )
}

fn export(
    lesson: &Path,
    format: ExportFormat,
    out: &Path,
    fps: Option<f64>,
    video_id: Option<String>,
    vocab: &VocabArgs,
) -> anyhow::Result<()> {
    let vocab = vocab.load()?;
    let loaded = LoadedLesson::load(lesson)?;
    loaded.check_steps(&vocab)?;
    let video = loaded.lesson.video.as_deref().map(|v| loaded.resolve(v));
    let text = match format {
        ExportFormat::EpicCsv => {
            let fps = match fps {
                Some(f) if f.is_finite() && f > 0.0 => f,
                Some(f) => bail!("--fps {f} is not a positive number"),
                None => match &video {
                    Some(v) => crate::media::probe(v)?.fps,
                    None => {
                        tracing::warn!(
                            "{}: the lesson has no video; frames are counted at {DEFAULT_FPS} fps (--fps sets the rate)",
                            loaded.path.display()
                        );
                        DEFAULT_FPS
                    }
                },
            };
            let id = video_id
                .or_else(|| {
                    video
                        .as_ref()
                        .and_then(|v| v.file_stem())
                        .map(|s| s.to_string_lossy().into_owned())
                })
                .unwrap_or_else(|| loaded.name());
            let empty = loaded
                .lesson
                .segments
                .iter()
                .filter(|s| s.steps.is_empty())
                .count();
            if empty > 0 {
                tracing::warn!(
                    "{}: {empty} segment(s) without steps are not written (an EPIC row is a step)",
                    loaded.path.display()
                );
            }
            let subtitles = loaded.segment_subtitles()?;
            export::steps_csv(&loaded.lesson, &subtitles, &id, fps, &vocab)
                .map_err(|m| anyhow::anyhow!("{}: {m}", loaded.path.display()))?
        }
        ExportFormat::Json => export::steps_json(&loaded.lesson, &vocab)
            .map_err(|m| anyhow::anyhow!("{}: {m}", loaded.path.display()))?,
        ExportFormat::Srt => {
            subtitles::write_string(&steps_track(&loaded.lesson), SubtitleFormat::Srt)
        }
        ExportFormat::Vtt => {
            subtitles::write_string(&steps_track(&loaded.lesson), SubtitleFormat::Vtt)
        }
    };
    write_atomic(out, text.as_bytes(), AtomicOptions::default())?;
    println!("wrote {}", out.display());
    Ok(())
}

#[derive(Serialize)]
struct ImportOut {
    lesson: PathBuf,
    video_id: String,
    segments: usize,
    steps: usize,
}

/// What `sous lesson import` puts beside the segments.
struct ImportFiles<'a> {
    video: Option<&'a Path>,
    audio: Option<&'a Path>,
    scene: Option<&'a Path>,
    task: Option<String>,
}

/// `path` as a lesson in `dir` names it: relative when it is inside, else absolute.
fn lesson_relative(dir: &Path, path: &Path) -> anyhow::Result<String> {
    let abs = std::path::absolute(path).with_context(|| path.display().to_string())?;
    let abs_dir = std::path::absolute(dir).with_context(|| dir.display().to_string())?;
    Ok(match abs.strip_prefix(&abs_dir) {
        Ok(rel) => rel.to_string_lossy().into_owned(),
        Err(_) => abs.to_string_lossy().into_owned(),
    })
}

fn new_lesson(
    video: &Path,
    out: &Path,
    scene: &Path,
    vocab: &VocabArgs,
    json: bool,
) -> anyhow::Result<()> {
    let vocab = vocab.load()?;
    if out.join(LESSON_FILE).exists() {
        bail!(
            "{}: a lesson is there already",
            out.join(LESSON_FILE).display()
        );
    }
    crate::media::probe(video)?;
    crate::scene::Scene::load(scene, &vocab)?;
    let written = match crate::paths::bundled_reference(scene) {
        Some(named) => named,
        None => crate::paths::relative_to(scene, out)
            .to_string_lossy()
            .replace('\\', "/"),
    };
    let made = crate::lesson::new::make_lesson_folder(video, out, Some(&written))?;
    // The scene was named on this command line: the user chose it, wherever it is.
    let loaded = LoadedLesson::load_unchecked(&made.lesson)?;
    crate::lesson::trust::allow_its_files(
        crate::settings::default_settings_file().as_deref(),
        &loaded,
    );
    if json {
        print_json(&serde_json::json!({
            "lesson": made.lesson,
            "video": loaded.lesson.video,
            "subtitles": loaded.lesson.subtitles,
            "scene": loaded.lesson.scene,
        }))?;
    } else {
        println!(
            "made {} with {}; scene {}",
            made.lesson.display(),
            made.copied.join(" and "),
            written
        );
    }
    Ok(())
}

fn import(
    file: &Path,
    format: ImportFormat,
    files: ImportFiles,
    video_id: Option<String>,
    out: &Path,
    vocab: &VocabArgs,
    json: bool,
) -> anyhow::Result<()> {
    let video = files.video;
    let vocab = vocab.load()?;
    let lesson_path = if out.extension().is_some_and(|e| e == "json") {
        out.to_path_buf()
    } else {
        out.join(LESSON_FILE)
    };
    if lesson_path.exists() {
        bail!(
            "{}: a lesson is already there; it is not written over (choose another --out)",
            lesson_path.display()
        );
    }
    let probe = video.map(crate::media::probe).transpose()?;
    let wanted = video_id.or_else(|| {
        video
            .and_then(|v| v.file_stem())
            .map(|s| s.to_string_lossy().into_owned())
    });
    let (id, segments) = match format {
        ImportFormat::EpicCsv | ImportFormat::Youcook => crate::data::segments_of_video(
            file,
            if format == ImportFormat::Youcook {
                crate::data::Annotations::YouCookJson
            } else {
                crate::data::Annotations::EpicCsv
            },
            &vocab,
            wanted.as_deref(),
            probe.as_ref().map(|p| (p.frames, p.duration_secs)),
        )?,
        ImportFormat::Cues => {
            let track = crate::media::subtitles::read(file)?;
            let id = file
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (id, crate::lesson::segments_from_cues(track.cues()))
        }
    };
    if segments.is_empty() {
        match format {
            ImportFormat::Cues => bail!("{}: no cue with text", file.display()),
            _ => bail!("{}: no annotation of video {id}", file.display()),
        }
    }
    let mut lesson = Lesson::new();
    lesson.metadata.title = Some(id.clone());
    let dir = lesson_path.parent().unwrap_or(Path::new("."));
    if let Some(v) = video {
        lesson.video = Some(lesson_relative(dir, v)?);
    }
    if let Some(a) = files.audio {
        crate::media::audio_duration(a)?;
        lesson.audio = Some(lesson_relative(dir, a)?);
    }
    if format == ImportFormat::Cues {
        lesson.subtitles = Some(lesson_relative(dir, file)?);
    }
    if let Some(s) = files.scene {
        crate::scene::Scene::load(s, &vocab)?;
        lesson.scene = Some(match crate::paths::bundled_reference(s) {
            Some(named) => named,
            None => lesson_relative(dir, s)?,
        });
    }
    if let Some(task) = files.task {
        lesson
            .metadata
            .extra
            .insert("task".into(), serde_json::Value::String(task));
    }
    lesson.segments = segments;
    let mut loaded = LoadedLesson::new(lesson_path, lesson);
    loaded.check_steps(&vocab)?;
    // Made for the lesson, and removed again if it cannot be saved.
    let output = crate::fsutil::OutputDir::create(crate::paths::folder_of(&loaded.path))?;
    loaded.save()?;
    output.keep();
    // The files were named on this command line: the user chose them, wherever they are.
    crate::lesson::trust::allow_its_files(
        crate::settings::default_settings_file().as_deref(),
        &loaded,
    );
    let report = ImportOut {
        lesson: loaded.path.clone(),
        video_id: id,
        segments: loaded.lesson.segments.len(),
        steps: loaded.lesson.segments.iter().map(|s| s.steps.len()).sum(),
    };
    if json {
        return print_json(&report);
    }
    println!(
        "wrote {} ({}, {} of video {})",
        report.lesson.display(),
        crate::fsutil::counted(report.segments, "segment"),
        crate::fsutil::counted(report.steps, "step"),
        report.video_id
    );
    Ok(())
}

pub fn run(cmd: LessonCommand) -> anyhow::Result<()> {
    match cmd {
        LessonCommand::Export {
            lesson,
            format,
            out,
            fps,
            video_id,
            vocab,
        } => export(&lesson, format, &out, fps, video_id, &vocab),
        LessonCommand::Import {
            file,
            format,
            video,
            video_id,
            audio,
            scene,
            task,
            out,
            vocab,
            json,
        } => import(
            &file,
            format,
            ImportFiles {
                video: video.as_deref(),
                audio: audio.as_deref(),
                scene: scene.as_deref(),
                task,
            },
            video_id,
            &out,
            &vocab,
            json,
        ),
        LessonCommand::New {
            video,
            out,
            scene,
            vocab,
            json,
        } => new_lesson(&video, &out, &scene, &vocab, json),
        LessonCommand::Info {
            lesson,
            vocab,
            json,
        } => {
            let vocab = vocab.load()?;
            let loaded = LoadedLesson::load(&lesson)?;
            let steps = loaded.check_steps(&vocab)?;
            let subtitles = loaded.segment_subtitles()?;
            let segments: Vec<SegmentOut> = loaded
                .lesson
                .segments
                .iter()
                .zip(&steps)
                .zip(subtitles)
                .map(|((seg, steps), subtitle)| {
                    let count =
                        |p: Provenance| seg.steps.iter().filter(|s| s.provenance == p).count();
                    SegmentOut {
                        start_secs: seg.start_secs,
                        end_secs: seg.end_secs,
                        steps: format_steps(steps),
                        generated: count(Provenance::Generated),
                        edited: count(Provenance::Edited),
                        manual: count(Provenance::Manual),
                        caption: seg.caption.clone(),
                        subtitle,
                    }
                })
                .collect();
            let out = LessonOut {
                path: loaded.path.clone(),
                name: loaded.name(),
                title: loaded.lesson.metadata.title.clone(),
                steps: steps.iter().map(Vec::len).sum(),
                segments,
                missing_files: loaded
                    .missing_files()
                    .into_iter()
                    .map(|(field, p)| {
                        let what = if p.exists() {
                            " (not a regular file)"
                        } else {
                            ""
                        };
                        format!("{field}: {}{what}", p.display())
                    })
                    .collect(),
            };
            if json {
                return print_json(&out);
            }
            // What the file says is printed with its control characters escaped.
            use crate::fsutil::printable;
            println!(
                "{}",
                printable(&format!(
                    "{} ({}): {}, {}",
                    out.title.as_deref().unwrap_or(&out.name),
                    out.path.display(),
                    crate::fsutil::counted(out.segments.len(), "segment"),
                    crate::fsutil::counted(out.steps, "step")
                ))
            );
            for (i, seg) in out.segments.iter().enumerate() {
                println!(
                    "  {:>3}. {:>7.2}-{:<7.2} {}",
                    i + 1,
                    seg.start_secs,
                    seg.end_secs,
                    seg.steps
                );
                if let Some(sub) = &seg.subtitle {
                    println!("        \"{}\"", printable(sub));
                }
            }
            for missing in &out.missing_files {
                println!("  missing {}", printable(missing));
            }
            Ok(())
        }
    }
}
