//! The 3D view inside egui: the renderer draws the scene into a texture of
//! the view's size each frame (submitted before egui's own pass), and a
//! paint callback copies it into the window inside egui's pass with one
//! opaque triangle (`blit.wgsl`), under the HUD. (Letting egui draw the
//! texture as an image costs lavapipe ~30 ms a 1280×720 frame: egui's
//! blended image path; the opaque copy costs a few.)

use std::sync::Arc;

use eframe::egui_wgpu;

use crate::render::gpu::{is_software_adapter, samples_for_adapter};
use crate::render::{FrameState, Renderer, Target, View};
use crate::sim::Task;

/// The format of the textures the blit copies (the scene, cached egui
/// layers): rendered as sRGB; copied to the window
/// through an sRGB view (decoded, re-encoded by an sRGB window) or a plain
/// view (the bytes as they are, for egui's usual non-sRGB window).
pub(super) const TEXTURE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const RAW_VIEW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// A texture drawn into (through `render_view`, as sRGB) and copied into
/// the window by a [`Blit`] (through `bind_group`).
pub(super) struct BlitTexture {
    pub(super) size: [u32; 2],
    pub(super) render_view: wgpu::TextureView,
    bind_group: wgpu::BindGroup,
    _texture: wgpu::Texture,
}

/// The copy into the window: a pipeline for the window's format.
pub(super) struct Blit {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    srgb_window: bool,
}

impl Blit {
    /// A copy into windows of format `target`, sampling its textures with
    /// `filter` (`Nearest` for a copy at the texture's own size, or to
    /// scale up cheaply).
    pub(super) fn new(device: &wgpu::Device, target: wgpu::TextureFormat, filter: wgpu::FilterMode) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("una blit"),
            source: wgpu::ShaderSource::Wgsl(include_str!("blit.wgsl").into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("una blit"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("una blit"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("una blit"),
            layout: Some(&pl),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState { format: target, blend: None, write_mask: wgpu::ColorWrites::ALL })],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("una blit"),
            mag_filter: filter,
            min_filter: filter,
            ..Default::default()
        });
        Self { pipeline, layout, sampler, srgb_window: target.is_srgb() }
    }

    /// A texture of `size` pixels in [`TEXTURE_FORMAT`] for this blit to copy.
    pub(super) fn texture(&self, device: &wgpu::Device, size: [u32; 2], label: &str) -> BlitTexture {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: TEXTURE_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[RAW_VIEW_FORMAT],
        });
        let render_view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let sample_format = if self.srgb_window { TEXTURE_FORMAT } else { RAW_VIEW_FORMAT };
        let sample_view = texture.create_view(&wgpu::TextureViewDescriptor { format: Some(sample_format), ..Default::default() });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&sample_view) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&self.sampler) },
            ],
        });
        BlitTexture { size, render_view, bind_group, _texture: texture }
    }

    /// Paints `texture` into `rect` of `ui`, opaque, inside egui's pass.
    pub(super) fn paint(&self, ui: &egui::Ui, rect: egui::Rect, texture: &BlitTexture) {
        ui.painter().add(self.shape(rect, texture));
    }

    /// The shape that paints `texture` into `rect`, opaque (for a slot
    /// reserved in a painter's list).
    pub(super) fn shape(&self, rect: egui::Rect, texture: &BlitTexture) -> egui::Shape {
        let cb = BlitCallback { pipeline: self.pipeline.clone(), bind_group: texture.bind_group.clone() };
        egui_wgpu::Callback::new_paint_callback(rect, cb).into()
    }
}

/// Draws the blit inside egui's render pass.
struct BlitCallback {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
}

impl egui_wgpu::CallbackTrait for BlitCallback {
    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        _resources: &egui_wgpu::CallbackResources,
    ) {
        render_pass.set_pipeline(&self.pipeline);
        render_pass.set_bind_group(0, &self.bind_group, &[]);
        render_pass.draw(0..3, 0..1);
    }
}

/// One 3D view (the main view or an inset), with its own texture.
pub struct SceneView {
    renderer: Renderer,
    blit: Blit,
    texture: Option<BlitTexture>,
    scale: f32,
}

/// The 3D view's resolution relative to the window's: `UNA_RENDER_SCALE`
/// (0.25 … 1) when set, else 1 on a GPU and 0.5 on a software rasteriser,
/// where the scene's pixels are most of a frame's cost (the HUD stays at full
/// resolution).
#[must_use]
pub fn render_scale(adapter: &wgpu::Adapter) -> f32 {
    match std::env::var("UNA_RENDER_SCALE").ok().and_then(|v| v.trim().parse::<f32>().ok()) {
        Some(v) if v.is_finite() => v.clamp(0.25, 1.0),
        _ if is_software_adapter(adapter) => 0.5,
        _ => 1.0,
    }
}

