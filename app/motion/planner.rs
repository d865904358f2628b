//! The step planner: EPIC verb/noun steps and a scene become skill calls and one continuous
//! joint trajectory (IK per sample, seeded by the previous one). A step the robot cannot do is
//! reported with its index and reason, never dropped.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::robot::{IkOptions, Robot};
use super::skills::{Action, GripperEvent, Phase, SkillLibrary, Target};
use crate::scene::{GraspStyle, Scene, SceneObject};
use crate::steps::{Step, Vocabulary, parse_steps};

/// Why a list of steps cannot be planned at all (a step that cannot be performed is not an
/// error: the plan reports it, with its reason, and goes on).
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("the robot has no grasp frame '{0}'")]
    NoGraspFrame(String),
    #[error(
        "joint '{joint}' on the way to the grasp frame is {kind}: sous plans with revolute, continuous, prismatic and fixed joints only"
    )]
    UnplannedJoint { joint: String, kind: String },
    #[error("robot.home names joint '{0}', which the robot does not have")]
    UnknownHomeJoint(String),
    #[error("robot.home sets '{0}', which cannot move")]
    FixedHomeJoint(String),
    #[error(transparent)]
    Steps(#[from] crate::steps::StepError),
    #[error(
        "{steps} steps, more than one plan may hold ({max}, about 40 minutes of motion); plan the lesson a segment at a time"
    )]
    TooManySteps { steps: usize, max: usize },
}

/// Why one step cannot be performed. The plan goes on without it and reports the reason
/// (`StepReport::reason`).
#[derive(Debug, thiserror::Error)]
pub enum StepFailure {
    #[error("no skill for the verb '{0}'")]
    NoSkillFor(String),
    #[error("the skill library has no '{0}'")]
    NoSkill(String),
    #[error("skill '{skill}' needs a {target} pose")]
    NoTarget { skill: String, target: String },
    #[error("fill needs what to fill it with: 'fill {0} <what>'")]
    FillWithWhat(String),
    #[error("pour needs a container: 'pour {0} <container>'")]
    PourIntoWhat(String),
    #[error("no {0} in the scene")]
    NotInScene(String),
    #[error("no {support} in the scene to put the {object} on")]
    NoSupport { support: String, object: String },
    #[error("no {0} in the scene to pour into")]
    NoContainer(String),
    #[error("cannot put the {0} on itself")]
    OnItself(String),
    #[error("no room for the {object} on the {support}")]
    NoRoomOn { object: String, support: String },
    #[error("the step names no place for the {0} and the scene gives it no place_region")]
    NoPlace(String),
    #[error("no region '{0}'")]
    NoRegion(String),
    #[error("no room for the {object} in the region '{region}'")]
    NoRoomIn { object: String, region: String },
    #[error("no place to put it")]
    Nowhere,
    #[error("the {0} is not a container")]
    NotAContainer(String),
    #[error("the {0} holds nothing to pour")]
    NothingToPour(String),
    #[error("nothing is held")]
    NothingHeld,
    #[error("the gripper holds the {0}; put it down first")]
    HandFull(String),
    #[error("the {0} cannot be grasped")]
    NotGraspable(String),
    #[error("the {object} is {across_cm:.1} cm across; the gripper opens to {open_cm:.1} cm")]
    TooWide {
        object: String,
        across_cm: f64,
        open_cm: f64,
    },
    #[error("unreachable: the {skill} skill cannot {what} ({:.3}, {:.3}, {:.3}) for the {object}", at[0], at[1], at[2])]
    Unreachable {
        skill: String,
        /// `reach its Grasp pose`, `bring the gripper to`.
        what: String,
        at: [f64; 3],
        object: String,
    },
    #[error(
        "the plan would have more than {max} samples (dt {dt} s); plan fewer steps or a larger dt"
    )]
    TooManySamples { max: usize, dt: f64 },
    #[error(
        "skill '{skill}': the joints' velocity limits make a move last {secs:.0} s, more than a phase may ({max} s)"
    )]
    TooSlow { skill: String, secs: f64, max: f64 },
    #[error(transparent)]
    Dmp(#[from] super::dmp::DmpError),
}

/// The finger opening of a free gripper (metres per finger).
const OPEN_FINGER: f64 = 0.04;
/// How far past an object's surface the fingers close (metres per finger).
const SQUEEZE: f64 = 0.002;
/// The largest change of one joint between samples of a continuous path (radians).
const MAX_JOINT_STEP: f64 = 0.15;
/// How far below horizontal a side grasp approaches (radians).
const SIDE_TILT: f64 = 0.6;
/// How much of that the hand raises before it rolls to pour (radians): rolling about an
/// approach pitched `SIDE_TILT - POUR_LEVEL` down turns the opening well below the horizontal,
/// while a level hand would be at the edge of the arm's reach.
const POUR_LEVEL: f64 = 0.35;

/// Why the arm cannot perform a step in a scene at all, before any planning: its verb has no
/// skill, or one of its nouns names nothing in the scene (by instance name, else class).
/// `None` when the step may be planned (the planner can still fail on reach or room).
pub fn unperformable(skills: &SkillLibrary, scene: &Scene, step: &Step) -> Option<String> {
    if !skills.verbs.contains_key(&step.verb.key) {
        return Some(format!(
            "the arm has no skill for the verb '{}'",
            step.verb.key
        ));
    }
    step.nouns
        .iter()
        .find(|n| {
            !scene
                .objects
                .iter()
                .any(|o| o.instance.as_deref() == Some(n.name()) || o.class == n.key)
        })
        .map(|n| format!("no {} in the scene", n.name()))
}

/// One sample of the planned motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub t: f64,
    /// Values of the robot's active joints (see `Plan::joints`).
    pub q: Vec<f64>,
    /// Finger opening in metres (0 closed).
    pub gripper: f64,
}

/// A skill the plan runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillCall {
    pub step_index: usize,
    pub skill: String,
    pub object: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    pub start_secs: f64,
    pub end_secs: f64,
}

/// What became of one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    pub index: usize,
    pub step: String,
    pub ok: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// A planned lesson segment or task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub success: bool,
    pub steps: Vec<StepReport>,
    pub skill_calls: Vec<SkillCall>,
    pub joints: Vec<String>,
    pub trajectory: Vec<Sample>,
    pub warnings: Vec<String>,
    /// The robot's root link, the frame the trajectory is in (an exported message's
    /// `header.frame_id`); empty in plans written before it was kept.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub frame_id: String,
    /// The joints of `joints` that move the gripper's fingers rather than the arm (not on the
    /// chain to the grasp frame): an arm controller takes the others, the gripper these
    /// (the `gripper` column). Empty in plans written before it was kept.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gripper_joints: Vec<String>,
}

