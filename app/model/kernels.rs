//! Fused layer norm and softmax for training on the CPU, with their own backward passes.
//!
//! Built from candle's differentiable operations, a layer norm is nine element-wise passes
//! forward and about fifteen backward, each writing a fresh tensor; a softmax is five and
//! eight. Here each is one pass forward and one backward (candle custom operations, f32,
//! contiguous, rows split over rayon's threads). Other devices and dtypes keep the composed
//! operations (`layers.rs`).

use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor, bail};
use rayon::prelude::*;

/// Rows per rayon task: enough work to be worth a task.
fn rows_per_task(d: usize) -> usize {
    (16 * 1024 / d.max(1)).max(1)
}

/// `f(row_in, row_out)` for every row of `d` values of `x`, rows split over rayon's threads.
fn map_rows(x: &[f32], d: usize, f: impl Fn(&[f32], &mut [f32]) + Sync) -> Vec<f32> {
    let mut y = vec![0f32; x.len()];
    let chunk = rows_per_task(d) * d;
    y.par_chunks_mut(chunk)
        .zip(x.par_chunks(chunk))
        .for_each(|(ys, xs)| {
            for (yr, xr) in ys.chunks_exact_mut(d).zip(xs.chunks_exact(d)) {
                f(xr, yr);
            }
        });
    y
}

/// `f(row_a, row_b, row_out)` for every row of `d` values of `a` and `b`.
fn map_rows2(
    a: &[f32],
    b: &[f32],
    d: usize,
    f: impl Fn(&[f32], &[f32], &mut [f32]) + Sync,
) -> Vec<f32> {
    let mut y = vec![0f32; a.len()];
    let chunk = rows_per_task(d) * d;
    y.par_chunks_mut(chunk)
        .zip(a.par_chunks(chunk).zip(b.par_chunks(chunk)))
        .for_each(|(ys, (as_, bs))| {
            for ((yr, ar), br) in ys
                .chunks_exact_mut(d)
                .zip(as_.chunks_exact(d))
                .zip(bs.chunks_exact(d))
            {
                f(ar, br, yr);
            }
        });
    y
}

fn f32_slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else {
        bail!("{what}: f32 only")
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => bail!("{what}: the input must be contiguous"),
    }
}

/// Whether the fused kernels can take `x`.
pub fn fusable(x: &Tensor) -> bool {
    x.device().is_cpu() && x.dtype() == candle_core::DType::F32
}

fn mean_rstd(row: &[f32], eps: f32) -> (f32, f32) {
    let d = row.len() as f32;
    let mean = row.iter().sum::<f32>() / d;
    let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d;
    (mean, 1.0 / (var + eps).sqrt())
}

/// `(x - mean) / sqrt(var + eps) * w + b` over the last dimension.
struct LayerNormOp {
    eps: f32,
}

impl CustomOp3 for LayerNormOp {
    fn name(&self) -> &'static str {
        "sous-layer-norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s1, l1, "layer norm")?;
        let w = f32_slice(s2, l2, "layer norm weight")?;
        let b = f32_slice(s3, l3, "layer norm bias")?;
        let d = w.len();
        if d == 0 || x.len() % d != 0 || b.len() != d {
            bail!("layer norm: {} values do not make rows of {d}", x.len());
        }
        let y = map_rows(x, d, |xr, yr| {
            let (mean, rstd) = mean_rstd(xr, self.eps);
            for i in 0..d {
                yr[i] = (xr[i] - mean) * rstd * w[i] + b[i];
            }
        });
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let d = w.dim(0)?;
        let rows = x.elem_count() / d;
        // One pass: dx in the first `rows` rows, then dw and db.
        let packed =
            x.apply_op3_no_bwd(w, &grad.contiguous()?, &LayerNormGradOp { eps: self.eps })?;
        let dx = packed.narrow(0, 0, rows)?.reshape(x.shape())?;
        let dw = packed.narrow(0, rows, 1)?.reshape(d)?;
        let db = packed.narrow(0, rows + 1, 1)?.reshape(d)?;
        Ok((Some(dx), Some(dw), Some(db)))
    }
}

/// The layer norm's gradients from (x, w, dy): `(rows + 2, d)`, dx then dw then db.
struct LayerNormGradOp {
    eps: f32,
}

