//! `una bench input`: input-to-simulator latency of the live driving loop —
//! from a wheel event arriving to the physics step that applies it — at real
//! time, idle and with a SAC training loop (the paper's sizes) running in
//! another thread of the same process, as in `una codrive`. Events arrive at
//! random moments through a channel device and go through the G29 profile's
//! mapping like a wheel's. The goal is under one physics step (10 ms).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::args::JsonArgs;
use crate::config::Assets;
use crate::env::DrivingEnv;
use crate::input::channel::ChannelDevice;
use crate::input::profile::find_profile;
use crate::input::{DeviceInput, InputSource, RawEvent};
use crate::session::live::{LiveConfig, LiveSession};
use crate::train::Method;
use crate::train::trainer::{RunParts, TrainConfig, Trainer};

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

#[derive(Debug, Serialize)]
struct Row {
    condition: String,
    events: usize,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    physics_step_ms: f64,
    p99_over_physics_step: f64,
    training_steps_meanwhile: u64,
    worst_control_lag_ms: f64,
}

fn pct(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i.min(v.len() - 1)]
}

fn measure(assets: &Assets, dir: &std::path::Path, seconds: f64, load: bool) -> anyhow::Result<Row> {
    let task = assets.task("t1-straight")?;
    let (_, profile) = find_profile(assets.root(), "g29")?;
    let (device, tx, lat) = ChannelDevice::new();
    let input = Box::new(move || Ok(Box::new(DeviceInput::new(device, profile)) as Box<dyn InputSource>));
    let cfg = LiveConfig {
        task: Arc::clone(&task),
        driver: "bench".into(),
        episodes: 1000,
        seed: 1,
        countdown_s: 0.0,
        outcome_s: 0.0,
        speed: 1.0,
        dataset: dir.join(if load { "loaded" } else { "idle" }),
        autostart: true,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let trained = Arc::new(Mutex::new(0u64));
    let trainer = load.then(|| {
        let (stop, trained, task) = (Arc::clone(&stop), Arc::clone(&trained), Arc::clone(&task));
        std::thread::spawn(move || -> Result<(), String> {
            // As `una codrive`'s trainer (UNA_TRAINER_SCHED).
            let _ = crate::train::run_in_background();
            let cfg = TrainConfig::new("t1-straight", Method::Sac, u64::MAX / 2, 1);
            let env = DrivingEnv::new(Arc::clone(&task));
            let device = crate::train::device::training_device();
            let fp = crate::train::driving_fingerprint(&task);
            let mut t = Trainer::new(cfg, env, &fp, None, &device, RunParts::default()).map_err(|e| e.to_string())?;
            t.agent_mut().set_update_threads(crate::train::background_update_threads());
            while !stop.load(Ordering::SeqCst) {
                t.step().map_err(|e| e.to_string())?;
                if let Ok(mut n) = trained.lock() {
                    *n = t.steps_done();
                }
            }
            Ok(())
        })
    });
    let session = LiveSession::start(cfg, input).map_err(anyhow::Error::msg)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let t0 = Instant::now();
    // Skip the first half second (the loop starting up).
    std::thread::sleep(Duration::from_millis(500));
    if let Ok(mut l) = lat.lock() {
        l.clear();
    }
    let t_measure = Instant::now();
    while t_measure.elapsed().as_secs_f64() < seconds {
        let raw = rng.random_range(20_000.0..45_000.0f64).round();
        let _ = tx.send((Instant::now(), RawEvent::Axis { code: 0, value: raw }));
        std::thread::sleep(Duration::from_micros(rng.random_range(1_000..15_000)));
    }
    let mut waits: Vec<f64> = lat.lock().map(|l| l.iter().map(|s| s * 1e3).collect()).unwrap_or_default();
    stop.store(true, Ordering::SeqCst);
    let summary = session.stop().map_err(anyhow::Error::msg)?;
    if let Some(h) = trainer {
        h.join().map_err(|_| anyhow::anyhow!("the training thread panicked"))?.map_err(anyhow::Error::msg)?;
    }
    let _ = t0;
    waits.sort_by(f64::total_cmp);
    let step_ms = task.scenario.rates.physics_dt_s() * 1e3;
    let p99 = pct(&waits, 0.99);
    Ok(Row {
        condition: if load { "sac training in another thread".into() } else { "idle".into() },
        events: waits.len(),
        p50_ms: pct(&waits, 0.5),
        p99_ms: p99,
        max_ms: waits.last().copied().unwrap_or(f64::NAN),
        physics_step_ms: step_ms,
        p99_over_physics_step: p99 / step_ms,
        training_steps_meanwhile: trained.lock().map(|n| *n).unwrap_or(0),
        worst_control_lag_ms: summary.max_lag_s * 1e3,
    })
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
