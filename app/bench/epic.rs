//! The text branch on real narrations: EPIC-KITCHENS-100 annotations cut into clips of
//! consecutive steps, split by video; the model learns actions from the narrations alone and
//! is scored on held-out videos next to three baselines on the same clips: the narrations
//! themselves as output, the dictionary parser (`steps::Lexicon`), and a lookup table of the
//! training narrations (each one's most frequent class sequence, else the dictionary parser).

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use candle_core::Device;
use serde::Serialize;

use super::{
    BenchError, ScoreStats, TABLE_HEAD, TextTraining, VideoSplit, split_by_video, table_row,
    write_report,
};
use crate::data::{Clip, EpicOptions, epic_clips, write_manifest};
use crate::fsutil;
use crate::metrics::{Meteor, Scores, score_corpus};
use crate::model::DecodeOptions;
use crate::model::ModelConfig;
use crate::model::checkpoint;
use crate::model::data::load_examples;
use crate::model::memory::NarrationMemory;
use crate::model::train::{FreshModel, LrSchedule, evaluate};
use crate::model::vocab::ActionVocab;
use crate::progress::Progress;
use crate::steps::{Lexicon, Vocabulary, format_class_steps};

/// The lookup-table baseline's reading of a clip's text (its narrations joined by ", "):
/// each narration's most frequent class sequence in training, else the dictionary parser's.
pub fn lookup_read(memory: &NarrationMemory, text: &str, lexicon: &Lexicon) -> String {
    text.split(", ")
        .filter(|n| !n.trim().is_empty())
        .map(|n| match memory.get(n) {
            Some(action) => action.to_string(),
            None => format_class_steps(&lexicon.parse(n)),
        })
        .filter(|a| !a.is_empty())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Reads EPIC-100 annotation CSVs into clips, one file after the other. The files must not
/// share a video (EPIC's train, validation and UDA files do not).
pub fn read_epic_files(
    files: &[PathBuf],
    vocab: &Vocabulary,
    options: &EpicOptions,
) -> Result<Vec<Clip>, BenchError> {
    let mut owner: BTreeMap<String, &Path> = BTreeMap::new();
    let mut all = Vec::new();
    for file in files {
        let clips = epic_clips(file, vocab, options)?;
        for clip in &clips {
            if let Some(first) = owner.insert(clip.video_id.clone(), file)
                && first != file.as_path()
            {
                return Err(BenchError::Invalid(format!(
                    "{}: video {} is also in {}; the annotation files must not share a video",
                    file.display(),
                    clip.video_id,
                    first.display()
                )));
            }
        }
        all.extend(clips);
    }
    Ok(all)
}

/// What to run.
#[derive(Debug, Clone)]
pub struct EpicBenchOptions {
    /// `EPIC_100_*.csv` annotation files (sharing no video), split together by video.
    pub csv: Vec<PathBuf>,
    pub out: PathBuf,
    pub clip_steps: usize,
    /// Rows between the starts of training clips (1: every window; `clip_steps`: the
    /// consecutive clips, as validation and test are cut).
    pub train_stride: usize,
    /// The training seeds; every model number is the mean and std over them.
    pub seeds: Vec<u64>,
    /// The seed of the split by video (kept apart from the training seeds).
    pub split_seed: u64,
    pub val_fraction: f64,
    pub test_fraction: f64,
    pub config: ModelConfig,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub schedule: LrSchedule,
    /// Also train without the clause positions, without the copy head, and without the
    /// lexicon input (the learned word table alone).
    pub ablate_lexicon: bool,
    pub progress: bool,
}

/// The sizes of the split.
#[derive(Debug, Clone, Serialize)]
pub struct SplitSizes {
    pub train_clips: usize,
    pub val_clips: usize,
    pub test_clips: usize,
    pub train_videos: usize,
    pub val_videos: usize,
    pub test_videos: usize,
}

/// One trained model's test scores.
#[derive(Debug, Clone, Serialize)]
pub struct SeedRun {
    pub seed: u64,
    pub best_epoch: Option<usize>,
    pub test: Scores,
    /// With the training narrations as the model's narration memory.
    pub with_memory: Scores,
}

/// A model variant over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct ModelResult {
    pub name: String,
    pub lexicon: bool,
    /// With the copy head (`copy_lexicon`).
    pub copy: bool,
    /// With clause positions (`clause_positions`).
    pub clauses: bool,
    pub runs: Vec<SeedRun>,
    pub test: Option<ScoreStats>,
    pub with_memory: Option<ScoreStats>,
}