impl CustomOp3 for LayerNormGradOp {
    fn name(&self) -> &'static str {
        "sous-layer-norm-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s1, l1, "layer norm")?;
        let w = f32_slice(s2, l2, "layer norm weight")?;
        let dy = f32_slice(s3, l3, "layer norm gradient")?;
        let d = w.len();
        if d == 0 || x.len() % d != 0 || dy.len() != x.len() {
            bail!(
                "layer norm gradient: {} values do not make rows of {d}",
                x.len()
            );
        }
        let rows = x.len() / d;
        let mut out = vec![0f32; (rows + 2) * d];
        let (dx, sums) = out.split_at_mut(rows * d);
        let chunk = rows_per_task(d) * d;
        let partial: Vec<Vec<f32>> = dx
            .par_chunks_mut(chunk)
            .zip(x.par_chunks(chunk).zip(dy.par_chunks(chunk)))
            .map(|(dxs, (xs, dys))| {
                // dw then db of these rows.
                let mut acc = vec![0f32; 2 * d];
                let mut xhat = vec![0f32; d];
                for ((dxr, xr), dyr) in dxs
                    .chunks_exact_mut(d)
                    .zip(xs.chunks_exact(d))
                    .zip(dys.chunks_exact(d))
                {
                    let (mean, rstd) = mean_rstd(xr, self.eps);
                    let (mut mean_g, mut mean_gx) = (0f32, 0f32);
                    for i in 0..d {
                        xhat[i] = (xr[i] - mean) * rstd;
                        let g = dyr[i] * w[i];
                        mean_g += g;
                        mean_gx += g * xhat[i];
                        acc[i] += dyr[i] * xhat[i];
                        acc[d + i] += dyr[i];
                    }
                    mean_g /= d as f32;
                    mean_gx /= d as f32;
                    for i in 0..d {
                        dxr[i] = rstd * (dyr[i] * w[i] - mean_g - xhat[i] * mean_gx);
                    }
                }
                acc
            })
            .collect();
        for acc in &partial {
            for (s, a) in sums.iter_mut().zip(acc) {
                *s += a;
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((rows + 2, d))))
    }
}

/// Layer norm over the last dimension of `x` with weight and bias `(d)`, differentiable
/// (f32 on the CPU; see [`fusable`]).
pub fn layer_norm(x: &Tensor, w: &Tensor, b: &Tensor, eps: f32) -> Result<Tensor> {
    x.contiguous()?.apply_op3(w, b, LayerNormOp { eps })
}

/// Softmax over the last dimension.
struct SoftmaxOp;

impl candle_core::CustomOp1 for SoftmaxOp {
    fn name(&self) -> &'static str {
        "sous-softmax"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, "softmax")?;
        let d = *l.shape().dims().last().unwrap_or(&1);
        if d == 0 {
            return Ok((CpuStorage::F32(vec![]), l.shape().clone()));
        }
        let y = map_rows(x, d, |xr, yr| {
            let max = xr.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            if max == f32::NEG_INFINITY {
                // A row masked everywhere: NaN, as exp(-inf - -inf) gives.
                yr.fill(f32::NAN);
                return;
            }
            let mut sum = 0f32;
            for (yv, xv) in yr.iter_mut().zip(xr) {
                *yv = (xv - max).exp();
                sum += *yv;
            }
            let inv = 1.0 / sum;
            yr.iter_mut().for_each(|v| *v *= inv);
        });
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(&self, _x: &Tensor, y: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(
            y.apply_op2_no_bwd(&grad.contiguous()?, &SoftmaxGradOp)?,
        ))
    }
}

/// `dx = y * (dy - sum(dy * y))` per row, from (y, dy).
struct SoftmaxGradOp;

impl CustomOp2 for SoftmaxGradOp {
    fn name(&self) -> &'static str {
        "sous-softmax-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let y = f32_slice(s1, l1, "softmax")?;
        let dy = f32_slice(s2, l2, "softmax gradient")?;
        let d = *l1.shape().dims().last().unwrap_or(&1);
        if d == 0 || dy.len() != y.len() {
            bail!("softmax gradient: the shapes differ");
        }
        let dx = map_rows2(y, dy, d, |yr, dyr, dxr| {
            let dot: f32 = yr.iter().zip(dyr).map(|(a, b)| a * b).sum();
            for i in 0..d {
                dxr[i] = yr[i] * (dyr[i] - dot);
            }
        });
        Ok((CpuStorage::F32(dx), l1.shape().clone()))
    }
}

/// Softmax over the last dimension, differentiable: fused where [`fusable`], else
/// candle's composed one.
pub fn softmax(x: &Tensor) -> Result<Tensor> {
    if fusable(x) {
        softmax_last_dim(x)
    } else {
        candle_nn::ops::softmax(x, candle_core::D::Minus1)
    }
}

fn softmax_last_dim(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(SoftmaxOp)
}

/// Log-softmax over the last dimension.
struct LogSoftmaxOp;

impl candle_core::CustomOp1 for LogSoftmaxOp {
    fn name(&self) -> &'static str {
        "sous-log-softmax"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, "log-softmax")?;
        let d = *l.shape().dims().last().unwrap_or(&1);
        if d == 0 {
            return Ok((CpuStorage::F32(vec![]), l.shape().clone()));
        }
        let y = map_rows(x, d, |xr, yr| {
            let max = xr.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let sum: f32 = xr.iter().map(|v| (v - max).exp()).sum();
            let shift = max + sum.ln();
            for (yv, xv) in yr.iter_mut().zip(xr) {
                *yv = xv - shift;
            }
        });
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(&self, _x: &Tensor, y: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(y.apply_op2_no_bwd(
            &grad.contiguous()?,
            &LogSoftmaxGradOp,
        )?))
    }
}

/// `dx = dy - exp(y) * sum(dy)` per row, from (y, dy).
struct LogSoftmaxGradOp;

