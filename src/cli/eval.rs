//! `una eval`: the paper's evaluation protocol on a trained run.

use std::path::PathBuf;

use clap::Args;

use super::args::{DeviceArgs, JsonArgs, SeedArgs};
use crate::config::Assets;
use crate::dataset::store::{write_atomic, write_atomic_with};
use crate::drivers::{Policy, ScriptedDriver};
use crate::env::{DrivingEnv, Pendulum, observation_layout_hash};
use crate::eval::{EvalSpec, Noise, evaluate, table, write_episodes, write_steps};
use crate::train::human::HumanModel;
use crate::train::trainer::checkpoint::load_agent;

/// Arguments of `una eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// The run folder (from `una train`).
    #[arg(long, value_name = "DIR")]
    run: PathBuf,
    /// Test episodes per row and noise setting.
    #[arg(long, default_value_t = 50)]
    episodes: u32,
    /// Noise settings, comma-separated: none, hn, an, han.
    #[arg(long, value_delimiter = ',', default_values_t = ["none".to_owned(), "hn".to_owned(), "an".to_owned(), "han".to_owned()])]
    noise: Vec<String>,
    /// Noise standard deviation.
    #[arg(long, default_value_t = 0.05)]
    noise_std: f32,
    /// The human: a fitted human model [default: the one the run started from].
    #[arg(long, value_name = "DIR", conflicts_with = "driver")]
    human: Option<PathBuf>,
    /// A scripted persona as the human instead of a model.
    #[arg(long)]
    driver: Option<String>,
    /// Sample actions instead of the deterministic ones.
    #[arg(long)]
    stochastic: bool,
    /// Where to write eval.json, eval.md, steps.csv and episodes.csv [default: RUN/eval].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    #[command(flatten)]
    seed: SeedArgs,
    #[command(flatten)]
    device: DeviceArgs,
    #[command(flatten)]
    json: JsonArgs,
}

/// Runs `una eval`. The seed of the first test episode is `--seed` (1000
/// when left at its default of 1, so that test episodes never coincide with
/// training episodes).
pub fn run(assets: &Assets, a: &EvalArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.episodes > 0, "--episodes must be at least 1");
    anyhow::ensure!(a.noise_std.is_finite() && a.noise_std >= 0.0, "--noise-std must be a number at least 0, not {}", a.noise_std);
    let device = a.device.device()?;
    let noises = a.noise.iter().map(|n| Noise::parse(n)).collect::<Result<Vec<_>, _>>().map_err(anyhow::Error::msg)?;
    if let Some((_, n)) = noises.iter().enumerate().find(|(i, n)| noises[..*i].contains(n)) {
        anyhow::bail!("--noise names the {} setting twice", n.as_str());
    }
    let mut cfg = crate::train::trainer::checkpoint::run_config(&a.run)?;
    let out = a.out.clone().unwrap_or_else(|| a.run.join("eval"));
    super::args::check_results_folder(&out, "an evaluation's results", |n| {
        matches!(n, "steps.csv" | "episodes.csv" | "eval.md" | "eval.json")
    })?;
    let _held = super::args::hold_results_folder(&out, "eval")?;
    crate::train::trainer::checkpoint::locate_inputs(&a.run, &mut cfg);
    let spec = EvalSpec {
        episodes: a.episodes,
        seed: if a.seed.seed == 1 { 1000 } else { a.seed.seed },
        noise_std: a.noise_std,
        stochastic: a.stochastic,
    };
    let (rows, step) = if cfg.env == "pendulum" {
        anyhow::ensure!(
            !cfg.method.has_human(),
            "{}: una eval takes pendulum runs of sac only (a scripted human has no eval rows); the run's own evaluations are in its eval.csv and metrics.jsonl",
            a.run.display()
        );
        let (mut agent, meta) = load_agent(&a.run, "pendulum-v1", &device)?;
        let mut env = Pendulum::new();
        let mut rows = Vec::new();
        for n in &noises {
            rows.extend(
                evaluate(&mut env, &mut agent, None, cfg.method.as_str(), *n, &spec)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", a.run.display()))?,
            );
        }
        (rows, meta.step)
    } else {
        let task = assets.task(&cfg.env)?;
        let (mut agent, meta) = load_agent(&a.run, &super::train::driving_fingerprint(&task), &device)?;
        let mut human: Option<Box<dyn Policy>> = match (&a.driver, a.human.as_ref().or(cfg.human_model.as_ref())) {
            (Some(name), _) => {
                let p = assets.persona(name)?;
                let dt = task.scenario.rates.control_dt_s();
                Some(Box::new(ScriptedDriver::new(p, dt, task.vehicle.wheelbase_m(), task.vehicle.max_wheel_angle_rad())))
            }
            (None, Some(path)) => {
                let model = HumanModel::load(path, &format!("{:016x}", observation_layout_hash()), &device);
                // The run's model, where its checkpoint places it beside the
                // run folder, else as it was named where the run started.
                Some(Box::new(model.map_err(|e| match a.human {
                    None => anyhow::anyhow!(
                        "{e} (the run's human model, not found beside the run nor as named where it was trained; pass --human MODEL_DIR)"
                    ),
                    Some(_) => e.into(),
                })?))
            }
            (None, None) => None,
        };
        anyhow::ensure!(
            human.is_some() || !cfg.method.has_human(),
            "method {} needs a human: pass --human MODEL_DIR or --driver PERSONA",
            cfg.method
        );
        let mut env = DrivingEnv::new(task);
        let mut rows = Vec::new();
        for n in &noises {
            let h: Option<&mut dyn Policy> = match human.as_mut() {
                Some(b) => Some(b.as_mut()),
                None => None,
            };
            rows.extend(
                evaluate(&mut env, &mut agent, h, cfg.method.as_str(), *n, &spec)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", a.run.display()))?,
            );
        }
        (rows, meta.step)
    };
    let report = serde_json::json!({
        "run": a.run,
        "step": step,
        "method": cfg.method,
        "env": cfg.env,
        "spec": spec,
        "human": a.driver.as_ref().map(|d| format!("persona:{d}")).or_else(|| a.human.as_ref().or(cfg.human_model.as_ref()).map(|p| p.display().to_string())),
        "rows": rows,
    });
    // Each file whole or not at all, `eval.json` last: it is what says the
    // evaluation is done (`una pipeline` skips one that has it).
    write_atomic_with(&out.join("steps.csv"), |w| write_steps(w, &rows))?;
    write_atomic_with(&out.join("episodes.csv"), |w| write_episodes(w, &rows))?;
    let md = table(&rows);
    write_atomic(&out.join("eval.md"), md.as_bytes())?;
    write_atomic(&out.join("eval.json"), serde_json::to_string_pretty(&report)?.as_bytes())?;
    if a.json.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{md}");
        println!("written to {}", out.display());
    }
    Ok(())
}
