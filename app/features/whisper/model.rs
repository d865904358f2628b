//! Whisper's encoder and decoder (OpenAI's `model.py`), with the decoder's caches: the
//! self-attention keys and values grow by one token per step, and the cross-attention keys
//! and values are computed once per 30 s window.
//!
//! The weights come from either layout (see [`super::weights`]) in one form: fused q/k/v
//! projections (the key has no bias in Whisper; a zero bias stands in), f32.

use candle_core::{D, DType, Device, Tensor};

/// The sizes of a Whisper model, read off its weights.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dims {
    pub n_mels: usize,
    pub n_audio_ctx: usize,
    pub n_audio_state: usize,
    pub n_audio_head: usize,
    pub n_audio_layer: usize,
    pub n_vocab: usize,
    pub n_text_ctx: usize,
    pub n_text_state: usize,
    pub n_text_head: usize,
    pub n_text_layer: usize,
}

pub struct Linear {
    /// `(out, in)`.
    pub w: Tensor,
    pub b: Option<Tensor>,
}

impl Linear {
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let dims = x.dims().to_vec();
        let last = dims[dims.len() - 1];
        let rows = x.elem_count() / last.max(1);
        let y = x.reshape((rows, last))?.matmul(&self.w.t()?)?;
        let y = match &self.b {
            Some(b) => y.broadcast_add(b)?,
            None => y,
        };
        let mut out = dims;
        let n = out.len();
        out[n - 1] = self.w.dim(0)?;
        y.reshape(out)
    }
}

pub struct Norm {
    pub gamma: Tensor,
    pub beta: Tensor,
}

impl Norm {
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        candle_nn::ops::layer_norm(&x.contiguous()?, &self.gamma, &self.beta, 1e-5)
    }
}

pub struct SelfAttention {
    pub ln: Norm,
    /// q, k and v in one `(3 d, d)` projection.
    pub qkv: Linear,
    pub out: Linear,
}

pub struct CrossAttention {
    pub ln: Norm,
    pub q: Linear,
    /// k and v in one `(2 d, d)` projection.
    pub kv: Linear,
    pub out: Linear,
}

pub struct Mlp {
    pub ln: Norm,
    pub fc1: Linear,
    pub fc2: Linear,
}

impl Mlp {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let h = self.fc1.forward(&self.ln.forward(x)?)?.gelu_erf()?;
        x + self.fc2.forward(&h)?
    }
}

pub struct EncoderLayer {
    pub attn: SelfAttention,
    pub mlp: Mlp,
}

pub struct DecoderLayer {
    pub attn: SelfAttention,
    pub cross: CrossAttention,
    pub mlp: Mlp,
}

pub struct Conv {
    /// `(out, in, 3)`.
    pub w: Tensor,
    pub b: Tensor,
}

impl Conv {
    fn forward(&self, x: &Tensor, stride: usize) -> candle_core::Result<Tensor> {
        let y = x.conv1d(&self.w, 1, stride, 1, 1)?;
        y.broadcast_add(&self.b.reshape((1, (), 1))?)
    }
}

/// The whole model.
pub struct Model {
    pub dims: Dims,
    pub conv1: Conv,
    pub conv2: Conv,
    /// `(n_audio_ctx, d)`.
    pub audio_positions: Tensor,
    pub encoder: Vec<EncoderLayer>,
    pub encoder_ln: Norm,
    /// `(n_vocab, d)`: the input embedding and, transposed, the output projection.
    pub tokens: Tensor,
    /// `(n_text_ctx, d)`.
    pub text_positions: Tensor,
    pub decoder: Vec<DecoderLayer>,
    pub decoder_ln: Norm,
    pub device: Device,
}

/// `(b, t, h * dh)` -> `(b, h, t, dh)`, contiguous.
fn heads(x: &Tensor, n_head: usize) -> candle_core::Result<Tensor> {
    let (b, t, d) = x.dims3()?;
    x.reshape((b, t, n_head, d / n_head))?
        .transpose(1, 2)?
        .contiguous()
}

/// `(b, h, t, dh)` -> `(b, t, h * dh)`.
fn merge(x: &Tensor) -> candle_core::Result<Tensor> {
    let (b, h, t, dh) = x.dims4()?;
    x.transpose(1, 2)?.reshape((b, t, h * dh))
}

/// Attention with `q` already scaled by `1 / sqrt(dh)` and the keys transposed,
/// `kt`: `(b, h, dh, s)` (contiguous: the fast layout for the product).
fn attend(
    q: &Tensor,
    kt: &Tensor,
    v: &Tensor,
    mask: Option<&Tensor>,
) -> candle_core::Result<Tensor> {
    let scores = q.matmul(kt)?;
    let scores = match mask {
        Some(m) => scores.broadcast_add(m)?,
        None => scores,
    };
    let probs = if scores.device().is_cpu() && scores.is_contiguous() {
        scores.inplace_op1(&SoftmaxInPlace)?;
        scores
    } else {
        candle_nn::ops::softmax_last_dim(&scores)?
    };
    probs.matmul(v)
}

