//! `una train`: train an agent.

use std::path::Path;

use clap::Args;

use super::args::{DeviceArgs, JsonArgs, OutArgs, ScenarioArgs, SeedArgs};
use crate::config::Assets;
use crate::env::{DrivingEnv, Env, Pendulum, observation_layout_hash};
use crate::train::SacConfig;
use crate::train::trainer::{EpisodeInfo, EvalRecord, TrainConfig, Trainer, train};

/// Arguments of `una train`.
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// The environment: `driving` (the scenario of --scenario) or `pendulum`
    /// (Gymnasium's Pendulum-v1, the known-answer check).
    #[arg(long, default_value = "driving", value_parser = ["driving", "pendulum"])]
    env: String,
    /// The method.
    #[arg(long, default_value = "sac", value_parser = ["sac"])]
    method: String,
    #[command(flatten)]
    scenarios: ScenarioArgs,
    /// Environment steps.
    #[arg(long, default_value_t = 50_000)]
    steps: u64,
    #[command(flatten)]
    seed: SeedArgs,
    /// Evaluate the deterministic policy every this many steps (0: at the end only).
    #[arg(long, default_value_t = 5_000)]
    eval_every: u64,
    /// Evaluation episodes (fixed seeds).
    #[arg(long, default_value_t = 10)]
    eval_episodes: u32,
    /// Write a checkpoint every this many steps (and always at the end).
    #[arg(long, default_value_t = 5_000)]
    checkpoint_every: u64,
    /// Continue the run in --out from its last checkpoint, up to --steps.
    #[arg(long)]
    resume: bool,
    /// Random-action steps before learning starts [default: the SAC config's].
    #[arg(long)]
    learning_starts: Option<usize>,
    #[command(flatten)]
    device: DeviceArgs,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    json: JsonArgs,
}

/// Runs `una train`.
pub fn run(assets: &Assets, a: &TrainArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.steps > 0, "--steps must be at least 1");
    let device = a.device.device()?;
    let mut sac = SacConfig::default();
    if let Some(n) = a.learning_starts {
        sac.learning_starts = n;
    }
    let env_name = if a.env == "pendulum" {
        "pendulum".to_owned()
    } else {
        anyhow::ensure!(a.scenarios.scenarios.len() == 1, "train takes one --scenario");
        a.scenarios.scenarios[0].clone()
    };
    let cfg = TrainConfig {
        env: env_name.clone(),
        method: a.method.clone(),
        steps: a.steps,
        seed: a.seed.seed,
        eval_every: a.eval_every,
        eval_episodes: a.eval_episodes,
        checkpoint_every: a.checkpoint_every,
        sac,
    };
    let out = a.out.dir(&format!("{}-{}-s{}", a.method, env_name, a.seed.seed));
    let last = if a.env == "pendulum" {
        run_with(cfg, Pendulum::new(), "pendulum-v1", &out, &device, a)?
    } else {
        let task = assets.task(&env_name)?;
        let fingerprint = format!("driving:{}:obs-{:016x}:task-{:016x}", task.scenario.name, observation_layout_hash(), task.fingerprint());
        run_with(cfg, DrivingEnv::new(task), &fingerprint, &out, &device, a)?
    };
    if a.json.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "out": out, "final_eval": last }))?);
    } else if let Some(e) = last {
        let success = e.success_rate.map_or(String::new(), |s| format!(", success {:.0}%", 100.0 * s));
        println!("final evaluation: return {:.1} ± {:.1}{success}; written to {}", e.mean_return, e.std_return, out.display());
    }
    Ok(())
}

fn run_with<E: Env + Clone>(
    cfg: TrainConfig,
    env: E,
    fingerprint: &str,
    out: &Path,
    device: &burn::tensor::Device,
    a: &TrainArgs,
) -> anyhow::Result<Option<EvalRecord>>
where
    E::Info: EpisodeInfo,
{
    let steps = cfg.steps;
    let quiet = a.json.json;
    let mut trainer = if a.resume {
        Trainer::resume(cfg, env, fingerprint, out, device)?
    } else {
        anyhow::ensure!(
            !out.join("checkpoint").exists(),
            "{}: a run is already there; pass --resume to continue it or choose another --out",
            out.display()
        );
        Trainer::new(cfg, env, fingerprint, Some(out), device)?
    };
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(steps) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {per_sec}  eta {eta}  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut recent: std::collections::VecDeque<f64> = std::collections::VecDeque::new();
    bar.set_position(trainer.steps_done());
    let result = train(&mut trainer, |step, r| {
        if let Some(e) = &r.episode {
            recent.push_back(e.episode_return);
            if recent.len() > 10 {
                recent.pop_front();
            }
            let mean = recent.iter().sum::<f64>() / recent.len() as f64;
            bar.set_message(format!("return {mean:.1} (last 10)"));
        }
        if let Some(e) = &r.eval {
            bar.println(format!("step {step}: eval return {:.1} ± {:.1}", e.mean_return, e.std_return));
        }
        bar.set_position(step);
    });
    bar.finish_and_clear();
    match result {
        Ok(last) => Ok(last),
        Err(e) => {
            let kept = trainer
                .last_checkpoint()
                .map_or("no checkpoint was written".to_owned(), |s| format!("the last good checkpoint (step {s}) is kept"));
            Err(anyhow::anyhow!("{e}; {kept}"))
        }
    }
}
