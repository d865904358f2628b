//! The arm preview: the plan of the selected segment (or the whole lesson) planned and
//! simulated off the UI thread, drawn by the kitchen renderer, with the end effector's trail,
//! per-step success lights, the planner's warnings and a joint-angle plot.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, channel};

use egui::{Color32, ColorImage, Pos2, Rect, Stroke, TextureHandle, TextureOptions, Vec2};

use crate::motion::planner::{Plan, PlanOptions, plan_text};
use crate::motion::robot::Robot;
use crate::motion::skills::SkillLibrary;
use crate::render::{Camera, CameraPreset, Renderer, RobotVisuals, frame_for};
use crate::scene::Scene;
use crate::sim::lesson::{SegmentFailure, start_of_segment};
use crate::sim::{SimOptions, SimReport, replay, simulate};
use crate::steps::Vocabulary;

/// The kitchen a lesson's plans run in.
pub struct Workbench {
    pub scene_path: PathBuf,
    pub scene: Scene,
    pub robot: Robot,
    pub visuals: RobotVisuals,
    pub skills: SkillLibrary,
    pub vocab: Arc<Vocabulary>,
}

impl Workbench {
    pub fn load(scene_path: &Path, vocab: Arc<Vocabulary>) -> Result<Self, String> {
        let scene = Scene::load(scene_path, &vocab).map_err(|e| e.to_string())?;
        let robot =
            crate::motion::workbench::load_robot(&scene, scene_path).map_err(|e| e.to_string())?;
        let skills = SkillLibrary::bundled().map_err(|e| e.to_string())?;
        let visuals = RobotVisuals::new(&robot);
        Ok(Self {
            scene_path: scene_path.to_path_buf(),
            scene,
            robot,
            visuals,
            skills,
            vocab,
        })
    }
}

/// What the preview plays: one segment's steps or every step of the lesson.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    Segment,
    Lesson,
}

/// Where a segment starts: the scene the earlier segments leave (and which of them failed).
type Start = (Arc<Scene>, Option<SegmentFailure>);

/// The result of planning (and then simulating) a list of steps.
enum JobMessage {
    /// The scene the steps start in, when it is not the kitchen's first state.
    Start(Start),
    Planned(Result<Box<Plan>, String>),
    Simulated(Result<Box<SimReport>, String>),
}

/// The preview's state.
pub struct Preview {
    pub scope: Scope,
    pub playing: bool,
    pub speed: f64,
    pub time_secs: f64,
    pub camera: Camera,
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
    starts: Arc<std::sync::Mutex<std::collections::HashMap<String, Start>>>,
    job: Option<Receiver<JobMessage>>,
    renderer: Option<Result<Renderer, String>>,
    /// egui's wgpu device: when given, the kitchen is drawn on it into a texture egui samples
    /// directly; otherwise on a device of its own and read back.
    gpu: Option<egui_wgpu::RenderState>,
    native: Option<egui::TextureId>,
    /// Why the preview cannot draw, once, for the studio's messages.
    pub renderer_error: Option<String>,
    texture: Option<TextureHandle>,
    rendered: Option<(f64, [u64; 5], [u32; 2], u64)>,
    plan_generation: u64,
    /// The end effector's path over the plan (world frame), sampled in time.
    trail: Vec<(f64, [f64; 3])>,
}