/// Everything `sous bench epic` measured (`epic.json`).
#[derive(Debug, Clone, Serialize)]
pub struct EpicResults {
    pub format: &'static str,
    pub csv: Vec<PathBuf>,
    pub clip_steps: usize,
    pub train_stride: usize,
    pub split_seed: u64,
    pub split: SplitSizes,
    pub config: ModelConfig,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub schedule: LrSchedule,
    /// The narrations as the output.
    pub narrations: Scores,
    /// The dictionary parser.
    pub dictionary: Scores,
    /// The training narrations' lookup table, else the dictionary parser.
    pub lookup: Scores,
    /// Distinct narrations in the lookup table.
    pub lookup_narrations: usize,
    pub models: Vec<ModelResult>,
}

fn video_count(clips: &[Clip]) -> usize {
    clips
        .iter()
        .map(|c| &c.video_id)
        .collect::<HashSet<_>>()
        .len()
}

/// Scores fixed outputs (one per clip with actions) against the clips' actions.
fn score_outputs(meteor: &Meteor, clips: &[Clip], output: impl Fn(&Clip) -> String) -> Scores {
    let (hyps, refs): (Vec<String>, Vec<Vec<String>>) = clips
        .iter()
        .filter_map(|c| c.actions.as_ref().map(|a| (output(c), vec![a.clone()])))
        .unzip();
    score_corpus(meteor, &hyps, &refs)
}

/// The three baselines on a set of clips.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Baselines {
    /// The narrations as the output.
    pub narrations: Scores,
    /// The dictionary parser.
    pub dictionary: Scores,
    /// The lookup table of training narrations, else the dictionary parser.
    pub lookup: Scores,
}

/// The narrations-as-output, dictionary and lookup-table baselines on a set of clips.
pub fn baselines(
    vocab: &Vocabulary,
    table: &NarrationMemory,
    clips: &[Clip],
    meteor: &Meteor,
) -> Baselines {
    let lexicon = Lexicon::new(vocab);
    let text = |c: &Clip| c.subtitle.clone().unwrap_or_default();
    Baselines {
        narrations: score_outputs(meteor, clips, text),
        dictionary: score_outputs(meteor, clips, |c| {
            format_class_steps(&lexicon.parse(&text(c)))
        }),
        lookup: score_outputs(meteor, clips, |c| lookup_read(table, &text(c), &lexicon)),
    }
}

/// The narration memory (the lookup table) of the training videos' rows in `files`.
pub fn training_memory(
    files: &[PathBuf],
    vocab: &Vocabulary,
    train_videos: &HashSet<&str>,
) -> Result<NarrationMemory, BenchError> {
    let rows = read_epic_files(files, vocab, &EpicOptions::one_step())?;
    Ok(NarrationMemory::from_pairs(
        rows.iter()
            .filter(|r| train_videos.contains(r.video_id.as_str()))
            .filter_map(|r| Some((r.subtitle.as_deref()?, r.actions.as_deref()?))),
        Some(&Lexicon::new(vocab)),
    ))
}

/// The files' names for a report: `a.csv + b.csv`.
pub fn file_names(files: &[PathBuf]) -> String {
    files
        .iter()
        .map(|p| {
            p.file_name().map_or_else(
                || p.display().to_string(),
                |f| f.to_string_lossy().into_owned(),
            )
        })
        .collect::<Vec<_>>()
        .join(" + ")
}