/// A plan file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PlanFileError {
    #[error(transparent)]
    File(#[from] crate::fsutil::FileError),
    #[error("{}: not a plan: {source}", path.display())]
    Json {
        path: std::path::PathBuf,
        source: crate::fsutil::JsonError,
    },
    #[error("{}: {message}", path.display())]
    Invalid {
        path: std::path::PathBuf,
        message: String,
    },
}

impl Plan {
    /// Reads a plan written by `sous plan --out` and checks that its trajectory can be played:
    /// at least one sample, one value per joint, finite numbers, time running forward.
    pub fn load(path: &std::path::Path) -> Result<Self, PlanFileError> {
        let text = crate::fsutil::read_text(path, crate::limits::DATA)?;
        let plan: Plan =
            crate::fsutil::parse_json(&text).map_err(|source| PlanFileError::Json {
                path: path.to_path_buf(),
                source,
            })?;
        let invalid = |message: String| PlanFileError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        if plan.trajectory.is_empty() {
            return Err(invalid("the trajectory has no samples".into()));
        }
        let mut last = f64::NEG_INFINITY;
        for (i, s) in plan.trajectory.iter().enumerate() {
            if s.q.len() != plan.joints.len() {
                return Err(invalid(format!(
                    "trajectory[{i}]: {} joint values for {} joints",
                    s.q.len(),
                    plan.joints.len()
                )));
            }
            if !s.t.is_finite() || !s.gripper.is_finite() || s.q.iter().any(|v| !v.is_finite()) {
                return Err(invalid(format!(
                    "trajectory[{i}]: a value is not a finite number"
                )));
            }
            if s.t < last {
                return Err(invalid(format!(
                    "trajectory[{i}]: time {} runs backwards (after {last})",
                    s.t
                )));
            }
            last = s.t;
        }
        for (i, c) in plan.skill_calls.iter().enumerate() {
            if !(c.start_secs.is_finite() && c.end_secs.is_finite() && c.start_secs <= c.end_secs) {
                return Err(invalid(format!("skill_calls[{i}]: bad start or end time")));
            }
        }
        Ok(plan)
    }

    /// The plan's length in seconds.
    pub fn duration_secs(&self) -> f64 {
        self.trajectory.last().map_or(0.0, |s| s.t)
    }

    /// The joint values and finger opening at time `t`, linearly interpolated between samples
    /// (held at the ends).
    pub fn sample_at(&self, t: f64) -> (Vec<f64>, f64) {
        let traj = &self.trajectory;
        let Some(first) = traj.first() else {
            return (Vec::new(), 0.0);
        };
        if t <= first.t {
            return (first.q.clone(), first.gripper);
        }
        let k = traj.partition_point(|s| s.t <= t);
        if k >= traj.len() {
            let last = &traj[traj.len() - 1];
            return (last.q.clone(), last.gripper);
        }
        let (a, b) = (&traj[k - 1], &traj[k]);
        let span = b.t - a.t;
        let w = if span > 0.0 { (t - a.t) / span } else { 1.0 };
        let q = a.q.iter().zip(&b.q).map(|(x, y)| x + w * (y - x)).collect();
        (q, a.gripper + w * (b.gripper - a.gripper))
    }

    /// The joint trajectory as CSV: `t,<joints>,gripper`.
    pub fn to_csv(&self) -> String {
        let mut out = String::from("t");
        for j in &self.joints {
            out.push(',');
            out.push_str(j);
        }
        out.push_str(",gripper\n");
        for s in &self.trajectory {
            out.push_str(&format!("{:.4}", s.t));
            for v in &s.q {
                out.push_str(&format!(",{v:.6}"));
            }
            out.push_str(&format!(",{:.4}\n", s.gripper));
        }
        out
    }
}

/// Planner settings.
#[derive(Debug, Clone, Copy)]
pub struct PlanOptions {
    /// Sample period of the trajectory.
    pub dt: f64,
}

impl Default for PlanOptions {
    fn default() -> Self {
        Self { dt: 0.02 }
    }
}

#[derive(Debug, Clone)]
struct Held {
    object: usize,
    /// The grasp point relative to the object's centre, in the world frame.
    offset: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    style: GraspStyle,
    /// The object's centre where it was picked up.
    picked_at: Point3<f64>,
}

#[derive(Clone)]
struct State {
    q: Vec<f64>,
    gripper: f64,
    t: f64,
    held: Option<Held>,
    /// Current centre of every object (world).
    centers: Vec<Point3<f64>>,
    used: Vec<bool>,
    samples: Vec<Sample>,
    calls: Vec<SkillCall>,
}

/// Plans steps in a scene with a robot and a skill library.
pub struct Planner<'a> {
    pub robot: &'a Robot,
    pub scene: &'a Scene,
    pub skills: &'a SkillLibrary,
    pub options: PlanOptions,
    grasp_link: usize,
    base: Isometry3<f64>,
    finger: Option<usize>,
}

fn iso(p: Point3<f64>, r: UnitQuaternion<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(p.coords), r)
}

/// The world poses (after the first) of a Cartesian phase starting at `start`.
fn phase_path(
    dmp: &super::dmp::CartesianDmp,
    start: &Isometry3<f64>,
    goal: &Isometry3<f64>,
    relative: bool,
    duration_secs: f64,
    dt: f64,
) -> Result<(Vec<f64>, Vec<Isometry3<f64>>), StepFailure> {
    let path = if relative {
        dmp.rollout(&dmp.start, &dmp.goal, duration_secs, dt)
    } else {
        dmp.rollout(&pose7(start), &pose7(goal), duration_secs, dt)
    }?;
    let first = pose_of(&path.rows[0]).inverse();
    let poses = path
        .rows
        .iter()
        .skip(1)
        .map(|r| {
            if relative {
                start * (first * pose_of(r))
            } else {
                pose_of(r)
            }
        })
        .collect();
    Ok((path.times[1..].to_vec(), poses))
}

fn pose_of(row: &[f64]) -> Isometry3<f64> {
    let rotation =
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(row[3], row[4], row[5], row[6]));
    iso(Point3::new(row[0], row[1], row[2]), rotation)
}

fn pose7(p: &Isometry3<f64>) -> Vec<f64> {
    let q = p.rotation.quaternion();
    vec![
        p.translation.x,
        p.translation.y,
        p.translation.z,
        q.w,
        q.i,
        q.j,
        q.k,
    ]
}