impl Preview {
    pub fn new(workbench: Option<&Workbench>, gpu: Option<egui_wgpu::RenderState>) -> Self {
        let camera = workbench
            .map(|w| CameraPreset::Front.camera(&w.scene))
            .unwrap_or(Camera {
                yaw_deg: 0.0,
                pitch_deg: 25.0,
                distance_m: 2.0,
                target: [0.0; 3],
                fov_y_deg: 45.0,
            });
        Self {
            scope: Scope::Segment,
            playing: false,
            speed: 1.0,
            time_secs: 0.0,
            camera,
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
            renderer: None,
            gpu,
            native: None,
            renderer_error: None,
            texture: None,
            rendered: None,
            plan_generation: 0,
            trail: Vec::new(),
        }
    }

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
        self.plan_generation += 1;
        if steps.trim().is_empty() {
            self.plan_error = Some("no steps to plan".into());
            self.job = None;
            self.simulating = false;
            return;
        }
        let (tx, rx) = channel();
        let wb = Arc::clone(workbench);
        let steps = steps.to_string();
        let before: Vec<String> = before.to_vec();
        let starts = Arc::clone(&self.starts);
        self.simulating = true;
        let spawned = std::thread::Builder::new()
            .name("plan and simulate".into())
            .spawn(move || {
                let start = (!before.iter().all(|s| s.trim().is_empty())).then(|| {
                    let key = before.join("\u{2}");
                    let cached = starts.lock().ok().and_then(|m| m.get(&key).cloned());
                    cached.unwrap_or_else(|| {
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
                let plan = plan_text(
                    &wb.robot,
                    scene,
                    &wb.skills,
                    &wb.vocab,
                    &steps,
                    PlanOptions::default(),
                );
                if let Some(s) = &start
                    && tx.send(JobMessage::Start(s.clone())).is_err()
                {
                    return;
                }
                let plan = match plan {
                    Ok(p) => p,
                    Err(e) => {
                        let _ = tx.send(JobMessage::Planned(Err(e)));
                        return;
                    }
                };
                if tx
                    .send(JobMessage::Planned(Ok(Box::new(plan.clone()))))
                    .is_err()
                {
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
                let _ = tx.send(JobMessage::Simulated(report));
            });
        match spawned {
            Ok(_) => self.job = Some(rx),
            Err(e) => {
                self.simulating = false;
                self.plan_error = Some(format!("cannot start the planner: {e}"));
            }
        }
    }

    /// Waits for the background job to finish (screenshots and tests).
    pub fn wait(&mut self, workbench: &Workbench) {
        while self.job.is_some() {
            let Some(rx) = &self.job else { break };
            match rx.recv() {
                Ok(m) => self.accept(m, workbench),
                Err(_) => {
                    self.job = None;
                    self.simulating = false;
                }
            }
        }
    }

    /// Takes in what the background job has finished. Returns whether anything changed.
    pub fn poll(&mut self, workbench: &Workbench) -> bool {
        let mut changed = false;
        while let Some(rx) = &self.job {
            match rx.try_recv() {
                Ok(m) => {
                    self.accept(m, workbench);
                    changed = true;
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    self.job = None;
                    self.simulating = false;
                    changed = true;
                }
            }
        }
        changed
    }

    fn accept(&mut self, message: JobMessage, workbench: &Workbench) {
        match message {
            JobMessage::Start((scene, failure)) => {
                self.start = Some(scene);
                self.start_failure = failure;
                self.plan_generation += 1;
            }
            JobMessage::Planned(Ok(plan)) => {
                self.trail = trail(workbench, &plan);
                self.plan = Some(*plan);
                self.plan_generation += 1;
            }
            JobMessage::Planned(Err(e)) => {
                self.plan_error = Some(e);
                self.job = None;
                self.simulating = false;
            }
            JobMessage::Simulated(r) => {
                match r {
                    Ok(report) => self.sim = Some(*report),
                    Err(e) => self.sim_error = Some(e),
                }
                self.job = None;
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

    /// Draws the kitchen at the preview's time into `rect` (re-rendered only on change).
    pub fn view_ui(&mut self, ui: &mut egui::Ui, workbench: &Workbench, size: Vec2) {
        let (rect, response) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
        // Orbit with the left button, zoom with the wheel.
        if response.dragged() {
            let d = response.drag_delta();
            self.camera.yaw_deg -= f64::from(d.x) * 0.4;
            self.camera.pitch_deg =
                (self.camera.pitch_deg + f64::from(d.y) * 0.3).clamp(-5.0, 89.0);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.distance_m =
                    (self.camera.distance_m * (1.0 - f64::from(scroll) * 0.002)).clamp(0.3, 8.0);
            }
        }
        let ppp = ui.ctx().pixels_per_point();
        let px = [
            ((rect.width() * ppp).round() as u32).clamp(16, 1920),
            ((rect.height() * ppp).round() as u32).clamp(16, 1080),
        ];
        if self.renderer.is_none() {
            let made = match &self.gpu {
                Some(rs) => {
                    Renderer::for_textures(rs.device.clone(), rs.queue.clone(), &rs.adapter)
                        .or_else(|e| {
                            tracing::warn!("the preview draws on a device of its own: {e}");
                            self.gpu = None;
                            Renderer::new_headless()
                        })
                }
                None => Renderer::new_headless(),
            };
            if let Err(e) = &made {
                self.renderer_error = Some(format!("no arm preview: {e}"));
            }
            self.renderer = Some(made.map_err(|e| e.to_string()));
        }
        let gpu = self.gpu.clone();
        let Some(renderer) = self.renderer.as_mut() else {
            return;
        };
        let renderer = match renderer {
            Ok(r) => r,
            Err(e) => {
                ui.painter()
                    .rect_filled(rect, 4.0, ui.visuals().extreme_bg_color);
                ui.painter().text(
                    rect.center(),
                    egui::Align2::CENTER_CENTER,
                    format!("No 3D preview: {e}"),
                    egui::FontId::proportional(13.0),
                    ui.visuals().error_fg_color,
                );
                return;
            }
        };
        let cam_key = [
            self.camera.yaw_deg.to_bits(),
            self.camera.pitch_deg.to_bits(),
            self.camera.distance_m.to_bits(),
            self.camera.target[0].to_bits(),
            self.camera.target[2].to_bits(),
        ];
        let key = (self.time_secs, cam_key, px, self.plan_generation);
        if self.rendered != Some(key) || (self.texture.is_none() && self.native.is_none()) {
            let scene: &Scene = self.start.as_deref().unwrap_or(&workbench.scene);
            let state = match &self.plan {
                Some(plan) => replay::state_at(
                    scene,
                    &workbench.robot,
                    plan,
                    self.time_secs,
                    SimOptions::default().seed,
                ),
                None => {
                    crate::render::initial_state(scene, &workbench.robot).map_err(|e| e.to_string())
                }
            };
            let frame = state.map(|state| {
                frame_for(
                    scene,
                    &workbench.robot,
                    &workbench.visuals,
                    &state,
                    self.camera,
                )
                .0
            });
            let drawn = match (&gpu, frame) {
                (_, Err(e)) => Err(e),
                (Some(rs), Ok(frame)) => renderer
                    .render_to_texture(&frame, px[0], px[1])
                    .map_err(|e| e.to_string())
                    .map(|view| {
                        let mut egui_renderer = rs.renderer.write();
                        match self.native {
                            Some(id) => egui_renderer.update_egui_texture_from_wgpu_texture(
                                &rs.device,
                                &view,
                                egui_wgpu::wgpu::FilterMode::Linear,
                                id,
                            ),
                            None => {
                                self.native = Some(egui_renderer.register_native_texture(
                                    &rs.device,
                                    &view,
                                    egui_wgpu::wgpu::FilterMode::Linear,
                                ))
                            }
                        }
                    }),
                (None, Ok(frame)) => renderer
                    .render_rgba(&frame, px[0], px[1])
                    .map_err(|e| e.to_string())
                    .map(|image| {
                        let color = ColorImage::from_rgba_unmultiplied(
                            [image.width() as usize, image.height() as usize],
                            image.as_raw(),
                        );
                        match &mut self.texture {
                            Some(t) => t.set(color, TextureOptions::LINEAR),
                            None => {
                                self.texture = Some(ui.ctx().load_texture(
                                    "preview",
                                    color,
                                    TextureOptions::LINEAR,
                                ))
                            }
                        }
                    }),
            };
            match drawn {
                Ok(()) => self.rendered = Some(key),
                Err(e) => {
                    self.plan_error.get_or_insert(e);
                }
            }
        }
        let shown = self
            .native
            .or_else(|| self.texture.as_ref().map(TextureHandle::id));
        if let Some(id) = shown {
            ui.painter().image(
                id,
                rect,
                Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                Color32::WHITE,
            );
        }
        self.trail_ui(ui, rect, px);
    }
    /// The end effector's path: the part travelled bright, the rest faint.
    fn trail_ui(&self, ui: &egui::Ui, rect: Rect, px: [u32; 2]) {
        let to_screen = |p: [f64; 3]| {
            self.camera.project(p, px[0], px[1]).map(|[x, y]| {
                rect.min
                    + Vec2::new(
                        x / px[0] as f32 * rect.width(),
                        y / px[1] as f32 * rect.height(),
                    )
            })
        };
        let (done, todo): (Vec<_>, Vec<_>) =
            self.trail.iter().partition(|(t, _)| *t <= self.time_secs);
        let line = |points: Vec<&(f64, [f64; 3])>, stroke: Stroke| {
            let pts: Vec<Pos2> = points.iter().filter_map(|(_, p)| to_screen(*p)).collect();
            if pts.len() > 1 {
                ui.painter()
                    .with_clip_rect(rect)
                    .add(egui::Shape::line(pts, stroke));
            }
        };
        line(
            todo,
            Stroke::new(1.0, Color32::from_rgba_unmultiplied(255, 200, 60, 90)),
        );
        line(
            done,
            Stroke::new(2.0, Color32::from_rgba_unmultiplied(255, 170, 0, 230)),
        );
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

impl Drop for Preview {
    fn drop(&mut self) {
        if let (Some(rs), Some(id)) = (&self.gpu, self.native) {
            rs.renderer.write().free_texture(&id);
        }
    }
}

/// A step's state in the preview.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Light {
    Ok,
    Failed,
    Pending,
}

impl Light {
    pub fn color(self) -> Color32 {
        match self {
            Light::Ok => Color32::from_rgb(60, 180, 75),
            Light::Failed => Color32::from_rgb(220, 60, 50),
            Light::Pending => Color32::from_gray(140),
        }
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

/// The joint-angle plot of a plan with the preview's time marked.
pub fn joint_plot_ui(ui: &mut egui::Ui, plan: &Plan, time_secs: f64, height: f32) {
    use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};
    Plot::new("joint angles")
        .height(height)
        .legend(Legend::default())
        .x_axis_label("s")
        .y_axis_label("rad")
        .allow_scroll(false)
        .show(ui, |plot| {
            for (j, name) in plan.joints.iter().enumerate() {
                let points: PlotPoints<'_> = plan
                    .trajectory
                    .iter()
                    .map(|s| [s.t, s.q.get(j).copied().unwrap_or(0.0)])
                    .collect();
                plot.line(Line::new(name.clone(), points));
            }
            plot.vline(VLine::new("now", time_secs));
        });
}
