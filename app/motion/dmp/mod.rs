//! Dynamic Movement Primitives: discrete DMPs over any number of dimensions and Cartesian
//! DMPs for end-effector poses, learned from demonstrations.

mod cartesian;
mod demo;
mod discrete;
mod expneg;
mod forcing;

pub use cartesian::{
    CARTESIAN_DMP_FORMAT, CartesianDmp, Quat, quat_conj, quat_exp, quat_log, quat_mul,
    quat_normalize,
};
pub use demo::{DmpError, MIN_DEMO_ROWS, Trajectory};
pub use discrete::{DMP_FORMAT, Dmp, DmpParams, FitOptions};
pub use forcing::{Basis, canonical_alpha, phase};
