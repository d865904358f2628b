//! `sous bench model`: trains the model sous bundles (models/default) on kitchen-bench and,
//! when given, EPIC-KITCHENS-100 narrations (every class of the official lists); scores it on
//! held-out in-house videos and held-out EPIC videos, next to the dictionary parser and the
//! lookup table of the training narrations on the same EPIC clips, and writes its model card
//! (MODEL.md and card.json) beside the checkpoint.
//!
//! The in-house videos are split as fold 0 of `sous bench run` (test: every third video of
//! its seeded order, validation: the next third, the rest joins training), and EPIC by video
//! as `sous bench epic` splits it; EPIC training reads every window of 5 consecutive steps (shorter at the end of a video).

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::path::{Path, PathBuf};

use candle_core::Device;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::epic::{Baselines, baselines, file_names, read_epic_files, training_memory};
use super::run::{Scorer, simulate_steps};
use super::spoken::{by_video, mixed, windows as spoken_windows};
use super::tasks::{caption, narration};
use super::{BenchError, KitchenClips, VideoSplit, split_by_video};
use crate::data::spoken::{HELD_OUT, SpokenStyle};
use crate::data::{Clip, ClipText, EpicOptions, FeaturePaths, epic_clips, write_manifest};
use crate::fsutil;
use crate::lesson::LoadedLesson;
use crate::metrics::{Meteor, Scores};
use crate::model::data::{Example, load_examples};
use crate::model::memory::StepSource;
use crate::model::train::{
    FreshModel, LrSchedule, Mode, TrainOptions, choose_memory, evaluate, evaluate_with,
    source_counts, train,
};
use crate::model::vocab::ActionVocab;
use crate::model::{ClauseSplit, DecodeOptions, ModelConfig, checkpoint};
use crate::motion::skills::SkillLibrary;
use crate::progress::Progress;
use crate::steps::Vocabulary;

/// Steps per EPIC clip.
const EPIC_CLIP_STEPS: usize = 5;
/// With `--sentences`: the clips of a few rows said as one sentence, and their ids' tags.
const SENTENCE_STEPS: [(usize, &str); 2] = [(2, "b"), (3, "t")];

/// What to train.
#[derive(Debug, Clone)]
pub struct BundleOptions {
    /// A `sous bench-data generate` folder.
    pub data: PathBuf,
    /// EPIC-100 annotation CSVs that share no video (EPIC_100_validation.csv and the UDA
    /// source files), split together by video; none: kitchen-bench alone.
    pub epic_csv: Vec<PathBuf>,
    /// Rows between the starts of the EPIC training windows (1: every window).
    pub epic_stride: usize,
    /// The checkpoint folder (models/default).
    pub out: PathBuf,
    /// Where the split's manifests go.
    pub work: PathBuf,
    pub config: ModelConfig,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub seed: u64,
    /// Keep the EPIC training narrations as the model's narration memory (`memory.json`).
    pub memory: bool,
    /// Say the EPIC training text as people talk (`sous bench spoken`'s mix): the windows
    /// and every row alone, each as the comma-joined narrations, one run of speech or in the
    /// training families of spoken style; the held-out videos are also scored as rows as
    /// narrated, rows spoken, rows in the held-out family and 5-step clips run on.
    pub spoken: bool,
    /// With `spoken`: also clips of 2 and 3 consecutive rows, said in the same mix, in
    /// training (starting every 4 and 6 rows) and validation (every 6 and 9), and scored on
    /// the held-out videos in the training families with new seeds: what a teacher says in
    /// one sentence ("open the fridge and take out the milk"), where training on 5-row windows
    /// and single rows alone teaches the decoder that several clauses are five steps.
    pub sentences: bool,
    /// Read subtitles through the pretrained text encoder too (`text_states`).
    pub text_states: bool,
    /// Reuse the model an earlier run trained to the end in `out` (its train.jsonl holds
    /// every epoch): score it and write its card again.
    pub resume: bool,
    /// Start from this checkpoint (a model of this recipe) instead of a fresh one: `epochs`
    /// more epochs of training.
    pub init: Option<PathBuf>,
    pub progress: bool,
    /// The command line, for the card.
    pub command: String,
}

/// A test set's scores.
#[derive(Debug, Clone, Serialize)]
pub struct TestScores {
    pub name: String,
    pub clips: usize,
    pub scores: Scores,
    /// With a narration memory: how many of the steps written came from each source.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub sources: BTreeMap<StepSource, usize>,
}

/// card.json.
#[derive(Debug, Clone, Serialize)]
pub struct ModelCard {
    pub format: &'static str,
    pub id: String,
    pub config: ModelConfig,
    pub parameters: usize,
    pub seed: u64,
    pub epochs: usize,
    pub best_epoch: Option<usize>,
    pub batch_size: usize,
    pub lr: f64,
    pub kitchen_bench_seed: Option<u64>,
    /// How often each kitchen-bench training clip is repeated per epoch.
    pub kitchen_repeat: usize,
    /// Narrations in the model's narration memory (none: no memory).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub memory_narrations: Option<usize>,
    /// Templates in the narration memory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_templates: Option<usize>,
    /// How the memory replaces the network's steps (`parts` or `whole`), chosen on the EPIC
    /// validation clips.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_rule: Option<String>,
    /// Below this probability of the network's verb, the parser's verb (chosen with the rule).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_verb_below: Option<f32>,
    /// Whether a step written again is kept (`kept` or `as-said`; chosen with the rule).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_repeats: Option<String>,
    /// Each rule and threshold tried, with its validation scores.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub memory_choice: Vec<MemoryChoice>,
    /// Whether the EPIC training text was said as people talk (`--spoken`).
    pub spoken: bool,
    /// Whether clips of 2 and 3 rows said as one sentence were trained on too (`--sentences`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub sentences: bool,
    /// Training, validation and test clips per source.
    pub clips: BTreeMap<String, [usize; 3]>,
    pub tests: Vec<TestScores>,
    /// The share of in-house test videos whose generated steps plan and simulate to success
    /// in the video's own scene (with task knowledge).
    pub simulated_success: Option<f64>,
    /// The EPIC annotation files (names) and the baselines on the same held-out EPIC clips.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epic: Option<EpicCard>,
    pub command: String,
}

