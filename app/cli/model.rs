use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::Args;
use serde::Serialize;

use super::print_json;
use super::vocab::VocabArgs;
use crate::bundle::model_or_bundled;
use crate::lesson::LoadedLesson;
use crate::metrics::interval::{Interval, video_interval};
use crate::metrics::{Meteor, Scores, clip_success};
use crate::model::data::{Example, Modality, check_widths, load_examples, load_examples_to_score};
use crate::model::memory::StepSource;
use crate::model::train::{
    ClipResult, FreshModel, LrSchedule, Mode, TrainOptions, evaluate_with, repeated_clips,
    source_counts, train, train_classifier,
};
use crate::model::vocab::ActionVocab;
use crate::model::{ClauseSplit, DecodeOptions, Model, ModelConfig, checkpoint, lesson_gen, net};
use crate::motion::skills::SkillLibrary;
use crate::steps::Vocabulary;

/// Options shared by the commands that run a model.
#[derive(Debug, Args)]
pub struct DeviceArgs {
    /// cpu, or cuda (a build with `--features cuda`).
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// The learning-rate schedule of the commands that train.
#[derive(Debug, Args)]
pub struct ScheduleArgs {
    /// Raise the learning rate linearly to --lr over this many batches.
    #[arg(long, default_value_t = 0)]
    warmup: usize,
    /// Then let it fall along a cosine to zero at the last batch (else it stays at --lr).
    #[arg(long)]
    cosine: bool,
}

impl ScheduleArgs {
    pub fn schedule(&self) -> LrSchedule {
        LrSchedule {
            warmup: self.warmup,
            cosine: self.cosine,
        }
    }
}

impl DeviceArgs {
    fn device(&self) -> anyhow::Result<candle_core::Device> {
        net::device(&self.device).map_err(anyhow::Error::msg)
    }
}

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  sous train --data clips.jsonl --val val.jsonl --mode multitask --config small --out models/mt
  sous train-classifier --data clips.jsonl --model models/mt --out models/mt-s
  sous train --data clips.jsonl --mode weak --init models/mt-s --out models/weak
  sous train --data clips.jsonl --mode multitask --config tiny --folds 3 --out models/cv

Writes DIR/model.safetensors, config.json and vocab.json (the best epoch by validation METEOR,
else the last), DIR/train.jsonl (one line per epoch: losses, validation metrics) and
DIR/loss.png (training loss in blue, validation METEOR in orange).")]
pub struct TrainArgs {
    /// The training clips (JSONL, `sous data ...`).
    #[arg(long)]
    data: PathBuf,
    /// Validation clips: the best epoch is the one with the highest METEOR on them.
    #[arg(long)]
    val: Option<PathBuf>,
    /// baseline (actions only), multitask (actions and captions), or weak (through the frozen semantic classifier).
    #[arg(long, value_enum, default_value = "multitask")]
    mode: Mode,
    /// paper, small, tiny, or a configuration JSON file.
    #[arg(long, default_value = "small")]
    config: String,
    /// Start from this checkpoint (its configuration and vocabularies).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Continue from the checkpoint already in --out.
    #[arg(long, conflicts_with = "init")]
    resume: bool,
    #[command(flatten)]
    vocab: VocabArgs,
    /// Training epochs.
    #[arg(long, default_value_t = 30)]
    epochs: usize,
    /// Clips a training batch.
    #[arg(long, default_value_t = 32)]
    batch_size: usize,
    /// Learning rate (AdamW).
    #[arg(long, default_value_t = 5e-5)]
    lr: f64,
    #[command(flatten)]
    schedule: ScheduleArgs,
    /// Training seed (parameters, batches, dropout).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Leave streams out: audio, video, subtitle (comma-separated).
    #[arg(long, default_value = "")]
    drop: String,
    /// k-fold cross-validation over --data (the paper's in-house protocol): report the mean.
    #[arg(long, conflicts_with = "val")]
    folds: Option<usize>,
    /// Give each subtitle word the embeddings of the verb and noun classes the vocabulary's
    /// instance lists say it names (words unseen in training then still count).
    #[arg(long)]
    lexicon: bool,
    /// With --lexicon: let the action decoder copy the classes the subtitle words name
    /// (a pointer-generator head, `copy_lexicon`; not in the paper).
    #[arg(long, requires = "lexicon")]
    copy: bool,
    /// Give each subtitle word its clause's index and each action token its step's, so the
    /// decoder finds the words of the step it writes (`clause_positions`; not in the paper).
    #[arg(long)]
    clauses: bool,
    /// With --clauses: where a subtitle's clauses end: at punctuation (EPIC's comma-joined
    /// narrations), or at the verbs the vocabulary's instance lists name (speech, whose
    /// commas fall anywhere; needs --lexicon).
    #[arg(long, value_enum, requires = "clauses", default_value = "punctuation")]
    clause_split: ClauseSplitArg,
    /// Layer-norm the audio and visual encoder outputs (`memory_norm`; not in BMT): small
    /// models on little data learn from the subtitles and the features only with it.
    #[arg(long)]
    memory_norm: bool,
    /// Add to each subtitle word the pretrained text encoder's state of it, read in its
    /// sentence (all-MiniLM-L6-v2, frozen; `text_states`; not in the paper). Needs the
    /// learned word table (clips without text feature files); see --text-encoder.
    #[arg(long)]
    text_states: bool,
    /// The checkpoint folder to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    device: DeviceArgs,
    /// Print the training report as JSON.
    #[arg(long)]
    json: bool,
}

/// Checks `--epochs`, `--batch-size` and `--lr` of the commands that train.
pub(super) fn check_training(epochs: usize, batch_size: usize, lr: f64) -> anyhow::Result<()> {
    if epochs == 0 || batch_size == 0 || !(lr.is_finite() && lr > 0.0) {
        bail!("--epochs and --batch-size must be at least 1 and --lr a positive number");
    }
    Ok(())
}

pub(super) fn load_config(name: &str) -> anyhow::Result<ModelConfig> {
    if let Some(c) = ModelConfig::preset(name) {
        return Ok(c);
    }
    let path = Path::new(name);
    if !path.is_file() {
        bail!("--config: '{name}' is neither paper, small, tiny nor a configuration file");
    }
    let text = crate::fsutil::read_text(path, crate::limits::CONFIG)?;
    let c: ModelConfig =
        crate::fsutil::parse_json(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    c.check()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(c)
}

/// `--clause-split`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum ClauseSplitArg {
    Punctuation,
    Verbs,
}

fn new_model(
    args: &TrainArgs,
    vocab: &Vocabulary,
    train_set: &[Example],
    device: &candle_core::Device,
) -> anyhow::Result<Model> {
    let mut config = load_config(&args.config)?;
    config.memory_norm |= args.memory_norm;
    config.copy_lexicon |= args.copy;
    config.clause_positions |= args.clauses;
    if args.clauses {
        config.clause_split = match args.clause_split {
            ClauseSplitArg::Punctuation => ClauseSplit::Punctuation,
            ClauseSplitArg::Verbs => ClauseSplit::Verbs,
        };
    }
    if args.text_states {
        config.text_states = Some(crate::features::minilm::shared()?.encoder.dim());
    }
    let fresh = FreshModel {
        seed: args.seed,
        lexicon: args.lexicon,
        id: format!("{}-{}", config.name, args.mode_name()),
        config,
    };
    Ok(fresh.build(vocab, train_set, &args.data, device)?)
}

impl TrainArgs {
    fn mode_name(&self) -> &'static str {
        match self.mode {
            Mode::Baseline => "baseline",
            Mode::Multitask => "multitask",
            Mode::Weak => "weak",
        }
    }
}

