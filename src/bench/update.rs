//! SAC's gradient updates per second at the paper's sizes, against the
//! same update in PyTorch (`bench/sac_update_torch.py`) timed in the same
//! rounds, and the whole training loop (acting, environment, one update a
//! step) in environment steps per second.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::{BenchError, median};
use crate::env::DrivingEnv;
use crate::sim::Task;

/// What [`measure`] times.
#[derive(Debug, Clone)]
pub struct UpdateSettings {
    /// Updates timed per round (after 20 of warm-up).
    pub updates: usize,
    /// Rounds, each timing burn and then PyTorch.
    pub rounds: usize,
    /// Environment steps of the training loop's measurement (0 skips it).
    pub loop_steps: u64,
    /// The Python interpreter for the PyTorch comparison.
    pub python: String,
}

#[derive(Debug, Serialize)]
/// SAC's update rate, PyTorch's, and the training loop's.
pub struct UpdateBenchReport {
    /// The batch size.
    pub batch_size: usize,
    /// Hidden units per layer.
    pub hidden: usize,
    /// Observation length.
    pub obs_dim: usize,
    /// Rounds timed.
    pub rounds: usize,
    /// Updates per second (burn), median over the rounds.
    pub updates_per_s: f64,
    /// PyTorch's, median over the rounds.
    pub torch_updates_per_s: Option<f64>,
    /// burn over PyTorch: the median of the rounds' ratios.
    pub ratio_vs_torch: Option<f64>,
    /// Lowest and highest ratio of a round.
    pub ratio_range: Option<(f64, f64)>,
    /// What ran for the comparison, or why it did not.
    pub torch_note: String,
    /// The whole training loop, environment steps per second.
    pub training_loop_env_steps_per_s: Option<f64>,
}

/// Updates per second of `bench/sac_update_torch.py` on two threads, and
/// what ran (or why it did not).
fn torch_update_rate(python: &str, script: &std::path::Path, updates: usize) -> (Option<f64>, String) {
    match std::process::Command::new(python)
        .arg(script)
        .arg(updates.to_string())
        .arg("2")
        // PyTorch runs with glibc's defaults, as its users run it (una's own
        // malloc settings are in main.rs).
        .env_remove("GLIBC_TUNABLES")
        .output()
    {
        Ok(o) if o.status.success() => {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
            match v["updates_per_s"].as_f64() {
                Some(r) => (Some(r), "PyTorch, 2 threads".to_owned()),
                None => (None, "PyTorch comparison skipped: the script printed no updates_per_s".to_owned()),
            }
        }
        Ok(o) => (None, format!("PyTorch comparison skipped: {}", String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("failed"))),
        Err(e) => (None, format!("PyTorch comparison skipped: cannot run {python}: {e}")),
    }
}

/// Times the update in `s.rounds` rounds (burn, then PyTorch where it
/// runs), and the training loop on `task` (skipped without one, or when
/// `s.loop_steps` is 0), on `device`.
///
/// # Errors
/// When an update or the training run fails.
pub fn measure(task: Option<&Arc<Task>>, s: &UpdateSettings, device: &burn::tensor::Device) -> Result<UpdateBenchReport, BenchError> {
    use crate::train::{Agent, SacConfig};
    use rand::SeedableRng;
    let (obs_dim, act_dim) = (crate::env::OBS_DIM, 2);
    let cfg = SacConfig::default();
    let mut sac = Agent::new(obs_dim, act_dim, cfg.clone(), 1, device);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let batch = crate::train::Batch::uniform(&mut rng, cfg.batch_size, obs_dim, act_dim);
    for _ in 0..20 {
        sac.update(&batch, None)?;
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/sac_update_torch.py");
    let (mut ours, mut theirs, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let (mut note, mut torch_runs) = (String::new(), true);
    for _ in 0..s.rounds {
        let start = Instant::now();
        for _ in 0..s.updates {
            sac.update(&batch, None)?;
        }
        let rate = s.updates as f64 / start.elapsed().as_secs_f64();
        ours.push(rate);
        // PyTorch, the same update, in the same round (skipped for good
        // once it cannot run).
        if !torch_runs {
            continue;
        }
        let (torch, why) = torch_update_rate(&s.python, &script, s.updates);
        note = why;
        match torch {
            Some(t) => {
                theirs.push(t);
                ratios.push(rate / t);
            }
            None => torch_runs = false,
        }
    }
    let updates_per_s = median(ours);
    let torch = (!theirs.is_empty()).then(|| median(theirs));
    let ratio_range =
        (!ratios.is_empty()).then(|| (ratios.iter().copied().fold(f64::INFINITY, f64::min), ratios.iter().copied().fold(0.0, f64::max)));
    let ratio = (!ratios.is_empty()).then(|| median(ratios));

    // The whole loop: acting, environment, one update per step.
    let loop_rate = if let Some(task) = task.filter(|_| s.loop_steps > 0) {
        use crate::train::trainer::{RunParts, TrainConfig, Trainer, train};
        let learning_starts = 256usize;
        let mut tc = TrainConfig::new(&task.scenario.name, crate::train::Method::Sac, s.loop_steps + learning_starts as u64, 1);
        tc.eval_episodes = 1;
        tc.checkpoint_every = 0;
        tc.sac = SacConfig { learning_starts, ..SacConfig::default() };
        let mut t = Trainer::new(tc, DrivingEnv::new(Arc::clone(task)), "bench", None, device, RunParts::default())?;
        let mut t0 = None;
        train(&mut t, |step, _| {
            if step == learning_starts as u64 {
                t0 = Some(Instant::now());
            }
        })?;
        t0.map(|t0| s.loop_steps as f64 / t0.elapsed().as_secs_f64())
    } else {
        None
    };
    Ok(UpdateBenchReport {
        batch_size: cfg.batch_size,
        hidden: cfg.hidden,
        obs_dim,
        rounds: s.rounds,
        updates_per_s,
        torch_updates_per_s: torch,
        ratio_vs_torch: ratio,
        ratio_range,
        torch_note: note,
        training_loop_env_steps_per_s: loop_rate,
    })
}
