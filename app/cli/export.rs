//! `sous export`: a plan for the robot.

use std::path::PathBuf;

use anyhow::bail;
use clap::Subcommand;

use super::print_json;
use crate::motion::planner::Plan;
use crate::motion::robot::Robot;

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// A plan's joint trajectory for ROS 2 and other tools: trajectory.csv,
    /// joint_trajectory.yaml (trajectory_msgs/msg/JointTrajectory for `ros2 topic pub`),
    /// joint_trajectory.json and trajectory.mcap (that message in CDR on /joint_trajectory,
    /// the gripper's control_msgs/msg/GripperCommand on /gripper_command).
    #[command(
        after_help = "Examples:\n  sous export trajectory --plan plan.json --out robot/\n  \
sous export trajectory --plan plan.json --urdf assets/robots/sous_arm.urdf --out robot/\n\n\
Play it with ROS 2: `ros2 bag play robot/trajectory.mcap`, or\n\
`ros2 topic pub --once /arm_controller/joint_trajectory trajectory_msgs/msg/JointTrajectory \"$(cat robot/joint_trajectory.yaml)\"`."
    )]
    Trajectory {
        /// A plan written by `sous plan --out`.
        #[arg(long)]
        plan: PathBuf,
        /// The robot's URDF: its joints are checked against the plan's, and its root link is
        /// the header's frame_id.
        #[arg(long)]
        urdf: Option<PathBuf>,
        /// The header's frame_id (default: the URDF's root link, else the root link of the
        /// robot the plan was made for).
        #[arg(long)]
        frame_id: Option<String>,
        /// The folder to write into (created if needed).
        #[arg(long)]
        out: PathBuf,
        /// Print what was written as JSON.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: ExportCommand) -> anyhow::Result<()> {
    match cmd {
        ExportCommand::Trajectory {
            plan,
            urdf,
            frame_id,
            out,
            json,
        } => {
            let p = Plan::load(&plan)?;
            let mut frame = frame_id.clone().unwrap_or_else(|| p.frame_id.clone());
            if let Some(u) = &urdf {
                let robot = Robot::load(u, &[])?;
                let names: Vec<&str> = robot
                    .active_joints()
                    .iter()
                    .map(|&j| robot.joints[j].name.as_str())
                    .collect();
                if p.joints
                    .iter()
                    .map(String::as_str)
                    .ne(names.iter().copied())
                {
                    bail!(
                        "{}: the plan moves joints [{}] but {} has [{}]",
                        plan.display(),
                        p.joints.join(", "),
                        u.display(),
                        names.join(", ")
                    );
                }
                if frame_id.is_none()
                    && let Some(root) = robot.root
                {
                    frame = robot.links[root].name.clone();
                }
            }
            let done = crate::motion::ros::export(&p, &frame, &out)?;
            if json {
                return print_json(&done);
            }
            for f in &done.files {
                println!("wrote {}", f.display());
            }
            println!(
                "{} trajectory points, {} gripper commands",
                done.points, done.gripper_commands
            );
            Ok(())
        }
    }
}