#[derive(Debug, Serialize)]
struct TrainReport {
    out: PathBuf,
    mode: Mode,
    epochs: usize,
    best_epoch: Option<usize>,
    final_loss: Option<f64>,
    val: Option<Scores>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    folds: Vec<Option<Scores>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mean: Option<Scores>,
}

pub fn run_train(args: TrainArgs) -> anyhow::Result<()> {
    let vocab = args.vocab.load()?;
    let device = args.device.device()?;
    let actions = ActionVocab::from_vocabulary(&vocab);
    let train_set = load_examples(&args.data, &vocab, &actions)?;
    let val = args
        .val
        .as_ref()
        .map(|p| load_examples(p, &vocab, &actions))
        .transpose()?;
    let drop = Modality::parse_list(&args.drop).map_err(|e| anyhow::anyhow!("--drop: {e}"))?;
    check_training(args.epochs, args.batch_size, args.lr)?;
    let init_dir = args
        .init
        .clone()
        .or_else(|| args.resume.then(|| args.out.clone()));
    let start = |train_set: &[Example]| -> anyhow::Result<Model> {
        match &init_dir {
            Some(dir) => {
                let model = checkpoint::load_for(dir, &device, &vocab)?;
                if model.vocab.actions != actions {
                    bail!(
                        "{}: the model's action vocabulary differs from this one (--epic-dir?)",
                        dir.display()
                    );
                }
                check_widths(train_set, &model.config, &args.data)?;
                Ok(model)
            }
            None => new_model(&args, &vocab, train_set, &device),
        }
    };
    let options = |out: PathBuf| TrainOptions {
        mode: args.mode,
        epochs: args.epochs,
        batch_size: args.batch_size,
        lr: args.lr,
        schedule: args.schedule.schedule(),
        seed: args.seed,
        drop: drop.clone(),
        out,
        progress: true,
        control: None,
    };
    let report = if let Some(k) = args.folds {
        let mut start_fold = |part: &[Example]| {
            start(part).map_err(|e| crate::model::train::TrainError::Data(format!("{e:#}")))
        };
        let cv = crate::model::train::cross_validate(
            &train_set,
            k,
            args.seed,
            &args.out,
            &mut start_fold,
            &options,
        )?;
        TrainReport {
            out: args.out.clone(),
            mode: args.mode,
            epochs: args.epochs,
            best_epoch: None,
            final_loss: None,
            val: None,
            folds: cv.folds,
            mean: cv.mean,
        }
    } else {
        let mut model = start(&train_set)?;
        let logs = train(
            &mut model,
            &train_set,
            val.as_deref(),
            &options(args.out.clone()),
        )?;
        let best = logs.iter().rfind(|l| l.best);
        TrainReport {
            out: args.out.clone(),
            mode: args.mode,
            epochs: logs.len(),
            best_epoch: best.map(|l| l.epoch),
            final_loss: logs.last().map(|l| l.loss),
            val: best.and_then(|l| l.val),
            folds: Vec::new(),
            mean: None,
        }
    };
    if args.json {
        return print_json(&report);
    }
    match (&report.mean, &report.val) {
        (Some(m), _) => println!(
            "{}-fold cross-validation: mean METEOR {:.4}, BLEU-1 {:.4}, action error {:.4} (folds in {})",
            report.folds.len(),
            m.meteor,
            m.bleu1,
            m.action_error,
            report.out.display()
        ),
        (None, Some(v)) => println!(
            "wrote {} (best epoch {} of {}: validation METEOR {:.4}, BLEU-1 {:.4}, action error {:.4})",
            report.out.display(),
            report.best_epoch.unwrap_or(0),
            report.epochs,
            v.meteor,
            v.bleu1,
            v.action_error
        ),
        (None, None) => println!(
            "wrote {} ({} epochs, final loss {:.4})",
            report.out.display(),
            report.epochs,
            report.final_loss.unwrap_or(f64::NAN)
        ),
    }
    Ok(())
}

