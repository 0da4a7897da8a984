//! The training cost per environment step (acting + one update at the
//! paper's sizes) of every method, relative to `sac` measured in the same
//! run: every method is timed in each round, one after another, so that a
//! machine whose speed drifts meets every method alike; the ratio is the
//! median over rounds of the ratio within a round.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::{BenchError, median};
use crate::train::device::training_device;
use crate::train::human::{HumanFitConfig, HumanModel};
use crate::train::{ActOptions, Agent, Batch, METHODS, Method, SacConfig, SharedControlConfig, Uncertainty};

#[derive(Debug, Serialize)]
/// One method's training cost per environment step.
pub struct MethodRow {
    /// The method.
    pub method: &'static str,
    /// Acting, ms per step.
    pub act_ms: f64,
    /// The update's wall time, ms per step.
    pub update_ms: f64,
    /// Both, ms per step.
    pub step_ms: f64,
    /// Step time over `sac`'s in the same round (median).
    pub ratio_vs_sac: f64,
    /// The lowest ratio of a round.
    pub ratio_min: f64,
    /// The highest.
    pub ratio_max: f64,
    /// Both update threads' work per step (the arithmetic, without waits).
    pub work_ms: f64,
    /// `work_ms / update_ms`: how many of the two cores the update kept busy.
    pub cores_busy: f64,
    /// Work relative to `sac`'s in the same round (median).
    pub work_vs_sac: f64,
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
    fn new(method: Method, shared: &SharedControlConfig, human: &'h HumanModel) -> Result<Self, BenchError> {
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
    fn time(&mut self, steps: usize) -> Result<Times, BenchError> {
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
#[must_use]
pub fn selected_methods(named: &[Method]) -> Vec<Method> {
    METHODS.into_iter().filter(|m| named.is_empty() || *m == Method::Sac || named.contains(m)).collect()
}

/// Times the methods `named` (all when none is; `sac` always) with the
/// estimator `uncertainty`: `steps` environment steps each, spread over
/// `rounds` rounds.
///
/// # Errors
/// When an update fails.
pub fn measure(steps: usize, rounds: usize, uncertainty: Uncertainty, named: &[Method]) -> Result<Vec<MethodRow>, BenchError> {
    let shared = SharedControlConfig { uncertainty, ..SharedControlConfig::default() };
    let names: Vec<String> = crate::env::observation::OBS_FIELDS.iter().map(|f| f.name.to_owned()).collect();
    let human = HumanModel::new(crate::env::OBS_DIM, &names, "bench", HumanFitConfig::default(), &training_device());
    let methods = selected_methods(named);
    let mut timed = methods.iter().map(|m| Timed::new(*m, &shared, &human)).collect::<Result<Vec<_>, _>>()?;
    let sac = methods.iter().position(|m| *m == Method::Sac).unwrap_or(0);
    let per_round = steps.div_ceil(rounds);
    // [method][round]
    let mut times: Vec<Vec<Times>> = vec![Vec::with_capacity(rounds); timed.len()];
    for _ in 0..rounds {
        for (t, out) in timed.iter_mut().zip(times.iter_mut()) {
            out.push(t.time(per_round)?);
        }
    }
    let step = |m: usize, r: usize| times[m][r].act + times[m][r].update;
    let rows: Vec<MethodRow> = (0..timed.len())
        .map(|m| {
            let ratios: Vec<f64> = (0..rounds).map(|r| step(m, r) / step(sac, r)).collect();
            MethodRow {
                method: methods[m].as_str(),
                act_ms: median(times[m].iter().map(|t| t.act).collect()),
                update_ms: median(times[m].iter().map(|t| t.update).collect()),
                step_ms: median((0..rounds).map(|r| step(m, r)).collect()),
                ratio_vs_sac: median(ratios.clone()),
                ratio_min: ratios.iter().copied().fold(f64::INFINITY, f64::min),
                ratio_max: ratios.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                work_ms: median(times[m].iter().map(|t| t.work).collect()),
                cores_busy: median(times[m].iter().map(|t| t.work / t.update).collect()),
                work_vs_sac: median((0..rounds).map(|r| times[m][r].work / times[sac][r].work).collect()),
            }
        })
        .collect();
    Ok(rows)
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
