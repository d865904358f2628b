//! Building blocks with gradients that really flow: parameters initialised from a seeded RNG
//! (xavier-uniform as BMT), a layer norm from differentiable ops, multi-head attention as BMT
//! writes it (dropout on the attention output), with a key/value cache for decoding, and
//! dropout masks drawn from a seeded RNG (candle's CPU RNG cannot be seeded).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use candle_core::{D, DType, Device, Result, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// All trainable parameters of a model by name, created in a fixed order from one seed.
#[derive(Clone)]
pub struct ParamStore {
    vars: Arc<Mutex<BTreeMap<String, Var>>>,
    /// The seeded initialisation of new parameters (`None` for a loaded store).
    rng: Option<Arc<Mutex<ChaCha8Rng>>>,
    /// For a store built from a weight file: the file's tensors not yet taken.
    loaded: Option<Arc<Mutex<BTreeMap<String, Tensor>>>>,
    device: Device,
}

/// How a parameter starts.
#[derive(Debug, Clone, Copy)]
pub enum Init {
    /// xavier-uniform over (fan_in = last dim, fan_out = first dim).
    Xavier,
    /// PyTorch's Linear bias default: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
    Bias {
        fan_in: usize,
    },
    Const(f32),
}

impl ParamStore {
    pub fn new(seed: u64, device: &Device) -> Self {
        Self {
            vars: Arc::default(),
            rng: Some(Arc::new(Mutex::new(ChaCha8Rng::seed_from_u64(seed)))),
            loaded: None,
            device: device.clone(),
        }
    }

    /// A store whose parameters are the tensors of a weight file: each parameter the model
    /// asks for must be there, with the shape asked for, so a configuration that does not fit
    /// its weights fails at its first parameter, before anything is allocated for it.
    pub fn from_tensors(tensors: BTreeMap<String, Tensor>, device: &Device) -> Self {
        Self {
            vars: Arc::default(),
            rng: None,
            loaded: Some(Arc::new(Mutex::new(tensors))),
            device: device.clone(),
        }
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The parameter `name`, created with `init` the first time it is asked for.
    pub fn get(&self, name: &str, shape: &[usize], init: Init) -> Result<Tensor> {
        let mut vars = self.vars.lock().expect("parameter store lock");
        if let Some(v) = vars.get(name) {
            return Ok(v.as_tensor().clone());
        }
        if let Some(loaded) = &self.loaded {
            let Some(t) = loaded.lock().expect("loaded tensors lock").remove(name) else {
                candle_core::bail!("the weight file has no tensor '{name}'");
            };
            if t.dims() != shape {
                candle_core::bail!(
                    "tensor '{name}' has shape {:?} in the weight file, the configuration asks for {shape:?}",
                    t.dims()
                );
            }
            let var = Var::from_tensor(&t.to_dtype(DType::F32)?.to_device(&self.device)?)?;
            let t = var.as_tensor().clone();
            vars.insert(name.to_string(), var);
            return Ok(t);
        }
        let n: usize = shape.iter().product();
        let values: Vec<f32> = match &self.rng {
            None => vec![0.0; n],
            Some(rng) => {
                let mut rng = rng.lock().expect("parameter rng lock");
                match init {
                    Init::Xavier => {
                        let (fan_out, fan_in) = (shape[0], shape[shape.len() - 1]);
                        let bound = (6.0 / (fan_in + fan_out) as f64).sqrt() as f32;
                        (0..n).map(|_| rng.random_range(-bound..bound)).collect()
                    }
                    Init::Bias { fan_in } => {
                        let bound = 1.0 / (fan_in as f32).sqrt();
                        (0..n).map(|_| rng.random_range(-bound..bound)).collect()
                    }
                    Init::Const(c) => vec![c; n],
                }
            }
        };
        let var = Var::from_tensor(&Tensor::from_vec(values, shape, &self.device)?)?;
        let t = var.as_tensor().clone();
        vars.insert(name.to_string(), var);
        Ok(t)
    }

    /// The parameters whose names start with one of `prefixes` (all when empty).
    pub fn vars(&self, prefixes: &[&str]) -> Vec<Var> {
        let vars = self.vars.lock().expect("parameter store lock");
        vars.iter()
            .filter(|(k, _)| prefixes.is_empty() || prefixes.iter().any(|p| k.starts_with(p)))
            .map(|(_, v)| v.clone())
            .collect()
    }

    /// Every parameter by name.
    pub fn named(&self) -> Vec<(String, Var)> {
        let vars = self.vars.lock().expect("parameter store lock");
        vars.iter().map(|(k, v)| (k.clone(), v.clone())).collect()
    }

    /// The number of trainable values.
    pub fn count(&self) -> usize {
        self.named().iter().map(|(_, v)| v.elem_count()).sum()
    }

    /// The weight file's tensors that no parameter took (see [`Self::from_tensors`]).
    pub fn unused(&self) -> Vec<String> {
        self.loaded.as_ref().map_or_else(Vec::new, |l| {
            l.lock()
                .expect("loaded tensors lock")
                .keys()
                .cloned()
                .collect()
        })
    }
}

/// Whether dropout is on (with its seeded masks), and whether gradients are needed: without,
/// candle's fused softmax and layer-norm kernels run, which have no backward pass; with,
/// sous's own (`kernels.rs`) on the CPU, and candle's composed operations elsewhere.
pub struct Ctx {
    pub train: bool,
    pub grad: bool,
    pub p: f32,
    rng: Option<Mutex<ChaCha8Rng>>,
}

impl Ctx {
    /// Inference: no dropout, no gradients.
    pub fn eval() -> Self {
        Self {
            train: false,
            grad: false,
            p: 0.0,
            rng: None,
        }
    }

