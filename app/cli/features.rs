use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::{Args, Subcommand};
use serde::Serialize;

use super::print_json;
use crate::features::clip::ClipImageEncoder;
use crate::features::text::{GloveTable, HASH_DIM, HashEmbedder, TextEmbedder, tokenize};
use crate::features::{DEFAULT_RATE_HZ, Extractor, MANIFEST_FILE, Manifest, write_folder};
use crate::lesson::LoadedLesson;
use crate::media::subtitles;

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

fn parse_shard(text: &str) -> anyhow::Result<(usize, usize)> {
    let parsed = text.split_once('/').and_then(|(i, n)| {
        Some((
            i.trim().parse::<usize>().ok()?,
            n.trim().parse::<usize>().ok()?,
        ))
    });
    match parsed {
        Some((i, n)) if n > 0 && i < n => Ok((i, n)),
        _ => bail!("--shard must be I/N with 0 <= I < N (e.g. 0/4), got '{text}'"),
    }
}

/// What was written for one source.
#[derive(Debug, Serialize)]
struct Written {
    source: String,
    out: PathBuf,
    skipped: bool,
    duration_secs: f64,
    visual: Option<[usize; 2]>,
    audio: [usize; 2],
    text: [usize; 2],
    segments: usize,
}

impl Written {
    fn new(out: &Path, m: &Manifest, skipped: bool) -> Self {
        Self {
            source: m.source.clone(),
            out: out.to_path_buf(),
            skipped,
            duration_secs: m.duration_secs,
            visual: m.visual.as_ref().map(|v| v.shape),
            audio: m.audio.shape,
            text: m.text.shape,
            segments: m.segments.len(),
        }
    }

    fn print(&self) {
        let shape = |s: [usize; 2]| format!("{}x{}", s[0], s[1]);
        let verb = if self.skipped { "kept" } else { "wrote" };
        println!(
            "{verb} {} ({}: {:.2} s; visual {}, audio {}, text {}{})",
            self.out.display(),
            self.source,
            self.duration_secs,
            self.visual.map_or_else(|| "none".into(), shape),
            shape(self.audio),
            shape(self.text),
            if self.segments > 0 {
                format!("; {} segments", self.segments)
            } else {
                String::new()
            }
        );
    }
}

fn text_embedder(glove: Option<&Path>, texts: &[Option<String>]) -> anyhow::Result<TextEmbedder> {
    match glove {
        Some(path) => {
            let mut keep: HashSet<String> =
                texts.iter().flatten().flat_map(|t| tokenize(t)).collect();
            keep.insert(crate::features::text::UNK.to_string());
            Ok(TextEmbedder::Glove(GloveTable::load(path, Some(&keep))?))
        }
        None => Ok(TextEmbedder::Hash(HashEmbedder { dim: HASH_DIM })),
    }
}

fn extractor(args: &ExtractArgs, texts: &[Option<String>]) -> anyhow::Result<Extractor> {
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 100.0) {
        bail!(
            "--rate must be a number of rows per second in (0, 100], got {}",
            args.rate
        );
    }
    let mut extractor = Extractor::new(args.rate, text_embedder(args.glove.as_deref(), texts)?);
    if let Some(weights) = &args.clip_weights {
        extractor.clip = Some(ClipImageEncoder::load(weights)?);
    }
    extractor.visual_npy = args.visual_npy.clone();
    extractor.audio_npy = args.audio_npy.clone();
    Ok(extractor)
}

fn subtitle_text(path: &Path) -> anyhow::Result<String> {
    let track = subtitles::read(path)?;
    Ok(track.text_between(f64::NEG_INFINITY, f64::INFINITY))
}

fn extract(args: ExtractArgs) -> anyhow::Result<()> {
    let written = if let Some(video) = &args.video {
        let text = args.subtitles.as_deref().map(subtitle_text).transpose()?;
        let extractor = extractor(&args, std::slice::from_ref(&text))?;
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
        vec![extract_lesson(&args, lesson)?]
    } else if let Some(list) = &args.list {
        return extract_list(&args, list);
    } else {
        unreachable!("clap requires one input")
    };
    report(&written, &[], args.json)
}

