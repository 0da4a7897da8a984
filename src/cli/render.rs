//! `una render`: a PNG of a scenario at its start or of a recorded frame.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;

use crate::config::Assets;
use crate::dataset::Store;
use crate::render::{FrameState, Gpu, Offscreen, View};

/// Arguments of `una render`.
#[derive(Debug, Clone, Args)]
pub struct RenderArgs {
    /// Scenario: a name in assets/scenarios/ or a .toml path [default: the
    /// recorded episode's, else t1-straight].
    #[arg(long)]
    scenario: Option<String>,
    /// Camera: driver, chase or bev.
    #[arg(long, default_value = "driver", value_parser = parse_view)]
    view: View,
    /// PNG to write [default: <scenario>-<view>.png].
    #[arg(long, value_name = "PNG")]
    out: Option<PathBuf>,
    /// Width, pixels.
    #[arg(long, default_value_t = 1280)]
    width: u32,
    /// Height, pixels.
    #[arg(long, default_value_t = 720)]
    height: u32,
    /// Seed of the start (its jitter and traffic) when not rendering a recorded frame.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A dataset to render a recorded frame from (with --episode and --frame).
    #[arg(long, value_name = "PATH")]
    dataset: Option<PathBuf>,
    /// Episode index in --dataset.
    #[arg(long, default_value_t = 0, requires = "dataset")]
    episode: u64,
    /// Frame index in the episode.
    #[arg(long, default_value_t = 0, requires = "dataset")]
    frame: u64,
    /// Draw the trail driven up to the frame (on by default for recorded frames).
    #[arg(long, value_name = "BOOL", num_args = 0..=1, default_missing_value = "true")]
    trail: Option<bool>,
}

/// Parses a camera name.
pub fn parse_view(s: &str) -> Result<View, String> {
    View::parse(s).ok_or_else(|| format!("unknown view '{s}' (expected driver, chase or bev)"))
}

/// Runs `una render`.
pub fn run(assets: &Assets, a: &RenderArgs) -> anyhow::Result<()> {
    let (task, frame) = match &a.dataset {
        None => {
            let name = a.scenario.as_deref().unwrap_or("t1-straight");
            let task = assets.task(name)?;
            let frame = FrameState::at_start(&task, a.seed);
            (task, frame)
        }
        Some(path) => {
            let store = Store::open_read(path)?;
            let Some(meta) = store.episodes().get(a.episode as usize) else {
                bail!("{}: no episode {} (the dataset has {})", path.display(), a.episode, store.episodes().len());
            };
            if let Some(s) = &a.scenario
                && s != &meta.scenario
            {
                bail!("{}: episode {} was recorded in '{}', not '{s}'", path.display(), a.episode, meta.scenario);
            }
            let task =
                assets.task(&meta.scenario).with_context(|| format!("the scenario of episode {} of {}", a.episode, path.display()))?;
            let episode = store.read_episode(a.episode)?;
            let Some(f) = episode.frames.get(a.frame as usize) else {
                bail!("{}: episode {} has {} frames, no frame {}", path.display(), a.episode, episode.frames.len(), a.frame);
            };
            let trail = if a.trail.unwrap_or(true) {
                episode.frames[..=a.frame as usize].iter().map(|f| [f.vehicle[0], f.vehicle[1]]).collect()
            } else {
                Vec::new()
            };
            let frame = FrameState::from_recorded(&task, &f.vehicle, &f.traffic, trail);
            (task, frame)
        }
    };
    let gpu = Gpu::headless()?;
    let adapter = gpu.describe();
    let mut target = Offscreen::new(gpu, a.width, a.height)?;
    let (image, stats) = target.render(&task, a.view, &frame)?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("{}-{}.png", task.scenario.name, a.view.as_str())));
    image.save_png(&out)?;
    println!(
        "{}: {} view of {} ({}x{}, {} triangles) on {adapter}",
        out.display(),
        a.view.as_str(),
        task.scenario.name,
        a.width,
        a.height,
        stats.triangles
    );
    Ok(())
}
