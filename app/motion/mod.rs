//! Motion: Dynamic Movement Primitives now; the robot, skills and the planner join here.

pub mod dmp;
pub mod robot;