#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  sous train-classifier --data clips.jsonl --model models/mt --out models/mt-s"
)]
pub struct TrainClassifierArgs {
    /// Clips with both actions and a caption (the positives; negatives are other clips' captions).
    #[arg(long)]
    data: PathBuf,
    /// The model whose semantic classifier is trained (everything else stays as it is).
    #[arg(long)]
    model: PathBuf,
    #[command(flatten)]
    vocab: VocabArgs,
    /// Training epochs.
    #[arg(long, default_value_t = 20)]
    epochs: usize,
    /// Clips a training batch.
    #[arg(long, default_value_t = 32)]
    batch_size: usize,
    /// Learning rate (AdamW).
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Training seed (batches and negatives).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where the model with its trained classifier is written (a checkpoint folder).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    device: DeviceArgs,
    /// Print the training report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run_train_classifier(args: TrainClassifierArgs) -> anyhow::Result<()> {
    let vocab = args.vocab.load()?;
    let device = args.device.device()?;
    let mut model = checkpoint::load_for(&args.model, &device, &vocab)?;
    let examples = load_examples(&args.data, &vocab, &model.vocab.actions)?;
    let losses = train_classifier(
        &mut model,
        &examples,
        args.epochs.max(1),
        args.batch_size,
        args.lr,
        args.seed,
    )?;
    checkpoint::save(&model, &args.out)?;
    if args.json {
        return print_json(&serde_json::json!({"out": args.out, "losses": losses}));
    }
    println!(
        "wrote {} (classifier loss {:.4} -> {:.4} over {} epochs)",
        args.out.display(),
        losses.first().copied().unwrap_or(f64::NAN),
        losses.last().copied().unwrap_or(f64::NAN),
        losses.len()
    );
    Ok(())
}

