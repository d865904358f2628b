use std::path::PathBuf;

use clap::Subcommand;
use serde::Serialize;

use super::print_json;
use super::vocab::VocabArgs;
use crate::lesson::{LoadedLesson, Provenance};
use crate::steps::format_steps;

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

pub fn run(cmd: LessonCommand) -> anyhow::Result<()> {
    match cmd {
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
                    .map(|(field, p)| format!("{field}: {}", p.display()))
                    .collect(),
            };
            if json {
                return print_json(&out);
            }
            println!(
                "{} ({}): {} segments, {} steps",
                out.title.as_deref().unwrap_or(&out.name),
                out.path.display(),
                out.segments.len(),
                out.steps
            );
            for (i, seg) in out.segments.iter().enumerate() {
                println!(
                    "  [{i}] {:>7.2}-{:<7.2} {}",
                    seg.start_secs, seg.end_secs, seg.steps
                );
                if let Some(sub) = &seg.subtitle {
                    println!("      \"{sub}\"");
                }
            }
            for missing in &out.missing_files {
                println!("  missing {missing}");
            }
            Ok(())
        }
    }
}
