//! The kitchen world: a rapier3d simulation of a plan in a scene, with success checks.
//!
//! The arm follows the planned joint trajectory kinematically (one kinematic body per link,
//! colliders from the URDF visuals). When the fingers close on an object a fixed joint ties it
//! to the hand; opening releases it. Containers are hollow and open on top; what an object
//! holds is a heap of small spheres that leave it when it is tilted. The world steps at a
//! fixed rate and is deterministic for a seed. The arm does not collide with the object of
//! the skill it is running (the grasp is a joint; the fingers are boxes), but does with
//! everything else, so a sweep that knocks something over shows.

pub mod checks;
pub mod convert;
pub mod lesson;
pub mod replay;
pub mod state;
pub mod world;

use std::collections::BTreeMap;
use std::io::Write;

use nalgebra::{Isometry3, Point3};
use rapier3d::prelude::*;
use serde::Serialize;

pub use checks::Outcome;
use checks::{ObjectReading, Snapshot};
pub use state::{
    ObjectState, ParticleGroup, RECORD_FORMAT, RecordError, RecordHeader, StateRecord, WorldState,
};

use crate::motion::planner::Plan;
use crate::motion::robot::Robot;
use crate::progress::Progress;
use crate::scene::{Goal, Scene};

/// How the simulation runs.
#[derive(Debug, Clone, Copy)]
pub struct SimOptions {
    /// Physics steps per second.
    pub hz: f64,
    /// Seed of the particles' start jitter.
    pub seed: u64,
    /// Particles per object that holds something (`None`: the scene's counts).
    pub particles: Option<u32>,
    /// Time simulated before the plan starts, for the heaps of particles to settle.
    pub settle_secs: f64,
    /// States per second written to the record.
    pub record_hz: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            hz: 240.0,
            seed: 7,
            particles: None,
            settle_secs: 0.5,
            record_hz: 30.0,
        }
    }
}

/// Errors that stop a simulation before it runs.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{0}")]
    Setup(String),
    #[error("cannot write the record: {0}")]
    Record(#[from] std::io::Error),
}

/// What became of one step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepOutcome {
    pub index: usize,
    pub step: String,
    pub success: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// When it was checked (the end of its last skill).
    pub at_secs: f64,
}

/// What became of one goal of a task.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalOutcome {
    pub goal: String,
    pub success: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// An object at the end.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectReport {
    pub name: String,
    pub xyz: [f64; 3],
    pub quat: [f64; 4],
    pub at_rest: bool,
    pub moved_m: f64,
}

/// Where the particles of one object ended up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParticleReport {
    pub class: String,
    pub count: usize,
    /// Particles inside each container (only containers holding any).
    pub inside: BTreeMap<String, usize>,
    /// Particles still in the object they started in.
    pub left_in_source: usize,
    /// Particles on the floor.
    pub spilled_off_table: usize,
}

/// The result of a simulation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimReport {
    pub success: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
    pub steps: Vec<StepOutcome>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub goals: Vec<GoalOutcome>,
    pub objects: Vec<ObjectReport>,
    pub particles: BTreeMap<String, ParticleReport>,
    pub duration_secs: f64,
    pub physics_steps: usize,
    pub hz: f64,
    pub warnings: Vec<String>,
}

/// What a step asks for, from the skill calls the planner made for it.
enum Expect {
    Held(usize),
    InRegion(usize, String),
    On(usize, usize),
    OnTable(usize),
    Poured(usize, usize, f64),
}

struct Grasp {
    object: usize,
    joint: ImpulseJointHandle,
}

/// How long after its last skill a step is checked.
const STEP_SETTLE_SECS: f64 = 0.5;
/// How long the world runs on after the plan before the task's goals are checked.
const END_SETTLE_SECS: f64 = 1.5;

/// Simulates a plan in a scene. `task` names the scene task whose goals decide success;
/// without it, success means every step succeeded. States are written to `record` (JSON
/// lines: a header, then one `WorldState` per line) at `options.record_hz`.
pub fn simulate(
    scene: &Scene,
    robot: &Robot,
    plan: &Plan,
    task: Option<&str>,
    options: &SimOptions,
    record: Option<&mut dyn Write>,
) -> Result<SimReport, SimError> {
    simulate_with_progress(
        scene,
        robot,
        plan,
        task,
        options,
        record,
        &Progress::hidden(),
    )
}

