//! Discrete DMPs in the formulation of movement_primitives (Ijspeert et al. 2013):
//! `T^2 ydd = alpha (beta (g - y) - T yd) + f(z)`, `f(z) = z W psi(z)`, weights by least
//! squares on a demonstration, one RK4 step per `dt`.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::demo::{DmpError, MIN_DEMO_ROWS, Trajectory};
use super::forcing::{Basis, canonical_alpha, phase};

/// The `format` of DMP files.
pub const DMP_FORMAT: &str = "sous.dmp/1";

/// Parameters shared by every dimension.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DmpParams {
    pub alpha_y: f64,
    pub beta_y: f64,
    /// The canonical system's decay: the phase reaches 0.01 at the end.
    pub alpha_z: f64,
    /// Where neighbouring basis functions overlap.
    pub overlap: f64,
}

impl DmpParams {
    /// The gains must be positive, finite and of a size a DMP can have (the defaults are 25,
    /// 6.25 and 4.6; a gain of 1e308 or below zero makes the rollout NaN), the overlap
    /// between 0 and 1.
    pub fn check(&self) -> Result<(), String> {
        const MAX_GAIN: f64 = 1e4;
        for (name, v) in [
            ("alpha_y", self.alpha_y),
            ("beta_y", self.beta_y),
            ("alpha_z", self.alpha_z),
        ] {
            if !(v > 0.0 && v <= MAX_GAIN) {
                return Err(format!(
                    "params.{name} must be > 0 and at most {MAX_GAIN}, got {v}"
                ));
            }
        }
        if !(self.overlap > 0.0 && self.overlap < 1.0) {
            return Err(format!(
                "params.overlap must be between 0 and 1, got {}",
                self.overlap
            ));
        }
        Ok(())
    }
}

impl FitOptions {
    /// The parameters' checks, and a regularisation that is a finite number >= 0 (a NaN
    /// would never let the solver settle).
    pub fn check(&self) -> Result<(), DmpError> {
        self.params.check().map_err(DmpError::Argument)?;
        let r = self.regularization;
        if !(r.is_finite() && r >= 0.0) {
            return Err(DmpError::Argument(format!(
                "the regularization must be a finite number >= 0, got {r}"
            )));
        }
        Ok(())
    }
}

impl Default for DmpParams {
    fn default() -> Self {
        Self {
            alpha_y: 25.0,
            beta_y: 6.25,
            alpha_z: canonical_alpha(0.01),
            overlap: 0.8,
        }
    }
}

/// A learned discrete DMP over any number of dimensions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dmp {
    pub format: String,
    /// The dimension names (the demonstration's columns).
    pub names: Vec<String>,
    pub execution_time: f64,
    pub params: DmpParams,
    /// One row of weights per dimension.
    pub weights: Vec<Vec<f64>>,
    pub start: Vec<f64>,
    pub goal: Vec<f64>,
    /// With amplitude scaling, the demonstration's `g - y0` per dimension; the forcing term is
    /// scaled by `(g - y0) / (g_demo - y0_demo)`, and left as learned where the demonstration
    /// did not move (a bump over a still dimension stays a bump).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<Vec<f64>>,
}

/// Options of [`Dmp::fit`].
#[derive(Debug, Clone, Copy, Default)]
pub struct FitOptions {
    pub params: DmpParams,
    /// Ridge regularisation of the least-squares fit (0: plain least squares).
    pub regularization: f64,
    /// Scale the forcing term by `(g - y0)`.
    pub amplitude_scaling: bool,
}

/// `np.gradient` with unit spacing: central differences inside, one-sided at the ends.
pub(super) fn gradient(v: &[f64]) -> Vec<f64> {
    let n = v.len();
    (0..n)
        .map(|i| match i {
            0 => v[1] - v[0],
            _ if i == n - 1 => v[n - 1] - v[n - 2],
            _ => (v[i + 1] - v[i - 1]) / 2.0,
        })
        .collect()
}

/// Movement too small to scale by: below it a dimension keeps scale 1.
const MIN_AMPLITUDE: f64 = 1e-10;

