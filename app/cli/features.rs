use std::path::PathBuf;

use anyhow::bail;
use clap::{Args, Subcommand};

use super::print_json;
use crate::features::batch::{
    Existing, ExtractorOptions, Failure, Shard, Written, extract_list, subtitle_text,
};
use crate::features::{DEFAULT_RATE_HZ, write_folder};

#[derive(Debug, Subcommand)]
pub enum FeaturesCommand {
    /// Extract visual, audio and text features of a video, a lesson or a list of videos.
    #[command(after_help = "Examples:
  sous features extract --video lesson.mp4 --subtitles lesson.srt --out feats/
  sous features extract --lesson lessons/tea --glove glove.6B.300d.txt --out feats/tea
  sous features extract --list videos.txt --shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT --out feats/

A folder gets visual.npy, audio.npy and text.npy (f32, rows x features) and features.json
(shapes, rates, extractors); a lesson adds segments/NNN/ per segment. In a --list, each
video gets a folder named after it, with subtitles taken from a .srt or .vtt file of the
same name beside it; finished folders are skipped unless --force.")]
    Extract(ExtractArgs),
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["video", "lesson", "list"])))]
pub struct ExtractArgs {
    /// A video file.
    #[arg(long)]
    video: Option<PathBuf>,
    /// A lesson (its folder or lesson.json): the whole video and each of its segments.
    #[arg(long)]
    lesson: Option<PathBuf>,
    /// A text file naming one video per line (# starts a comment; relative to the file).
    #[arg(long)]
    list: Option<PathBuf>,
    /// With --list: do only the videos of shard I of N (0 <= I < N; video k is in shard k % N).
    #[arg(long, value_name = "I/N", requires = "list")]
    shard: Option<String>,
    /// The subtitles of --video (SRT or WebVTT).
    #[arg(long, requires = "video")]
    subtitles: Option<PathBuf>,
    /// GloVe vectors: a glove.*.txt file, or a .npy matrix (or its folder) with its vocabulary.
    /// Without it, the built-in subword hashing embedder is used.
    #[arg(long)]
    glove: Option<PathBuf>,
    /// CLIP weights (safetensors, ViT-B/32 layout): adds CLIP image embeddings to the visual rows.
    #[arg(long)]
    clip_weights: Option<PathBuf>,
    /// A precomputed per-video visual matrix (.npy, rows x features) instead of the built-in one.
    #[arg(long, conflicts_with = "list")]
    visual_npy: Option<PathBuf>,
    /// A precomputed per-video audio matrix (.npy) instead of the built-in one.
    #[arg(long, conflicts_with = "list")]
    audio_npy: Option<PathBuf>,
    /// Visual and audio rows per second.
    #[arg(long, default_value_t = DEFAULT_RATE_HZ)]
    rate: f64,
    /// The output folder.
    #[arg(long)]
    out: PathBuf,
    /// Redo folders that are already complete (--list).
    #[arg(long)]
    force: bool,
    /// Print a JSON report.
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: FeaturesCommand) -> anyhow::Result<()> {
    match cmd {
        FeaturesCommand::Extract(args) => extract(args),
    }
}

fn options(args: &ExtractArgs) -> anyhow::Result<ExtractorOptions> {
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 100.0) {
        bail!(
            "--rate must be a number of rows per second in (0, 100], got {}",
            args.rate
        );
    }
    Ok(ExtractorOptions {
        rate: args.rate,
        glove: args.glove.clone(),
        clip_weights: args.clip_weights.clone(),
        visual_npy: args.visual_npy.clone(),
        audio_npy: args.audio_npy.clone(),
    })
}

fn print_written(w: &Written) {
    let shape = |s: [usize; 2]| format!("{}x{}", s[0], s[1]);
    let verb = if w.skipped { "kept" } else { "wrote" };
    println!(
        "{verb} {} ({}: {:.2} s; visual {}, audio {}, text {}{})",
        w.out.display(),
        w.source,
        w.duration_secs,
        w.visual.map_or_else(|| "none".into(), shape),
        shape(w.audio),
        shape(w.text),
        if w.segments > 0 {
            format!("; {} segments", w.segments)
        } else {
            String::new()
        }
    );
}

fn extract(args: ExtractArgs) -> anyhow::Result<()> {
    let options = options(&args)?;
    let written = if let Some(video) = &args.video {
        let text = args.subtitles.as_deref().map(subtitle_text).transpose()?;
        let extractor = options.extractor(std::slice::from_ref(&text))?;
        let features = extractor.video(video)?;
        let m = write_folder(
            &args.out,
            &video.display().to_string(),
            &features,
            &extractor,
            text.as_deref(),
            &[],
        )?;
        vec![Written::new(&args.out, &m, false)]
    } else if let Some(lesson) = &args.lesson {
        let m = crate::model::lesson_gen::extract_lesson_folder(lesson, &options, &args.out)?;
        vec![Written::new(&args.out, &m, false)]
    } else if let Some(list) = &args.list {
        let shard = match args.shard.as_deref() {
            Some(text) => Shard::parse(text).ok_or_else(|| {
                anyhow::anyhow!("--shard must be I/N with 0 <= I < N (e.g. 0/4), got '{text}'")
            })?,
            None => Shard::ALL,
        };
        let existing = if args.force {
            Existing::Redo
        } else {
            Existing::Keep
        };
        let batch = extract_list(&options, list, &args.out, shard, existing)?;
        report(&batch.written, &batch.failed, args.json)?;
        if !batch.failed.is_empty() {
            bail!(
                "{} of {} videos of shard {}/{} failed",
                batch.failed.len(),
                batch.videos,
                shard.index,
                shard.count
            );
        }
        return Ok(());
    } else {
        unreachable!("clap requires one input")
    };
    report(&written, &[], args.json)
}

fn report(written: &[Written], failures: &[Failure], json: bool) -> anyhow::Result<()> {
    if json {
        return print_json(&serde_json::json!({ "written": written, "failed": failures }));
    }
    for w in written {
        print_written(w);
    }
    for f in failures {
        eprintln!("failed: {}", f.error);
    }
    Ok(())
}
