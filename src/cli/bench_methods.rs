//! `una bench methods`: the training cost per environment step (acting +
//! one update at the paper's sizes) of every method, relative to `sac`
//! measured in the same run.

use std::time::Instant;

use clap::Args;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::args::JsonArgs;
use crate::train::device::training_device;
use crate::train::human::{HumanFitConfig, HumanModel};
use crate::train::{ActOptions, Agent, Batch, METHODS, Method, SacConfig, SharedControlConfig, Uncertainty};

/// Arguments of `una bench methods`.
#[derive(Debug, Clone, Args)]
pub struct MethodsBenchArgs {
    /// Environment steps timed per method (after 10 of warm-up).
    #[arg(long, default_value_t = 100)]
    steps: usize,
    /// The uncertainty estimator of the methods with σ_h.
    #[arg(long, default_value = "moment", value_parser = ["moment", "ensemble", "double-q", "variance-td"])]
    uncertainty: String,
    #[command(flatten)]
    json: JsonArgs,
}

#[derive(Debug, Serialize)]
struct MethodRow {
    method: &'static str,
    act_ms: f64,
    update_ms: f64,
    step_ms: f64,
    ratio_vs_sac: f64,
}

/// A batch of uniform values in [−1, 1) (no terminal states), the fixed
/// input of the update benchmarks.
pub(super) fn random_batch(rng: &mut rand_chacha::ChaCha8Rng, n: usize, state_dim: usize, act_dim: usize) -> Batch {
    let mut v = |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
    Batch {
        size: n,
        obs: v(n * state_dim),
        action: v(n * act_dim),
        reward: v(n),
        next_obs: v(n * state_dim),
        terminated: vec![0.0; n],
        extra: Vec::new(),
    }
}

fn measure(method: Method, shared: &SharedControlConfig, human: &HumanModel, steps: usize) -> anyhow::Result<(f64, f64)> {
    let device = training_device();
    let (obs_dim, act_dim) = (crate::env::OBS_DIM, 2);
    let cfg = SacConfig::default();
    let mut agent = Agent::with_method(method, obs_dim, act_dim, cfg.clone(), shared.clone(), 1, &device);
    let sd = agent.state_dim();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let batch = random_batch(&mut rng, cfg.batch_size, sd, act_dim);
    let obs: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    let a_h = [0.1f32, 0.3];
    let human_src: Option<&dyn crate::train::HumanSource> = method.has_human().then_some(human as &dyn crate::train::HumanSource);
    for _ in 0..10 {
        agent.act(&obs, Some(&a_h), ActOptions::default());
        agent.update(&batch, human_src)?;
    }
    let t = Instant::now();
    for _ in 0..steps {
        // Acting includes the human model's action, as in training.
        if method.has_human() {
            std::hint::black_box(human.predict(&obs, 1));
        }
        std::hint::black_box(agent.act(&obs, Some(&a_h), ActOptions::default()));
    }
    let act = t.elapsed().as_secs_f64() * 1e3 / steps as f64;
    let t = Instant::now();
    for _ in 0..steps {
        agent.update(&batch, human_src)?;
    }
    let update = t.elapsed().as_secs_f64() * 1e3 / steps as f64;
    Ok((act, update))
}

/// Runs `una bench methods`.
pub fn run(b: &MethodsBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.steps > 0, "--steps must be at least 1");
    let shared = SharedControlConfig {
        uncertainty: Uncertainty::parse(&b.uncertainty).map_err(anyhow::Error::msg)?,
        ..SharedControlConfig::default()
    };
    let names: Vec<String> = crate::env::observation::OBS_FIELDS.iter().map(|f| f.name.to_owned()).collect();
    let human = HumanModel::new(crate::env::OBS_DIM, &names, "bench", HumanFitConfig::default(), &training_device());
    let mut rows = Vec::new();
    let (sac_act, sac_update) = measure(Method::Sac, &shared, &human, b.steps)?;
    let sac_step = sac_act + sac_update;
    for m in METHODS {
        let (act, update) = if m == Method::Sac { (sac_act, sac_update) } else { measure(m, &shared, &human, b.steps)? };
        rows.push(MethodRow {
            method: m.as_str(),
            act_ms: act,
            update_ms: update,
            step_ms: act + update,
            ratio_vs_sac: (act + update) / sac_step,
        });
    }
    if b.json.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "uncertainty": b.uncertainty, "rows": rows }))?);
    } else {
        println!("training cost per environment step (act + 1 update, batch 256, 2x256), uncertainty {}:", b.uncertainty);
        println!("{:<9} {:>9} {:>10} {:>9} {:>8}", "method", "act ms", "update ms", "step ms", "vs sac");
        for r in &rows {
            println!("{:<9} {:>9.2} {:>10.2} {:>9.2} {:>7.2}x", r.method, r.act_ms, r.update_ms, r.step_ms, r.ratio_vs_sac);
        }
    }
    Ok(())
}
