//! The rehearsal behind the arm preview: the steps of the selected segment (or of the whole
//! lesson) planned and simulated in the background on the lesson's workbench, the
//! preview's own clock, the end effector's trail and each step's success light. Drawing it
//! is the UI's.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use super::job::{Event, Handle, Job, Wait};
use crate::motion::planner::{Plan, PlanOptions};
use crate::motion::workbench::Workbench;
use crate::scene::Scene;
use crate::sim::lesson::{Replay, SegmentFailure, start_of_segment, start_of_segment_by};
use crate::sim::{SimOptions, SimReport, simulate};

/// What the preview plays: one segment's steps or every step of the lesson.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    Segment,
    Lesson,
}

/// Where a segment starts: the scene the earlier segments leave (and which of them failed).
type Start = (Arc<Scene>, Option<SegmentFailure>);

/// The result of planning (and then simulating) a list of steps.
enum Message {
    /// The scene the steps start in, when it is not the kitchen's first state.
    Start(Start),
    Planned(Result<Box<Plan>, String>),
    Simulated(Result<Box<SimReport>, String>),
}

/// A step's state in the preview.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Light {
    Ok,
    Failed,
    Pending,
}

/// The preview's plan, simulation and clock.
pub struct Rehearsal {
    pub scope: Scope,
    pub playing: bool,
    pub speed: f64,
    pub time_secs: f64,
    pub plan: Option<Plan>,
    pub plan_error: Option<String>,
    pub sim: Option<SimReport>,
    pub sim_error: Option<String>,
    pub simulating: bool,
    /// The steps text the current plan was made for, with the earlier segments' steps
    /// (replanned when either changes).
    planned_for: Option<String>,
    /// The scene the current plan starts in: the earlier segments' end state in segment
    /// scope, else the kitchen's first state (`None`).
    pub start: Option<Arc<Scene>>,
    /// Which earlier segment failed, when one did (the segment then starts before it).
    pub start_failure: Option<SegmentFailure>,
    /// Start scenes by the earlier segments' steps: computed once, found again after an edit
    /// elsewhere, made anew after an edit before the segment (its key changes).
    starts: Arc<Mutex<HashMap<String, Start>>>,
    job: Option<Job<Message>>,
    /// Counts changes of what is drawn (plan, start scene), for the view's redraws.
    pub generation: u64,
    /// The end effector's path over the plan (world frame), sampled in time.
    pub trail: Vec<(f64, [f64; 3])>,
}

impl Default for Rehearsal {
    fn default() -> Self {
        Self {
            scope: Scope::Segment,
            playing: false,
            speed: 1.0,
            time_secs: 0.0,
            plan: None,
            plan_error: None,
            sim: None,
            sim_error: None,
            simulating: false,
            planned_for: None,
            start: None,
            start_failure: None,
            starts: Default::default(),
            job: None,
            generation: 0,
            trail: Vec::new(),
        }
    }
}

