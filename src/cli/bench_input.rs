//! `una bench input`: the live loop's wheel-to-physics latency, idle and
//! with training in another thread ([`crate::bench::input`]); the goal is
//! under one physics step (10 ms).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::args::JsonArgs;
use crate::bench::input::measure;
use crate::config::Assets;

/// Arguments of `una bench input`.
#[derive(Debug, Clone, Args)]
pub struct InputBenchArgs {
    /// Seconds measured per condition.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Scratch folder for the datasets written [default: runs/bench-input].
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    json: JsonArgs,
}

/// Runs `una bench input`.
pub fn run(assets: &Assets, a: &InputBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.seconds.is_finite() && a.seconds > 0.0, "--seconds must be positive");
    let dir = a.out.clone().unwrap_or_else(|| PathBuf::from("runs/bench-input"));
    // Cleared whole before each run: only ever a folder of this benchmark's.
    super::args::check_results_folder(&dir, "this benchmark's scratch data", |n| matches!(n, "idle" | "loaded"))?;
    if dir.exists() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    let rows = vec![measure(assets, &dir, a.seconds, false)?, measure(assets, &dir, a.seconds, true)?];
    if a.json.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "{:<34} {:>7} {:>8} {:>8} {:>8} {:>10} {:>12} {:>10}",
            "condition", "events", "p50 ms", "p99 ms", "max ms", "p99/step", "train steps", "lag ms"
        );
        for r in &rows {
            println!(
                "{:<34} {:>7} {:>8.2} {:>8.2} {:>8.2} {:>10.2} {:>12} {:>10.2}",
                r.condition,
                r.events,
                r.p50_ms,
                r.p99_ms,
                r.max_ms,
                r.p99_over_physics_step,
                r.training_steps_meanwhile,
                r.worst_control_lag_ms
            );
        }
        println!("goal: p99 under one physics step ({} ms)", rows[0].physics_step_ms);
    }
    Ok(())
}
