//! `una record`: record demonstrations into a dataset.

use std::io::Write as _;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use serde::Serialize;

use super::args::{DriverArgs, JsonArgs, OutArgs, ScenarioArgs, SeedArgs};
use crate::config::Assets;
use crate::dataset::{Recorder, RecorderEvent, store::write_atomic};
use crate::drivers::{Persona, ScriptedDriver};
use crate::env::DrivingEnv;
use crate::session::{dataset_spec, record_demonstration};

/// Arguments of `una record`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Record with the scripted drivers, without a window (the interactive
    /// recorder at a wheel is `una drive`).
    #[arg(long)]
    headless: bool,
    #[command(flatten)]
    drivers: DriverArgs,
    #[command(flatten)]
    scenarios: ScenarioArgs,
    /// Episodes per scenario and driver.
    #[arg(long, default_value_t = 5)]
    episodes: u32,
    #[command(flatten)]
    seed: SeedArgs,
    /// Pace the recording at this many simulated seconds per wall-clock
    /// second (1 = real time, as at a wheel) [default: as fast as possible].
    #[arg(long, value_name = "FACTOR")]
    speed: Option<f64>,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    json: JsonArgs,
}

#[derive(Debug, Serialize)]
struct RecordingConfig<'a> {
    command: &'static str,
    version: &'static str,
    seed: u64,
    episodes_per_pair: u32,
    first_episode: u64,
    scenarios: Vec<&'a crate::sim::Scenario>,
    drivers: &'a [Persona],
}

#[derive(Debug, Serialize)]
struct SavedLine {
    episode_index: u64,
    driver: String,
    scenario: String,
    seed: u64,
    outcome: String,
    frames: u64,
}

/// Episodes the simulation may run ahead of the writer: enough to keep
/// both busy, few enough that the frames waiting stay a few megabytes.
const RECORD_AHEAD: usize = 4;

/// Runs `una record`.
pub fn run(assets: &Assets, a: &RecordArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.headless, "interactive recording at a wheel is `una drive`; pass --headless to record the scripted drivers");
    anyhow::ensure!(a.episodes > 0, "--episodes must be at least 1");
    if let Some(s) = a.speed {
        anyhow::ensure!(s.is_finite() && s > 0.0, "--speed must be a positive number");
    }
    let tasks = a.scenarios.scenarios.iter().map(|s| assets.task(s)).collect::<Result<Vec<_>, _>>()?;
    let personas = a.drivers.names().iter().map(|d| assets.persona(d)).collect::<Result<Vec<_>, _>>()?;
    let spec = dataset_spec(&tasks).map_err(anyhow::Error::msg)?;
    let out = a.out.dir("demos");
    let mut recorder = Recorder::open(&out, &spec)?;
    let config = RecordingConfig {
        command: "record",
        version: env!("CARGO_PKG_VERSION"),
        seed: a.seed.seed,
        episodes_per_pair: a.episodes,
        first_episode: recorder.next_index(),
        scenarios: tasks.iter().map(|t| &t.scenario).collect(),
        drivers: &personas,
    };
    append_recording_log(&out, &config)?;

    let total = tasks.len() as u64 * personas.len() as u64 * u64::from(a.episodes);
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} episodes  {per_sec}  eta {eta}  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut saved = Vec::new();
    let report = |events: Vec<RecorderEvent>, saved: &mut Vec<SavedLine>| -> anyhow::Result<()> {
        for e in events {
            match e {
                RecorderEvent::Saved(m) => {
                    let line = SavedLine {
                        episode_index: m.episode_index,
                        driver: m.driver,
                        scenario: m.scenario,
                        seed: m.seed,
                        outcome: m.outcome,
                        frames: m.length,
                    };
                    if !a.json.json {
                        bar.suspend(|| {
                            println!(
                                "saved episode {:>5}  {:<11} {:<12} seed {:<6} {:<10} {} frames",
                                line.episode_index, line.driver, line.scenario, line.seed, line.outcome, line.frames
                            );
                            let _ = std::io::stdout().flush();
                        });
                    }
                    saved.push(line);
                }
                RecorderEvent::Error(err) => return Err(err.into()),
                RecorderEvent::Removed(_) | RecorderEvent::Discarded(_) => {}
            }
        }
        Ok(())
    };
    for task in &tasks {
        let mut env = DrivingEnv::new(Arc::clone(task));
        let rates = task.scenario.rates;
        for persona in &personas {
            let mut driver =
                ScriptedDriver::new(persona.clone(), rates.control_dt_s(), task.vehicle.wheelbase_m(), task.vehicle.max_wheel_angle_rad());
            for k in 0..a.episodes {
                let seed = a.seed.seed.wrapping_add(u64::from(k));
                bar.set_message(format!("{} · {}", task.scenario.name, persona.name));
                record_demonstration(&mut env, &mut driver, &persona.name, &mut recorder, seed, a.speed)?;
                // The simulator outruns the disk: a bounded queue, not every frame in memory.
                recorder.keep_up(RECORD_AHEAD)?;
                bar.inc(1);
                let events = recorder.poll_events();
                report(events, &mut saved)?;
            }
        }
    }
    let events = recorder.finish()?;
    report(events, &mut saved)?;
    bar.finish_and_clear();
    if a.json.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "dataset": out, "config": config, "saved": saved }))?);
    } else {
        println!("recorded {} episodes into {}", saved.len(), out.display());
    }
    Ok(())
}

/// Appends this invocation's config to `meta/recordings.jsonl` (atomically).
fn append_recording_log(out: &std::path::Path, config: &RecordingConfig<'_>) -> anyhow::Result<()> {
    let path = out.join("meta/recordings.jsonl");
    let mut text = match std::fs::read(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e).with_context(|| format!("{}: cannot read", path.display())),
    };
    text.extend_from_slice(&serde_json::to_vec(config)?);
    text.push(b'\n');
    write_atomic(&path, &text)?;
    Ok(())
}