impl<'a> Planner<'a> {
    /// A planner for the scene's robot; fails when the grasp frame is not one of its links.
    pub fn new(
        robot: &'a Robot,
        scene: &'a Scene,
        skills: &'a SkillLibrary,
        options: PlanOptions,
    ) -> Result<Self, PlanError> {
        let grasp_link = robot
            .link(&scene.robot.grasp_frame)
            .ok_or_else(|| PlanError::NoGraspFrame(scene.robot.grasp_frame.clone()))?;
        // The arm's chain may hold only joints sous plans with (and fixed ones).
        if let Some(&j) = robot.chain(grasp_link).iter().find(|&&j| {
            let kind = robot.joints[j].kind;
            !kind.is_planned() && kind != super::robot::JointKind::Fixed
        }) {
            let joint = &robot.joints[j];
            return Err(PlanError::UnplannedJoint {
                joint: joint.name.clone(),
                kind: format!("{:?}", joint.kind).to_lowercase(),
            });
        }
        let b = &scene.robot.base;
        let base = super::robot::pose_from_xyz_rpy(b.xyz, b.rpy);
        let finger = robot.active_joints().iter().position(|&j| {
            !robot.chain(grasp_link).contains(&j)
                && robot.joints[j].kind == super::robot::JointKind::Prismatic
        });
        Ok(Self {
            robot,
            scene,
            skills,
            options,
            grasp_link,
            base,
            finger,
        })
    }

    /// The grasp frame's pose in the world.
    fn grasp_pose(&self, q: &[f64]) -> Isometry3<f64> {
        self.base * self.robot.forward(q)[self.grasp_link]
    }

    fn table_top(&self) -> f64 {
        self.scene.table_top()
    }

    /// Gripper orientations: pointing down, or pointing horizontally away from the base.
    fn grasp_rotation(
        &self,
        style: GraspStyle,
        at: &Point3<f64>,
    ) -> (UnitQuaternion<f64>, Vector3<f64>) {
        // Both styles keep the fingers across the direction from the base to the object, so
        // turning from one to the other is a pure pitch of the wrist.
        let base = self.base.translation.vector;
        let d = Vector3::new(at.x - base.x, at.y - base.y, 0.0);
        let d = if d.norm() < 1e-6 {
            Vector3::x()
        } else {
            d.normalize()
        };
        let y = Vector3::new(d.y, -d.x, 0.0);
        let z = match style {
            GraspStyle::Top => -Vector3::z(),
            // From the side, tilted down a little: a horizontal hand is at the edge of the
            // arm's reach above the table.
            GraspStyle::Side => (d * SIDE_TILT.cos() - Vector3::z() * SIDE_TILT.sin()).normalize(),
        };
        let x = y.cross(&z);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        (UnitQuaternion::from_rotation_matrix(&r), z)
    }

    /// Resolves a noun: the instance name, else the class; `fresh` prefers objects not yet
    /// handled, nearest to the gripper.
    fn resolve(&self, state: &State, name: &str, class: &str, fresh: bool) -> Option<usize> {
        let objects = &self.scene.objects;
        if let Some(i) = objects
            .iter()
            .position(|o| o.instance.as_deref() == Some(name))
        {
            return Some(i);
        }
        let gripper = self.grasp_pose(&state.q).translation.vector;
        let mut candidates: Vec<usize> = (0..objects.len())
            .filter(|&i| objects[i].class == class)
            .collect();
        if fresh && candidates.iter().any(|&i| !state.used[i]) {
            candidates.retain(|&i| !state.used[i]);
        }
        candidates.into_iter().min_by(|&a, &b| {
            let da = (state.centers[a].coords - gripper).norm();
            let db = (state.centers[b].coords - gripper).norm();
            da.total_cmp(&db)
        })
    }

    /// Plans a sequence of steps from the robot's home configuration.
    pub fn plan(&self, steps: &[Step]) -> Result<Plan, PlanError> {
        let max = crate::limits::PLAN_STEPS;
        if steps.len() > max {
            return Err(PlanError::TooManySteps {
                steps: steps.len(),
                max,
            });
        }
        let q = home_configuration(self.scene, self.robot)?;
        let mut state = State {
            gripper: self.finger.map_or(OPEN_FINGER, |f| q[f]),
            q,
            t: 0.0,
            held: None,
            centers: self
                .scene
                .objects
                .iter()
                .map(|o| Point3::from(o.pose.xyz))
                .collect(),
            used: vec![false; self.scene.objects.len()],
            samples: Vec::new(),
            calls: Vec::new(),
        };
        state.samples.push(Sample {
            t: 0.0,
            q: state.q.clone(),
            gripper: state.gripper,
        });
        let mut reports = Vec::new();
        // Once the trajectory is full, no later step fits either: they are reported unplanned
        // at once instead of each being worked out only to be refused.
        let mut full: Option<String> = None;
        for (index, step) in steps.iter().enumerate() {
            if let Some(reason) = &full {
                reports.push(StepReport {
                    index,
                    step: step.to_string(),
                    ok: false,
                    reason: Some(format!("not planned: {reason}")),
                });
                continue;
            }
            let saved = (
                state.q.clone(),
                state.gripper,
                state.t,
                state.held.clone(),
                state.centers.clone(),
                state.used.clone(),
            );
            let (n_samples, n_calls) = (state.samples.len(), state.calls.len());
            let outcome = self.plan_step(&mut state, index, step);
            if let Err(reason) = &outcome {
                // Leave the world as it was before the step.
                (
                    state.q,
                    state.gripper,
                    state.t,
                    state.held,
                    state.centers,
                    state.used,
                ) = saved;
                state.samples.truncate(n_samples);
                state.calls.truncate(n_calls);
                tracing::info!("step {index} '{step}': {reason}");
                if matches!(reason, StepFailure::TooManySamples { .. }) {
                    full = Some(reason.to_string());
                }
            }
            reports.push(StepReport {
                index,
                step: step.to_string(),
                ok: outcome.is_ok(),
                reason: outcome.err().map(|e| e.to_string()),
            });
        }
        self.retime(&mut state.samples, &mut state.calls);
        let warnings = self.check_velocities(&state.samples);
        Ok(Plan {
            success: reports.iter().all(|r| r.ok),
            steps: reports,
            skill_calls: state.calls,
            joints: self
                .robot
                .active_joints()
                .iter()
                .map(|&j| self.robot.joints[j].name.clone())
                .collect(),
            trajectory: state.samples,
            warnings,
            frame_id: self.robot.root_frame(),
            gripper_joints: self
                .finger
                .map(|f| {
                    self.robot.joints[self.robot.active_joints()[f]]
                        .name
                        .clone()
                })
                .into_iter()
                .collect(),
        })
    }

    fn object(&self, i: usize) -> &SceneObject {
        &self.scene.objects[i]
    }

