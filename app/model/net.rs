//! The network (model-spec.md): input embedders, the bi-modal audio-visual encoder E, the
//! text encoder T, the action decoder D' and the caption decoder D (each over the three
//! memories, bridged), and the semantic classifier S.

use candle_core::{D, Device, IndexOp, Result, Tensor};

use super::config::ModelConfig;
use super::layers::{
    Ctx, Embedding, FeedForward, Init, KvCache, LayerNorm, Linear, Mha, ParamStore, causal_mask,
    positional,
};
use super::vocab::{PAD, SEP};
use crate::features::npy::Matrix;

/// Per-dimension mean and standard deviation of a feature stream over a model's training
/// clips. The stream is standardised with them before its projection: features that vary
/// little around a large mean (the built-in extractor's) would otherwise give nearly the same
/// embedding for every frame and drown the subtitles in the decoders' bridge.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStats {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl FeatureStats {
    /// The statistics of every row of `matrices` (all `width` wide); `None` with fewer than
    /// two rows. A dimension's std is floored at a tenth of the mean std, so that a dimension
    /// nearly constant in training is not blown up on other clips.
    pub fn fit<'a>(matrices: impl Iterator<Item = &'a Matrix>, width: usize) -> Option<Self> {
        let mut n = 0usize;
        let mut sum = vec![0f64; width];
        let mut sq = vec![0f64; width];
        for m in matrices.filter(|m| m.cols == width) {
            for r in 0..m.rows {
                for (j, &x) in m.row(r).iter().enumerate() {
                    sum[j] += x as f64;
                    sq[j] += (x as f64) * (x as f64);
                }
                n += 1;
            }
        }
        if n < 2 {
            return None;
        }
        let mean: Vec<f64> = sum.iter().map(|s| s / n as f64).collect();
        let std: Vec<f64> = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| ((q / n as f64 - m * m).max(0.0) * n as f64 / (n - 1) as f64).sqrt())
            .collect();
        let floor = (std.iter().sum::<f64>() / width.max(1) as f64 * 0.1).max(1e-6);
        Some(Self {
            mean: mean.iter().map(|&m| m as f32).collect(),
            std: std.iter().map(|&s| s.max(floor) as f32).collect(),
        })
    }

    /// `(mean, 1/(std sqrt(d)))` as `(d,)` tensors: a standardised frame has an expected
    /// squared norm of 1, so its projection (`relu(Linear(x) * sqrt(d_av))`) is about as
    /// large as a decoder token's embedding and does not drown it in the bridge's layer norm.
    fn tensors(&self, device: &Device) -> Result<(Tensor, Tensor)> {
        let root = (self.std.len().max(1) as f32).sqrt();
        let inv: Vec<f32> = self.std.iter().map(|s| 1.0 / (s * root)).collect();
        Ok((
            Tensor::from_slice(&self.mean, self.mean.len(), device)?,
            Tensor::from_slice(&inv, inv.len(), device)?,
        ))
    }
}

/// The standardisation of the audio and visual streams (none for a stream without).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InputStats {
    pub visual: Option<FeatureStats>,
    pub audio: Option<FeatureStats>,
}

/// The most positions a stream or a decoder may have.
pub const MAX_POSITIONS: usize = 2048;

/// The clauses and steps `clause_positions` tells apart; later ones share the last index.
pub const MAX_CLAUSES: usize = 32;

/// A stream of a batch: `(B, T, d)` and the real length of each row.
#[derive(Clone)]
pub struct Stream {
    pub x: Tensor,
    pub lens: Vec<usize>,
}

impl Stream {
    /// The additive key mask `(B, 1, 1, T)`, or none when no row is padded.
    fn mask(&self) -> Result<Option<Tensor>> {
        let t = self.x.dim(1)?;
        if self.lens.iter().all(|&n| n == t) {
            return Ok(None);
        }
        super::layers::padding_mask(&self.lens, t, self.x.device()).map(Some)
    }

    /// Rows `index` of the batch.
    pub fn select(&self, index: &[usize]) -> Result<Self> {
        let ids = Tensor::from_vec(
            index.iter().map(|&i| i as u32).collect::<Vec<_>>(),
            index.len(),
            self.x.device(),
        )?;
        Ok(Self {
            x: self.x.index_select(&ids, 0)?,
            lens: index.iter().map(|&i| self.lens[i]).collect(),
        })
    }
}

/// The subtitle input: precomputed vectors, or word ids for the learned table.
#[derive(Clone)]
pub enum TextInput {
    Vectors(Stream),
    Tokens {
        ids: Tensor,
        lens: Vec<usize>,
        /// With `text_lexicon`: per word the verb and noun tokens it names, each `(B, L)`,
        /// with `(B, L, 1)` masks that are 0 where a word names none.
        lexicon: Option<LexiconInput>,
        /// With `clause_positions`: per word its clause index `(B, L)`.
        clauses: Option<Tensor>,
        /// With `text_states`: per word the pretrained encoder's state `(B, L, D)`.
        states: Option<Tensor>,
    },
}

/// The class tokens subtitle words name (see `TokenLexicon`).
#[derive(Clone)]
pub struct LexiconInput {
    pub verbs: Tensor,
    pub nouns: Tensor,
    pub verb_mask: Tensor,
    pub noun_mask: Tensor,
}

