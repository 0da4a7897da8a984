//! One shared-control episode with a trained agent, the human, or both —
//! the loop under training-time evaluation and `una eval` (SPEC.md
//! "Evaluation protocol"): deterministic actions by default, HN noise on
//! the human's action before it enters any method, AN noise where each
//! method's AI output is (inside [`Agent::act`]), corrections off.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::agent::{ActOptions, Agent};
use crate::drivers::Policy;
use crate::env::Env;
use crate::env::{DrivingInfo, Outcome};

/// Per-episode information a trainer reports: success and distance.
pub trait EpisodeInfo {
    /// `Some(true)` on a successful last step, `None` where the task has no notion of success.
    fn success(&self) -> Option<bool>;

    /// Distance driven so far, where the task has one, m.
    fn distance_m(&self) -> Option<f64> {
        None
    }

    /// Where the vehicle is after the step (x, y), where the task has a map, m.
    fn position_m(&self) -> Option<[f64; 2]> {
        None
    }
}

impl EpisodeInfo for () {
    fn success(&self) -> Option<bool> {
        None
    }
}

impl EpisodeInfo for DrivingInfo {
    fn success(&self) -> Option<bool> {
        Some(self.outcome == Some(Outcome::Success))
    }

    fn distance_m(&self) -> Option<f64> {
        Some(self.distance_m)
    }

    fn position_m(&self) -> Option<[f64; 2]> {
        Some([self.x_m, self.y_m])
    }
}

/// Who drives.
pub enum Driver<'a, 'h> {
    /// The agent's shared-control rule with the human (`None` for `sac`).
    Shared(&'a mut Agent, Option<&'a mut (dyn Policy + 'h)>),
    /// The human alone (the human-only reference row).
    Human(&'a mut (dyn Policy + 'h)),
    /// The trained actor alone, `tanh(μ)` (the AI-only reference row); the
    /// human's action still feeds the actor's input where the method's actor
    /// sees it.
    Ai(&'a mut Agent, Option<&'a mut (dyn Policy + 'h)>),
}

/// How to run the episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutOptions {
    /// Sample instead of the deterministic action.
    pub stochastic: bool,
    /// Std of the noise on the human's action (HN), 0 = none.
    pub human_noise: f32,
    /// Std of the noise on the AI's output (AN), 0 = none.
    pub ai_noise: f32,
    /// Keep the per-step log.
    pub keep_steps: bool,
}

impl Default for RolloutOptions {
    fn default() -> Self {
        Self { stochastic: false, human_noise: 0.0, ai_noise: 0.0, keep_steps: false }
    }
}

/// One control step, for the Fig. 6 analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepLog {
    /// `V_ai` (NaN where the method has none).
    pub v_ai: f32,
    /// `V_h`.
    pub v_h: f32,
    /// `σ_h`.
    pub sigma_h: f32,
    /// `S_human = 1 / (1 + ‖a − a_h‖)`.
    pub s_human: f32,
    /// `S_ai = 1 / (1 + ‖a − a_ai‖)`.
    pub s_ai: f32,
    /// The human's weight in the executed action's mean
    /// ([`Acted::human_weight`](super::agent::Acted::human_weight)).
    #[serde(default = "nan")]
    pub human_weight: f32,
    /// Where the vehicle is after the step (NaN without a map), m.
    pub x_m: f32,
    /// The other coordinate.
    pub y_m: f32,
    /// The AI's `σ_k` per component ([`Acted::sigma_k`](super::agent::Acted::sigma_k)).
    #[serde(default)]
    pub sigma_k: Vec<f32>,
    /// Trust's `Δ` (NaN at `κ = 0`; left out of the JSON then).
    #[serde(default = "nan", skip_serializing_if = "is_nan")]
    pub trust_delta: f32,
    /// Trust's `d`.
    #[serde(default = "nan", skip_serializing_if = "is_nan")]
    pub trust_d: f32,
}

impl StepLog {
    /// Nothing known.
    pub const EMPTY: Self = Self {
        v_ai: f32::NAN,
        v_h: f32::NAN,
        sigma_h: f32::NAN,
        s_human: f32::NAN,
        s_ai: f32::NAN,
        human_weight: f32::NAN,
        x_m: f32::NAN,
        y_m: f32::NAN,
        sigma_k: Vec::new(),
        trust_delta: f32::NAN,
        trust_d: f32::NAN,
    };
}

fn nan() -> f32 {
    f32::NAN
}

#[allow(clippy::trivially_copy_pass_by_ref, reason = "serde's skip_serializing_if passes a reference")]
fn is_nan(x: &f32) -> bool {
    x.is_nan()
}

/// What an episode came to.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RolloutResult {
    /// Sum of rewards.
    pub episode_return: f64,
    /// Success, where the task has it.
    pub success: Option<bool>,
    /// Distance driven, where the task has it, m.
    pub distance_m: Option<f64>,
    /// Control steps.
    pub steps: u32,
    /// `1 / (1 + mean ‖a_{t+1} − 2a_t + a_{t−1}‖)`.
    pub smoothness: f64,
    /// Per-step log (when asked for).
    pub log: Vec<StepLog>,
    /// The first control step whose action was NaN or infinite (the
    /// simulator takes such an input as none, so the episode's numbers
    /// mean nothing): a network gone bad. An evaluation refuses it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub non_finite_step: Option<u32>,
}

