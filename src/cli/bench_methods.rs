//! `una bench methods`: the training cost per environment step (acting +
//! one update at the paper's sizes) of every method, relative to `sac`
//! measured in the same run.

use std::time::Instant;

use clap::Args;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::args::JsonArgs;
use super::bench_stats::median;
use crate::train::device::training_device;
use crate::train::human::{HumanFitConfig, HumanModel};
use crate::train::{ActOptions, Agent, Batch, METHODS, Method, SacConfig, SharedControlConfig, Uncertainty};

/// Arguments of `una bench methods`.
#[derive(Debug, Clone, Args)]
pub struct MethodsBenchArgs {
    /// Environment steps timed per method (after 10 of warm-up), spread over the rounds.
    #[arg(long, default_value_t = 100)]
    steps: usize,
    /// Rounds: every method is timed in each, one after another.
    #[arg(long, default_value_t = 5)]
    rounds: usize,
    /// The uncertainty estimator of the methods with σ_h.
    #[arg(long, default_value = "moment", value_parser = ["moment", "ensemble", "double-q", "variance-td"])]
    uncertainty: String,
    /// The methods to time, comma-separated (all by default); `sac`, the
    /// baseline, is timed in every run whether named or not.
    #[arg(long, value_delimiter = ',', value_parser = Method::parse)]
    methods: Vec<Method>,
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
    ratio_min: f64,
    ratio_max: f64,
    /// Both update threads' work per step (the arithmetic, without waits).
    work_ms: f64,
    /// `work_ms / update_ms`: how many of the two cores the update kept busy.
    cores_busy: f64,
    /// Work relative to `sac`'s in the same round (median).
    work_vs_sac: f64,
}

/// One round of one method, per environment step, ms.
#[derive(Debug, Clone, Copy)]
struct Times {
    act: f64,
    /// The update's wall time.
    update: f64,
    /// CPU work of the update's two threads together (waits left out).
    work: f64,
}

/// One method's agent with its fixed batch, timed in rounds.
struct Timed<'h> {
    method: Method,
    agent: Agent,
    batch: Batch,
    obs: Vec<f32>,
    human: &'h HumanModel,
}

impl<'h> Timed<'h> {
    /// The agent of `method` at the paper's sizes, warmed up by 10 steps.
    fn new(method: Method, shared: &SharedControlConfig, human: &'h HumanModel) -> anyhow::Result<Self> {
        let device = training_device();
        let (obs_dim, act_dim) = (crate::env::OBS_DIM, 2);
        let cfg = SacConfig::default();
        let agent = Agent::with_method(method, obs_dim, act_dim, cfg.clone(), shared.clone(), 1, &device);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let batch = Batch::uniform(&mut rng, cfg.batch_size, agent.state_dim(), act_dim);
        let obs: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut t = Self { method, agent, batch, obs, human };
        t.time(10)?;
        Ok(t)
    }

    /// Mean act and update times over `steps` steps, ms.
    fn time(&mut self, steps: usize) -> anyhow::Result<Times> {
        let a_h = [0.1f32, 0.3];
        let human_src: Option<&dyn crate::train::HumanSource> =
            self.method.has_human().then_some(self.human as &dyn crate::train::HumanSource);
        let t = Instant::now();
        for _ in 0..steps {
            // Acting includes the human model's action, as in training.
            if self.method.has_human() {
                std::hint::black_box(self.human.predict(&self.obs, 1));
            }
            std::hint::black_box(self.agent.act(&self.obs, Some(&a_h), ActOptions::default()));
        }
        let act = t.elapsed().as_secs_f64() * 1e3 / steps as f64;
        let before = self.agent.update_clock();
        let t = Instant::now();
        for _ in 0..steps {
            self.agent.update(&self.batch, human_src)?;
        }
        let wall = t.elapsed();
        let after = self.agent.update_clock();
        // Both threads' work: the update's own thread when it was not
        // waiting for the helper, and the helper's jobs.
        let work = wall.saturating_sub(after.waited.saturating_sub(before.waited)) + after.helper_busy.saturating_sub(before.helper_busy);
        let per_step = |d: std::time::Duration| d.as_secs_f64() * 1e3 / steps as f64;
        Ok(Times { act, update: per_step(wall), work: per_step(work) })
    }
}

