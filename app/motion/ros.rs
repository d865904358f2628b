//! A plan as ROS 2 plays it: a `trajectory_msgs/msg/JointTrajectory` (positions, velocities,
//! accelerations, time from start; the URDF's joint names) as the YAML that `ros2 topic pub`
//! takes and as JSON, and an MCAP file holding that message (ros2msg schema, CDR encoding)
//! with the gripper's commands (`control_msgs/msg/GripperCommand`) on a second topic.
//!
//! Velocities and accelerations are those of the planned motion: second-order finite
//! differences over the plan's own full-precision samples (which are spaced unevenly where the
//! planner slowed a segment down), at rest at the start and the end.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::planner::Plan;
use crate::fsutil::{self, AtomicOptions, FileError};

/// The topic of the joint trajectory in the MCAP file.
pub const TRAJECTORY_TOPIC: &str = "/joint_trajectory";
/// The topic of the gripper commands in the MCAP file.
pub const GRIPPER_TOPIC: &str = "/gripper_command";

/// `builtin_interfaces/msg/Time` and `Duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Stamp {
    pub sec: i32,
    pub nanosec: u32,
}

impl Stamp {
    /// A time in seconds, to the nanosecond.
    pub fn from_secs(t: f64) -> Self {
        let ns = (t.max(0.0) * 1e9).round() as i64;
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    fn nanos(self) -> u64 {
        self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Header {
    pub stamp: Stamp,
    pub frame_id: String,
}

/// `trajectory_msgs/msg/JointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryPoint {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub accelerations: Vec<f64>,
    pub effort: Vec<f64>,
    pub time_from_start: Stamp,
}

/// `trajectory_msgs/msg/JointTrajectory`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointTrajectory {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub points: Vec<TrajectoryPoint>,
}

/// `control_msgs/msg/GripperCommand`, at a time of the plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GripperCommand {
    pub at: Stamp,
    /// Finger opening in metres (0 closed).
    pub position: f64,
    /// 0: no limit.
    pub max_effort: f64,
}

use super::timing::derivative;

impl JointTrajectory {
    /// The plan's arm trajectory: the arm's joints only (an arm controller refuses joints it
    /// does not drive; the fingers are the gripper's commands, [`gripper_commands`]);
    /// `frame_id` is the robot's root link.
    pub fn from_plan(plan: &Plan, frame_id: &str) -> Self {
        let t: Vec<f64> = plan.trajectory.iter().map(|s| s.t).collect();
        let arm: Vec<usize> = (0..plan.joints.len())
            .filter(|&j| !plan.gripper_joints.contains(&plan.joints[j]))
            .collect();
        let mut pos = vec![vec![0.0; arm.len()]; t.len()];
        let mut vel = vec![vec![0.0; arm.len()]; t.len()];
        let mut acc = vec![vec![0.0; arm.len()]; t.len()];
        for (c, &j) in arm.iter().enumerate() {
            let y: Vec<f64> = plan.trajectory.iter().map(|s| s.q[j]).collect();
            let v = derivative(&t, &y);
            let a = derivative(&t, &v);
            for i in 0..t.len() {
                pos[i][c] = y[i];
                vel[i][c] = v[i];
                acc[i][c] = a[i];
            }
        }
        let t0 = t.first().copied().unwrap_or(0.0);
        Self {
            header: Header {
                stamp: Stamp { sec: 0, nanosec: 0 },
                frame_id: frame_id.into(),
            },
            joint_names: arm.iter().map(|&j| plan.joints[j].clone()).collect(),
            points: plan
                .trajectory
                .iter()
                .enumerate()
                .map(|(i, s)| TrajectoryPoint {
                    positions: pos[i].clone(),
                    velocities: vel[i].clone(),
                    accelerations: acc[i].clone(),
                    effort: Vec::new(),
                    time_from_start: Stamp::from_secs(s.t - t0),
                })
                .collect(),
        }
    }