/// Task knowledge: the noun classes of a scene's objects, or a list of nouns.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  sous eval --model models/mt --data test.jsonl --task-knowledge assets/scenes/kitchen.json --json"
)]
pub struct EvalArgs {
    /// The checkpoint folder; default the bundled model (models/default).
    #[arg(long)]
    model: Option<PathBuf>,
    /// The clips to score: a manifest (`sous data epic --jsonl`, `sous data lessons`), with
    /// the actions each should give.
    #[arg(long)]
    data: PathBuf,
    /// Mask nouns of objects that are not on the workbench: a scene file (`sous:kitchen`, the
    /// bundled kitchen), or a list of nouns.
    #[arg(long, visible_alias = "scene", value_parser = super::scene_arg)]
    task_knowledge: Option<PathBuf>,
    /// Leave streams out: audio, video, subtitle (comma-separated).
    #[arg(long, default_value = "")]
    drop: String,
    /// Beam width (1 = greedy).
    #[arg(long, default_value_t = 1)]
    beam: usize,
    /// The most action tokens written per clip (default: the model's max_len).
    #[arg(long)]
    max_len: Option<usize>,
    #[command(flatten)]
    vocab: VocabArgs,
    #[command(flatten)]
    device: DeviceArgs,
    /// Print the report (scores and every clip's output) as JSON.
    #[arg(long)]
    json: bool,
    /// Also score how well the model's step probabilities tell right steps from wrong
    /// ones: reliability bins, calibration error, and the threshold below which a step is
    /// marked as unsure (the best F1 at finding wrong steps; choose it on validation clips).
    #[arg(long)]
    confidence: bool,
    /// With --confidence: mark the steps below this probability (the threshold chosen on
    /// validation clips, to report on test clips) instead of choosing one on these clips.
    #[arg(long, requires = "confidence", value_parser = probability_arg)]
    unsure_below: Option<f32>,
    /// With --confidence: write the threshold chosen on these clips beside the model
    /// (MODEL/confidence.json), where the studio reads it.
    #[arg(long, requires = "confidence", conflicts_with = "unsure_below")]
    save_threshold: bool,
}

/// A probability in (0, 1).
fn probability_arg(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(p) if p > 0.0 && p < 1.0 => Ok(p),
        Ok(p) => Err(format!("{p} is not a probability between 0 and 1")),
        Err(e) => Err(format!("'{text}' is not a number: {e}")),
    }
}

#[derive(Debug, Serialize)]
struct EvalReport {
    model: String,
    /// Clips whose reference names a class outside the model's action vocabulary.
    outside_vocabulary: usize,
    metrics: Scores,
    #[serde(skip_serializing_if = "Option::is_none")]
    metrics_without_task_knowledge: Option<Scores>,
    /// With --confidence: of the steps scored by `metrics`.
    #[serde(skip_serializing_if = "Option::is_none")]
    confidence: Option<ConfidenceReport>,
    /// `metrics.task_success` with its 95 % interval over 1,000 resamples of whole videos
    /// (the manifest's `video_id`).
    task_success_interval: Interval,
    /// How many of the steps of `metrics` came from the network, the narration memory
    /// (remembered narrations, templates) and the dictionary parser (not with --confidence).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    sources: BTreeMap<StepSource, usize>,
    /// Clips of `metrics` whose steps repeat a step right after itself more often than their
    /// reference does.
    repeated_clips: usize,
    clips: Vec<ClipResult>,
}

/// What `sous eval --confidence` reports.
#[derive(Debug, Serialize)]
struct ConfidenceReport {
    calibration: crate::metrics::calibration::Calibration,
    /// The threshold chosen on these clips (without --unsure-below).
    #[serde(skip_serializing_if = "Option::is_none")]
    chosen: Option<f32>,
    /// Marking at --unsure-below, else at the threshold chosen.
    #[serde(skip_serializing_if = "Option::is_none")]
    flagging: Option<crate::metrics::calibration::Flagging>,
}

/// Each hypothesis step of `clips` with its probability and whether it is right, by the
/// video of its clip in the manifest `data`.
fn scored_steps(
    data: &std::path::Path,
    clips: &[ClipResult],
) -> anyhow::Result<Vec<crate::metrics::calibration::ScoredStep>> {
    let videos: std::collections::HashMap<String, String> = crate::data::read_manifest(data)?
        .into_iter()
        .map(|c| (c.id, c.video_id))
        .collect();
    let mut out = Vec::new();
    for clip in clips {
        let hyp = crate::metrics::action_steps(&clip.hypothesis);
        let reference = crate::metrics::action_steps(&clip.reference);
        if hyp.len() != clip.confidence.len() {
            anyhow::bail!(
                "clip {}: {} steps but {} probabilities",
                clip.id,
                hyp.len(),
                clip.confidence.len()
            );
        }
        let video = videos
            .get(&clip.id)
            .cloned()
            .unwrap_or_else(|| clip.id.clone());
        for (correct, &confidence) in crate::metrics::matched(&hyp, &reference)
            .into_iter()
            .zip(&clip.confidence)
        {
            out.push(crate::metrics::calibration::ScoredStep {
                video: video.clone(),
                confidence,
                correct,
            });
        }
    }
    Ok(out)
}

