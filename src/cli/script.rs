//! `una script`: a recorded episode as a replay script of raw device events
//! (what a wheel with the given profile would have reported), to drive the
//! app with it (`una drive --input script:FILE`) — reproducing a drive, or
//! testing the app without hands on a wheel.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;

use crate::config::Assets;
use crate::dataset::Store;
use crate::input::profile::find_profile;
use crate::input::script::{from_controls, to_text};
use crate::sim::Controls;

/// Arguments of `una script`.
#[derive(Debug, Clone, Args)]
pub struct ScriptArgs {
    /// The dataset.
    #[arg(long, value_name = "DIR")]
    dataset: PathBuf,
    /// Episode index.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// The wheel profile whose raw values to write.
    #[arg(long, default_value = "g29")]
    profile: String,
    /// Seconds before the first control step (the app's countdown).
    #[arg(long, default_value_t = 3.0)]
    countdown: f64,
    /// The script file (CSV) to write.
    #[arg(long, value_name = "CSV")]
    out: PathBuf,
}

/// Runs `una script`.
pub fn run(assets: &Assets, a: &ScriptArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.countdown.is_finite() && a.countdown >= 0.0, "--countdown must be a non-negative number of seconds");
    let store = Store::open_read(&a.dataset)?;
    let Some(meta) = store.episodes().get(a.episode as usize).cloned() else {
        bail!("{}: no episode {} (the dataset has {})", a.dataset.display(), a.episode, store.episodes().len());
    };
    let (_, profile) = find_profile(assets.root(), &a.profile)?;
    let task = assets.task(&meta.scenario)?;
    let frames = store.read_episode(a.episode)?.frames;
    let controls: Vec<Controls> = frames.iter().map(|f| Controls::from_action(f64::from(f.action[0]), f64::from(f.action[1]))).collect();
    // Each control step's values arrive half a physics step before it starts.
    let t0 = a.countdown + 0.5 * task.scenario.rates.physics_dt_s();
    let events = from_controls(&profile, t0, task.scenario.rates.control_dt_s(), &controls);
    crate::dataset::store::write_atomic(&a.out, to_text(&events).as_bytes())
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    println!(
        "{}: {} events for {} control steps of episode {} ({}, seed {}, {}) as a {} would report them; drive it with --seed {} --countdown {}",
        a.out.display(),
        events.len(),
        controls.len(),
        a.episode,
        meta.scenario,
        meta.seed,
        meta.outcome,
        profile.name,
        meta.seed,
        a.countdown
    );
    Ok(())
}