/// Runs the benchmark: writes the split's manifests under `out/data`, each model under
/// `out/models`, and `epic.json` and `EPIC.md` in `out`.
pub fn run(vocab: &Vocabulary, opts: &EpicBenchOptions) -> Result<EpicResults, BenchError> {
    if opts.seeds.is_empty() {
        return Err(BenchError::Invalid(
            "at least one training seed is needed".into(),
        ));
    }
    if opts.csv.is_empty() {
        return Err(BenchError::Invalid(
            "at least one EPIC-100 annotation file is needed".into(),
        ));
    }
    let read = |stride: Option<usize>| {
        read_epic_files(
            &opts.csv,
            vocab,
            &EpicOptions {
                clip_steps: opts.clip_steps,
                split: None,
                stride,
                unknown: crate::data::UnknownClasses::Refuse,
                subtitles: crate::data::ClipText::Narrations,
            },
        )
    };
    let split = split_by_video(
        read(None)?,
        opts.val_fraction,
        opts.test_fraction,
        opts.split_seed,
    );
    let VideoSplit {
        train: train_chunks,
        val: val_clips,
        test: test_clips,
    } = &split;
    if train_chunks.is_empty() || val_clips.is_empty() || test_clips.is_empty() {
        return Err(BenchError::Invalid(format!(
            "{}: too few videos for a train, validation and test split",
            file_names(&opts.csv)
        )));
    }
    // Training reads every window of consecutive steps of the training videos (stride 1):
    // the same narrations, in more contexts.
    let train_videos: HashSet<&str> = train_chunks.iter().map(|c| c.video_id.as_str()).collect();
    let train_clips: Vec<Clip> = read(Some(opts.train_stride))?
        .into_iter()
        .filter(|c| train_videos.contains(c.video_id.as_str()))
        .map(|mut c| {
            c.split = Some("train".into());
            c
        })
        .collect();
    let train_clips = &train_clips;
    let data = opts.out.join("data");
    std::fs::create_dir_all(&data)
        .map_err(|e| fsutil::FileError::new(&data, "cannot create the folder", e))?;
    let manifest = |name: &str, clips: &[Clip]| -> Result<PathBuf, BenchError> {
        let path = data.join(format!("{name}.jsonl"));
        write_manifest(&path, clips)?;
        Ok(path)
    };
    let (train_path, val_path, test_path) = (
        manifest("train", train_clips)?,
        manifest("val", val_clips)?,
        manifest("test", test_clips)?,
    );
    let meteor = Meteor::english();
    let table = training_memory(&opts.csv, vocab, &train_videos)?;
    let base = baselines(vocab, &table, test_clips, &meteor);
    let actions = ActionVocab::from_vocabulary(vocab);
    let train_set = load_examples(&train_path, vocab, &actions)?;
    let val_set = load_examples(&val_path, vocab, &actions)?;
    let test_set = load_examples(&test_path, vocab, &actions)?;
    let device = Device::Cpu;
    // (name, folder, lexicon input, copy head, clause positions)
    let all: &[(&str, &str, bool, bool, bool)] = &[
        (
            "words + lexicon + copy + clauses",
            "clauses",
            true,
            true,
            true,
        ),
        ("words + lexicon + copy", "copy", true, true, false),
        ("words + lexicon", "lexicon", true, false, false),
        ("words", "words", false, false, false),
    ];
    let variants = if opts.ablate_lexicon { all } else { &all[..1] };
    let training = TextTraining {
        epochs: opts.epochs,
        batch_size: opts.batch_size,
        lr: opts.lr,
        schedule: opts.schedule,
        progress: opts.progress,
    };
    let mut models = Vec::new();
    let progress = if opts.progress {
        Progress::new(
            "bench epic",
            (variants.len() * opts.seeds.len()) as u64,
            "models",
        )
    } else {
        Progress::hidden()
    };
    for &(name, dir_name, lexicon, copy, clauses) in variants {
        let mut runs = Vec::new();
        for &seed in &opts.seeds {
            progress.println(format!("bench epic: training {name}, seed {seed}"));
            let dir = opts
                .out
                .join("models")
                .join(format!("{dir_name}-seed{seed}"));
            let mut config = opts.config.clone();
            config.copy_lexicon = copy;
            config.clause_positions = clauses;
            let logs = training.train(
                FreshModel {
                    config,
                    seed,
                    lexicon,
                    id: format!("{}-epic-text", opts.config.name),
                },
                vocab,
                (&train_set, &train_path),
                &val_set,
                &dir,
            )?;
            let mut best = checkpoint::load_for(&dir, &device, vocab)?;
            let decode = DecodeOptions::within(vocab, &best.vocab.actions, None);
            let (test, _) = evaluate(&best, &test_set, &HashSet::new(), &decode, &meteor)?;
            // The same network with the training narrations as its memory.
            best.memory = Some(std::sync::Arc::new(table.clone()));
            let (with_memory, _) = evaluate(&best, &test_set, &HashSet::new(), &decode, &meteor)?;
            tracing::info!(
                name,
                seed,
                meteor = test.meteor,
                with_memory = with_memory.meteor,
                "trained and scored"
            );
            runs.push(SeedRun {
                seed,
                best_epoch: logs.iter().rfind(|l| l.best).map(|l| l.epoch),
                test,
                with_memory,
            });
            progress.inc(1);
        }
        let test = ScoreStats::of(&runs.iter().map(|r| r.test).collect::<Vec<_>>());
        let with_memory = ScoreStats::of(&runs.iter().map(|r| r.with_memory).collect::<Vec<_>>());
        models.push(ModelResult {
            name: name.into(),
            lexicon,
            copy,
            clauses,
            runs,
            test,
            with_memory,
        });
    }
    let results = EpicResults {
        format: "sous.bench.epic/1",
        csv: opts.csv.clone(),
        clip_steps: opts.clip_steps,
        train_stride: opts.train_stride,
        split_seed: opts.split_seed,
        split: SplitSizes {
            train_clips: train_clips.len(),
            val_clips: val_clips.len(),
            test_clips: test_clips.len(),
            train_videos: video_count(train_chunks),
            val_videos: video_count(val_clips),
            test_videos: video_count(test_clips),
        },
        config: opts.config.clone(),
        epochs: opts.epochs,
        batch_size: opts.batch_size,
        lr: opts.lr,
        schedule: opts.schedule,
        narrations: base.narrations,
        dictionary: base.dictionary,
        lookup: base.lookup,
        lookup_narrations: table.len(),
        models,
    };
    write_report(
        &opts.out,
        "epic.json",
        "EPIC.md",
        &results,
        &markdown(&results),
    )?;
    Ok(results)
}