    /// The message as YAML for `ros2 topic pub TOPIC trajectory_msgs/msg/JointTrajectory`.
    pub fn to_yaml(&self) -> String {
        let list = |v: &[f64]| {
            let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
            format!("[{}]", items.join(", "))
        };
        let mut out = format!(
            "header:\n  stamp:\n    sec: {}\n    nanosec: {}\n  frame_id: '{}'\njoint_names: [{}]\npoints:\n",
            self.header.stamp.sec,
            self.header.stamp.nanosec,
            self.header.frame_id.replace('\'', "''"),
            self.joint_names
                .iter()
                .map(|n| format!("'{}'", n.replace('\'', "''")))
                .collect::<Vec<_>>()
                .join(", ")
        );
        for p in &self.points {
            out.push_str(&format!(
                "- positions: {}\n  velocities: {}\n  accelerations: {}\n  effort: []\n  time_from_start:\n    sec: {}\n    nanosec: {}\n",
                list(&p.positions),
                list(&p.velocities),
                list(&p.accelerations),
                p.time_from_start.sec,
                p.time_from_start.nanosec
            ));
        }
        out
    }

    /// The message in CDR (little endian, with its encapsulation header).
    pub fn to_cdr(&self) -> Vec<u8> {
        let mut c = Cdr::new();
        c.header(&self.header);
        c.u32(self.joint_names.len() as u32);
        for n in &self.joint_names {
            c.string(n);
        }
        c.u32(self.points.len() as u32);
        for p in &self.points {
            for v in [&p.positions, &p.velocities, &p.accelerations, &p.effort] {
                c.f64s(v);
            }
            c.i32(p.time_from_start.sec);
            c.u32(p.time_from_start.nanosec);
        }
        c.bytes
    }
}

/// The gripper's commands: the opening at the start, then each new target the fingers move to.
pub fn gripper_commands(plan: &Plan) -> Vec<GripperCommand> {
    let s = &plan.trajectory;
    let Some(first) = s.first() else {
        return Vec::new();
    };
    let t0 = first.t;
    let mut out = vec![GripperCommand {
        at: Stamp::from_secs(0.0),
        position: first.gripper,
        max_effort: 0.0,
    }];
    let mut i = 1;
    while i < s.len() {
        if (s[i].gripper - s[i - 1].gripper).abs() > 1e-12 {
            // A move: from the sample before it to where the fingers come to rest.
            let start = s[i - 1].t;
            let rising = s[i].gripper > s[i - 1].gripper;
            let mut k = i;
            while k + 1 < s.len() {
                let step = s[k + 1].gripper - s[k].gripper;
                if step.abs() <= 1e-12 || (step > 0.0) != rising {
                    break;
                }
                k += 1;
            }
            out.push(GripperCommand {
                at: Stamp::from_secs(start - t0),
                position: s[k].gripper,
                max_effort: 0.0,
            });
            i = k + 1;
        } else {
            i += 1;
        }
    }
    out
}

impl GripperCommand {
    fn to_cdr(&self) -> Vec<u8> {
        let mut c = Cdr::new();
        c.f64(self.position);
        c.f64(self.max_effort);
        c.bytes
    }
}

/// A CDR (XCDR1, little endian) writer: each primitive aligned to its size from the start of
/// the payload, after the 4-byte encapsulation header.
struct Cdr {
    bytes: Vec<u8>,
}