/// Least-squares weights `pinv(X X^T + lambda I) X F` (X: weights x samples, F: samples x dims),
/// one row per dimension.
pub(super) fn ridge(
    x: &DMatrix<f64>,
    f: &DMatrix<f64>,
    lambda: f64,
) -> Result<Vec<Vec<f64>>, DmpError> {
    let n = x.nrows();
    let gram = x * x.transpose() + DMatrix::identity(n, n) * lambda;
    let overflow = || {
        DmpError::Argument(
            "the demonstration's values are too large to fit (the least-squares problem overflows)"
                .into(),
        )
    };
    // An SVD of infinities never settles: they are refused, and its iterations bounded.
    if gram.iter().chain(f.iter()).any(|v| !v.is_finite()) {
        return Err(overflow());
    }
    const MAX_SVD_ITERATIONS: usize = 10_000;
    let svd = gram
        .try_svd(true, true, f64::EPSILON, MAX_SVD_ITERATIONS)
        .ok_or_else(overflow)?;
    let max_sv = svd.singular_values.max();
    let pinv = svd
        .pseudo_inverse(1e-15 * max_sv)
        .unwrap_or_else(|_| DMatrix::zeros(n, n));
    let w = pinv * x * f; // weights x dims
    if w.iter().any(|v| !v.is_finite()) {
        return Err(overflow());
    }
    Ok((0..w.ncols())
        .map(|d| w.column(d).iter().copied().collect())
        .collect())
}

/// The design matrix `z psi(z)` over the demonstration times.
pub(super) fn design_matrix(times: &[f64], n_weights: usize, params: &DmpParams) -> DMatrix<f64> {
    let (t0, t1) = (times[0], times[times.len() - 1]);
    let basis = Basis::new(n_weights, t1, t0, params.overlap, params.alpha_z);
    let mut x = DMatrix::zeros(n_weights, times.len());
    let mut act = vec![0.0; n_weights];
    for (j, &t) in times.iter().enumerate() {
        let z = phase(t, params.alpha_z, t1, t0);
        basis.activations(z, &mut act);
        for (i, a) in act.iter().enumerate() {
            x[(i, j)] = z * a;
        }
    }
    x
}

/// Checks a demonstration for fitting with `n_weights` basis functions.
pub(super) fn check_demo(demo: &Trajectory, n_weights: usize) -> Result<(), DmpError> {
    if n_weights < 2 {
        return Err(DmpError::Argument(format!(
            "a DMP needs at least 2 weights per dimension, got {n_weights}"
        )));
    }
    let max = crate::limits::DMP_WEIGHTS;
    if n_weights > max {
        return Err(DmpError::Argument(format!(
            "{n_weights} weights per dimension, more than a DMP may have ({max})"
        )));
    }
    if demo.times.len() < MIN_DEMO_ROWS {
        return Err(DmpError::Argument(format!(
            "a demonstration needs at least {MIN_DEMO_ROWS} samples, got {}",
            demo.times.len()
        )));
    }
    Ok(())
}

impl Dmp {
    /// Learns a DMP from a demonstration (times may start anywhere; they are taken relative to
    /// the first sample).
    pub fn fit(
        demo: &Trajectory,
        n_weights: usize,
        options: &FitOptions,
    ) -> Result<Self, DmpError> {
        check_demo(demo, n_weights)?;
        options.check()?;
        let p = options.params;
        let t0 = demo.times[0];
        let times: Vec<f64> = demo.times.iter().map(|t| t - t0).collect();
        let n = times.len();
        let dims = demo.dims();
        let exec = times[n - 1];
        let dt = gradient(&times);
        let start: Vec<f64> = demo.rows[0].clone();
        let goal: Vec<f64> = demo.rows[n - 1].clone();
        let amplitude: Option<Vec<f64>> = options
            .amplitude_scaling
            .then(|| start.iter().zip(&goal).map(|(s, g)| g - s).collect());
        let mut f = DMatrix::zeros(n, dims);
        for d in 0..dims {
            let y: Vec<f64> = demo.rows.iter().map(|r| r[d]).collect();
            let mut yd: Vec<f64> = gradient(&y).iter().zip(&dt).map(|(a, b)| a / b).collect();
            yd[n - 1] = 0.0;
            let mut ydd: Vec<f64> = gradient(&yd).iter().zip(&dt).map(|(a, b)| a / b).collect();
            ydd[n - 1] = 0.0;
            let scale = amplitude.as_ref().map_or(1.0, |a| amplitude_divisor(a[d]));
            for t in 0..n {
                let force =
                    exec * exec * ydd[t] - p.alpha_y * (p.beta_y * (goal[d] - y[t]) - yd[t] * exec);
                f[(t, d)] = force / scale;
            }
        }
        let x = design_matrix(&times, n_weights, &p);
        Ok(Self {
            format: DMP_FORMAT.to_string(),
            names: demo.names.clone(),
            execution_time: exec,
            params: p,
            weights: ridge(&x, &f, options.regularization)?,
            start,
            goal,
            amplitude,
        })
    }

