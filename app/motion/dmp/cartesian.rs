//! Cartesian DMPs (Ude et al. 2014) for end-effector poses: a discrete DMP for the position
//! and a unit-quaternion DMP for the orientation, in the formulation of movement_primitives'
//! `CartesianDMP` (orientation integrated with Euler steps of at most 1 ms).

use serde::{Deserialize, Serialize};

use super::demo::{DmpError, Trajectory};
use super::discrete::{Dmp, DmpParams, FitOptions, check_demo, design_matrix, gradient, ridge};
use super::forcing::{Basis, phase};
use nalgebra::DMatrix;

/// The `format` of Cartesian DMP files.
pub const CARTESIAN_DMP_FORMAT: &str = "sous.cartesian-dmp/1";
/// The internal integration step of the orientation.
const INT_DT: f64 = 0.001;

/// A unit quaternion `(w, x, y, z)`.
pub type Quat = [f64; 4];

/// The Hamilton product `a * b`.
pub fn quat_mul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - (a[1] * b[1] + a[2] * b[2] + a[3] * b[3]),
        a[0] * b[1] + b[0] * a[1] + (a[2] * b[3] - a[3] * b[2]),
        a[0] * b[2] + b[0] * a[2] + (a[3] * b[1] - a[1] * b[3]),
        a[0] * b[3] + b[0] * a[3] + (a[1] * b[2] - a[2] * b[1]),
    ]
}