impl Rehearsal {
    /// Replans (in the background) when `steps` differ from the planned ones. `before` are the
    /// steps of the segments before this one (segment scope): the plan starts where they leave
    /// the kitchen. Empty: from the kitchen's first state.
    pub fn request(
        &mut self,
        workbench: &Arc<Workbench>,
        steps: &str,
        task: Option<String>,
        before: &[String],
    ) {
        let key = format!("{steps}\u{1}{}", before.join("\u{2}"));
        if self.planned_for.as_deref() == Some(key.as_str()) {
            return;
        }
        self.planned_for = Some(key);
        self.plan = None;
        self.plan_error = None;
        self.sim = None;
        self.sim_error = None;
        self.start = None;
        self.start_failure = None;
        self.trail.clear();
        self.time_secs = 0.0;
        self.generation += 1;
        self.job = None;
        if steps.trim().is_empty() {
            self.plan_error = Some("no steps to plan".into());
            self.simulating = false;
            return;
        }
        let wb = Arc::clone(workbench);
        let steps = steps.to_string();
        let before: Vec<String> = before.to_vec();
        let starts = Arc::clone(&self.starts);
        self.simulating = true;
        self.job = Some(Job::spawn(
            "planning and simulating",
            move |h: &Handle<Message>| {
                let start = (!before.iter().all(|s| s.trim().is_empty())).then(|| {
                    let key = before.join("\u{2}");
                    let cached = starts.lock().ok().and_then(|m| m.get(&key).cloned());
                    cached.unwrap_or_else(|| {
                        // First the world as the earlier segments' plans leave it without
                        // physics (planning only): the preview draws this segment's plan from
                        // it at once, and the simulated start replaces it when it is ready.
                        let quick = start_of_segment_by(
                            Replay::Kinematic,
                            &wb.scene,
                            &wb.robot,
                            &wb.skills,
                            &wb.vocab,
                            &before,
                            before.len(),
                            &SimOptions::default(),
                        );
                        let scene = Arc::new(quick.scene);
                        if let Ok(plan) = wb.plan(&steps, Some(&scene), PlanOptions::default()) {
                            let _ = h.send(Message::Start((Arc::clone(&scene), quick.failure)))
                                && h.send(Message::Planned(Ok(Box::new(plan))));
                        }
                        let s = start_of_segment(
                            &wb.scene,
                            &wb.robot,
                            &wb.skills,
                            &wb.vocab,
                            &before,
                            before.len(),
                            &SimOptions::default(),
                        );
                        let made = (Arc::new(s.scene), s.failure);
                        if let Ok(mut m) = starts.lock() {
                            m.insert(key, made.clone());
                        }
                        made
                    })
                });
                let scene: &Scene = start.as_ref().map_or(&wb.scene, |(s, _)| s.as_ref());
                let plan = wb
                    .plan(&steps, Some(scene), PlanOptions::default())
                    .map_err(|e| e.to_string());
                if let Some(s) = &start
                    && !h.send(Message::Start(s.clone()))
                {
                    return;
                }
                let plan = match plan {
                    Ok(p) => p,
                    Err(e) => {
                        h.send(Message::Planned(Err(e)));
                        return;
                    }
                };
                if !h.send(Message::Planned(Ok(Box::new(plan.clone())))) || h.cancelled() {
                    return;
                }
                let task = task.filter(|t| scene.task(t).is_some());
                let report = simulate(
                    scene,
                    &wb.robot,
                    &plan,
                    task.as_deref(),
                    &SimOptions::default(),
                    None,
                )
                .map(Box::new)
                .map_err(|e| e.to_string());
                h.send(Message::Simulated(report));
            },
        ));
    }

    /// Takes in what the background job has finished (`Wait::UntilDone`: all of it).
    /// Returns whether anything changed.
    pub fn poll(&mut self, workbench: &Workbench, wait: Wait) -> bool {
        let Some(job) = &mut self.job else {
            return false;
        };
        let events = job.poll(wait);
        let changed = !events.is_empty();
        for event in events {
            match event {
                Event::Message(m) => self.accept(m, workbench),
                Event::Done => {
                    self.job = None;
                    self.simulating = false;
                }
                Event::Lost(why) => {
                    self.job = None;
                    self.simulating = false;
                    if self.plan.is_none() {
                        self.plan_error = Some(why);
                    } else {
                        self.sim_error = Some(why);
                    }
                }
            }
        }
        changed
    }

    fn accept(&mut self, message: Message, workbench: &Workbench) {
        match message {
            Message::Start((scene, failure)) => {
                self.start = Some(scene);
                self.start_failure = failure;
                self.generation += 1;
            }
            Message::Planned(Ok(plan)) => {
                self.trail = trail(workbench, &plan);
                self.plan = Some(*plan);
                self.generation += 1;
            }
            Message::Planned(Err(e)) => {
                self.plan_error = Some(e);
                self.simulating = false;
            }
            Message::Simulated(r) => {
                match r {
                    Ok(report) => self.sim = Some(*report),
                    Err(e) => self.sim_error = Some(e),
                }
                self.simulating = false;
            }
        }
    }

    pub fn duration_secs(&self) -> f64 {
        self.plan.as_ref().map_or(0.0, Plan::duration_secs)
    }

