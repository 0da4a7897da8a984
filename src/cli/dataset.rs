//! `una dataset info|validate|stats DATASET` (or `--dataset DATASET`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use clap::{Args, Subcommand};
use serde::Serialize;

use super::args::{DatasetPathArgs, JsonArgs};
use crate::dataset::Store;
use crate::env::observation::OBS_FIELDS;

/// Arguments of `una dataset`.
#[derive(Debug, Clone, Args)]
pub struct DatasetArgs {
    #[command(subcommand)]
    what: DatasetCommand,
}

#[derive(Debug, Clone, Subcommand)]
enum DatasetCommand {
    /// Format, rates, features, scenarios, drivers and totals.
    Info(PathArgs),
    /// Check everything a reader relies on; non-zero exit naming the first bad file.
    Validate(PathArgs),
    /// Per driver and scenario: episodes, frames, success rate, speed, lateral-offset spread, intervention share.
    Stats(PathArgs),
}

#[derive(Debug, Clone, Args)]
struct PathArgs {
    #[command(flatten)]
    dataset: DatasetPathArgs,
    #[command(flatten)]
    json: JsonArgs,
}

impl PathArgs {
    /// The dataset folder, given either way.
    fn path(&self) -> anyhow::Result<&Path> {
        self.dataset.path()
    }
}

/// Runs `una dataset …`. Opening a dataset recovers episodes a crash interrupted.
pub fn run(a: &DatasetArgs) -> anyhow::Result<()> {
    match &a.what {
        DatasetCommand::Info(p) => info(p),
        DatasetCommand::Validate(p) => validate(p),
        DatasetCommand::Stats(p) => stats(p),
    }
}

fn open(p: &PathArgs) -> anyhow::Result<Store> {
    let path = p.path()?;
    let store = Store::open(path)?;
    report_recovery(&store, path);
    Ok(store)
}

/// [`open`] for a command that only reads the episodes (`info`, `stats`):
/// a dataset another process is recording into (`una drive`, say) is read
/// as it stands, its saved episodes without the one in progress, with a
/// note saying so (the recovery of a crash waits for an open that can
/// take the dataset).
fn open_to_read(p: &PathArgs) -> anyhow::Result<Store> {
    let path = p.path()?;
    match Store::open(path) {
        Ok(store) => {
            report_recovery(&store, path);
            Ok(store)
        }
        Err(crate::dataset::DatasetError::Locked(_)) => {
            eprintln!("note: {}: another process is recording into it; its saved episodes as they stand", path.display());
            Ok(Store::open_read(path)?)
        }
        Err(e) => Err(e.into()),
    }
}

fn report_recovery(store: &Store, path: &Path) {
    let r = store.recovery();
    if !r.recovered.is_empty() || r.discarded_journals > 0 || r.removed_files > 0 {
        tracing::warn!(
            "{}: recovered after a crash: {} episode(s) rebuilt from journals {:?}, {} empty journal(s) dropped, {} leftover file(s) removed",
            path.display(),
            r.recovered.len(),
            r.recovered,
            r.discarded_journals,
            r.removed_files
        );
    }
}

fn info(p: &PathArgs) -> anyhow::Result<()> {
    let store = open_to_read(p)?;
    let info = store.info();
    if p.json.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "info": info, "recovered": store.recovery().recovered }))?);
        return Ok(());
    }
    let mut s = String::new();
    let _ = writeln!(s, "dataset      {}", p.path()?.display());
    let _ = writeln!(
        s,
        "format       {} {} (LeRobot {}), created by {}",
        info.una.format, info.una.format_version, info.codebase_version, info.una.created_by
    );
    let _ = writeln!(s, "rates        {} fps (control), {} Hz physics", info.fps, info.una.physics_hz);
    let _ = writeln!(s, "episodes     {} ({} frames, {} chunk(s))", info.total_episodes, info.total_frames, info.total_chunks);
    let _ = writeln!(s, "drivers      {}", info.una.drivers.join(", "));
    for (name, e) in &info.una.scenarios {
        let _ = writeln!(s, "scenario     {name} (task {}, fingerprint {})", e.task_index, e.fingerprint);
    }
    let _ = writeln!(s, "observation  layout {}", info.una.observation_layout_hash);
    for (name, f) in &info.features {
        let _ = writeln!(s, "feature      {name:<18} {:<8} {:?}", f.dtype, f.shape);
    }
    print!("{s}");
    Ok(())
}

