//! Drawing the whole studio offscreen, without a window: `sous screenshot`.

use std::iter::once;
use std::time::Duration;

use egui_wgpu::{
    RenderState, ScreenDescriptor, WgpuConfiguration, WgpuSetup, WgpuSetupCreateNew, wgpu,
};

use super::studio::Studio;

/// Offscreen egui drawing on a wgpu device of its own.
pub struct HeadlessRenderer {
    state: RenderState,
    ctx: egui::Context,
    frames: u64,
    /// The input time of [`Self::frame`]'s frames.
    time: f64,
}

impl HeadlessRenderer {
    /// Opens a device with no surface (any adapter; Mesa lavapipe on CPU-only machines).
    pub fn new() -> Result<Self, String> {
        // Headless: Vulkan first (lavapipe), then GL, as the kitchen renderer does: setting up
        // GL probes display servers, which complain on stderr when there are none.
        let choices = match wgpu::Backends::from_env() {
            Some(chosen) => vec![chosen],
            None => vec![
                wgpu::Backends::VULKAN | wgpu::Backends::METAL,
                wgpu::Backends::GL,
            ],
        };
        let mut last_error = String::from("no backend was tried");
        let mut state = None;
        for backends in choices {
            let mut setup = WgpuSetupCreateNew::without_display_handle();
            setup.instance_descriptor.backends = backends;
            let setup = WgpuSetup::CreateNew(setup);
            let instance = pollster::block_on(setup.new_instance());
            match pollster::block_on(RenderState::create(
                &WgpuConfiguration {
                    wgpu_setup: setup,
                    ..Default::default()
                },
                &instance,
                None,
                egui_wgpu::RendererOptions::default(),
            )) {
                Ok(s) => {
                    state = Some(s);
                    break;
                }
                Err(e) => last_error = e.to_string(),
            }
        }
        let state = state.ok_or_else(|| {
            format!(
                "no GPU adapter for drawing the studio ({last_error}); on Debian install mesa-vulkan-drivers for software rendering"
            )
        })?;
        Ok(Self {
            state,
            ctx: egui::Context::default(),
            frames: 0,
            time: 0.0,
        })
    }

    /// The adapter drawn on, in words.
    pub fn adapter(&self) -> String {
        let i = self.state.adapter.get_info();
        format!("{} ({:?})", i.name, i.backend)
    }

    /// Runs `frames` passes of `studio` at `width` x `height` logical pixels, waiting for the
    /// studio's background work before the last, and reads the last one back.
    pub fn screenshot(
        &mut self,
        studio: &mut Studio,
        width: u32,
        height: u32,
        frames: usize,
    ) -> Result<image::RgbaImage, String> {
        if !studio.has_gpu() {
            studio.set_gpu(Some(self.state.clone()));
        }
        let ctx = self.ctx.clone();
        let mut output = None;
        for i in 0..frames.max(2) {
            let input = egui::RawInput {
                screen_rect: Some(egui::Rect::from_min_size(
                    egui::Pos2::ZERO,
                    egui::vec2(width as f32, height as f32),
                )),
                time: Some(self.frames as f64 / 60.0),
                predicted_dt: 1.0 / 60.0,
                ..Default::default()
            };
            self.frames += 1;
            if i + 1 == frames.max(2) {
                studio.wait_background();
            }
            let mut out = ctx.run_ui(input, |ui| studio.ui(ui));
            self.apply_textures(&mut out.textures_delta);
            output = Some(out);
        }
        let output = output.ok_or("no frame was drawn")?;
        self.draw(&ctx, output, width, height, true)?
            .ok_or_else(|| "the screenshot was not read back".into())
    }