/// The inputs of a batch; any stream may be absent.
#[derive(Clone, Default)]
pub struct Inputs {
    pub visual: Option<Stream>,
    pub audio: Option<Stream>,
    pub text: Option<TextInput>,
}

/// An encoded memory and its key mask.
#[derive(Clone)]
pub struct Memory {
    pub x: Tensor,
    pub mask: Option<Tensor>,
    lens: Vec<usize>,
    /// The text memory of a `copy_lexicon` model: the classes each word names.
    copy: Option<CopyTable>,
}

/// What the copy head may copy from the subtitle words: per word the distribution over
/// action tokens of the classes it names `(B, S, V)` (one class: 1; a verb and a noun: half
/// each), and an additive mask `(B, 1, S)`, 0 at words that name a class and -1e9 elsewhere.
#[derive(Clone)]
struct CopyTable {
    classes: Tensor,
    mask: Tensor,
}

impl CopyTable {
    fn new(l: &LexiconInput, v: usize) -> Result<Self> {
        let one_hot = |ids: &Tensor| {
            candle_nn::encoding::one_hot(ids.clone(), v, 1f32, 0f32)?.to_device(ids.device())
        };
        let named = (one_hot(&l.verbs)?.broadcast_mul(&l.verb_mask)?
            + one_hot(&l.nouns)?.broadcast_mul(&l.noun_mask)?)?;
        let count = (&l.verb_mask + &l.noun_mask)?;
        let classes = named.broadcast_div(&count.clamp(1.0, f64::MAX)?)?;
        let mask = ((count.squeeze(2)?.clamp(0.0, 1.0)? - 1.0)? * 1e9)?.unsqueeze(1)?;
        Ok(Self { classes, mask })
    }

    fn select(&self, index: &Tensor) -> Result<Self> {
        Ok(Self {
            classes: self.classes.index_select(index, 0)?,
            mask: self.mask.index_select(index, 0)?,
        })
    }
}

impl Memory {
    /// The same memory cut off from the graph (no gradient flows back through it).
    pub fn detached(&self) -> Self {
        Self {
            x: self.x.detach(),
            ..self.clone()
        }
    }

    fn select(&self, index: &[usize]) -> Result<Self> {
        let s = Stream {
            x: self.x.clone(),
            lens: self.lens.clone(),
        }
        .select(index)?;
        let mask = s.mask()?;
        let copy = match &self.copy {
            Some(table) => {
                let ids = Tensor::from_vec(
                    index.iter().map(|&i| i as u32).collect::<Vec<_>>(),
                    index.len(),
                    self.x.device(),
                )?;
                Some(table.select(&ids)?)
            }
            None => None,
        };
        Ok(Self {
            x: s.x,
            mask,
            lens: s.lens,
            copy,
        })
    }

    /// Repeats batch row 0 `k` times (beam search).
    fn repeat(&self, k: usize) -> Result<Self> {
        self.select(&vec![0; k])
    }
}

/// The encoded streams: audio (attended to video), video (attended to audio), text.
#[derive(Clone, Default)]
pub struct Memories {
    pub audio: Option<Memory>,
    pub visual: Option<Memory>,
    pub text: Option<Memory>,
}

impl Memories {
    pub fn select(&self, index: &[usize]) -> Result<Self> {
        let f = |m: &Option<Memory>| m.as_ref().map(|m| m.select(index)).transpose();
        Ok(Self {
            audio: f(&self.audio)?,
            visual: f(&self.visual)?,
            text: f(&self.text)?,
        })
    }

    /// Every memory detached from the graph.
    pub fn detached(&self) -> Self {
        let f = |m: &Option<Memory>| m.as_ref().map(Memory::detached);
        Self {
            audio: f(&self.audio),
            visual: f(&self.visual),
            text: f(&self.text),
        }
    }

    pub fn repeat(&self, k: usize) -> Result<Self> {
        let f = |m: &Option<Memory>| m.as_ref().map(|m| m.repeat(k)).transpose();
        Ok(Self {
            audio: f(&self.audio)?,
            visual: f(&self.visual)?,
            text: f(&self.text)?,
        })
    }

    fn all(&self) -> [Option<&Memory>; 3] {
        [
            self.audio.as_ref(),
            self.visual.as_ref(),
            self.text.as_ref(),
        ]
    }
}

/// `x + dropout(sublayer(LN(x)))` with its own layer norm.
#[derive(Clone)]
struct Residual {
    norm: LayerNorm,
}

impl Residual {
    fn new(p: &ParamStore, name: &str, d: usize) -> Result<Self> {
        Ok(Self {
            norm: LayerNorm::new(p, name, d)?,
        })
    }
}

#[derive(Clone)]
struct EncoderLayer {
    self_a: Mha,
    self_v: Mha,
    cross_a: Mha,
    cross_v: Mha,
    ff_a: FeedForward,
    ff_v: FeedForward,
    norms: [Residual; 6],
}