    fn plan_step(&self, state: &mut State, index: usize, step: &Step) -> Result<(), StepFailure> {
        let action = self
            .skills
            .verbs
            .get(&step.verb.key)
            .copied()
            .ok_or_else(|| StepFailure::NoSkillFor(step.verb.key.clone()))?;
        // `fill bowl cereal` is `pour cereal bowl`.
        let swapped;
        let (action, step) = match action {
            Action::Fill => {
                let mut pour = step.clone();
                if pour.nouns.len() < 2 {
                    return Err(StepFailure::FillWithWhat(pour.nouns[0].name().to_string()));
                }
                pour.nouns.swap(0, 1);
                swapped = pour;
                (Action::Pour, &swapped)
            }
            other => (other, step),
        };
        let first = &step.nouns[0];
        let fresh = state
            .held
            .as_ref()
            .is_none_or(|h| self.object(h.object).name() != first.name());
        let object = match &state.held {
            Some(h) if self.object(h.object).class == first.key && first.instance.is_none() => {
                h.object
            }
            _ => self
                .resolve(state, first.name(), &first.key, fresh)
                .ok_or_else(|| StepFailure::NotInScene(first.name().to_string()))?,
        };
        let obj = self.object(object);
        match action {
            Action::Pick => self.ensure_held(state, index, object),
            Action::Place => {
                let (center, skill, target) = match step.nouns.get(1) {
                    Some(support) => {
                        let s = self
                            .resolve(state, support.name(), &support.key, false)
                            .ok_or_else(|| StepFailure::NoSupport {
                                support: support.name().to_string(),
                                object: obj.name().to_string(),
                            })?;
                        if s == object {
                            return Err(StepFailure::OnItself(obj.name().to_string()));
                        }
                        let top = state.centers[s].z + 0.5 * self.object(s).size[2];
                        let c = state.centers[s];
                        let half = [0.5 * self.object(s).size[0], 0.5 * self.object(s).size[1]];
                        let spots = self.free_spots(state, object, Some(s), [c.x, c.y], half);
                        if spots.is_empty() {
                            return Err(StepFailure::NoRoomOn {
                                object: obj.name().to_string(),
                                support: self.object(s).name().to_string(),
                            });
                        }
                        (
                            spots
                                .iter()
                                .map(|&(x, y)| Point3::new(x, y, top + 0.5 * obj.size[2]))
                                .collect::<Vec<_>>(),
                            "place_on".to_string(),
                            Some(self.object(s).name().to_string()),
                        )
                    }
                    None => {
                        let region_name = obj
                            .place_region
                            .as_ref()
                            .ok_or_else(|| StepFailure::NoPlace(obj.name().to_string()))?;
                        let region = self
                            .scene
                            .region(region_name)
                            .ok_or_else(|| StepFailure::NoRegion(region_name.clone()))?;
                        let z = self.table_top() + 0.5 * obj.size[2];
                        let spots = self.free_spots(
                            state,
                            object,
                            None,
                            [region.center[0], region.center[1]],
                            [0.5 * region.size[0], 0.5 * region.size[1]],
                        );
                        if spots.is_empty() {
                            return Err(StepFailure::NoRoomIn {
                                object: obj.name().to_string(),
                                region: region_name.clone(),
                            });
                        }
                        let skill = match obj.grasp {
                            Some(GraspStyle::Side) => "side_place",
                            _ => "top_place",
                        };
                        (
                            spots
                                .iter()
                                .map(|&(x, y)| Point3::new(x, y, z))
                                .collect::<Vec<_>>(),
                            skill.to_string(),
                            Some(region_name.clone()),
                        )
                    }
                };
                self.ensure_held(state, index, object)?;
                // The free spot nearest the middle that the arm reaches: a spot out of reach
                // (the far corner of a tray) gives way to the next.
                let mut first_error = None;
                for spot in center {
                    let mut trial = state.clone();
                    match self.place(&mut trial, index, &skill, object, spot, target.clone()) {
                        Ok(()) => {
                            *state = trial;
                            return Ok(());
                        }
                        Err(e) => {
                            first_error.get_or_insert(e);
                        }
                    }
                }
                Err(first_error.unwrap_or(StepFailure::Nowhere))
            }
            Action::Pour | Action::Fill => {
                let into = step
                    .nouns
                    .get(1)
                    .ok_or_else(|| StepFailure::PourIntoWhat(obj.name().to_string()))?;
                let container = self
                    .resolve(state, into.name(), &into.key, false)
                    .ok_or_else(|| StepFailure::NoContainer(into.name().to_string()))?;
                if !self.object(container).container {
                    return Err(StepFailure::NotAContainer(
                        self.object(container).name().to_string(),
                    ));
                }
                if obj.contents.is_none() {
                    return Err(StepFailure::NothingToPour(obj.name().to_string()));
                }
                self.pour(state, index, object, container)
            }
        }
    }

    /// Picks the object unless it is already held.
    fn ensure_held(
        &self,
        state: &mut State,
        index: usize,
        object: usize,
    ) -> Result<(), StepFailure> {
        if let Some(h) = &state.held {
            if h.object == object {
                return Ok(());
            }
            return Err(StepFailure::HandFull(
                self.object(h.object).name().to_string(),
            ));
        }
        let obj = self.object(object);
        if !obj.graspable {
            return Err(StepFailure::NotGraspable(obj.name().to_string()));
        }
        let style = obj.grasp.unwrap_or(GraspStyle::Top);
        let c = state.centers[object];
        // A container wider than the open gripper is taken by its rim, at the side where
        // the fingers (which spread across the direction from the base) straddle the wall.
        let rim_grasp = style == GraspStyle::Top
            && obj.container
            && 0.5 * obj.size[0].min(obj.size[1]) > OPEN_FINGER - SQUEEZE;
        let grasp_point = match style {
            GraspStyle::Top if rim_grasp => {
                let (rotation, _) = self.grasp_rotation(style, &c);
                let across = rotation * Vector3::y();
                let wall = obj.wall_m();
                c + across * (0.5 * obj.size[1] - 0.5 * wall)
                    + Vector3::new(0.0, 0.0, 0.5 * obj.size[2] - (0.25 * obj.size[2]).min(0.02))
            }
            GraspStyle::Top => Point3::new(
                c.x,
                c.y,
                c.z + 0.5 * obj.size[2] - (0.25 * obj.size[2]).min(0.02),
            ),
            // Bottles and cartons are held in their upper half.
            GraspStyle::Side => Point3::new(c.x, c.y, c.z + 0.25 * obj.size[2]),
        };
        let (rotation, approach) = self.grasp_rotation(style, &grasp_point);
        let mut targets = BTreeMap::new();
        let pregrasp = match style {
            GraspStyle::Top => grasp_point + Vector3::new(0.0, 0.0, 0.25),
            GraspStyle::Side => grasp_point - approach * 0.12 + Vector3::new(0.0, 0.0, 0.08),
        };
        targets.insert(Target::Pregrasp, iso(pregrasp, rotation));
        targets.insert(Target::Grasp, iso(grasp_point, rotation));
        targets.insert(
            Target::Lift,
            iso(grasp_point + Vector3::new(0.0, 0.0, 0.15), rotation),
        );
        let skill = match style {
            GraspStyle::Top => "top_pick",
            GraspStyle::Side => "side_pick",
        };
        let across = obj.size[0].min(obj.size[1]);
        if !rim_grasp && across > 2.0 * (OPEN_FINGER - SQUEEZE) {
            return Err(StepFailure::TooWide {
                object: obj.name().to_string(),
                across_cm: 100.0 * across,
                open_cm: 200.0 * OPEN_FINGER,
            });
        }
        // The fingers close a little past the surface: they press on what they hold.
        let width = if rim_grasp {
            0.5 * obj.wall_m()
        } else {
            (0.5 * across - SQUEEZE).max(0.0)
        };
        self.run_skill(state, index, skill, object, None, &targets, width, |_| true)?;
        state.held = Some(Held {
            object,
            offset: grasp_point - c,
            rotation,
            style,
            picked_at: c,
        });
        state.used[object] = true;
        state.centers[object] += Vector3::new(0.0, 0.0, 0.15);
        Ok(())
    }