/// The seed of the intervals of `sous eval --confidence`.
const CONFIDENCE_SEED: u64 = 0;

fn confidence_report(
    args: &EvalArgs,
    model_dir: &std::path::Path,
    clips: &[ClipResult],
) -> anyhow::Result<ConfidenceReport> {
    use crate::metrics::calibration::{
        ConfidenceThreshold, THRESHOLD_FORMAT, calibration, choose_threshold, flagging,
    };
    let steps = scored_steps(&args.data, clips)?;
    let chosen = match args.unsure_below {
        Some(_) => None,
        None => choose_threshold(&steps),
    };
    let flagging = args
        .unsure_below
        .or(chosen)
        .map(|t| flagging(&steps, t, CONFIDENCE_SEED));
    if args.save_threshold {
        let (Some(t), Some(f)) = (chosen, &flagging) else {
            anyhow::bail!(
                "{}: no step is wrong, so no threshold can be chosen on these clips",
                args.data.display()
            );
        };
        let saved = ConfidenceThreshold {
            format: THRESHOLD_FORMAT.into(),
            unsure_below: t,
            chosen_on: args.data.file_name().map_or_else(
                || args.data.display().to_string(),
                |n| n.to_string_lossy().into(),
            ),
            steps: steps.len(),
            precision: f.precision.value,
            recall: f.recall.value,
        };
        let path = checkpoint::save_unsure_below(model_dir, &saved)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(ConfidenceReport {
        calibration: calibration(&steps, 10),
        chosen,
        flagging,
    })
}

/// Each clip's video, from a manifest.
fn videos_of(data: &Path) -> anyhow::Result<BTreeMap<String, String>> {
    Ok(crate::data::read_manifest(data)?
        .into_iter()
        .map(|c| (c.id, c.video_id))
        .collect())
}

/// The task success of `clips` with its interval over resampled videos (seed 0).
fn success_interval(videos: &BTreeMap<String, String>, clips: &[ClipResult]) -> Interval {
    let items: Vec<(String, f64)> = clips
        .iter()
        .map(|c| {
            let video = videos.get(&c.id).cloned().unwrap_or_else(|| c.id.clone());
            let right = clip_success(&c.hypothesis, std::slice::from_ref(&c.reference));
            (video, f64::from(u8::from(right)))
        })
        .collect();
    video_interval(&items, 0)
}

pub fn run_eval(args: EvalArgs) -> anyhow::Result<()> {
    let vocab = args.vocab.load()?;
    let device = args.device.device()?;
    let model_dir = model_or_bundled(args.model.clone())?;
    let model = checkpoint::load_for(&model_dir, &device, &vocab)?;
    let (examples, outside) = load_examples_to_score(&args.data, &vocab, &model.vocab.actions)?;
    if outside > 0 {
        tracing::warn!(
            "{}: {outside} of {} clips name a class outside the model's action vocabulary ({} tokens); the model cannot write them, so they count as errors",
            args.data.display(),
            examples.len(),
            model.vocab.actions.len()
        );
    }
    check_widths(&examples, &model.config, &args.data)?;
    if !examples.iter().any(|e| e.action_text.is_some()) {
        bail!(
            "{}: no clip has actions to score against",
            args.data.display()
        );
    }
    let videos = videos_of(&args.data)?;
    let drop = Modality::parse_list(&args.drop).map_err(|e| anyhow::anyhow!("--drop: {e}"))?;
    let meteor = Meteor::english();
    let plain = DecodeOptions {
        beam: args.beam.max(1),
        max_len: args.max_len.unwrap_or(0),
        ..DecodeOptions::within(&vocab, &model.vocab.actions, None)
    };
    let scored = examples.iter().filter(|e| e.action_text.is_some()).count() as u64;
    let progress = |what: &str| crate::progress::Progress::new(what, scored, "clips");
    let evaluate = if args.confidence {
        crate::model::train::evaluate_scored
    } else {
        evaluate_with
    };
    let (without, clips_without) = evaluate(
        &model,
        &examples,
        &drop,
        &plain,
        &meteor,
        &progress(if args.task_knowledge.is_some() {
            "scoring without task knowledge"
        } else {
            "scoring"
        }),
    )?;
    let mut report = match &args.task_knowledge {
        Some(path) => {
            let task_nouns = lesson_gen::task_knowledge(path, &vocab, &model.vocab.actions)?;
            let opts = DecodeOptions {
                beam: plain.beam,
                max_len: plain.max_len,
                ..DecodeOptions::within(&vocab, &model.vocab.actions, Some(task_nouns))
            };
            let (with, clips) = evaluate(
                &model,
                &examples,
                &drop,
                &opts,
                &meteor,
                &progress("scoring with task knowledge"),
            )?;
            EvalReport {
                model: model.id.clone(),
                outside_vocabulary: outside,
                metrics: with,
                metrics_without_task_knowledge: Some(without),
                confidence: None,
                task_success_interval: success_interval(&videos, &clips),
                sources: source_counts(&clips),
                repeated_clips: repeated_clips(&clips),
                clips,
            }
        }
        None => EvalReport {
            model: model.id.clone(),
            outside_vocabulary: outside,
            metrics: without,
            metrics_without_task_knowledge: None,
            confidence: None,
            task_success_interval: success_interval(&videos, &clips_without),
            sources: source_counts(&clips_without),
            repeated_clips: repeated_clips(&clips_without),
            clips: clips_without,
        },
    };
    if args.confidence {
        report.confidence = Some(confidence_report(&args, &model_dir, &report.clips)?);
    }
    if args.json {
        return print_json(&report);
    }
    let line = |name: &str, s: &Scores| {
        println!(
            "{name}: BLEU-1 {:.4}  BLEU-2 {:.4}  METEOR {:.4}  WER {:.4}  action error {:.4}  task success {:.4}  ({} clips)",
            s.bleu1, s.bleu2, s.meteor, s.wer, s.action_error, s.task_success, s.n
        )
    };
    match &report.metrics_without_task_knowledge {
        Some(w) => {
            line("without task knowledge", w);
            line("with task knowledge   ", &report.metrics);
        }
        None => line("scores", &report.metrics),
    }
    println!(
        "task success {} (95 % interval over {} videos)",
        report.task_success_interval,
        videos
            .values()
            .collect::<std::collections::BTreeSet<_>>()
            .len()
    );
    println!(
        "a step repeated beyond the reference: {} of {} clips",
        report.repeated_clips,
        report.clips.len()
    );
    let steps: usize = report.sources.values().sum();
    if model.memory.is_some() && steps > 0 {
        let shares: Vec<String> = StepSource::ALL
            .iter()
            .map(|s| {
                let n = report.sources.get(s).copied().unwrap_or(0);
                format!("{} {:.1} %", s.name(), 100.0 * n as f64 / steps as f64)
            })
            .collect();
        println!("steps written by: {} ({steps} steps)", shares.join(", "));
    }
    if let Some(c) = &report.confidence {
        let k = &c.calibration;
        println!(
            "step confidence: {} steps, {:.1} % right, mean probability {:.3}, calibration error {:.3}, AUROC {:.3}",
            k.steps,
            k.accuracy * 100.0,
            k.mean_confidence,
            k.ece,
            k.auroc
        );
        println!("  probability   steps   right");
        for b in k.bins.iter().filter(|b| b.steps > 0) {
            println!(
                "  {:.1}-{:.1}   {:>7}   {:>5.1} %",
                b.low,
                b.high,
                b.steps,
                b.accuracy * 100.0
            );
        }
        if let Some(f) = &c.flagging {
            println!(
                "unsure below {:.2}{}: {} of the steps marked; of those, wrong {}; of the wrong steps, marked {} (95 % intervals over videos)",
                f.threshold,
                if c.chosen.is_some() {
                    " (chosen on these clips)"
                } else {
                    ""
                },
                f.flagged,
                f.precision,
                f.recall
            );
        }
    }
    Ok(())
}

#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  sous generate --model models/mt --lesson assets/lessons/cereal --features feats/cereal

Segments whose steps a person wrote or edited are kept unless --overwrite. Task knowledge
comes from the lesson's scene unless --task-knowledge names another or --no-task-knowledge:
only the nouns of the objects on the workbench. --only-skill-verbs writes only the verbs the
robot has a skill for."
)]
pub struct GenerateArgs {
    /// The checkpoint folder; default the bundled model (models/default).
    #[arg(long)]
    model: Option<PathBuf>,
    /// The lesson: its folder or its lesson.json. Its steps are written back into it (the
    /// one before kept as lesson.json.bak).
    #[arg(long)]
    lesson: PathBuf,
    /// The lesson's features (`sous features extract --lesson`); else they are extracted now
    /// with the built-in extractors.
    #[arg(long)]
    features: Option<PathBuf>,
    /// Mask nouns of objects that are not on this workbench (a scene file, or `sous:kitchen`
    /// for the bundled kitchen) instead of the lesson's own scene.
    #[arg(long, visible_alias = "scene", value_parser = super::scene_arg)]
    task_knowledge: Option<PathBuf>,
    /// No masking: every noun the model knows may be written.
    #[arg(long, conflicts_with = "task_knowledge")]
    no_task_knowledge: bool,
    /// Write only the verbs the robot has a skill for (steps the preview can plan): those of
    /// the bundled skills' verb table, or of --skills.
    #[arg(long)]
    only_skill_verbs: bool,
    /// The skill library whose verbs.json --only-skill-verbs keeps to (a folder as
    /// `sous plan --skills` takes); default: the bundled one.
    #[arg(long, requires = "only_skill_verbs")]
    skills: Option<PathBuf>,
    /// Beam width (1 = greedy).
    #[arg(long, default_value_t = 1)]
    beam: usize,
    /// How many other steps each generated step offers in the studio (0-8), from a beam
    /// over that step; every step also gets the model's probability of it.
    #[arg(long, default_value_t = lesson_gen::DEFAULT_ALTERNATIVES as u8,
          value_parser = clap::value_parser!(u8).range(0..=crate::lesson::MAX_ALTERNATIVES as i64))]
    alternatives: u8,
    /// Replace steps a person wrote or edited too.
    #[arg(long)]
    overwrite: bool,
    /// Print the steps that would be written and leave the lesson as it is.
    #[arg(long, conflicts_with = "out")]
    dry_run: bool,
    /// Write the lesson with its new steps here instead (a lesson folder, or a .json file),
    /// naming the same video, subtitles and scene; the lesson read stays as it was.
    #[arg(long)]
    out: Option<PathBuf>,
    /// The streams read: `all`, or `speech` (the narration or the video's sound and the
    /// subtitles, without the pictures: the paper's no-camera path).
    #[arg(long, value_enum, default_value_t = lesson_gen::Streams::All, conflicts_with = "features")]
    streams: lesson_gen::Streams,
    #[command(flatten)]
    vocab: VocabArgs,
    #[command(flatten)]
    device: DeviceArgs,
    /// Print the generated steps as JSON (lesson, model, segments) instead of lines.
    #[arg(long)]
    json: bool,
}