    /// Advances the preview's own clock.
    pub fn tick(&mut self, dt: f64) {
        if self.playing {
            self.time_secs += dt * self.speed;
            let end = self.duration_secs();
            if self.time_secs >= end {
                self.time_secs = end;
                self.playing = false;
            }
        }
    }

    /// Plays from the start when at the end, or pauses.
    pub fn toggle_playing(&mut self) {
        if !self.playing && self.time_secs >= self.duration_secs() {
            self.time_secs = 0.0;
        }
        self.playing = !self.playing;
    }

    /// The success light of each step: planned, simulated ok, failed, pending.
    pub fn lights(&self) -> Vec<(String, Light, Option<String>)> {
        let Some(plan) = &self.plan else {
            return Vec::new();
        };
        plan.steps
            .iter()
            .map(|s| {
                if !s.ok {
                    return (s.step.clone(), Light::Failed, s.reason.clone());
                }
                match self
                    .sim
                    .as_ref()
                    .and_then(|r| r.steps.iter().find(|o| o.index == s.index))
                {
                    Some(o) if o.success => (s.step.clone(), Light::Ok, None),
                    Some(o) => (s.step.clone(), Light::Failed, o.reason.clone()),
                    None if self.simulating => (s.step.clone(), Light::Pending, None),
                    None => (s.step.clone(), Light::Pending, self.sim_error.clone()),
                }
            })
            .collect()
    }
}

/// How one step of a segment fares in the preview.
#[derive(Debug, Clone, PartialEq)]
pub struct StepVerdict {
    pub light: Light,
    /// Why it failed, in words.
    pub reason: Option<String>,
    /// It failed after an earlier step of the same plan did (which may be why): that step's
    /// text.
    pub after: Option<String>,
}

impl Rehearsal {
    /// How step `k` of segment `segment` fares in the preview, when the preview's plan holds
    /// it: the selected segment's plan in segment scope, the whole lesson's in lesson scope.
    /// `None` while it is not planned (or the plan is of other steps).
    pub fn verdict(
        &self,
        lesson: &crate::lesson::Lesson,
        selected: Option<usize>,
        segment: usize,
        k: usize,
    ) -> Option<StepVerdict> {
        let plan = self.plan.as_ref()?;
        let offset = match self.scope {
            Scope::Segment if selected == Some(segment) => 0,
            Scope::Segment => return None,
            Scope::Lesson => lesson.segments[..segment.min(lesson.segments.len())]
                .iter()
                .map(|s| s.steps.len())
                .sum(),
        };
        let entry = lesson.segments.get(segment)?.steps.get(k)?;
        let at = offset + k;
        let same = |a: &str, b: &str| a.split_whitespace().eq(b.split_whitespace());
        if !plan
            .steps
            .get(at)
            .is_some_and(|s| same(&s.step, &entry.step))
        {
            return None;
        }
        let lights = self.lights();
        let (_, light, reason) = lights.get(at)?.clone();
        let after = (light == Light::Failed)
            .then(|| {
                lights[..at]
                    .iter()
                    .find(|(_, l, _)| *l == Light::Failed)
                    .map(|(s, _, _)| s.clone())
            })
            .flatten();
        Some(StepVerdict {
            light,
            reason,
            after,
        })
    }
}

/// The grasp frame's world position along a plan, every 50 ms.
fn trail(workbench: &Workbench, plan: &Plan) -> Vec<(f64, [f64; 3])> {
    let Some(link) = workbench.robot.link(&workbench.scene.robot.grasp_frame) else {
        return Vec::new();
    };
    let base = workbench.scene.robot.base.isometry();
    let end = plan.duration_secs();
    let n = (end / 0.05).ceil() as usize;
    (0..=n)
        .map(|i| {
            let t = (i as f64 * 0.05).min(end);
            let (q, _) = plan.sample_at(t);
            let pose = base * workbench.robot.forward(&q)[link];
            let p = pose.translation.vector;
            (t, [p.x, p.y, p.z])
        })
        .collect()
}
