//! Training (baseline, multi-task, weakly supervised; the semantic classifier) and
//! evaluation.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use candle_core::{D, Result as CandleResult, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

pub use super::epoch::{EpochLog, Mode};

use super::data::{Example, Modality, batch_inputs, input_widths, teacher_forcing};
use super::layers::Ctx;
use super::memory::{
    MemoryRule, NarrationMemory, Repeats, StepSource, VERB_CONFIDENCE, VERB_THRESHOLDS, Written,
};
use super::net::{FeatureStats, InputStats, Memories};
use super::vocab::{ActionVocab, BOS, PAD, WordVocab};
use super::{DecodeOptions, Model, ModelConfig, Vocabularies, checkpoint, smoothed_ce};
use crate::fsutil::{self, AtomicOptions};
use crate::metrics::{Meteor, Scores, score_corpus};
use crate::progress::{Display, Progress};
use crate::steps::Vocabulary;

/// Training settings.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub mode: Mode,
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    /// How the learning rate moves over the run's batches.
    pub schedule: LrSchedule,
    pub seed: u64,
    pub drop: HashSet<Modality>,
    /// Where the best checkpoint, train.jsonl and loss.png go.
    pub out: PathBuf,
    pub progress: bool,
    /// Lets another thread follow the batches and stop the run (the studio's fine-tuning).
    pub control: Option<TrainControl>,
}

/// The learning rate over a run: a linear warm-up over the first `warmup` batches, then
/// either constant or a cosine decay to zero at the last batch (Loshchilov & Hutter 2017,
/// without restarts).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct LrSchedule {
    pub warmup: usize,
    pub cosine: bool,
}

impl LrSchedule {
    /// The constant rate of the earlier runs.
    pub const CONSTANT: Self = Self {
        warmup: 0,
        cosine: false,
    };

    /// The rate for batch `step` (0-based) of `total`, the peak rate being `lr`.
    pub fn rate(&self, lr: f64, step: usize, total: usize) -> f64 {
        if step < self.warmup {
            return lr * (step + 1) as f64 / self.warmup as f64;
        }
        if !self.cosine {
            return lr;
        }
        let span = total.saturating_sub(self.warmup).max(1) as f64;
        let t = ((step - self.warmup) as f64 / span).min(1.0);
        0.5 * lr * (1.0 + (std::f64::consts::PI * t).cos())
    }
}

/// How a report describes the schedule after the rate: nothing when constant.
impl std::fmt::Display for LrSchedule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.warmup > 0 {
            write!(f, ", warm-up {} batches", self.warmup)?;
        }
        if self.cosine {
            write!(f, ", cosine decay")?;
        }
        Ok(())
    }
}

/// Progress and cancel of a training run shared with another thread.
#[derive(Debug, Clone, Default)]
pub struct TrainControl {
    /// Set to stop at the next batch ([`TrainError::Cancelled`]).
    pub cancel: Arc<AtomicBool>,
    /// Batches done and in all.
    pub done: Arc<AtomicUsize>,
    pub total: Arc<AtomicUsize>,
}

/// A model to train from scratch: its vocabularies are built from the training clips.
#[derive(Debug, Clone)]
pub struct FreshModel {
    pub config: ModelConfig,
    pub seed: u64,
    /// Read subtitle words through the vocabulary's instance lists (`text_lexicon`).
    pub lexicon: bool,

    /// The model's name after `sous-` (`tiny-multitask`).
    pub id: String,
}

