//! The canonical system and the forcing term: normalised radial basis functions over the
//! phase, as movement_primitives defines them.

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
        let mut sum = 0.0;
        let (mut first, mut end) = (usize::MAX, 0);
        for (i, ((a, c), h)) in out
            .iter_mut()
            .zip(&self.centers)
            .zip(&self.widths)
            .enumerate()
        {
            let d = z - c;
            let x = h * (d * d);
            if x > 40.0 {
                *a = 0.0;
            } else {
                *a = (-x).exp();
                sum += *a;
                first = first.min(i);
                end = i + 1;
            }
        }
        let first = first.min(end);
        for a in &mut out[first..end] {
            *a /= sum;
        }
        first..end
    }

    /// `z * W psi(z)` for each dimension (`weights[d]` holds one row per dimension).
    pub fn forcing(&self, z: f64, weights: &[Vec<f64>], scratch: &mut [f64], out: &mut [f64]) {
        self.activations(z, scratch);
        for (o, w) in out.iter_mut().zip(weights) {
            *o = z * w
                .iter()
                .zip(scratch.iter())
                .map(|(a, b)| a * b)
                .sum::<f64>();
        }
    }
}
