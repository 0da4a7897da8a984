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

/// Cached layers that show the parts of one panel (the co-driving
/// dashboard's plots), of which at most one is redrawn a frame: when `key`
/// changes, the parts catch up one frame after another, so a software
/// rasteriser pays for one part's drawing in each frame instead of for the
/// whole panel's in one (which took that frame over 33 ms; `docs/benchmarks.md`,
/// "The app"). A part not yet drawn at all stays empty until its turn.
pub struct LayerStack {
    layers: Vec<CachedLayer>,
}

impl std::fmt::Debug for LayerStack {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(&self.layers).finish()
    }
}

impl LayerStack {
    /// `parts` layers on the window's device.
    #[must_use]
    pub fn new(rs: &egui_wgpu::RenderState, parts: usize) -> Self {
        Self { layers: (0..parts).map(|_| CachedLayer::new(rs)).collect() }
    }

    /// How many times the panel has been drawn: the most of any part.
    #[must_use]
    pub fn redraws(&self) -> u64 {
        self.layers.iter().map(CachedLayer::redraws).max().unwrap_or(0)
    }

    /// How many times each part has been drawn.
    #[must_use]
    pub fn part_redraws(&self) -> Vec<u64> {
        self.layers.iter().map(CachedLayer::redraws).collect()
    }

    /// Shows part `i` in `rects[i]`, each drawn by `draw(i, ui)` on
    /// `background`, as [`CachedLayer::show`] does, but redrawing at most one
    /// part in this frame; the others show their last drawing until their turn.
    pub fn show(
        &mut self,
        ui: &egui::Ui,
        rs: &egui_wgpu::RenderState,
        rects: &[egui::Rect],
        key: u64,
        background: egui::Color32,
        mut draw: impl FnMut(usize, &mut egui::Ui),
    ) {
        let mut redrawn = false;
        for (i, (layer, rect)) in self.layers.iter_mut().zip(rects).enumerate() {
            let k = match layer.drawn.map(|d| d.0) {
                Some(shown) if redrawn => shown,
                None if redrawn => continue,
                _ => key,
            };
            let before = layer.redraws;
            layer.show(ui, rs, *rect, k, background, |ui| draw(i, ui));
            redrawn |= layer.redraws != before;
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::gpu::Gpu;

    /// The window's render state, on a headless device (lavapipe here).
    fn render_state(gpu: &Gpu) -> egui_wgpu::RenderState {
        egui_wgpu::RenderState {
            adapter: gpu.adapter().clone(),
            available_adapters: vec![gpu.adapter().clone()],
            instance: gpu.instance().clone(),
            device: gpu.device.clone(),
            queue: gpu.queue.clone(),
            target_format: TEXTURE_FORMAT,
            renderer: std::sync::Arc::new(egui::mutex::RwLock::new(egui_wgpu::Renderer::new(
                &gpu.device,
                TEXTURE_FORMAT,
                egui_wgpu::RendererOptions::default(),
            ))),
        }
    }

    #[test]
    fn a_stack_redraws_one_part_a_frame_until_every_part_shows_the_key() {
        let gpu = Gpu::headless().expect("a graphics adapter (lavapipe on CI)");
        let rs = render_state(&gpu);
        let mut stack = LayerStack::new(&rs, 3);
        let ctx = egui::Context::default();
        let rects: Vec<egui::Rect> =
            (0..3).map(|i| egui::Rect::from_min_size(egui::pos2(0.0, 30.0 * i as f32), egui::vec2(80.0, 24.0))).collect();
        let frame = |stack: &mut LayerStack, key: u64| {
            let input = egui::RawInput {
                screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(100.0, 100.0))),
                ..Default::default()
            };
            let mut out =
                ctx.run_ui(input, |ui| stack.show(ui, &rs, &rects, key, egui::Color32::BLACK, |i, ui| drop(ui.label(format!("part {i}")))));
            // This context's own font texture: no window here to upload it to.
            out.textures_delta.clear();
            stack.part_redraws()
        };
        assert_eq!(frame(&mut stack, 0), [1, 0, 0], "the first frame draws the first part only");
        assert_eq!(frame(&mut stack, 0), [1, 1, 0]);
        assert_eq!(frame(&mut stack, 0), [1, 1, 1]);
        assert_eq!(frame(&mut stack, 0), [1, 1, 1], "nothing changed: nothing drawn");
        assert_eq!(frame(&mut stack, 1), [2, 1, 1], "a new key: one part a frame");
        assert_eq!(frame(&mut stack, 1), [2, 2, 1]);
        assert_eq!(frame(&mut stack, 2), [3, 2, 1], "a newer key before the round ends: from the top again");
        assert_eq!(frame(&mut stack, 2), [3, 3, 1]);
        assert_eq!(frame(&mut stack, 2), [3, 3, 2], "the last part skips the key it missed");
        assert_eq!(frame(&mut stack, 2), [3, 3, 2]);
        assert_eq!(stack.redraws(), 3);
    }
}
