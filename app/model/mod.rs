//! The action-sequence model (Hori et al. 2023 on BMT; docs/model.md): the network,
//! its losses, decoding (greedy or beam, with a KV cache, a step grammar and task-knowledge
//! masks), checkpoints, training and evaluation.

pub mod checkpoint;
pub mod confidence;
pub mod config;
pub mod cpu;
pub mod data;
pub mod epoch;
pub mod finetune;
pub mod flops;
mod kernels;
pub mod layers;
pub mod lesson_gen;
pub mod memory;
pub mod net;
mod plot;
pub mod train;
pub mod vocab;

use std::collections::HashSet;
use std::sync::Arc;

use candle_core::{D, Device, Result, Tensor};
use serde::{Deserialize, Serialize};

use crate::steps::Vocabulary;
pub use config::{ClauseSplit, ModelConfig};
use layers::{Ctx, ParamStore};
use net::{InputStats, Inputs, Memories, Network};
use vocab::{ActionToken, ActionVocab, BOS, EOS, PAD, SEP, TokenLexicon, WordVocab};

/// The vocabularies a model was trained with.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Vocabularies {
    pub actions: ActionVocab,
    pub captions: WordVocab,
    /// Subtitle words of the learned text table (empty with precomputed text vectors).
    pub subtitles: WordVocab,
    /// The classes subtitle words name, from the step vocabulary in use (`attach_lexicon`);
    /// a model with `text_lexicon` needs it to read subtitles.
    #[serde(skip)]
    pub lexicon: Option<Arc<TokenLexicon>>,
    /// The pretrained text encoder a `text_states` model reads subtitles through
    /// (`attach_text_encoder`); not stored in the checkpoint.
    #[serde(skip)]
    pub text_states: Option<Arc<crate::features::minilm::TextStates>>,
}

/// Equal when the stored vocabularies are; the lexicon comes from the session's vocabulary.
impl PartialEq for Vocabularies {
    fn eq(&self, other: &Self) -> bool {
        self.actions == other.actions
            && self.captions == other.captions
            && self.subtitles == other.subtitles
    }
}

impl Vocabularies {
    pub fn new(actions: ActionVocab, captions: WordVocab, subtitles: WordVocab) -> Self {
        Self {
            actions,
            captions,
            subtitles,
            lexicon: None,
            text_states: None,
        }
    }

    pub fn reindex(self) -> Self {
        Self {
            actions: self.actions,
            captions: self.captions.reindex(),
            subtitles: self.subtitles.reindex(),
            lexicon: self.lexicon,
            text_states: self.text_states,
        }
    }

    /// Reads subtitles through this pretrained encoder too (models with `text_states`).
    pub fn attach_text_encoder(&mut self, states: Arc<crate::features::minilm::TextStates>) {
        self.text_states = Some(states);
    }

    /// Reads subtitle words through this step vocabulary's instance lists.
    pub fn attach_lexicon(&mut self, vocab: &Vocabulary) {
        self.lexicon = Some(Arc::new(TokenLexicon::new(vocab, &self.actions)));
    }
}

/// A model: configuration, parameters, network and vocabularies.
#[derive(Clone)]
pub struct Model {
    pub config: ModelConfig,
    pub params: ParamStore,
    pub net: Network,
    pub vocab: Vocabularies,
    /// A name for provenance (`sous-tiny`).
    pub id: String,
    /// Whether the semantic classifier has been trained (`sous train-classifier`).
    pub classifier_trained: bool,
    /// How the audio and visual streams are standardised (fitted on the training clips).
    input_stats: InputStats,
    /// The narrations seen in training and their steps (`memory.json`), if the model has one.
    pub memory: Option<Arc<memory::NarrationMemory>>,
    /// Why the pretrained text encoder a model reads could not be attached when it was
    /// loaded (`checkpoint::load_for`), so it is not loaded again to say so.
    pub(crate) text_encoder_error: Option<String>,
}

/// Decoding settings.
#[derive(Debug, Clone, Default)]
pub struct DecodeOptions {
    /// 1 = greedy.
    pub beam: usize,
    /// Tokens at most (the config's `max_len` when 0).
    pub max_len: usize,
    /// Task knowledge: only these noun classes (indices into the action vocabulary's nouns).
    pub allowed_nouns: Option<HashSet<usize>>,
    /// Only these verb classes (indices into the action vocabulary's verbs).
    pub allowed_verbs: Option<HashSet<usize>>,
}

