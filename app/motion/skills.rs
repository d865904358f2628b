//! The skill library: named motions (top-down pick, side place, pick-and-pour, ...) made of
//! phases, each a Cartesian DMP learned from a shipped demonstration and re-targeted to poses
//! the planner computes from the scene, or a gripper event.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::dmp::{CartesianDmp, DmpError, FitOptions, Trajectory};
use crate::fsutil::{FileError, parse_json, read_text};

const BUNDLED_SKILLS: &str = include_str!("../../assets/skills/skills.json");
const BUNDLED_VERBS: &str = include_str!("../../assets/skills/verbs.json");
const BUNDLED_DEMOS: &[(&str, &str)] = &[
    (
        "demos/reach.csv",
        include_str!("../../assets/skills/demos/reach.csv"),
    ),
    (
        "demos/transport.csv",
        include_str!("../../assets/skills/demos/transport.csv"),
    ),
    (
        "demos/tilt.csv",
        include_str!("../../assets/skills/demos/tilt.csv"),
    ),
];

/// A skill library or verb table that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SkillError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Demo(#[from] DmpError),
}

/// Where a phase goes: a pose the planner computes for the skill call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// Above the object, ready to grasp.
    Pregrasp,
    /// Where the gripper closes on the object.
    Grasp,
    /// Above the grasp, object held.
    Lift,
    /// Above the place, object held.
    Preplace,
    /// Where the object is let go.
    Place,
    /// Above the place, gripper open.
    Retreat,
    /// Over the container being poured into.
    Pour,
}

/// A gripper event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GripperEvent {
    Open,
    Close,
}

/// How a move phase is carried out.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum Space {
    /// The grasp frame follows a Cartesian DMP (IK at every sample).
    #[default]
    Cartesian,
    /// The joints move on a minimum-jerk path to the target's IK solution: for transports
    /// between skills, where a straight Cartesian path may cross joint limits.
    Joint,
}

