//! How sure the network is of each step of a segment, and the likeliest other steps at each
//! place: what the studio shows beside a generated step (docs/model.md, "Confidence").
//!
//! A step's probability is the network's, given the inputs and the steps before it: its
//! verb, each of its nouns, and its end (`<sep>` or `</s>`), each among the tokens decoding
//! allows there (the step grammar and the task knowledge). The steps scored are the ones
//! written, whatever wrote them (the network, its narration memory, or a beam), so the
//! figure means the same for each. The alternatives come from a beam over that one step with
//! the earlier steps fixed.

use candle_core::{Device, Result, Tensor};

use super::layers::Ctx;
use super::net::{DecoderCache, MAX_POSITIONS, Memories};
use super::vocab::{BOS, EOS, SEP};
use super::{DecodeOptions, Model, grammar_mask};

/// The most nouns an alternative step names (EPIC-100's narrations name at most 4 classes).
const MAX_STEP_NOUNS: usize = 4;

/// One step's probability and the other steps the network would write in its place.
#[derive(Debug, Clone, PartialEq)]
pub struct StepScore {
    /// P(step | inputs, earlier steps), in [0, 1].
    pub probability: f32,
    /// The likeliest other steps here (action tokens, no `<sep>`), most probable first,
    /// with their probabilities; never the step itself.
    pub alternatives: Vec<(Vec<u32>, f32)>,
}

/// A step being extended by the beam: its tokens, their log-probability, the next token's
/// log-probabilities and the decoder's state after the last token.
struct Partial {
    tokens: Vec<u32>,
    logp: f32,
    next: Vec<f32>,
    cache: DecoderCache,
}

/// What scoring needs of the decoder at each place.
struct Scorer<'a> {
    model: &'a Model,
    memories: &'a Memories,
    opts: &'a DecodeOptions,
    ctx: Ctx,
    device: Device,
}

impl Scorer<'_> {
    /// Feeds `token` and returns the log-probabilities of the next one among the tokens the
    /// grammar allows after `written` (which ends with `token`, or is empty after `<s>`).
    fn feed(&self, token: u32, cache: &mut DecoderCache, written: &[u32]) -> Result<Vec<f32>> {
        let ids = Tensor::from_vec(vec![token], (1, 1), &self.device)?;
        let scores = self
            .model
            .net
            .actions
            .step_logits(&ids, cache, self.memories, &self.ctx)?
            .squeeze(0)?
            .to_vec1::<f32>()?;
        let mut mask = vec![0f32; self.model.vocab.actions.len()];
        grammar_mask(&self.model.vocab.actions, written, self.opts, &mut mask);
        Ok(allowed_log_probs(&scores, &mask))
    }

    /// The `width` likeliest whole steps after `written` (which ends a step, or is empty),
    /// from the state `cache` whose next-token log-probabilities are `first`.
    fn step_beam(
        &self,
        cache: &DecoderCache,
        first: &[f32],
        written: &[u32],
        width: usize,
    ) -> Result<Vec<(Vec<u32>, f32)>> {
        let mut live = vec![Partial {
            tokens: Vec::new(),
            logp: 0.0,
            next: first.to_vec(),
            cache: cache.clone(),
        }];
        let mut done: Vec<(Vec<u32>, f32)> = Vec::new();
        for depth in 0..=1 + MAX_STEP_NOUNS {
            let mut grown: Vec<(usize, u32, f32)> = Vec::new();
            for (i, p) in live.iter().enumerate() {
                if !p.tokens.is_empty() {
                    let end = end_log_prob(&p.next);
                    if end.is_finite() {
                        done.push((p.tokens.clone(), p.logp + end));
                    }
                }
                if depth == 1 + MAX_STEP_NOUNS {
                    continue;
                }
                for (t, &l) in p.next.iter().enumerate() {
                    let t = t as u32;
                    if l.is_finite() && t != SEP && t != EOS {
                        grown.push((i, t, p.logp + l));
                    }
                }
            }
            grown.sort_by(|a, b| b.2.total_cmp(&a.2));
            grown.truncate(width);
            // A longer step is never likelier than its prefix: stop growing what cannot
            // enter the best `width`.
            done.sort_by(|a, b| b.1.total_cmp(&a.1));
            if let Some(bar) = done.get(width.saturating_sub(1)).map(|d| d.1) {
                grown.retain(|g| g.2 > bar);
            }
            if grown.is_empty() {
                break;
            }
            let mut next = Vec::with_capacity(grown.len());
            for (i, t, logp) in grown {
                let parent = &live[i];
                let mut tokens = parent.tokens.clone();
                tokens.push(t);
                let mut cache = parent.cache.clone();
                let mut sofar = written.to_vec();
                sofar.extend(&tokens);
                let next_lp = self.feed(t, &mut cache, &sofar)?;
                next.push(Partial {
                    tokens,
                    logp,
                    next: next_lp,
                    cache,
                });
            }
            live = next;
        }
        done.sort_by(|a, b| b.1.total_cmp(&a.1));
        done.truncate(width);
        Ok(done.into_iter().map(|(t, l)| (t, l.exp())).collect())
    }
}