/// One way of combining the memory with the network, on the EPIC validation clips.
#[derive(Debug, Clone, Serialize)]
pub struct MemoryChoice {
    pub rule: String,
    pub verb_below: f32,
    pub repeats: String,
    pub meteor: f64,
    pub task_success: f64,
}

/// What the card says of the EPIC part.
#[derive(Debug, Clone, Serialize)]
pub struct EpicCard {
    pub files: String,
    pub stride: usize,
    pub lookup_narrations: usize,
    pub baselines: Baselines,
}

/// One clip per annotated step of the kitchen-bench videos `videos` (ids), as the studio
/// cuts a lesson: the step's stretch of the video's features and the subtitle cues it
/// overlaps. The clips of `ego.jsonl` and `inhouse.jsonl` hold whole videos of 1 to 3 steps,
/// where a lesson's segments (the sample lessons') hold one step each. The manifest goes to
/// `work/<name>.jsonl`.
fn step_examples(
    data: &Path,
    vocab: &Vocabulary,
    actions: &ActionVocab,
    videos: &[String],
    work: &Path,
    name: &str,
) -> Result<Vec<Example>, BenchError> {
    let csv = data.join("annotations/EPIC_100_kitchen_bench.csv");
    let rows = epic_clips(&csv, vocab, &EpicOptions::one_step())?;
    let root = std::path::absolute(data)
        .map_err(|e| fsutil::FileError::new(data, "cannot find the folder", e))?;
    let wanted: HashSet<&str> = videos.iter().map(String::as_str).collect();
    let mut tracks = BTreeMap::new();
    let mut clips = Vec::new();
    for mut clip in rows {
        if !wanted.contains(clip.video_id.as_str()) {
            continue;
        }
        if !tracks.contains_key(&clip.video_id) {
            let lesson_path = data
                .join("lessons")
                .join(&clip.video_id)
                .join("lesson.json");
            let lesson =
                LoadedLesson::load(&lesson_path).map_err(|e| BenchError::Invalid(e.to_string()))?;
            let track = lesson
                .subtitle_track()
                .map_err(|e| BenchError::Invalid(e.to_string()))?;
            tracks.insert(clip.video_id.clone(), track);
        }
        clip.subtitle = tracks[&clip.video_id]
            .as_ref()
            .map(|t| t.text_between(clip.start_secs, clip.end_secs))
            .filter(|t| !t.is_empty());
        clip.features = Some(FeaturePaths {
            dir: Some(
                root.join("features")
                    .join(&clip.video_id)
                    .to_string_lossy()
                    .into_owned(),
            ),
            ..Default::default()
        });
        clip.domain = "kitchen-bench-step".into();
        clips.push(clip);
    }
    if clips.is_empty() {
        return Err(BenchError::Invalid(format!(
            "{}: none of its steps is of the videos {}",
            csv.display(),
            videos.join(", ")
        )));
    }
    let path = work.join(format!("{name}.jsonl"));
    write_manifest(&path, &clips)?;
    Ok(load_examples(&path, vocab, actions)?)
}

/// A kitchen-bench clip with its subtitle said again, for one repeat of an epoch: kept as the
/// video has it (a third), its steps as new free captions (a third), or its steps' short
/// narrations in the `style` of speech (a third). A clip without action labels (web) keeps
/// its own.
fn said_again(example: &Example, style: &SpokenStyle, rng: &mut impl Rng) -> Example {
    let mut out = example.clone();
    let Some(actions) = example.action_text.as_deref() else {
        return out;
    };
    let steps: Vec<&str> = crate::model::memory::split_steps(actions).collect();
    if steps.is_empty() || example.subtitle.is_none() {
        return out;
    }
    out.subtitle = match rng.random_range(0..3) {
        0 => return out,
        1 => Some(
            steps
                .iter()
                .enumerate()
                .map(|(k, step)| caption(step, k.checked_sub(1).map(|p| steps[p]), rng))
                .collect::<Vec<_>>()
                .join(" "),
        ),
        _ => {
            let narrations: Vec<String> = steps.iter().map(|step| narration(step, rng)).collect();
            let narrations: Vec<&str> = narrations.iter().map(String::as_str).collect();
            Some(style.speak(&narrations, rng))
        }
    };
    out
}

/// The (epoch, best) of each epoch of a finished run's train.jsonl.
fn read_logs(dir: &Path) -> Result<Vec<(usize, bool)>, BenchError> {
    let path = dir.join("train.jsonl");
    let text = fsutil::read_text(&path, crate::limits::DATA)?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l)
                .map_err(|e| BenchError::Invalid(format!("{}: {e}", path.display())))?;
            let epoch = v["epoch"].as_u64().ok_or_else(|| {
                BenchError::Invalid(format!("{}: a line without an epoch", path.display()))
            })?;
            Ok((epoch as usize, v["best"].as_bool().unwrap_or(false)))
        })
        .collect()
}

