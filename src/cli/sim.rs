//! `una sim`: drive scenarios with scripted drivers.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use serde::Serialize;

use super::args::{DriverArgs, JsonArgs, OutArgs, ScenarioArgs, SeedArgs};
use crate::config::Assets;
use crate::drivers::{EpisodeSummary, Persona, ScriptedDriver, run_episode};
use crate::env::{DrivingEnv, RewardTerms};
use crate::sim::Scenario;

/// Arguments of `una sim`.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    #[command(flatten)]
    scenarios: ScenarioArgs,
    #[command(flatten)]
    drivers: DriverArgs,
    /// Episodes per scenario and driver.
    #[arg(long, default_value_t = 5)]
    episodes: u32,
    #[command(flatten)]
    seed: SeedArgs,
    /// Also write every step (pose, speed, action, reward terms) to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    trace: Option<PathBuf>,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    json: JsonArgs,
}

#[derive(Debug, Serialize)]
struct EpisodeRow {
    scenario: String,
    driver: String,
    episode: u32,
    #[serde(flatten)]
    summary: EpisodeSummary,
}

#[derive(Debug, Serialize)]
struct SummaryRow {
    scenario: String,
    driver: String,
    episodes: u32,
    success_rate: f64,
    mean_return: f64,
    mean_speed_mps: f64,
    lateral_offset_std_m: f64,
}

#[derive(Debug, Serialize)]
struct SimConfig<'a> {
    command: &'static str,
    version: &'static str,
    seed: u64,
    episodes: u32,
    scenarios: Vec<&'a Scenario>,
    drivers: &'a [Persona],
}

#[derive(Debug, Serialize)]
struct SimReport<'a> {
    config: SimConfig<'a>,
    out_dir: &'a Path,
    episodes: &'a [EpisodeRow],
    summary: &'a [SummaryRow],
}

const TRACE_HEADER: &str =
    "scenario,driver,episode,seed,step,time_s,x_m,y_m,yaw_rad,speed_mps,lateral_offset_m,heading_error_rad,steer,longitudinal,reward";

/// Runs `una sim`.
pub fn run(assets: &Assets, a: &SimArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.episodes > 0, "--episodes must be at least 1");
    let tasks = a.scenarios.names().iter().map(|s| assets.task(s)).collect::<Result<Vec<_>, _>>()?;
    let personas = a.drivers.names().iter().map(|d| assets.persona(d)).collect::<Result<Vec<_>, _>>()?;
    let out_dir = a.out.dir("sim");
    super::args::check_results_folder(&out_dir, "a simulation's results", |n| {
        matches!(n, "config.json" | "episodes.csv" | "summary.json")
    })?;
    let _held = super::args::hold_results_folder(&out_dir, "sim")?;
    let config = SimConfig {
        command: "sim",
        version: env!("CARGO_PKG_VERSION"),
        seed: a.seed.seed,
        episodes: a.episodes,
        scenarios: tasks.iter().map(|t| &t.scenario).collect(),
        drivers: &personas,
    };
    write_file(&out_dir.join("config.json"), &serde_json::to_string_pretty(&config)?)?;

    // The episodes, each one's trace lines (when asked for) written to `trace`.
    let simulate = |mut trace: Option<&mut dyn std::io::Write>| -> std::io::Result<(Vec<EpisodeRow>, Vec<SummaryRow>)> {
        let mut rows = Vec::new();
        let mut summary = Vec::new();
        for task in &tasks {
            let mut env = DrivingEnv::new(std::sync::Arc::clone(task));
            let rates = task.scenario.rates;
            for persona in &personas {
                let mut driver = ScriptedDriver::new(
                    persona.clone(),
                    rates.control_dt_s(),
                    task.vehicle.wheelbase_m(),
                    task.vehicle.max_wheel_angle_rad(),
                );
                let first = rows.len();
                for k in 0..a.episodes {
                    let seed = a.seed.seed.wrapping_add(u64::from(k));
                    let mut lines = String::new();
                    let s = run_episode(&mut env, &mut driver, seed, |action, step| {
                        if trace.is_some() {
                            trace_line(&mut lines, &task.scenario.name, &persona.name, k, seed, action, step);
                        }
                    });
                    if let Some(w) = trace.as_mut() {
                        w.write_all(lines.as_bytes())?;
                    }
                    rows.push(EpisodeRow { scenario: task.scenario.name.clone(), driver: persona.name.clone(), episode: k, summary: s });
                }
                let mine = &rows[first..];
                let n = f64::from(a.episodes);
                let mean = |f: fn(&EpisodeSummary) -> f64| mine.iter().map(|r| f(&r.summary)).sum::<f64>() / n;
                summary.push(SummaryRow {
                    scenario: task.scenario.name.clone(),
                    driver: persona.name.clone(),
                    episodes: a.episodes,
                    success_rate: mean(|s| if s.outcome == crate::env::Outcome::Success { 1.0 } else { 0.0 }),
                    mean_return: mean(|s| s.episode_return),
                    mean_speed_mps: mean(|s| s.mean_speed_mps),
                    lateral_offset_std_m: mean(|s| s.lateral_offset_std_m),
                });
            }
        }
        Ok((rows, summary))
    };
    let (rows, summary) = match &a.trace {
        // Written aside and renamed: whole or not at all.
        Some(path) => {
            let mut done = None;
            crate::dataset::store::write_atomic_with(path, |w| {
                let mut header = TRACE_HEADER.to_owned();
                for n in RewardTerms::NAMES {
                    let _ = write!(header, ",r_{n}");
                }
                writeln!(w, "{header},outcome")?;
                done = Some(simulate(Some(w))?);
                Ok(())
            })
            .with_context(|| format!("{}: cannot write the trace", path.display()))?;
            done.unwrap_or_default()
        }
        None => simulate(None).context("simulating")?,
    };
    write_file(&out_dir.join("episodes.csv"), &episodes_csv(&rows))?;
    let report = SimReport { config, out_dir: &out_dir, episodes: &rows, summary: &summary };
    write_file(&out_dir.join("summary.json"), &serde_json::to_string_pretty(&report)?)?;

    if a.json.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", table(&rows, &summary, &out_dir));
    }
    Ok(())
}

