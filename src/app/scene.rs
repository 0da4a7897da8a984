//! The 3D view inside egui: the renderer draws the scene into a texture of
//! the panel's size each frame (in the queue before egui's own pass), and egui
//! shows that texture like an image, with the HUD painted over it.

use std::sync::Arc;

use eframe::egui_wgpu;

use crate::render::gpu::samples_for_adapter;
use crate::render::{FrameState, FrameStats, Renderer, Target, View};
use crate::sim::Task;

/// The scene texture's format: rendered as sRGB, shown by egui through a
/// plain-`Rgba8Unorm` view of the same texture (what egui-wgpu samples).
const SCENE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const EGUI_VIEW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

struct SceneTexture {
    size: [u32; 2],
    render_view: wgpu::TextureView,
    id: egui::TextureId,
    _texture: wgpu::Texture,
}

/// One 3D view (the main view or an inset), with its own texture.
pub struct SceneView {
    renderer: Renderer,
    texture: Option<SceneTexture>,
    /// What the last frame cost the renderer.
    pub last_stats: Option<FrameStats>,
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
        let samples = samples_for_adapter(&rs.adapter, SCENE_FORMAT);
        let mut renderer = Renderer::new(&rs.device, SCENE_FORMAT, samples);
        renderer.set_task(&rs.device, task);
        Self { renderer, texture: None, last_stats: None }
    }

    /// Switches to another task's town and markers.
    pub fn set_task(&mut self, rs: &egui_wgpu::RenderState, task: &Arc<Task>) {
        self.renderer.set_task(&rs.device, task);
    }

    fn ensure_texture(&mut self, rs: &egui_wgpu::RenderState, size: [u32; 2]) {
        if self.texture.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        let texture = rs.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("una scene"),
            size: wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: SCENE_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[EGUI_VIEW_FORMAT],
        });
        let render_view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let egui_view = texture.create_view(&wgpu::TextureViewDescriptor { format: Some(EGUI_VIEW_FORMAT), ..Default::default() });
        let mut r = rs.renderer.write();
        let id = match self.texture.take() {
            Some(old) => {
                r.update_egui_texture_from_wgpu_texture(&rs.device, &egui_view, wgpu::FilterMode::Linear, old.id);
                old.id
            }
            None => r.register_native_texture(&rs.device, &egui_view, wgpu::FilterMode::Linear),
        };
        self.texture = Some(SceneTexture { size, render_view, id, _texture: texture });
    }

    /// Draws `frame` from `view` at `size` pixels; returns the texture to show.
    pub fn draw(&mut self, rs: &egui_wgpu::RenderState, size: [u32; 2], view: View, frame: &FrameState) -> egui::TextureId {
        let size = [size[0].clamp(16, 8192), size[1].clamp(16, 8192)];
        self.ensure_texture(rs, size);
        let Some(t) = &self.texture else { return egui::TextureId::default() };
        let mut encoder = rs.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("una scene") });
        let stats = self.renderer.encode(
            &rs.device,
            &rs.queue,
            &mut encoder,
            Target { view: &t.render_view, size: (size[0], size[1]) },
            view,
            frame,
        );
        rs.queue.submit([encoder.finish()]);
        self.last_stats = Some(stats);
        t.id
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
    let ppp = ui.ctx().pixels_per_point();
    let px = |r: egui::Rect| [(r.width() * ppp).round() as u32, (r.height() * ppp).round() as u32];
    let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
    let id = main.draw(rs, px(rect), view, frame);
    ui.painter().image(id, rect, uv, egui::Color32::WHITE);
    if view != View::Bev {
        let r = egui::Rect::from_min_size(egui::pos2(rect.right() - 252.0, rect.top() + 110.0), egui::vec2(240.0, 150.0));
        let iid = inset.draw(rs, px(r), View::Bev, frame);
        ui.painter().image(iid, r, uv, egui::Color32::WHITE);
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
