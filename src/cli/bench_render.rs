//! `una bench render`: frame time of each view of each task at 1280×720 on
//! the chosen adapter, against a clear-only frame of the same target in the
//! same run (the fixed cost of a frame: clear, MSAA resolve, submit, wait).

use clap::Args;

use super::args::{JsonArgs, ScenarioArgs};
use crate::config::Assets;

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

/// Runs `una bench render`.
pub fn run(assets: &Assets, b: &RenderBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.frames > 0, "--frames must be at least 1");
    let tasks = b.scenarios.scenarios.iter().map(|name| assets.task(name)).collect::<Result<Vec<_>, _>>()?;
    let rows = crate::bench::render::measure(&tasks, b.frames, b.width, b.height)?;
    let Some(first) = rows.first() else { return Ok(()) };
    let (adapter, samples) = (first.adapter.clone(), first.msaa_samples);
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