impl DecodeOptions {
    /// Greedy decoding that writes only the classes the step vocabulary in use has (a model
    /// trained with EPIC-100's classes, run with the built-in kitchen vocabulary), and with
    /// task knowledge only `task_nouns` among them.
    pub fn within(
        vocab: &Vocabulary,
        actions: &ActionVocab,
        task_nouns: Option<HashSet<usize>>,
    ) -> Self {
        let known = |keys: &[String], list: &crate::steps::ClassList| -> Option<HashSet<usize>> {
            let have: HashSet<usize> = (0..keys.len())
                .filter(|&i| list.by_key(&keys[i]).is_some())
                .collect();
            (have.len() < keys.len()).then_some(have)
        };
        let vocab_nouns = known(&actions.nouns, vocab.nouns());
        let allowed_nouns = match (task_nouns, vocab_nouns) {
            (Some(t), Some(v)) => Some(t.intersection(&v).copied().collect()),
            (t, v) => t.or(v),
        };
        Self {
            beam: 1,
            max_len: 0,
            allowed_nouns,
            allowed_verbs: known(&actions.verbs, vocab.verbs()),
        }
    }

    /// Only `verbs` (verb ids) too, among those already allowed; `None` leaves the verbs as
    /// they are.
    pub fn with_verbs(mut self, verbs: Option<HashSet<usize>>) -> Self {
        if let Some(v) = verbs {
            self.allowed_verbs = Some(match self.allowed_verbs {
                Some(a) => a.intersection(&v).copied().collect(),
                None => v,
            });
        }
        self
    }
}

/// BMT's label-smoothed cross-entropy: `s/(V-2)` on every class but the target and the pad
/// column, `1-s` on the target, pad rows left out, the sum over the non-pad tokens.
pub fn smoothed_ce(logp: &Tensor, labels: &[Vec<u32>], smoothing: f32) -> Result<Tensor> {
    let (b, l, v) = logp.dims3()?;
    let flat = logp.reshape((b * l, v))?;
    let mut targets = Vec::with_capacity(b * l);
    let mut keep = Vec::with_capacity(b * l);
    for row in labels {
        for j in 0..l {
            let t = row.get(j).copied().unwrap_or(PAD);
            targets.push(t);
            keep.push(if t == PAD { 0f32 } else { 1.0 });
        }
    }
    let n = keep.iter().sum::<f32>().max(1.0);
    let dev = logp.device();
    let targets = Tensor::from_vec(targets, (b * l, 1), dev)?;
    let keep = Tensor::from_vec(keep, b * l, dev)?;
    let target_logp = flat.gather(&targets, 1)?.squeeze(1)?;
    let pad_logp = flat.narrow(1, PAD as usize, 1)?.squeeze(1)?;
    let total = flat.sum(D::Minus1)?;
    let s = f64::from(smoothing);
    let rest = ((total - &pad_logp)? - &target_logp)?;
    let per_row = ((rest * (s / (v as f64 - 2.0)))? + (target_logp * (1.0 - s))?)?;
    (per_row * keep)?.sum_all()?.neg()? / f64::from(n)
}

/// What may follow the tokens written so far (`written`, without `<s>`) in an action
/// sequence: a verb first and after `<sep>`, then at least one noun, then nouns, `<sep>` or
/// `</s>`; never a noun the step already has (`mix pan pan`; EPIC-100 repeats a noun class
/// in 19 of its 9,668 validation narrations), nor one outside the task knowledge.
pub fn grammar_mask(vocab: &ActionVocab, written: &[u32], opts: &DecodeOptions, out: &mut [f32]) {
    let v = vocab.len();
    let allowed = opts.allowed_nouns.as_ref();
    let verbs = opts.allowed_verbs.as_ref();
    let previous = written.last().copied().unwrap_or(BOS);
    let step_start = written.iter().rposition(|&t| t == SEP).map_or(0, |i| i + 1);
    let in_step = &written[step_start..];
    let noun_ok = |n: usize| {
        allowed.is_none_or(|a| a.contains(&n)) && !in_step.contains(&vocab.noun_token(n))
    };
    for (t, slot) in out.iter_mut().enumerate().take(v) {
        let ok = match (vocab.kind(previous), vocab.kind(t as u32)) {
            (ActionToken::Special(BOS) | ActionToken::Special(SEP), ActionToken::Verb(w)) => {
                verbs.is_none_or(|a| a.contains(&w))
            }
            (ActionToken::Verb(_) | ActionToken::Noun(_), ActionToken::Noun(n)) => noun_ok(n),
            (ActionToken::Noun(_), ActionToken::Special(SEP) | ActionToken::Special(EOS)) => true,
            _ => false,
        };
        *slot = if ok { 0.0 } else { f32::NEG_INFINITY };
    }
}