/// One trace line (a control step) and its newline, appended to `lines`.
fn trace_line(
    lines: &mut String,
    scenario: &str,
    driver: &str,
    episode: u32,
    seed: u64,
    action: &[f32],
    step: &crate::env::Step<crate::env::DrivingInfo>,
) {
    let i = &step.info;
    let _ = write!(
        lines,
        "{scenario},{driver},{episode},{seed},{},{:.2},{:.4},{:.4},{:.5},{:.4},{:.4},{:.5},{:.5},{:.5},{:.6}",
        i.step, i.time_s, i.x_m, i.y_m, i.yaw_rad, i.speed_mps, i.lateral_offset_m, i.heading_error_rad, action[0], action[1], step.reward
    );
    for v in i.terms.values() {
        let _ = write!(lines, ",{v:.6}");
    }
    let _ = writeln!(lines, ",{}", i.outcome.map_or("", |o| o.as_str()));
}

/// Writes a result file whole or not at all.
fn write_file(path: &Path, text: &str) -> anyhow::Result<()> {
    crate::dataset::store::write_atomic(path, text.as_bytes()).with_context(|| format!("{}: cannot write", path.display()))
}

fn episodes_csv(rows: &[EpisodeRow]) -> String {
    let mut s = String::from(
        "scenario,driver,episode,seed,outcome,steps,return,distance_m,mean_speed_mps,speed_std_mps,mean_lateral_offset_m,lateral_offset_std_m\n",
    );
    for r in rows {
        let e = &r.summary;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.4},{:.3},{:.4},{:.4},{:.4},{:.4}",
            r.scenario,
            r.driver,
            r.episode,
            e.seed,
            e.outcome,
            e.steps,
            e.episode_return,
            e.distance_m,
            e.mean_speed_mps,
            e.speed_std_mps,
            e.mean_lateral_offset_m,
            e.lateral_offset_std_m
        );
    }
    s
}

fn table(rows: &[EpisodeRow], summary: &[SummaryRow], out_dir: &Path) -> String {
    let mut s = format!(
        "{:<12} {:<11} {:>3} {:>6} {:<10} {:>5} {:>8} {:>9} {:>9}\n",
        "scenario", "driver", "ep", "seed", "outcome", "steps", "return", "distance", "speed"
    );
    for r in rows {
        let e = &r.summary;
        let _ = writeln!(
            s,
            "{:<12} {:<11} {:>3} {:>6} {:<10} {:>5} {:>8.1} {:>8.1}m {:>6.2}m/s",
            r.scenario,
            r.driver,
            r.episode,
            e.seed,
            e.outcome.as_str(),
            e.steps,
            e.episode_return,
            e.distance_m,
            e.mean_speed_mps
        );
    }
    let _ = writeln!(s, "\n{:<12} {:<11} {:>8} {:>8} {:>10} {:>12}", "scenario", "driver", "success", "return", "speed", "lateral std");
    for r in summary {
        let _ = writeln!(
            s,
            "{:<12} {:<11} {:>7.0}% {:>8.1} {:>6.2}m/s {:>10.3}m",
            r.scenario,
            r.driver,
            100.0 * r.success_rate,
            r.mean_return,
            r.mean_speed_mps,
            r.lateral_offset_std_m
        );
    }
    let _ = writeln!(s, "\nwritten: {}/{{config.json,episodes.csv,summary.json}}", out_dir.display());
    s
}
