//! Motion: Dynamic Movement Primitives, the robot, and the skill library; the step planner
//! joins here.

pub mod dmp;
pub mod planner;
pub mod robot;
pub mod ros;
pub mod skills;
pub mod timing;
pub mod workbench;