impl Model {
    /// A new model with parameters drawn from `seed`.
    pub fn new(
        config: ModelConfig,
        vocab: Vocabularies,
        seed: u64,
        device: &Device,
    ) -> Result<Self> {
        Self::with_params(config, vocab, ParamStore::new(seed, device))
    }

    /// A model whose parameters are the tensors of a checkpoint's weight file, which must
    /// fit the configuration exactly (see [`ParamStore::from_tensors`]).
    pub fn for_loading(
        config: ModelConfig,
        vocab: Vocabularies,
        tensors: std::collections::BTreeMap<String, Tensor>,
        device: &Device,
    ) -> Result<Self> {
        let params = ParamStore::from_tensors(tensors, device);
        let model = Self::with_params(config, vocab, params)?;
        if let Some(extra) = model.params.unused().first() {
            candle_core::bail!("the weight file has a tensor '{extra}' this model does not have");
        }
        Ok(model)
    }

    fn with_params(config: ModelConfig, vocab: Vocabularies, params: ParamStore) -> Result<Self> {
        let net = Network::new(&config, &params)?;
        let id = format!("sous-{}", config.name);
        Ok(Self {
            config,
            params,
            net,
            vocab,
            id,
            classifier_trained: false,
            input_stats: InputStats::default(),
            memory: None,
            text_encoder_error: None,
        })
    }

    /// Why this model cannot read subtitles as it was trained to: a `text_states` model
    /// whose pretrained text encoder is not installed (the message says how to install it).
    pub fn missing_text_encoder(&self) -> Option<String> {
        if self.config.text_states.is_none() || self.vocab.text_states.is_some() {
            return None;
        }
        if let Some(why) = &self.text_encoder_error {
            return Some(why.clone());
        }
        Some(match crate::features::minilm::shared() {
            Err(e) => e.to_string(),
            Ok(_) => format!(
                "the text encoder was not attached to the model '{}' ({})",
                self.id,
                crate::features::minilm::INSTALL_HINT
            ),
        })
    }

    /// The standardisation of the audio and visual streams.
    pub fn input_stats(&self) -> &InputStats {
        &self.input_stats
    }

    /// Standardises the audio and visual streams with `stats` (their widths must match).
    pub fn set_input_stats(&mut self, stats: InputStats) -> Result<()> {
        self.net.set_input_stats(&stats)?;
        self.input_stats = stats;
        Ok(())
    }

    pub fn classifier_trained(&self) -> bool {
        self.classifier_trained
    }

    pub fn set_classifier_trained(&mut self) {
        self.classifier_trained = true;
    }

    pub fn device(&self) -> &Device {
        self.params.device()
    }

    /// Encodes the inputs of one clip (batch 1) without dropout.
    pub fn encode(&self, inputs: &Inputs) -> Result<Memories> {
        self.net.encode(inputs, &Ctx::eval())
    }

