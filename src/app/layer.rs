//! An egui layer drawn into a texture of its own only when what it shows
//! changes, and copied into the window every frame by the scene's opaque
//! blit. For panels that change rarely but cost a software rasteriser much
//! of a frame to draw: the co-driving dashboard's plots (grid lines, tick
//! labels, legends, filled backgrounds) took lavapipe ~15 ms of every frame
//! (`docs/benchmarks.md`, "The app"); drawn once per finished episode and
//! copied, they cost one opaque rectangle a frame.
//!
//! The layer has its own [`egui::Context`] (with the window's style) and
//! its own `egui_wgpu` renderer on the window's device. It shows pixels, so
//! it takes no input: what it draws must not need any (plots without drag,
//! zoom or hover).
//!
//! [`OpaqueFill`], the same copy from a one-pixel texture, paints panel
//! backgrounds that egui would otherwise blend pixel by pixel.

use eframe::egui_wgpu;

use super::scene::{Blit, BlitTexture, TEXTURE_FORMAT};
use crate::render::gpu::is_software_adapter;

/// A cached egui layer; see the module's documentation.
pub struct CachedLayer {
    ctx: egui::Context,
    renderer: egui_wgpu::Renderer,
    blit: Blit,
    texture: Option<BlitTexture>,
    drawn: Option<(u64, [u32; 2])>,
    redraws: u64,
}

impl std::fmt::Debug for CachedLayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CachedLayer").field("drawn", &self.drawn).field("redraws", &self.redraws).finish_non_exhaustive()
    }
}

impl CachedLayer {
    /// A layer on the window's device.
    #[must_use]
    pub fn new(rs: &egui_wgpu::RenderState) -> Self {
        Self {
            ctx: egui::Context::default(),
            renderer: egui_wgpu::Renderer::new(&rs.device, TEXTURE_FORMAT, egui_wgpu::RendererOptions::default()),
            // Copied at its own size: every sample a texel's centre.
            blit: Blit::new(&rs.device, rs.target_format, wgpu::FilterMode::Nearest),
            texture: None,
            drawn: None,
            redraws: 0,
        }
    }

    /// How many times the layer has been drawn into its texture.
    #[must_use]
    pub fn redraws(&self) -> u64 {
        self.redraws
    }

    /// Shows the layer in `rect` of `ui`: `draw` fills it, on `background`,
    /// when `key` or the rectangle's size in pixels differs from the last
    /// time it was drawn; otherwise the last drawing is copied.
    pub fn show(
        &mut self,
        ui: &egui::Ui,
        rs: &egui_wgpu::RenderState,
        rect: egui::Rect,
        key: u64,
        background: egui::Color32,
        draw: impl FnMut(&mut egui::Ui),
    ) {
        let ppp = ui.ctx().pixels_per_point();
        let size = [((rect.width() * ppp).round() as u32).clamp(1, 8192), ((rect.height() * ppp).round() as u32).clamp(1, 8192)];
        if self.drawn != Some((key, size)) {
            self.redraw(ui.ctx(), rs, ppp, size, background, draw);
            self.drawn = Some((key, size));
        }
        if let Some(t) = &self.texture {
            self.blit.paint(ui, rect, t);
        }
    }

    fn redraw(
        &mut self,
        window: &egui::Context,
        rs: &egui_wgpu::RenderState,
        ppp: f32,
        size: [u32; 2],
        background: egui::Color32,
        mut draw: impl FnMut(&mut egui::Ui),
    ) {
        if self.texture.as_ref().is_none_or(|t| t.size != size) {
            self.texture = Some(self.blit.texture(&rs.device, size, "una cached layer"));
        }
        let Some(t) = &self.texture else { return };
        self.ctx.set_global_style(window.global_style());
        let points = egui::vec2(size[0] as f32 / ppp, size[1] as f32 / ppp);
        let mut input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, points)),
            max_texture_side: Some(rs.device.limits().max_texture_dimension_2d as usize),
            ..Default::default()
        };
        input.viewports.entry(egui::ViewportId::ROOT).or_default().native_pixels_per_point = Some(ppp);
        // The render pass clears the texture to `background`.
        let out = self.ctx.run_ui(input, |ui| draw(ui));
        let egui::FullOutput { shapes, mut textures_delta, pixels_per_point, .. } = out;
        let jobs = self.ctx.tessellate(shapes, pixels_per_point);
        for (id, deltas) in &textures_delta.set {
            for delta in deltas {
                self.renderer.update_texture(&rs.device, &rs.queue, *id, delta);
            }
        }
        let screen = egui_wgpu::ScreenDescriptor { size_in_pixels: size, pixels_per_point };
        let mut encoder = rs.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("una cached layer") });
        let mut commands = self.renderer.update_buffers(&rs.device, &rs.queue, &mut encoder, &jobs, &screen);
        {
            let mut pass = clearing_pass(&mut encoder, &t.render_view, background).forget_lifetime();
            self.renderer.render(&mut pass, &jobs, &screen);
        }
        commands.push(encoder.finish());
        rs.queue.submit(commands);
        for id in &textures_delta.free {
            self.renderer.free_texture(id);
        }
        // Applied above (epaint checks that none is dropped unapplied).
        textures_delta.clear();
        self.redraws += 1;
    }
}

/// A render pass on `view` (an sRGB texture of the blit's) that clears it
/// to `colour`.
fn clearing_pass<'a>(encoder: &'a mut wgpu::CommandEncoder, view: &'a wgpu::TextureView, colour: egui::Color32) -> wgpu::RenderPass<'a> {
    // Linear, as the sRGB texture's clear colour is given.
    let clear = egui::Rgba::from(colour);
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("una layer clear"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color {
                    r: f64::from(clear.r()),
                    g: f64::from(clear.g()),
                    b: f64::from(clear.b()),
                    a: 1.0,
                }),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// An opaque rectangle of one colour, painted by the scene's blit from a
/// one-pixel texture. egui's own filled shapes are blended and sample its
/// font texture at every pixel: on a software rasteriser the co-driving
/// dashboard's opaque background alone, drawn by egui, cost ~8 ms of every
/// frame (`docs/benchmarks.md`, "The app").
pub struct OpaqueFill {
    blit: Blit,
    texture: BlitTexture,
}

impl std::fmt::Debug for OpaqueFill {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpaqueFill").finish_non_exhaustive()
    }
}

impl OpaqueFill {
    /// A fill of `colour` on the window's device.
    #[must_use]
    pub fn new(rs: &egui_wgpu::RenderState, colour: egui::Color32) -> Self {
        let blit = Blit::new(&rs.device, rs.target_format, wgpu::FilterMode::Nearest);
        let texture = blit.texture(&rs.device, [1, 1], "una opaque fill");
        let mut encoder = rs.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("una opaque fill") });
        drop(clearing_pass(&mut encoder, &texture.render_view, colour));
        rs.queue.submit([encoder.finish()]);
        Self { blit, texture }
    }

    /// A fill of `colour` where the window's adapter is a software
    /// rasteriser (where egui's own fills are dear), else none.
    #[must_use]
    pub fn on_software(rs: &egui_wgpu::RenderState, colour: egui::Color32) -> Option<Self> {
        is_software_adapter(&rs.adapter).then(|| Self::new(rs, colour))
    }

    /// The shape that fills `rect` (for a slot reserved in a painter's list
    /// with [`egui::Painter::add`] before what lies over it).
    pub fn shape(&self, rect: egui::Rect) -> egui::Shape {
        self.blit.shape(rect, &self.texture)
    }
}