impl FreshModel {
    /// Fits the configuration to the clips (input widths, vocabulary sizes) and draws the
    /// parameters from the seed.
    pub fn build(
        self,
        vocab: &Vocabulary,
        train_set: &[Example],
        data_path: &Path,
        device: &candle_core::Device,
    ) -> Result<Model, TrainError> {
        let mut config = self.config;
        let actions = ActionVocab::from_vocabulary(vocab);
        let captions = WordVocab::build(
            train_set.iter().filter_map(|e| e.caption.as_deref()),
            config.v_cap,
        );
        let subtitles = WordVocab::build(
            train_set.iter().filter_map(|e| e.subtitle.as_deref()),
            config.v_txt,
        );
        let [visual, audio, text] =
            input_widths(train_set, data_path).map_err(|e| TrainError::Data(e.to_string()))?;
        config.visual_in = visual.unwrap_or(config.visual_in);
        config.audio_in = audio.unwrap_or(config.audio_in);
        config.text_in = text;
        config.v_act = actions.len();
        config.v_cap = captions.len();
        config.v_txt = subtitles.len();
        if self.lexicon {
            if config.text_in.is_some() {
                return Err(TrainError::Data(format!(
                    "{}: the clips have text feature files; the lexicon reads the words of a learned table",
                    data_path.display()
                )));
            }
            config.text_lexicon = true;
        }
        config.check().map_err(|e| {
            let why = if config.text_in.is_some() {
                " (the clips have text feature files)"
            } else {
                ""
            };
            TrainError::Data(format!("{}: {e}{why}", data_path.display()))
        })?;
        let mut vocabularies = Vocabularies::new(actions, captions, subtitles);
        vocabularies.attach_lexicon(vocab);
        if let Some(d) = config.text_states {
            let states =
                crate::features::minilm::shared().map_err(|e| TrainError::Data(e.to_string()))?;
            if states.encoder.dim() != d {
                return Err(TrainError::Data(format!(
                    "{}: {}-d states, the configuration asks for {d}",
                    states.encoder.dir().display(),
                    states.encoder.dim()
                )));
            }
            vocabularies.attach_text_encoder(states);
        }
        let visual_in = config.visual_in;
        let audio_in = config.audio_in;
        let mut model = Model::new(config, vocabularies, self.seed, device)?;
        model.set_input_stats(InputStats {
            visual: FeatureStats::fit(
                train_set.iter().filter_map(|e| e.visual.as_ref()),
                visual_in,
            ),
            audio: FeatureStats::fit(train_set.iter().filter_map(|e| e.audio.as_ref()), audio_in),
        })?;
        model.id = format!("sous-{}", self.id);
        Ok(model)
    }
}

/// Why training stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("the model: {0}")]
    Candle(#[from] candle_core::Error),
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error(transparent)]
    File(#[from] crate::fsutil::FileError),
    #[error("{0}")]
    Data(String),
    #[error(
        "the loss became {value} at epoch {epoch}, batch {batch}; training stopped ({})",
        if *saved { format!("the last good checkpoint in {} is kept", out.display()) } else { "before any checkpoint was written; try a lower --lr".to_string() }
    )]
    NonFinite {
        value: f64,
        epoch: usize,
        batch: usize,
        out: PathBuf,
        saved: bool,
    },
    #[error("training was cancelled")]
    Cancelled,
}

fn optimizer(vars: Vec<Var>, lr: f64) -> CandleResult<AdamW> {
    AdamW::new(
        vars,
        ParamsAdamW {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        },
    )
}

fn bce_with_logits(logits: &Tensor, targets: &Tensor) -> CandleResult<Tensor> {
    // max(x,0) - x*t + log(1 + exp(-|x|))
    let a = logits.relu()?;
    let b = (logits * targets)?;
    let c = (logits.abs()?.neg()?.exp()? + 1.0)?.log()?;
    ((a - b)? + c)?.mean_all()
}

/// The losses of one batch.
struct BatchLoss {
    total: Tensor,
    actions: f64,
    captions: f64,
    weak: f64,
}

fn caption_targets(model: &Model, examples: &[&Example], index: &[usize]) -> Vec<Vec<u32>> {
    index
        .iter()
        .map(|&i| {
            let mut t = model
                .vocab
                .captions
                .encode(examples[i].caption.as_deref().unwrap_or(""), true);
            t.truncate(model.config.max_len.max(1) * 2);
            if t.last() != Some(&super::vocab::EOS) {
                t.push(super::vocab::EOS);
            }
            t
        })
        .collect()
}

fn decoder_loss(
    model: &Model,
    decoder: &super::net::Decoder,
    memories: &Memories,
    index: &[usize],
    targets: Vec<Vec<u32>>,
    ctx: &Ctx,
) -> CandleResult<Tensor> {
    let dev = model.device();
    let memories = memories.select(index)?;
    let tf = teacher_forcing(&targets, dev)?;
    let logp = decoder.forward(&tf.ids, &tf.inputs, &memories, ctx)?;
    smoothed_ce(&logp, &tf.labels, model.config.label_smoothing)
}

