//! The wgpu side: device set-up, pipelines, the GPU mesh cache, and drawing a `FrameDesc`
//! either into a caller's render pass (`prepare` + `paint`) or headless into an image.

use std::collections::HashMap;
use std::ops::Range;
use std::sync::{Arc, Mutex};

use bytemuck::{Pod, Zeroable};
use nalgebra::{Matrix4, Point3, Vector3};
use wgpu::util::DeviceExt;

use super::frame::{FrameDesc, ItemShape};
use super::mesh::{self, MeshData, Vertex};
use super::{MAX_FRAME_SIZE, RenderError};
use crate::motion::robot::TriangleMesh;

/// The depth format of the main pass (and of a caller's pass that `paint` draws into).
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The format of headless images.
const IMAGE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Shadow map resolution: about 1 mm per texel over the kitchen.
const SHADOW_SIZE: u32 = 2048;
/// A particle whose radius covers fewer pixels than this on screen is drawn coarse.
const COARSE_PARTICLE_PX: f64 = 3.0;
/// Meshes in the cache beyond which ones the last frame did not use are dropped.
const MESH_CACHE_SOFT_LIMIT: usize = 256;
/// The floor quad reaches this far from the origin (metres).
const FLOOR_HALF: f64 = 8.0;

/// Toward the light (upper left as seen from the front), so shadows fall onto the table
/// beside the objects rather than hidden behind them.
const LIGHT_DIR: [f64; 3] = [0.45, -0.5, 1.0];

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    light_dir: [f32; 4],
    light_color: [f32; 4],
    shadow: [f32; 4],
    floor: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Instance {
    model: [[f32; 4]; 4],
    color: [f32; 4],
    params: [f32; 4],
}

/// What identifies an uploaded mesh: the shape and its sizes, or the pointer of a shared
/// `TriangleMesh` (kept alive by the cache so the pointer cannot be reused meanwhile).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum MeshKey {
    Shape(u8, Vec<u64>),
    File(usize),
    Particle,
    /// The particle sphere with fewer triangles, for particles a few pixels wide.
    ParticleCoarse,
    Floor,
}

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    last_used: u64,
    _source: Option<Arc<TriangleMesh>>,
}

struct DrawCall {
    mesh: MeshKey,
    instances: Range<u32>,
}

/// The draws of the prepared frame.
#[derive(Default)]
struct Prepared {
    opaque: Vec<DrawCall>,
    translucent: Vec<DrawCall>,
    /// Opaque items and particles: what casts shadows.
    casters: Vec<DrawCall>,
}

/// Offscreen targets of one size, for headless rendering.
struct Targets {
    width: u32,
    height: u32,
    msaa: Option<wgpu::TextureView>,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    /// The colour target as plain `Rgba8Unorm` (the sRGB bytes undecoded), the way egui
    /// samples its images; only for renderers made by `for_textures`.
    sampled_view: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

/// The MSAA sample count: 4 where the adapter can multisample and resolve the image and depth
/// formats, but 1 on a CPU (software) adapter such as Mesa's lavapipe, where 4x took 82 of a
/// 1280x720 frame's milliseconds against 50 without (docs/benchmarks.md). `SOUS_MSAA=4` or
/// `SOUS_MSAA=1` chooses instead (4 only where supported).
fn msaa_sample_count(adapter: &wgpu::Adapter) -> u32 {
    let x4 = wgpu::TextureFormatFeatureFlags::MULTISAMPLE_X4;
    let supported = adapter
        .get_texture_format_features(IMAGE_FORMAT)
        .flags
        .contains(x4 | wgpu::TextureFormatFeatureFlags::MULTISAMPLE_RESOLVE)
        && adapter
            .get_texture_format_features(DEPTH_FORMAT)
            .flags
            .contains(x4);
    let software = adapter.get_info().device_type == wgpu::DeviceType::Cpu;
    let wanted = match std::env::var("SOUS_MSAA").ok().as_deref() {
        Some("4") => 4,
        Some("1") => 1,
        Some(other) => {
            tracing::warn!("SOUS_MSAA={other}: give 1 or 4; using the default");
            if software { 1 } else { 4 }
        }
        None if software => 1,
        None => 4,
    };
    if wanted == 4 && supported { 4 } else { 1 }
}

/// Draws `FrameDesc`s with wgpu. Meshes are uploaded once and kept between frames.
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: String,
    target_format: wgpu::TextureFormat,
    sample_count: u32,
    globals: wgpu::Buffer,
    globals_group: wgpu::BindGroup,
    shadow_group: wgpu::BindGroup,
    shadow_view: wgpu::TextureView,
    opaque_pipeline: wgpu::RenderPipeline,
    blend_pipeline: wgpu::RenderPipeline,
    shadow_pipeline: wgpu::RenderPipeline,
    meshes: HashMap<MeshKey, GpuMesh>,
    frame_number: u64,
    instances: Option<wgpu::Buffer>,
    prepared: Prepared,
    targets: Option<Targets>,
    /// Errors no error scope caught, on a device this renderer made itself (instead of
    /// wgpu's default of panicking).
    uncaptured: Option<Arc<Mutex<Vec<String>>>>,
    /// Made by `for_textures`: the colour target is also viewable as `Rgba8Unorm`.
    for_textures: bool,
}

