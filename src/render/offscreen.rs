//! Rendering into an offscreen texture and reading it back: `una render`,
//! the snapshot tests and the frame-time benchmark.

use std::sync::Arc;

use super::RenderError;
use super::camera::View;
use super::gpu::Gpu;
use super::image::Image;
use super::renderer::{FrameState, FrameStats, Renderer, Target};
use crate::sim::Task;

/// The offscreen colour format (sRGB, so PNGs look as a window would).
pub const OFFSCREEN_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// An offscreen target of a fixed size with its renderer.
#[derive(Debug)]
pub struct Offscreen {
    /// The device.
    pub gpu: Gpu,
    renderer: Renderer,
    /// A renderer with no task loaded, for the clear-only baseline frame.
    blank: Option<Renderer>,
    samples: u32,
    size: (u32, u32),
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row_bytes: u32,
}

impl Offscreen {
    /// A `width`×`height` target on `gpu`, with the adapter's default MSAA
    /// ([`Gpu::samples_for`]).
    ///
    /// # Errors
    /// [`RenderError::Size`] for a zero or too large size.
    pub fn new(gpu: Gpu, width: u32, height: u32) -> Result<Self, RenderError> {
        let samples = gpu.samples_for(OFFSCREEN_FORMAT);
        Self::with_samples(gpu, width, height, samples)
    }

    /// A target with `samples` MSAA samples (1 where the adapter cannot).
    ///
    /// # Errors
    /// [`RenderError::Size`] for a zero or too large size.
    pub fn with_samples(gpu: Gpu, width: u32, height: u32, samples: u32) -> Result<Self, RenderError> {
        let max = gpu.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Size { width, height, max });
        }
        let samples = gpu.supported_samples(OFFSCREEN_FORMAT, samples);
        let renderer = Renderer::new(&gpu.device, OFFSCREEN_FORMAT, samples);
        let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen"),
            size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: OFFSCREEN_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row_bytes = (4 * width).div_ceil(align) * align;
        let readback = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row_bytes) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        tracing::debug!(width, height, samples, "offscreen target");
        Ok(Self { gpu, renderer, blank: None, samples, size: (width, height), texture, view, readback, padded_row_bytes })
    }

    /// The renderer (for its counters).
    #[must_use]
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// The renderer, to change its settings ([`Renderer::set_culling`]).
    pub fn renderer_mut(&mut self) -> &mut Renderer {
        &mut self.renderer
    }

    /// MSAA samples in use.
    #[must_use]
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// Draws a frame and waits until the GPU has finished it (no readback).
    /// With `task = None` the frame is only cleared: the benchmark's baseline.
    ///
    /// # Errors
    /// [`RenderError::Gpu`] when the device reports an error.
    pub fn draw(&mut self, task: Option<&Arc<Task>>, view: View, frame: &FrameState) -> Result<FrameStats, RenderError> {
        let device = &self.gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let stats = match task {
            Some(task) => {
                self.renderer.set_task(device, task);
                self.renderer.render(device, &self.gpu.queue, Target { view: &self.view, size: self.size }, view, frame)
            }
            None => {
                let samples = self.samples;
                let blank = self.blank.get_or_insert_with(|| Renderer::new(device, OFFSCREEN_FORMAT, samples));
                blank.render(device, &self.gpu.queue, Target { view: &self.view, size: self.size }, view, frame)
            }
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Gpu(e.to_string()))?;
        Ok(stats)
    }

    /// Draws a frame and reads it back.
    ///
    /// # Errors
    /// [`RenderError::Gpu`] when the device reports an error or the readback fails.
    pub fn render(&mut self, task: &Arc<Task>, view: View, frame: &FrameState) -> Result<(Image, FrameStats), RenderError> {
        let stats = self.draw(Some(task), view, frame)?;
        Ok((self.read()?, stats))
    }

    /// Copies the last frame to memory.
    ///
    /// # Errors
    /// [`RenderError::Gpu`] when mapping the readback buffer fails.
    pub fn read(&mut self) -> Result<Image, RenderError> {
        let (width, height) = self.size;
        let device = &self.gpu.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(self.padded_row_bytes), rows_per_image: Some(height) },
            },
            wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        );
        self.gpu.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        self.readback.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Gpu(e.to_string()))?;
        rx.recv().map_err(|e| RenderError::Gpu(e.to_string()))?.map_err(|e| RenderError::Gpu(e.to_string()))?;
        let mut rgba = Vec::with_capacity(4 * width as usize * height as usize);
        {
            let mapped = self.readback.get_mapped_range(..).map_err(|e| RenderError::Gpu(e.to_string()))?;
            for row in mapped.chunks_exact(self.padded_row_bytes as usize) {
                rgba.extend_from_slice(&row[..4 * width as usize]);
            }
        }
        self.readback.unmap();
        Ok(Image { width, height, rgba })
    }
}