/// [`simulate`], counting the physics steps on a progress bar labelled `label`.
pub fn simulate_with_progress(
    scene: &Scene,
    robot: &Robot,
    plan: &Plan,
    task: Option<&str>,
    options: &SimOptions,
    mut record: Option<&mut dyn Write>,
    progress: &Progress,
) -> Result<SimReport, SimError> {
    let setup = SimError::Setup;
    if !(options.hz.is_finite() && (30.0..=2000.0).contains(&options.hz)) {
        return Err(setup(format!(
            "the step rate must be 30 to 2000 Hz, got {}",
            options.hz
        )));
    }
    let names: Vec<&str> = robot
        .active_joints()
        .iter()
        .map(|&j| robot.joints[j].name.as_str())
        .collect();
    if plan
        .joints
        .iter()
        .map(String::as_str)
        .ne(names.iter().copied())
    {
        return Err(setup(format!(
            "the plan moves joints [{}] but the scene's robot has [{}]",
            plan.joints.join(", "),
            names.join(", ")
        )));
    }
    let task = match task {
        Some(name) => Some(scene.task(name).ok_or_else(|| {
            let names: Vec<&str> = scene.tasks.iter().map(|t| t.name.as_str()).collect();
            setup(format!("no task '{name}' (tasks: {})", names.join(", ")))
        })?),
        None => None,
    };
    let grasp_link = robot.link(&scene.robot.grasp_frame).ok_or_else(|| {
        setup(format!(
            "the robot has no link '{}'",
            scene.robot.grasp_frame
        ))
    })?;
    let base = scene.robot.base.isometry();
    let mut warnings = crate::motion::workbench::warnings(scene, robot);
    let (q0, _) = plan.sample_at(0.0);
    let mut w = world::build(scene, robot, &base, &q0, options, &mut warnings).map_err(setup)?;
    // The hand: the nearest link at or above the grasp frame that has a body.
    let (hand_link, hand_body) = {
        let mut link = grasp_link;
        loop {
            if let Some(body) = w.links[link] {
                break Some((link, body));
            }
            match robot.links[link].parent_joint {
                Some(j) => link = robot.joints[j].parent,
                None => break None,
            }
        }
    }
    .ok_or_else(|| setup("no link at or above the grasp frame has a shape to hold with".into()))?;
    // The object of each skill call, looked up once.
    let call_objects: Vec<(f64, f64, Option<usize>)> = plan
        .skill_calls
        .iter()
        .map(|c| (c.start_secs, c.end_secs, named(scene, &c.object)))
        .collect();
    let start: Vec<Isometry3<f64>> = scene.objects.iter().map(|o| o.pose.isometry()).collect();
    let expectations = expectations(scene, plan, task);

    if let Some(out) = record.as_deref_mut() {
        let header = RecordHeader {
            format: RECORD_FORMAT.into(),
            scene: scene.name.clone(),
            joints: plan.joints.clone(),
            hz: options.record_hz,
        };
        serde_json::to_writer(&mut *out, &header).map_err(std::io::Error::other)?;
        out.write_all(b"\n")?;
    }

    let dt = 1.0 / options.hz;
    let settle_steps = (options.settle_secs / dt).round() as i64;
    let plan_steps = (plan.duration_secs() / dt).ceil() as i64;
    let end_steps = (END_SETTLE_SECS.max(options.settle_secs) / dt).round() as i64;
    progress.set_length((settle_steps + plan_steps + end_steps).max(0) as u64);
    let mut grasp: Option<Grasp> = None;
    let mut prev_gripper = plan.sample_at(0.0).1;
    let mut step_results: Vec<Option<StepOutcome>> = vec![None; plan.steps.len()];
    let mut next_record = 0.0;
    let record_dt = 1.0 / options.record_hz.max(1e-3);
    let mut physics_steps = 0;
    // Steps whose check time has come, in time order.
    let mut checks: Vec<(f64, usize)> = expectations.iter().map(|(i, (at, _))| (*at, *i)).collect();
    checks.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut next_check = 0;

    for k in -settle_steps..(plan_steps + end_steps) {
        let t = k as f64 * dt;
        let t_next = t + dt;
        let (q, g) = plan.sample_at(t_next.max(0.0));
        let poses = robot.forward(&q);
        // Gripper events: closing on an object creates the grasp, opening releases it.
        if t >= 0.0 {
            if grasp.is_none() && g < prev_gripper - 1e-6 {
                let grasp_point = Point3::from((base * poses[grasp_link]).translation.vector);
                let object_poses: Vec<Isometry3<f64>> = w
                    .objects
                    .iter()
                    .map(|b| convert::isometry(w.physics.bodies[b.handle].position()))
                    .collect();
                if let Some(object) = graspable_at(scene, &object_poses, &grasp_point) {
                    let hand_pose = base * poses[hand_link];
                    let joint = FixedJointBuilder::new()
                        .local_frame1(convert::pose(&(hand_pose.inverse() * object_poses[object])))
                        .local_frame2(Pose::IDENTITY)
                        .contacts_enabled(false);
                    let handle = w.physics.impulse_joints.insert(
                        hand_body,
                        w.objects[object].handle,
                        joint,
                        true,
                    );
                    grasp = Some(Grasp {
                        object,
                        joint: handle,
                    });
                }
            } else if g > prev_gripper + 1e-6
                && let Some(held) = grasp.take()
            {
                w.physics.impulse_joints.remove(held.joint, true);
            }
            prev_gripper = g;
        }
        // The arm does not touch the object of the skill it runs, nor the one it holds.
        let busy: Vec<usize> = call_objects
            .iter()
            .filter(|(start, end, _)| *start <= t && t <= *end)
            .filter_map(|(_, _, object)| *object)
            .chain(grasp.as_ref().map(|g| g.object))
            .collect();
        for (i, body) in w.objects.iter().enumerate() {
            let groups = world::object_groups(!busy.contains(&i));
            for &c in &body.colliders {
                if w.physics.colliders[c].collision_groups() != groups {
                    w.physics.colliders[c].set_collision_groups(groups);
                }
            }
        }
        for (i, body) in w.links.iter().enumerate() {
            if let Some(h) = body {
                w.physics.bodies[*h].set_next_kinematic_position(convert::pose(&(base * poses[i])));
            }
        }
        w.physics.step();
        physics_steps += 1;
        progress.inc(1);

        if t_next >= 0.0 {
            while next_check < checks.len() && checks[next_check].0 <= t_next + 1e-9 {
                let index = checks[next_check].1;
                let snap = snapshot(scene, &w, &grasp, &start);
                step_results[index] = Some(check_step(
                    plan,
                    index,
                    &expectations[&index].1,
                    &snap,
                    t_next,
                ));
                next_check += 1;
            }
            if let Some(out) = record.as_deref_mut()
                && t_next + 1e-9 >= next_record
            {
                let (q, g) = plan.sample_at(t_next);
                let state = world_state(scene, &w, t_next, q, g);
                serde_json::to_writer(&mut *out, &state).map_err(std::io::Error::other)?;
                out.write_all(b"\n")?;
                next_record += record_dt;
            }
        }
    }

    let end = snapshot(scene, &w, &grasp, &start);
    let mishaps = end.mishaps();
    let steps: Vec<StepOutcome> = plan
        .steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            step_results[i].clone().unwrap_or_else(|| StepOutcome {
                index: s.index,
                step: s.step.clone(),
                success: false,
                reason: Some(match &s.reason {
                    Some(r) => format!("not planned: {r}"),
                    None => "the plan has no skill for this step".into(),
                }),
                at_secs: 0.0,
            })
        })
        .collect();
    let goals: Vec<GoalOutcome> = match task {
        Some(task) => task
            .goals
            .iter()
            .map(|g| {
                let o = check_goal(scene, g, &end);
                GoalOutcome {
                    goal: describe_goal(g),
                    success: o.success,
                    reason: o.reason,
                }
            })
            .chain(mishaps.iter().map(|m| GoalOutcome {
                goal: "nothing falls off the table or over".into(),
                success: false,
                reason: Some(m.clone()),
            }))
            .collect(),
        None => Vec::new(),
    };
    let success = match task {
        Some(_) => goals.iter().all(|g| g.success),
        None => !steps.is_empty() && steps.iter().all(|s| s.success) && mishaps.is_empty(),
    };
    if task.is_none() {
        warnings.extend(mishaps);
    }
    Ok(SimReport {
        success,
        task: task.map(|t| t.name.clone()),
        steps,
        goals,
        objects: object_reports(scene, &end, &start),
        particles: particle_reports(scene, &end),
        duration_secs: plan.duration_secs(),
        physics_steps,
        hz: options.hz,
        warnings,
    })
}