/// The frame a Cartesian phase's demonstration is replayed in.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum Frame {
    /// The DMP runs from the current pose to the target in the world frame.
    #[default]
    World,
    /// The demonstrated motion relative to its own start is replayed relative to the
    /// gripper's current pose (a tilt or roll that returns where it began).
    Gripper,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct PhaseFile {
    #[serde(default)]
    space: Space,
    #[serde(default)]
    frame: Frame,
    #[serde(default)]
    demo: Option<String>,
    #[serde(default)]
    reverse: bool,
    #[serde(default)]
    to: Option<Target>,
    #[serde(default)]
    gripper: Option<GripperEvent>,
    duration_secs: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DemoRef {
    file: String,
    weights: usize,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SkillFile {
    name: String,
    phases: Vec<PhaseFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LibraryFile {
    format: String,
    demos: BTreeMap<String, DemoRef>,
    skills: Vec<SkillFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VerbFile {
    format: String,
    verbs: BTreeMap<String, Action>,
}

/// What a verb asks of the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    Pick,
    Place,
    /// Pour the first noun into the second: `pour cereal bowl`.
    Pour,
    /// Pour the second noun into the first, as EPIC-KITCHENS annotates `fill the bowl with
    /// cereal`: `fill bowl cereal`.
    Fill,
}

/// One phase of a skill.
#[derive(Debug, Clone)]
pub enum Phase {
    /// Move the joints on a minimum-jerk path to the IK solution of `target`.
    Transport { target: Target, duration_secs: f64 },
    /// Move the grasp frame to `target` along the DMP's shape in `duration_secs`; with
    /// `relative`, replay the demonstrated motion relative to the gripper's current pose.
    Move {
        dmp: Box<CartesianDmp>,
        target: Target,
        duration_secs: f64,
        relative: bool,
    },
    /// Open or close the gripper in place.
    Gripper {
        event: GripperEvent,
        duration_secs: f64,
    },
}

impl Phase {
    /// Where the phase moves the gripper (none for a gripper event).
    pub fn target(&self) -> Option<Target> {
        match self {
            Phase::Transport { target, .. } | Phase::Move { target, .. } => Some(*target),
            Phase::Gripper { .. } => None,
        }
    }

    /// How long the phase lasts.
    pub fn duration_secs(&self) -> f64 {
        match self {
            Phase::Transport { duration_secs, .. }
            | Phase::Move { duration_secs, .. }
            | Phase::Gripper { duration_secs, .. } => *duration_secs,
        }
    }
}

/// A named skill.
#[derive(Debug, Clone)]
pub struct Skill {
    pub name: String,
    pub phases: Vec<Phase>,
}

/// The skills and the verb table.
#[derive(Debug, Clone)]
pub struct SkillLibrary {
    pub skills: BTreeMap<String, Skill>,
    pub verbs: BTreeMap<String, Action>,
}

/// The skill names the planner calls.
pub const REQUIRED_SKILLS: &[&str] = &[
    "top_pick",
    "side_pick",
    "top_place",
    "side_place",
    "place_on",
    "pick_and_pour",
];

impl SkillLibrary {
    /// The library sous ships (assets/skills).
    pub fn bundled() -> Result<Self, SkillError> {
        Self::from_sources(
            Path::new("assets/skills"),
            BUNDLED_SKILLS,
            BUNDLED_VERBS,
            &|name| {
                BUNDLED_DEMOS
                    .iter()
                    .find(|(n, _)| *n == name)
                    .map(|(_, t)| t.to_string())
                    .ok_or_else(|| SkillError::Invalid {
                        path: PathBuf::from("assets/skills/skills.json"),
                        message: format!("no bundled demonstration '{name}'"),
                    })
            },
        )
    }

    /// A library from a folder holding `skills.json`, `verbs.json` and the demonstrations.
    pub fn load(dir: &Path) -> Result<Self, SkillError> {
        let skills = read_text(&dir.join("skills.json"), crate::limits::SKILLS)?;
        let verbs = read_text(&dir.join("verbs.json"), crate::limits::SKILLS)?;
        Self::from_sources(dir, &skills, &verbs, &|name| {
            let path = dir.join(name);
            // The path's text is inside the folder (checked by the caller); a link in it
            // must not lead out of it either, or the error could quote any file.
            if !crate::paths::resolves_inside(&path, dir) {
                return Err(SkillError::Invalid {
                    path,
                    message: "a symbolic link to a file outside the skill library's folder; \
                              copy the demonstration into the folder instead"
                        .into(),
                });
            }
            Ok(read_text(&path, crate::limits::SKILLS)?)
        })
    }

    fn from_sources(
        dir: &Path,
        skills: &str,
        verbs: &str,
        demo_text: &dyn Fn(&str) -> Result<String, SkillError>,
    ) -> Result<Self, SkillError> {
        let skills_path = dir.join("skills.json");
        let invalid = |path: &Path, message: String| SkillError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let lib: LibraryFile =
            parse_json(skills).map_err(|e| invalid(&skills_path, e.to_string()))?;
        if lib.format != "sous.skills/1" {
            return Err(invalid(
                &skills_path,
                format!("format '{}' is not 'sous.skills/1'", lib.format),
            ));
        }
        let mut fitted: BTreeMap<(String, bool), CartesianDmp> = BTreeMap::new();
        for (name, demo) in &lib.demos {
            let path = dir.join(&demo.file);
            // A demonstration lies in the library's folder: a skills.json from elsewhere
            // cannot get another file read (and quoted in an error).
            let inside = Path::new(&demo.file).components().all(|c| {
                matches!(
                    c,
                    std::path::Component::Normal(_) | std::path::Component::CurDir
                )
            });
            if !inside {
                return Err(invalid(
                    &skills_path,
                    format!(
                        "demos.{name}.file: '{}' is not a path inside the skill library's folder",
                        crate::fsutil::excerpt(&demo.file)
                    ),
                ));
            }
            let text = demo_text(&demo.file)
                .map_err(|e| invalid(&skills_path, format!("demos.{name}.file: {e}")))?;
            let mut trajectory = Trajectory::parse_csv(&text, &path)
                .map_err(|e| invalid(&skills_path, format!("demos.{name}: {e}")))?;
            for reverse in [false, true] {
                if reverse {
                    let end = *trajectory.times.last().unwrap_or(&0.0);
                    trajectory.times = trajectory.times.iter().rev().map(|t| end - t).collect();
                    trajectory.rows.reverse();
                }
                // Amplitude scaling stretches the demonstrated shape to each new start and goal.
                let options = FitOptions {
                    amplitude_scaling: true,
                    ..FitOptions::default()
                };
                let dmp = CartesianDmp::fit(&trajectory, demo.weights, &options).map_err(|e| {
                    invalid(
                        &skills_path,
                        format!("demos.{name} ({}): {e}", path.display()),
                    )
                })?;
                fitted.insert((name.clone(), reverse), dmp);
            }
        }
        let mut out = BTreeMap::new();
        for (i, s) in lib.skills.iter().enumerate() {
            let mut phases = Vec::new();
            for (k, p) in s.phases.iter().enumerate() {
                let at = format!("skills[{i}].phases[{k}]");
                let max = crate::limits::PHASE_SECS;
                if !(p.duration_secs.is_finite() && p.duration_secs > 0.0 && p.duration_secs <= max)
                {
                    return Err(invalid(
                        &skills_path,
                        format!(
                            "{at}: duration_secs must be > 0 and at most {max} (got {})",
                            p.duration_secs
                        ),
                    ));
                }
                let phase = match (p.space, &p.demo, p.to, p.gripper) {
                    (Space::Cartesian, Some(demo), Some(target), None) => {
                        let dmp = fitted.get(&(demo.clone(), p.reverse)).ok_or_else(|| {
                            invalid(&skills_path, format!("{at}: no demonstration '{demo}'"))
                        })?;
                        Phase::Move {
                            dmp: Box::new(dmp.clone()),
                            target,
                            duration_secs: p.duration_secs,
                            relative: p.frame == Frame::Gripper,
                        }
                    }
                    (Space::Joint, None, Some(target), None) => Phase::Transport {
                        target,
                        duration_secs: p.duration_secs,
                    },
                    (Space::Cartesian, None, None, Some(event)) => Phase::Gripper {
                        event,
                        duration_secs: p.duration_secs,
                    },
                    _ => {
                        return Err(invalid(
                            &skills_path,
                            format!(
                                "{at}: a phase is a demo with a target, a joint-space move to a target, or a gripper event"
                            ),
                        ));
                    }
                };
                phases.push(phase);
            }
            out.insert(
                s.name.clone(),
                Skill {
                    name: s.name.clone(),
                    phases,
                },
            );
        }
        for required in REQUIRED_SKILLS {
            if !out.contains_key(*required) {
                return Err(invalid(
                    &skills_path,
                    format!("the library has no skill '{required}'"),
                ));
            }
        }
        let verbs_path = dir.join("verbs.json");
        let v: VerbFile = parse_json(verbs).map_err(|e| invalid(&verbs_path, e.to_string()))?;
        if v.format != "sous.verbs/1" {
            return Err(invalid(
                &verbs_path,
                format!("format '{}' is not 'sous.verbs/1'", v.format),
            ));
        }
        Ok(Self {
            skills: out,
            verbs: v.verbs,
        })
    }

    pub fn skill(&self, name: &str) -> Option<&Skill> {
        self.skills.get(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bundled_library_loads_and_matches_the_files_on_disk() {
        let bundled = SkillLibrary::bundled().unwrap();
        for name in REQUIRED_SKILLS {
            assert!(bundled.skill(name).is_some(), "{name}");
        }
        assert_eq!(bundled.verbs["pour"], Action::Pour);
        let on_disk =
            SkillLibrary::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/skills"))
                .unwrap();
        assert_eq!(on_disk.skills.len(), bundled.skills.len());
    }
}