/// L_weak for the examples `index` (captions without actions): Gumbel-max samples of the
/// action decoder, re-scored with grad as Gumbel-softmax, judged by the frozen classifier.
fn weak_loss(
    model: &Model,
    memories: &Memories,
    captions: Vec<Vec<u32>>,
    index: &[usize],
    ctx: &Ctx,
    rng: &mut ChaCha8Rng,
) -> CandleResult<Tensor> {
    let dev = model.device();
    let memories = memories.select(index)?;
    let b = index.len();
    let l = model.config.max_len;
    let v = model.config.v_act;
    let gumbel: Vec<f32> = (0..b * l * v)
        .map(|_| {
            let u: f32 = rng.random_range(1e-10f32..1.0);
            -(-u.ln()).ln()
        })
        .collect();
    let g = Tensor::from_vec(gumbel, (b, l, v), dev)?;
    // Sampling: no grad, no dropout, cached.
    let frozen = memories.detached();
    let eval = Ctx::eval();
    let mut cache = model.net.actions.start(&frozen)?;
    let mut previous = Tensor::from_vec(vec![BOS; b], (b, 1), dev)?;
    let mut sampled: Vec<Vec<u32>> = vec![Vec::with_capacity(l); b];
    for t in 0..l {
        let logp = model
            .net
            .actions
            .step(&previous, &mut cache, &frozen, &eval)?;
        let noisy = (logp + g.narrow(1, t, 1)?.squeeze(1)?)?;
        let next = noisy.argmax(D::Minus1)?.to_vec1::<u32>()?;
        for (s, &n) in sampled.iter_mut().zip(&next) {
            s.push(n);
        }
        previous = Tensor::from_vec(next, (b, 1), dev)?;
    }
    // Teacher-forced pass over <s> y1..y(L-1) with grad.
    let inputs: Vec<Vec<u32>> = sampled
        .iter()
        .map(|s| {
            std::iter::once(BOS)
                .chain(s[..l - 1].iter().copied())
                .collect()
        })
        .collect();
    let ids = super::layers::pad_tokens(&inputs, PAD, dev)?;
    // The sampled sequences hold no padding: the mask is purely causal.
    let logp = model.net.actions.forward(&ids, &inputs, &memories, ctx)?;
    let y_soft = super::kernels::softmax(&(logp + &g)?)?;
    let caption_ids = super::layers::pad_tokens(&captions, PAD, dev)?;
    let logits = model.net.classifier.logits_soft(&y_soft, &caption_ids)?;
    bce_with_logits(&logits, &logits.ones_like()?)
}

fn batch_loss(
    model: &Model,
    batch: &[&Example],
    mode: Mode,
    drop: &HashSet<Modality>,
    ctx: &Ctx,
    rng: &mut ChaCha8Rng,
) -> CandleResult<Option<BatchLoss>> {
    let inputs = batch_inputs(batch, &model.config, &model.vocab, drop, model.device())?;
    let memories = model.net.encode(&inputs, ctx)?;
    let with_actions: Vec<usize> = (0..batch.len())
        .filter(|&i| batch[i].actions.is_some())
        .collect();
    let with_captions: Vec<usize> = (0..batch.len())
        .filter(|&i| batch[i].caption.is_some())
        .collect();
    let mut terms = Vec::new();
    let (mut la, mut lc, mut lw) = (0.0, 0.0, 0.0);
    if !with_actions.is_empty() {
        let targets = with_actions
            .iter()
            .map(|&i| batch[i].actions.clone().unwrap_or_default())
            .collect();
        let loss = decoder_loss(
            model,
            &model.net.actions,
            &memories,
            &with_actions,
            targets,
            ctx,
        )?;
        la = loss.to_scalar::<f32>()? as f64;
        terms.push(loss);
    }
    if mode != Mode::Baseline && !with_captions.is_empty() {
        let targets = caption_targets(model, batch, &with_captions);
        let loss = decoder_loss(
            model,
            &model.net.captions,
            &memories,
            &with_captions,
            targets,
            ctx,
        )?;
        lc = loss.to_scalar::<f32>()? as f64;
        terms.push(loss);
    }
    if mode == Mode::Weak {
        let weak: Vec<usize> = with_captions
            .iter()
            .copied()
            .filter(|&i| batch[i].actions.is_none())
            .collect();
        if !weak.is_empty() {
            let captions = caption_targets(model, batch, &weak);
            let loss = weak_loss(model, &memories, captions, &weak, ctx, rng)?;
            lw = loss.to_scalar::<f32>()? as f64;
            terms.push(loss);
        }
    }
    let Some(first) = terms.first().cloned() else {
        return Ok(None);
    };
    let total = terms[1..].iter().try_fold(first, |acc, t| acc + t)?;
    Ok(Some(BatchLoss {
        total,
        actions: la,
        captions: lc,
        weak: lw,
    }))
}