    fn place_targets(
        &self,
        held: &Held,
        center: Point3<f64>,
        targets: &mut BTreeMap<Target, Isometry3<f64>>,
    ) {
        let place = center + held.offset;
        targets.insert(
            Target::Preplace,
            iso(place + Vector3::new(0.0, 0.0, 0.2), held.rotation),
        );
        targets.insert(Target::Place, iso(place, held.rotation));
        let retreat = match held.style {
            GraspStyle::Top => place + Vector3::new(0.0, 0.0, 0.15),
            GraspStyle::Side => {
                place - (held.rotation * Vector3::z()) * 0.1 + Vector3::new(0.0, 0.0, 0.1)
            }
        };
        targets.insert(Target::Retreat, iso(retreat, held.rotation));
    }

    fn place(
        &self,
        state: &mut State,
        index: usize,
        skill: &str,
        object: usize,
        center: Point3<f64>,
        target: Option<String>,
    ) -> Result<(), StepFailure> {
        let held = state.held.clone().ok_or(StepFailure::NothingHeld)?;
        let mut targets = BTreeMap::new();
        self.place_targets(&held, center, &mut targets);
        self.run_skill(
            state,
            index,
            skill,
            object,
            target,
            &targets,
            OPEN_FINGER,
            |_| true,
        )?;
        state.held = None;
        state.centers[object] = center;
        Ok(())
    }