impl EncoderLayer {
    fn new(p: &ParamStore, name: &str, c: &ModelConfig) -> Result<Self> {
        let d = c.d_av;
        let n = |s: &str| Residual::new(p, &format!("{name}.{s}"), d);
        Ok(Self {
            self_a: Mha::new(p, &format!("{name}.self_a"), d, d, c.d_att, c.heads)?,
            self_v: Mha::new(p, &format!("{name}.self_v"), d, d, c.d_att, c.heads)?,
            cross_a: Mha::new(p, &format!("{name}.cross_a"), d, d, c.d_att, c.heads)?,
            cross_v: Mha::new(p, &format!("{name}.cross_v"), d, d, c.d_att, c.heads)?,
            ff_a: FeedForward::new(p, &format!("{name}.ff_a"), d, c.d_ff_av)?,
            ff_v: FeedForward::new(p, &format!("{name}.ff_v"), d, c.d_ff_av)?,
            norms: [
                n("ln_self_a")?,
                n("ln_self_v")?,
                n("ln_cross_a")?,
                n("ln_cross_v")?,
                n("ln_ff_a")?,
                n("ln_ff_v")?,
            ],
        })
    }

    fn forward(
        &self,
        a: Option<(&Tensor, Option<&Tensor>)>,
        v: Option<(&Tensor, Option<&Tensor>)>,
        ctx: &Ctx,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let self_att =
            |x: &Tensor, mask: Option<&Tensor>, mha: &Mha, r: &Residual| -> Result<Tensor> {
                let h = r.norm.forward(x, ctx)?;
                x + ctx.dropout(&mha.forward(&h, &h, mask, ctx)?)?
            };
        let a1 = a
            .map(|(x, m)| self_att(x, m, &self.self_a, &self.norms[0]))
            .transpose()?;
        let v1 = v
            .map(|(x, m)| self_att(x, m, &self.self_v, &self.norms[1]))
            .transpose()?;
        let (am, vm) = (a.and_then(|a| a.1), v.and_then(|v| v.1));
        // Each stream queries the other's post-self-attention (un-normalised) values.
        let (av, va) = match (&a1, &v1) {
            (Some(a1), Some(v1)) => {
                let av = (a1
                    + ctx.dropout(&self.cross_a.forward(
                        &self.norms[2].norm.forward(a1, ctx)?,
                        v1,
                        vm,
                        ctx,
                    )?)?)?;
                let va = (v1
                    + ctx.dropout(&self.cross_v.forward(
                        &self.norms[3].norm.forward(v1, ctx)?,
                        a1,
                        am,
                        ctx,
                    )?)?)?;
                (Some(av), Some(va))
            }
            _ => (a1, v1),
        };
        let ff = |x: Tensor, f: &FeedForward, r: &Residual| -> Result<Tensor> {
            let h = r.norm.forward(&x, ctx)?;
            &x + ctx.dropout(&f.forward(&h, ctx)?)?
        };
        Ok((
            av.map(|x| ff(x, &self.ff_a, &self.norms[4])).transpose()?,
            va.map(|x| ff(x, &self.ff_v, &self.norms[5])).transpose()?,
        ))
    }
}

#[derive(Clone)]
struct TextLayer {
    att: Mha,
    ff: FeedForward,
    ln_att: LayerNorm,
    ln_ff: LayerNorm,
}

impl TextLayer {
    fn new(p: &ParamStore, name: &str, c: &ModelConfig) -> Result<Self> {
        Ok(Self {
            att: Mha::new(p, &format!("{name}.self"), c.d_t, c.d_t, c.d_t, c.heads)?,
            ff: FeedForward::new(p, &format!("{name}.ff"), c.d_t, c.d_ff_t)?,
            ln_att: LayerNorm::new(p, &format!("{name}.ln_self"), c.d_t)?,
            ln_ff: LayerNorm::new(p, &format!("{name}.ln_ff"), c.d_t)?,
        })
    }

    fn forward(&self, x: &Tensor, mask: Option<&Tensor>, ctx: &Ctx) -> Result<Tensor> {
        let h = self.ln_att.forward(x, ctx)?;
        let x = (x + ctx.dropout(&self.att.forward(&h, &h, mask, ctx)?)?)?;
        let h = self.ln_ff.forward(&x, ctx)?;
        &x + ctx.dropout(&self.ff.forward(&h, ctx)?)?
    }
}

/// Per-layer decoding state: the self-attention cache and the memories' keys and values.
#[derive(Clone, Default)]
pub struct DecoderCache {
    self_kv: Vec<KvCache>,
    memory_kv: Vec<[Option<(Tensor, Tensor)>; 3]>,
    pub position: usize,
    /// With `clause_positions`: per batch row the step being written (the `<sep>`s fed).
    steps: Vec<u32>,
}

#[derive(Clone)]
struct DecoderLayer {
    self_att: Mha,
    ln_self: LayerNorm,
    cross: [Mha; 3],
    ln_cross: [LayerNorm; 3],
    bridge: Linear,
    ln_bridge: LayerNorm,
    ff: FeedForward,
    ln_ff: LayerNorm,
}