/// Trains, scores and writes the model and its card.
pub fn run(vocab: &Vocabulary, opts: &BundleOptions) -> Result<ModelCard, BenchError> {
    let actions = ActionVocab::from_vocabulary(vocab);
    let KitchenClips { ego, web, folds } = KitchenClips::load(&opts.data, vocab)?;
    if folds.iter().any(Vec::is_empty) || ego.is_empty() {
        return Err(BenchError::Invalid(format!(
            "{}: the bundled model needs ego videos and at least 3 in-house ones (sous bench-data generate --videos 9 or more)",
            opts.data.display()
        )));
    }
    // Fold 0 of `sous bench run`: tested on fold 0, validated on 1, trained on 2.
    let [in_test, in_val, in_train]: [Vec<Example>; 3] = folds
        .try_into()
        .map_err(|_| BenchError::Invalid("kitchen-bench has 3 in-house folds".into()))?;

    std::fs::create_dir_all(&opts.work)
        .map_err(|e| fsutil::FileError::new(&opts.work, "cannot create the folder", e))?;
    let mut clips: BTreeMap<String, [usize; 3]> = BTreeMap::new();
    clips.insert("kitchen-bench ego".into(), [ego.len(), 0, 0]);
    clips.insert("kitchen-bench web (captions)".into(), [web.len(), 0, 0]);
    clips.insert(
        "kitchen-bench in-house".into(),
        [in_train.len(), in_val.len(), in_test.len()],
    );
    // Each step of the ego and in-house training videos also on its own, as a lesson's
    // segment; the in-house test videos' steps are a test set of their own.
    let ids = |set: &[Example]| -> Vec<String> { set.iter().map(|e| e.id.clone()).collect() };
    let train_videos: Vec<String> = ids(&ego).into_iter().chain(ids(&in_train)).collect();
    let steps_train = step_examples(
        &opts.data,
        vocab,
        &actions,
        &train_videos,
        &opts.work,
        "kitchen-steps-train",
    )?;
    let steps_test = step_examples(
        &opts.data,
        vocab,
        &actions,
        &ids(&in_test),
        &opts.work,
        "kitchen-steps-test",
    )?;
    clips.insert(
        "kitchen-bench steps (ego and in-house, one a clip)".into(),
        [steps_train.len(), 0, steps_test.len()],
    );
    let mut train_set: Vec<Example> = ego
        .iter()
        .chain(&web)
        .chain(&in_train)
        .chain(&steps_train)
        .cloned()
        .collect();
    let mut val_set = in_val.clone();
    let mut epic_test = Vec::new();
    let mut kitchen_repeat = 1;
    let mut epic_card = None;
    let mut memory = None;
    let mut epic_val = Vec::new();
    // With `spoken`: (name, file, clips) of the spoken test sets, then their examples.
    let mut spoken_tests: Vec<(String, &str, Vec<Clip>)> = Vec::new();
    let mut spoken_examples: Vec<(String, Vec<Example>)> = Vec::new();
    if !opts.epic_csv.is_empty() {
        let files = &opts.epic_csv;
        let read = |stride: Option<usize>| {
            read_epic_files(
                files,
                vocab,
                &EpicOptions {
                    clip_steps: EPIC_CLIP_STEPS,
                    split: None,
                    stride,
                    unknown: crate::data::UnknownClasses::Refuse,
                    subtitles: crate::data::ClipText::Narrations,
                },
            )
        };
        let VideoSplit {
            train: chunks,
            val,
            test,
        } = split_by_video(read(None)?, 0.1, 0.2, 0);
        if chunks.is_empty() || val.is_empty() || test.is_empty() {
            return Err(BenchError::Invalid(format!(
                "{}: too few videos for a train, validation and test split",
                file_names(files)
            )));
        }
        let videos: HashSet<&str> = chunks.iter().map(|c| c.video_id.as_str()).collect();
        let table = training_memory(files, vocab, &videos)?;
        epic_card = Some(EpicCard {
            files: file_names(files),
            stride: opts.epic_stride.max(1),
            lookup_narrations: table.len(),
            baselines: baselines(vocab, &table, &test, &Meteor::english()),
        });
        memory = opts.memory.then_some(table);
        let stride = opts.epic_stride.max(1);
        let (windows, window_count, spoken_val) = if opts.spoken {
            let rows = by_video(read_epic_files(files, vocab, &EpicOptions::one_step())?);
            let set = |clips: &[Clip]| -> BTreeSet<String> {
                clips.iter().map(|c| c.video_id.clone()).collect()
            };
            let training = SpokenStyle::training();
            let mix = mixed(&training, 1);
            let (train_videos, val_videos) = (set(&chunks), set(&val));
            // With `sentences`: the 2- and 3-row clips of `videos`, one starting every
            // `every` times its rows.
            let sentence_clips =
                |videos: &BTreeSet<String>, every: usize, split: &str| -> Vec<Clip> {
                    if !opts.sentences {
                        return Vec::new();
                    }
                    SENTENCE_STEPS
                        .iter()
                        .flat_map(|&(k, tag)| {
                            spoken_windows(&rows, videos, k, every * k, tag, split, &mix)
                        })
                        .collect()
                };
            let mut w = spoken_windows(
                &rows,
                &train_videos,
                EPIC_CLIP_STEPS,
                stride,
                "w",
                "train",
                &mix,
            );
            w.extend(spoken_windows(
                &rows,
                &train_videos,
                1,
                1,
                "r",
                "train",
                &mix,
            ));
            w.extend(sentence_clips(&train_videos, 2, "train"));
            // kitchen-bench keeps its share of an epoch against all these text-only clips
            // (counted against the 5-row windows alone, it fell from a third to a seventh and
            // the audio-visual path learned less: docs/results.md).
            let count = w.len();
            let mut v = spoken_windows(&rows, &val_videos, 1, 3, "r", "val", &mix);
            v.extend(sentence_clips(&val_videos, 3, "val"));
            // Test wording from seeds training never used.
            let said = |style: SpokenStyle, seed: u64| {
                move |_: &str| ClipText::Spoken {
                    style: style.clone(),
                    seed,
                }
            };
            type SaidAs = Box<dyn Fn(&str) -> ClipText>;
            let sets: [(&str, &str, usize, SaidAs); 4] = [
                (
                    "rows-narrated",
                    "one row a clip, as narrated",
                    1,
                    Box::new(|_: &str| ClipText::Narrations),
                ),
                (
                    "rows-spoken",
                    "one row a clip, spoken",
                    1,
                    Box::new(said(training.clone(), 1001)),
                ),
                (
                    "rows-held-out",
                    "one row a clip, the held-out spoken family on every step",
                    1,
                    Box::new(said(SpokenStyle::new(&[HELD_OUT], 1.0), 1002)),
                ),
                (
                    "clips-run-on",
                    "5-step clips run on",
                    EPIC_CLIP_STEPS,
                    Box::new(said(SpokenStyle::new(&[], 0.0), 1003)),
                ),
            ];
            let sentence_sets: Vec<(&str, &str, usize, SaidAs)> = if opts.sentences {
                vec![
                    (
                        "clips-2-spoken",
                        "2-step clips, spoken as one sentence",
                        2,
                        Box::new(said(training.clone(), 1004)),
                    ),
                    (
                        "clips-3-spoken",
                        "3-step clips, spoken as one sentence",
                        3,
                        Box::new(said(training.clone(), 1005)),
                    ),
                ]
            } else {
                Vec::new()
            };
            let test_videos = set(&test);
            for (file, name, k, text) in sets.into_iter().chain(sentence_sets) {
                let clips = spoken_windows(
                    &rows,
                    &test_videos,
                    k,
                    k,
                    if k == 1 { "r" } else { "w" },
                    "test",
                    &*text,
                );
                spoken_tests.push((format!("EPIC-100 held-out videos: {name}"), file, clips));
            }
            // The rows whose narration no training row has: what the memory cannot recall
            // whole (templates still may).
            if let (Some(table), Some((_, _, rows))) = (&memory, spoken_tests.first()) {
                let unseen: Vec<Clip> = rows
                    .iter()
                    .filter(|c| c.subtitle.as_deref().is_none_or(|s| table.get(s).is_none()))
                    .cloned()
                    .collect();
                spoken_tests.push((
                    "EPIC-100 held-out videos: one row a clip, narrations never seen in training"
                        .into(),
                    "rows-unseen",
                    unseen,
                ));
            }
            (w, count, v)
        } else {
            let w: Vec<Clip> = read(Some(stride))?
                .into_iter()
                .filter(|c| videos.contains(c.video_id.as_str()))
                .collect();
            let count = w.len();
            (w, count, Vec::new())
        };
        let manifest = |name: &str, clips: &[Clip]| -> Result<Vec<Example>, BenchError> {
            let path = opts.work.join(format!("epic-{name}.jsonl"));
            write_manifest(&path, clips)?;
            Ok(load_examples(&path, vocab, &actions)?)
        };
        let mut val = val;
        val.extend(spoken_val);
        let (e_train, e_val) = (manifest("train", &windows)?, manifest("val", &val)?);
        epic_test = manifest("test", &test)?;
        for (name, file, clips) in std::mem::take(&mut spoken_tests) {
            spoken_examples.push((name, manifest(&format!("test-{file}"), &clips)?));
        }
        epic_val = e_val.clone();
        clips.insert(
            "EPIC-100 narrations".into(),
            [e_train.len(), e_val.len(), epic_test.len()],
        );
        // kitchen-bench's few videos are repeated, as wholes, to a quarter of the EPIC
        // training clips (their steps as often), so the audio-visual path is not drowned by
        // the text-only clips.
        let whole = train_set.len() - steps_train.len();
        let repeat = (window_count / (4 * whole.max(1))).max(1);
        let kitchen = std::mem::take(&mut train_set);
        let training_style = SpokenStyle::training();
        for r in 0..repeat {
            if opts.spoken && r > 0 {
                // Each repeat's wording of its own, so the kitchen's few subtitles are not
                // learned by heart (the first repeat keeps the videos' own).
                let mut rng = ChaCha8Rng::seed_from_u64(opts.seed.wrapping_mul(7919) ^ r as u64);
                train_set.extend(
                    kitchen
                        .iter()
                        .map(|e| said_again(e, &training_style, &mut rng)),
                );
            } else {
                train_set.extend(kitchen.iter().cloned());
            }
        }
        kitchen_repeat = repeat;
        train_set.extend(e_train);
        val_set.extend(e_val);
    }

    let device = Device::Cpu;
    // The text path's additions that let it read narrations about as well as the dictionary
    // parser (docs/results.md): the copy head and clause positions, with the lexicon input.
    let mut config = opts.config.clone();
    config.copy_lexicon = true;
    // Commas mark the steps only where every subtitle is comma-joined narrations; speech's
    // clauses are found at its verbs.
    config.clause_positions = true;
    config.clause_split = if opts.spoken {
        ClauseSplit::Verbs
    } else {
        ClauseSplit::Punctuation
    };
    if opts.text_states {
        config.text_states = Some(
            crate::features::minilm::shared()
                .map_err(|e| BenchError::Invalid(e.to_string()))?
                .encoder
                .dim(),
        );
    }
    let logs = if opts.resume && super::run::finished(&opts.out, opts.epochs) {
        tracing::info!(model = %opts.out.display(), "reused: trained to the end by an earlier run");
        read_logs(&opts.out)?
    } else {
        let mut model = match &opts.init {
            // Go on training a model of the same recipe (its vocabularies and widths).
            Some(dir) => {
                let mut m = checkpoint::load_for(dir, &device, vocab)?;
                if m.vocab.actions != actions {
                    return Err(BenchError::Invalid(format!(
                        "{}: the model's action vocabulary differs from this one ({} tokens, here {})",
                        dir.display(),
                        m.vocab.actions.len(),
                        actions.len()
                    )));
                }
                crate::model::data::check_widths(&train_set, &m.config, &opts.data)?;
                // The memory is made again from this run's training narrations.
                m.memory = None;
                m
            }
            None => FreshModel {
                config,
                seed: opts.seed,
                lexicon: true,
                id: "default".into(),
            }
            .build(vocab, &train_set, &opts.data.join("ego.jsonl"), &device)?,
        };
        train(
            &mut model,
            &train_set,
            Some(&val_set),
            &TrainOptions {
                mode: Mode::Multitask,
                epochs: opts.epochs,
                batch_size: opts.batch_size,
                lr: opts.lr,
                schedule: LrSchedule::CONSTANT,
                seed: opts.seed,
                drop: HashSet::new(),
                out: opts.out.clone(),
                progress: opts.progress,
                control: None,
            },
        )?
        .iter()
        .map(|l| (l.epoch, l.best))
        .collect()
    };
    let mut best = checkpoint::load_for(&opts.out, &device, vocab)?;
    let meteor = Meteor::english();
    let none = HashSet::new();
    let plain = DecodeOptions::within(vocab, &best.vocab.actions, None);
    // The network alone on the EPIC test clips (whatever memory an earlier run left), then
    // with this run's narration memory: the model as it is bundled, scored on every test set.
    best.memory = None;
    let progress = |what: &str, n: usize| {
        if opts.progress {
            Progress::new(what, n as u64, "clips")
        } else {
            Progress::hidden()
        }
    };
    let network_alone = if epic_test.is_empty() {
        None
    } else {
        Some(
            evaluate_with(
                &best,
                &epic_test,
                &none,
                &plain,
                &meteor,
                &progress("scoring the network alone on EPIC", epic_test.len()),
            )?
            .0,
        )
    };
    // The memory's rule and verb threshold: those under which the most EPIC validation clips
    // come out right.
    let mut memory_choice = Vec::new();
    let memory_rule = match memory {
        Some(table) if !epic_val.is_empty() => {
            let (chosen, candidates) = choose_memory(
                &best,
                &table,
                &epic_val,
                &plain,
                &meteor,
                &progress("validation, the memory's rule", epic_val.len()),
            )?;
            memory_choice = candidates
                .into_iter()
                .map(|c| MemoryChoice {
                    rule: c.rule.name().to_string(),
                    verb_below: c.verb_below,
                    repeats: c.repeats.name().to_string(),
                    meteor: c.scores.meteor,
                    task_success: c.scores.task_success,
                })
                .collect();
            let rule = (chosen.rule(), chosen.verb_below(), chosen.repeats());
            best.memory = Some(std::sync::Arc::new(chosen));
            Some(rule)
        }
        table => {
            best.memory = table.map(std::sync::Arc::new);
            best.memory
                .as_ref()
                .map(|m| (m.rule(), m.verb_below(), m.repeats()))
        }
    };
    checkpoint::save(&best, &opts.out)?;

    let mut scorer = Scorer::new(vocab, &meteor, &plain, &opts.data);
    let mut rows = BTreeMap::new();
    scorer.score(&mut rows, "plain", &best, &in_test, &none, false)?;
    let steps = scorer.score(&mut rows, "knowledge", &best, &in_test, &none, true)?;
    let mut tests = vec![
        TestScores {
            name: "kitchen-bench in-house".into(),
            clips: in_test.len(),
            scores: rows["plain"][0],
            sources: BTreeMap::new(),
        },
        TestScores {
            name: "kitchen-bench in-house + task knowledge".into(),
            clips: in_test.len(),
            scores: rows["knowledge"][0],
            sources: BTreeMap::new(),
        },
    ];
    let (scores, clip_rows) = evaluate(&best, &steps_test, &none, &plain, &meteor)?;
    tests.push(TestScores {
        name: "kitchen-bench in-house steps (one a clip, as lesson segments)".into(),
        clips: steps_test.len(),
        scores,
        sources: source_counts(&clip_rows),
    });
    let skills = std::sync::Arc::new(
        SkillLibrary::bundled().map_err(|e| BenchError::Invalid(e.to_string()))?,
    );
    let shared_vocab = std::sync::Arc::new(vocab.clone());
    let simulated = in_test
        .iter()
        .zip(&steps)
        .filter(|(e, s)| {
            let scene = opts.data.join("scenes").join(format!("{}.json", e.id));
            simulate_steps(&scene, &shared_vocab, &skills, s)
        })
        .count();
    if let Some(alone) = network_alone {
        let (scores, clip_rows) = evaluate_with(
            &best,
            &epic_test,
            &none,
            &plain,
            &meteor,
            &progress("scoring on EPIC", epic_test.len()),
        )?;
        tests.push(TestScores {
            name: "EPIC-100 held-out videos (5-step clips)".into(),
            clips: epic_test.len(),
            scores,
            sources: source_counts(&clip_rows),
        });
        if best.memory.is_some() {
            tests.push(TestScores {
                name: "EPIC-100 held-out videos, the network alone (no narration memory)".into(),
                clips: epic_test.len(),
                scores: alone,
                sources: BTreeMap::new(),
            });
        }
        for (name, set) in &spoken_examples {
            let (scores, clip_rows) = evaluate_with(
                &best,
                set,
                &none,
                &plain,
                &meteor,
                &progress(name, set.len()),
            )?;
            tests.push(TestScores {
                name: name.clone(),
                clips: set.len(),
                scores,
                sources: source_counts(&clip_rows),
            });
        }
    }
    let kitchen_bench_seed =
        fsutil::read_text(&opts.data.join("bench-data.json"), crate::limits::CONFIG)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v.get("seed").and_then(|s| s.as_u64()));
    let card = ModelCard {
        format: "sous.model-card/1",
        id: best.id.clone(),
        config: best.config.clone(),
        parameters: best.params.count(),
        seed: opts.seed,
        epochs: opts.epochs,
        best_epoch: logs.iter().rfind(|l| l.1).map(|l| l.0),
        memory_narrations: best.memory.as_ref().map(|m| m.len()),
        memory_templates: best.memory.as_ref().map(|m| m.templates()),
        memory_rule: memory_rule.map(|r| r.0.name().to_string()),
        memory_verb_below: memory_rule.map(|r| r.1),
        memory_repeats: memory_rule.map(|r| r.2.name().to_string()),
        memory_choice,
        spoken: opts.spoken,
        sentences: opts.spoken && opts.sentences,
        batch_size: opts.batch_size,
        lr: opts.lr,
        kitchen_bench_seed,
        kitchen_repeat,
        clips,
        tests,
        simulated_success: (!in_test.is_empty()).then(|| simulated as f64 / in_test.len() as f64),
        epic: epic_card,
        command: opts.command.clone(),
    };
    super::write_report(&opts.out, "card.json", "MODEL.md", &card, &markdown(&card))?;
    Ok(card)
}