pub fn quat_conj(q: &Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

fn norm3(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// `q / |q|` (a zero quaternion stays zero).
pub fn quat_normalize(q: &Quat) -> Quat {
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n == 0.0 {
        *q
    } else {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    }
}

/// The rotation vector (axis times angle, angle in [0, pi]) of a quaternion: the logarithm map.
pub fn quat_log(q: &Quat) -> [f64; 3] {
    let q = quat_normalize(q);
    let p = [q[1], q[2], q[3]];
    let p_norm = norm3(&p);
    if p_norm < f64::EPSILON {
        return [0.0; 3];
    }
    let mut axis = [p[0] / p_norm, p[1] / p_norm, p[2] / p_norm];
    let two_pi = 2.0 * std::f64::consts::PI;
    let raw = 2.0 * p_norm.atan2(q[0]);
    let mut angle = raw - (((raw + std::f64::consts::PI) / two_pi).ceil() - 1.0) * two_pi;
    if angle == 0.0 {
        return [0.0; 3];
    }
    if angle < 0.0 {
        angle = -angle;
        axis = [-axis[0], -axis[1], -axis[2]];
    }
    if angle == std::f64::consts::PI {
        let first = axis.iter().copied().find(|a| *a != 0.0).unwrap_or(0.0);
        if first < 0.0 {
            axis = [-axis[0], -axis[1], -axis[2]];
        }
    }
    [axis[0] * angle, axis[1] * angle, axis[2] * angle]
}

/// The quaternion of a rotation vector: the exponential map.
pub fn quat_exp(v: &[f64; 3]) -> Quat {
    let angle = norm3(v);
    if angle == 0.0 {
        return [1.0, 0.0, 0.0, 0.0];
    }
    let (s, c) = (0.5 * angle).sin_cos();
    [c, s * v[0] / angle, s * v[1] / angle, s * v[2] / angle]
}

/// A learned Cartesian DMP: columns x, y, z, qw, qx, qy, qz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CartesianDmp {
    pub format: String,
    pub names: Vec<String>,
    pub execution_time: f64,
    pub params: DmpParams,
    pub position_weights: Vec<Vec<f64>>,
    /// With amplitude scaling, the demonstration's position `g - y0` (see [`Dmp::amplitude`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_amplitude: Option<Vec<f64>>,
    pub rotation_weights: Vec<Vec<f64>>,
    /// The start pose, x y z qw qx qy qz.
    pub start: Vec<f64>,
    /// The goal pose, x y z qw qx qy qz.
    pub goal: Vec<f64>,
}

fn quat_of(pose: &[f64]) -> Quat {
    quat_normalize(&[pose[3], pose[4], pose[5], pose[6]])
}

impl CartesianDmp {
    /// Learns a Cartesian DMP from a pose demonstration (7 columns: position, then a unit
    /// quaternion w, x, y, z). Amplitude scaling, when asked for, applies to the position.
    pub fn fit(
        demo: &Trajectory,
        n_weights: usize,
        options: &FitOptions,
    ) -> Result<Self, DmpError> {
        check_demo(demo, n_weights)?;
        options.check()?;
        if demo.dims() != 7 {
            return Err(DmpError::Argument(format!(
                "a Cartesian demonstration has 7 columns after t (x, y, z, qw, qx, qy, qz), found {}",
                demo.dims()
            )));
        }
        let position = Trajectory {
            names: demo.names[..3].to_vec(),
            times: demo.times.clone(),
            rows: demo.rows.iter().map(|r| r[..3].to_vec()).collect(),
        };
        let pos = Dmp::fit(&position, n_weights, options)?;
        let p = options.params;
        let t0 = demo.times[0];
        let times: Vec<f64> = demo.times.iter().map(|t| t - t0).collect();
        let n = times.len();
        let exec = times[n - 1];
        let dt = gradient(&times);
        let quats: Vec<Quat> = demo.rows.iter().map(|r| quat_of(r)).collect();
        // Angular velocity: central differences on the quaternion path.
        let mut yd: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let (a, b, div) = match i {
                    0 => (1, 0, 1.0),
                    _ if i == n - 1 => (n - 1, n - 2, 1.0),
                    _ => (i + 1, i - 1, 2.0),
                };
                let v = quat_log(&quat_mul(&quats[a], &quat_conj(&quats[b])));
                [v[0] / div / dt[i], v[1] / div / dt[i], v[2] / div / dt[i]]
            })
            .collect();
        yd[n - 1] = [0.0; 3];
        let goal = quats[n - 1];
        let mut f = DMatrix::zeros(n, 3);
        for d in 0..3 {
            let v: Vec<f64> = yd.iter().map(|w| w[d]).collect();
            let mut ydd: Vec<f64> = gradient(&v).iter().zip(&dt).map(|(a, b)| a / b).collect();
            ydd[n - 1] = 0.0;
            for t in 0..n {
                let err = quat_log(&quat_mul(&goal, &quat_conj(&quats[t])));
                f[(t, d)] =
                    exec * exec * ydd[t] - p.alpha_y * (p.beta_y * err[d] - exec * yd[t][d]);
            }
        }
        let x = design_matrix(&times, n_weights, &p);
        let mut start = pos.start.clone();
        start.extend_from_slice(&quats[0]);
        let mut goal_pose = pos.goal.clone();
        goal_pose.extend_from_slice(&goal);
        Ok(Self {
            format: CARTESIAN_DMP_FORMAT.to_string(),
            names: demo.names.clone(),
            execution_time: exec,
            params: p,
            position_weights: pos.weights,
            position_amplitude: pos.amplitude,
            rotation_weights: ridge(&x, &f, options.regularization)?,
            start,
            goal: goal_pose,
        })
    }

    /// Checks a Cartesian DMP read from a file.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != CARTESIAN_DMP_FORMAT {
            return Err(format!(
                "format '{}' is not '{CARTESIAN_DMP_FORMAT}'",
                self.format
            ));
        }
        if self.names.len() != 7 || self.start.len() != 7 || self.goal.len() != 7 {
            return Err("names, start and goal must have 7 values (x y z qw qx qy qz)".into());
        }
        self.position_dmp().validate()?;
        let n = self.position_weights[0].len();
        if self.rotation_weights.len() != 3 || self.rotation_weights.iter().any(|w| w.len() != n) {
            return Err(format!("rotation_weights must be 3 rows of {n}"));
        }
        if self
            .rotation_weights
            .iter()
            .flatten()
            .chain(&self.start)
            .chain(&self.goal)
            .any(|v| !v.is_finite())
        {
            return Err("every number must be finite".into());
        }
        Ok(())
    }

    fn position_dmp(&self) -> Dmp {
        Dmp {
            format: super::discrete::DMP_FORMAT.to_string(),
            names: self.names[..3.min(self.names.len())].to_vec(),
            execution_time: self.execution_time,
            params: self.params,
            weights: self.position_weights.clone(),
            start: self.start[..3.min(self.start.len())].to_vec(),
            goal: self.goal[..3.min(self.goal.len())].to_vec(),
            amplitude: self.position_amplitude.clone(),
        }
    }

    /// Runs the DMP from a start pose to a goal pose (7 values each) over `execution_time`.
    pub fn rollout(
        &self,
        start: &[f64],
        goal: &[f64],
        execution_time: f64,
        dt: f64,
    ) -> Result<Trajectory, DmpError> {
        if start.len() != 7 || goal.len() != 7 {
            return Err(DmpError::Argument(format!(
                "start and goal poses need 7 values (x,y,z,qw,qx,qy,qz), got {} and {}",
                start.len(),
                goal.len()
            )));
        }
        let positions = self
            .position_dmp()
            .rollout(&start[..3], &goal[..3], execution_time, dt)?;
        let (q_start, q_goal) = (quat_of(start), quat_of(goal));
        if q_start.iter().chain(&q_goal).all(|v| *v == 0.0) {
            return Err(DmpError::Argument(
                "the start and goal quaternions must not be zero".into(),
            ));
        }
        let p = &self.params;
        let n_w = self.rotation_weights[0].len();
        let basis = Basis::new(n_w, execution_time, 0.0, p.overlap, p.alpha_z);
        let exec = execution_time;
        let mut q = q_start;
        let mut w = [0.0f64; 3];
        let mut scratch = vec![0.0; n_w];
        let mut f = [0.0; 3];
        let mut rows = Vec::with_capacity(positions.times.len());
        let push = |q: &Quat, i: usize, rows: &mut Vec<Vec<f64>>| {
            let mut row = positions.rows[i].clone();
            row.extend_from_slice(q);
            rows.push(row);
        };
        push(&q, 0, &mut rows);
        for (i, pair) in positions.times.windows(2).enumerate() {
            let (last_t, t) = (pair[0], pair[1]);
            let mut current_t = last_t;
            while current_t < t {
                let step = if t - current_t < INT_DT {
                    t - current_t
                } else {
                    INT_DT
                };
                current_t += step;
                basis.forcing(
                    phase(current_t, p.alpha_z, exec, 0.0),
                    &self.rotation_weights,
                    &mut scratch,
                    &mut f,
                );
                let err = quat_log(&quat_mul(&q_goal, &quat_conj(&q)));
                for d in 0..3 {
                    let acc =
                        (p.alpha_y * (p.beta_y * err[d] - exec * w[d]) + f[d]) / (exec * exec);
                    w[d] += step * acc;
                }
                q = quat_mul(&quat_exp(&[step * w[0], step * w[1], step * w[2]]), &q);
            }
            push(&q, i + 1, &mut rows);
        }
        Ok(Trajectory {
            names: self.names.clone(),
            times: positions.times,
            rows,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_and_exp_are_inverse() {
        for v in [[0.1, -0.2, 0.3], [1.0, 0.5, -2.0], [0.0, 0.0, 3.0]] {
            let back = quat_log(&quat_exp(&v));
            for (a, b) in back.iter().zip(v) {
                assert!((a - b).abs() < 1e-12, "{back:?} vs {v:?}");
            }
        }
        assert_eq!(quat_log(&[1.0, 0.0, 0.0, 0.0]), [0.0; 3]);
        // The angle is kept in [0, pi]: q and -q give the same rotation vector.
        let q = quat_exp(&[0.0, 0.0, 2.0]);
        let neg = [-q[0], -q[1], -q[2], -q[3]];
        let (a, b) = (quat_log(&q), quat_log(&neg));
        assert!((a[2] - b[2]).abs() < 1e-12);
    }

    #[test]
    fn reaches_a_new_pose() {
        let times: Vec<f64> = (0..=100).map(|i| i as f64 / 100.0).collect();
        let rows: Vec<Vec<f64>> = times
            .iter()
            .map(|&t| {
                let q = quat_exp(&[0.0, 0.0, 1.2 * t]);
                vec![
                    0.3 + 0.1 * t,
                    0.2 * (3.0 * t).sin(),
                    0.5 - 0.2 * t,
                    q[0],
                    q[1],
                    q[2],
                    q[3],
                ]
            })
            .collect();
        let names = ["x", "y", "z", "qw", "qx", "qy", "qz"]
            .map(String::from)
            .to_vec();
        let demo = Trajectory { names, times, rows };
        let dmp = CartesianDmp::fit(&demo, 15, &FitOptions::default()).unwrap();
        assert!(dmp.validate().is_ok());
        let qg = quat_exp(&[0.4, 0.0, -0.8]);
        let goal = [0.5, -0.1, 0.3, qg[0], qg[1], qg[2], qg[3]];
        let out = dmp.rollout(&dmp.start, &goal, 2.0, 0.01).unwrap();
        let last = out.rows.last().unwrap();
        for d in 0..3 {
            assert!((last[d] - goal[d]).abs() < 0.02, "{last:?}");
        }
        let q_end: Quat = [last[3], last[4], last[5], last[6]];
        let err = quat_log(&quat_mul(&qg, &quat_conj(&q_end)));
        assert!(norm3(&err) < 0.02, "orientation error {err:?}");
        for row in &out.rows {
            let n: f64 = row[3..].iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!((n - 1.0).abs() < 1e-9, "quaternions stay unit");
        }
    }
}