fn extract_lesson(args: &ExtractArgs, path: &Path) -> anyhow::Result<Written> {
    let lesson = LoadedLesson::load(path)?;
    let track = lesson.subtitle_track()?;
    let whole = track
        .as_ref()
        .map(|t| t.text_between(f64::NEG_INFINITY, f64::INFINITY))
        .filter(|t| !t.is_empty());
    let segment_texts = lesson.segment_subtitles()?;
    let segments = crate::model::lesson_gen::segment_specs(&lesson, &segment_texts);
    let mut texts = segment_texts;
    texts.push(whole.clone());
    let extractor = extractor(args, &texts)?;
    let (source, features) = match (&lesson.lesson.video, &lesson.lesson.audio) {
        (Some(video), _) => (video.clone(), extractor.video(&lesson.resolve(video))?),
        (None, Some(audio)) => (audio.clone(), extractor.audio_file(&lesson.resolve(audio))?),
        (None, None) => bail!(
            "{}: the lesson has neither a video nor an audio file to take features from",
            lesson.path.display()
        ),
    };
    let m = write_folder(
        &args.out,
        &source,
        &features,
        &extractor,
        whole.as_deref(),
        &segments,
    )?;
    Ok(Written::new(&args.out, &m, false))
}

/// The videos of a list file, resolved against its folder.
fn read_list(path: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let text = crate::fsutil::read_text(path, crate::limits::DATA)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let videos: Vec<PathBuf> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| base.join(l))
        .collect();
    if videos.is_empty() {
        bail!("{}: names no videos", path.display());
    }
    Ok(videos)
}

/// A folder name per video, the same in every shard: the file stem, numbered when repeated.
fn folder_names(videos: &[PathBuf]) -> Vec<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    videos
        .iter()
        .map(|v| {
            let stem: String = v
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "video".into())
                .chars()
                .map(|c| {
                    if c.is_alphanumeric() || "-_.".contains(c) {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            let n = seen.entry(stem.clone()).or_insert(0);
            *n += 1;
            if *n == 1 { stem } else { format!("{stem}-{n}") }
        })
        .collect()
}

fn sidecar_subtitles(video: &Path) -> Option<PathBuf> {
    ["srt", "vtt"]
        .iter()
        .map(|ext| video.with_extension(ext))
        .find(|p| p.is_file())
}

#[derive(Debug, Serialize)]
struct Failure {
    source: String,
    error: String,
}

fn extract_list(args: &ExtractArgs, list: &Path) -> anyhow::Result<()> {
    let (shard, shards) = args
        .shard
        .as_deref()
        .map(parse_shard)
        .transpose()?
        .unwrap_or((0, 1));
    let videos = read_list(list)?;
    let names = folder_names(&videos);
    let mine: Vec<(PathBuf, String)> = videos
        .into_iter()
        .zip(names)
        .enumerate()
        .filter(|(k, _)| k % shards == shard)
        .map(|(_, pair)| pair)
        .collect();
    // Subtitles first: GloVe keeps only the words they use.
    let mut texts = Vec::with_capacity(mine.len());
    let mut failures = Vec::new();
    for (video, _) in &mine {
        texts.push(
            match sidecar_subtitles(video)
                .map(|p| subtitle_text(&p))
                .transpose()
            {
                Ok(text) => text,
                Err(e) => {
                    failures.push(Failure {
                        source: video.display().to_string(),
                        error: format!("{e:#}"),
                    });
                    None
                }
            },
        );
    }
    let extractor = extractor(args, &texts)?;
    let mut written = Vec::new();
    let bar = crate::progress::Progress::new("extracting features", mine.len() as u64, "videos");
    for ((video, name), text) in mine.iter().zip(&texts) {
        bar.set_message(name.clone());
        let out = args.out.join(name);
        let source = video.display().to_string();
        if failures.iter().any(|f| f.source == source) {
            bar.inc(1);
            continue;
        }
        if !args.force
            && out.join(MANIFEST_FILE).is_file()
            && let Ok(m) = Manifest::load(&out)
            && m.source == source
        {
            written.push(Written::new(&out, &m, true));
            bar.inc(1);
            continue;
        }
        match extractor
            .video(video)
            .map_err(anyhow::Error::from)
            .and_then(|f| {
                Ok(write_folder(
                    &out,
                    &source,
                    &f,
                    &extractor,
                    text.as_deref(),
                    &[],
                )?)
            }) {
            Ok(m) => written.push(Written::new(&out, &m, false)),
            Err(e) => failures.push(Failure {
                source,
                error: format!("{e:#}"),
            }),
        }
        bar.inc(1);
    }
    bar.finish();
    report(&written, &failures, args.json)?;
    if !failures.is_empty() {
        bail!(
            "{} of {} videos of shard {shard}/{shards} failed",
            failures.len(),
            mine.len()
        );
    }
    Ok(())
}

fn report(written: &[Written], failures: &[Failure], json: bool) -> anyhow::Result<()> {
    if json {
        return print_json(&serde_json::json!({ "written": written, "failed": failures }));
    }
    for w in written {
        w.print();
    }
    for f in failures {
        eprintln!("failed: {}", f.error);
    }
    Ok(())
}