    pub fn dims(&self) -> usize {
        self.names.len()
    }

    /// Checks a DMP read from a file.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != DMP_FORMAT {
            return Err(format!("format '{}' is not '{DMP_FORMAT}'", self.format));
        }
        let d = self.dims();
        if d == 0 || self.weights.len() != d || self.start.len() != d || self.goal.len() != d {
            return Err(format!(
                "names, weights, start and goal must all have {d} dimensions"
            ));
        }
        if self.amplitude.as_ref().is_some_and(|a| a.len() != d) {
            return Err(format!("amplitude must have {d} dimensions"));
        }
        let n = self.weights[0].len();
        if n < 2 || self.weights.iter().any(|w| w.len() != n) {
            return Err("every dimension needs the same number (>= 2) of weights".into());
        }
        let max = crate::limits::DMP_WEIGHTS;
        if n > max {
            return Err(format!(
                "{n} weights per dimension, more than a DMP may have ({max})"
            ));
        }
        self.params.check()?;
        let numbers = self
            .weights
            .iter()
            .flatten()
            .chain(&self.start)
            .chain(&self.goal);
        if !(self.execution_time > 0.0 && self.execution_time.is_finite())
            || numbers.into_iter().any(|v| !v.is_finite())
        {
            return Err("execution_time must be > 0 and every number finite".into());
        }
        Ok(())
    }

    /// Runs the DMP open loop from `start` to `goal` over `execution_time`, one RK4 step per
    /// `dt`: rows at t = 0, dt, 2 dt, ... up to the execution time (and one at the end time
    /// itself when it is not a multiple of `dt`).
    pub fn rollout(
        &self,
        start: &[f64],
        goal: &[f64],
        execution_time: f64,
        dt: f64,
    ) -> Result<Trajectory, DmpError> {
        let dims = self.dims();
        if start.len() != dims || goal.len() != dims {
            return Err(DmpError::Argument(format!(
                "start and goal need {dims} values ({}), got {} and {}",
                self.names.join(","),
                start.len(),
                goal.len()
            )));
        }
        if !(dt > 0.0 && dt.is_finite() && execution_time > 0.0 && execution_time.is_finite()) {
            return Err(DmpError::Argument(format!(
                "dt ({dt}) and the time ({execution_time}) must be > 0"
            )));
        }
        let max = crate::limits::TRAJECTORY_SAMPLES;
        if execution_time / dt > max as f64 {
            return Err(DmpError::Argument(format!(
                "{execution_time} s at dt {dt} s is more than {max} samples"
            )));
        }
        if start.iter().chain(goal).any(|v| !v.is_finite()) {
            return Err(DmpError::Argument(
                "start and goal must be finite numbers".into(),
            ));
        }
        let p = &self.params;
        let n_w = self.weights[0].len();
        let basis = Basis::new(n_w, execution_time, 0.0, p.overlap, p.alpha_z);
        let scale: Vec<f64> = match &self.amplitude {
            // The weights were learned per unit of movement; a dimension the demonstration did
            // not move keeps its shape as it was shown.
            Some(demo) => (0..dims)
                .map(|d| {
                    if demo[d].abs() < MIN_AMPLITUDE {
                        1.0
                    } else {
                        goal[d] - start[d]
                    }
                })
                .collect(),
            None => vec![1.0; dims],
        };
        let times = sample_times(execution_time, dt);
        let mut y = start.to_vec();
        let mut yd = vec![0.0; dims];
        let mut rows = Vec::with_capacity(times.len());
        rows.push(y.clone());
        let mut scratch = vec![0.0; n_w];
        let mut forces = [vec![0.0; dims], vec![0.0; dims], vec![0.0; dims]];
        let (mut k, mut c) = (
            [
                vec![0.0; dims],
                vec![0.0; dims],
                vec![0.0; dims],
                vec![0.0; dims],
            ],
            vec![0.0; dims],
        );
        let exec = execution_time;
        // A multiplication instead of four divisions per dimension and step.
        let inv_exec2 = 1.0 / (exec * exec);
        let acc = |y: f64, v: f64, g: f64, f: f64| {
            (p.alpha_y * (p.beta_y * (g - y) - exec * v) + f) * inv_exec2
        };
        // The forcing term at the end of one step is the one at the start of the next (their
        // times differ at most in the last bits, as i dt and (i - 1) dt + dt may).
        let mut carried: Option<(f64, Vec<f64>)> = None;
        for w in times.windows(2) {
            let (last_t, t) = (w[0], w[1]);
            let step = t - last_t;
            let half = 0.5 * step;
            // As movement_primitives does, the phase is taken at t, t + dt/2 and t + dt.
            for (k, at) in [t, t + half, t + step].into_iter().enumerate() {
                if k == 0
                    && let Some((carried_t, f)) = &carried
                    && (*carried_t - at).abs() <= 1e-12 * at.abs().max(1.0)
                {
                    forces[0].copy_from_slice(f);
                    continue;
                }
                basis.forcing(
                    phase(at, p.alpha_z, exec, 0.0),
                    &self.weights,
                    &mut scratch,
                    &mut forces[k],
                );
                forces[k].iter_mut().zip(&scale).for_each(|(v, s)| *v *= s);
            }
            match &mut carried {
                Some((ct, f)) => {
                    *ct = t + step;
                    f.copy_from_slice(&forces[2]);
                }
                None => carried = Some((t + step, forces[2].clone())),
            }
            for d in 0..dims {
                let c0 = yd[d];
                k[0][d] = acc(y[d], c0, goal[d], forces[0][d]);
                let c1 = yd[d] + half * k[0][d];
                k[1][d] = acc(y[d] + half * c0, c1, goal[d], forces[1][d]);
                let c2 = yd[d] + half * k[1][d];
                k[2][d] = acc(y[d] + half * c1, c2, goal[d], forces[1][d]);
                let c3 = yd[d] + step * k[2][d];
                k[3][d] = acc(y[d] + step * c2, c3, goal[d], forces[2][d]);
                c[d] = c3;
            }
            for d in 0..dims {
                y[d] += step * (yd[d] + step / 6.0 * (k[0][d] + k[1][d] + k[2][d]));
                yd[d] += step / 6.0 * (k[0][d] + 2.0 * k[1][d] + 2.0 * k[2][d] + k[3][d]);
            }
            rows.push(y.clone());
        }
        Ok(Trajectory {
            names: self.names.clone(),
            times,
            rows,
        })
    }
}