/// The object a skill call names (exactly its `SceneObject::name`).
fn named(scene: &Scene, name: &str) -> Option<usize> {
    scene.objects.iter().position(|o| o.name() == name)
}

/// The graspable object whose body (at `poses`, scene order) holds the point, within 1.5 cm,
/// nearest first: what the fingers close on. The replay of a plan uses the same test.
pub(crate) fn graspable_at(
    scene: &Scene,
    poses: &[Isometry3<f64>],
    p: &Point3<f64>,
) -> Option<usize> {
    let tol = 0.015;
    scene
        .objects
        .iter()
        .zip(poses)
        .enumerate()
        .filter(|(_, (o, _))| o.graspable)
        .filter_map(|(i, (o, pose))| {
            let local = pose.inverse() * p;
            let [sx, sy, sz] = o.size;
            let within = match o.shape {
                crate::scene::ObjectShape::Box => {
                    local.x.abs() <= 0.5 * sx + tol && local.y.abs() <= 0.5 * sy + tol
                }
                _ => local.x.hypot(local.y) <= 0.5 * sx + tol,
            } && local.z.abs() <= 0.5 * sz + tol;
            within.then(|| (i, local.coords.norm()))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

fn snapshot<'a>(
    scene: &'a Scene,
    w: &world::World,
    grasp: &Option<Grasp>,
    start: &'a [Isometry3<f64>],
) -> Snapshot<'a> {
    let objects = w
        .objects
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let body = &w.physics.bodies[b.handle];
            ObjectReading {
                pose: convert::isometry(body.position()),
                linvel: convert::to_vector(body.linvel()),
                angvel: convert::to_vector(body.angvel()),
                held: grasp.as_ref().is_some_and(|g| g.object == i),
            }
        })
        .collect();
    let particles = w
        .particles
        .iter()
        .map(|g| {
            (
                g.source,
                g.bodies
                    .iter()
                    .map(|h| convert::to_point(w.physics.bodies[*h].translation()))
                    .collect(),
            )
        })
        .collect();
    Snapshot {
        scene,
        objects,
        particles,
        start,
    }
}