fn gpu_error(during: &str, e: impl std::fmt::Display) -> RenderError {
    RenderError::Gpu {
        during: during.into(),
        message: e.to_string(),
    }
}

/// Catches the validation and out-of-memory errors of the work between `new` and `finish`
/// on this thread.
struct Scopes {
    // Fields drop in declaration order, so an unfinished `Scopes` pops the inner scope
    // (pushed last) first, as wgpu requires.
    oom: wgpu::ErrorScopeGuard,
    validation: wgpu::ErrorScopeGuard,
}

impl Scopes {
    fn new(device: &wgpu::Device) -> Self {
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        Self { oom, validation }
    }

    fn finish(self, during: &str) -> Result<(), RenderError> {
        // Scopes pop innermost first.
        let oom = pollster::block_on(self.oom.pop());
        let validation = pollster::block_on(self.validation.pop());
        match oom.or(validation) {
            Some(e) => Err(gpu_error(during, e)),
            None => Ok(()),
        }
    }
}

impl Renderer {
    /// A renderer with its own device: the first adapter over Vulkan or GL, else a fallback
    /// (software) adapter. Draws with 4x MSAA on a GPU that supports it (see
    /// `msaa_sample_count`).
    pub fn new_headless() -> Result<Self, RenderError> {
        // Vulkan alone first: setting up GL probes the display server (EGL), which has
        // nothing to offer headless and complains on stderr when there is none.
        // WGPU_BACKEND (wgpu's own variable: vulkan, gl, ...) picks the backends by hand.
        let choices = match wgpu::Backends::from_env() {
            Some(chosen) => vec![chosen],
            None => vec![
                wgpu::Backends::VULKAN,
                wgpu::Backends::VULKAN | wgpu::Backends::GL,
            ],
        };
        let adapter = choices
            .into_iter()
            .find_map(|backends| {
                let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
                desc.backends = backends;
                let instance = wgpu::Instance::new(desc);
                [false, true].into_iter().find_map(|fallback| {
                    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                        power_preference: wgpu::PowerPreference::HighPerformance,
                        force_fallback_adapter: fallback,
                        compatible_surface: None,
                        apply_limit_buckets: false,
                    }))
                    .ok()
                })
            })
            .ok_or(RenderError::NoAdapter)?;
        let info = adapter_description(&adapter.get_info());
        // The adapter's own limits: frames up to MAX_FRAME_SIZE need more than the
        // downlevel defaults' 2048-pixel textures.
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sous render"),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoDevice {
            adapter: info.clone(),
            message: e.to_string(),
        })?;
        let sink = Arc::new(Mutex::new(Vec::new()));
        let to_sink = sink.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = to_sink.lock() {
                v.push(e.to_string());
            }
        }));
        let mut r = Self::build(
            device,
            queue,
            IMAGE_FORMAT,
            msaa_sample_count(&adapter),
            info,
        )?;
        r.uncaptured = Some(sink);
        Ok(r)
    }

    /// A renderer on a caller's device, for drawing into the caller's render passes: `paint`
    /// needs a pass with one colour attachment of `target_format` (single-sampled) and a
    /// `DEPTH_FORMAT` depth attachment. In an `egui_wgpu::CallbackTrait`, `prepare` goes in
    /// the callback's `prepare` (with egui's encoder) and `paint` in its `paint`; the egui
    /// pass then needs a depth buffer (eframe's `depth_buffer: 32`).
    ///
    /// Errors the device reports outside error scopes go to the device's own handler (wgpu
    /// panics by default); `new_headless` captures them instead.
    pub fn new(
        device: wgpu::Device,
        queue: wgpu::Queue,
        target_format: wgpu::TextureFormat,
    ) -> Result<Self, RenderError> {
        Self::build(
            device,
            queue,
            target_format,
            1,
            "caller-supplied device".into(),
        )
    }

    fn build(
        device: wgpu::Device,
        queue: wgpu::Queue,
        target_format: wgpu::TextureFormat,
        sample_count: u32,
        info: String,
    ) -> Result<Self, RenderError> {
        let scopes = Scopes::new(&device);
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shaders/scene.wgsl").into()),
        });
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let shadow_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow map"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let globals_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &globals_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let shadow_texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow map"),
            size: wgpu::Extent3d {
                width: SHADOW_SIZE,
                height: SHADOW_SIZE,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let shadow_view = shadow_texture.create_view(&Default::default());
        let shadow_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            address_mode_w: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let shadow_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow map"),
            layout: &shadow_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&shadow_view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&shadow_sampler),
                },
            ],
        });
        let main_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&globals_layout), Some(&shadow_layout)],
            immediate_size: 0,
        });
        let shadow_pipeline_layout =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("shadow"),
                bind_group_layouts: &[Some(&globals_layout)],
                immediate_size: 0,
            });
        let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attrs = wgpu::vertex_attr_array![
            2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
            6 => Float32x4, 7 => Float32x4
        ];
        let buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &vertex_attrs,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance_attrs,
            }),
        ];
        // Both faces: containers are open and meshes from files have any winding.
        let primitive = wgpu::PrimitiveState {
            cull_mode: None,
            ..Default::default()
        };
        let colour_pipeline = |label: &str, blend: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&main_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &buffers,
                },
                primitive,
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    // Translucent items test against what is opaque but hide nothing.
                    depth_write_enabled: Some(!blend),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: sample_count,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: target_format,
                        blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let opaque_pipeline = colour_pipeline("scene opaque", false);
        let blend_pipeline = colour_pipeline("scene translucent", true);
        let shadow_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow"),
            layout: Some(&shadow_pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_shadow"),
                compilation_options: Default::default(),
                buffers: &buffers,
            },
            primitive,
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                // Slope-scaled bias against acne on surfaces at grazing light angles.
                bias: wgpu::DepthBiasState {
                    constant: 2,
                    slope_scale: 2.0,
                    clamp: 0.0,
                },
            }),
            multisample: Default::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        scopes.finish("creating the render pipelines")?;
        Ok(Self {
            device,
            queue,
            info,
            target_format,
            sample_count,
            globals,
            globals_group,
            shadow_group,
            shadow_view,
            opaque_pipeline,
            blend_pipeline,
            shadow_pipeline,
            meshes: HashMap::new(),
            frame_number: 0,
            instances: None,
            prepared: Prepared::default(),
            targets: None,
            uncaptured: None,
            for_textures: false,
        })
    }

    /// The adapter: name, backend, device type and driver.
    pub fn adapter_info(&self) -> String {
        self.info.clone()
    }

    /// The MSAA sample count of the colour pipelines (4 on a GPU that supports it, else 1).
    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    /// How many meshes are uploaded (for checking that frames reuse them).
    pub fn cached_meshes(&self) -> usize {
        self.meshes.len()
    }

    fn upload(
        &mut self,
        key: &MeshKey,
        make: impl FnOnce() -> Result<(MeshData, Option<Arc<TriangleMesh>>), RenderError>,
    ) -> Result<(), RenderError> {
        let frame = self.frame_number;
        if let Some(m) = self.meshes.get_mut(key) {
            m.last_used = frame;
            return Ok(());
        }
        let (data, source) = make()?;
        let vertices = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh vertices"),
                contents: bytemuck::cast_slice(&data.vertices),
                usage: wgpu::BufferUsages::VERTEX,
            });
        // An empty index buffer is not allowed; a degenerate triangle draws nothing.
        let indices: &[u32] = if data.indices.is_empty() {
            &[0, 0, 0]
        } else {
            &data.indices
        };
        let index_buffer = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh indices"),
                contents: bytemuck::cast_slice(indices),
                usage: wgpu::BufferUsages::INDEX,
            });
        let vertex_buffer = if data.vertices.is_empty() {
            self.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("mesh vertices"),
                    contents: bytemuck::cast_slice(&[Vertex::zeroed()]),
                    usage: wgpu::BufferUsages::VERTEX,
                })
        } else {
            vertices
        };
        self.meshes.insert(
            key.clone(),
            GpuMesh {
                vertices: vertex_buffer,
                indices: index_buffer,
                index_count: data.indices.len() as u32,
                last_used: frame,
                _source: source,
            },
        );
        Ok(())
    }

    /// Uploads what `frame` needs and records its shadow pass into `encoder`; `paint` then
    /// draws it into a pass of `width` x `height` pixels.
    pub fn prepare(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        frame: &FrameDesc,
        width: u32,
        height: u32,
    ) -> Result<(), RenderError> {
        check_size(width, height)?;
        frame.validate()?;
        self.frame_number += 1;

        // Group opaque items by mesh so that each mesh is one instanced draw.
        let mut groups: Vec<(MeshKey, Vec<Instance>)> = Vec::new();
        let mut group_of: HashMap<MeshKey, usize> = HashMap::new();
        let mut translucent: Vec<(f64, MeshKey, Instance)> = Vec::new();
        let eye = Vector3::from(frame.camera.eye());
        let mut bounds = Bounds::default();
        for item in &frame.items {
            let key = mesh_key(&item.shape);
            self.upload(&key, || {
                // Mesh contents are checked once, when they are uploaded, not every frame.
                let source = match &item.shape {
                    ItemShape::Mesh(m) => {
                        check_mesh(m).map_err(|message| RenderError::InvalidItem {
                            item: item.label.clone(),
                            message,
                        })?;
                        Some(m.clone())
                    }
                    _ => None,
                };
                Ok((mesh::tessellate(&item.shape), source))
            })?;
            let m = item.world_from_local.to_homogeneous();
            let inst = Instance {
                model: to_cols(&m),
                color: item.rgba,
                params: [0.0; 4],
            };
            let centre = item.world_from_local.translation.vector;
            if item.rgba[3] < 0.999 {
                translucent.push(((centre - eye).norm(), key, inst));
            } else {
                bounds.add(centre, item.shape.bounding_radius());
                let g = *group_of.entry(key.clone()).or_insert_with(|| {
                    groups.push((key, Vec::new()));
                    groups.len() - 1
                });
                groups[g].1.push(inst);
            }
        }
        if !frame.particles.is_empty() {
            // Particles are small: one that covers a few pixels gets a sphere of 24
            // triangles instead of 80 (lavapipe's time follows the triangles; a record has
            // hundreds of particles, drawn in both passes).
            let px_per_m = 0.5 * height as f64 / (0.5 * frame.camera.fov_y_deg.to_radians()).tan();
            let (mut fine, mut coarse) = (Vec::new(), Vec::new());
            for p in &frame.particles {
                let [x, y, z] = p.position.map(f64::from);
                let centre = Vector3::new(x, y, z);
                bounds.add(centre, p.radius as f64);
                let r = p.radius;
                let inst = Instance {
                    model: [
                        [r, 0.0, 0.0, 0.0],
                        [0.0, r, 0.0, 0.0],
                        [0.0, 0.0, r, 0.0],
                        [p.position[0], p.position[1], p.position[2], 1.0],
                    ],
                    color: p.rgba,
                    params: [0.0; 4],
                };
                let distance = (centre - eye).norm().max(1e-6);
                if f64::from(r) * px_per_m / distance < COARSE_PARTICLE_PX {
                    coarse.push(inst);
                } else {
                    fine.push(inst);
                }
            }
            if !fine.is_empty() {
                self.upload(&MeshKey::Particle, || Ok((mesh::sphere(1.0, 10, 5), None)))?;
                groups.push((MeshKey::Particle, fine));
            }
            if !coarse.is_empty() {
                self.upload(&MeshKey::ParticleCoarse, || {
                    Ok((mesh::sphere(1.0, 6, 3), None))
                })?;
                groups.push((MeshKey::ParticleCoarse, coarse));
            }
        }
        let caster_groups = groups.len();
        if frame.grid {
            self.upload(&MeshKey::Floor, || Ok((mesh::floor_quad(FLOOR_HALF), None)))?;
            let z = frame.grid_z as f32;
            groups.push((
                MeshKey::Floor,
                vec![Instance {
                    model: [
                        [1.0, 0.0, 0.0, 0.0],
                        [0.0, 1.0, 0.0, 0.0],
                        [0.0, 0.0, 1.0, 0.0],
                        [0.0, 0.0, z, 1.0],
                    ],
                    color: [1.0; 4],
                    params: [1.0, 0.0, 0.0, 0.0],
                }],
            ));
        }
        // Far to near, so that blending composes translucent items correctly.
        translucent.sort_by(|a, b| b.0.total_cmp(&a.0));

        let mut all: Vec<Instance> = Vec::new();
        let mut prepared = Prepared::default();
        for (i, (key, insts)) in groups.into_iter().enumerate() {
            let start = all.len() as u32;
            all.extend(insts);
            let call = DrawCall {
                mesh: key,
                instances: start..all.len() as u32,
            };
            if i < caster_groups {
                prepared.casters.push(DrawCall {
                    mesh: call.mesh.clone(),
                    instances: call.instances.clone(),
                });
            }
            prepared.opaque.push(call);
        }
        for (_, key, inst) in translucent {
            let start = all.len() as u32;
            all.push(inst);
            prepared.translucent.push(DrawCall {
                mesh: key,
                instances: start..start + 1,
            });
        }
        self.write_instances(&all);
        self.prepared = prepared;
        self.evict_unused();

        let globals = self.globals_for(frame, width, height, &bounds);
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));

        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.shadow_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.shadow_pipeline);
        pass.set_bind_group(0, &self.globals_group, &[]);
        self.draw_calls(&mut pass, &self.prepared.casters);
        Ok(())
    }

    /// Draws the prepared frame into `pass` (see `new` for what the pass must hold).
    pub fn paint(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_bind_group(0, &self.globals_group, &[]);
        pass.set_bind_group(1, &self.shadow_group, &[]);
        pass.set_pipeline(&self.opaque_pipeline);
        self.draw_calls(pass, &self.prepared.opaque);
        if !self.prepared.translucent.is_empty() {
            pass.set_pipeline(&self.blend_pipeline);
            self.draw_calls(pass, &self.prepared.translucent);
        }
    }

    fn draw_calls(&self, pass: &mut wgpu::RenderPass<'_>, calls: &[DrawCall]) {
        let Some(instances) = &self.instances else {
            return;
        };
        pass.set_vertex_buffer(1, instances.slice(..));
        for call in calls {
            let Some(mesh) = self.meshes.get(&call.mesh) else {
                continue;
            };
            if mesh.index_count == 0 {
                continue;
            }
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.index_count, 0, call.instances.clone());
        }
    }

    fn write_instances(&mut self, all: &[Instance]) {
        let needed = (all.len().max(1) * std::mem::size_of::<Instance>()) as u64;
        let fits = self.instances.as_ref().is_some_and(|b| b.size() >= needed);
        if !fits {
            // Grow geometrically so that a growing particle count does not reallocate
            // every frame.
            let size = needed
                .next_power_of_two()
                .max(64 * std::mem::size_of::<Instance>() as u64);
            self.instances = Some(self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("instances"),
                size,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        if let Some(buf) = &self.instances
            && !all.is_empty()
        {
            self.queue.write_buffer(buf, 0, bytemuck::cast_slice(all));
        }
    }

    fn evict_unused(&mut self) {
        if self.meshes.len() > MESH_CACHE_SOFT_LIMIT {
            let now = self.frame_number;
            self.meshes.retain(|_, m| m.last_used == now);
        }
    }

    fn globals_for(&self, frame: &FrameDesc, width: u32, height: u32, bounds: &Bounds) -> Globals {
        let aspect = width as f32 / height as f32;
        let view_proj = frame.camera.view_proj(aspect);
        let l = Vector3::from(LIGHT_DIR).normalize();
        let (centre, radius) = bounds.sphere();
        let eye = centre + l * (radius + 1.0);
        // Any up vector not parallel to the light direction will do.
        let up = if l.z.abs() > 0.99 {
            Vector3::x()
        } else {
            Vector3::z()
        };
        let light_view = Matrix4::look_at_rh(&Point3::from(eye), &Point3::from(centre), &up);
        let r = radius;
        let light_proj = ortho_zo(-r, r, -r, r, 0.0, 2.0 * r + 2.0);
        let light_view_proj = (light_proj * light_view).cast::<f32>();
        let e = frame.camera.eye();
        let srgb_in_shader = !self.target_format.is_srgb();
        let floor = [0.44f32, 0.47, 0.52].map(srgb_to_linear);
        Globals {
            view_proj: to_cols(&view_proj.cast::<f64>()),
            light_view_proj: to_cols(&light_view_proj.cast::<f64>()),
            eye: [e[0] as f32, e[1] as f32, e[2] as f32, 1.0],
            light_dir: [l.x as f32, l.y as f32, l.z as f32, 0.0],
            light_color: [0.78, 0.76, 0.72, 0.45],
            shadow: [
                1.0 / SHADOW_SIZE as f32,
                0.0005,
                // Normal offset of about two texels of the map.
                (2.0 * 2.0 * r / SHADOW_SIZE as f64) as f32,
                if srgb_in_shader { 1.0 } else { 0.0 },
            ],
            floor: [floor[0], floor[1], floor[2], 1.0],
        }
    }

    fn ensure_targets(&mut self, width: u32, height: u32) {
        if self
            .targets
            .as_ref()
            .is_some_and(|t| t.width == width && t.height == height)
        {
            return;
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let unorm = [wgpu::TextureFormat::Rgba8Unorm];
        let sampled = self.for_textures && self.target_format == IMAGE_FORMAT;
        let texture = |label, samples, format, usage, view_formats: &[wgpu::TextureFormat]| {
            self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats,
            })
        };
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let msaa = (self.sample_count > 1).then(|| {
            texture(
                "msaa colour",
                self.sample_count,
                self.target_format,
                attach,
                &[],
            )
            .create_view(&Default::default())
        });
        let resolve = texture(
            "colour",
            1,
            self.target_format,
            attach | wgpu::TextureUsages::COPY_SRC | wgpu::TextureUsages::TEXTURE_BINDING,
            if sampled { &unorm } else { &[] },
        );
        let resolve_view = resolve.create_view(&Default::default());
        let sampled_view = sampled.then(|| {
            resolve.create_view(&wgpu::TextureViewDescriptor {
                format: Some(wgpu::TextureFormat::Rgba8Unorm),
                ..Default::default()
            })
        });
        let depth = texture("depth", self.sample_count, DEPTH_FORMAT, attach, &[])
            .create_view(&Default::default());
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (4 * width).div_ceil(align) * align;
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: padded_row as u64 * height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.targets = Some(Targets {
            width,
            height,
            msaa,
            resolve,
            resolve_view,
            sampled_view,
            depth,
            readback,
            padded_row,
        });
    }

    /// The frame's background as the clear colour of a pass on this renderer's target: linear
    /// for sRGB formats (the hardware encodes it), sRGB values as they are otherwise.
    pub fn clear_color(&self, frame: &FrameDesc) -> wgpu::Color {
        let bg = frame.background;
        let c = |v: f32| {
            if self.target_format.is_srgb() {
                srgb_to_linear(v) as f64
            } else {
                v.clamp(0.0, 1.0) as f64
            }
        };
        wgpu::Color {
            r: c(bg[0]),
            g: c(bg[1]),
            b: c(bg[2]),
            a: bg[3].clamp(0.0, 1.0) as f64,
        }
    }

    /// A renderer on a caller's device that draws into textures of its own for the caller
    /// to sample (an egui image): sRGB RGBA, with 4x MSAA on a GPU that supports it.
    pub fn for_textures(
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter: &wgpu::Adapter,
    ) -> Result<Self, RenderError> {
        let info = adapter_description(&adapter.get_info());
        if !adapter
            .get_downlevel_capabilities()
            .flags
            .contains(wgpu::DownlevelFlags::VIEW_FORMATS)
        {
            return Err(RenderError::NoDevice {
                adapter: info,
                message: "the adapter cannot view sRGB textures as plain RGBA, which egui needs"
                    .into(),
            });
        }
        let mut r = Self::build(
            device,
            queue,
            IMAGE_FORMAT,
            msaa_sample_count(adapter),
            info,
        )?;
        r.for_textures = true;
        Ok(r)
    }

    /// Draws `frame` into the renderer's colour target and returns a view of it as
    /// `Rgba8Unorm` (sRGB bytes, as egui's images hold them), for the
    /// caller to sample after this submission (nothing is read back). The view stays the
    /// same while the size does.
    pub fn render_to_texture(
        &mut self,
        frame: &FrameDesc,
        width: u32,
        height: u32,
    ) -> Result<wgpu::TextureView, RenderError> {
        check_size(width, height)?;
        let scopes = Scopes::new(&self.device);
        self.ensure_targets(width, height);
        let result = self.encode(frame, width, height).map(|encoder| {
            self.queue.submit([encoder.finish()]);
        });
        let gpu = scopes
            .finish("drawing the frame")
            .and_then(|()| self.take_uncaptured());
        if gpu.is_err() || result.is_err() {
            self.targets = None;
        }
        gpu?;
        result?;
        self.targets
            .as_ref()
            .and_then(|t| t.sampled_view.clone())
            .ok_or_else(|| RenderError::Readback("no render target".into()))
    }

    /// Draws `frame` offscreen and reads it back as an RGBA image (sRGB, top row first).
    pub fn render_rgba(
        &mut self,
        frame: &FrameDesc,
        width: u32,
        height: u32,
    ) -> Result<image::RgbaImage, RenderError> {
        check_size(width, height)?;
        if self.target_format != IMAGE_FORMAT
            && self.target_format != wgpu::TextureFormat::Rgba8Unorm
        {
            return Err(RenderError::Readback(format!(
                "images are read back from Rgba8 targets; this renderer draws {:?}",
                self.target_format
            )));
        }
        let scopes = Scopes::new(&self.device);
        self.ensure_targets(width, height);
        let result = self.draw_and_read(frame, width, height);
        let gpu = scopes
            .finish("drawing the frame")
            .and_then(|()| self.take_uncaptured());
        // After a GPU error the targets may be left mid-map or invalid: make new ones next time.
        if gpu.is_err() || result.is_err() {
            self.targets = None;
        }
        // A GPU error explains a failed readback better than the readback error does.
        gpu?;
        result
    }

    /// Prepares `frame` and records its passes into a new encoder, drawing into the targets.
    fn encode(
        &mut self,
        frame: &FrameDesc,
        width: u32,
        height: u32,
    ) -> Result<wgpu::CommandEncoder, RenderError> {
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        self.prepare(&mut encoder, frame, width, height)?;
        let Some(t) = &self.targets else {
            return Err(RenderError::Readback("no render target".into()));
        };
        let clear = self.clear_color(frame);
        {
            let (view, resolve_target) = match &t.msaa {
                Some(m) => (m, Some(&t.resolve_view)),
                None => (&t.resolve_view, None),
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(clear),
                        // Only the resolved image is read; the samples can be dropped.
                        store: if t.msaa.is_some() {
                            wgpu::StoreOp::Discard
                        } else {
                            wgpu::StoreOp::Store
                        },
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &t.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            self.paint(&mut pass);
        }
        Ok(encoder)
    }

    fn draw_and_read(
        &mut self,
        frame: &FrameDesc,
        width: u32,
        height: u32,
    ) -> Result<image::RgbaImage, RenderError> {
        let mut encoder = self.encode(frame, width, height)?;
        let Some(t) = &self.targets else {
            return Err(RenderError::Readback("no render target".into()));
        };
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &t.resolve,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &t.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(t.padded_row),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
        let submission = self.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        t.readback.map_async(wgpu::MapMode::Read, .., move |r| {
            // The receiver only goes away if this function already returned an error.
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map_err(|e| gpu_error("waiting for the frame", e))?;
        let mapped = rx
            .recv()
            .map_err(|_| RenderError::Readback("the map callback never ran".into()))?;
        mapped.map_err(|e| RenderError::Readback(e.to_string()))?;
        let row = 4 * width as usize;
        let mut pixels = Vec::with_capacity(row * height as usize);
        let copied = t.readback.get_mapped_range(..).map(|view| {
            for r in 0..height as usize {
                let start = r * t.padded_row as usize;
                pixels.extend_from_slice(&view[start..start + row]);
            }
        });
        t.readback.unmap();
        copied.map_err(|e| RenderError::Readback(e.to_string()))?;
        image::RgbaImage::from_raw(width, height, pixels)
            .ok_or_else(|| RenderError::Readback("the pixel buffer has the wrong size".into()))
    }

    fn take_uncaptured(&self) -> Result<(), RenderError> {
        if let Some(sink) = &self.uncaptured
            && let Ok(mut errors) = sink.lock()
            && !errors.is_empty()
        {
            let message = errors.join("; ");
            errors.clear();
            return Err(gpu_error("drawing the frame", message));
        }
        Ok(())
    }
}

fn check_mesh(m: &TriangleMesh) -> Result<(), String> {
    let n = m.vertices.len();
    if m.vertices.iter().flatten().any(|x| !x.is_finite()) {
        return Err("a mesh vertex is not finite".into());
    }
    if m.triangles.iter().flatten().any(|&i| i as usize >= n) {
        return Err("a mesh triangle refers to a vertex that does not exist".into());
    }
    if !m.normals.is_empty() && m.normals.iter().flatten().any(|x| !x.is_finite()) {
        return Err("a mesh normal is not finite".into());
    }
    Ok(())
}

fn check_size(width: u32, height: u32) -> Result<(), RenderError> {
    let ok = |v: u32| (1..=MAX_FRAME_SIZE).contains(&v);
    if ok(width) && ok(height) {
        Ok(())
    } else {
        Err(RenderError::InvalidSize { width, height })
    }
}

fn adapter_description(i: &wgpu::AdapterInfo) -> String {
    let mut s = format!("{} ({:?}, {:?}", i.name, i.backend, i.device_type);
    if !i.driver.is_empty() {
        s.push_str(&format!(", {} {}", i.driver, i.driver_info));
    }
    s.push(')');
    s
}

fn mesh_key(shape: &ItemShape) -> MeshKey {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect();
    match shape {
        ItemShape::Box { size } => MeshKey::Shape(0, bits(size)),
        ItemShape::Cylinder { radius, length } => MeshKey::Shape(1, bits(&[*radius, *length])),
        ItemShape::Capsule { radius, length } => MeshKey::Shape(2, bits(&[*radius, *length])),
        ItemShape::Sphere { radius } => MeshKey::Shape(3, bits(&[*radius])),
        ItemShape::OpenBox { size, wall } => {
            MeshKey::Shape(4, bits(&[size[0], size[1], size[2], *wall]))
        }
        ItemShape::OpenCylinder {
            radius,
            length,
            wall,
        } => MeshKey::Shape(5, bits(&[*radius, *length, *wall])),
        ItemShape::Mesh(m) => MeshKey::File(Arc::as_ptr(m) as usize),
    }
}

fn to_cols(m: &Matrix4<f64>) -> [[f32; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = m[(r, c)] as f32;
        }
    }
    out
}

fn srgb_to_linear(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// An orthographic projection with wgpu's 0..1 depth range.
fn ortho_zo(l: f64, r: f64, b: f64, t: f64, n: f64, f: f64) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m[(0, 0)] = 2.0 / (r - l);
    m[(1, 1)] = 2.0 / (t - b);
    m[(2, 2)] = -1.0 / (f - n);
    m[(0, 3)] = -(r + l) / (r - l);
    m[(1, 3)] = -(t + b) / (t - b);
    m[(2, 3)] = -n / (f - n);
    m
}

/// An axis-aligned box around the shadow casters.
struct Bounds {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl Default for Bounds {
    fn default() -> Self {
        Self {
            lo: Vector3::repeat(f64::INFINITY),
            hi: Vector3::repeat(f64::NEG_INFINITY),
        }
    }
}

impl Bounds {
    fn add(&mut self, centre: Vector3<f64>, radius: f64) {
        let r = Vector3::repeat(radius);
        self.lo = self.lo.inf(&(centre - r));
        self.hi = self.hi.sup(&(centre + r));
    }

    /// The bounding sphere (a unit sphere at the origin when nothing was added).
    fn sphere(&self) -> (Vector3<f64>, f64) {
        if !(self.lo.x.is_finite() && self.hi.x.is_finite()) {
            return (Vector3::zeros(), 1.0);
        }
        let centre = 0.5 * (self.lo + self.hi);
        (centre, (0.5 * (self.hi - self.lo).norm()).max(0.05))
    }
}
