//! Choosing and opening a graphics adapter explicitly: a real GPU when there
//! is one, Mesa's software rasteriser (lavapipe on Vulkan, llvmpipe on GL)
//! otherwise, and a clear error when there is neither.

use std::sync::Arc;

use super::RenderError;

/// Environment variable that picks an adapter by a part of its name or its
/// backend (`vulkan`, `gl`), e.g. `UNA_ADAPTER=llvmpipe`.
pub const ADAPTER_ENV: &str = "UNA_ADAPTER";

/// Environment variable that sets the MSAA sample count (1, 2, 4, 8).
pub const MSAA_ENV: &str = "UNA_MSAA";

/// An opened device and its queue.
pub struct Gpu {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What was opened.
    pub info: wgpu::AdapterInfo,
    adapter: wgpu::Adapter,
    instance: wgpu::Instance,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu").field("adapter", &self.describe()).finish_non_exhaustive()
    }
}

/// How much an adapter is preferred: real GPUs first, then software, Vulkan
/// before GL among equals.
fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let backend = u8::from(info.backend != wgpu::Backend::Vulkan);
    (kind, backend)
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// The preferred adapter of `adapters` (real GPUs first, Vulkan before GL),
/// or the first whose name or backend contains `wanted` (case-insensitive).
/// The app's window uses this too, so a window and `una render` pick alike.
///
/// # Errors
/// [`RenderError::NoMatch`] when `wanted` matches none (an empty list is
/// reported as `NoMatch` with nothing found).
pub fn pick_adapter(mut adapters: Vec<wgpu::Adapter>, wanted: Option<&str>) -> Result<wgpu::Adapter, RenderError> {
    adapters.sort_by_key(|a| rank(&a.get_info()));
    let found: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
    let w = wanted.map(str::to_lowercase);
    let pos = match &w {
        None => (!adapters.is_empty()).then_some(0),
        Some(w) => adapters.iter().position(|a| {
            let i = a.get_info();
            i.name.to_lowercase().contains(w) || format!("{:?}", i.backend).to_lowercase().contains(w)
        }),
    };
    let Some(i) = pos else {
        return Err(RenderError::NoMatch { wanted: w.unwrap_or_default(), found: found.join("; ") });
    };
    let adapter = adapters.swap_remove(i);
    tracing::info!(adapter = %describe(&adapter.get_info()), candidates = %found.join("; "), "graphics adapter");
    Ok(adapter)
}

/// The adapter in words: name, backend, kind.
#[must_use]
pub fn describe_adapter(info: &wgpu::AdapterInfo) -> String {
    describe(info)
}

/// Whether `adapter` is a software rasteriser (lavapipe, llvmpipe), where
/// the app and the renderer take their cheaper paths.
#[must_use]
pub fn is_software_adapter(adapter: &wgpu::Adapter) -> bool {
    adapter.get_info().device_type == wgpu::DeviceType::Cpu
}

/// The multisample count for `format` on `adapter`: `UNA_MSAA` when set and
/// supported; else 4 on a GPU and 1 on a software rasteriser (4× MSAA
/// costs lavapipe about 35 ms a 1280×720 frame on 2 cores, far over the
/// 16 ms of 60 fps); 1 where the count is unsupported.
#[must_use]
pub fn samples_for_adapter(adapter: &wgpu::Adapter, format: wgpu::TextureFormat) -> u32 {
    let wanted = std::env::var(MSAA_ENV).ok().and_then(|v| v.trim().parse::<u32>().ok());
    let software = is_software_adapter(adapter);
    supported_samples(adapter, format, wanted.unwrap_or(if software { 1 } else { 4 }))
}

fn supported_samples(adapter: &wgpu::Adapter, format: wgpu::TextureFormat, samples: u32) -> u32 {
    let features = adapter.get_texture_format_features(format);
    let depth = adapter.get_texture_format_features(super::renderer::DEPTH_FORMAT);
    let ok = |n: u32| n == 1 || (features.flags.sample_count_supported(n) && depth.flags.sample_count_supported(n));
    if ok(samples) { samples } else { 1 }
}