fn world_state(scene: &Scene, w: &world::World, t: f64, q: Vec<f64>, gripper: f64) -> WorldState {
    WorldState {
        t,
        q,
        gripper,
        objects: scene
            .objects
            .iter()
            .zip(&w.objects)
            .map(|(o, b)| {
                ObjectState::from_pose(
                    o.name(),
                    &convert::isometry(w.physics.bodies[b.handle].position()),
                )
            })
            .collect(),
        particles: w
            .particles
            .iter()
            .map(|g| ParticleGroup {
                source: scene.objects[g.source].name().to_string(),
                class: g.class.clone(),
                radius_m: world::PARTICLE_RADIUS_M,
                positions: g
                    .bodies
                    .iter()
                    .map(|h| {
                        let p = w.physics.bodies[*h].translation();
                        [p.x, p.y, p.z]
                    })
                    .collect(),
            })
            .collect(),
    }
}

/// The check of every planned step, with the time it is made.
fn expectations(
    scene: &Scene,
    plan: &Plan,
    task: Option<&crate::scene::Task>,
) -> BTreeMap<usize, (f64, Expect)> {
    // Skill calls name objects exactly (`SceneObject::name`); goals as the scene file does.
    let index_of = |name: &str| named(scene, name);
    let goal_index = |name: &str| scene.object_index(name);
    let mut out = BTreeMap::new();
    for (i, step) in plan.steps.iter().enumerate() {
        if !step.ok {
            continue;
        }
        let calls: Vec<_> = plan
            .skill_calls
            .iter()
            .filter(|c| c.step_index == step.index)
            .collect();
        let Some(last) = calls.last() else {
            continue;
        };
        let Some(object) = index_of(&last.object) else {
            continue;
        };
        let target = last.target.as_deref();
        let expect = match last.skill.as_str() {
            "pick_and_pour" => {
                let Some(into) = target.and_then(index_of) else {
                    continue;
                };
                let min_share = task
                    .and_then(|t| {
                        t.goals.iter().find_map(|g| match g {
                            Goal::Poured {
                                from,
                                into: to,
                                min_share,
                            } if goal_index(from) == Some(object)
                                && goal_index(to) == Some(into) =>
                            {
                                Some(*min_share)
                            }
                            _ => None,
                        })
                    })
                    .unwrap_or(0.5);
                Expect::Poured(object, into, min_share)
            }
            s if s.ends_with("_pick") => Expect::Held(object),
            _ => match target {
                Some(t) if scene.region(t).is_some() => Expect::InRegion(object, t.to_string()),
                Some(t) => match index_of(t) {
                    Some(support) => Expect::On(object, support),
                    None => Expect::OnTable(object),
                },
                None => Expect::OnTable(object),
            },
        };
        // Checked a moment after the skill ends, so what was let go has come to rest.
        let at = calls.iter().map(|c| c.end_secs).fold(0.0, f64::max) + STEP_SETTLE_SECS;
        out.insert(i, (at, expect));
    }
    out
}