    /// No dropout, but gradients flow (checks of the gradients).
    pub fn eval_with_grad() -> Self {
        Self {
            grad: true,
            ..Self::eval()
        }
    }

    pub fn train(p: f32, seed: u64) -> Self {
        Self {
            train: true,
            grad: true,
            p,
            rng: Some(Mutex::new(ChaCha8Rng::seed_from_u64(seed))),
        }
    }

    /// Inverted dropout (kept values scaled by 1/(1-p)).
    pub fn dropout(&self, x: &Tensor) -> Result<Tensor> {
        let (Some(rng), true) = (&self.rng, self.train && self.p > 0.0) else {
            return Ok(x.clone());
        };
        let keep = 1.0 - self.p;
        let n = x.elem_count();
        let mask: Vec<f32> = {
            let mut rng = rng.lock().expect("dropout rng lock");
            (0..n)
                .map(|_| {
                    if rng.random::<f32>() < keep {
                        1.0 / keep
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let mask = Tensor::from_vec(mask, x.dims(), x.device())?.to_dtype(x.dtype())?;
        x * mask
    }
}

/// `y = x W^T + b`.
#[derive(Clone)]
pub struct Linear {
    w: Tensor,
    b: Option<Tensor>,
}

impl Linear {
    pub fn new(p: &ParamStore, name: &str, d_in: usize, d_out: usize) -> Result<Self> {
        Ok(Self {
            w: p.get(&format!("{name}.weight"), &[d_out, d_in], Init::Xavier)?,
            b: Some(p.get(
                &format!("{name}.bias"),
                &[d_out],
                Init::Bias { fan_in: d_in },
            )?),
        })
    }

    /// The weight `(d_out, d_in)`.
    pub fn weight(&self) -> &Tensor {
        &self.w
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let dims = x.dims().to_vec();
        let d_in = dims[dims.len() - 1];
        let rows: usize = dims[..dims.len() - 1].iter().product();
        let y = x.reshape((rows, d_in))?.matmul(&self.w.t()?)?;
        let y = match &self.b {
            Some(b) => y.broadcast_add(b)?,
            None => y,
        };
        let mut out = dims;
        let last = out.len() - 1;
        out[last] = self.w.dim(0)?;
        y.reshape(out)
    }
}

/// Layer norm over the last dimension, affine: fused on the CPU (`kernels.rs`), built from
/// differentiable ops elsewhere.
#[derive(Clone)]
pub struct LayerNorm {
    w: Tensor,
    b: Tensor,
    eps: f64,
}

impl LayerNorm {
    pub fn new(p: &ParamStore, name: &str, d: usize) -> Result<Self> {
        Ok(Self {
            w: p.get(&format!("{name}.weight"), &[d], Init::Const(1.0))?,
            b: p.get(&format!("{name}.bias"), &[d], Init::Const(0.0))?,
            eps: 1e-5,
        })
    }

    pub fn forward(&self, x: &Tensor, ctx: &Ctx) -> Result<Tensor> {
        if !ctx.grad {
            return candle_nn::ops::layer_norm(&x.contiguous()?, &self.w, &self.b, self.eps as f32);
        }
        if super::kernels::fusable(x) {
            return super::kernels::layer_norm(x, &self.w, &self.b, self.eps as f32);
        }
        let mean = x.mean_keepdim(D::Minus1)?;
        let centred = x.broadcast_sub(&mean)?;
        let var = centred.sqr()?.mean_keepdim(D::Minus1)?;
        let normed = centred.broadcast_div(&(var + self.eps)?.sqrt()?)?;
        normed.broadcast_mul(&self.w)?.broadcast_add(&self.b)
    }
}

/// A token embedding table.
#[derive(Clone)]
pub struct Embedding {
    table: Tensor,
}

impl Embedding {
    pub fn new(p: &ParamStore, name: &str, vocab: usize, d: usize) -> Result<Self> {
        Ok(Self {
            table: p.get(&format!("{name}.weight"), &[vocab, d], Init::Xavier)?,
        })
    }

    /// A table that shares another layer's parameters (tied weights).
    pub fn tied(table: Tensor) -> Self {
        Self { table }
    }

    /// `(B, L)` u32 ids to `(B, L, d)`.
    pub fn forward(&self, ids: &Tensor) -> Result<Tensor> {
        let (b, l) = ids.dims2()?;
        let flat = ids.flatten_all()?;
        self.table.index_select(&flat, 0)?.reshape((b, l, ()))
    }

    /// Soft one-hot rows `(B, L, V)` to `(B, L, d)`.
    pub fn soft(&self, y: &Tensor) -> Result<Tensor> {
        let (b, l, v) = y.dims3()?;
        y.reshape((b * l, v))?
            .matmul(&self.table)?
            .reshape((b, l, ()))
    }

    pub fn table(&self) -> &Tensor {
        &self.table
    }
}

/// BMT's positional table: `sin(pos / 10000^(i/d))` for even i, `cos(..)` for odd i.
pub fn positional(len: usize, d: usize, device: &Device) -> Result<Tensor> {
    let mut v = Vec::with_capacity(len * d);
    for pos in 0..len {
        for i in 0..d {
            let angle = pos as f64 / 10000f64.powf(i as f64 / d as f64);
            v.push(if i % 2 == 0 { angle.sin() } else { angle.cos() } as f32);
        }
    }
    Tensor::from_vec(v, (len, d), device)
}

/// Cached keys (transposed and scaled, `(B, H, d_k, t)`) and values of one attention.
#[derive(Clone, Default)]
pub struct KvCache {
    pub k: Option<Tensor>,
    pub v: Option<Tensor>,
}

/// BMT's `MultiheadedAttention`.
#[derive(Clone)]
pub struct Mha {
    q: Linear,
    k: Linear,
    v: Linear,
    out: Linear,
    heads: usize,
    d_inner: usize,
}

impl Mha {
    pub fn new(
        p: &ParamStore,
        name: &str,
        d_q: usize,
        d_kv: usize,
        d_inner: usize,
        heads: usize,
    ) -> Result<Self> {
        Ok(Self {
            q: Linear::new(p, &format!("{name}.q"), d_q, d_inner)?,
            k: Linear::new(p, &format!("{name}.k"), d_kv, d_inner)?,
            v: Linear::new(p, &format!("{name}.v"), d_kv, d_inner)?,
            out: Linear::new(p, &format!("{name}.out"), d_inner, d_q)?,
            heads,
            d_inner,
        })
    }

    fn split(&self, x: &Tensor) -> Result<Tensor> {
        let (b, t, _) = x.dims3()?;
        x.reshape((b, t, self.heads, self.d_inner / self.heads))?
            .transpose(1, 2)?
            .contiguous()
    }

    /// Keys and values of a memory, split into heads (for caching).
    ///
    /// The keys come transposed, `(B, H, d_k, T)`, and already scaled by `1/sqrt(d_k)`, so
    /// that a decoding step neither copies nor rescales them.
    pub fn keys_values(&self, kv: &Tensor) -> Result<(Tensor, Tensor)> {
        let scale = 1.0 / ((self.d_inner / self.heads) as f64).sqrt();
        let k = self.split(&self.k.forward(kv)?)?;
        let kt = (k.t()?.contiguous()? * scale)?;
        Ok((kt, self.split(&self.v.forward(kv)?)?))
    }

    /// Attention of `q_in` over the given heads' keys (transposed and scaled, as
    /// [`Self::keys_values`] makes them) and values; `mask` is additive and broadcasts to
    /// `(B, H, Tq, Tk)`.
    pub fn attend(
        &self,
        q_in: &Tensor,
        kt: &Tensor,
        v: &Tensor,
        mask: Option<&Tensor>,
        ctx: &Ctx,
    ) -> Result<Tensor> {
        let (b, tq, _) = q_in.dims3()?;
        let q = self.split(&self.q.forward(q_in)?)?;
        let mut scores = q.matmul(kt)?;
        if let Some(mask) = mask {
            scores = scores.broadcast_add(mask)?;
        }
        let weights = if ctx.grad {
            super::kernels::softmax(&scores)?
        } else {
            candle_nn::ops::softmax_last_dim(&scores.contiguous()?)?
        };
        let attended = ctx.dropout(&weights.matmul(v)?)?;
        let merged = attended.transpose(1, 2)?.reshape((b, tq, self.d_inner))?;
        self.out.forward(&merged)
    }

    pub fn forward(
        &self,
        q_in: &Tensor,
        kv: &Tensor,
        mask: Option<&Tensor>,
        ctx: &Ctx,
    ) -> Result<Tensor> {
        let (k, v) = self.keys_values(kv)?;
        self.attend(q_in, &k, &v, mask, ctx)
    }

    /// Self-attention of new positions, appending their keys and values to `cache`.
    pub fn forward_cached(&self, x: &Tensor, cache: &mut KvCache, ctx: &Ctx) -> Result<Tensor> {
        let (k_new, v_new) = self.keys_values(x)?;
        let k = match &cache.k {
            Some(k) => Tensor::cat(&[k, &k_new], 3)?,
            None => k_new,
        };
        let v = match &cache.v {
            Some(v) => Tensor::cat(&[v, &v_new], 2)?,
            None => v_new,
        };
        cache.k = Some(k.clone());
        cache.v = Some(v.clone());
        self.attend(x, &k, &v, None, ctx)
    }
}

/// `fc2(dropout(relu(fc1(x))))`.
#[derive(Clone)]
pub struct FeedForward {
    fc1: Linear,
    fc2: Linear,
}

impl FeedForward {
    pub fn new(p: &ParamStore, name: &str, d: usize, d_ff: usize) -> Result<Self> {
        Ok(Self {
            fc1: Linear::new(p, &format!("{name}.fc1"), d, d_ff)?,
            fc2: Linear::new(p, &format!("{name}.fc2"), d_ff, d)?,
        })
    }

    pub fn forward(&self, x: &Tensor, ctx: &Ctx) -> Result<Tensor> {
        self.fc2
            .forward(&ctx.dropout(&self.fc1.forward(x)?.relu()?)?)
    }
}

/// An additive key-padding mask `(B, 1, 1, T)`: 0 where `lens` covers, -1e9 beyond.
pub fn padding_mask(lens: &[usize], t: usize, device: &Device) -> Result<Tensor> {
    let v: Vec<f32> = lens
        .iter()
        .flat_map(|&n| (0..t).map(move |i| if i < n { 0.0 } else { -1e9 }))
        .collect();
    Tensor::from_vec(v, (lens.len(), 1, 1, t), device)
}

/// The decoder's training mask `(B, 1, L, L)`: causal and not a padded key.
pub fn causal_mask(tokens: &[Vec<u32>], l: usize, pad: u32, device: &Device) -> Result<Tensor> {
    let mut v = Vec::with_capacity(tokens.len() * l * l);
    for seq in tokens {
        for i in 0..l {
            for j in 0..l {
                let ok = j <= i && seq.get(j).is_some_and(|&t| t != pad);
                v.push(if ok { 0.0f32 } else { -1e9 });
            }
        }
    }
    Tensor::from_vec(v, (tokens.len(), 1, l, l), device)
}

/// `(B, T, d)` rows from per-sample matrices, zero-padded to the longest.
pub fn pad_batch(
    rows: &[&crate::features::npy::Matrix],
    device: &Device,
) -> Result<(Tensor, Vec<usize>)> {
    let t = rows.iter().map(|m| m.rows).max().unwrap_or(1).max(1);
    let d = rows.first().map_or(1, |m| m.cols);
    let mut v = vec![0f32; rows.len() * t * d];
    for (b, m) in rows.iter().enumerate() {
        v[b * t * d..b * t * d + m.rows * d].copy_from_slice(&m.data);
    }
    let lens = rows.iter().map(|m| m.rows.max(1)).collect();
    Ok((Tensor::from_vec(v, (rows.len(), t, d), device)?, lens))
}

/// Token rows padded with `pad` to `(B, L)`.
pub fn pad_tokens(seqs: &[Vec<u32>], pad: u32, device: &Device) -> Result<Tensor> {
    let l = seqs.iter().map(Vec::len).max().unwrap_or(1).max(1);
    let v: Vec<u32> = seqs
        .iter()
        .flat_map(|s| s.iter().copied().chain(std::iter::repeat(pad)).take(l))
        .collect();
    Tensor::from_vec(v, (seqs.len(), l), device)
}

/// Whether every value of a tensor is finite.
pub fn all_finite(t: &Tensor) -> Result<bool> {
    let v = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    Ok(v.iter().all(|x| x.is_finite()))
}