/// Softmax over the last dimension in place, f32 on the CPU: no second buffer of scores
/// (54 MB per encoder layer of tiny.en), and an `exp` the compiler vectorises.
struct SoftmaxInPlace;

impl candle_core::InplaceOp1 for SoftmaxInPlace {
    fn name(&self) -> &'static str {
        "whisper-softmax-in-place"
    }

    fn cpu_fwd(
        &self,
        storage: &mut candle_core::CpuStorage,
        layout: &candle_core::Layout,
    ) -> candle_core::Result<()> {
        use rayon::prelude::*;
        let candle_core::CpuStorage::F32(values) = storage else {
            candle_core::bail!("the in-place softmax takes f32");
        };
        let Some((start, end)) = layout.contiguous_offsets() else {
            candle_core::bail!("the in-place softmax takes a contiguous tensor");
        };
        let n = layout.dims().last().copied().unwrap_or(1).max(1);
        values[start..end].par_chunks_mut(n).for_each(|row| {
            let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            if max == f32::NEG_INFINITY {
                row.fill(0.0);
                return;
            }
            let mut sum = 0f32;
            for x in row.iter_mut() {
                *x = exp_nonpositive(*x - max);
                sum += *x;
            }
            let inv = 1.0 / sum;
            for x in row.iter_mut() {
                *x *= inv;
            }
        });
        Ok(())
    }
}

/// `exp(x)` for `x <= 0` (0 below -87), to about 1e-7 relative: `x = i ln 2 + r` (Cody and
/// Waite's two-part ln 2), `exp(r)` by its Taylor series to the 10th term, times `2^i`.
/// Branch-free, so a loop over it vectorises.
#[inline(always)]
fn exp_nonpositive(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let under = x < -87.0;
    let x = x.max(-87.0);
    let t = x * std::f32::consts::LOG2_E;
    // floor(t) for t <= 0 without a libm call.
    let i = t as i32;
    let i = i - (t < i as f32) as i32;
    let n = i as f32;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    const C: [f32; 10] = [
        1.0,
        1.0,
        0.5,
        0.166_666_67,
        0.041_666_668,
        0.008_333_334,
        0.001_388_888_9,
        0.000_198_412_7,
        0.000_024_801_59,
        0.000_002_755_732,
    ];
    let mut p = C[9];
    for c in C[..9].iter().rev() {
        p = p * r + c;
    }
    let scale = f32::from_bits(((i + 127) as u32) << 23);
    if under { 0.0 } else { p * scale }
}

/// `(b, h, t, dh)` scaled for attention.
fn scaled(q: Tensor) -> candle_core::Result<Tensor> {
    let dh = q.dim(D::Minus1)?;
    q * (1.0 / (dh as f64).sqrt())
}

/// `(b, h, t, dh)` -> `(b, h, dh, t)`, contiguous.
fn keys(k: &Tensor) -> candle_core::Result<Tensor> {
    k.transpose(2, 3)?.contiguous()
}

/// The decoder's state for one window: the cross-attention keys and values of the audio,
/// and the self-attention keys and values of the tokens so far.
pub struct DecoderState {
    cross: Vec<(Tensor, Tensor)>,
    cache: Vec<Option<(Tensor, Tensor)>>,
    /// Tokens already in the cache.
    pub len: usize,
}

impl DecoderState {
    /// Forgets the tokens (keeps the audio).
    pub fn reset(&mut self) {
        self.cache.iter_mut().for_each(|c| *c = None);
        self.len = 0;
    }
}

impl Model {
    /// The encoder's output for a `(1, n_mels, 2 * n_audio_ctx)` log-mel window.
    pub fn encode(&self, mel: &Tensor) -> candle_core::Result<Tensor> {
        let x = self.conv1.forward(mel, 1)?.gelu_erf()?;
        let x = self.conv2.forward(&x, 2)?.gelu_erf()?;
        let x = x.transpose(1, 2)?;
        let t = x.dim(1)?;
        let mut x = x.broadcast_add(&self.audio_positions.narrow(0, 0, t)?)?;
        let h = self.dims.n_audio_head;
        let d = self.dims.n_audio_state;
        for layer in &self.encoder {
            let a = &layer.attn;
            let qkv = a.qkv.forward(&a.ln.forward(&x)?)?;
            let q = scaled(heads(&qkv.narrow(2, 0, d)?, h)?)?;
            let kt = keys(&heads(&qkv.narrow(2, d, d)?, h)?)?;
            let v = heads(&qkv.narrow(2, 2 * d, d)?, h)?;
            let o = merge(&attend(&q, &kt, &v, None)?)?;
            x = (x + a.out.forward(&o)?)?;
            x = layer.mlp.forward(&x)?;
        }
        self.encoder_ln.forward(&x)
    }