/// What the card's memory rule (`parts`, the default, `whole` or `recalled`) does, in words.
fn memory_rule_prose(c: &ModelCard) -> String {
    let exact = "so annotators' conventions that the words do not give (`close tap` is \
                 `turn-off tap`) are kept exactly";
    if c.memory_rule.as_deref() == Some("recalled") {
        return format!(
            "Where every part of a subtitle (split at punctuation) is a remembered narration \
             or reads through a template, their steps replace the network's, {exact}; where \
             the network wrote one step a part, each part recalled replaces its step and the \
             others keep the network's; anywhere else the network's steps stand (the \
             `recalled` rule, chosen on validation over `parts`, which also reads the other \
             parts with the dictionary parser, and `whole`)."
        );
    }
    if c.memory_rule.as_deref() == Some("whole") {
        return format!(
            "Where every part of a subtitle (split at punctuation) is a remembered narration \
             or reads through a template, their steps replace the network's, {exact}; \
             anywhere else the network's steps stand (the `whole` rule, chosen on validation \
             over `parts`, which also replaces the network's step of each part recalled)."
        );
    }
    let sure = c
        .memory_verb_below
        .unwrap_or(crate::model::memory::VERB_CONFIDENCE);
    format!(
        "Where a subtitle's parts (split at punctuation) are remembered narrations or read \
         through a template, their steps replace the network's (all of them, or one step a \
         part when the network wrote as many), {exact}. For the other parts, where the \
         dictionary parser reads a part as one step that names every noun the network wrote, \
         its step replaces the network's where the network gave its verb a probability below \
         {sure}, and otherwise its nouns do where they hold the network's in the same order \
         (the network keeps its verb)."
    )
}