fn amplitude_divisor(a: f64) -> f64 {
    if a.abs() < MIN_AMPLITUDE { 1.0 } else { a }
}

/// `0, dt, 2 dt, ...` while not past `end` (with a little slack for rounding), then `end`
/// itself if the last sample falls short of it.
pub(crate) fn sample_times(end: f64, dt: f64) -> Vec<f64> {
    let n = (end / dt + 1e-9).floor() as usize;
    let mut times: Vec<f64> = (0..=n).map(|i| i as f64 * dt).collect();
    if end - times[n] > 1e-9 * dt.max(1.0) {
        times.push(end);
    }
    times
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo() -> Trajectory {
        let times: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
        let rows = times
            .iter()
            .map(|&t| vec![(2.0 * t).sin(), t * t, (3.0 * t).cos()])
            .collect();
        Trajectory {
            names: vec!["a".into(), "b".into(), "c".into()],
            times,
            rows,
        }
    }

    #[test]
    fn reproduces_the_demonstration_and_reaches_new_goals() {
        let d = demo();
        let dmp = Dmp::fit(&d, 20, &FitOptions::default()).unwrap();
        let out = dmp.rollout(&dmp.start, &dmp.goal, 1.0, 0.01).unwrap();
        assert_eq!(out.times.len(), 101);
        let err = out
            .rows
            .iter()
            .zip(&d.rows)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max);
        // movement_primitives reproduces this demonstration to 0.0542 (its end velocity is zeroed).
        assert!(err < 0.055, "max deviation from the demonstration {err}");
        let goal = [1.5, -0.5, 0.0];
        let out = dmp.rollout(&dmp.start, &goal, 2.0, 0.01).unwrap();
        let last = out.rows.last().unwrap();
        for (a, g) in last.iter().zip(goal) {
            assert!((a - g).abs() < 0.02, "{last:?} vs {goal:?}");
        }
        assert_eq!(*out.times.last().unwrap(), 2.0);
    }

    #[test]
    fn amplitude_scaling_mirrors_the_shape() {
        let d = demo();
        let options = FitOptions {
            amplitude_scaling: true,
            ..FitOptions::default()
        };
        let dmp = Dmp::fit(&d, 20, &options).unwrap();
        // To the demonstration's own goal it runs as the unscaled DMP does.
        let plain = Dmp::fit(&d, 20, &FitOptions::default()).unwrap();
        let scaled_run = dmp.rollout(&dmp.start, &dmp.goal, 1.0, 0.01).unwrap();
        let plain_run = plain.rollout(&plain.start, &plain.goal, 1.0, 0.01).unwrap();
        for (x, y) in scaled_run
            .rows
            .iter()
            .flatten()
            .zip(plain_run.rows.iter().flatten())
        {
            assert!((x - y).abs() < 1e-9, "{x} vs {y}");
        }
        // Half the movement: half the deviation from the start, everywhere.
        let half: Vec<f64> = dmp
            .start
            .iter()
            .zip(&dmp.goal)
            .map(|(s, g)| s + 0.5 * (g - s))
            .collect();
        let half_run = dmp.rollout(&dmp.start, &half, 1.0, 0.01).unwrap();
        for (a, b) in half_run.rows.iter().zip(&plain_run.rows) {
            for dim in 0..3 {
                let expected = dmp.start[dim] + 0.5 * (b[dim] - dmp.start[dim]);
                assert!(
                    (a[dim] - expected).abs() < 1e-9,
                    "dim {dim}: {} vs {expected}",
                    a[dim]
                );
            }
        }
        // Goal mirrored about the start: the shape mirrors too.
        let goal: Vec<f64> = dmp
            .start
            .iter()
            .zip(&dmp.goal)
            .map(|(s, g)| 2.0 * s - g)
            .collect();
        let out = dmp.rollout(&dmp.start, &goal, 1.0, 0.01).unwrap();
        let base = dmp.rollout(&dmp.start, &dmp.goal, 1.0, 0.01).unwrap();
        for (a, b) in out.rows.iter().zip(&base.rows) {
            for d in 0..2 {
                assert!((a[d] - dmp.start[d] + (b[d] - dmp.start[d])).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn sample_times_end_at_the_execution_time() {
        assert_eq!(sample_times(1.0, 0.25), vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(sample_times(0.3, 0.1).len(), 4);
        assert_eq!(sample_times(1.05, 0.5), vec![0.0, 0.5, 1.0, 1.05]);
        assert_eq!(gradient(&[1.0, 2.0, 4.0, 7.0]), vec![1.0, 1.5, 2.5, 3.0]);
    }

    #[test]
    fn bad_arguments_are_errors() {
        let d = demo();
        assert!(Dmp::fit(&d, 1, &FitOptions::default()).is_err());
        let short = Trajectory {
            names: d.names.clone(),
            times: vec![0.0, 1.0],
            rows: vec![vec![0.0; 3]; 2],
        };
        assert!(Dmp::fit(&short, 5, &FitOptions::default()).is_err());
        let dmp = Dmp::fit(&d, 5, &FitOptions::default()).unwrap();
        assert!(dmp.rollout(&[0.0], &dmp.goal, 1.0, 0.01).is_err());
        assert!(dmp.rollout(&dmp.start, &dmp.goal, 1.0, 0.0).is_err());
        assert!(
            dmp.rollout(&dmp.start, &[f64::NAN, 0.0, 0.0], 1.0, 0.01)
                .is_err()
        );
        assert!(dmp.validate().is_ok());
        let mut broken = dmp.clone();
        broken.weights.pop();
        assert!(broken.validate().is_err());
    }
}
