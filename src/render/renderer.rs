//! The [`Renderer`]: draws a read-only [`FrameState`] of a task's world into
//! any `&wgpu::TextureView` — a window's surface texture or an offscreen
//! image — with a depth buffer, MSAA and a directional light.

use std::sync::Arc;

use wgpu::util::DeviceExt;

use super::camera::{Camera, View, driver_eye};
use super::mesh::{self, Mesh, Vertex, palette};
use crate::sim::{OrientedBox, Pose2, Task, WorldSnapshot};

/// The depth buffer's format (reversed Z, so float precision where it matters).
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Height of the cars, metres (footprints come from the simulator).
pub const CAR_HEIGHT_M: f64 = 1.45;

/// What one frame shows: the ego car, the traffic and the trail so far.
/// Built from a [`WorldSnapshot`] or from a recorded dataset frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameState {
    /// The ego car's pose.
    pub ego: Pose2,
    /// Ego footprint half-extents (length, width), metres.
    pub ego_half_extents_m: (f64, f64),
    /// The traffic cars' footprints.
    pub traffic: Vec<OrientedBox>,
    /// Driven paths, oldest point first, each in its linear-RGB colour: the
    /// ego's trail so far ([`palette::TRAIL`]), or several methods' paths.
    pub trails: Vec<(Vec<[f64; 2]>, [f32; 3])>,
}

impl FrameState {
    /// The frame of a simulator snapshot, without a trail.
    #[must_use]
    pub fn from_snapshot(snapshot: &WorldSnapshot) -> Self {
        Self {
            ego: snapshot.ego.pose,
            ego_half_extents_m: snapshot.ego_half_extents_m,
            traffic: snapshot.traffic.clone(),
            trails: Vec::new(),
        }
    }
}

/// Where a frame goes: a colour view in the renderer's format and its size
/// in pixels (a window's surface texture or an offscreen texture).
#[derive(Debug, Clone, Copy)]
pub struct Target<'a> {
    /// The colour view.
    pub view: &'a wgpu::TextureView,
    /// Width and height, pixels.
    pub size: (u32, u32),
}

/// Counts of one drawn frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FrameStats {
    /// Triangles submitted (sky included).
    pub triangles: usize,
    /// Draw calls.
    pub draws: usize,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Globals {
    clip_from_world: [[f32; 4]; 4],
    world_from_clip: [[f32; 4]; 4],
    eye: [f32; 4],
    sun: [f32; 4],
    sky_horizon: [f32; 4],
    sky_zenith: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Instance {
    pose: [f32; 4],
    scale: [f32; 4],
    paint: [f32; 4],
}

impl Instance {
    const IDENTITY: Self = Self { pose: [0.0; 4], scale: [1.0, 1.0, 1.0, 1.0], paint: [1.0; 4] };

    fn car(pose: Pose2, half_length: f64, half_width: f64, paint: [f32; 3]) -> Self {
        Self {
            pose: [pose.x_m as f32, pose.y_m as f32, 0.0, pose.yaw_rad as f32],
            scale: [(2.0 * half_length) as f32, (2.0 * half_width) as f32, CAR_HEIGHT_M as f32, 1.0],
            paint: [paint[0], paint[1], paint[2], 1.0],
        }
    }
}

/// A mesh on the GPU.
struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
}

impl GpuMesh {
    fn new(device: &wgpu::Device, label: &str, mesh: &Mesh) -> Self {
        // Empty buffers are not allowed; a degenerate triangle stands in.
        let (vertices, indices): (&[Vertex], &[u32]) = if mesh.indices.is_empty() {
            (&[Vertex { position: [0.0; 3], normal: [0.0, 0.0, 1.0], color: [0.0; 4] }], &[0, 0, 0])
        } else {
            (&mesh.vertices, &mesh.indices)
        };
        Self {
            vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(vertices),
                usage: wgpu::BufferUsages::VERTEX,
            }),
            indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(indices),
                usage: wgpu::BufferUsages::INDEX,
            }),
            index_count: if mesh.indices.is_empty() { 0 } else { mesh.indices.len() as u32 },
        }
    }
}

