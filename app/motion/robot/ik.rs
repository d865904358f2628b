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
                    m.master
                        .and_then(|k| self.active_joints().iter().position(|&a| a == k)),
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
                JointKind::Fixed
                | JointKind::Floating
                | JointKind::Planar
                | JointKind::Spherical => continue,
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
            max_iterations: 100,
            position_tolerance: 1e-4,
            orientation_tolerance: 1e-3,
            damping: 0.01,
            null_space: true,
            restarts: 20,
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
    /// The limits of every active joint; continuous joints get one turn either way.
    pub fn active_limits(&self) -> Vec<(f64, f64)> {
        self.active_joints()
            .iter()
            .map(|&j| {
                self.joints[j]
                    .limits
                    .unwrap_or((-std::f64::consts::PI * 2.0, std::f64::consts::PI * 2.0))
            })
            .collect()
    }

    /// Which active joints move `link`: those on its chain (or mastering a mimic joint there).
    /// The others keep their seed values during IK.
    fn moving_joints(&self, link: usize) -> Vec<bool> {
        let chain = self.chain(link);
        self.active_joints()
            .iter()
            .map(|a| {
                chain
                    .iter()
                    .any(|&j| j == *a || self.joints[j].mimic.is_some_and(|m| m.master == Some(*a)))
            })
            .collect()
    }

    /// One Levenberg-Marquardt descent with error-dependent damping (Sugihara 2011):
    /// `dq = (J^T J + (E + bias) I)^-1 J^T e`, steps halved until the error falls, joints
    /// clamped to their limits.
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
        let moving = self.moving_joints(link);
        let error_at = |q: &[f64]| pose_error(&(self.forward(q)[link] * tool), target);
        let mut e = error_at(&q);
        let mut iterations = 0;
        loop {
            let (pe, oe) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
            let converged = pe < o.position_tolerance && oe < o.orientation_tolerance;
            if converged || iterations >= o.max_iterations {
                return IkSolution {
                    q,
                    position_error: pe,
                    orientation_error: oe,
                    converged,
                    iterations,
                };
            }
            iterations += 1;
            let mut j = self.jacobian(&q, link, point);
            for (c, m) in moving.iter().enumerate() {
                if !m {
                    j.column_mut(c).fill(0.0);
                }
            }
            let err = DVector::from_column_slice(e.as_slice());
            let energy = 0.5 * e.norm_squared();
            let mut h =
                j.transpose() * &j + DMatrix::identity(n, n) * (energy + o.damping * o.damping);
            let mut g = j.transpose() * err;
            for (c, m) in moving.iter().enumerate() {
                if !m {
                    h[(c, c)] = 1.0;
                    g[c] = 0.0;
                }
            }
            let Some(mut dq) = h.clone().cholesky().map(|ch| ch.solve(&g)) else {
                return IkSolution {
                    q,
                    position_error: pe,
                    orientation_error: oe,
                    converged: false,
                    iterations,
                };
            };
            if o.null_space && moving.iter().filter(|&&m| m).count() > 6 {
                // Spend the spare degree of freedom on moving towards the middle of the limits:
                // a pull projected onto the null space of the Jacobian.
                let pull = DVector::from_iterator(
                    n,
                    limits
                        .iter()
                        .zip(&q)
                        .zip(&moving)
                        .map(|(((lo, hi), v), m)| if *m { 0.5 * (lo + hi) - v } else { 0.0 }),
                );
                if let Ok(pinv) = j.clone().pseudo_inverse(1e-9) {
                    let projector = DMatrix::identity(n, n) - &pinv * &j;
                    dq += projector * pull * 0.05;
                }
            }
            // Joints at a limit that the step pushes further out are held still, and the step
            // is solved again for the others.
            let blocked: Vec<bool> = (0..n)
                .map(|c| {
                    moving[c]
                        && ((q[c] <= limits[c].0 + 1e-12 && dq[c] < 0.0)
                            || (q[c] >= limits[c].1 - 1e-12 && dq[c] > 0.0))
                })
                .collect();
            if blocked.iter().any(|&b| b) {
                for c in (0..n).filter(|&c| blocked[c]) {
                    h.row_mut(c).fill(0.0);
                    h.column_mut(c).fill(0.0);
                    h[(c, c)] = 1.0;
                    g[c] = 0.0;
                }
                if let Some(free) = h.cholesky().map(|ch| ch.solve(&g)) {
                    dq = free;
                }
            }
            let mut scale = 1.0;
            let mut improved = false;
            for _ in 0..6 {
                let trial: Vec<f64> = q
                    .iter()
                    .zip(dq.iter())
                    .zip(&limits)
                    .map(|((v, d), (lo, hi))| (v + scale * d).clamp(*lo, *hi))
                    .collect();
                let te = error_at(&trial);
                if te.norm_squared() < e.norm_squared() {
                    q = trial;
                    e = te;
                    improved = true;
                    break;
                }
                scale *= 0.5;
            }
            if !improved {
                // A local minimum (often at a joint limit): give up on this start.
                let (pe, oe) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
                return IkSolution {
                    q,
                    position_error: pe,
                    orientation_error: oe,
                    converged: false,
                    iterations,
                };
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
        let moving = self.moving_joints(link);
        for _ in 0..options.restarts {
            if best.converged {
                break;
            }
            let start: Vec<f64> = limits
                .iter()
                .zip(seed)
                .zip(&moving)
                .map(|(((lo, hi), s), m)| if *m { rng.random_range(*lo..=*hi) } else { *s })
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