/// The summed loss of one batch in a mode (for tests of the gradients).
#[doc(hidden)]
pub fn batch_loss_for_tests(
    model: &Model,
    batch: &[&Example],
    mode: Mode,
    ctx: &Ctx,
    rng: &mut ChaCha8Rng,
) -> CandleResult<Tensor> {
    batch_loss(model, batch, mode, &HashSet::new(), ctx, rng)?
        .map(|l| l.total)
        .ok_or_else(|| candle_core::Error::Msg("the batch has no target".into()))
}

/// L_weak of examples with captions (for the finite-difference test).
#[doc(hidden)]
pub fn weak_loss_for_tests(
    model: &Model,
    batch: &[&Example],
    ctx: &Ctx,
    rng: &mut ChaCha8Rng,
) -> CandleResult<Tensor> {
    let inputs = batch_inputs(
        batch,
        &model.config,
        &model.vocab,
        &HashSet::new(),
        model.device(),
    )?;
    let memories = model.net.encode(&inputs, ctx)?;
    let index: Vec<usize> = (0..batch.len()).collect();
    let captions = caption_targets(model, batch, &index);
    weak_loss(model, &memories, captions, &index, ctx, rng)
}

/// One evaluated clip.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClipResult {
    pub id: String,
    pub hypothesis: String,
    pub reference: String,
    /// The model's probability of each hypothesis step (`evaluate_scored`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub confidence: Vec<f32>,
    /// Where each hypothesis step came from (not with `evaluate_scored`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub sources: Vec<StepSource>,
}

/// How many of `rows` repeat a step right after itself more often than their reference does
/// (`take lid, take lid` where the reference has one): a decoder's stutter, or a filler read
/// as a step of its own.
pub fn repeated_clips(rows: &[ClipResult]) -> usize {
    // Steps read as the metrics read them.
    fn doubled(steps: &str) -> usize {
        let steps = crate::metrics::action_steps(steps);
        steps.windows(2).filter(|w| w[0] == w[1]).count()
    }
    rows.iter()
        .filter(|r| doubled(&r.hypothesis) > doubled(&r.reference))
        .count()
}

/// How many of the steps of `rows` came from each source.
pub fn source_counts(rows: &[ClipResult]) -> std::collections::BTreeMap<StepSource, usize> {
    let mut counts = std::collections::BTreeMap::new();
    for source in rows.iter().flat_map(|r| &r.sources) {
        *counts.entry(*source).or_insert(0) += 1;
    }
    counts
}

/// Greedy action decoding and scoring of examples with actions.
pub fn evaluate(
    model: &Model,
    examples: &[Example],
    drop: &HashSet<Modality>,
    opts: &DecodeOptions,
    meteor: &Meteor,
) -> CandleResult<(Scores, Vec<ClipResult>)> {
    evaluate_with(model, examples, drop, opts, meteor, &Progress::hidden())
}

/// [`evaluate`], counting the clips on `progress`.
pub fn evaluate_with(
    model: &Model,
    examples: &[Example],
    drop: &HashSet<Modality>,
    opts: &DecodeOptions,
    meteor: &Meteor,
    progress: &Progress,
) -> CandleResult<(Scores, Vec<ClipResult>)> {
    evaluate_clips(model, examples, drop, opts, meteor, progress, false)
}

/// [`evaluate_with`], with the model's probability of each step written
/// ([`ClipResult::confidence`], `sous eval --confidence`).
pub fn evaluate_scored(
    model: &Model,
    examples: &[Example],
    drop: &HashSet<Modality>,
    opts: &DecodeOptions,
    meteor: &Meteor,
    progress: &Progress,
) -> CandleResult<(Scores, Vec<ClipResult>)> {
    evaluate_clips(model, examples, drop, opts, meteor, progress, true)
}