/// How the 3D view is scaled up to the window: smoothly (`Linear`) on a GPU;
/// on a software rasteriser, where it is drawn at half the window's
/// resolution, each of its pixels becomes a 2×2 block (`Nearest`): a
/// filtered copy of the whole window cost lavapipe 3 ms more of every frame
/// (`docs/benchmarks.md`, "The app").
#[must_use]
pub fn upscale_filter(adapter: &wgpu::Adapter) -> wgpu::FilterMode {
    if is_software_adapter(adapter) { wgpu::FilterMode::Nearest } else { wgpu::FilterMode::Linear }
}

impl std::fmt::Debug for SceneView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneView").field("size", &self.texture.as_ref().map(|t| t.size)).finish_non_exhaustive()
    }
}

impl SceneView {
    /// A view of `task` on the window's device.
    #[must_use]
    pub fn new(rs: &egui_wgpu::RenderState, task: &Arc<Task>) -> Self {
        let samples = samples_for_adapter(&rs.adapter, TEXTURE_FORMAT);
        let mut renderer = Renderer::new(&rs.device, TEXTURE_FORMAT, samples);
        renderer.set_task(&rs.device, task);
        let blit = Blit::new(&rs.device, rs.target_format, upscale_filter(&rs.adapter));
        Self { renderer, blit, texture: None, scale: render_scale(&rs.adapter) }
    }

    fn ensure_texture(&mut self, rs: &egui_wgpu::RenderState, size: [u32; 2]) {
        if self.texture.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        self.texture = Some(self.blit.texture(&rs.device, size, "una scene"));
    }

    /// Draws `frame` from `view` into `rect` of `ui` (at the screen's pixel
    /// density times [`render_scale`]); the HUD and anything else painted
    /// later lies over it.
    pub fn paint(&mut self, ui: &egui::Ui, rs: &egui_wgpu::RenderState, rect: egui::Rect, view: View, frame: &FrameState) {
        let ppp = ui.ctx().pixels_per_point() * self.scale;
        let size = [((rect.width() * ppp).round() as u32).clamp(16, 8192), ((rect.height() * ppp).round() as u32).clamp(16, 8192)];
        self.ensure_texture(rs, size);
        let Some(t) = &self.texture else { return };
        let mut encoder = rs.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("una scene") });
        self.renderer.encode(&rs.device, &rs.queue, &mut encoder, Target { view: &t.render_view, size: (size[0], size[1]) }, view, frame);
        rs.queue.submit([encoder.finish()]);
        self.blit.paint(ui, rect, t);
    }
}

/// Paints the main view full-size into `ui`'s area and, unless the main
/// view is already bird's-eye, a bird's-eye inset at the top right;
/// returns the area (for the HUD).
pub fn paint_views(
    ui: &mut egui::Ui,
    rs: &egui_wgpu::RenderState,
    main: &mut SceneView,
    inset: &mut SceneView,
    view: View,
    frame: &FrameState,
) -> egui::Rect {
    let rect = ui.max_rect();
    main.paint(ui, rs, rect, view, frame);
    if view != View::Bev {
        let r = egui::Rect::from_min_size(egui::pos2(rect.right() - 252.0, rect.top() + 110.0), egui::vec2(240.0, 150.0));
        inset.paint(ui, rs, r, View::Bev, frame);
        ui.painter().rect_stroke(r, 2.0, (1.5, egui::Color32::WHITE), egui::StrokeKind::Outside);
    }
    rect
}

/// Asks egui for a screenshot of the next frame and writes it to `path`
/// (PNG); sets `saved` when written, or puts the failure in `error`.
pub fn request_screenshot(
    ctx: &egui::Context,
    path: std::path::PathBuf,
    saved: Arc<std::sync::atomic::AtomicBool>,
    error: Arc<std::sync::Mutex<Option<String>>>,
) {
    ctx.request_screenshot(move |img| {
        let rgba: Vec<u8> = img.pixels.iter().flat_map(|p| p.to_srgba_unmultiplied()).collect();
        match (crate::render::Image { width: img.size[0] as u32, height: img.size[1] as u32, rgba }).save_png(&path) {
            Ok(()) => saved.store(true, std::sync::atomic::Ordering::SeqCst),
            Err(e) => {
                if let Ok(mut g) = error.lock() {
                    *g = Some(format!("screenshot: {e}"));
                }
            }
        }
    });
}
