//! `una record`: record demonstrations into a dataset.

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::Args;
use serde::Serialize;

use super::args::{DriverArgs, JsonArgs, OutArgs, ScenarioArgs, SeedArgs};
use crate::config::Assets;
use crate::dataset::{DatasetError, Recorder, RecorderEvent, store::write_atomic};
use crate::drivers::{Persona, ScriptedDriver};
use crate::env::DrivingEnv;
use crate::session::{dataset_spec, record_demonstration_until};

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

/// Recording stopped by Ctrl-C or SIGTERM, after every episode begun was
/// saved (the one in progress as `interrupted`).
#[derive(Debug, thiserror::Error)]
#[error(
    "interrupted: {saved} episodes saved into {}{}; the dataset is whole, and recording into it again adds after them",
    dataset.display(),
    cut.map(|i| format!(" (episode {i} cut off and saved as interrupted)")).unwrap_or_default()
)]
pub struct RecordingInterrupted {
    /// Episodes this invocation saved.
    pub saved: usize,
    /// The episode the signal cut off, if one was in progress.
    pub cut: Option<u64>,
    /// The dataset folder.
    pub dataset: PathBuf,
}

/// Episodes the simulation may run ahead of the writer: enough to keep
/// both busy, few enough that the frames waiting stay a few megabytes.
const RECORD_AHEAD: usize = 4;

/// Runs `una record`.
pub fn run(assets: &Assets, a: &RecordArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.headless, "interactive recording at a wheel is `una drive`; pass --headless to record the scripted drivers");
    anyhow::ensure!(a.episodes > 0, "--episodes must be at least 1");
    if let Some(s) = a.speed {
        anyhow::ensure!(
            s.is_finite() && (0.01..=1000.0).contains(&s),
            "--speed {} must be in 0.01 … 1000 (simulated seconds per second)",
            crate::sim::world::show_number(s)
        );
    }
    let tasks = a.scenarios.names().iter().map(|s| assets.task(s)).collect::<Result<Vec<_>, _>>()?;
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
    let report = |events: Vec<RecorderEvent>, saved: &mut Vec<SavedLine>| -> Result<(), DatasetError> {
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
                                "saved episode {:>5}  {:<11} {:<12} seed {:<6} {:<11} {} frames",
                                line.episode_index, line.driver, line.scenario, line.seed, line.outcome, line.frames
                            );
                            let _ = std::io::stdout().flush();
                        });
                    }
                    saved.push(line);
                }
                RecorderEvent::Error(err) => return Err(err),
                RecorderEvent::Removed(_) | RecorderEvent::Discarded(_) => {}
            }
        }
        Ok(())
    };
    // Ctrl-C or SIGTERM: the episode in progress ends as `interrupted` and
    // everything begun is saved; a second signal ends the process at once
    // (the journal then recovers the episode in progress at the next open).
    let stop = Arc::new(AtomicBool::new(false));
    let armed = super::interrupt::Interrupt::arm_on(Arc::clone(&stop))?;
    let mut cut = None;
    // A write that fails (a full disk, say) stops the recording; the error
    // says what is safe.
    let stopped = |e: DatasetError, r: &Recorder| anyhow::anyhow!("{e}; {}", r.stopped_note());
    'record: for task in &tasks {
        let mut env = DrivingEnv::new(Arc::clone(task));
        let rates = task.scenario.rates;
        for persona in &personas {
            let mut driver =
                ScriptedDriver::new(persona.clone(), rates.control_dt_s(), task.vehicle.wheelbase_m(), task.vehicle.max_wheel_angle_rad());
            for k in 0..a.episodes {
                if stop.load(Ordering::SeqCst) {
                    break 'record;
                }
                let seed = a.seed.seed.wrapping_add(u64::from(k));
                bar.set_message(format!("{} · {}", task.scenario.name, persona.name));
                let index = recorder.next_index();
                let episode = record_demonstration_until(&mut env, &mut driver, &persona.name, &mut recorder, seed, a.speed, &stop);
                if episode.map_err(|e| stopped(e, &recorder))?.is_none() {
                    cut = Some(index);
                    break 'record;
                }
                // The simulator outruns the disk: a bounded queue, not every frame in memory.
                recorder.keep_up(RECORD_AHEAD).map_err(|e| stopped(e, &recorder))?;
                bar.inc(1);
                let events = recorder.poll_events();
                report(events, &mut saved).map_err(|e| stopped(e, &recorder))?;
            }
        }
    }
    let note = recorder.stopped_note();
    let events = recorder.finish().map_err(|e| anyhow::anyhow!("{e}; {note}"))?;
    drop(armed);
    report(events, &mut saved).map_err(|e| anyhow::anyhow!("{e}; {note}"))?;
    bar.finish_and_clear();
    let interrupted = stop.load(Ordering::SeqCst);
    if a.json.json {
        let doc = serde_json::json!({ "dataset": out, "config": config, "saved": saved, "interrupted": interrupted });
        println!("{}", serde_json::to_string(&doc)?);
    } else if !interrupted {
        println!("recorded {} episodes into {}", saved.len(), out.display());
    }
    if interrupted {
        return Err(RecordingInterrupted { saved: saved.len(), cut, dataset: out }.into());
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