fn check_step(plan: &Plan, index: usize, expect: &Expect, snap: &Snapshot, at: f64) -> StepOutcome {
    let scene = snap.scene;
    let mut outcome = match expect {
        Expect::Held(o) => snap.check_held(*o),
        Expect::InRegion(o, r) => match scene.region(r) {
            Some(region) => snap.check_in_region(*o, r, &region.area()),
            None => Outcome::fail(format!("no region '{r}'")),
        },
        Expect::On(o, s) => snap.check_on(*o, *s),
        Expect::OnTable(o) => snap.check_on_table(*o),
        Expect::Poured(from, into, share) => snap.check_poured(*from, *into, *share),
    };
    if outcome.success
        && let Some(m) = snap.mishaps().into_iter().next()
    {
        outcome = Outcome::fail(m);
    }
    StepOutcome {
        index: plan.steps[index].index,
        step: plan.steps[index].step.clone(),
        success: outcome.success,
        reason: outcome.reason,
        at_secs: at,
    }
}

fn check_goal(scene: &Scene, goal: &Goal, snap: &Snapshot) -> Outcome {
    let index_of = |name: &str| scene.object_index(name);
    match goal {
        Goal::InRegion { object, region } => match (index_of(object), scene.region(region)) {
            (Some(o), Some(r)) => snap.check_in_region(o, region, &r.area()),
            _ => Outcome::fail(format!("the scene has no '{object}' or region '{region}'")),
        },
        Goal::On { object, support } => match (index_of(object), index_of(support)) {
            (Some(o), Some(s)) => snap.check_on(o, s),
            _ => Outcome::fail(format!("the scene has no '{object}' or '{support}'")),
        },
        Goal::Poured {
            from,
            into,
            min_share,
        } => match (index_of(from), index_of(into)) {
            (Some(f), Some(i)) => snap.check_poured(f, i, *min_share),
            _ => Outcome::fail(format!("the scene has no '{from}' or '{into}'")),
        },
    }
}

fn describe_goal(goal: &Goal) -> String {
    match goal {
        Goal::InRegion { object, region } => format!("{object} in {region}"),
        Goal::On { object, support } => format!("{object} on {support}"),
        Goal::Poured {
            from,
            into,
            min_share,
        } => {
            format!(
                "{:.0} % of the {from} poured into the {into}",
                100.0 * min_share
            )
        }
    }
}

fn object_reports(scene: &Scene, snap: &Snapshot, start: &[Isometry3<f64>]) -> Vec<ObjectReport> {
    scene
        .objects
        .iter()
        .zip(&snap.objects)
        .zip(start)
        .map(|((o, r), s)| {
            let state = ObjectState::from_pose(o.name(), &r.pose);
            ObjectReport {
                name: state.name,
                xyz: state.xyz,
                quat: state.quat,
                at_rest: r.at_rest(),
                moved_m: (r.pose.translation.vector - s.translation.vector).norm(),
            }
        })
        .collect()
}

fn particle_reports(scene: &Scene, snap: &Snapshot) -> BTreeMap<String, ParticleReport> {
    let floor = scene.table.center[2] - 0.5 * scene.table.size[2];
    let mut out = BTreeMap::new();
    for (source, positions) in &snap.particles {
        let mut inside = BTreeMap::new();
        for (i, o) in scene.objects.iter().enumerate() {
            if !o.container || i == *source {
                continue;
            }
            let (n, _) = snap.poured(*source, i);
            if n > 0 {
                inside.insert(o.name().to_string(), n);
            }
        }
        let o = &scene.objects[*source];
        out.insert(
            o.name().to_string(),
            ParticleReport {
                class: o
                    .contents
                    .as_ref()
                    .map_or_else(String::new, |c| c.class.clone()),
                count: positions.len(),
                inside,
                left_in_source: {
                    let inverse = snap.objects[*source].pose.inverse();
                    positions
                        .iter()
                        .filter(|p| world::inside(o, &(inverse * **p), 0.0))
                        .count()
                },
                spilled_off_table: positions.iter().filter(|p| p.z < floor).count(),
            },
        );
    }
    out
}
