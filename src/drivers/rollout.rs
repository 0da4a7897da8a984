//! Running a [`Policy`] through whole episodes of a [`DrivingEnv`].

use serde::Serialize;

use super::Policy;
use crate::env::{DrivingEnv, DrivingInfo, Env, Outcome, Step};

/// What one episode came to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeSummary {
    /// The seed of the episode.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Control steps taken.
    pub steps: u32,
    /// Sum of rewards.
    pub episode_return: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// Mean speed, m/s.
    pub mean_speed_mps: f64,
    /// Standard deviation of the speed, m/s.
    pub speed_std_mps: f64,
    /// Mean lateral offset from the lane centre, m.
    pub mean_lateral_offset_m: f64,
    /// Standard deviation of the lateral offset, m.
    pub lateral_offset_std_m: f64,
}

/// Runs one episode with `seed` (the environment and the policy are both
/// reset with it), calling `on_step` after every step.
pub fn run_episode(
    env: &mut DrivingEnv,
    policy: &mut dyn Policy,
    seed: u64,
    mut on_step: impl FnMut(&[f32], &Step<DrivingInfo>),
) -> EpisodeSummary {
    let mut obs = env.reset(seed);
    policy.reset(seed);
    let (mut ret, mut n) = (0.0, 0u32);
    let (mut v_sum, mut v_sq, mut d_sum, mut d_sq) = (0.0, 0.0, 0.0, 0.0);
    loop {
        let action = policy.act(&obs);
        let step = env.step(&action);
        on_step(&action, &step);
        ret += step.reward;
        n += 1;
        let (v, d) = (step.info.speed_mps, step.info.lateral_offset_m);
        v_sum += v;
        v_sq += v * v;
        d_sum += d;
        d_sq += d * d;
        if step.terminated || step.truncated {
            let nf = f64::from(n);
            let std = |sum: f64, sq: f64| (sq / nf - (sum / nf).powi(2)).max(0.0).sqrt();
            return EpisodeSummary {
                seed,
                outcome: step.info.outcome.unwrap_or(Outcome::Timeout),
                steps: n,
                episode_return: ret,
                distance_m: step.info.distance_m,
                mean_speed_mps: v_sum / nf,
                speed_std_mps: std(v_sum, v_sq),
                mean_lateral_offset_m: d_sum / nf,
                lateral_offset_std_m: std(d_sum, d_sq),
            };
        }
        obs = step.obs;
    }
}