    fn pour(
        &self,
        state: &mut State,
        index: usize,
        object: usize,
        container: usize,
    ) -> Result<(), StepFailure> {
        let already_held = state.held.as_ref().is_some_and(|h| h.object == object);
        if !already_held {
            self.ensure_held(state, index, object)?;
            // ensure_held ran the pick; the pour below continues from the lift.
        }
        let held = state.held.clone().ok_or(StepFailure::NothingHeld)?;
        let obj = self.object(object);
        // After pouring, the object goes back where it was picked up.
        let back = held.picked_at;
        let c = state.centers[container];
        let rim = c.z + 0.5 * self.object(container).size[2];
        // Where the grasp goes so that, at the steepest point of the tilt, the object's
        // opening is over the container's middle, a little above its rim.
        let tilt = self.steepest_tilt("pick_and_pour")?;
        // A side grasp approaches pitched down; the hand raises its approach before the
        // roll (POUR_LEVEL).
        let pour_rotation = match held.style {
            GraspStyle::Side => {
                held.rotation * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), POUR_LEVEL)
            }
            GraspStyle::Top => held.rotation,
        };
        let opening = Vector3::new(0.0, 0.0, 0.5 * obj.size[2]) - held.offset;
        let in_grasp = held.rotation.inverse() * opening;
        let swung = pour_rotation * (tilt.rotation * in_grasp + tilt.translation.vector);
        let above = Point3::new(c.x, c.y, rim + 0.04 + 0.25 * obj.size[0].max(obj.size[1]));
        let mut pour_at = above - swung;
        // Before it tilts, the object hangs upright over the container: its bottom must
        // clear the rim; the opening then pours from higher up.
        let lean = pour_rotation * held.rotation.inverse();
        let bottom_center = Vector3::new(0.0, 0.0, -0.5 * obj.size[2]) - held.offset;
        let radius = 0.5 * obj.size[0].max(obj.size[1]);
        let tilt_from_upright = (lean * Vector3::z()).z.clamp(-1.0, 1.0).acos();
        let bottom = pour_at.z + (lean * bottom_center).z - radius * tilt_from_upright.sin();
        let clear = rim.max(self.table_top()) + 0.03;
        if bottom < clear {
            pour_at.z += clear - bottom;
        }
        let mut targets = BTreeMap::new();
        targets.insert(Target::Pour, iso(pour_at, pour_rotation));
        self.place_targets(&held, back, &mut targets);
        // The pick phases already ran: continue from the move to the pour pose.
        let skip_pick =
            |t: Option<Target>| !matches!(t, Some(Target::Pregrasp | Target::Grasp | Target::Lift));
        self.run_skill(
            state,
            index,
            "pick_and_pour",
            object,
            Some(self.object(container).name().to_string()),
            &targets,
            OPEN_FINGER,
            skip_pick,
        )?;
        state.held = None;
        state.centers[object] = back;
        Ok(())
    }

    /// Where on an area (centre, half extents; a support object's top or a region of the
    /// table) the object can stand without touching what already stands there: free spots
    /// on a 1 cm grid, nearest the centre first, at least `SPOT_GAP` apart and at most
    /// `MAX_SPOTS` of them (empty when there is no room).
    fn free_spots(
        &self,
        state: &State,
        object: usize,
        support: Option<usize>,
        center: [f64; 2],
        half: [f64; 2],
    ) -> Vec<(f64, f64)> {
        const SPOT_GAP: f64 = 0.03;
        const MAX_SPOTS: usize = 8;
        let footprint = |i: usize| 0.5 * self.object(i).size[0].max(self.object(i).size[1]);
        let r = footprint(object);
        let (hx, hy) = (half[0] - r, half[1] - r);
        if hx < -1e-9 || hy < -1e-9 {
            // Smaller than the object: only its middle will do.
            return if self.spot_is_free(state, object, support, center, r) {
                vec![(center[0], center[1])]
            } else {
                Vec::new()
            };
        }
        let step = 0.01;
        let (nx, ny) = ((hx / step).floor() as i64, (hy / step).floor() as i64);
        let mut spots: Vec<(f64, f64)> = (-nx..=nx)
            .flat_map(|i| (-ny..=ny).map(move |j| (i as f64 * step, j as f64 * step)))
            .collect();
        spots.sort_by(|a, b| (a.0.hypot(a.1)).total_cmp(&b.0.hypot(b.1)));
        let mut chosen: Vec<(f64, f64)> = Vec::new();
        for (dx, dy) in spots {
            let p = [center[0] + dx, center[1] + dy];
            let apart = chosen
                .iter()
                .all(|c| (c.0 - p[0]).hypot(c.1 - p[1]) >= SPOT_GAP - 1e-9);
            if apart && self.spot_is_free(state, object, support, p, r) {
                chosen.push((p[0], p[1]));
                if chosen.len() == MAX_SPOTS {
                    break;
                }
            }
        }
        chosen
    }

    fn spot_is_free(
        &self,
        state: &State,
        object: usize,
        support: Option<usize>,
        at: [f64; 2],
        radius: f64,
    ) -> bool {
        (0..self.scene.objects.len())
            .filter(|&i| i != object && Some(i) != support)
            .all(|i| {
                let o = self.object(i);
                let c = state.centers[i];
                // Only what stands on the table or the support gets in the way.
                let low = c.z - 0.5 * o.size[2] < self.table_top() + 0.1;
                let other = 0.5 * o.size[0].max(o.size[1]);
                !low || (c.x - at[0]).hypot(c.y - at[1]) >= radius + other + 0.01
            })
    }

    /// The gripper's motion (relative to where it starts) at the steepest sample of the
    /// skill's relative move to the pour pose: the tilt.
    fn steepest_tilt(&self, skill: &str) -> Result<Isometry3<f64>, StepFailure> {
        let skill = self
            .skills
            .skill(skill)
            .ok_or_else(|| StepFailure::NoSkill(skill.to_string()))?;
        let Some((dmp, duration)) = skill.phases.iter().find_map(|p| match p {
            Phase::Move {
                dmp,
                target: Target::Pour,
                duration_secs,
                relative: true,
            } => Some((dmp, *duration_secs)),
            _ => None,
        }) else {
            return Ok(Isometry3::identity());
        };
        let path = dmp.rollout(&dmp.start, &dmp.goal, duration, self.options.dt)?;
        let first = pose_of(&path.rows[0]).inverse();
        Ok(path
            .rows
            .iter()
            .map(|r| first * pose_of(r))
            .max_by(|a, b| a.rotation.angle().total_cmp(&b.rotation.angle()))
            .unwrap_or_else(Isometry3::identity))
    }

    /// Runs the phases of a skill that `keep` selects (by target; gripper events have none and
    /// run after a kept phase).
    #[allow(clippy::too_many_arguments)]
    fn run_skill(
        &self,
        state: &mut State,
        index: usize,
        name: &str,
        object: usize,
        target: Option<String>,
        targets: &BTreeMap<Target, Isometry3<f64>>,
        gripper_width: f64,
        keep: impl Fn(Option<Target>) -> bool,
    ) -> Result<(), StepFailure> {
        let skill = self
            .skills
            .skill(name)
            .ok_or_else(|| StepFailure::NoSkill(name.to_string()))?;
        let start = state.t;
        let mut kept_any = false;
        let mut skipping_close = false;
        for (phase_index, phase) in skill.phases.iter().enumerate() {
            let max = crate::limits::TRAJECTORY_SAMPLES;
            if state.samples.len() as f64 + phase.duration_secs() / self.options.dt > max as f64 {
                return Err(StepFailure::TooManySamples {
                    max,
                    dt: self.options.dt,
                });
            }
            // A move phase the caller skips also skips the gripper event that follows it.
            let goal_pose = match phase.target() {
                Some(goal) if !keep(Some(goal)) => {
                    skipping_close = true;
                    continue;
                }
                Some(goal) => {
                    skipping_close = false;
                    kept_any = true;
                    Some(targets.get(&goal).ok_or_else(|| StepFailure::NoTarget {
                        skill: name.to_string(),
                        target: format!("{goal:?}"),
                    })?)
                }
                None => None,
            };
            match phase {
                Phase::Transport {
                    target: goal,
                    duration_secs,
                } => {
                    let Some(goal_pose) = goal_pose else { continue };
                    let in_root = self.base.inverse() * goal_pose;
                    // Of the arm's ways to reach the target, take the first from which the
                    // Cartesian phases that follow can be carried out.
                    let candidates = self.candidates(&state.q, &in_root);
                    let ahead =
                        self.lookahead(&skill.phases, phase_index, goal_pose, targets, &keep);
                    let q_goal = candidates
                        .iter()
                        .find(|c| self.follow((*c).clone(), &ahead).is_some())
                        .or(candidates.first())
                        .cloned()
                        .ok_or_else(|| {
                            let p = goal_pose.translation.vector;
                            StepFailure::Unreachable {
                                skill: name.to_string(),
                                what: format!("reach its {goal:?} pose"),
                                at: [p.x, p.y, p.z],
                                object: self.object(object).name().to_string(),
                            }
                        })?;
                    let q0 = state.q.clone();
                    // A joint's velocity limit stretches the move; a limit near zero (a
                    // damaged URDF) would stretch it without bound.
                    let needed = self.transport_duration(&q0, &q_goal, *duration_secs);
                    let max = crate::limits::PHASE_SECS;
                    if needed > max {
                        return Err(StepFailure::TooSlow {
                            skill: name.to_string(),
                            secs: needed,
                            max,
                        });
                    }
                    let path = self.transport_path(&q0, &q_goal, *duration_secs, 3);
                    let elapsed = path.last().map_or(0.0, |(t, _)| *t);
                    for (t, q) in path {
                        state.samples.push(Sample {
                            t: state.t + t,
                            q: q.clone(),
                            gripper: state.gripper,
                        });
                        state.q = q;
                    }
                    state.t += elapsed;
                }
                Phase::Move {
                    dmp,
                    duration_secs,
                    relative,
                    ..
                } => {
                    let Some(goal_pose) = goal_pose else { continue };
                    let start_pose = self.grasp_pose(&state.q);
                    let (times, poses) = phase_path(
                        dmp,
                        &start_pose,
                        goal_pose,
                        *relative,
                        *duration_secs,
                        self.options.dt,
                    )?;
                    for (t, world) in times.iter().zip(&poses) {
                        let q = self
                            .solve_near(&state.q, &(self.base.inverse() * world))
                            .ok_or_else(|| {
                                let p = world.translation.vector;
                                StepFailure::Unreachable {
                                    skill: name.to_string(),
                                    what: "bring the gripper to".into(),
                                    at: [p.x, p.y, p.z],
                                    object: self.object(object).name().to_string(),
                                }
                            })?;
                        state.q = q;
                        state.samples.push(Sample {
                            t: state.t + t,
                            q: state.q.clone(),
                            gripper: state.gripper,
                        });
                    }
                    state.t += times.last().copied().unwrap_or(0.0);
                }
                Phase::Gripper {
                    event,
                    duration_secs,
                } => {
                    if skipping_close {
                        continue;
                    }
                    let to = match event {
                        GripperEvent::Open => OPEN_FINGER,
                        GripperEvent::Close => gripper_width,
                    };
                    let from = state.gripper;
                    let n = (duration_secs / self.options.dt).round().max(1.0) as usize;
                    for i in 1..=n {
                        let s = i as f64 / n as f64;
                        state.gripper = from + (to - from) * s;
                        if let Some(f) = self.finger {
                            state.q[f] = state.gripper;
                        }
                        state.samples.push(Sample {
                            t: state.t + s * duration_secs,
                            q: state.q.clone(),
                            gripper: state.gripper,
                        });
                    }
                    state.t += duration_secs;
                }
            }
        }
        if kept_any {
            state.calls.push(SkillCall {
                step_index: index,
                skill: name.to_string(),
                object: self.object(object).name().to_string(),
                target,
                start_secs: start,
                end_secs: state.t,
            });
        }
        Ok(())
    }

    /// IK seeded with the previous sample; random restarts only when that fails, and then
    /// only a solution close to the seed keeps the trajectory continuous.
    fn solve(&self, seed: &[f64], target: &Isometry3<f64>) -> Option<Vec<f64>> {
        let near = IkOptions {
            restarts: 0,
            max_iterations: 300,
            ..IkOptions::default()
        };
        let s = self
            .robot
            .inverse(self.grasp_link, &Vector3::zeros(), target, seed, &near);
        if s.converged {
            return Some(s.q);
        }
        let s = self.robot.inverse(
            self.grasp_link,
            &Vector3::zeros(),
            target,
            seed,
            &IkOptions::default(),
        );
        s.converged.then_some(s.q)
    }

    /// Several IK solutions (from the seed and from random starts near it), furthest from
    /// the joint limits first.
    fn candidates(&self, seed: &[f64], target: &Isometry3<f64>) -> Vec<Vec<f64>> {
        use rand::{Rng, SeedableRng};
        let limits = self.robot.active_limits();
        let margin = |q: &[f64]| {
            q.iter()
                .zip(&limits)
                .map(|(v, (lo, hi))| ((v - lo).min(hi - v) / (hi - lo)).max(0.0))
                .fold(f64::INFINITY, f64::min)
        };
        let mut found: Vec<(f64, Vec<f64>)> = Vec::new();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        for attempt in 0..16 {
            let mut start: Vec<f64> = if attempt == 0 {
                seed.to_vec()
            } else {
                limits
                    .iter()
                    .map(|(lo, hi)| rng.random_range(*lo..=*hi))
                    .collect()
            };
            // The fingers are not part of the arm's solution.
            if let Some(f) = self.finger {
                start[f] = seed[f];
            }
            let options = IkOptions {
                restarts: 0,
                max_iterations: 200,
                ..IkOptions::default()
            };
            let s =
                self.robot
                    .inverse(self.grasp_link, &Vector3::zeros(), target, &start, &options);
            let distinct = found
                .iter()
                .all(|(_, q)| q.iter().zip(&s.q).any(|(a, b)| (a - b).abs() > 0.05));
            if s.converged && distinct {
                found.push((margin(&s.q), s.q));
            }
        }
        found.sort_by(|a, b| b.0.total_cmp(&a.0));
        found.into_iter().map(|(_, q)| q).collect()
    }

    /// Follows Cartesian paths from `q` by IK at every sample; the configurations, or `None`
    /// where the path leaves the arm's reach or would jump.
    fn follow(&self, mut q: Vec<f64>, paths: &[Vec<Isometry3<f64>>]) -> Option<Vec<Vec<f64>>> {
        let mut out = Vec::new();
        for path in paths {
            for pose in path {
                q = self.solve_near(&q, &(self.base.inverse() * pose))?;
                out.push(q.clone());
            }
        }
        Some(out)
    }

    /// The DMP paths of the Cartesian phases after phase `from` up to the next transport.
    fn lookahead(
        &self,
        phases: &[Phase],
        from: usize,
        start: &Isometry3<f64>,
        targets: &BTreeMap<Target, Isometry3<f64>>,
        keep: &impl Fn(Option<Target>) -> bool,
    ) -> Vec<Vec<Isometry3<f64>>> {
        let mut pose = *start;
        let mut paths = Vec::new();
        for phase in &phases[from + 1..] {
            match phase {
                Phase::Transport { .. } => break,
                Phase::Gripper { .. } => {}
                Phase::Move {
                    dmp,
                    target,
                    duration_secs,
                    relative,
                } => {
                    if !keep(Some(*target)) {
                        continue;
                    }
                    let Some(goal) = targets.get(target) else {
                        break;
                    };
                    let Ok((_, path)) =
                        phase_path(dmp, &pose, goal, *relative, *duration_secs, self.options.dt)
                    else {
                        break;
                    };
                    pose = if *relative {
                        path.last().copied().unwrap_or(pose)
                    } else {
                        *goal
                    };
                    paths.push(path);
                }
            }
        }
        paths
    }

    /// Like [`Self::solve`], for a sample of a continuous path: the answer must be near the
    /// previous sample.
    /// How long a minimum-jerk joint move takes: at least `duration`, and long enough that no
    /// joint passes 80 % of its velocity limit (the path peaks at 1.875 times its mean speed).
    fn transport_duration(&self, q0: &[f64], q1: &[f64], duration: f64) -> f64 {
        let needed = self
            .robot
            .active_joints()
            .iter()
            .zip(q0.iter().zip(q1))
            .filter_map(|(&j, (a, b))| {
                self.robot.joints[j]
                    .velocity_limit
                    .map(|v| 1.875 * (b - a).abs() / (0.8 * v))
            })
            .fold(duration, f64::max);
        (needed / self.options.dt).ceil() * self.options.dt
    }

    /// The samples (after the first) of a transport from `q0` to `q1` lasting at least
    /// `duration`: a minimum-jerk path in joint space, unless that path sags below both of
    /// its ends (into the table or through a container on the way); then the gripper follows
    /// a Cartesian arc a little above the straight line between the two poses, by IK from
    /// sample to sample. When the arc cannot be followed either, the transport goes through a
    /// via point above the middle, each half planned the same way (`depth` levels at most).
    fn transport_path(
        &self,
        q0: &[f64],
        q1: &[f64],
        duration: f64,
        depth: usize,
    ) -> Vec<(f64, Vec<f64>)> {
        let min_jerk = |s: f64| s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        let duration = self.transport_duration(q0, q1, duration);
        let n = (duration / self.options.dt).round().max(1.0) as usize;
        let joint: Vec<(f64, Vec<f64>)> = (1..=n)
            .map(|i| {
                let s = i as f64 / n as f64;
                let m = min_jerk(s);
                (
                    s * duration,
                    q0.iter().zip(q1).map(|(a, b)| a + (b - a) * m).collect(),
                )
            })
            .collect();
        let start = self.grasp_pose(q0);
        let goal = self.grasp_pose(q1);
        let floor = start.translation.z.min(goal.translation.z) - 0.01;
        if joint
            .iter()
            .all(|(_, q)| self.grasp_pose(q).translation.z >= floor)
        {
            return joint;
        }
        let mut q = q0.to_vec();
        let mut arc = Vec::with_capacity(n);
        for i in 1..=n {
            let s = i as f64 / n as f64;
            let m = min_jerk(s);
            let p = start.translation.vector.lerp(&goal.translation.vector, m)
                + Vector3::new(0.0, 0.0, 0.05 * (std::f64::consts::PI * m).sin());
            let pose = iso(Point3::from(p), start.rotation.slerp(&goal.rotation, m));
            match self.solve_near(&q, &(self.base.inverse() * pose)) {
                Some(next) => q = next,
                None => return self.via_path(q0, q1, duration, depth).unwrap_or(joint),
            }
            arc.push((s * duration, q.clone()));
        }
        arc
    }

    /// A transport in two halves through a via point above the middle of its ends.
    fn via_path(
        &self,
        q0: &[f64],
        q1: &[f64],
        duration: f64,
        depth: usize,
    ) -> Option<Vec<(f64, Vec<f64>)>> {
        if depth == 0 {
            return None;
        }
        let (start, goal) = (self.grasp_pose(q0), self.grasp_pose(q1));
        let mid = start.translation.vector.lerp(&goal.translation.vector, 0.5);
        let high = start.translation.z.max(goal.translation.z) + 0.05;
        let via = iso(
            Point3::new(mid.x, mid.y, high),
            start.rotation.slerp(&goal.rotation, 0.5),
        );
        let seed: Vec<f64> = q0.iter().zip(q1).map(|(a, b)| 0.5 * (a + b)).collect();
        let q_via = self.solve(&seed, &(self.base.inverse() * via))?;
        let mut path = self.transport_path(q0, &q_via, 0.5 * duration, depth - 1);
        let offset = path.last().map_or(0.0, |(t, _)| *t);
        // An arc ends at the via pose, not always in the via configuration: go on from
        // where the first half really ended.
        let reached = path.last().map_or(q_via, |(_, q)| q.clone());
        path.extend(
            self.transport_path(&reached, q1, 0.5 * duration, depth - 1)
                .into_iter()
                .map(|(t, q)| (t + offset, q)),
        );
        Some(path)
    }

    fn solve_near(&self, seed: &[f64], target: &Isometry3<f64>) -> Option<Vec<f64>> {
        let q = self.solve(seed, target)?;
        let jump = q
            .iter()
            .zip(seed)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        (jump <= MAX_JOINT_STEP).then_some(q)
    }

    /// Slows the trajectory where a joint would pass 90 % of its velocity limit: each sample
    /// interval is stretched as needed (the path stays the same), and skill call times follow.
    fn retime(&self, samples: &mut [Sample], calls: &mut [SkillCall]) {
        let limits = self.joint_limits();
        let old: Vec<f64> = samples.iter().map(|s| s.t).collect();
        let columns: Vec<Vec<f64>> = (0..limits.len())
            .map(|j| samples.iter().map(|s| s.q[j]).collect())
            .collect();
        let new = super::timing::parameterise(&old, &columns, &limits);
        if let (Some(a), Some(b)) = (old.last(), new.last()) {
            tracing::info!(
                "time-parameterised to the joints' limits: {:.2} s of motion ({:+.2} s)",
                b - new[0],
                (b - new[0]) - (a - old[0])
            );
        }
        for (s, t) in samples.iter_mut().zip(new) {
            s.t = t;
        }
        // Old time -> new time, piecewise linear through the samples.
        let map = |x: f64| {
            let k = old.partition_point(|&o| o < x).min(old.len() - 1);
            if k == 0 || old[k] == old[k - 1] {
                return samples[k].t;
            }
            let f = (x - old[k - 1]) / (old[k] - old[k - 1]);
            samples[k - 1].t + f * (samples[k].t - samples[k - 1].t)
        };
        if !old.is_empty() {
            for c in calls.iter_mut() {
                c.start_secs = map(c.start_secs);
                c.end_secs = map(c.end_secs);
            }
        }
    }

    /// The limits of the active joints: the URDF's velocity limit, and the acceleration and
    /// jerk limits the scene's robot section gives (`robot.joint_limits`).
    pub fn joint_limits(&self) -> Vec<super::timing::Limits> {
        self.robot
            .active_joints()
            .iter()
            .map(|&j| {
                let joint = &self.robot.joints[j];
                let extra = self.scene.robot.joint_limits.get(&joint.name);
                super::timing::Limits {
                    velocity: joint.velocity_limit,
                    acceleration: extra.and_then(|l| l.max_acceleration),
                    jerk: extra.and_then(|l| l.max_jerk),
                }
            })
            .collect()
    }

    /// Warnings where a joint would move faster than its velocity limit.
    fn check_velocities(&self, samples: &[Sample]) -> Vec<String> {
        let mut warnings = Vec::new();
        for (c, &j) in self.robot.active_joints().iter().enumerate() {
            let Some(limit) = self.robot.joints[j].velocity_limit else {
                continue;
            };
            let worst = samples
                .windows(2)
                .filter(|w| w[1].t > w[0].t)
                .map(|w| ((w[1].q[c] - w[0].q[c]).abs() / (w[1].t - w[0].t), w[1].t))
                .max_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((speed, at)) = worst
                && speed > limit
            {
                warnings.push(format!(
                    "joint {} moves at {speed:.2} (limit {limit}) near t = {at:.2} s",
                    self.robot.joints[j].name
                ));
            }
        }
        warnings
    }
}

/// Parses steps and plans them: the CLI's and the studio's entry point.
pub fn plan_text(
    robot: &Robot,
    scene: &Scene,
    skills: &SkillLibrary,
    vocab: &Vocabulary,
    steps: &str,
    options: PlanOptions,
) -> Result<Plan, PlanError> {
    let steps = parse_steps(steps, vocab)?;
    Planner::new(robot, scene, skills, options)?.plan(&steps)
}

/// The robot's resting configuration (`robot.home`) as values of its active joints;
/// joints not named are 0.
pub fn home_configuration(scene: &Scene, robot: &Robot) -> Result<Vec<f64>, PlanError> {
    let mut q = vec![0.0; robot.dof()];
    for (name, v) in &scene.robot.home {
        let j = robot
            .joint(name)
            .ok_or_else(|| PlanError::UnknownHomeJoint(name.clone()))?;
        let slot = robot
            .active_joints()
            .iter()
            .position(|&a| a == j)
            .ok_or_else(|| PlanError::FixedHomeJoint(name.clone()))?;
        q[slot] = *v;
    }
    Ok(q)
}