    /// Greedy decoding of one encoded clip: each action token (without `<s>` and `</s>`) with
    /// its probability among the tokens decoding allows at that place.
    pub fn decode_greedy(
        &self,
        memories: &Memories,
        opts: &DecodeOptions,
    ) -> Result<Vec<(u32, f32)>> {
        let max_len = match opts.max_len {
            0 => self.config.max_len,
            n => n,
        };
        let decoder = &self.net.actions;
        let ctx = Ctx::eval();
        let dev = self.device().clone();
        let mut mask = vec![0f32; self.vocab.actions.len()];
        let mut cache = decoder.start(memories)?;
        let mut out: Vec<(u32, f32)> = Vec::new();
        let mut tokens = Vec::new();
        let mut previous = BOS;
        for _ in 0..max_len {
            let ids = Tensor::from_vec(vec![previous], (1, 1), &dev)?;
            let logits = decoder
                .step_logits(&ids, &mut cache, memories, &ctx)?
                .squeeze(0)?
                .to_vec1::<f32>()?;
            grammar_mask(&self.vocab.actions, &tokens, opts, &mut mask);
            let allowed: Vec<(usize, f32)> = logits
                .iter()
                .zip(&mask)
                .map(|(l, m)| l + m)
                .enumerate()
                .filter(|(_, s)| s.is_finite())
                .collect();
            let Some(&(best, top)) = allowed.iter().max_by(|a, b| a.1.total_cmp(&b.1)) else {
                break;
            };
            if best as u32 == EOS {
                break;
            }
            // The softmax over the allowed tokens, at the best one.
            let sum: f32 = allowed.iter().map(|(_, s)| (s - top).exp()).sum();
            out.push((best as u32, 1.0 / sum));
            tokens.push(best as u32);
            previous = best as u32;
        }
        Ok(out)
    }

    /// The action tokens (without `<s>` and `</s>`) for one encoded clip.
    pub fn decode_actions(&self, memories: &Memories, opts: &DecodeOptions) -> Result<Vec<u32>> {
        if opts.beam <= 1 {
            return Ok(self
                .decode_greedy(memories, opts)?
                .into_iter()
                .map(|(token, _)| token)
                .collect());
        }
        let max_len = if opts.max_len == 0 {
            self.config.max_len
        } else {
            opts.max_len
        };
        let beam = opts.beam.max(1);
        let decoder = &self.net.actions;
        let ctx = Ctx::eval();
        let v = self.vocab.actions.len();
        let dev = self.device().clone();
        let mut mask = vec![0f32; v];
        // Beam search: rows of the batch are the live hypotheses.
        let memories = memories.repeat(beam)?;
        let mut cache = decoder.start(&memories)?;
        let mut hyps: Vec<(Vec<u32>, f32)> = vec![(Vec::new(), 0.0)];
        let mut finished: Vec<(Vec<u32>, f32)> = Vec::new();
        for _ in 0..max_len {
            let rows = hyps.len();
            let last: Vec<u32> = hyps
                .iter()
                .map(|(h, _)| *h.last().unwrap_or(&BOS))
                .collect();
            let mut padded = last.clone();
            padded.resize(beam, BOS);
            let ids = Tensor::from_vec(padded, (beam, 1), &dev)?;
            let logp = decoder
                .step(&ids, &mut cache, &memories, &ctx)?
                .to_vec2::<f32>()?;
            let mut candidates: Vec<(usize, u32, f32)> = Vec::new();
            for (r, (hyp, score)) in hyps.iter().enumerate().take(rows) {
                grammar_mask(&self.vocab.actions, hyp, opts, &mut mask);
                for (t, (l, m)) in logp[r].iter().zip(&mask).enumerate() {
                    let s = score + l + m;
                    if s.is_finite() {
                        candidates.push((r, t as u32, s));
                    }
                }
            }
            candidates.sort_by(|a, b| b.2.total_cmp(&a.2));
            let mut next: Vec<(Vec<u32>, f32)> = Vec::new();
            let mut parents: Vec<u32> = Vec::new();
            for (r, t, s) in candidates {
                if next.len() == beam {
                    break;
                }
                let mut h = hyps[r].0.clone();
                if t == EOS {
                    finished.push((h, s));
                    continue;
                }
                h.push(t);
                next.push((h, s));
                parents.push(r as u32);
            }
            if next.is_empty() || finished.len() >= beam {
                break;
            }
            let mut index = parents.clone();
            index.resize(beam, parents[0]);
            Decoder::reorder(&mut cache, &Tensor::from_vec(index, beam, &dev)?)?;
            hyps = next;
        }
        finished.extend(hyps);
        // Length-normalised: the best mean log-probability per token (</s> included).
        let best = finished.into_iter().max_by(|a, b| {
            (a.1 / (a.0.len() + 1) as f32).total_cmp(&(b.1 / (b.0.len() + 1) as f32))
        });
        Ok(best.map(|(h, _)| h).unwrap_or_default())
    }

