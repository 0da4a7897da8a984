//! Evaluation during training: the method's deterministic shared-control
//! policy with the run's human, on fixed seeds shared by every method.

use crate::drivers::Policy;
use crate::env::Env;
use crate::train::agent::HumanSource;
use crate::train::rollout::{Driver, RolloutOptions, rollout};

use super::Trainer;
use super::config::{EpisodeInfo, TrainError};
use super::metrics::EvalRecord;

/// Seeds of the evaluation episodes: `EVAL_SEED_BASE + k`.
pub const EVAL_SEED_BASE: u64 = 1_000_000;

/// A [`HumanSource`] as a [`Policy`] (for evaluation rollouts).
struct SourcePolicy<'a>(&'a dyn HumanSource);

impl Policy for SourcePolicy<'_> {
    fn reset(&mut self, _seed: u64) {}

    fn act(&mut self, obs: &[f32]) -> [f32; 2] {
        let a = self.0.actions(obs, 1);
        [a.first().copied().unwrap_or(0.0), a.get(1).copied().unwrap_or(0.0)]
    }
}

impl<E: Env + Clone> Trainer<E>
where
    E::Info: EpisodeInfo,
{
    /// Runs the method's deterministic shared-control policy with the run's
    /// (current, frozen) human for the configured number of evaluation
    /// episodes, on fixed seeds (the same for every method and run).
    ///
    /// # Errors
    /// [`TrainError::EvaluationNonFinite`] when an action of the policy is
    /// NaN or infinite (the simulator would take it as no input).
    pub fn evaluate(&mut self) -> Result<EvalRecord, TrainError> {
        let n = self.cfg.eval_episodes.max(1);
        let mut returns = Vec::with_capacity(n as usize);
        let mut successes = 0u32;
        let mut has_success = false;
        let (mut weight_sum, mut weight_steps) = (0.0, 0u64);
        let opts = RolloutOptions { keep_steps: true, ..RolloutOptions::default() };
        for k in 0..n {
            let seed = EVAL_SEED_BASE + u64::from(k);
            let r = match self.human.as_ref() {
                Some(h) => {
                    let mut p = SourcePolicy(h);
                    rollout(&mut self.eval_env, Driver::Shared(&mut self.agent, Some(&mut p)), seed, opts)
                }
                None => rollout(&mut self.eval_env, Driver::Shared(&mut self.agent, None), seed, opts),
            };
            if let Some(at) = r.non_finite_step {
                return Err(TrainError::EvaluationNonFinite { step: self.step, seed, at });
            }
            for w in r.log.iter().map(|l| f64::from(l.human_weight)).filter(|w| w.is_finite()) {
                weight_sum += w;
                weight_steps += 1;
            }
            if let Some(ok) = r.success {
                has_success = true;
                successes += u32::from(ok);
            }
            returns.push(r.episode_return);
        }
        let nf = f64::from(n);
        let mean = returns.iter().sum::<f64>() / nf;
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / nf).sqrt();
        Ok(EvalRecord {
            step: self.step,
            mean_return: mean,
            std_return: std,
            success_rate: has_success.then(|| f64::from(successes) / nf),
            human_weight: (weight_steps > 0).then(|| weight_sum / weight_steps as f64),
        })
    }
}