impl Cdr {
    fn new() -> Self {
        Self {
            bytes: vec![0x00, 0x01, 0x00, 0x00],
        }
    }
    fn align(&mut self, n: usize) {
        while !(self.bytes.len() - 4).is_multiple_of(n) {
            self.bytes.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.bytes.extend_from_slice(s.as_bytes());
        self.bytes.push(0);
    }
    fn header(&mut self, h: &Header) {
        self.i32(h.stamp.sec);
        self.u32(h.stamp.nanosec);
        self.string(&h.frame_id);
    }
}

/// The ros2msg schema of `trajectory_msgs/msg/JointTrajectory` with its dependencies, as
/// `ros2 bag` writes it into MCAP files.
pub const JOINT_TRAJECTORY_SCHEMA: &str = "std_msgs/Header header
string[] joint_names
JointTrajectoryPoint[] points
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: trajectory_msgs/JointTrajectoryPoint
float64[] positions
float64[] velocities
float64[] accelerations
float64[] effort
builtin_interfaces/Duration time_from_start
================================================================================
MSG: builtin_interfaces/Duration
int32 sec
uint32 nanosec
";

/// The ros2msg schema of `control_msgs/msg/GripperCommand`.
pub const GRIPPER_COMMAND_SCHEMA: &str = "float64 position
float64 max_effort
";

/// Writes the MCAP file: the trajectory once at time 0, the gripper commands at their times.
pub fn write_mcap<W: Write + Seek>(
    out: W,
    trajectory: &JointTrajectory,
    gripper: &[GripperCommand],
) -> Result<(), mcap::McapError> {
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .profile("ros2")
        .create(out)?;
    let none = BTreeMap::new();
    let traj_schema = w.add_schema(
        "trajectory_msgs/msg/JointTrajectory",
        "ros2msg",
        JOINT_TRAJECTORY_SCHEMA.as_bytes(),
    )?;
    let traj = w.add_channel(traj_schema, TRAJECTORY_TOPIC, "cdr", &none)?;
    let grip_schema = w.add_schema(
        "control_msgs/msg/GripperCommand",
        "ros2msg",
        GRIPPER_COMMAND_SCHEMA.as_bytes(),
    )?;
    let grip = w.add_channel(grip_schema, GRIPPER_TOPIC, "cdr", &none)?;
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: traj,
            sequence: 0,
            log_time: 0,
            publish_time: 0,
        },
        &trajectory.to_cdr(),
    )?;
    for (i, g) in gripper.iter().enumerate() {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: grip,
                sequence: i as u32,
                log_time: g.at.nanos(),
                publish_time: g.at.nanos(),
            },
            &g.to_cdr(),
        )?;
    }
    w.finish()?;
    Ok(())
}

/// What [`export`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct Exported {
    pub files: Vec<PathBuf>,
    pub points: usize,
    pub gripper_commands: usize,
}

/// Writes `trajectory.csv`, `joint_trajectory.yaml`, `joint_trajectory.json` and
/// `trajectory.mcap` into `dir` (created if needed), each atomically.
pub fn export(plan: &Plan, frame_id: &str, dir: &Path) -> Result<Exported, FileError> {
    let output = crate::fsutil::OutputDir::create(dir)?;
    let trajectory = JointTrajectory::from_plan(plan, frame_id);
    let gripper = gripper_commands(plan);
    let json = serde_json::json!({
        "topic": TRAJECTORY_TOPIC,
        "type": "trajectory_msgs/msg/JointTrajectory",
        "message": trajectory,
        "gripper": {
            "topic": GRIPPER_TOPIC,
            "type": "control_msgs/msg/GripperCommand",
            "commands": gripper,
        },
    });
    let files = [
        ("trajectory.csv", plan.to_csv().into_bytes()),
        ("joint_trajectory.yaml", trajectory.to_yaml().into_bytes()),
        (
            "joint_trajectory.json",
            serde_json::to_vec_pretty(&json).unwrap_or_default(),
        ),
    ];
    let mut written = Vec::new();
    for (name, bytes) in files {
        let path = dir.join(name);
        fsutil::write_atomic(&path, &bytes, AtomicOptions::default())?;
        written.push(path);
    }
    let path = dir.join("trajectory.mcap");
    let mut file = fsutil::AtomicFile::create(&path)?;
    write_mcap(std::io::BufWriter::new(file.file()), &trajectory, &gripper)
        .map_err(|e| FileError::new(&path, "cannot write", std::io::Error::other(e.to_string())))?;
    file.commit(AtomicOptions::default())?;
    written.push(path);
    output.keep();
    Ok(Exported {
        files: written,
        points: trajectory.points.len(),
        gripper_commands: gripper.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_each_primitive_to_its_size() {
        let mut c = Cdr::new();
        c.string("ab");
        c.f64(1.0);
        // header 4, len 4, "ab\0" 3, pad to 8 after the header: 1, then the double.
        assert_eq!(c.bytes.len(), 4 + 4 + 3 + 1 + 8);
        assert_eq!(&c.bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&c.bytes[12..], &1.0f64.to_le_bytes());
    }

    #[test]
    fn stamps_carry_nanoseconds() {
        assert_eq!(
            Stamp::from_secs(12.345_678_901),
            Stamp {
                sec: 12,
                nanosec: 345_678_901
            }
        );
    }
}