    /// One frame of `studio` at `width` x `height`, drawn to an offscreen texture and
    /// waited for, `dt` seconds after the last one (what a window does each frame).
    pub fn frame(
        &mut self,
        studio: &mut Studio,
        width: u32,
        height: u32,
        dt: f64,
    ) -> Result<(), String> {
        if !studio.has_gpu() {
            studio.set_gpu(Some(self.state.clone()));
        }
        self.time += dt;
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(
                egui::Pos2::ZERO,
                egui::vec2(width as f32, height as f32),
            )),
            time: Some(self.time),
            predicted_dt: dt as f32,
            ..Default::default()
        };
        self.frames += 1;
        let ctx = self.ctx.clone();
        let mut out = ctx.run_ui(input, |ui| studio.ui(ui));
        self.apply_textures(&mut out.textures_delta);
        self.draw(&ctx, out, width, height, false).map(|_| ())
    }

    fn apply_textures(&mut self, delta: &mut egui::TexturesDelta) {
        let mut renderer = self.state.renderer.write();
        for (id, images) in delta.set.drain() {
            for image in images {
                renderer.update_texture(&self.state.device, &self.state.queue, id, &image);
            }
        }
        for id in delta.free.drain() {
            renderer.free_texture(&id);
        }
    }

    fn draw(
        &mut self,
        ctx: &egui::Context,
        output: egui::FullOutput,
        width: u32,
        height: u32,
        read_back: bool,
    ) -> Result<Option<image::RgbaImage>, String> {
        let device = &self.state.device;
        let queue = &self.state.queue;
        let ppp = output.pixels_per_point;
        let screen = ScreenDescriptor {
            pixels_per_point: ppp,
            size_in_pixels: [(width as f32 * ppp) as u32, (height as f32 * ppp) as u32],
        };
        let tessellated = ctx.tessellate(output.shapes, ppp);
        let format = self.state.target_format;
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("studio screenshot"),
            size: wgpu::Extent3d {
                width: screen.size_in_pixels[0],
                height: screen.size_in_pixels[1],
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("studio screenshot"),
        });
        let mut renderer = self.state.renderer.write();
        let user = renderer.update_buffers(device, queue, &mut encoder, &tessellated, &screen);
        {
            let mut pass = encoder
                .begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("studio"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &view,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                            store: wgpu::StoreOp::Store,
                        },
                        depth_slice: None,
                    })],
                    ..Default::default()
                })
                .forget_lifetime();
            renderer.render(&mut pass, &tessellated, &screen);
        }
        if !read_back {
            let index = queue.submit(user.into_iter().chain(once(encoder.finish())));
            device
                .poll(wgpu::PollType::Wait {
                    submission_index: Some(index),
                    timeout: Some(Duration::from_secs(30)),
                })
                .map_err(|e| format!("the GPU did not finish the frame: {e}"))?;
            return Ok(None);
        }
        let (w, h) = (screen.size_in_pixels[0], screen.size_in_pixels[1]);
        let row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("studio readback"),
            size: u64::from(row * h),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: None,
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        let index = queue.submit(user.into_iter().chain(once(encoder.finish())));
        let slice = buffer.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| drop(tx.send(r)));
        device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: Some(Duration::from_secs(30)),
            })
            .map_err(|e| format!("the GPU did not finish the screenshot: {e}"))?;
        rx.recv()
            .map_err(|e| e.to_string())?
            .map_err(|e| format!("the screenshot could not be read back: {e}"))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| format!("the screenshot could not be read back: {e}"))?;
        let bgra = matches!(
            format,
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        );
        let mut pixels = Vec::with_capacity((w * h * 4) as usize);
        for line in data.chunks_exact(row as usize).take(h as usize) {
            for px in line[..(w * 4) as usize].chunks_exact(4) {
                if bgra {
                    pixels.extend_from_slice(&[px[2], px[1], px[0], 255]);
                } else {
                    pixels.extend_from_slice(&[px[0], px[1], px[2], 255]);
                }
            }
        }
        image::RgbaImage::from_raw(w, h, pixels)
            .map(Some)
            .ok_or_else(|| "the screenshot has the wrong size".into())
    }
}
