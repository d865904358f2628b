use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::print_json;
use crate::motion::robot::{IkOptions, JointKind, Robot, Shape};

#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// List the joints (type, limits), links and kinematic chains of a URDF.
    #[command(after_help = "Example:\n  sous robot info --urdf assets/robots/sous_arm.urdf --json")]
    Info {
        #[command(flatten)]
        urdf: UrdfArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Forward kinematics: the pose of every link (or one) for joint values.
    #[command(
        after_help = "Example:\n  sous robot fk --urdf assets/robots/sous_arm.urdf --joints joint2=-0.785,joint4=-2.356 --link grasp --json"
    )]
    Fk {
        #[command(flatten)]
        urdf: UrdfArgs,
        /// Joint values, name=value,...; joints not named stay at 0.
        #[arg(long, default_value = "")]
        joints: String,
        /// Only this link.
        #[arg(long)]
        link: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Inverse kinematics: joint values that put a link at a pose (damped least squares).
    #[command(
        after_help = "Example:\n  sous robot ik --urdf assets/robots/sous_arm.urdf --link grasp --pose 0.5,0,0.3,0,1,0,0 --json"
    )]
    Ik {
        #[command(flatten)]
        urdf: UrdfArgs,
        /// The link to place.
        #[arg(long)]
        link: String,
        /// Target pose in the root frame: x,y,z,qw,qx,qy,qz.
        #[arg(
            long,
            value_delimiter = ',',
            allow_negative_numbers = true,
            required = true
        )]
        pose: Vec<f64>,
        /// Where to start, name=value,... (default: the middle of every joint's limits).
        #[arg(long)]
        seed: Option<String>,
        /// Exit 1 when the pose is not reached within tolerance.
        #[arg(long)]
        strict: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Args)]
pub struct UrdfArgs {
    /// The URDF file.
    #[arg(long)]
    urdf: PathBuf,
    /// Folders in which to look for `package://` meshes (repeatable).
    #[arg(long = "package-path", value_name = "DIR")]
    package_paths: Vec<PathBuf>,
}

impl UrdfArgs {
    fn load(&self) -> anyhow::Result<Robot> {
        Ok(Robot::load(&self.urdf, &self.package_paths)?)
    }
}

fn matrix(pose: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = pose.to_homogeneous();
    let mut out = [[0.0; 4]; 4];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m[(r, c)];
        }
    }
    out
}

#[derive(Serialize)]
struct JointOut {
    name: String,
    kind: JointKind,
    parent: String,
    child: String,
    axis: [f64; 3],
    lower: Option<f64>,
    upper: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mimic: Option<String>,
}

#[derive(Serialize)]
struct InfoOut {
    name: String,
    /// None for a URDF without links (a pybullet deformable body).
    root: Option<String>,
    dof: usize,
    active_joints: Vec<String>,
    joints: Vec<JointOut>,
    links: Vec<String>,
    /// For each leaf link, the joints from the root to it.
    chains: BTreeMap<String, Vec<String>>,
    missing_meshes: Vec<String>,
}

