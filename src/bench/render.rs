//! Frame time of each view of each task on the chosen adapter, against a
//! clear-only frame of the same target in the same run (the fixed cost of
//! a frame: clear, MSAA resolve, submit, wait).

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::{BenchError, median};
use crate::render::{FrameState, Gpu, Offscreen, View};
use crate::sim::Task;

#[derive(Debug, Serialize)]
/// One view of one task.
pub struct Row {
    /// The adapter.
    pub adapter: String,
    /// Whether it is a software one.
    pub software: bool,
    /// MSAA samples.
    pub msaa_samples: u32,
    /// The task.
    pub scenario: String,
    /// The view.
    pub view: &'static str,
    /// Triangles drawn.
    pub triangles: usize,
    /// Draw calls.
    pub draws: usize,
    /// Frame time, ms (median).
    pub frame_ms: f64,
    /// With the pixels read back, ms.
    pub frame_with_readback_ms: f64,
    /// A clear-only frame of the same target, ms (the baseline).
    pub clear_only_ms: f64,
    /// `frame_ms` over it.
    pub ratio_vs_clear: f64,
    /// The goal, ms.
    pub goal_ms: f64,
    /// Whether `frame_ms` is under it.
    pub meets_goal: bool,
}

/// Driver's-view goals: 60 fps on a software adapter, 2 ms on a GPU.
pub const SOFTWARE_GOAL_MS: f64 = 16.0;
/// The goal on a GPU.
pub const GPU_GOAL_MS: f64 = 2.0;

/// Times `frames` frames (after 5 of warm-up) of every view of each task
/// at `width`×`height` on the headless adapter.
///
/// # Errors
/// When no adapter comes up or a frame cannot be drawn.
pub fn measure(tasks: &[Arc<Task>], frames: usize, width: u32, height: u32) -> Result<Vec<Row>, BenchError> {
    let gpu = Gpu::headless()?;
    let adapter = gpu.describe();
    let software = gpu.is_software();
    let mut target = Offscreen::new(gpu, width, height)?;
    let samples = target.samples();
    let goal_ms = if software { SOFTWARE_GOAL_MS } else { GPU_GOAL_MS };
    let mut rows = Vec::new();
    for task in tasks {
        // A moving frame: traffic at its start, the ego 20 m along with a trail.
        let mut frame = FrameState::at_start(task, 0);
        let route = crate::render::mesh::route_points(task);
        frame.trails = vec![(route.iter().take(10).map(|p| [p.x_m, p.y_m]).collect(), crate::render::mesh::palette::TRAIL)];
        if let Some(p) = route.get(10) {
            frame.ego = *p;
        }
        let time = |target: &mut Offscreen, with_task: bool, view: View, readback: bool| -> Result<(f64, usize, usize), BenchError> {
            let mut times = Vec::with_capacity(frames);
            let mut stats = Default::default();
            for i in 0..frames + 5 {
                let start = Instant::now();
                stats = target.draw(with_task.then_some(task), view, &frame)?;
                if readback {
                    std::hint::black_box(target.read()?);
                }
                if i >= 5 {
                    times.push(start.elapsed().as_secs_f64() * 1e3);
                }
            }
            let stats: crate::render::FrameStats = stats;
            Ok((median(times), stats.triangles, stats.draws))
        };
        for view in View::ALL {
            let (clear_ms, _, _) = time(&mut target, false, view, false)?;
            let (frame_ms, triangles, draws) = time(&mut target, true, view, false)?;
            let (readback_ms, _, _) = time(&mut target, true, view, true)?;
            rows.push(Row {
                adapter: adapter.clone(),
                software,
                msaa_samples: samples,
                scenario: task.scenario.name.clone(),
                view: view.as_str(),
                triangles,
                draws,
                frame_ms,
                frame_with_readback_ms: readback_ms,
                clear_only_ms: clear_ms,
                ratio_vs_clear: frame_ms / clear_ms,
                goal_ms,
                meets_goal: frame_ms < goal_ms,
            });
        }
    }
    Ok(rows)
}