pub fn run_generate(args: GenerateArgs) -> anyhow::Result<()> {
    let vocab = args.vocab.load()?;
    let device = args.device.device()?;
    let model_dir = model_or_bundled(args.model.clone())?;
    let model = checkpoint::load_for(&model_dir, &device, &vocab)?;
    let mut lesson = LoadedLesson::load(&args.lesson)?;
    let subtitles = lesson.segment_subtitles()?;
    let skill_verbs: Option<(PathBuf, Vec<String>)> = if args.only_skill_verbs {
        let (library, source) = match &args.skills {
            Some(dir) => (SkillLibrary::load(dir)?, dir.join("verbs.json")),
            None => (
                SkillLibrary::bundled()?,
                PathBuf::from("assets/skills/verbs.json"),
            ),
        };
        Some((source, library.verbs.into_keys().collect()))
    } else {
        None
    };
    let request = lesson_gen::LessonRequest {
        lesson: &lesson,
        subtitles: &subtitles,
        segments: None,
        keep: if args.overwrite {
            lesson_gen::Keep::Nothing
        } else {
            lesson_gen::Keep::PersonSteps
        },
        streams: args.streams,
        features: args.features.as_deref(),
        task_knowledge: match (&args.task_knowledge, args.no_task_knowledge) {
            (Some(p), _) => lesson_gen::TaskKnowledge::Scene(p.clone()),
            (None, true) => lesson_gen::TaskKnowledge::Off,
            (None, false) => lesson_gen::TaskKnowledge::LessonScene,
        },
        skill_verbs: skill_verbs
            .as_ref()
            .map(|(source, verbs)| lesson_gen::SkillVerbs { source, verbs }),
        beam: args.beam,
        alternatives: usize::from(args.alternatives),
    };
    let progress = crate::progress::Progress::new("generating", subtitles.len() as u64, "segments");
    let mut generated: Vec<(usize, Option<Vec<lesson_gen::GeneratedStep>>)> = Vec::new();
    // What wrote the steps: the model, or the dictionary parser where the model cannot run.
    let mut by = model.id.clone();
    lesson_gen::generate_lesson(&model, &vocab, &device, &request, &mut |event| {
        match event {
            lesson_gen::LessonEvent::Fallback { why } => {
                // The first event, before the bar has moved.
                eprintln!(
                    "warning: {why}; the steps are the dictionary parser's reading of the subtitles"
                );
            }
            lesson_gen::LessonEvent::Segment {
                index,
                steps,
                by: b,
            } => {
                progress.inc(1);
                by = b;
                generated.push((index, Some(steps)));
            }
            lesson_gen::LessonEvent::Kept { index } => {
                progress.inc(1);
                generated.push((index, None));
            }
            lesson_gen::LessonEvent::Stage { .. } => {}
        }
        true
    })?;
    let mut segments = Vec::new();
    for (i, steps) in generated {
        let kept = steps.is_none();
        if let Some(steps) = steps {
            lesson.lesson.segments[i].steps = lesson_gen::generated_entries(&steps, &by);
        }
        let steps = lesson.lesson.segments[i].steps.iter();
        segments.push(GeneratedSegment {
            segment: i,
            kept,
            steps: steps.clone().map(|s| s.step.clone()).collect(),
            confidence: steps.map(|s| s.confidence).collect(),
        });
    }
    progress.finish();
    let read = lesson.path.clone();
    if let Some(out) = &args.out {
        let target = if out.extension().is_some_and(|e| e == "json") {
            out.clone()
        } else {
            out.join(crate::lesson::LESSON_FILE)
        };
        if target.exists() {
            anyhow::bail!(
                "{}: a lesson is there already; choose another --out",
                target.display()
            );
        }
        lesson.relocate(&target);
        let output = crate::fsutil::OutputDir::create(crate::paths::folder_of(&target))?;
        lesson.save()?;
        output.keep();
        // Named on this command line: the files it shares with the lesson read are allowed.
        crate::lesson::trust::allow_its_files(
            crate::settings::default_settings_file().as_deref(),
            &lesson,
        );
    } else if !args.dry_run {
        lesson.save()?;
    }
    let report = GenerateReport {
        lesson: lesson.path.clone(),
        read: args.out.as_ref().map(|_| read),
        model: by,
        segments,
        saved: !args.dry_run,
    };
    if args.json {
        return print_json(&report);
    }
    let below = checkpoint::unsure_below_for(&model_dir);
    for s in &report.segments {
        let how = if s.kept { "kept" } else { "generated" };
        println!("segment {}: {how}: {}", s.segment + 1, s.steps.join(", "));
        // The steps to check first: the model's probability below its threshold.
        for (k, entry) in lesson.lesson.segments[s.segment].steps.iter().enumerate() {
            let Some(p) = entry.confidence.filter(|_| entry.is_unsure(below)) else {
                continue;
            };
            let others: Vec<String> = entry
                .alternatives
                .iter()
                .map(|a| format!("{} {:.0} %", a.step, a.probability * 100.0))
                .collect();
            println!(
                "  unsure: step {} '{}' at {:.0} % (below {:.0} %){}",
                k + 1,
                entry.step,
                p * 100.0,
                below * 100.0,
                if others.is_empty() {
                    String::new()
                } else {
                    format!("; or {}", others.join(", "))
                }
            );
        }
    }
    match (&report.read, args.dry_run) {
        (_, true) => println!(
            "not saved (--dry-run): {} is as it was",
            report.lesson.display()
        ),
        (Some(read), _) => println!(
            "saved {} ({} is as it was)",
            report.lesson.display(),
            read.display()
        ),
        (None, false) => println!("saved {}", report.lesson.display()),
    }
    Ok(())
}

/// What `sous generate` did to one segment.
#[derive(Debug, Serialize)]
struct GeneratedSegment {
    /// The segment's position (from 0).
    segment: usize,
    /// Its steps were a person's and were kept.
    kept: bool,
    steps: Vec<String>,
    /// The model's probability of each step (null where none: a person's step, or the
    /// dictionary parser's).
    confidence: Vec<Option<f32>>,
}

/// What `sous generate --json` prints.
#[derive(Debug, Serialize)]
struct GenerateReport {
    /// The lesson written (or, with --dry-run, the one read).
    lesson: PathBuf,
    /// With --out: the lesson read, left as it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    read: Option<PathBuf>,
    model: String,
    segments: Vec<GeneratedSegment>,
    saved: bool,
}
