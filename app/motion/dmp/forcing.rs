//! The canonical system and the forcing term: normalised radial basis functions over the
//! phase, as movement_primitives defines them.

use super::expneg::{exp_neg_cut, exp_neg_cut_libm, has_avx2_fma};

/// The phase `z(t) = exp(-alpha_z (t - start) / (goal - start))`.
pub fn phase(t: f64, alpha_z: f64, goal_t: f64, start_t: f64) -> f64 {
    (-alpha_z * (t - start_t) / (goal_t - start_t)).exp()
}

/// `alpha_z` such that the phase reaches `goal_z` at the end.
pub fn canonical_alpha(goal_z: f64) -> f64 {
    -goal_z.ln()
}

/// Basis centres and widths for `n` weights over `[start_t, goal_t]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    pub centers: Vec<f64>,
    pub widths: Vec<f64>,
}

impl Basis {
    /// Centres at the phase of `i T / (n - 1)`, widths `-ln(overlap) / (c[i+1] - c[i])^2`, the
    /// last width repeating the one before. `n` must be at least 2.
    pub fn new(n: usize, goal_t: f64, start_t: f64, overlap: f64, alpha_z: f64) -> Self {
        let log_overlap = -overlap.ln();
        let step = (goal_t - start_t) / (n - 1) as f64;
        let mut centers = vec![0.0; n];
        let mut widths = vec![0.0; n];
        centers[0] = phase(start_t, alpha_z, goal_t, start_t);
        for i in 1..n {
            // movement_primitives takes `i * step` here, not `start_t + i * step`.
            centers[i] = phase(i as f64 * step, alpha_z, goal_t, start_t);
            let diff = centers[i] - centers[i - 1];
            widths[i - 1] = log_overlap / (diff * diff);
        }
        widths[n - 1] = widths[n - 2];
        Self { centers, widths }
    }

    /// Normalised activations at phase `z`, written into `out`. Basis functions further than
    /// `exp(-40)` (4e-18) from their peak count as 0: the nearest one is always near 1, so this
    /// changes no result beyond the last bits, and it saves most of the `exp` calls.
    /// Returns the range of the basis functions that are not 0.
    pub fn activations(&self, z: f64, out: &mut [f64]) -> std::ops::Range<usize> {
        let (range, sum) = self.unnormalised(z, out);
        for a in &mut out[range.clone()] {
            *a /= sum;
        }
        range
    }

    /// The activations before normalisation, their range (as [`Self::activations`]) and sum.
    fn unnormalised(&self, z: f64, out: &mut [f64]) -> (std::ops::Range<usize>, f64) {
        self.unnormalised_with(z, out, exp_neg_cut)
    }

    /// [`Self::unnormalised`] with the given `exp_neg_cut`; inlined, so that in
    /// [`Self::forcing`]'s AVX2 copy all of it is compiled for AVX2.
    #[inline(always)]
    fn unnormalised_with(
        &self,
        z: f64,
        out: &mut [f64],
        exp_neg_cut: impl Fn(&mut [f64]),
    ) -> (std::ops::Range<usize>, f64) {
        let n = self.centers.len().min(out.len());
        let out = &mut out[..n];
        for ((a, c), h) in out.iter_mut().zip(&self.centers).zip(&self.widths) {
            let d = z - c;
            *a = h * (d * d);
        }
        exp_neg_cut(out);
        let mut sum = 0.0;
        let (mut first, mut end) = (usize::MAX, 0);
        for (i, a) in out.iter().enumerate() {
            // exp(-CUT_OFF) is not 0, so the cut-off ones are exactly those at 0.
            if *a != 0.0 {
                sum += *a;
                first = first.min(i);
                end = i + 1;
            }
        }
        (first.min(end)..end, sum)
    }

    /// `z * W psi(z)` for each dimension (`weights[d]` holds one row per dimension).
    ///
    /// A rollout evaluates this twice a step, so it is written for speed: the activations are
    /// normalised once, in the factor `z / sum`, and each dot product runs over the active
    /// basis functions only, in four independent sums. On a CPU with AVX2 and FMA all of it
    /// runs in code compiled for them (`expneg`'s `exp` kernel, four-lane sums). Results
    /// differ from [`Self::activations`]-then-dot in the last bits only.
    pub fn forcing(&self, z: f64, weights: &[Vec<f64>], scratch: &mut [f64], out: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if has_avx2_fma() {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            unsafe { self.forcing_avx2(z, weights, scratch, out) };
            return;
        }
        self.forcing_with(z, weights, scratch, out, exp_neg_cut_libm);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forcing_avx2(
        &self,
        z: f64,
        weights: &[Vec<f64>],
        scratch: &mut [f64],
        out: &mut [f64],
    ) {
        self.forcing_with(z, weights, scratch, out, super::expneg::exp_neg_cut_fma);
    }

    #[inline(always)]
    fn forcing_with(
        &self,
        z: f64,
        weights: &[Vec<f64>],
        scratch: &mut [f64],
        out: &mut [f64],
        exp_neg_cut: impl Fn(&mut [f64]),
    ) {
        let (range, sum) = self.unnormalised_with(z, scratch, exp_neg_cut);
        let active = &scratch[range.clone()];
        let factor = if sum > 0.0 { z / sum } else { 0.0 };
        for (o, w) in out.iter_mut().zip(weights) {
            let w = &w[range.clone()];
            let mut acc = [0.0f64; 4];
            let (wc, wr) = w.split_at(w.len() / 4 * 4);
            let (ac, ar) = active.split_at(wc.len());
            for (w4, a4) in wc.chunks_exact(4).zip(ac.chunks_exact(4)) {
                for k in 0..4 {
                    acc[k] += w4[k] * a4[k];
                }
            }
            let tail: f64 = wr.iter().zip(ar).map(|(a, b)| a * b).sum();
            *o = factor * ((acc[0] + acc[1]) + (acc[2] + acc[3]) + tail);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Basis;

    #[test]
    fn the_forcing_term_is_the_dot_product_of_the_normalised_activations() {
        let alpha = super::canonical_alpha(0.01);
        let basis = Basis::new(21, 2.0, 0.0, 0.8, alpha);
        let weights: Vec<Vec<f64>> = (0..3)
            .map(|d| {
                (0..21)
                    .map(|i| ((i * 7 + d * 3) % 11) as f64 - 5.0)
                    .collect()
            })
            .collect();
        let (mut act, mut scratch, mut out) = (vec![0.0; 21], vec![0.0; 21], vec![0.0; 3]);
        for k in 0..=50 {
            let z = super::phase(k as f64 * 0.04, alpha, 2.0, 0.0);
            basis.activations(z, &mut act);
            basis.forcing(z, &weights, &mut scratch, &mut out);
            for (d, w) in weights.iter().enumerate() {
                let expected: f64 = z * w.iter().zip(&act).map(|(a, b)| a * b).sum::<f64>();
                assert!(
                    (out[d] - expected).abs() <= 1e-12 * expected.abs().max(1.0),
                    "z {z}, dimension {d}: {} against {expected}",
                    out[d]
                );
            }
        }
    }
}
