use std::collections::BTreeSet;
use std::path::PathBuf;

use clap::Subcommand;
use serde::Serialize;

use super::print_json;
use super::vocab::VocabArgs;
use crate::data::{self, Clip, EpicOptions};
use crate::lesson::LoadedLesson;

#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// EPIC-KITCHENS-100 action annotations -> clips of K consecutive steps per video.
    #[command(
        after_help = "Example:\n  sous data epic --csv EPIC_100_validation.csv --epic-dir EPIC-KITCHENS/annotations \\\n    --clip-steps 5 --jsonl clips.jsonl"
    )]
    Epic {
        /// An EPIC_100_train.csv or EPIC_100_validation.csv.
        #[arg(long)]
        csv: PathBuf,
        #[command(flatten)]
        vocab: VocabArgs,
        /// Consecutive steps per clip.
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
        clip_steps: u32,
        /// The split written on each clip (default: from the file name).
        #[arg(long)]
        split: Option<String>,
        /// Start a clip every N rows (overlapping windows when N < --clip-steps; default
        /// --clip-steps: consecutive clips).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        stride: Option<u32>,
        /// Leave out rows naming a class the vocabulary lacks (for the built-in vocabulary,
        /// smaller than EPIC-100's) instead of stopping at the first.
        #[arg(long)]
        known_only: bool,
        #[command(flatten)]
        spoken: SpokenArgs,
        /// The manifest to write.
        #[arg(long)]
        jsonl: PathBuf,
        /// Print a JSON summary.
        #[arg(long)]
        json: bool,
    },
    /// YouCookII annotations -> caption-only clips.
    #[command(
        after_help = "Example:\n  sous data youcook --json youcookii_annotations_trainval.json --subset validation --jsonl yc.jsonl"
    )]
    Youcook {
        /// youcookii_annotations_trainval.json (`database -> video -> annotations`).
        #[arg(long = "json", value_name = "FILE")]
        annotations: PathBuf,
        /// Keep one subset only (`training`, `validation`).
        #[arg(long)]
        subset: Option<String>,
        /// The manifest to write.
        #[arg(long)]
        jsonl: PathBuf,
        /// Print a JSON summary.
        #[arg(long = "summary-json")]
        summary_json: bool,
    },
    /// Lessons (one, or every lesson.json under a folder) -> in-house clips.
    #[command(after_help = "Example:\n  sous data lessons assets/lessons --jsonl lessons.jsonl")]
    Lessons {
        /// A lesson file, a lesson folder, or a folder of lessons.
        dir: PathBuf,
        #[command(flatten)]
        vocab: VocabArgs,
        /// The manifest to write.
        #[arg(long)]
        jsonl: PathBuf,
        /// Only the segments whose steps a person wrote or edited (the corrections).
        #[arg(long)]
        corrected_only: bool,
        /// Print a JSON summary.
        #[arg(long)]
        json: bool,
    },
}

/// How EPIC clips' subtitles are said (`sous data epic`, `sous bench epic`).
#[derive(Debug, clap::Args)]
pub struct SpokenArgs {
    /// Say each clip's narrations as one run of speech (lower case, no step punctuation)
    /// with these spoken-style families: comma-separated names (fillers, frames,
    /// tense-person, articles, quantities, joins, restarts, pronouns, afterthoughts,
    /// punctuation), `training` (all but the held-out `frames`), `all`, or `none` (run-on
    /// joins only). Without it the narrations are joined by ", ".
    #[arg(long, value_name = "FAMILIES")]
    pub spoken: Option<String>,
    /// The probability that each family changes a step.
    #[arg(long, default_value_t = data::spoken::DEFAULT_RATE, value_parser = rate, requires = "spoken")]
    pub spoken_rate: f64,
    /// The seed of the spoken wording (with each clip's id).
    #[arg(long, default_value_t = 0, requires = "spoken")]
    pub spoken_seed: u64,
}

fn rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(r) if (0.0..=1.0).contains(&r) => Ok(r),
        _ => Err(format!("'{s}' is not a probability from 0 to 1")),
    }
}

impl SpokenArgs {
    pub fn clip_text(&self) -> anyhow::Result<data::ClipText> {
        Ok(match &self.spoken {
            None => data::ClipText::Narrations,
            Some(list) => data::ClipText::Spoken {
                style: data::spoken::SpokenStyle::new(
                    &data::spoken::parse_families(list)
                        .map_err(|e| anyhow::anyhow!("--spoken: {e}"))?,
                    self.spoken_rate,
                ),
                seed: self.spoken_seed,
            },
        })
    }
}

#[derive(Serialize)]
struct Summary {
    clips: usize,
    videos: usize,
    with_actions: usize,
    with_captions: usize,
    /// The lessons read (`sous data lessons`).
    #[serde(skip_serializing_if = "Option::is_none")]
    lessons: Option<usize>,
    out: PathBuf,
}

fn finish(clips: &[Clip], out: PathBuf, json: bool) -> anyhow::Result<()> {
    finish_of(clips, None, out, json)
}

fn finish_of(
    clips: &[Clip],
    lessons: Option<usize>,
    out: PathBuf,
    json: bool,
) -> anyhow::Result<()> {
    data::write_manifest(&out, clips)?;
    let summary = Summary {
        lessons,
        clips: clips.len(),
        videos: clips
            .iter()
            .map(|c| &c.video_id)
            .collect::<BTreeSet<_>>()
            .len(),
        with_actions: clips.iter().filter(|c| c.actions.is_some()).count(),
        with_captions: clips.iter().filter(|c| c.caption.is_some()).count(),
        out,
    };
    if json {
        return print_json(&summary);
    }
    let from = lessons.map_or_else(String::new, |n| {
        format!(" from {}", crate::fsutil::counted(n, "lesson"))
    });
    println!(
        "wrote {} of {}{from} to {}",
        crate::fsutil::counted(summary.clips, "clip"),
        crate::fsutil::counted(summary.videos, "video"),
        summary.out.display()
    );
    Ok(())
}

pub fn run(cmd: DataCommand) -> anyhow::Result<()> {
    match cmd {
        DataCommand::Epic {
            csv,
            vocab,
            clip_steps,
            split,
            stride,
            known_only,
            spoken,
            jsonl,
            json,
        } => {
            let vocab = vocab.load()?;
            let options = EpicOptions {
                clip_steps: clip_steps as usize,
                split,
                stride: stride.map(|s| s as usize),
                unknown: if known_only {
                    data::UnknownClasses::Skip
                } else {
                    data::UnknownClasses::Refuse
                },
                subtitles: spoken.clip_text()?,
            };
            let clips = data::epic_clips(&csv, &vocab, &options)?;
            finish(&clips, jsonl, json)
        }
        DataCommand::Youcook {
            annotations,
            subset,
            jsonl,
            summary_json,
        } => {
            let clips = data::youcook_clips(&annotations, subset.as_deref())?;
            finish(&clips, jsonl, summary_json)
        }
        DataCommand::Lessons {
            dir,
            vocab,
            jsonl,
            corrected_only,
            json,
        } => {
            let vocab = vocab.load()?;
            let which = if corrected_only {
                data::LessonSegments::Corrected
            } else {
                data::LessonSegments::All
            };
            let mut clips = Vec::new();
            let found = data::find_lessons(&dir)?;
            for path in &found {
                let lesson = LoadedLesson::load(path)?;
                clips.extend(data::lesson_clips(&lesson, &vocab, which)?);
            }
            finish_of(&clips, Some(found.len()), jsonl, json)
        }
    }
}