fn evaluate_clips(
    model: &Model,
    examples: &[Example],
    drop: &HashSet<Modality>,
    opts: &DecodeOptions,
    meteor: &Meteor,
    progress: &Progress,
    scored: bool,
) -> CandleResult<(Scores, Vec<ClipResult>)> {
    let mut hyps = Vec::new();
    let mut refs = Vec::new();
    let mut rows = Vec::new();
    for e in examples.iter().filter(|e| e.action_text.is_some()) {
        let inputs = batch_inputs(&[e], &model.config, &model.vocab, drop, model.device())?;
        let (hyp, confidence, sources) = if scored {
            let (hyp, scores) = model.generate_scored(&inputs, e.subtitle.as_deref(), opts, 0)?;
            (
                hyp,
                scores.iter().map(|s| s.probability).collect(),
                Vec::new(),
            )
        } else {
            let memories = model.encode(&inputs)?;
            let steps = model.write_steps_traced(&memories, e.subtitle.as_deref(), opts)?;
            let hyp = super::memory::join_steps(&steps);
            (hyp, Vec::new(), steps.into_iter().map(|(_, s)| s).collect())
        };
        let reference = e.action_text.clone().unwrap_or_default();
        rows.push(ClipResult {
            id: e.id.clone(),
            hypothesis: hyp.clone(),
            reference: reference.clone(),
            confidence,
            sources,
        });
        hyps.push(hyp);
        refs.push(vec![reference]);
        progress.inc(1);
    }
    progress.finish();
    Ok((score_corpus(meteor, &hyps, &refs), rows))
}

/// A way of combining a narration memory with the network, scored on validation clips.
#[derive(Debug, Clone)]
pub struct MemoryCandidate {
    pub rule: MemoryRule,
    pub verb_below: f32,
    pub repeats: Repeats,
    pub scores: Scores,
}

/// The rule, verb threshold and [`Repeats`] of `table` under which the most `val` clips come
/// out right (task success; ties go to the earlier candidate, and the first is the defaults:
/// `parts` below [`VERB_CONFIDENCE`], repeats kept), with every candidate's scores. The network writes each clip
/// once; the candidates are applied to what it wrote.
pub fn choose_memory(
    model: &Model,
    table: &NarrationMemory,
    val: &[Example],
    opts: &DecodeOptions,
    meteor: &Meteor,
    progress: &Progress,
) -> CandleResult<(NarrationMemory, Vec<MemoryCandidate>)> {
    let mut written = Vec::new();
    let mut refs = Vec::new();
    for e in val.iter().filter(|e| e.action_text.is_some()) {
        let inputs = batch_inputs(
            &[e],
            &model.config,
            &model.vocab,
            &HashSet::new(),
            model.device(),
        )?;
        let memories = model.encode(&inputs)?;
        written.push((e, model.network_steps(&memories, opts)?));
        refs.push(vec![e.action_text.clone().unwrap_or_default()]);
        progress.inc(1);
    }
    progress.finish();
    let lexicon = model.vocab.lexicon.as_deref().map(|l| l.parser());
    let candidates = std::iter::once((MemoryRule::Parts, VERB_CONFIDENCE))
        .chain(
            VERB_THRESHOLDS
                .into_iter()
                .filter(|&t| t != VERB_CONFIDENCE)
                .map(|t| (MemoryRule::Parts, t)),
        )
        .chain([MemoryRule::Whole, MemoryRule::Recalled].map(|r| (r, VERB_CONFIDENCE)))
        .collect::<Vec<_>>();
    let candidates = Repeats::ALL.into_iter().flat_map(|repeats| {
        candidates
            .iter()
            .map(move |&(rule, verb_below)| (rule, verb_below, repeats))
    });
    let mut scored: Vec<MemoryCandidate> = Vec::new();
    for (rule, verb_below, repeats) in candidates {
        let memory = table
            .clone()
            .with_rule(rule)
            .with_verb_below(verb_below)
            .with_repeats(repeats);
        let hyps: Vec<String> = written
            .iter()
            .map(|(e, (steps, verbs))| {
                memory.apply(
                    e.subtitle.as_deref().map(super::data::model_text),
                    &Written {
                        steps,
                        verb_confidence: verbs,
                    },
                    &model.vocab.actions,
                    opts,
                    lexicon,
                )
            })
            .collect();
        scored.push(MemoryCandidate {
            rule,
            verb_below,
            repeats,
            scores: score_corpus(meteor, &hyps, &refs),
        });
    }
    let best = scored
        .iter()
        .fold(None::<&MemoryCandidate>, |best, c| match best {
            Some(b) if b.scores.task_success >= c.scores.task_success => Some(b),
            _ => Some(c),
        })
        .map_or((MemoryRule::Parts, VERB_CONFIDENCE, Repeats::Kept), |c| {
            (c.rule, c.verb_below, c.repeats)
        });
    Ok((
        table
            .clone()
            .with_rule(best.0)
            .with_verb_below(best.1)
            .with_repeats(best.2),
        scored,
    ))
}

