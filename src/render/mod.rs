//! The renderer: the only wgpu code. It draws a read-only picture of the
//! world — a [`FrameState`] built from a simulator snapshot or a recorded
//! dataset frame — into any `&wgpu::TextureView`, so the same code serves the
//! app's window and offscreen PNGs.
//!
//! - [`mesh`]: the town, markers, cars and trail as CPU triangle meshes;
//! - [`camera`]: the `driver`, `chase` and `bev` cameras (reversed Z);
//! - [`renderer`]: pipelines, the sky, instanced cars, MSAA and depth;
//! - [`gpu`]: explicit adapter choice (GPU, else lavapipe/llvmpipe);
//! - [`offscreen`] and [`image`]: render to memory, PNG, tolerant comparison.
//!
//! Shaders live in `scene.wgsl` beside this file.

pub mod camera;
pub mod gpu;
pub mod image;
pub mod mesh;
pub mod offscreen;
pub mod renderer;

use rand::SeedableRng;

pub use camera::{Camera, View};
pub use gpu::Gpu;
pub use image::{Diff, Image};
pub use offscreen::Offscreen;
pub use renderer::{FrameState, FrameStats, Renderer, Target};

use crate::sim::{OrientedBox, Pose2, Task};

/// Why a frame could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No Vulkan or GL adapter at all.
    #[error(
        "no graphics adapter found (tried {tried}); install a GPU driver or Mesa's software rasteriser (Debian: mesa-vulkan-drivers, or libegl-mesa0 libgl1-mesa-dri)"
    )]
    NoAdapter {
        /// Backends tried.
        tried: String,
    },
    /// `UNA_ADAPTER` matched no adapter.
    #[error("no graphics adapter matches UNA_ADAPTER='{wanted}'; found: {found}")]
    NoMatch {
        /// What was asked for.
        wanted: String,
        /// What exists.
        found: String,
    },
    /// The device could not be opened.
    #[error("could not open the graphics device on {adapter}: {message}")]
    Device {
        /// The adapter.
        adapter: String,
        /// The driver's message.
        message: String,
    },
    /// The device reported an error while drawing or reading back.
    #[error("graphics device error: {0}")]
    Gpu(String),
    /// A frame size the device cannot draw.
    #[error("frame size {width}x{height} is outside 1..={max} pixels per side")]
    Size {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// The device's limit.
        max: u32,
    },
    /// A PNG file could not be written or read.
    #[error("{}: {message}", path.display())]
    Png {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Default footprint of a recorded traffic car whose size the scenario does
/// not say (length, width), metres.
const DEFAULT_TRAFFIC_SIZE_M: (f64, f64) = (4.5, 1.8);

impl FrameState {
    /// The task's world at its start, spawned with `seed` (the start jitter
    /// and the traffic placement of that seed).
    #[must_use]
    pub fn at_start(task: &Task, seed: u64) -> Self {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut world = task.spawn(&mut rng);
        Self::from_snapshot(&world.snapshot())
    }

    /// A recorded frame: the ego's `vehicle.state` (x, y, yaw first), the
    /// traffic poses, sizes from the task, and the trail driven so far.
    #[must_use]
    pub fn from_recorded(task: &Task, vehicle: &[f64; 7], traffic: &[[f64; 3]], trail: Vec<[f64; 2]>) -> Self {
        let sizes = &task.scenario.traffic;
        let traffic = traffic
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let (l, w) = if sizes.len() == traffic.len() { (sizes[i].length_m, sizes[i].width_m) } else { DEFAULT_TRAFFIC_SIZE_M };
                OrientedBox { pose: Pose2 { x_m: p[0], y_m: p[1], yaw_rad: p[2] }, half_length_m: 0.5 * l, half_width_m: 0.5 * w }
            })
            .collect();
        Self {
            ego: Pose2 { x_m: vehicle[0], y_m: vehicle[1], yaw_rad: vehicle[2] },
            ego_half_extents_m: (0.5 * task.vehicle.length_m, 0.5 * task.vehicle.width_m),
            traffic,
            trails: if trail.is_empty() { Vec::new() } else { vec![(trail, mesh::palette::TRAIL)] },
        }
    }
}
