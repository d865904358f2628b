//! The state of the kitchen at one instant: what the renderer draws and `--record` stores.

use serde::{Deserialize, Serialize};

/// One object of the scene at one instant (scene order, `SceneObject::name`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectState {
    pub name: String,
    /// Centre in the world frame (metres).
    pub xyz: [f64; 3],
    /// Orientation as a unit quaternion `[x, y, z, w]`.
    pub quat: [f64; 4],
}

/// A group of particles poured from one object (its `contents`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleGroup {
    /// The object the particles start in.
    pub source: String,
    /// The EPIC noun class of the contents (`milk`, `cereal`, ...).
    pub class: String,
    pub radius_m: f64,
    /// Positions in the world frame (metres, f32 is far finer than a particle).
    pub positions: Vec<[f32; 3]>,
}

/// Everything that moves, at time `t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldState {
    pub t: f64,
    /// Values of the robot's active joints, in the order of `Plan::joints`.
    pub q: Vec<f64>,
    /// Finger opening in metres (0 closed).
    pub gripper: f64,
    pub objects: Vec<ObjectState>,
    pub particles: Vec<ParticleGroup>,
}

impl ObjectState {
    /// The pose as an isometry.
    pub fn pose(&self) -> nalgebra::Isometry3<f64> {
        let [x, y, z, w] = self.quat;
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
        )
    }

    /// An object state from a pose.
    pub fn from_pose(name: &str, pose: &nalgebra::Isometry3<f64>) -> Self {
        let t = pose.translation.vector;
        let q = pose.rotation.coords; // [i, j, k, w]
        Self {
            name: name.to_string(),
            xyz: [t.x, t.y, t.z],
            quat: [q.x, q.y, q.z, q.w],
        }
    }
}

/// The format tag of state records.
pub const RECORD_FORMAT: &str = "sous.states/1";

/// The first line of a state record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordHeader {
    pub format: String,
    pub scene: String,
    pub joints: Vec<String>,
    /// States per second.
    pub hz: f64,
}

/// A state record that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    File(#[from] crate::fsutil::FileError),
    #[error("{}:{line}: {message}", path.display())]
    Line {
        path: std::path::PathBuf,
        line: usize,
        message: String,
    },
}

/// A recorded simulation (`sous simulate --record`): JSON lines, a header and then one
/// `WorldState` per line, in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct StateRecord {
    pub header: RecordHeader,
    pub states: Vec<WorldState>,
}

impl StateRecord {
    /// Reads a record; an error names the file and the line.
    pub fn load(path: &std::path::Path) -> Result<Self, RecordError> {
        let text = crate::fsutil::read_text(path, crate::limits::DATA)?;
        Self::parse(&text, path)
    }

    /// Reads a record from its text; `path` names it in errors.
    pub fn parse(text: &str, path: &std::path::Path) -> Result<Self, RecordError> {
        let fail = |line: usize, message: String| RecordError::Line {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let Some((_, first)) = lines.next() else {
            return Err(fail(1, "the record is empty".into()));
        };
        let header: RecordHeader = crate::fsutil::parse_json(first)
            .map_err(|e| fail(1, format!("not a state record header: {e}")))?;
        if header.format != RECORD_FORMAT {
            return Err(fail(
                1,
                format!(
                    "unsupported record format '{}' (this version of sous reads '{RECORD_FORMAT}')",
                    header.format
                ),
            ));
        }
        let mut states: Vec<WorldState> = Vec::new();
        for (i, line) in lines {
            let state: WorldState =
                crate::fsutil::parse_json(line).map_err(|e| fail(i + 1, e.to_string()))?;
            if state.q.len() != header.joints.len() {
                return Err(fail(
                    i + 1,
                    format!(
                        "{} joint values for {} joints",
                        state.q.len(),
                        header.joints.len()
                    ),
                ));
            }
            let finite = state.t.is_finite()
                && state.q.iter().all(|v| v.is_finite())
                && state
                    .objects
                    .iter()
                    .all(|o| o.xyz.iter().chain(&o.quat).all(|v| v.is_finite()));
            if !finite {
                return Err(fail(i + 1, "a value is not a finite number".into()));
            }
            if states.last().is_some_and(|s| s.t > state.t) {
                return Err(fail(i + 1, format!("time {} runs backwards", state.t)));
            }
            states.push(state);
        }
        if states.is_empty() {
            return Err(fail(1, "the record has a header but no states".into()));
        }
        Ok(Self { header, states })
    }

    /// The recorded state nearest to time `t`.
    pub fn at(&self, t: f64) -> &WorldState {
        let k = self.states.partition_point(|s| s.t < t);
        match (k.checked_sub(1), self.states.get(k)) {
            (Some(a), Some(b)) if (t - self.states[a].t) < (b.t - t) => &self.states[a],
            (_, Some(b)) => b,
            (Some(a), None) => &self.states[a],
            (None, None) => &self.states[0],
        }
    }

    /// The time of the last state.
    pub fn duration_secs(&self) -> f64 {
        self.states.last().map_or(0.0, |s| s.t)
    }
}