    /// A decoder state for the encoder output `audio` (`(1, n_audio_ctx, d)`).
    pub fn start(&self, audio: &Tensor) -> candle_core::Result<DecoderState> {
        let d = self.dims.n_text_state;
        let h = self.dims.n_text_head;
        let mut cross = Vec::with_capacity(self.decoder.len());
        for layer in &self.decoder {
            let kv = layer.cross.kv.forward(audio)?;
            cross.push((
                keys(&heads(&kv.narrow(2, 0, d)?, h)?)?,
                heads(&kv.narrow(2, d, d)?, h)?,
            ));
        }
        Ok(DecoderState {
            cross,
            cache: (0..self.decoder.len()).map(|_| None).collect(),
            len: 0,
        })
    }

    /// Feeds `tokens` after those already in `state` and returns the logits after the new
    /// tokens at the positions `at` (indices into `tokens`), `(at.len(), n_vocab)` f32.
    pub fn step(
        &self,
        state: &mut DecoderState,
        tokens: &[u32],
        at: &[usize],
    ) -> candle_core::Result<Tensor> {
        let n = tokens.len();
        let ids = Tensor::new(tokens, &self.device)?;
        let pos = self.text_positions.narrow(0, state.len, n)?;
        let mut x = self.tokens.index_select(&ids, 0)?.add(&pos)?.unsqueeze(0)?;
        let d = self.dims.n_text_state;
        let h = self.dims.n_text_head;
        let mask = if n > 1 {
            // Each new token sees the cache and the new tokens up to itself.
            let base = state.len;
            let total = base + n;
            let m: Vec<f32> = (0..n)
                .flat_map(|i| {
                    (0..total).map(move |j| if j > base + i { f32::NEG_INFINITY } else { 0.0 })
                })
                .collect();
            Some(Tensor::from_vec(m, (n, total), &self.device)?)
        } else {
            None
        };
        for (i, layer) in self.decoder.iter().enumerate() {
            let a = &layer.attn;
            let qkv = a.qkv.forward(&a.ln.forward(&x)?)?;
            let q = scaled(heads(&qkv.narrow(2, 0, d)?, h)?)?;
            let kt = keys(&heads(&qkv.narrow(2, d, d)?, h)?)?;
            let v = heads(&qkv.narrow(2, 2 * d, d)?, h)?;
            // The cache holds the keys transposed, `(1, h, dh, t)`.
            let (kt, v) = match state.cache[i].take() {
                Some((pk, pv)) => (Tensor::cat(&[&pk, &kt], 3)?, Tensor::cat(&[&pv, &v], 2)?),
                None => (kt, v),
            };
            let o = merge(&attend(&q, &kt, &v, mask.as_ref())?)?;
            state.cache[i] = Some((kt, v));
            x = (x + a.out.forward(&o)?)?;
            let c = &layer.cross;
            let q = scaled(heads(&c.q.forward(&c.ln.forward(&x)?)?, h)?)?;
            let (ck, cv) = &state.cross[i];
            let o = merge(&attend(&q, ck, cv, None)?)?;
            x = (x + c.out.forward(&o)?)?;
            x = layer.mlp.forward(&x)?;
        }
        state.len += n;
        let x = x.reshape((n, d))?;
        let rows = if at.len() == 1 {
            x.narrow(0, at[0], 1)?
        } else {
            let idx: Vec<u32> = at.iter().map(|&i| i as u32).collect();
            x.index_select(&Tensor::new(idx.as_slice(), &self.device)?, 0)?
        };
        let rows = self.decoder_ln.forward(&rows)?;
        rows.matmul(&self.tokens.t()?)?.to_dtype(DType::F32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fast_exp_is_exp_to_a_part_in_a_million() {
        let mut worst = 0f64;
        for k in 0..=200_000 {
            let x = -87.0 * k as f32 / 200_000.0;
            let e = f64::from(x).exp();
            let got = f64::from(exp_nonpositive(x));
            worst = worst.max((got - e).abs() / e);
        }
        assert!(worst < 1e-6, "{worst}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-100.0), 0.0);
        assert_eq!(exp_nonpositive(f32::NEG_INFINITY), 0.0);
    }

    #[test]
    fn the_in_place_softmax_is_candles() {
        let x = Tensor::randn(0f32, 3.0, (2, 3, 7, 50), &Device::Cpu).unwrap();
        let expected = candle_nn::ops::softmax_last_dim(&x).unwrap();
        let y = x.copy().unwrap();
        y.inplace_op1(&SoftmaxInPlace).unwrap();
        let d = (y - expected)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(d < 1e-6, "{d}");
    }
}