/// The task whose static geometry is on the GPU.
struct LoadedTask {
    task: Arc<Task>,
    /// Its fingerprint, computed once (it formats the whole town).
    fingerprint: u64,
    scene: GpuMesh,
    /// The scene's triangles in runs with their boxes, for culling.
    chunks: Vec<mesh::Chunk>,
    markers: GpuMesh,
}

/// Colour and depth attachments for one target size.
struct Attachments {
    size: (u32, u32),
    msaa: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
}

/// Draws frames of a task's world; see the module docs.
pub struct Renderer {
    format: wgpu::TextureFormat,
    samples: u32,
    scene_pipeline: wgpu::RenderPipeline,
    /// The scene pipeline without depth test: the bird's-eye view's markers
    /// are drawn over the cars, like pins on a map.
    overlay_pipeline: wgpu::RenderPipeline,
    sky_pipeline: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    car: GpuMesh,
    dashboard: GpuMesh,
    instances: wgpu::Buffer,
    instance_capacity: usize,
    trail: Option<GpuMesh>,
    task: Option<LoadedTask>,
    attachments: Option<Attachments>,
    /// Whether the scene's runs the camera cannot see are skipped.
    culling: bool,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer").field("format", &self.format).field("samples", &self.samples).finish_non_exhaustive()
    }
}

const SUN: [f32; 3] = [0.45, -0.35, 0.82];
const AMBIENT: f32 = 0.42;
const SKY_HORIZON: [f32; 3] = [0.60, 0.72, 0.85];
const SKY_ZENITH: [f32; 3] = [0.12, 0.30, 0.65];
/// Fog density of the perspective views, 1/m.
const FOG_PER_M: f32 = 1.0 / 900.0;

