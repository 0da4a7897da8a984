//! Input-to-simulator latency of the live driving loop — from a wheel
//! event arriving to the physics step that applies it — at real time, idle
//! and with a SAC training loop (the paper's sizes) running in another
//! thread of the same process, as in `una codrive`. Events arrive at random
//! moments through a channel device and go through the G29 profile's
//! mapping like a wheel's. The goal is under one physics step (10 ms).

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::BenchError;
use crate::config::Assets;
use crate::env::DrivingEnv;
use crate::input::channel::ChannelDevice;
use crate::input::profile::find_profile;
use crate::input::{DeviceInput, InputSource, RawEvent};
use crate::session::live::{LiveConfig, LiveSession};
use crate::train::Method;
use crate::train::trainer::{RunParts, TrainConfig, TrainError, Trainer};

#[derive(Debug, Serialize)]
/// One condition's latencies.
pub struct Row {
    /// Idle, or with training beside the loop.
    pub condition: String,
    /// Wheel events measured.
    pub events: usize,
    /// Median event-to-physics wait, ms.
    pub p50_ms: f64,
    /// Its 99th percentile.
    pub p99_ms: f64,
    /// The longest.
    pub max_ms: f64,
    /// One physics step, ms (the goal for the 99th percentile).
    pub physics_step_ms: f64,
    /// `p99_ms` over it.
    pub p99_over_physics_step: f64,
    /// Training steps done meanwhile.
    pub training_steps_meanwhile: u64,
    /// The live loop's worst lag behind real time, ms.
    pub worst_control_lag_ms: f64,
}

/// The `p` quantile of sorted values (NaN when there are none).
fn pct(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i.min(v.len() - 1)]
}

/// Drives the live loop for `seconds` with wheel events at random moments,
/// recording into `dir` (`idle/` or `loaded/`), with a SAC run training in
/// another thread when `load`.
///
/// # Errors
/// When the task, the profile, the session or the training fails.
pub fn measure(assets: &Assets, dir: &Path, seconds: f64, load: bool) -> Result<Row, BenchError> {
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
        std::thread::spawn(move || -> Result<(), TrainError> {
            // As `una codrive`'s trainer (UNA_TRAINER_SCHED).
            let _ = crate::train::run_in_background();
            let cfg = TrainConfig::new("t1-straight", Method::Sac, u64::MAX / 2, 1);
            let env = DrivingEnv::new(Arc::clone(&task));
            let device = crate::train::device::training_device();
            let fp = crate::train::driving_fingerprint(&task);
            let mut t = Trainer::new(cfg, env, &fp, None, &device, RunParts::default())?;
            t.agent_mut().set_update_threads(crate::train::background_update_threads());
            while !stop.load(Ordering::SeqCst) {
                t.step()?;
                if let Ok(mut n) = trained.lock() {
                    *n = t.steps_done();
                }
            }
            Ok(())
        })
    });
    let session = LiveSession::start(cfg, input)?;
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
    let summary = session.stop()?;
    if let Some(h) = trainer {
        h.join().map_err(|_| BenchError::Trainer("panicked".into()))??;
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
