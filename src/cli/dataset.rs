//! `una dataset info|validate|stats|repair DATASET` (or `--dataset DATASET`).
//!
//! `info` and `stats` only read: they never change a dataset (a read-only
//! file system included) and say what a crash left to recover. `validate`
//! and `repair` recover as a recording does.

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
    /// Rebuild meta/episodes.jsonl from the episode files, when it was lost, emptied or cut short.
    Repair(PathArgs),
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

/// Runs `una dataset …`.
pub fn run(a: &DatasetArgs) -> anyhow::Result<()> {
    match &a.what {
        DatasetCommand::Info(p) => info(p),
        DatasetCommand::Validate(p) => validate(p),
        DatasetCommand::Stats(p) => stats(p),
        DatasetCommand::Repair(p) => repair(p),
    }
}

/// Whether another process holds the dataset's lock, found without
/// writing anything (the lock file is opened to read; none: nobody).
fn held_by_another(root: &Path) -> bool {
    std::fs::File::open(root.join(".lock")).is_ok_and(|f| matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock)))
}

/// Whether the dataset's folder cannot be written (a read-only file
/// system), so that a writer's open cannot take its lock.
fn read_only(root: &Path) -> bool {
    let lock = std::fs::File::options().write(true).create(true).truncate(false).open(root.join(".lock"));
    lock.is_err_and(|e| matches!(e.kind(), std::io::ErrorKind::ReadOnlyFilesystem | std::io::ErrorKind::PermissionDenied))
}

/// Opens the dataset for a command that only reads it (`info`, `stats`),
/// changing nothing: its committed episodes as they stand, with a note
/// when another process is recording into it or a crash left something to
/// recover.
fn open_to_read(p: &PathArgs) -> anyhow::Result<Store> {
    let path = p.path()?;
    let store = Store::open_read(path)?;
    if held_by_another(path) {
        eprintln!("note: {}: another process is recording into it; its saved episodes as they stand", path.display());
    } else if let Some(note) = store.leftovers().note(path) {
        eprintln!("note: {note}");
    }
    Ok(store)
}

fn report_recovery(store: &Store, path: &Path) {
    let r = store.recovery();
    if !r.recovered.is_empty() || r.discarded_journals > 0 || r.removed_files > 0 {
        tracing::warn!(
            "{}: recovered after a crash: {} episode(s) rebuilt from journals {:?}, {} empty journal(s) dropped, {} file(s) of unfinished writes removed",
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
    let path = p.path()?;
    // Only a dataset's folder is probed (the probe makes its `.lock`).
    let (_store, report) = if path.join("meta/info.json").is_file() && read_only(path) {
        // Nothing can be recovered: check what is committed, and say what waits.
        let store = Store::open_read(path)?;
        let left = store.leftovers();
        let report = store.validate_committed()?;
        if !left.is_empty() {
            eprintln!(
                "note: {}: read-only: not recovered: {} journal(s) of interrupted episodes, {} file(s) of unfinished writes, {} episode file(s) not in the index",
                path.display(),
                left.journals,
                left.temporary.len() + left.unfinished.len(),
                left.unindexed.len()
            );
        }
        (store, report)
    } else {
        let store = Store::open(path)?;
        report_recovery(&store, path);
        let report = store.validate()?;
        (store, report)
    };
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

fn repair(p: &PathArgs) -> anyhow::Result<()> {
    let path = p.path()?;
    let (store, r) = Store::repair(path)?;
    report_recovery(&store, path);
    if p.json.json {
        let json = serde_json::json!({
            "episodes": r.episodes, "from_log": r.from_log, "from_files": r.from_files, "old_lines": r.old_lines,
            "recovered": store.recovery().recovered,
        });
        println!("{}", serde_json::to_string(&json)?);
    } else {
        println!(
            "repaired {}: {} episodes indexed ({} from the old log, {} from the files' own records); the old log held {}",
            path.display(),
            r.episodes,
            r.from_log,
            r.from_files,
            r.old_lines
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