impl Renderer {
    /// A renderer for targets of `format`, with `samples` MSAA samples (1 = off).
    #[must_use]
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, samples: u32) -> Self {
        let shader = device.create_shader_module(wgpu::include_wgsl!("scene.wgsl"));
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: globals.as_entire_binding() }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
        let instance_attrs = wgpu::vertex_attr_array![3 => Float32x4, 4 => Float32x4, 5 => Float32x4];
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
        let multisample = wgpu::MultisampleState { count: samples, mask: !0, alpha_to_coverage_enabled: false };
        let targets = [Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })];
        let depth = |write: bool, compare: wgpu::CompareFunction| wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(compare),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        };
        let scene_like = |label: &str, depth_state: wgpu::DepthStencilState| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    buffers: &buffers,
                },
                primitive: wgpu::PrimitiveState { cull_mode: Some(wgpu::Face::Back), ..Default::default() },
                depth_stencil: Some(depth_state),
                multisample,
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs_main"),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    targets: &targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let scene_pipeline = scene_like("scene", depth(true, wgpu::CompareFunction::Greater));
        let overlay_pipeline = scene_like("overlay", depth(false, wgpu::CompareFunction::Always));
        let sky_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("sky"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_sky"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(depth(false, wgpu::CompareFunction::Equal)),
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_sky"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &targets,
            }),
            multiview_mask: None,
            cache: None,
        });
        let instance_capacity = 64;
        Self {
            format,
            samples,
            scene_pipeline,
            overlay_pipeline,
            sky_pipeline,
            globals,
            bind_group,
            car: GpuMesh::new(device, "car", &mesh::car_mesh()),
            dashboard: GpuMesh::new(device, "dashboard", &mesh::dashboard_mesh()),
            instances: Self::instance_buffer(device, instance_capacity),
            instance_capacity,
            trail: None,
            task: None,
            culling: true,
            attachments: None,
        }
    }

    fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: (capacity * std::mem::size_of::<Instance>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// The target format this renderer draws to.
    #[must_use]
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// Uploads the static geometry of `task` (its town and markers) unless
    /// it is already loaded.
    pub fn set_task(&mut self, device: &wgpu::Device, task: &Arc<Task>) {
        // The same Arc every frame is the common case: no fingerprint then.
        if self.task.as_ref().is_some_and(|t| Arc::ptr_eq(&t.task, task) || t.fingerprint == task.fingerprint()) {
            return;
        }
        let town = mesh::town_mesh(&task.town);
        let scene = GpuMesh::new(device, "town", &town);
        let chunks = mesh::chunks(&town, CHUNK_M);
        let markers = GpuMesh::new(device, "markers", &mesh::marker_mesh(task));
        self.task = Some(LoadedTask { task: Arc::clone(task), fingerprint: task.fingerprint(), scene, chunks, markers });
    }

    /// Whether to skip the parts of the scene the camera cannot see (on by
    /// default; the picture is the same either way, only cheaper with it).
    pub fn set_culling(&mut self, on: bool) {
        self.culling = on;
    }

    /// Triangles of the static scene of the loaded task.
    #[must_use]
    pub fn scene_triangles(&self) -> usize {
        self.task.as_ref().map_or(0, |t| (t.scene.index_count + t.markers.index_count) as usize / 3)
    }

    fn ensure_attachments(&mut self, device: &wgpu::Device, size: (u32, u32)) {
        if self.attachments.as_ref().is_none_or(|a| a.size != size) {
            let extent = wgpu::Extent3d { width: size.0, height: size.1, depth_or_array_layers: 1 };
            let texture = |label, format| {
                device.create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: extent,
                    mip_level_count: 1,
                    sample_count: self.samples,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
            };
            let msaa = (self.samples > 1).then(|| texture("msaa", self.format).create_view(&wgpu::TextureViewDescriptor::default()));
            let depth = texture("depth", DEPTH_FORMAT).create_view(&wgpu::TextureViewDescriptor::default());
            self.attachments = Some(Attachments { size, msaa, depth });
        }
    }

    /// Records the commands that draw `frame` of the loaded task from `view`
    /// into `target` (in this renderer's format) on `encoder`.
    /// Before [`Renderer::set_task`] the frame is cleared to black.
    pub fn encode(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        target: Target<'_>,
        view: View,
        frame: &FrameState,
    ) -> FrameStats {
        let Target { view: target, size: (width, height) } = target;
        let sky = u8::from(view != View::Bev) as usize;
        let mut stats = FrameStats { triangles: sky, draws: sky };
        // Uniforms.
        let camera = self.task.as_ref().map(|t| Camera::new(view, &t.task, frame.ego, width, height));
        if let Some(cam) = camera {
            let inverse = cam.clip_from_world.try_inverse().unwrap_or_else(nalgebra::Matrix4::identity);
            let fog = if cam.orthographic { 0.0 } else { FOG_PER_M };
            let globals = Globals {
                clip_from_world: cam.clip_from_world.into(),
                world_from_clip: inverse.into(),
                eye: [cam.eye.x, cam.eye.y, cam.eye.z, fog],
                sun: normalized(SUN, AMBIENT),
                sky_horizon: [SKY_HORIZON[0], SKY_HORIZON[1], SKY_HORIZON[2], 1.0],
                sky_zenith: [SKY_ZENITH[0], SKY_ZENITH[1], SKY_ZENITH[2], 1.0],
            };
            queue.write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        }
        // Instances: the static scene, the dashboard, then the cars.
        let eye = driver_eye(frame.ego);
        let mut instances =
            vec![Instance::IDENTITY, Instance { pose: [eye[0], eye[1], eye[2], frame.ego.yaw_rad as f32], ..Instance::IDENTITY }];
        if view != View::Driver {
            instances.push(Instance::car(frame.ego, frame.ego_half_extents_m.0, frame.ego_half_extents_m.1, palette::EGO));
        }
        for (i, car) in frame.traffic.iter().enumerate() {
            instances.push(Instance::car(car.pose, car.half_length_m, car.half_width_m, palette::TRAFFIC[i % palette::TRAFFIC.len()]));
        }
        if instances.len() > self.instance_capacity {
            self.instance_capacity = instances.len().next_power_of_two();
            self.instances = Self::instance_buffer(device, self.instance_capacity);
        }
        queue.write_buffer(&self.instances, 0, bytemuck::cast_slice(&instances));
        let mut trails = Mesh::default();
        for (points, color) in &frame.trails {
            trails.append(&mesh::trail_mesh(points, *color));
        }
        self.trail = (!trails.indices.is_empty()).then(|| GpuMesh::new(device, "trail", &trails));

        self.ensure_attachments(device, (width, height));
        let Some(attachments) = &self.attachments else {
            return FrameStats::default();
        };
        let (color_view, resolve) = match &attachments.msaa {
            Some(msaa) => (msaa, Some(target)),
            None => (target, None),
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: color_view,
                depth_slice: None,
                resolve_target: resolve,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::BLACK), store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &attachments.depth,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        let Some(task) = &self.task else {
            return FrameStats::default();
        };
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_pipeline(&self.scene_pipeline);
        pass.set_vertex_buffer(1, self.instances.slice(..));
        // The town: the runs of its triangles that the camera may see, in
        // their order (whole without a camera or with culling off).
        let town_runs: Vec<std::ops::Range<u32>> = match camera.filter(|_| self.culling) {
            Some(cam) => visible_runs(&task.chunks, &cam),
            None => std::iter::once(0..task.scene.index_count).collect(),
        };
        // A mesh whole, or the runs of its indices given.
        let mut draw =
            |pass: &mut wgpu::RenderPass<'_>, mesh: &GpuMesh, runs: Option<&[std::ops::Range<u32>]>, instances: std::ops::Range<u32>| {
                pass.set_vertex_buffer(0, mesh.vertices.slice(..));
                pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                let whole = 0..mesh.index_count;
                for run in runs.unwrap_or(std::slice::from_ref(&whole)) {
                    pass.draw_indexed(run.clone(), 0, instances.clone());
                    stats.triangles += run.len() / 3 * instances.len();
                    stats.draws += 1;
                }
            };
        // Roughly near to far, so that the depth test rejects hidden
        // fragments before they are shaded (it matters on software rasterisers).
        if view == View::Driver {
            draw(&mut pass, &self.dashboard, None, 1..2);
        }
        if instances.len() > 2 {
            draw(&mut pass, &self.car, None, 2..instances.len() as u32);
        }
        if let Some(trail) = &self.trail {
            draw(&mut pass, trail, None, 0..1);
        }
        draw(&mut pass, &task.markers, None, 0..1);
        draw(&mut pass, &task.scene, Some(&town_runs), 0..1);
        match view {
            View::Bev => {
                // The bird's-eye view looks straight down at the ground: no sky.
                pass.set_pipeline(&self.overlay_pipeline);
                draw(&mut pass, &task.markers, None, 0..1);
            }
            View::Driver | View::Chase => {
                // The sky last, only where nothing was drawn (depth still cleared).
                pass.set_pipeline(&self.sky_pipeline);
                pass.draw(0..3, 0..1);
            }
        }
        stats
    }

    /// Draws `frame` into `target` and submits the work.
    pub fn render(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, target: Target<'_>, view: View, frame: &FrameState) -> FrameStats {
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        let stats = self.encode(device, queue, &mut encoder, target, view, frame);
        queue.submit([encoder.finish()]);
        stats
    }
}

/// How far across the ground one run of the town's triangles reaches at
/// most, metres: small enough that a view skips most of a town it does not
/// face, large enough that what it sees takes a few dozen draws.
const CHUNK_M: f32 = 40.0;

/// The index ranges of the `chunks` that `cam` may see, neighbours merged,
/// in order.
fn visible_runs(chunks: &[mesh::Chunk], cam: &Camera) -> Vec<std::ops::Range<u32>> {
    let mut runs: Vec<std::ops::Range<u32>> = Vec::new();
    for c in chunks.iter().filter(|c| cam.may_see(c.min, c.max)) {
        let range = c.first_index..c.first_index + c.index_count;
        match runs.last_mut() {
            Some(last) if last.end == range.start => last.end = range.end,
            _ => runs.push(range),
        }
    }
    runs
}

fn normalized(v: [f32; 3], w: f32) -> [f32; 4] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n, w]
}