pub fn run(cmd: RobotCommand) -> anyhow::Result<()> {
    match cmd {
        RobotCommand::Info { urdf, json } => {
            let robot = urdf.load()?;
            let link_name = |l: usize| robot.links[l].name.clone();
            let leaves: Vec<usize> = (0..robot.links.len())
                .filter(|&l| robot.joints.iter().all(|j| j.parent != l))
                .collect();
            let out = InfoOut {
                name: robot.name.clone(),
                root: robot.root.map(link_name),
                dof: robot.dof(),
                active_joints: robot
                    .active_joints()
                    .iter()
                    .map(|&j| robot.joints[j].name.clone())
                    .collect(),
                joints: robot
                    .joints
                    .iter()
                    .map(|j| JointOut {
                        name: j.name.clone(),
                        kind: j.kind,
                        parent: link_name(j.parent),
                        child: link_name(j.child),
                        axis: [j.axis.x, j.axis.y, j.axis.z],
                        lower: j.limits.map(|l| l.0),
                        upper: j.limits.map(|l| l.1),
                        mimic: j.mimic.map(|m| {
                            m.master.map_or_else(
                                || "(none)".to_string(),
                                |k| robot.joints[k].name.clone(),
                            )
                        }),
                    })
                    .collect(),
                links: robot.links.iter().map(|l| l.name.clone()).collect(),
                chains: leaves
                    .iter()
                    .map(|&l| {
                        (
                            link_name(l),
                            robot
                                .chain(l)
                                .iter()
                                .map(|&j| robot.joints[j].name.clone())
                                .collect(),
                        )
                    })
                    .collect(),
                missing_meshes: robot
                    .missing_meshes()
                    .iter()
                    .map(|(l, f)| format!("{l}: {f}"))
                    .collect(),
            };
            if json {
                return print_json(&out);
            }
            println!(
                "{}: {} links, {} joints, {} degrees of freedom, root '{}'",
                out.name,
                out.links.len(),
                out.joints.len(),
                out.dof,
                out.root.as_deref().unwrap_or("(none)")
            );
            for j in &out.joints {
                let limits = match (j.lower, j.upper) {
                    (Some(lo), Some(hi)) => format!("[{lo}, {hi}]"),
                    _ => "unlimited".into(),
                };
                let mimic = j
                    .mimic
                    .as_ref()
                    .map_or(String::new(), |m| format!(" mimics {m}"));
                let planned = if j.kind.is_planned() || j.kind == JointKind::Fixed {
                    ""
                } else {
                    " (shown at its origin; sous does not plan with it)"
                };
                println!(
                    "  {:<16} {:<10} {} -> {} {limits}{mimic}{planned}",
                    j.name,
                    format!("{:?}", j.kind).to_lowercase(),
                    j.parent,
                    j.child
                );
            }
            for m in &out.missing_meshes {
                println!("  mesh not found: {m}");
            }
            let meshes = robot
                .links
                .iter()
                .flat_map(|l| &l.visuals)
                .filter(|v| matches!(v.shape, Shape::Mesh { .. }))
                .count();
            if meshes > 0 {
                println!(
                    "  {meshes} mesh visuals, {} not found",
                    out.missing_meshes.len()
                );
            }
            Ok(())
        }
        RobotCommand::Fk {
            urdf,
            joints,
            link,
            json,
        } => {
            let robot = urdf.load()?;
            let q = robot.configuration(&joints)?;
            let poses = robot.forward(&q);
            let mut links = BTreeMap::new();
            match &link {
                Some(name) => {
                    let l = robot.link(name).ok_or_else(|| {
                        anyhow::anyhow!("{}: no link '{name}'", urdf.urdf.display())
                    })?;
                    links.insert(name.clone(), matrix(&poses[l]));
                }
                None => {
                    for (l, pose) in robot.links.iter().zip(&poses) {
                        links.insert(l.name.clone(), matrix(pose));
                    }
                }
            }
            if json {
                return print_json(&serde_json::json!({ "links": links }));
            }
            for (name, m) in &links {
                println!(
                    "{name}: xyz ({:.4}, {:.4}, {:.4})",
                    m[0][3], m[1][3], m[2][3]
                );
            }
            Ok(())
        }
        RobotCommand::Ik {
            urdf,
            link,
            pose,
            seed,
            strict,
            json,
        } => {
            let robot = urdf.load()?;
            let l = robot
                .link(&link)
                .ok_or_else(|| anyhow::anyhow!("{}: no link '{link}'", urdf.urdf.display()))?;
            if pose.len() != 7 || pose.iter().any(|v| !v.is_finite()) {
                anyhow::bail!("--pose needs 7 finite numbers x,y,z,qw,qx,qy,qz");
            }
            let rotation =
                UnitQuaternion::try_new(Quaternion::new(pose[3], pose[4], pose[5], pose[6]), 1e-9)
                    .ok_or_else(|| anyhow::anyhow!("--pose: the quaternion is zero"))?;
            let target =
                Isometry3::from_parts(Translation3::new(pose[0], pose[1], pose[2]), rotation);
            let start = match &seed {
                Some(text) => robot.configuration(text)?,
                None => robot
                    .active_joints()
                    .iter()
                    .map(|&j| {
                        robot.joints[j]
                            .limits
                            .map_or(0.0, |(lo, hi)| 0.5 * (lo + hi))
                    })
                    .collect(),
            };
            let solution =
                robot.inverse(l, &Vector3::zeros(), &target, &start, &IkOptions::default());
            let joints: BTreeMap<String, f64> = robot
                .active_joints()
                .iter()
                .zip(&solution.q)
                .map(|(&j, v)| (robot.joints[j].name.clone(), *v))
                .collect();
            let out = serde_json::json!({
                "joints": joints,
                "converged": solution.converged,
                "residual": {"position": solution.position_error, "orientation": solution.orientation_error},
                "iterations": solution.iterations,
            });
            if json {
                print_json(&out)?;
            } else {
                for (name, v) in &joints {
                    println!("{name} = {v:.6}");
                }
                println!(
                    "{}: position error {:.2e} m, orientation error {:.2e} rad",
                    if solution.converged {
                        "reached"
                    } else {
                        "not reached (best effort)"
                    },
                    solution.position_error,
                    solution.orientation_error
                );
            }
            if strict && !solution.converged {
                anyhow::bail!(
                    "the pose is not reachable for '{link}': best effort leaves {:.4} m and {:.4} rad",
                    solution.position_error,
                    solution.orientation_error
                );
            }
            Ok(())
        }
    }
}
