//! The Jacobian and damped-least-squares inverse kinematics (position and orientation, joint
//! limits honoured, an optional null-space pull towards the middle of the limits).

use nalgebra::{DMatrix, DVector, Isometry3, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::model::{JointKind, Robot};

impl Robot {
    /// The geometric Jacobian (6 x dof: linear rows, then angular) of a point fixed to `link`
    /// (given in the link's frame), in the root frame.
    pub fn jacobian(&self, q: &[f64], link: usize, point: &Vector3<f64>) -> DMatrix<f64> {
        let poses = self.forward(q);
        let p = poses[link] * nalgebra::Point3::from(*point);
        let mut jac = DMatrix::zeros(6, self.dof());
        for j in self.chain(link) {
            let joint = &self.joints[j];
            let (column, scale) = match joint.mimic {
                Some(m) => (
                    self.active_joints().iter().position(|&a| a == m.master),
                    m.multiplier,
                ),
                None => (self.active_joints().iter().position(|&a| a == j), 1.0),
            };
            let Some(c) = column else { continue };
            let frame = poses[joint.parent] * joint.origin;
            let z = frame.rotation * joint.axis.into_inner();
            let (lin, ang) = match joint.kind {
                JointKind::Revolute | JointKind::Continuous => {
                    (z.cross(&(p.coords - frame.translation.vector)), z)
                }
                JointKind::Prismatic => (z, Vector3::zeros()),
                JointKind::Fixed => continue,
            };
            for r in 0..3 {
                jac[(r, c)] += scale * lin[r];
                jac[(r + 3, c)] += scale * ang[r];
            }
        }
        jac
    }
}

/// Settings of [`Robot::inverse`].
#[derive(Debug, Clone, Copy)]
pub struct IkOptions {
    pub max_iterations: usize,
    /// Position tolerance in metres.
    pub position_tolerance: f64,
    /// Orientation tolerance in radians.
    pub orientation_tolerance: f64,
    /// Damping of the least-squares step.
    pub damping: f64,
    /// Pull redundant joints towards the middle of their limits (for more than 6 joints).
    pub null_space: bool,
    /// Further tries from random configurations when the seed does not converge.
    pub restarts: usize,
    /// Seed of the random restarts.
    pub rng_seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            max_iterations: 300,
            position_tolerance: 1e-4,
            orientation_tolerance: 1e-3,
            damping: 0.02,
            null_space: true,
            restarts: 10,
            rng_seed: 7,
        }
    }
}

/// The outcome of an IK solve: the best configuration found and how far it is from the target.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IkSolution {
    pub q: Vec<f64>,
    pub position_error: f64,
    pub orientation_error: f64,
    pub converged: bool,
    pub iterations: usize,
}

/// Position and orientation error (rotation vector) from `current` to `target`.
fn pose_error(current: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

impl Robot {
    /// Limits of an active joint, or a wide range for continuous joints.
    fn active_limits(&self) -> Vec<(f64, f64)> {
        self.active_joints()
            .iter()
            .map(|&j| {
                self.joints[j]
                    .limits
                    .unwrap_or((-std::f64::consts::PI * 2.0, std::f64::consts::PI * 2.0))
            })
            .collect()
    }

    fn solve_from(
        &self,
        link: usize,
        point: &Vector3<f64>,
        target: &Isometry3<f64>,
        seed: &[f64],
        o: &IkOptions,
    ) -> IkSolution {
        let limits = self.active_limits();
        let n = self.dof();
        let mut q: Vec<f64> = seed
            .iter()
            .zip(&limits)
            .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
            .collect();
        let tool = Isometry3::translation(point.x, point.y, point.z);
        let mut iterations = 0;
        loop {
            let pose = self.forward(&q)[link] * tool;
            let e = pose_error(&pose, target);
            let (pe, oe) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
            if (pe < o.position_tolerance && oe < o.orientation_tolerance)
                || iterations >= o.max_iterations
            {
                return IkSolution {
                    q,
                    position_error: pe,
                    orientation_error: oe,
                    converged: pe < o.position_tolerance && oe < o.orientation_tolerance,
                    iterations,
                };
            }
            iterations += 1;
            let j = self.jacobian(&q, link, point);
            let jjt = &j * j.transpose() + DMatrix::identity(6, 6) * (o.damping * o.damping);
            let Some(inv) = jjt.try_inverse() else {
                continue;
            };
            let pinv = j.transpose() * inv;
            let err = DVector::from_column_slice(e.as_slice());
            let mut dq = &pinv * err;
            if o.null_space && n > 6 {
                let mid = DVector::from_iterator(
                    n,
                    limits
                        .iter()
                        .zip(&q)
                        .map(|((lo, hi), v)| 0.5 * (lo + hi) - v),
                );
                let projector = DMatrix::identity(n, n) - &pinv * &j;
                dq += projector * mid * 0.1;
            }
            // Keep steps small so the linearisation holds.
            let norm = dq.norm();
            if norm > 0.3 {
                dq *= 0.3 / norm;
            }
            for (i, v) in q.iter_mut().enumerate() {
                *v = (*v + dq[i]).clamp(limits[i].0, limits[i].1);
            }
        }
    }

    /// Joint values that put the point `point` of `link` at `target` (root frame). Starts from
    /// `seed`, then from random configurations (a fixed RNG seed) until one converges; returns
    /// the best effort with its residual when none does.
    pub fn inverse(
        &self,
        link: usize,
        point: &Vector3<f64>,
        target: &Isometry3<f64>,
        seed: &[f64],
        options: &IkOptions,
    ) -> IkSolution {
        let mut best = self.solve_from(link, point, target, seed, options);
        let limits = self.active_limits();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(options.rng_seed);
        for _ in 0..options.restarts {
            if best.converged {
                break;
            }
            let start: Vec<f64> = limits
                .iter()
                .map(|(lo, hi)| rng.random_range(*lo..=*hi))
                .collect();
            let attempt = self.solve_from(link, point, target, &start, options);
            let score = |s: &IkSolution| s.position_error + 0.1 * s.orientation_error;
            if attempt.converged || score(&attempt) < score(&best) {
                let iterations = best.iterations + attempt.iterations;
                best = IkSolution {
                    iterations,
                    ..attempt
                };
            }
        }
        best
    }
}