impl DecoderLayer {
    fn new(p: &ParamStore, name: &str, c: &ModelConfig) -> Result<Self> {
        let widths = [c.d_av, c.d_av, c.d_t];
        let parts = ["a", "v", "t"];
        let m = |i: usize| {
            Mha::new(
                p,
                &format!("{name}.cross_{}", parts[i]),
                c.d_c,
                widths[i],
                c.d_att,
                c.heads,
            )
        };
        let cross = [m(0)?, m(1)?, m(2)?];
        let n = |i: usize| LayerNorm::new(p, &format!("{name}.ln_cross_{}", parts[i]), c.d_c);
        let ln_cross = [n(0)?, n(1)?, n(2)?];
        Ok(Self {
            self_att: Mha::new(p, &format!("{name}.self"), c.d_c, c.d_c, c.d_att, c.heads)?,
            ln_self: LayerNorm::new(p, &format!("{name}.ln_self"), c.d_c)?,
            cross,
            ln_cross,
            bridge: Linear::new(p, &format!("{name}.bridge"), 3 * c.d_c, c.d_c)?,
            ln_bridge: LayerNorm::new(p, &format!("{name}.ln_bridge"), 3 * c.d_c)?,
            ff: FeedForward::new(p, &format!("{name}.ff"), c.d_c, c.d_ff_c)?,
            ln_ff: LayerNorm::new(p, &format!("{name}.ln_ff"), c.d_c)?,
        })
    }

    fn after_self(
        &self,
        c: Tensor,
        memories: &Memories,
        memory_kv: Option<&[Option<(Tensor, Tensor)>; 3]>,
        ctx: &Ctx,
    ) -> Result<Tensor> {
        let mut branches = Vec::with_capacity(3);
        for (i, m) in memories.all().iter().enumerate() {
            branches.push(match m {
                Some(m) => {
                    let q = self.ln_cross[i].forward(&c, ctx)?;
                    let att = match memory_kv.and_then(|kv| kv[i].as_ref()) {
                        Some((k, v)) => self.cross[i].attend(&q, k, v, m.mask.as_ref(), ctx)?,
                        None => self.cross[i].forward(&q, &m.x, m.mask.as_ref(), ctx)?,
                    };
                    (&c + ctx.dropout(&att)?)?
                }
                // A missing stream contributes the query itself.
                None => c.clone(),
            });
        }
        let joined = Tensor::cat(&branches, D::Minus1)?;
        let c = ctx
            .dropout(
                &self
                    .bridge
                    .forward(&self.ln_bridge.forward(&joined, ctx)?)?,
            )?
            .relu()?;
        let h = self.ln_ff.forward(&c, ctx)?;
        &c + ctx.dropout(&self.ff.forward(&h, ctx)?)?
    }

    fn forward(&self, c: &Tensor, mask: &Tensor, memories: &Memories, ctx: &Ctx) -> Result<Tensor> {
        let h = self.ln_self.forward(c, ctx)?;
        let c = (c + ctx.dropout(&self.self_att.forward(&h, &h, Some(mask), ctx)?)?)?;
        self.after_self(c, memories, None, ctx)
    }

    fn step(
        &self,
        c: &Tensor,
        cache: &mut KvCache,
        memories: &Memories,
        memory_kv: &[Option<(Tensor, Tensor)>; 3],
        ctx: &Ctx,
    ) -> Result<Tensor> {
        let h = self.ln_self.forward(c, ctx)?;
        let c = (c + ctx.dropout(&self.self_att.forward_cached(&h, cache, ctx)?)?)?;
        self.after_self(c, memories, Some(memory_kv), ctx)
    }
}

/// The pointer-generator head of `copy_lexicon` (See et al. 2017, over the classes the
/// subtitle words name): `p = g p_gen + (1 - g) sum_i a_i classes_i`, renormalised, where `a`
/// attends from the decoder state to the words that name a class and `g = sigmoid(w x + b)`.
#[derive(Clone)]
struct CopyHead {
    query: Linear,
    key: Linear,
    gate: Linear,
    d: usize,
}

impl CopyHead {
    fn new(p: &ParamStore, name: &str, c: &ModelConfig) -> Result<Self> {
        Ok(Self {
            query: Linear::new(p, &format!("{name}.query"), c.d_c, c.d_c)?,
            key: Linear::new(p, &format!("{name}.key"), c.d_t, c.d_c)?,
            gate: Linear::new(p, &format!("{name}.gate"), c.d_c, 1)?,
            d: c.d_c,
        })
    }

    /// Log-probabilities `(B, L, V)` from the decoder states `x` `(B, L, d)`, the generator's
    /// `logits` `(B, L, V)` and the copy table.
    fn log_probs(
        &self,
        x: &Tensor,
        logits: &Tensor,
        table: &CopyTable,
        text: &Tensor,
    ) -> Result<Tensor> {
        let q = self.query.forward(x)?;
        let k = self.key.forward(text)?;
        let scores = (q.matmul(&k.transpose(1, 2)?.contiguous()?)? / (self.d as f64).sqrt())?
            .broadcast_add(&table.mask)?;
        let att = super::kernels::softmax(&scores)?;
        let p_copy = att.matmul(&table.classes)?;
        // Attention on words that name no class (a clip without any) copies nothing.
        let copied = p_copy.sum_keepdim(D::Minus1)?;
        // In log space, so that a gate near 0 or 1 and a clip with nothing to copy stay exact:
        // log p = log(g p_gen + (1 - g) p_copy) - log(g + (1 - g) copied).
        let z = self.gate.forward(x)?;
        let log_g = softplus(&z.neg()?)?.neg()?;
        let log_rest = softplus(&z)?.neg()?;
        let log_gen = super::kernels::log_softmax(logits)?;
        let log_copy = p_copy.clamp(1e-30, 1.0)?.log()?;
        let log_copied = copied.clamp(1e-30, 1.0)?.log()?;
        let num = log_add(
            &log_gen.broadcast_add(&log_g)?,
            &log_copy.broadcast_add(&log_rest)?,
        )?;
        let den = log_add(&log_g, &(log_rest + log_copied)?)?;
        num.broadcast_sub(&den)
    }
}

