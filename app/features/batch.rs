//! Extracting the features of many videos: a list file, split into shards for a cluster's
//! array jobs, one folder per video (named after it, the same in every shard), subtitles
//! from a `.srt` or `.vtt` file beside each video, finished folders kept. What
//! `sous features extract` runs.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::clip::ClipImageEncoder;
use super::text::{GloveTable, HASH_DIM, HashEmbedder, TextEmbedder, tokenize};
use super::{Extractor, FeatureError, MANIFEST_FILE, Manifest, write_folder};
use crate::media::subtitles;

/// How features are extracted: the rate, and the user's weights and matrices, if any.
#[derive(Debug, Clone)]
pub struct ExtractorOptions {
    /// Visual and audio rows per second.
    pub rate: f64,
    /// GloVe vectors (else the built-in subword hashing embedder).
    pub glove: Option<PathBuf>,
    /// CLIP weights: adds CLIP image embeddings to the visual rows.
    pub clip_weights: Option<PathBuf>,
    /// A precomputed visual matrix instead of the built-in descriptor.
    pub visual_npy: Option<PathBuf>,
    /// A precomputed audio matrix instead of the built-in filterbanks.
    pub audio_npy: Option<PathBuf>,
}

impl ExtractorOptions {
    /// The extractor, its GloVe table holding the words of `texts` (the subtitles to embed).
    pub fn extractor(&self, texts: &[Option<String>]) -> Result<Extractor, FeatureError> {
        let text = match &self.glove {
            Some(path) => {
                let mut keep: HashSet<String> =
                    texts.iter().flatten().flat_map(|t| tokenize(t)).collect();
                keep.insert(super::text::UNK.to_string());
                TextEmbedder::Glove(GloveTable::load(path, Some(&keep))?)
            }
            None => TextEmbedder::Hash(HashEmbedder { dim: HASH_DIM }),
        };
        let mut extractor = Extractor::new(self.rate, text);
        if let Some(weights) = &self.clip_weights {
            extractor.clip = Some(ClipImageEncoder::load(weights)?);
        }
        extractor.visual_npy = self.visual_npy.clone();
        extractor.audio_npy = self.audio_npy.clone();
        Ok(extractor)
    }
}

/// What was written for one source.
#[derive(Debug, Clone, Serialize)]
pub struct Written {
    pub source: String,
    pub out: PathBuf,
    /// Already complete: kept as it was.
    pub skipped: bool,
    pub duration_secs: f64,
    pub visual: Option<[usize; 2]>,
    pub audio: [usize; 2],
    pub text: [usize; 2],
    pub segments: usize,
}

impl Written {
    pub fn new(out: &Path, m: &Manifest, skipped: bool) -> Self {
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
}

/// A video whose features could not be extracted, and why.
#[derive(Debug, Clone, Serialize)]
pub struct Failure {
    pub source: String,
    pub error: String,
}

/// Which part of a list a job does: video k is in shard k % count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// `I/N` with 0 <= I < N.
    pub fn parse(text: &str) -> Option<Shard> {
        let (i, n) = text.split_once('/')?;
        let (index, count) = (i.trim().parse().ok()?, n.trim().parse().ok()?);
        (count > 0 && index < count).then_some(Shard { index, count })
    }
}

/// Whether folders that are already complete are extracted again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Existing {
    Keep,
    Redo,
}

/// What a batch did.
#[derive(Debug, Clone, Serialize)]
pub struct Batch {
    pub written: Vec<Written>,
    pub failed: Vec<Failure>,
    /// The videos of the shard.
    #[serde(skip)]
    pub videos: usize,
}

/// All the text of a subtitle file.
pub fn subtitle_text(path: &Path) -> Result<String, subtitles::SubtitleError> {
    let track = subtitles::read(path)?;
    Ok(track.text_between(f64::NEG_INFINITY, f64::INFINITY))
}

/// The videos of a list file (one a line, `#` starts a comment), resolved against its folder.
pub fn read_list(path: &Path) -> Result<Vec<PathBuf>, FeatureError> {
    let text = crate::fsutil::read_text(path, crate::limits::DATA)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let videos: Vec<PathBuf> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| base.join(l))
        .collect();
    if videos.is_empty() {
        return Err(FeatureError::Invalid {
            path: path.to_path_buf(),
            message: "names no videos".into(),
        });
    }
    Ok(videos)
}

/// A folder name per video, the same in every shard: the file stem, numbered when repeated.
pub fn folder_names(videos: &[PathBuf]) -> Vec<String> {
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

/// The subtitles beside a video: the same name with `.srt` or `.vtt`.
fn sidecar_subtitles(video: &Path) -> Option<PathBuf> {
    ["srt", "vtt"]
        .iter()
        .map(|ext| video.with_extension(ext))
        .find(|p| p.is_file())
}

/// Extracts the videos of `list` in `shard` into folders under `out`. A video that fails
/// is reported and the others go on; only a list or extractor that cannot be used at all is
/// an error.
pub fn extract_list(
    options: &ExtractorOptions,
    list: &Path,
    out: &Path,
    shard: Shard,
    existing: Existing,
) -> Result<Batch, FeatureError> {
    let videos = read_list(list)?;
    let names = folder_names(&videos);
    let mine: Vec<(PathBuf, String)> = videos
        .into_iter()
        .zip(names)
        .enumerate()
        .filter(|(k, _)| k % shard.count == shard.index)
        .map(|(_, pair)| pair)
        .collect();
    // Subtitles first: GloVe keeps only the words they use.
    let mut texts = Vec::with_capacity(mine.len());
    let mut failed = Vec::new();
    for (video, _) in &mine {
        texts.push(
            match sidecar_subtitles(video)
                .map(|p| subtitle_text(&p))
                .transpose()
            {
                Ok(text) => text,
                Err(e) => {
                    failed.push(Failure {
                        source: video.display().to_string(),
                        error: e.to_string(),
                    });
                    None
                }
            },
        );
    }
    let extractor = options.extractor(&texts)?;
    let mut written = Vec::new();
    let bar = crate::progress::Progress::new("extracting features", mine.len() as u64, "videos");
    for ((video, name), text) in mine.iter().zip(&texts) {
        bar.set_message(name.clone());
        let folder = out.join(name);
        let source = video.display().to_string();
        if failed.iter().any(|f| f.source == source) {
            bar.inc(1);
            continue;
        }
        if existing == Existing::Keep
            && folder.join(MANIFEST_FILE).is_file()
            && let Ok(m) = Manifest::load(&folder)
            && m.source == source
        {
            written.push(Written::new(&folder, &m, true));
            bar.inc(1);
            continue;
        }
        let made = extractor
            .video(video)
            .and_then(|f| write_folder(&folder, &source, &f, &extractor, text.as_deref(), &[]));
        match made {
            Ok(m) => written.push(Written::new(&folder, &m, false)),
            Err(e) => failed.push(Failure {
                source,
                error: e.to_string(),
            }),
        }
        bar.inc(1);
    }
    bar.finish();
    Ok(Batch {
        written,
        failed,
        videos: mine.len(),
    })
}
