//! `una train`: train an agent.

use std::path::Path;

use clap::Args;

use super::args::{JsonArgs, OutArgs, ScenarioArgs, SeedArgs};
use crate::config::Assets;
use crate::env::{DrivingEnv, Env, Pendulum};
use crate::train::SacConfig;
use crate::train::device::parse_device;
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
    /// Random-action steps before learning starts [default: the SAC config's].
    #[arg(long)]
    learning_starts: Option<usize>,
    /// Compute device.
    #[arg(long, default_value = "cpu")]
    device: String,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    json: JsonArgs,
}

/// Runs `una train`.
pub fn run(assets: &Assets, a: &TrainArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.steps > 0, "--steps must be at least 1");
    let device = parse_device(&a.device).map_err(anyhow::Error::msg)?;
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
        sac,
    };
    let out = a.out.dir(&format!("{}-{}-s{}", a.method, env_name, a.seed.seed));
    let last = if a.env == "pendulum" {
        run_with(cfg, Pendulum::new(), &out, &device, a.json.json)?
    } else {
        let task = assets.task(&env_name)?;
        run_with(cfg, DrivingEnv::new(task), &out, &device, a.json.json)?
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
    out: &Path,
    device: &burn::tensor::Device,
    quiet: bool,
) -> anyhow::Result<Option<EvalRecord>>
where
    E::Info: EpisodeInfo,
{
    let steps = cfg.steps;
    let mut trainer = Trainer::new(cfg, env, Some(out), device)?;
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(steps) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {per_sec}  eta {eta}  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut recent: std::collections::VecDeque<f64> = std::collections::VecDeque::new();
    let last = train(&mut trainer, |step, r| {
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
    })?;
    bar.finish_and_clear();
    Ok(last)
}