/// `log(1 + exp(x))`, stable for large `|x|`.
fn softplus(x: &Tensor) -> Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

/// `log(exp(a) + exp(b))`, stable (one of them finite).
fn log_add(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    let m = a.maximum(b)?;
    m.clone() + ((a - &m)?.exp()? + (b - &m)?.exp()?)?.log()?
}

/// A decoder: token embedding, layers, generator (and the copy head of `copy_lexicon`).
#[derive(Clone)]
pub struct Decoder {
    embed: Embedding,
    layers: Vec<DecoderLayer>,
    generator: Linear,
    copy: Option<CopyHead>,
    /// The clause table of `clause_positions` (the action decoder's), indexed by step.
    clauses: Option<Embedding>,
    d: usize,
    pe: Tensor,
}

/// Per position of `(B, L)` ids the index of the step it belongs to: the `<sep>`s up to and
/// including it, capped at the last clause.
fn step_indices(ids: &Tensor) -> Result<Tensor> {
    let rows: Vec<Vec<u32>> = ids.to_vec2()?;
    let (b, l) = ids.dims2()?;
    let mut out = Vec::with_capacity(b * l);
    for row in rows {
        let mut step = 0u32;
        for t in row {
            step = step_after(step, t);
            out.push(step);
        }
    }
    Tensor::from_vec(out, (b, l), ids.device())
}

/// The step index once `token` is fed at step `step`: one more after a `<sep>`, capped.
fn step_after(step: u32, token: u32) -> u32 {
    if token == SEP {
        (step + 1).min(MAX_CLAUSES as u32 - 1)
    } else {
        step
    }
}

impl Decoder {
    fn new(p: &ParamStore, name: &str, c: &ModelConfig, vocab: usize) -> Result<Self> {
        Ok(Self {
            embed: Embedding::new(p, &format!("{name}.embed"), vocab, c.d_c)?,
            layers: (0..c.layers)
                .map(|i| DecoderLayer::new(p, &format!("{name}.layer{i}"), c))
                .collect::<Result<_>>()?,
            generator: Linear::new(p, &format!("{name}.generator"), c.d_c, vocab)?,
            copy: None,
            clauses: None,
            d: c.d_c,
            pe: positional(MAX_POSITIONS, c.d_c, p.device())?,
        })
    }

    /// Token embeddings at positions `start..`, with their steps' clause embeddings
    /// (`steps` `(B, L)`) when the decoder has the clause table.
    fn embed_at(&self, ids: &Tensor, start: usize, steps: &Tensor, ctx: &Ctx) -> Result<Tensor> {
        let l = ids.dim(1)?;
        let mut x = self.embed.forward(ids)?;
        if let Some(clauses) = &self.clauses {
            x = (x + clauses.forward(steps)?)?;
        }
        let x = (x * (self.d as f64).sqrt())?;
        ctx.dropout(&x.broadcast_add(&self.pe.narrow(0, start, l)?)?)
    }

    /// Teacher-forced log-probabilities `(B, L, V)` of the inputs `ids` `(B, L)`.
    pub fn forward(
        &self,
        ids: &Tensor,
        rows: &[Vec<u32>],
        memories: &Memories,
        ctx: &Ctx,
    ) -> Result<Tensor> {
        let l = ids.dim(1)?;
        let mask = causal_mask(rows, l, PAD, ids.device())?;
        let mut x = self.embed_at(ids, 0, &step_indices(ids)?, ctx)?;
        for layer in &self.layers {
            x = layer.forward(&x, &mask, memories, ctx)?;
        }
        let logits = self.generator.forward(&x)?;
        match self.copying(memories) {
            Some((head, table, text)) => head.log_probs(&x, &logits, table, text),
            None => super::kernels::log_softmax(&logits),
        }
    }