fn validate(p: &PathArgs) -> anyhow::Result<()> {
    let store = open(p)?;
    let report = store.validate()?;
    if p.json.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "ok": true, "report": report }))?);
    } else {
        println!(
            "ok: {} episodes ({} demonstrations, {} corrections), {} frames",
            report.episodes, report.demonstrations, report.corrections, report.frames
        );
    }
    Ok(())
}

#[derive(Debug, Default, Serialize)]
struct GroupStats {
    driver: String,
    scenario: String,
    episodes: u64,
    frames: u64,
    success_rate: f64,
    mean_speed_mps: f64,
    lateral_offset_std_m: f64,
    intervention_share: f64,
    #[serde(skip)]
    acc: [f64; 5],
}

fn stats(p: &PathArgs) -> anyhow::Result<()> {
    let store = open_to_read(p)?;
    let names = store.info().features.get("observation.state").and_then(|f| f.names.clone()).unwrap_or_default();
    let lateral = names.iter().position(|n| n == "lateral_offset");
    let lateral_scale = OBS_FIELDS.iter().find(|f| f.name == "lateral_offset").map_or(1.0, |f| f.scale());
    let mut groups: BTreeMap<(String, String), GroupStats> = BTreeMap::new();
    for e in store.episodes() {
        let d = store.read_episode(e.episode_index)?;
        let g = groups.entry((e.driver.clone(), e.scenario.clone())).or_insert_with(|| GroupStats {
            driver: e.driver.clone(),
            scenario: e.scenario.clone(),
            ..GroupStats::default()
        });
        g.episodes += 1;
        g.frames += d.frames.len() as u64;
        g.success_rate += f64::from(u8::from(e.success));
        for f in &d.frames {
            g.acc[0] += f.vehicle[3].hypot(f.vehicle[4]);
            if let Some(i) = lateral {
                let off = f64::from(f.observation[i]) * lateral_scale;
                g.acc[1] += off;
                g.acc[2] += off * off;
            }
            g.acc[3] += f64::from(u8::from(f.intervention));
        }
    }
    let rows: Vec<GroupStats> = groups
        .into_values()
        .map(|mut g| {
            let n = g.frames.max(1) as f64;
            g.success_rate /= g.episodes.max(1) as f64;
            g.mean_speed_mps = g.acc[0] / n;
            g.lateral_offset_std_m = if lateral.is_some() { (g.acc[2] / n - (g.acc[1] / n).powi(2)).max(0.0).sqrt() } else { f64::NAN };
            g.intervention_share = g.acc[3] / n;
            g
        })
        .collect();
    if p.json.json {
        println!("{}", serde_json::to_string(&rows)?);
        return Ok(());
    }
    println!(
        "{:<11} {:<12} {:>8} {:>8} {:>8} {:>10} {:>12} {:>13}",
        "driver", "scenario", "episodes", "frames", "success", "speed", "lateral std", "intervention"
    );
    for g in &rows {
        println!(
            "{:<11} {:<12} {:>8} {:>8} {:>7.0}% {:>6.2}m/s {:>11.3}m {:>12.0}%",
            g.driver,
            g.scenario,
            g.episodes,
            g.frames,
            100.0 * g.success_rate,
            g.mean_speed_mps,
            g.lateral_offset_std_m,
            100.0 * g.intervention_share
        );
    }
    Ok(())
}