/// The results as a Markdown table.
pub fn markdown(r: &EpicResults) -> String {
    let single = |s: &Scores| ScoreStats::of(&[*s]).expect("one run");
    let file = file_names(&r.csv);
    let mut out = format!(
        "# The text branch on EPIC-KITCHENS-100 narrations\n\n\
         Clips of {} consecutive steps from {file}, split by video (seed {}). Training: {} clips \
         (a window starting every {} rows) of {} videos; validation: {} clips of {} videos; \
         test: {} clips of {} held-out videos. Scores on the test clips; models as mean ± std \
         over {} seeds (config `{}`, {} epochs, batch {}, lr {}{}).\n\n{TABLE_HEAD}\n",
        r.clip_steps,
        r.split_seed,
        r.split.train_clips,
        r.train_stride,
        r.split.train_videos,
        r.split.val_clips,
        r.split.val_videos,
        r.split.test_clips,
        r.split.test_videos,
        r.models.first().map_or(0, |m| m.runs.len()),
        r.config.name,
        r.epochs,
        r.batch_size,
        r.lr,
        r.schedule,
    );
    out.push_str(&table_row("narrations as output", &single(&r.narrations)));
    out.push('\n');
    out.push_str(&table_row("dictionary parser", &single(&r.dictionary)));
    out.push('\n');
    out.push_str(&table_row(
        &format!(
            "lookup table ({} training narrations), else the dictionary parser",
            r.lookup_narrations
        ),
        &single(&r.lookup),
    ));
    out.push('\n');
    for m in &r.models {
        if let Some(stats) = &m.test {
            out.push_str(&table_row(&format!("model: {}", m.name), stats));
            out.push('\n');
        }
        if let Some(stats) = &m.with_memory {
            out.push_str(&table_row(
                &format!("model: {} + narration memory", m.name),
                stats,
            ));
            out.push('\n');
        }
    }
    out
}