    /// The caption decoder's greedy caption of one clip (the auxiliary task's output).
    pub fn generate_caption(&self, inputs: &Inputs) -> Result<String> {
        let memories = self.encode(inputs)?;
        let decoder = &self.net.captions;
        let ctx = Ctx::eval();
        let dev = self.device().clone();
        let mut cache = decoder.start(&memories)?;
        let mut out = Vec::new();
        let mut previous = BOS;
        for _ in 0..self.config.max_len {
            let ids = Tensor::from_vec(vec![previous], (1, 1), &dev)?;
            let logits = decoder
                .step_logits(&ids, &mut cache, &memories, &ctx)?
                .squeeze(0)?
                .to_vec1::<f32>()?;
            // Words or the end; never the other specials.
            let best = logits
                .iter()
                .enumerate()
                .filter(|&(t, _)| t as u32 == EOS || t >= vocab::SPECIALS.len())
                .max_by(|a, b| a.1.total_cmp(b.1))
                .map(|(t, _)| t as u32);
            match best {
                Some(t) if t != EOS => {
                    out.push(t);
                    previous = t;
                }
                _ => break,
            }
        }
        Ok(self.vocab.captions.decode(&out))
    }

    /// Generates the steps of one clip as text (`take cup, pour milk cup`).
    pub fn generate(&self, inputs: &Inputs, opts: &DecodeOptions) -> Result<String> {
        let memories = self.encode(inputs)?;
        let tokens = self.decode_actions(&memories, opts)?;
        Ok(self.vocab.actions.decode(&tokens))
    }

    /// The steps of one clip whose subtitle is `subtitle`: the network's, with the narration
    /// memory's steps for the parts it remembers (when the model has a memory).
    pub fn generate_for(
        &self,
        inputs: &Inputs,
        subtitle: Option<&str>,
        opts: &DecodeOptions,
    ) -> Result<String> {
        let memories = self.encode(inputs)?;
        self.write_steps(&memories, subtitle, opts)
    }

    /// What the network alone writes for an encoded clip, and with greedy decoding how sure it
    /// was of each step's verb (empty with beam search): what a narration memory is applied to.
    pub fn network_steps(
        &self,
        memories: &Memories,
        opts: &DecodeOptions,
    ) -> Result<(String, Vec<f32>)> {
        let (tokens, verb_confidence): (Vec<u32>, Vec<f32>) = if opts.beam <= 1 {
            let scored = self.decode_greedy(memories, opts)?;
            let verbs = scored
                .iter()
                .filter(|(t, _)| matches!(self.vocab.actions.kind(*t), ActionToken::Verb(_)))
                .map(|&(_, p)| p)
                .collect();
            (scored.into_iter().map(|(t, _)| t).collect(), verbs)
        } else {
            (self.decode_actions(memories, opts)?, Vec::new())
        };
        Ok((self.vocab.actions.decode(&tokens), verb_confidence))
    }

    /// [`Model::generate_for`] of an encoded clip.
    pub fn write_steps(
        &self,
        memories: &Memories,
        subtitle: Option<&str>,
        opts: &DecodeOptions,
    ) -> Result<String> {
        Ok(memory::join_steps(
            &self.write_steps_traced(memories, subtitle, opts)?,
        ))
    }

    /// [`Model::write_steps`], step by step, with where each step came from (the network's
    /// own, without a narration memory).
    pub fn write_steps_traced(
        &self,
        memories: &Memories,
        subtitle: Option<&str>,
        opts: &DecodeOptions,
    ) -> Result<Vec<(String, memory::StepSource)>> {
        let (written, verb_confidence) = self.network_steps(memories, opts)?;
        let written = memory::Written {
            steps: &written,
            verb_confidence: &verb_confidence,
        };
        Ok(match &self.memory {
            Some(memory) => memory.apply_traced(
                subtitle.map(data::model_text),
                &written,
                &self.vocab.actions,
                opts,
                self.vocab.lexicon.as_deref().map(|l| l.parser()),
            ),
            None => memory::NarrationMemory::default().apply_traced(
                None,
                &written,
                &self.vocab.actions,
                opts,
                None,
            ),
        })
    }
}