/// The methods a run times, in `METHODS`' order: those named (all when
/// none is), always with the baseline `sac`.
fn selected_methods(named: &[Method]) -> Vec<Method> {
    METHODS.into_iter().filter(|m| named.is_empty() || *m == Method::Sac || named.contains(m)).collect()
}

/// Runs `una bench methods`: every method timed in each of `--rounds`
/// rounds, one after another, so that a machine whose speed drifts meets
/// every method alike; the ratio is the median over rounds of the ratio
/// within a round.
pub fn run(b: &MethodsBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(b.steps > 0, "--steps must be at least 1");
    anyhow::ensure!(b.rounds > 0, "--rounds must be at least 1");
    let shared = SharedControlConfig {
        uncertainty: Uncertainty::parse(&b.uncertainty).map_err(anyhow::Error::msg)?,
        ..SharedControlConfig::default()
    };
    let names: Vec<String> = crate::env::observation::OBS_FIELDS.iter().map(|f| f.name.to_owned()).collect();
    let human = HumanModel::new(crate::env::OBS_DIM, &names, "bench", HumanFitConfig::default(), &training_device());
    let methods = selected_methods(&b.methods);
    let mut timed = methods.iter().map(|m| Timed::new(*m, &shared, &human)).collect::<anyhow::Result<Vec<_>>>()?;
    let sac = methods.iter().position(|m| *m == Method::Sac).unwrap_or(0);
    let per_round = b.steps.div_ceil(b.rounds);
    // [method][round]
    let mut times: Vec<Vec<Times>> = vec![Vec::with_capacity(b.rounds); timed.len()];
    for _ in 0..b.rounds {
        for (t, out) in timed.iter_mut().zip(times.iter_mut()) {
            out.push(t.time(per_round)?);
        }
    }
    let step = |m: usize, r: usize| times[m][r].act + times[m][r].update;
    let rows: Vec<MethodRow> = (0..timed.len())
        .map(|m| {
            let ratios: Vec<f64> = (0..b.rounds).map(|r| step(m, r) / step(sac, r)).collect();
            MethodRow {
                method: methods[m].as_str(),
                act_ms: median(times[m].iter().map(|t| t.act).collect()),
                update_ms: median(times[m].iter().map(|t| t.update).collect()),
                step_ms: median((0..b.rounds).map(|r| step(m, r)).collect()),
                ratio_vs_sac: median(ratios.clone()),
                ratio_min: ratios.iter().copied().fold(f64::INFINITY, f64::min),
                ratio_max: ratios.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                work_ms: median(times[m].iter().map(|t| t.work).collect()),
                cores_busy: median(times[m].iter().map(|t| t.work / t.update).collect()),
                work_vs_sac: median((0..b.rounds).map(|r| times[m][r].work / times[sac][r].work).collect()),
            }
        })
        .collect();
    if b.json.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "uncertainty": b.uncertainty, "rounds": b.rounds, "rows": rows }))?);
    } else {
        println!(
            "training cost per environment step (act + 1 update, batch 256, 2x256), uncertainty {}, medians of {} rounds:",
            b.uncertainty, b.rounds
        );
        println!(
            "{:<9} {:>9} {:>10} {:>9} {:>8} {:>15} {:>9} {:>11} {:>12}",
            "method", "act ms", "update ms", "step ms", "vs sac", "range vs sac", "work ms", "cores busy", "work vs sac"
        );
        for r in &rows {
            println!(
                "{:<9} {:>9.2} {:>10.2} {:>9.2} {:>7.2}x {:>7.2}–{:.2}x {:>9.2} {:>11.2} {:>11.2}x",
                r.method,
                r.act_ms,
                r.update_ms,
                r.step_ms,
                r.ratio_vs_sac,
                r.ratio_min,
                r.ratio_max,
                r.work_ms,
                r.cores_busy,
                r.work_vs_sac
            );
        }
        println!("work: both update threads' CPU time without their waits for each other; cores busy: work / update time (of 2)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baseline_is_timed_whichever_methods_are_named() {
        assert_eq!(selected_methods(&[]), METHODS.to_vec());
        assert_eq!(selected_methods(&[Method::UnaSac]), vec![Method::UnaSac, Method::Sac]);
        assert_eq!(selected_methods(&[Method::Sac, Method::HilSac]), vec![Method::HilSac, Method::Sac]);
        assert!(Method::parse("una-sac").is_ok());
        assert!(Method::parse("una").unwrap_err().to_string().contains("una-sac"));
    }
}