impl CustomOp2 for LogSoftmaxGradOp {
    fn name(&self) -> &'static str {
        "sous-log-softmax-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let y = f32_slice(s1, l1, "log-softmax")?;
        let dy = f32_slice(s2, l2, "log-softmax gradient")?;
        let d = *l1.shape().dims().last().unwrap_or(&1);
        if d == 0 || dy.len() != y.len() {
            bail!("log-softmax gradient: the shapes differ");
        }
        let dx = map_rows2(y, dy, d, |yr, dyr, dxr| {
            let sum: f32 = dyr.iter().sum();
            for i in 0..d {
                dxr[i] = dyr[i] - yr[i].exp() * sum;
            }
        });
        Ok((CpuStorage::F32(dx), l1.shape().clone()))
    }
}

/// Log-softmax over the last dimension, differentiable: fused where [`fusable`], else
/// candle's composed one.
pub fn log_softmax(x: &Tensor) -> Result<Tensor> {
    if fusable(x) {
        log_softmax_last_dim(x)
    } else {
        candle_nn::ops::log_softmax(x, candle_core::D::Minus1)
    }
}

fn log_softmax_last_dim(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(LogSoftmaxOp)
}

#[cfg(test)]
mod tests {
    use candle_core::{D, Device, Tensor, Var};

    fn composed_layer_norm(x: &Tensor, w: &Tensor, b: &Tensor) -> Tensor {
        let mean = x.mean_keepdim(D::Minus1).unwrap();
        let centred = x.broadcast_sub(&mean).unwrap();
        let var = centred.sqr().unwrap().mean_keepdim(D::Minus1).unwrap();
        let normed = centred
            .broadcast_div(&(var + 1e-5).unwrap().sqrt().unwrap())
            .unwrap();
        normed.broadcast_mul(w).unwrap().broadcast_add(b).unwrap()
    }

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }

    #[test]
    fn the_layer_norm_and_its_gradients_match_the_composed_one() {
        let dev = Device::Cpu;
        // 37 rows of 70: more rows than one task takes, and a width no chunk divides.
        let x =
            Var::from_tensor(&(Tensor::randn(0f32, 2.0, (37, 70), &dev).unwrap() + 0.5).unwrap())
                .unwrap();
        let w = Var::from_tensor(&Tensor::randn(1f32, 0.3, 70, &dev).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::randn(0f32, 0.3, 70, &dev).unwrap()).unwrap();
        // A loss whose gradient is not the same everywhere.
        let weights = Tensor::randn(0f32, 1.0, (37, 70), &dev).unwrap();
        let fused = super::layer_norm(&x, &w, &b, 1e-5).unwrap();
        let composed = composed_layer_norm(&x, &w, &b);
        assert!(max_diff(&fused, &composed) < 1e-5);
        let gf = (fused * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gc = (composed * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for v in [&x, &w, &b] {
            let (a, c) = (gf.get(v).unwrap(), gc.get(v).unwrap());
            assert!(max_diff(a, c) < 1e-4, "{}", max_diff(a, c));
        }
    }

    #[test]
    fn the_softmax_and_its_gradient_match_candles() {
        let dev = Device::Cpu;
        let x = Var::from_tensor(&Tensor::randn(0f32, 3.0, (2, 3, 5, 33), &dev).unwrap()).unwrap();
        let weights = Tensor::randn(0f32, 1.0, (2, 3, 5, 33), &dev).unwrap();
        let fused = super::softmax_last_dim(&x).unwrap();
        let composed = candle_nn::ops::softmax(&x, D::Minus1).unwrap();
        assert!(max_diff(&fused, &composed) < 1e-6);
        let gf = (fused * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gc = (composed * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        assert!(max_diff(gf.get(&x).unwrap(), gc.get(&x).unwrap()) < 1e-5);
    }

    #[test]
    fn the_log_softmax_and_its_gradient_match_candles() {
        let dev = Device::Cpu;
        let x = Var::from_tensor(&Tensor::randn(0f32, 3.0, (4, 7, 402), &dev).unwrap()).unwrap();
        let weights = Tensor::randn(0f32, 1.0, (4, 7, 402), &dev).unwrap();
        let fused = super::log_softmax_last_dim(&x).unwrap();
        let composed = candle_nn::ops::log_softmax(&x, D::Minus1).unwrap();
        assert!(max_diff(&fused, &composed) < 1e-5);
        let gf = (fused * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gc = (composed * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let diff = max_diff(gf.get(&x).unwrap(), gc.get(&x).unwrap());
        // dy sums 402 values here: float rounding of that sum, not a wrong formula.
        assert!(diff < 1e-4, "{diff}");
    }

    #[test]
    fn a_row_masked_everywhere_is_nan_like_candles() {
        let x = Tensor::new(
            &[[f32::NEG_INFINITY, f32::NEG_INFINITY], [0.0, 0.0]],
            &Device::Cpu,
        )
        .unwrap();
        let y = super::softmax_last_dim(&x)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        assert!(y[0].iter().all(|v| v.is_nan()));
        assert_eq!(y[1], vec![0.5, 0.5]);
    }
}