use net::Decoder;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoding_keeps_to_the_classes_of_the_vocabulary_in_use() {
        let vocab = Vocabulary::epic100();
        let mut actions = ActionVocab::from_vocabulary(&vocab);
        let full = DecodeOptions::within(&vocab, &actions, None);
        assert!(full.allowed_verbs.is_none() && full.allowed_nouns.is_none());
        // A model with classes the vocabulary lacks (as EPIC-100's against the built-in one).
        actions.verbs.push("levitate".into());
        actions.nouns.push("moonrock".into());
        let bowl = actions.nouns.iter().position(|n| n == "bowl").unwrap();
        let cup = actions.nouns.iter().position(|n| n == "cup").unwrap();
        let opts = DecodeOptions::within(
            &vocab,
            &actions,
            Some(HashSet::from([bowl, cup, actions.nouns.len() - 1])),
        );
        assert_eq!(opts.allowed_nouns, Some(HashSet::from([bowl, cup])));
        let verbs = opts.allowed_verbs.clone().unwrap();
        assert_eq!(verbs.len(), actions.verbs.len() - 1);
        let mut mask = vec![0.0; actions.len()];
        grammar_mask(&actions, &[], &opts, &mut mask);
        let knead = actions.verb_token(actions.verbs.len() - 1) as usize;
        assert_eq!(mask[knead], f32::NEG_INFINITY);
        assert_eq!(mask[actions.verb_token(0) as usize], 0.0);
        // A step never names a noun twice; the next step may name it again.
        let (take, bowl, cup) = (
            actions.verb_token(0),
            actions.noun_token(bowl),
            actions.noun_token(cup),
        );
        grammar_mask(&actions, &[take, bowl], &opts, &mut mask);
        assert_eq!(mask[bowl as usize], f32::NEG_INFINITY);
        assert_eq!(mask[cup as usize], 0.0);
        assert_eq!(mask[SEP as usize], 0.0);
        grammar_mask(&actions, &[take, bowl, SEP, take], &opts, &mut mask);
        assert_eq!(mask[bowl as usize], 0.0);
    }

    #[test]
    fn the_verbs_of_the_robots_skills_narrow_what_decoding_may_start_a_step_with() {
        let vocab = Vocabulary::epic100();
        let actions = ActionVocab::from_vocabulary(&vocab);
        let verb = |k: &str| actions.verbs.iter().position(|v| v == k).unwrap();
        let (pour, take, turn_on) = (verb("pour"), verb("take"), verb("turn-on"));
        let skills: Vec<String> = ["pour", "take", "levitate"].map(String::from).into();
        let source = std::path::Path::new("skills/verbs.json");
        let of = |verbs| lesson_gen::SkillVerbs { source, verbs };
        let allowed = lesson_gen::skill_knowledge(of(&skills), &actions).unwrap();
        assert_eq!(allowed, HashSet::from([pour, take]));
        let opts = DecodeOptions::within(&vocab, &actions, None).with_verbs(Some(allowed));
        let mut mask = vec![0.0; actions.len()];
        grammar_mask(&actions, &[], &opts, &mut mask);
        assert_eq!(mask[actions.verb_token(pour) as usize], 0.0);
        assert_eq!(
            mask[actions.verb_token(turn_on) as usize],
            f32::NEG_INFINITY
        );
        // After a step, the next one starts with an allowed verb too.
        let bowl = actions.noun_token(actions.nouns.iter().position(|n| n == "bowl").unwrap());
        grammar_mask(
            &actions,
            &[actions.verb_token(take), bowl, SEP],
            &opts,
            &mut mask,
        );
        assert_eq!(
            mask[actions.verb_token(turn_on) as usize],
            f32::NEG_INFINITY
        );
        assert_eq!(mask[actions.verb_token(take) as usize], 0.0);
        // Narrowing what is already narrowed keeps the intersection; None leaves it.
        let narrower = opts
            .clone()
            .with_verbs(Some(HashSet::from([take, turn_on])));
        assert_eq!(narrower.allowed_verbs, Some(HashSet::from([take])));
        assert_eq!(
            opts.clone().with_verbs(None).allowed_verbs,
            opts.allowed_verbs
        );
        // Skills that name no verb of the model: an error naming the file and the way out.
        let none: Vec<String> = vec!["levitate".into()];
        let err = lesson_gen::skill_knowledge(of(&none), &actions)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("skills/verbs.json") && err.contains("--only-skill-verbs"),
            "{err}"
        );
    }
}