/// The progress line of a finished epoch: its losses, validation scores and the time left.
fn epoch_line(e: &EpochLog, epochs: usize, elapsed: std::time::Duration) -> String {
    let mut s = format!("epoch {}/{epochs}: loss {:.4}", e.epoch, e.loss);
    if let Some(v) = &e.val {
        s.push_str(&format!(
            ", validation METEOR {:.3} task success {:.3}",
            v.meteor, v.task_success
        ));
    }
    if e.best {
        s.push_str(" (best so far, saved)");
    }
    s.push_str(&format!(", {} spent", indicatif::HumanDuration(elapsed)));
    if e.epoch < epochs {
        let left = elapsed.mul_f64((epochs - e.epoch) as f64 / e.epoch as f64);
        s.push_str(&format!(", about {} left", indicatif::HumanDuration(left)));
    }
    s
}

fn write_log(path: &Path, logs: &[EpochLog]) -> Result<(), TrainError> {
    let mut text = String::new();
    for l in logs {
        text.push_str(&serde_json::to_string(l).unwrap_or_default());
        text.push('\n');
    }
    fsutil::write_atomic(path, text.as_bytes(), AtomicOptions::default())?;
    Ok(())
}

/// Trains `model` in place; the best epoch (by validation METEOR, else the last) is saved to
/// `opts.out`, with train.jsonl and loss.png beside it.
pub fn train(
    model: &mut Model,
    train_set: &[Example],
    val: Option<&[Example]>,
    opts: &TrainOptions,
) -> Result<Vec<EpochLog>, TrainError> {
    let usable: Vec<&Example> = train_set
        .iter()
        .filter(|e| match opts.mode {
            Mode::Baseline => e.actions.is_some(),
            _ => e.actions.is_some() || e.caption.is_some(),
        })
        .collect();
    if usable.is_empty() {
        return Err(TrainError::Data(match opts.mode {
            Mode::Baseline => {
                "no training clip has actions, which the baseline mode learns from".into()
            }
            _ => "no training clip has actions or a caption".into(),
        }));
    }
    if opts.mode == Mode::Weak && !model.classifier_trained() {
        return Err(TrainError::Data(
            "the weak mode needs a semantic classifier: start from a model that `sous train-classifier` wrote (--init)".into(),
        ));
    }
    let prefixes: &[&str] = match opts.mode {
        Mode::Baseline => &["E.", "T.", "Dact."],
        Mode::Multitask | Mode::Weak => &["E.", "T.", "Dact.", "Dcap."],
    };
    let mut adam = optimizer(model.params.vars(prefixes), opts.lr)?;
    let meteor = Meteor::english();
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut logs: Vec<EpochLog> = Vec::new();
    let mut best: Option<f64> = None;
    let batches_per_epoch = usable.len().div_ceil(opts.batch_size.max(1));
    let total_batches = opts.epochs * batches_per_epoch;
    let mut step = 0usize;
    let mut lr = opts.lr;
    // A bar over the batches on a terminal; off one (a batch scheduler's log), a line per
    // epoch.
    let display = if opts.progress {
        Display::detect()
    } else {
        Display::Hidden
    };
    let bar = Progress::with_display(
        "training",
        total_batches as u64,
        "batches",
        if display == Display::Lines {
            Display::Hidden
        } else {
            display
        },
    );
    let started = std::time::Instant::now();
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| crate::fsutil::FileError::new(&opts.out, "cannot create the folder", e))?;
    if let Some(c) = &opts.control {
        c.total
            .store(opts.epochs * batches_per_epoch, Ordering::Relaxed);
        c.done.store(0, Ordering::Relaxed);
    }
    for epoch in 1..=opts.epochs {
        let mut order = usable.clone();
        order.shuffle(&mut rng);
        let (mut sum, mut sa, mut sc, mut sw, mut n) = (0.0, 0.0, 0.0, 0.0, 0usize);
        for (b, chunk) in order.chunks(opts.batch_size.max(1)).enumerate() {
            if let Some(c) = &opts.control {
                if c.cancel.load(Ordering::Relaxed) {
                    return Err(TrainError::Cancelled);
                }
                c.done.fetch_add(1, Ordering::Relaxed);
            }
            let ctx = Ctx::train(model.config.dropout, rng.random());
            let Some(loss) = batch_loss(model, chunk, opts.mode, &opts.drop, &ctx, &mut rng)?
            else {
                continue;
            };
            let value = loss.total.to_scalar::<f32>()? as f64;
            if !value.is_finite() {
                return Err(TrainError::NonFinite {
                    value,
                    epoch,
                    batch: b + 1,
                    out: opts.out.clone(),
                    saved: best.is_some(),
                });
            }
            lr = opts.schedule.rate(opts.lr, step, total_batches);
            step += 1;
            adam.set_learning_rate(lr);
            adam.backward_step(&loss.total)?;
            sum += value;
            sa += loss.actions;
            sc += loss.captions;
            sw += loss.weak;
            n += 1;
            bar.set_message(format!(
                "epoch {epoch}/{} loss {:.4}",
                opts.epochs,
                sum / n as f64
            ));
            bar.inc(1);
        }
        let n = n.max(1) as f64;
        let scores = match val {
            Some(v) if v.iter().any(|e| e.action_text.is_some()) => {
                Some(evaluate(model, v, &opts.drop, &DecodeOptions::default(), &meteor)?.0)
            }
            _ => None,
        };
        let key = scores.as_ref().map_or(-(sum / n), |s| s.meteor);
        let is_best = best.is_none_or(|b| key > b);
        if is_best {
            best = Some(key);
            checkpoint::save(model, &opts.out)?;
        }
        logs.push(EpochLog {
            epoch,
            mode: opts.mode,
            loss: sum / n,
            loss_actions: sa / n,
            loss_captions: sc / n,
            loss_weak: sw / n,
            lr,
            val: scores,
            best: is_best,
        });
        write_log(&opts.out.join("train.jsonl"), &logs)?;
        super::plot::loss_curve(&opts.out.join("loss.png"), &logs)?;
        if let Some(last) = logs.last() {
            let line = epoch_line(last, opts.epochs, started.elapsed());
            match display {
                Display::Lines => eprintln!("{line}"),
                Display::Bar => bar.println(line),
                Display::Hidden => {}
            }
        }
    }
    bar.finish();
    Ok(logs)
}

