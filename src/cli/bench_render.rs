//! `una bench render`: frame time of each view of each task at 1280×720 on
//! the chosen adapter, against a clear-only frame of the same target in the
//! same run (the fixed cost of a frame: clear, MSAA resolve, submit, wait).

use std::time::Instant;

use clap::Args;
use serde::Serialize;

use super::args::{JsonArgs, ScenarioArgs};
use crate::config::Assets;
use crate::render::{FrameState, Gpu, Offscreen, View};

/// Arguments of `una bench render`.
#[derive(Debug, Clone, Args)]
pub struct RenderBenchArgs {
    #[command(flatten)]
    scenarios: ScenarioArgs,
    /// Frames timed per view (after 5 of warm-up).
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Width, pixels.
    #[arg(long, default_value_t = 1280)]
    width: u32,
    /// Height, pixels.
    #[arg(long, default_value_t = 720)]
    height: u32,
    #[command(flatten)]
    json: JsonArgs,
}

#[derive(Debug, Serialize)]
struct Row {
    adapter: String,
    software: bool,
    msaa_samples: u32,
    scenario: String,
    view: &'static str,
    triangles: usize,
    draws: usize,
    frame_ms: f64,
    frame_with_readback_ms: f64,
    clear_only_ms: f64,
    ratio_vs_clear: f64,
    goal_ms: f64,
    meets_goal: bool,
}

/// Driver's-view goals: 60 fps on a software adapter, 2 ms on a GPU.
const SOFTWARE_GOAL_MS: f64 = 16.0;
const GPU_GOAL_MS: f64 = 2.0;

/// Runs `una bench render`.
pub fn run(assets: &Assets, b: &RenderBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.frames > 0, "--frames must be at least 1");
    let gpu = Gpu::headless()?;
    let adapter = gpu.describe();
    let software = gpu.is_software();
    let mut target = Offscreen::new(gpu, b.width, b.height)?;
    let samples = target.samples();
    let goal_ms = if software { SOFTWARE_GOAL_MS } else { GPU_GOAL_MS };
    let mut rows = Vec::new();
    for name in &b.scenarios.scenarios {
        let task = assets.task(name)?;
        // A moving frame: traffic at its start, the ego 20 m along with a trail.
        let mut frame = FrameState::at_start(&task, 0);
        let route = crate::render::mesh::route_points(&task);
        frame.trails = vec![(route.iter().take(10).map(|p| [p.x_m, p.y_m]).collect(), crate::render::mesh::palette::TRAIL)];
        if let Some(p) = route.get(10) {
            frame.ego = *p;
        }
        let time = |target: &mut Offscreen, with_task: bool, view: View, readback: bool| -> anyhow::Result<(f64, usize, usize)> {
            let mut times = Vec::with_capacity(b.frames);
            let mut stats = Default::default();
            for i in 0..b.frames + 5 {
                let start = Instant::now();
                stats = target.draw(with_task.then_some(&task), view, &frame)?;
                if readback {
                    std::hint::black_box(target.read()?);
                }
                if i >= 5 {
                    times.push(start.elapsed().as_secs_f64() * 1e3);
                }
            }
            let stats: crate::render::FrameStats = stats;
            Ok((super::bench_stats::median(times), stats.triangles, stats.draws))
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
    if b.json.json {
        println!("{}", serde_json::to_string(&rows)?);
        return Ok(());
    }
    println!("adapter: {adapter}, {}x{}, MSAA {samples}x, median of {} frames", b.width, b.height, b.frames);
    println!(
        "{:<12} {:<7} {:>9} {:>10} {:>14} {:>10} {:>8} {:>6}",
        "scenario", "view", "triangles", "frame ms", "+readback ms", "clear ms", "ratio", "goal"
    );
    for r in &rows {
        println!(
            "{:<12} {:<7} {:>9} {:>10.2} {:>14.2} {:>10.2} {:>7.2}x {:>6}",
            r.scenario,
            r.view,
            r.triangles,
            r.frame_ms,
            r.frame_with_readback_ms,
            r.clear_only_ms,
            r.ratio_vs_clear,
            if r.meets_goal { format!("<{}", r.goal_ms) } else { format!(">{}", r.goal_ms) }
        );
    }
    Ok(())
}