/// The model card as Markdown.
pub fn markdown(c: &ModelCard) -> String {
    let memory = match c.memory_narrations {
        Some(n) => format!(
            " Beside the network it keeps a narration memory (`memory.json`): the steps of \
             each of the {n} distinct EPIC training narrations (their most frequent ones), and \
             {t} templates: narrations with the phrases that name a noun left open and the \
             other words stemmed (`take # from #` -> `take $0 $1`), each kept where at least \
             {min} training narrations read through it and {share:.0}% of them have the same \
             steps. {rule} The scores below are the model with its memory, and the network \
             alone on the EPIC clips.",
            t = c.memory_templates.unwrap_or(0),
            min = crate::model::memory::TEMPLATE_MIN_COUNT,
            share = crate::model::memory::TEMPLATE_MIN_SHARE * 100.0,
            rule = memory_rule_prose(c),
        ),
        None => String::new(),
    };
    let encoder = match c.config.text_states {
        Some(d) => format!(
            " Each subtitle word is also read through the {d}-d token states of the pretrained \
             text encoder all-MiniLM-L6-v2 (frozen, gated; Apache-2.0), which `scripts/setup` \
             installs beside sous (`sous paths`); without it, `sous generate` and the studio \
             say how to install it and write the dictionary parser's steps."
        ),
        None => String::new(),
    };
    let mut out = format!(
        "# {id}\n\n\
         The model sous uses when no other is chosen (`sous studio`, `sous generate`, \
         `sous eval`). It reads a segment's video and audio features (the built-in \
         extractors) and its subtitle words, each word also through the classes the step \
         vocabulary's instance lists give it{clause}, and writes the \
         segment's steps in the classes of the EPIC-KITCHENS-100 lists sous ships (97 verbs, \
         300 nouns), copying a class a word names where that is likelier (the copy head); a caption decoder was trained alongside \
         (multi-task).{encoder}{memory}\n\n\
         ## Configuration\n\n\
         `{name}` ({params} parameters): d_av {d_av}, d_t {d_t}, d_c {d_c}, {layers} layers, \
         {heads} heads, dropout {dropout}, label smoothing {ls}; visual input {vin}, audio \
         input {ain}; {v_act} action, {v_cap} caption and {v_txt} subtitle tokens. Trained \
         multi-task for {epochs} epochs (best by validation METEOR: epoch {best}), batch \
         {batch}, learning rate {lr}, seed {seed}.\n\n\
         ## Data\n\n| source | training | validation | test |\n|---|---|---|---|\n",
        id = c.id,
        clause = match (c.config.clause_positions, c.config.clause_split) {
            (false, _) => "",
            (true, ClauseSplit::Punctuation) => {
                " and the index of its clause (clauses end at punctuation)"
            }
            (true, ClauseSplit::Verbs) => {
                " and the index of its clause (a clause begins where a word names a verb \
                 after a verb and a noun; punctuation is not read)"
            }
        },
        name = c.config.name,
        params = c.parameters,
        d_av = c.config.d_av,
        d_t = c.config.d_t,
        d_c = c.config.d_c,
        layers = c.config.layers,
        heads = c.config.heads,
        dropout = c.config.dropout,
        ls = c.config.label_smoothing,
        vin = c.config.visual_in,
        ain = c.config.audio_in,
        v_act = c.config.v_act,
        v_cap = c.config.v_cap,
        v_txt = c.config.v_txt,
        epochs = c.epochs,
        best = c
            .best_epoch
            .map_or_else(|| "none".to_string(), |e| e.to_string()),
        batch = c.batch_size,
        lr = c.lr,
        seed = c.seed,
    );
    for (name, [train, val, test]) in &c.clips {
        out.push_str(&format!("| {name} | {train} | {val} | {test} |\n"));
    }
    let epic_text = match &c.epic {
        Some(e) => format!(
            " EPIC-100: every annotation row of {}, split by video (10 % validation, 20 % test, \
             split seed 0), training on the windows of {EPIC_CLIP_STEPS} steps starting every \
             {} rows (shorter at the end of a video){}.{}",
            e.files,
            e.stride,
            if c.spoken {
                format!(
                    " and on every row alone{}, each clip said, by its id, as the comma-joined \
                     narrations (a quarter), one run of speech with plain joins (a quarter) or \
                     in the spoken-style families of `sous bench spoken` (half; the held-out \
                     family, frames, never)",
                    if c.sentences {
                        " and on clips of 2 and 3 rows starting every 4 and 6 rows (a \
                         teacher's sentence)"
                    } else {
                        ""
                    }
                )
            } else {
                String::new()
            },
            match &c.memory_rule {
                Some(rule) => format!(
                    " The memory's rule (`{rule}`), verb threshold ({}) and steps written \
                     again (`{}`: kept, or dropped while a clip has more steps than its subtitle \
                     says verbs) were \
                     chosen on the EPIC validation clips, of {} tried, by task success.",
                    c.memory_verb_below
                        .unwrap_or(crate::model::memory::VERB_CONFIDENCE),
                    c.memory_repeats.as_deref().unwrap_or("kept"),
                    c.memory_choice.len().max(1)
                ),
                None => String::new(),
            }
        ),
        None => String::new(),
    };
    out.push_str(&format!(
        "\nkitchen-bench: `sous bench-data generate` with seed {}; in-house videos split as \
         fold 0 of `sous bench run`; each kitchen-bench training clip is seen {} times an epoch \
         (the whole videos a quarter of the EPIC training clips, their steps as many again){}.{epic_text}\
         \n\n## Licence\n\nThe weights and the narration memory are learned from EPIC-KITCHENS-100 \
         annotations, which are CC BY-NC 4.0, and are shared under the same licence: CC BY-NC \
         4.0, for non-commercial use, attributing EPIC-KITCHENS-100 (Damen et al., IJCV 2022). \
         sous's code is MIT.\n\n## Scores\n\n| test set | clips | BLEU-1 | BLEU-2 | METEOR | WER | action error | task success |\n|---|---|---|---|---|---|---|---|\n",
        c.kitchen_bench_seed
            .map_or_else(|| "unknown".to_string(), |s| s.to_string()),
        c.kitchen_repeat,
        if c.spoken {
            "; after the first time, a labelled clip's subtitle is said again each time: kept \
             (a third), as new free captions of its steps (a third) or as its steps' \
             narrations in the spoken-style families (a third)"
        } else {
            ""
        }
    ));
    let row = |name: &str, clips: usize, s: &Scores| {
        format!(
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
            name, clips, s.bleu1, s.bleu2, s.meteor, s.wer, s.action_error, s.task_success
        )
    };
    for t in &c.tests {
        out.push_str(&row(&t.name, t.clips, &t.scores));
    }
    if let Some(e) = &c.epic {
        let clips = e.baselines.dictionary.n;
        out.push_str(&row(
            "EPIC-100 held-out: dictionary parser (baseline)",
            clips,
            &e.baselines.dictionary,
        ));
        out.push_str(&row(
            &format!(
                "EPIC-100 held-out: lookup table of {} training narrations, else the parser (baseline)",
                e.lookup_narrations
            ),
            clips,
            &e.baselines.lookup,
        ));
        out.push_str(&row(
            "EPIC-100 held-out: the narrations as output (baseline)",
            clips,
            &e.baselines.narrations,
        ));
    }
    let traced: Vec<&TestScores> = c.tests.iter().filter(|t| !t.sources.is_empty()).collect();
    if c.memory_narrations.is_some() && !traced.is_empty() {
        out.push_str(
            "\nWho wrote the steps (the share of the steps written): the network, the narration \
             memory (a training narration remembered whole, or a template), the dictionary \
             parser (its whole step), or the network's verb with the parser's nouns.\n\n\
             | test set | steps | network | remembered | template | parser | network's verb, parser's nouns |\n\
             |---|---|---|---|---|---|---|\n",
        );
        for t in traced {
            let total: usize = t.sources.values().sum();
            let share = |s: StepSource| {
                let n = t.sources.get(&s).copied().unwrap_or(0);
                format!("{:.1} %", 100.0 * n as f64 / total.max(1) as f64)
            };
            out.push_str(&format!(
                "| {} | {total} | {} | {} | {} | {} | {} |\n",
                t.name,
                share(StepSource::Network),
                share(StepSource::Remembered),
                share(StepSource::Template),
                share(StepSource::Parser),
                share(StepSource::ParserNouns)
            ));
        }
    }
    if let Some(s) = c.simulated_success {
        out.push_str(&format!(
            "\nTask success by planning and simulating the generated steps of the in-house test \
             videos in each video's own scene (with task knowledge): {s:.3}.\n"
        ));
    }
    out.push_str(&format!(
        "\nTask success is the share of clips whose steps are all right. One seed: the spread \
         over seeds is in docs/results.md.\n\n## Reproduce\n\n```sh\n{}\n```\n",
        c.command
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::steps::{Lexicon, format_class_steps};

    fn clip(subtitle: &str, actions: Option<&str>) -> Example {
        Example {
            id: "kb_inhouse_000".into(),
            visual: None,
            audio: None,
            text_vectors: None,
            subtitle: Some(subtitle.into()),
            actions: None,
            action_text: actions.map(str::to_string),
            caption: None,
        }
    }

    #[test]
    fn kitchen_subtitles_said_again_still_name_their_steps() {
        let vocab = Vocabulary::kitchen();
        let lexicon = Lexicon::new(&vocab);
        let style = SpokenStyle::training();
        let original =
            "put the cereal bowl on the counter now fill the cereal bowl with the cereal";
        let example = clip(original, Some("put bowl, pour cereal bowl"));
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut kept = 0;
        let mut said = BTreeSet::new();
        for _ in 0..60 {
            let again = said_again(&example, &style, &mut rng);
            let text = again.subtitle.clone().unwrap();
            assert_eq!(
                again.action_text, example.action_text,
                "the labels are kept"
            );
            if text == original {
                kept += 1;
                continue;
            }
            // Each step's verb and objects are still said.
            for word in ["bowl", "cereal"] {
                assert!(text.contains(word), "{word} lost: {text}");
            }
            said.insert(text);
        }
        assert!((10..=30).contains(&kept), "about a third kept: {kept}");
        assert!(said.len() >= 20, "many wordings: {}", said.len());
        // The parser reads the step a third of the new wordings name (free captions may say
        // `fill` for a pour, as people do), so at least some of them read back exactly.
        let exact = said
            .iter()
            .filter(|t| format_class_steps(&lexicon.parse(t)) == "put bowl, pour cereal bowl")
            .count();
        assert!(exact > 0, "{said:?}");
        // A web clip has no labels to say again: kept as it is.
        let web = clip("pour some milk", None);
        assert_eq!(said_again(&web, &style, &mut rng).subtitle, web.subtitle);
    }
    #[test]
    fn the_card_says_what_the_memory_rule_chosen_does() {
        let card = |rule: Option<&str>| ModelCard {
            format: "sous.model-card/1",
            id: "sous-test".into(),
            config: ModelConfig::preset("tiny").unwrap(),
            parameters: 1,
            seed: 1,
            epochs: 1,
            best_epoch: Some(1),
            batch_size: 8,
            lr: 1e-3,
            kitchen_bench_seed: Some(1),
            kitchen_repeat: 1,
            memory_narrations: Some(10),
            memory_templates: Some(2),
            memory_rule: rule.map(str::to_string),
            memory_verb_below: Some(0.7),
            memory_repeats: Some("kept".into()),
            memory_choice: Vec::new(),
            spoken: true,
            sentences: false,
            clips: BTreeMap::new(),
            tests: Vec::new(),
            simulated_success: None,
            epic: None,
            command: "sous bench model".into(),
        };
        let whole = markdown(&card(Some("whole")));
        assert!(
            whole.contains("the network's steps stand (the `whole` rule"),
            "{whole}"
        );
        assert!(!whole.contains("For the other parts"), "{whole}");
        let recalled = markdown(&card(Some("recalled")));
        assert!(recalled.contains("the `recalled` rule"), "{recalled}");
        assert!(!recalled.contains("For the other parts"), "{recalled}");
        for parts in [markdown(&card(Some("parts"))), markdown(&card(None))] {
            assert!(parts.contains("For the other parts"), "{parts}");
            assert!(parts.contains("a probability below 0.7"), "{parts}");
            assert!(!parts.contains("`whole` rule"), "{parts}");
        }
    }
}