/// Trains the semantic classifier S (everything else frozen) on clips with actions and a
/// caption: each clip's caption as a positive, another clip's as a negative.
pub fn train_classifier(
    model: &mut Model,
    examples: &[Example],
    epochs: usize,
    batch_size: usize,
    lr: f64,
    seed: u64,
) -> Result<Vec<f64>, TrainError> {
    let pairs: Vec<&Example> = examples
        .iter()
        .filter(|e| e.actions.is_some() && e.caption.is_some())
        .collect();
    if pairs.len() < 2 {
        return Err(TrainError::Data(
            "the classifier needs at least two clips with both actions and a caption".into(),
        ));
    }
    let mut adam = optimizer(model.params.vars(&["S."]), lr)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dev = model.device().clone();
    let mut losses = Vec::new();
    for _ in 0..epochs {
        let mut order = pairs.clone();
        order.shuffle(&mut rng);
        let (mut sum, mut n) = (0.0, 0);
        for chunk in order.chunks(batch_size.max(1)) {
            let mut actions = Vec::new();
            let mut captions = Vec::new();
            let mut labels = Vec::new();
            for e in chunk {
                let a = e.actions.clone().unwrap_or_default();
                let negative = loop {
                    let other = pairs[rng.random_range(0..pairs.len())];
                    if other.id != e.id && other.caption != e.caption {
                        break Some(other);
                    }
                    if pairs.iter().all(|p| p.caption == e.caption) {
                        break None;
                    }
                };
                for (cap, label) in [(Some(*e), 1f32), (negative, 0.0)] {
                    if let Some(c) = cap {
                        actions.push(a.clone());
                        captions.push(
                            model
                                .vocab
                                .captions
                                .encode(c.caption.as_deref().unwrap_or(""), true),
                        );
                        labels.push(label);
                    }
                }
            }
            let act = super::layers::pad_tokens(&actions, PAD, &dev)?;
            let cap = super::layers::pad_tokens(&captions, PAD, &dev)?;
            let targets = Tensor::from_vec(labels, actions.len(), &dev)?;
            let logits = model.net.classifier.logits(&act, &cap)?;
            let loss = bce_with_logits(&logits, &targets)?;
            let value = loss.to_scalar::<f32>()? as f64;
            if !value.is_finite() {
                return Err(TrainError::Data(format!(
                    "the classifier loss became {value}; training stopped"
                )));
            }
            adam.backward_step(&loss)?;
            sum += value;
            n += 1;
        }
        losses.push(sum / n.max(1) as f64);
    }
    model.set_classifier_trained();
    Ok(losses)
}

#[cfg(test)]
mod tests {
    use super::LrSchedule;