impl Gpu {
    /// Opens the preferred adapter for offscreen rendering, or the one that
    /// `UNA_ADAPTER` names.
    ///
    /// # Errors
    /// [`RenderError::NoAdapter`] when no Vulkan or GL adapter exists,
    /// [`RenderError::NoMatch`] when `UNA_ADAPTER` matches none, and
    /// [`RenderError::Device`] when the device cannot be opened.
    pub fn headless() -> Result<Self, RenderError> {
        let wanted = std::env::var(ADAPTER_ENV).ok().filter(|s| !s.trim().is_empty());
        Self::open(wanted.as_deref())
    }

    /// Opens the preferred adapter, or the first whose name or backend
    /// contains `wanted` (case-insensitive).
    ///
    /// # Errors
    /// As [`Gpu::headless`].
    pub fn open(wanted: Option<&str>) -> Result<Self, RenderError> {
        Self::open_on(wgpu::Backends::VULKAN | wgpu::Backends::GL, wanted)
    }

    /// As [`Gpu::open`], on the given backends only.
    ///
    /// # Errors
    /// As [`Gpu::headless`].
    pub fn open_on(backends: wgpu::Backends, wanted: Option<&str>) -> Result<Self, RenderError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor { backends, ..wgpu::InstanceDescriptor::new_without_display_handle() });
        let adapters = pollster::block_on(instance.enumerate_adapters(backends));
        if adapters.is_empty() {
            let tried: Vec<String> = backends.iter().map(|b| format!("{b:?}")).collect();
            return Err(RenderError::NoAdapter { tried: tried.join(", ") });
        }
        let adapter = pick_adapter(adapters, wanted)?;
        let info = adapter.get_info();
        let desc = wgpu::DeviceDescriptor {
            label: Some("una"),
            required_features: wgpu::Features::empty(),
            required_limits: adapter.limits(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| RenderError::Device { adapter: describe(&info), message: e.to_string() })?;
        // Errors are caught by error scopes where a caller can act on them;
        // anything else is logged instead of aborting the process.
        device.on_uncaptured_error(Arc::new(|e| tracing::error!("graphics error: {e}")));
        Ok(Self { device, queue, info, adapter, instance })
    }

    /// The adapter in words: name, backend, kind.
    #[must_use]
    pub fn describe(&self) -> String {
        describe(&self.info)
    }

    /// The adapter the device was opened on.
    #[must_use]
    pub fn adapter(&self) -> &wgpu::Adapter {
        &self.adapter
    }

    /// The instance the adapter belongs to.
    #[must_use]
    pub fn instance(&self) -> &wgpu::Instance {
        &self.instance
    }

    /// Whether the adapter is a software rasteriser.
    #[must_use]
    pub fn is_software(&self) -> bool {
        is_software_adapter(&self.adapter)
    }

    /// The multisample count to use for `format` ([`samples_for_adapter`]).
    #[must_use]
    pub fn samples_for(&self, format: wgpu::TextureFormat) -> u32 {
        samples_for_adapter(&self.adapter, format)
    }

    /// `samples` if the adapter can multisample `format` and the depth
    /// buffer that many times, else 1.
    #[must_use]
    pub fn supported_samples(&self, format: wgpu::TextureFormat, samples: u32) -> u32 {
        supported_samples(&self.adapter, format, samples)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_adapter_is_a_clear_error_naming_what_to_install() {
        // No Metal adapter exists on Linux (nor a DX12 one): nothing to open.
        let backends = if cfg!(target_os = "macos") { wgpu::Backends::DX12 } else { wgpu::Backends::METAL };
        let err = Gpu::open_on(backends, None).unwrap_err().to_string();
        assert!(err.starts_with("no graphics adapter found") && err.contains("mesa-vulkan-drivers"), "{err}");
    }
}