    /// The copy head and what it copies from, when the decoder has one and the subtitles
    /// are present.
    fn copying<'a>(
        &'a self,
        memories: &'a Memories,
    ) -> Option<(&'a CopyHead, &'a CopyTable, &'a Tensor)> {
        let head = self.copy.as_ref()?;
        let text = memories.text.as_ref()?;
        Some((head, text.copy.as_ref()?, &text.x))
    }

    /// A fresh decoding state with the memories' keys and values computed once.
    pub fn start(&self, memories: &Memories) -> Result<DecoderCache> {
        let mut memory_kv = Vec::with_capacity(self.layers.len());
        for layer in &self.layers {
            let mut kv: [Option<(Tensor, Tensor)>; 3] = [None, None, None];
            for (i, m) in memories.all().iter().enumerate() {
                if let Some(m) = m {
                    kv[i] = Some(layer.cross[i].keys_values(&m.x)?);
                }
            }
            memory_kv.push(kv);
        }
        Ok(DecoderCache {
            self_kv: vec![KvCache::default(); self.layers.len()],
            memory_kv,
            position: 0,
            steps: Vec::new(),
        })
    }

    /// Log-probabilities `(B, V)` of the next token after `ids` `(B, 1)`.
    pub fn step(
        &self,
        ids: &Tensor,
        cache: &mut DecoderCache,
        memories: &Memories,
        ctx: &Ctx,
    ) -> Result<Tensor> {
        let scores = self.step_logits(ids, cache, memories, ctx)?;
        if self.copying(memories).is_some() {
            return Ok(scores);
        }
        super::kernels::log_softmax(&scores)
    }

    /// Scores `(B, V)` of the next token whose argmax is the most likely token: the
    /// generator's logits (greedy decoding needs no softmax), or the log-probabilities
    /// with the copy head.
    pub fn step_logits(
        &self,
        ids: &Tensor,
        cache: &mut DecoderCache,
        memories: &Memories,
        ctx: &Ctx,
    ) -> Result<Tensor> {
        let fed: Vec<u32> = ids.flatten_all()?.to_vec1()?;
        cache.steps.resize(fed.len(), 0);
        for (step, &t) in cache.steps.iter_mut().zip(&fed) {
            *step = step_after(*step, t);
        }
        let steps = Tensor::from_vec(cache.steps.clone(), (fed.len(), 1), ids.device())?;
        let mut x = self.embed_at(ids, cache.position, &steps, ctx)?;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.step(
                &x,
                &mut cache.self_kv[i],
                memories,
                &cache.memory_kv[i],
                ctx,
            )?;
        }
        cache.position += 1;
        let logits = self.generator.forward(&x)?;
        let scores = match self.copying(memories) {
            Some((head, table, text)) => head.log_probs(&x, &logits, table, text)?,
            None => logits,
        };
        scores.i((.., 0, ..))?.contiguous()
    }

    /// Reorders a beam's caches to the rows `index`.
    pub fn reorder(cache: &mut DecoderCache, index: &Tensor) -> Result<()> {
        if !cache.steps.is_empty() {
            let index: Vec<u32> = index.to_vec1()?;
            cache.steps = index.iter().map(|&i| cache.steps[i as usize]).collect();
        }
        for kv in &mut cache.self_kv {
            if let (Some(k), Some(v)) = (&kv.k, &kv.v) {
                kv.k = Some(k.index_select(index, 0)?);
                kv.v = Some(v.index_select(index, 0)?);
            }
        }
        Ok(())
    }
}

/// The semantic classifier S: does this action sequence go with this caption?
#[derive(Clone)]
pub struct Classifier {
    pub act: Embedding,
    cap: Embedding,
    fc1: Linear,
    fc2: Linear,
}

impl Classifier {
    fn new(p: &ParamStore, c: &ModelConfig) -> Result<Self> {
        Ok(Self {
            act: Embedding::new(p, "S.act", c.v_act, c.d_s)?,
            cap: Embedding::new(p, "S.cap", c.v_cap, c.d_s)?,
            fc1: Linear::new(p, "S.fc1", 2 * c.d_s, c.h_s)?,
            fc2: Linear::new(p, "S.fc2", c.h_s, 1)?,
        })
    }

    fn pooled(embedded: &Tensor, ids: &Tensor) -> Result<Tensor> {
        let keep = ids.ne(PAD)?.to_dtype(embedded.dtype())?;
        let n = keep.sum_keepdim(1)?.clamp(1.0, f64::MAX)?;
        embedded
            .broadcast_mul(&keep.unsqueeze(2)?)?
            .sum(1)?
            .broadcast_div(&n)
    }

    fn score(&self, act: Tensor, caption: &Tensor) -> Result<Tensor> {
        let cap = Self::pooled(&self.cap.forward(caption)?, caption)?;
        let x = Tensor::cat(&[act, cap], 1)?;
        self.fc2.forward(&self.fc1.forward(&x)?.relu()?)?.squeeze(1)
    }

    /// Logits `(B)` for action ids `(B, L)` and caption ids `(B, L')`.
    pub fn logits(&self, actions: &Tensor, caption: &Tensor) -> Result<Tensor> {
        let act = Self::pooled(&self.act.forward(actions)?, actions)?;
        self.score(act, caption)
    }

    /// Logits for soft one-hot actions `(B, L, V)`, averaged over all L positions.
    pub fn logits_soft(&self, y: &Tensor, caption: &Tensor) -> Result<Tensor> {
        let act = self.act.soft(y)?.mean(1)?;
        self.score(act, caption)
    }
}

/// How the subtitle stream enters.
#[derive(Clone)]
enum TextEmbed {
    Vectors(Option<Linear>),
    /// The word table, and the class table of `text_lexicon`.
    Table(Embedding, Option<Embedding>),
}

/// The whole model.
#[derive(Clone)]
pub struct Network {
    pub config: ModelConfig,
    visual_embed: Option<Linear>,
    audio_embed: Option<Linear>,
    text_embed: TextEmbed,
    encoder: Vec<EncoderLayer>,
    text_encoder: Vec<TextLayer>,
    pub actions: Decoder,
    pub captions: Decoder,
    pub classifier: Classifier,
    pe_av: Tensor,
    pe_t: Tensor,
    /// The clause table of `clause_positions` (subtitle clauses and action steps).
    clause_embed: Option<Embedding>,
    /// `memory_norm`: the layer norms of the audio and visual encoder outputs.
    memory_norms: Option<[LayerNorm; 2]>,
    /// `text_states`: the projection of the pretrained encoder's word states, and its gate
    /// (one scalar, starting at 0: the states enter as the model learns to use them).
    states_embed: Option<(Linear, Tensor)>,
    /// `(mean, 1/std)` of the visual and audio streams.
    visual_stats: Option<(Tensor, Tensor)>,
    audio_stats: Option<(Tensor, Tensor)>,
}