    #[test]
    fn a_clip_counts_as_repeated_only_beyond_its_reference() {
        let row = |hypothesis: &str, reference: &str| super::ClipResult {
            id: "c".into(),
            hypothesis: hypothesis.into(),
            reference: reference.into(),
            confidence: Vec::new(),
            sources: Vec::new(),
        };
        let rows = [
            row("move glass, move glass", "move glass"),
            // A real repeat in the reference is not a stutter.
            row("take plate, take plate", "take plate, take plate"),
            // The same step apart from itself is not a repeat.
            row("take lid, close pan, take lid", "take lid, close pan"),
            row("take lid , take lid", "take lid, take bowl"),
            row("", "wash cup"),
        ];
        assert_eq!(super::repeated_clips(&rows), 2);
        assert_eq!(super::repeated_clips(&rows[1..3]), 0);
    }

    #[test]
    fn the_schedule_warms_up_linearly_then_stays_or_falls_along_a_cosine() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        let constant = LrSchedule::CONSTANT;
        assert!((0..10).all(|s| close(constant.rate(0.1, s, 10), 0.1)));
        let warm = LrSchedule {
            warmup: 4,
            cosine: false,
        };
        let rates: Vec<f64> = (0..6).map(|s| warm.rate(0.1, s, 10)).collect();
        for (r, want) in rates.iter().zip([0.025, 0.05, 0.075, 0.1, 0.1, 0.1]) {
            assert!(close(*r, want), "{rates:?}");
        }
        let cosine = LrSchedule {
            warmup: 2,
            cosine: true,
        };
        // Batches 2..12 decay: the peak at the first, half at the middle, near zero at the last.
        assert!(close(cosine.rate(0.1, 1, 12), 0.1));
        assert!(close(cosine.rate(0.1, 2, 12), 0.1));
        assert!(close(cosine.rate(0.1, 7, 12), 0.05));
        assert!(cosine.rate(0.1, 11, 12) < 0.003);
        let falling: Vec<f64> = (2..12).map(|s| cosine.rate(0.1, s, 12)).collect();
        assert!(falling.windows(2).all(|w| w[1] < w[0]), "{falling:?}");
        // Past the end (batches a run skipped) it stays at zero, never negative.
        assert!(close(cosine.rate(0.1, 20, 12), 0.0));
        assert_eq!(cosine.to_string(), ", warm-up 2 batches, cosine decay");
        assert_eq!(constant.to_string(), "");
    }
}

/// What k-fold cross-validation found: each fold's best validation scores and their mean.
#[derive(Debug, Clone, Serialize)]
pub struct CrossValidation {
    pub folds: Vec<Option<Scores>>,
    pub mean: Option<Scores>,
}

/// k-fold cross-validation over `examples` (the paper's in-house protocol): the clips are
/// shuffled with `seed` and dealt into `k` folds; each fold is held out once while a model
/// made by `start` from the other folds trains with `options` (given the fold's own folder,
/// `out/fold-F`).
pub fn cross_validate(
    examples: &[Example],
    k: usize,
    seed: u64,
    out: &Path,
    start: &mut dyn FnMut(&[Example]) -> Result<Model, TrainError>,
    options: &dyn Fn(PathBuf) -> TrainOptions,
) -> Result<CrossValidation, TrainError> {
    if k < 2 || k > examples.len() {
        return Err(TrainError::Data(format!(
            "--folds must be between 2 and the number of clips ({})",
            examples.len()
        )));
    }
    let mut order: Vec<usize> = (0..examples.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let mut folds = Vec::new();
    for f in 0..k {
        let held: HashSet<usize> = order
            .iter()
            .enumerate()
            .filter(|(i, _)| i % k == f)
            .map(|(_, &c)| c)
            .collect();
        let mut train_part = Vec::new();
        let mut val_part = Vec::new();
        for (i, e) in examples.iter().enumerate() {
            if held.contains(&i) {
                val_part.push(e.clone());
            } else {
                train_part.push(e.clone());
            }
        }
        let mut model = start(&train_part)?;
        let logs = train(
            &mut model,
            &train_part,
            Some(&val_part),
            &options(out.join(format!("fold-{f}"))),
        )?;
        folds.push(logs.iter().rfind(|l| l.best).and_then(|l| l.val));
    }
    let scores: Vec<Scores> = folds.iter().flatten().copied().collect();
    Ok(CrossValidation {
        mean: Scores::mean(&scores),
        folds,
    })
}