fn similarity(a: &[f32], b: &[f32]) -> f32 {
    let d: f32 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f32>().sqrt();
    1.0 / (1.0 + d)
}

/// `1 / (1 + mean_t ‖a_{t+1} − 2a_t + a_{t−1}‖₂)` over a flat action sequence.
#[must_use]
pub fn smoothness(actions: &[f32], act_dim: usize) -> f64 {
    let d = act_dim.max(1);
    let n = actions.len() / d;
    if n < 3 {
        return 1.0;
    }
    let mut sum = 0.0;
    for t in 1..n - 1 {
        let s: f64 =
            (0..d).map(|j| f64::from(actions[(t + 1) * d + j] - 2.0 * actions[t * d + j] + actions[(t - 1) * d + j]).powi(2)).sum();
        sum += s.sqrt();
    }
    1.0 / (1.0 + sum / (n - 2) as f64)
}

/// Runs one episode on `env` from `seed`; noise streams are seeded from `seed` too.
pub fn rollout<E: Env>(env: &mut E, driver: Driver<'_, '_>, seed: u64, opts: RolloutOptions) -> RolloutResult
where
    E::Info: EpisodeInfo,
{
    let d = env.action_dim();
    let mut obs = env.reset(seed);
    let mut hn_rng = ChaCha8Rng::seed_from_u64(seed);
    hn_rng.set_stream(17);
    let hn = Normal::new(0.0f32, opts.human_noise.max(0.0)).ok();
    let mut driver = driver;
    match &mut driver {
        Driver::Shared(agent, human) | Driver::Ai(agent, human) => {
            agent.seed_noise(seed);
            if let Some(h) = human {
                h.reset(seed);
            }
        }
        Driver::Human(h) => h.reset(seed),
    }
    let act_opts = ActOptions { deterministic: !opts.stochastic, ai_noise: opts.ai_noise, ai_only: false };
    let mut out = RolloutResult::default();
    let mut actions = Vec::new();
    loop {
        let mut human_action = |h: &mut dyn Policy, obs: &[f32]| -> Vec<f32> {
            let a = h.act(obs);
            (0..d)
                .map(|j| {
                    let n = match (&hn, opts.human_noise > 0.0) {
                        (Some(dist), true) => dist.sample(&mut hn_rng),
                        _ => 0.0,
                    };
                    (a.get(j).copied().unwrap_or(0.0) + n).clamp(-1.0, 1.0)
                })
                .collect()
        };
        let (action, mut log) = match &mut driver {
            Driver::Shared(agent, human) => {
                let a_h = human.as_deref_mut().map(|h| human_action(h, &obs));
                let acted = agent.act(&obs, a_h.as_deref(), act_opts);
                let s_h = a_h.as_deref().map_or(f32::NAN, |h| similarity(&acted.action, h));
                let log = StepLog {
                    v_ai: acted.v_ai,
                    v_h: acted.v_h,
                    sigma_h: acted.sigma_h,
                    s_human: s_h,
                    s_ai: similarity(&acted.action, &acted.ai_action),
                    human_weight: acted.human_weight,
                    sigma_k: acted.sigma_k,
                    trust_delta: acted.trust_delta,
                    trust_d: acted.trust_d,
                    ..StepLog::EMPTY
                };
                (acted.action, log)
            }
            Driver::Ai(agent, human) => {
                let a_h = human.as_deref_mut().map(|h| human_action(h, &obs));
                let acted = agent.act(&obs, a_h.as_deref(), ActOptions { ai_only: true, ..act_opts });
                let s_h = a_h.as_deref().map_or(f32::NAN, |h| similarity(&acted.action, h));
                (acted.action, StepLog { s_human: s_h, s_ai: 1.0, sigma_k: acted.sigma_k, ..StepLog::EMPTY })
            }
            Driver::Human(h) => {
                let a = human_action(&mut **h, &obs);
                (a, StepLog { s_human: 1.0, ..StepLog::EMPTY })
            }
        };
        if out.non_finite_step.is_none() && action.iter().any(|a| !a.is_finite()) {
            out.non_finite_step = Some(out.steps);
        }
        let s = env.step(&action);
        actions.extend_from_slice(&action);
        if opts.keep_steps {
            if let Some([x, y]) = s.info.position_m() {
                (log.x_m, log.y_m) = (x as f32, y as f32);
            }
            out.log.push(log);
        }
        out.episode_return += s.reward;
        out.steps += 1;
        if s.terminated || s.truncated {
            out.success = s.info.success();
            out.distance_m = s.info.distance_m();
            break;
        }
        obs = s.obs;
    }
    out.smoothness = smoothness(&actions, d);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothness_is_one_for_straight_lines_and_falls_with_jerk() {
        let line: Vec<f32> = (0..10).map(|t| 0.1 * t as f32).collect();
        assert!((smoothness(&line, 1) - 1.0).abs() < 1e-6);
        let zigzag: Vec<f32> = (0..10).map(|t| if t % 2 == 0 { 0.5 } else { -0.5 }).collect();
        // ‖a_{t+1} − 2a_t + a_{t−1}‖ = 4 · 0.5 = 2 at every step.
        assert!((smoothness(&zigzag, 1) - 1.0 / 3.0).abs() < 1e-6);
    }
}