fn projection(p: &ParamStore, name: &str, d_in: usize, d: usize) -> Result<Option<Linear>> {
    (d_in != d)
        .then(|| Linear::new(p, name, d_in, d))
        .transpose()
}

impl Network {
    /// Builds the network, creating its parameters in `params` in a fixed order.
    pub fn new(config: &ModelConfig, params: &ParamStore) -> Result<Self> {
        let c = config;
        let dev = params.device();
        let text_embed = match c.text_in {
            Some(d_in) => TextEmbed::Vectors(projection(params, "T.embed", d_in, c.d_t)?),
            None => TextEmbed::Table(Embedding::new(params, "T.table", c.v_txt, c.d_t)?, None),
        };
        // Parameters are drawn in this order; keep it, so that a seed keeps its model.
        let visual_embed = projection(params, "E.embed_v", c.visual_in, c.d_av)?;
        let audio_embed = projection(params, "E.embed_a", c.audio_in, c.d_av)?;
        let encoder = (0..c.layers)
            .map(|i| EncoderLayer::new(params, &format!("E.layer{i}"), c))
            .collect::<Result<_>>()?;
        let text_encoder = (0..c.layers)
            .map(|i| TextLayer::new(params, &format!("T.layer{i}"), c))
            .collect::<Result<_>>()?;
        let actions = Decoder::new(params, "Dact", c, c.v_act)?;
        // The classes a word names are embedded with the action generator's own rows, so a
        // decoder state that matches a class in the memory scores that class (a copy path
        // that also serves classes seen rarely in training).
        let text_embed = match text_embed {
            TextEmbed::Table(words, _) if c.text_lexicon => TextEmbed::Table(
                words,
                Some(Embedding::tied(actions.generator.weight().clone())),
            ),
            other => other,
        };
        let captions = Decoder::new(params, "Dcap", c, c.v_cap)?;
        let classifier = Classifier::new(params, c)?;
        // Created last, so the parameters before them keep their seeded values.
        let memory_norms = c
            .memory_norm
            .then(|| {
                Ok::<_, candle_core::Error>([
                    LayerNorm::new(params, "E.ln_out_a", c.d_av)?,
                    LayerNorm::new(params, "E.ln_out_v", c.d_av)?,
                ])
            })
            .transpose()?;
        let mut actions = actions;
        if c.copy_lexicon {
            actions.copy = Some(CopyHead::new(params, "Dact.copy", c)?);
        }
        let clause_embed = c
            .clause_positions
            .then(|| Embedding::new(params, "T.clause", MAX_CLAUSES, c.d_t))
            .transpose()?;
        actions.clauses = clause_embed.clone();
        let states_embed = match (c.text_states, c.text_in) {
            (Some(d), None) => Some((
                Linear::new(params, "T.states", d, c.d_t)?,
                params.get("T.states.gate", &[1], Init::Const(0.0))?,
            )),
            (Some(_), Some(_)) => {
                return Err(candle_core::Error::Msg(
                    "text_states needs the learned word table (text_in null)".into(),
                ));
            }
            (None, _) => None,
        };
        Ok(Self {
            states_embed,
            config: c.clone(),
            visual_embed,
            audio_embed,
            text_embed,
            encoder,
            text_encoder,
            actions,
            captions,
            classifier,
            memory_norms,
            pe_av: positional(MAX_POSITIONS, c.d_av, dev)?,
            pe_t: positional(MAX_POSITIONS, c.d_t, dev)?,
            clause_embed,
            visual_stats: None,
            audio_stats: None,
        })
    }

    /// Standardises the audio and visual streams with these statistics from now on.
    pub fn set_input_stats(&mut self, stats: &InputStats) -> Result<()> {
        let c = &self.config;
        let dev = self.pe_av.device().clone();
        let fit = |s: &Option<FeatureStats>, width: usize, what: &str| {
            s.as_ref()
                .map(|s| {
                    if s.mean.len() != width || s.std.len() != width {
                        return Err(candle_core::Error::Msg(format!(
                            "the {what} statistics have {} dimensions, the stream has {width}",
                            s.mean.len()
                        )));
                    }
                    s.tensors(&dev)
                })
                .transpose()
        };
        self.visual_stats = fit(&stats.visual, c.visual_in, "visual")?;
        self.audio_stats = fit(&stats.audio, c.audio_in, "audio")?;
        Ok(())
    }

    fn embed_stream(
        &self,
        s: &Stream,
        proj: Option<&Linear>,
        d: usize,
        pe: &Tensor,
        ctx: &Ctx,
    ) -> Result<Tensor> {
        let x = match proj {
            Some(l) => (l.forward(&s.x)? * (d as f64).sqrt())?.relu()?,
            None => s.x.clone(),
        };
        let t = x.dim(1)?;
        ctx.dropout(&x.broadcast_add(&pe.narrow(0, 0, t)?)?)
    }