/// Log-softmax of `scores + mask` (the mask is 0 or -inf); all -inf when nothing is allowed.
fn allowed_log_probs(scores: &[f32], mask: &[f32]) -> Vec<f32> {
    let masked: Vec<f32> = scores.iter().zip(mask).map(|(s, m)| s + m).collect();
    let top = masked.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if !top.is_finite() {
        return vec![f32::NEG_INFINITY; masked.len()];
    }
    let lse = top + masked.iter().map(|s| (s - top).exp()).sum::<f32>().ln();
    masked.iter().map(|s| s - lse).collect()
}

/// The log-probability that the step ends here: `<sep>` or `</s>`.
fn end_log_prob(next: &[f32]) -> f32 {
    let p = |t: u32| next.get(t as usize).map_or(0.0, |l| l.exp());
    (p(SEP) + p(EOS)).ln()
}

/// A probability from a log-probability: 0 for what decoding does not allow (or NaN).
fn probability(logp: f32) -> f32 {
    let p = logp.exp();
    if p.is_finite() {
        p.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

impl Model {
    /// The probability of each step of `tokens` (action tokens with `<sep>` between steps;
    /// a `</s>` ends them) given the encoded clip and the steps before it, and for each the
    /// `alternatives` likeliest other steps at its place (0: none, only the probabilities).
    pub fn score_steps(
        &self,
        memories: &Memories,
        tokens: &[u32],
        opts: &DecodeOptions,
        alternatives: usize,
    ) -> Result<Vec<StepScore>> {
        let tokens: Vec<u32> = tokens.iter().copied().take_while(|&t| t != EOS).collect();
        // The decoder's positions hold `<s>`, the tokens and the end.
        let tokens = &tokens[..tokens.len().min(MAX_POSITIONS - 2)];
        let scorer = Scorer {
            model: self,
            memories,
            opts,
            ctx: Ctx::eval(),
            device: self.device().clone(),
        };
        let mut cache = self.net.actions.start(memories)?;
        let mut written: Vec<u32> = Vec::new();
        let mut out = Vec::new();
        let mut next = scorer.feed(BOS, &mut cache, &written)?;
        let mut step_start = 0;
        let mut step_logp = 0f32;
        let mut others: Vec<(Vec<u32>, f32)> = Vec::new();
        for position in 0..=tokens.len() {
            let token = tokens.get(position).copied();
            let at_start = position == step_start;
            if at_start {
                if token.is_none() {
                    break;
                }
                step_logp = 0.0;
                others = if alternatives > 0 {
                    scorer.step_beam(&cache, &next, &written, alternatives + 1)?
                } else {
                    Vec::new()
                };
            }
            match token {
                Some(SEP) | None if !at_start => {
                    step_logp += end_log_prob(&next);
                    let step = &written[step_start..];
                    out.push(StepScore {
                        probability: probability(step_logp),
                        alternatives: std::mem::take(&mut others)
                            .into_iter()
                            .filter(|(t, _)| t != step)
                            .take(alternatives)
                            .collect(),
                    });
                    step_start = position + 1;
                }
                Some(t) => {
                    step_logp += next.get(t as usize).copied().unwrap_or(f32::NEG_INFINITY);
                }
                None => {}
            }
            let Some(t) = token else { break };
            written.push(t);
            next = scorer.feed(t, &mut cache, &written)?;
        }
        Ok(out)
    }

    /// The steps of one clip as text (as [`Model::generate_for`] writes them) with the
    /// probability of each step and its `alternatives` likeliest other steps as text.
    pub fn generate_scored(
        &self,
        inputs: &super::net::Inputs,
        subtitle: Option<&str>,
        opts: &DecodeOptions,
        alternatives: usize,
    ) -> Result<(String, Vec<ScoredText>)> {
        let memories = self.encode(inputs)?;
        let text = self.write_steps(&memories, subtitle, opts)?;
        let tokens = self.vocab.actions.tokens_of(&text);
        let scores = self.score_steps(&memories, &tokens, opts, alternatives)?;
        let scored = scores
            .into_iter()
            .map(|s| ScoredText {
                probability: s.probability,
                alternatives: s
                    .alternatives
                    .iter()
                    .map(|(t, p)| (self.vocab.actions.decode(t), *p))
                    .collect(),
            })
            .collect();
        Ok((text, scored))
    }
}

/// [`StepScore`] with the alternatives as step text (`put bowl`).
#[derive(Debug, Clone, PartialEq)]
pub struct ScoredText {
    pub probability: f32,
    pub alternatives: Vec<(String, f32)>,
}