    /// Encodes the streams that are present.
    pub fn encode(&self, inputs: &Inputs, ctx: &Ctx) -> Result<Memories> {
        let c = &self.config;
        let embed =
            |s: &Option<Stream>, proj: Option<&Linear>, stats: &Option<(Tensor, Tensor)>| {
                s.as_ref()
                    .map(|s| {
                        let standard;
                        let s = match stats {
                            Some((mean, inv_std)) => {
                                standard = Stream {
                                    x: s.x.broadcast_sub(mean)?.broadcast_mul(inv_std)?,
                                    lens: s.lens.clone(),
                                };
                                &standard
                            }
                            None => s,
                        };
                        let x = self.embed_stream(s, proj, c.d_av, &self.pe_av, ctx)?;
                        Ok::<_, candle_core::Error>((x, s.mask()?, s.lens.clone()))
                    })
                    .transpose()
            };
        let mut a = embed(&inputs.audio, self.audio_embed.as_ref(), &self.audio_stats)?;
        let mut v = embed(
            &inputs.visual,
            self.visual_embed.as_ref(),
            &self.visual_stats,
        )?;
        for layer in &self.encoder {
            let (na, nv) = layer.forward(
                a.as_ref().map(|(x, m, _)| (x, m.as_ref())),
                v.as_ref().map(|(x, m, _)| (x, m.as_ref())),
                ctx,
            )?;
            if let (Some(slot), Some(x)) = (a.as_mut(), na) {
                slot.0 = x;
            }
            if let (Some(slot), Some(x)) = (v.as_mut(), nv) {
                slot.0 = x;
            }
        }
        let text = match &inputs.text {
            Some(input) => {
                let (x, lens) = match (input, &self.text_embed) {
                    (TextInput::Vectors(s), TextEmbed::Vectors(proj)) => (
                        self.embed_stream(s, proj.as_ref(), c.d_t, &self.pe_t, ctx)?,
                        s.lens.clone(),
                    ),
                    (
                        TextInput::Tokens {
                            ids,
                            lens,
                            lexicon,
                            clauses,
                            states,
                        },
                        TextEmbed::Table(table, classes),
                    ) => {
                        let mut x = table.forward(ids)?;
                        match (&self.states_embed, states) {
                            (Some((proj, gate)), Some(states)) => {
                                x = (x + proj.forward(states)?.broadcast_mul(gate)?)?
                            }
                            (Some(_), None) => {
                                return Err(candle_core::Error::Msg(
                                    "the model reads the text encoder's word states, and the input has none".into(),
                                ));
                            }
                            (None, _) => {}
                        }
                        match (classes, lexicon) {
                            (Some(classes), Some(l)) => {
                                let verbs =
                                    classes.forward(&l.verbs)?.broadcast_mul(&l.verb_mask)?;
                                let nouns =
                                    classes.forward(&l.nouns)?.broadcast_mul(&l.noun_mask)?;
                                x = ((x + verbs)? + nouns)?;
                            }
                            (Some(_), None) => {
                                return Err(candle_core::Error::Msg(
                                    "the model reads subtitle words through the step vocabulary's instance lists, and none was attached".into(),
                                ));
                            }
                            (None, _) => {}
                        }
                        match (&self.clause_embed, clauses) {
                            (Some(table), Some(clauses)) => x = (x + table.forward(clauses)?)?,
                            (Some(_), None) => {
                                return Err(candle_core::Error::Msg(
                                    "the model reads the subtitles' clause positions, and the input has none".into(),
                                ));
                            }
                            (None, _) => {}
                        }
                        let x = (x * (c.d_t as f64).sqrt())?;
                        let t = x.dim(1)?;
                        (
                            ctx.dropout(&x.broadcast_add(&self.pe_t.narrow(0, 0, t)?)?)?,
                            lens.clone(),
                        )
                    }
                    _ => {
                        return Err(candle_core::Error::Msg(
                            "the subtitle input does not match the model's text stream (vectors vs learned table)".into(),
                        ));
                    }
                };
                let copy = match input {
                    TextInput::Tokens {
                        lexicon: Some(l), ..
                    } if c.copy_lexicon => Some(CopyTable::new(l, c.v_act)?),
                    _ => None,
                };
                let s = Stream { x, lens };
                let mask = s.mask()?;
                let mut x = s.x;
                for layer in &self.text_encoder {
                    x = layer.forward(&x, mask.as_ref(), ctx)?;
                }
                Some(Memory {
                    x,
                    mask,
                    lens: s.lens,
                    copy,
                })
            }
            None => None,
        };
        let memory = |s: Option<(Tensor, Option<Tensor>, Vec<usize>)>, norm: Option<&LayerNorm>| {
            s.map(|(x, mask, lens)| {
                let x = match norm {
                    Some(n) => n.forward(&x, ctx)?,
                    None => x,
                };
                Ok::<_, candle_core::Error>(Memory {
                    x,
                    mask,
                    lens,
                    copy: None,
                })
            })
            .transpose()
        };
        let norms = self.memory_norms.as_ref();
        Ok(Memories {
            audio: memory(a, norms.map(|n| &n[0]))?,
            visual: memory(v, norms.map(|n| &n[1]))?,
            text,
        })
    }
}

/// The device a model runs on.
pub fn device(name: &str) -> std::result::Result<Device, String> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" => {
            #[cfg(feature = "cuda")]
            {
                Device::new_cuda(0).map_err(|e| format!("cannot open CUDA device 0: {e}"))
            }
            #[cfg(not(feature = "cuda"))]
            {
                Err(
                    "this build of sous has no CUDA support: build it with `--features cuda`"
                        .into(),
                )
            }
        }
        other => Err(format!("unknown device '{other}': use cpu or cuda")),
    }
}
