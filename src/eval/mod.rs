//! The paper's evaluation protocol (SPEC.md "Evaluation protocol", Section
//! VII-D): the same seeded test episodes for every method, deterministic
//! actions, corrections off, a frozen human, the four noise settings (none,
//! HN on the human's action, AN on the AI's output, HAN both), and the
//! human-only and AI-only reference rows next to each method.
//!
//! Depends on `train` (the agent and its rollout), `env` and `drivers`.

pub mod experiment;
pub mod figures;
pub mod report;
pub mod runs;
pub mod stats;

use std::io::Write;

use serde::{Deserialize, Serialize};

use crate::drivers::Policy;
use crate::env::Env;
use crate::train::Agent;
use crate::train::rollout::{Driver, RolloutOptions, RolloutResult, rollout};
use crate::train::trainer::EpisodeInfo;

/// A noise setting that is not one, or an evaluation that cannot go on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EvalError {
    /// Not `none`, `hn`, `an` or `han`.
    #[error("unknown noise setting '{0}' (one of none, hn, an, han)")]
    UnknownNoise(String),
    /// A row's action is NaN or infinite (a network or a human policy gone
    /// bad).
    #[error("{row} ({}): the action is NaN or infinite at step {step} of the evaluation episode with seed {seed}", .noise.as_str())]
    NonFinite {
        /// The row: the method, `ai-only` or `human-only`.
        row: String,
        /// The noise setting.
        noise: Noise,
        /// The control step.
        step: u32,
        /// The episode's seed.
        seed: u64,
    },
}

/// A noise setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Noise {
    /// No noise.
    None,
    /// Noise on the human's action.
    Hn,
    /// Noise on the AI's output.
    An,
    /// Both.
    Han,
}

impl Noise {
    /// Parses `none`, `hn`, `an` or `han`.
    ///
    /// # Errors
    /// On any other name.
    pub fn parse(name: &str) -> Result<Self, EvalError> {
        match name.trim().to_ascii_lowercase().as_str() {
            "none" => Ok(Self::None),
            "hn" => Ok(Self::Hn),
            "an" => Ok(Self::An),
            "han" => Ok(Self::Han),
            other => Err(EvalError::UnknownNoise(other.to_owned())),
        }
    }

    /// The name in files and on the command line (`none`, `hn`, `an`, `han`;
    /// also its serde name).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Hn => "hn",
            Self::An => "an",
            Self::Han => "han",
        }
    }

    /// The name in tables.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Hn => "HN",
            Self::An => "AN",
            Self::Han => "HAN",
        }
    }

    fn human(self) -> bool {
        matches!(self, Self::Hn | Self::Han)
    }

    fn ai(self) -> bool {
        matches!(self, Self::An | Self::Han)
    }
}

/// How to evaluate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSpec {
    /// Test episodes per row and setting.
    pub episodes: u32,
    /// Seed of the first episode (`seed + k` for episode `k`).
    pub seed: u64,
    /// Noise standard deviation (5% of the action's maximum magnitude).
    #[serde(serialize_with = "crate::config::f32_shortest")]
    pub noise_std: f32,
    /// Sample actions instead of the deterministic ones.
    pub stochastic: bool,
}

impl Default for EvalSpec {
    fn default() -> Self {
        Self { episodes: 50, seed: 1000, noise_std: 0.05, stochastic: false }
    }
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The method, `human-only` or `ai-only`.
    pub row: String,
    /// The noise setting.
    pub noise: Noise,
    /// Episodes.
    pub episodes: u32,
    /// Share of episodes ending within 5 m of the target.
    pub success_rate: Option<f64>,
    /// Mean return.
    pub return_mean: f64,
    /// Std of the return.
    pub return_std: f64,
    /// Mean driving distance, m.
    pub distance_mean_m: Option<f64>,
    /// Mean length of the successful episodes, steps.
    pub survival_steps: Option<f64>,
    /// Mean smoothness.
    pub smoothness: f64,
    /// Mean σ_h over all steps (methods with σ_h).
    pub sigma_h: Option<f64>,
    /// Mean `S_human`.
    pub s_human: Option<f64>,
    /// Mean `S_ai`.
    pub s_ai: Option<f64>,
    /// Mean human weight in the executed action (ULA's `λ`, UNA's fused
    /// component's `σ_k² / (σ_k² + σ_h²)`); absent in files written before it.
    #[serde(default)]
    pub human_weight: Option<f64>,
    /// The episodes.
    #[serde(skip)]
    pub results: Vec<RolloutResult>,
}

fn finite_mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.filter(|x| x.is_finite()).fold((0.0, 0u32), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / f64::from(n))
}

impl Row {
    /// Summarises episodes.
    #[must_use]
    pub fn from_results(row: &str, noise: Noise, results: Vec<RolloutResult>) -> Self {
        let n = results.len().max(1) as f64;
        let return_mean = results.iter().map(|r| r.episode_return).sum::<f64>() / n;
        let return_std = (results.iter().map(|r| (r.episode_return - return_mean).powi(2)).sum::<f64>() / n).sqrt();
        let has_success = results.iter().any(|r| r.success.is_some());
        let success_rate = has_success.then(|| results.iter().filter(|r| r.success == Some(true)).count() as f64 / n);
        let steps = results.iter().flat_map(|r| r.log.iter());
        Self {
            row: row.to_owned(),
            noise,
            episodes: results.len() as u32,
            success_rate,
            return_mean,
            return_std,
            distance_mean_m: finite_mean(results.iter().filter_map(|r| r.distance_m)),
            survival_steps: finite_mean(results.iter().filter(|r| r.success == Some(true)).map(|r| f64::from(r.steps))),
            smoothness: results.iter().map(|r| r.smoothness).sum::<f64>() / n,
            sigma_h: finite_mean(steps.clone().map(|s| f64::from(s.sigma_h))),
            s_human: finite_mean(steps.clone().map(|s| f64::from(s.s_human))),
            s_ai: finite_mean(steps.clone().map(|s| f64::from(s.s_ai))),
            human_weight: finite_mean(steps.map(|s| f64::from(s.human_weight))),
            results,
        }
    }
}

/// Runs `spec.episodes` episodes of each row (the method, human-only where
/// there is a human, AI-only) under `noise`.
///
/// # Errors
/// When a row's action is NaN or infinite at some step (a network or a
/// human policy gone bad): which row, episode seed and step.
pub fn evaluate<E: Env>(
    env: &mut E,
    agent: &mut Agent,
    mut human: Option<&mut dyn Policy>,
    method_name: &str,
    noise: Noise,
    spec: &EvalSpec,
) -> Result<Vec<Row>, EvalError>
where
    E::Info: EpisodeInfo,
{
    let opts = RolloutOptions {
        stochastic: spec.stochastic,
        human_noise: if noise.human() { spec.noise_std } else { 0.0 },
        ai_noise: if noise.ai() { spec.noise_std } else { 0.0 },
        keep_steps: true,
    };
    let uses_human = agent.method().has_human();
    let mut rows = Vec::new();
    let mut shared = Vec::new();
    let mut ai = Vec::new();
    let mut alone = Vec::new();
    let finite = |row: &str, r: RolloutResult, seed: u64| match r.non_finite_step {
        Some(step) => Err(EvalError::NonFinite { row: row.to_owned(), noise, step, seed }),
        None => Ok(r),
    };
    for k in 0..spec.episodes {
        let seed = spec.seed.wrapping_add(u64::from(k));
        let h = if uses_human { human.as_deref_mut() } else { None };
        shared.push(finite(method_name, rollout(env, Driver::Shared(agent, h), seed, opts), seed)?);
        let h = if uses_human { human.as_deref_mut() } else { None };
        ai.push(finite("ai-only", rollout(env, Driver::Ai(agent, h), seed, opts), seed)?);
        if let Some(h) = human.as_deref_mut() {
            alone.push(finite("human-only", rollout(env, Driver::Human(h), seed, opts), seed)?);
        }
    }
    rows.push(Row::from_results(method_name, noise, shared));
    if human.is_some() {
        rows.push(Row::from_results("human-only", noise, alone));
    }
    rows.push(Row::from_results("ai-only", noise, ai));
    Ok(rows)
}

fn pct(x: Option<f64>) -> String {
    x.map_or("–".into(), |v| format!("{:.0}%", 100.0 * v))
}

fn num(x: Option<f64>, digits: usize) -> String {
    x.map_or("–".into(), |v| format!("{v:.digits$}"))
}

/// The rows as a Markdown table.
#[must_use]
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| row | noise | success | return | distance m | survival steps | smoothness | σ_h | S-Human | S-AI | human weight |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {:.1} ± {:.1} | {} | {} | {:.3} | {} | {} | {} | {} |\n",
            r.row,
            r.noise.as_str(),
            pct(r.success_rate),
            r.return_mean,
            r.return_std,
            num(r.distance_mean_m, 1),
            num(r.survival_steps, 0),
            r.smoothness,
            num(r.sigma_h, 3),
            num(r.s_human, 3),
            num(r.s_ai, 3),
            num(r.human_weight, 2),
        ));
    }
    s
}

/// Writes the per-step log of every row (`row,noise,episode,step,v_ai,v_h,sigma_h,s_human,s_ai,human_weight,x_m,y_m`,
/// the AI's σ_k as one column per component `sigma_k_0, …`, then
/// `trust_delta,trust_d`) as CSV to `w`. A row without σ_k (the human
/// alone) leaves those cells blank.
///
/// # Errors
/// When `w` cannot be written.
pub fn write_steps(w: &mut dyn Write, rows: &[Row]) -> std::io::Result<()> {
    let k = rows.iter().flat_map(|r| &r.results).flat_map(|res| &res.log).map(|s| s.sigma_k.len()).max().unwrap_or(0).max(1);
    let sigma_k: Vec<String> = (0..k).map(|i| format!("sigma_k_{i}")).collect();
    writeln!(w, "row,noise,episode,step,v_ai,v_h,sigma_h,s_human,s_ai,human_weight,x_m,y_m,{},trust_delta,trust_d", sigma_k.join(","))?;
    let f = |x: f32| if x.is_finite() { format!("{x:.6}") } else { String::new() };
    let m = |x: f32| if x.is_finite() { format!("{x:.3}") } else { String::new() };
    for r in rows {
        for (e, res) in r.results.iter().enumerate() {
            for (t, s) in res.log.iter().enumerate() {
                writeln!(
                    w,
                    "{},{},{e},{t},{},{},{},{},{},{},{},{},{},{},{}",
                    r.row,
                    r.noise.name(),
                    f(s.v_ai),
                    f(s.v_h),
                    f(s.sigma_h),
                    f(s.s_human),
                    f(s.s_ai),
                    f(s.human_weight),
                    m(s.x_m),
                    m(s.y_m),
                    (0..k).map(|i| s.sigma_k.get(i).map_or(String::new(), |x| format!("{x:.5}"))).collect::<Vec<_>>().join(","),
                    f(s.trust_delta),
                    f(s.trust_d)
                )?;
            }
        }
    }
    w.flush()
}

/// Writes one CSV line per evaluation episode to `w`: row, noise, episode,
/// return, success, distance, steps, smoothness (the Fig. 9 box plots read it).
///
/// # Errors
/// When `w` cannot be written.
pub fn write_episodes(w: &mut dyn Write, rows: &[Row]) -> std::io::Result<()> {
    writeln!(w, "row,noise,episode,return,success,distance_m,steps,smoothness")?;
    for r in rows {
        for (e, res) in r.results.iter().enumerate() {
            let success = res.success.map_or(String::new(), |s| u8::from(s).to_string());
            let distance = res.distance_m.map_or(String::new(), |d| format!("{d:.3}"));
            writeln!(
                w,
                "{},{},{e},{:.6},{success},{distance},{},{:.6}",
                r.row,
                r.noise.name(),
                res.episode_return,
                res.steps,
                res.smoothness
            )?;
        }
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used)]
    use super::*;

    #[test]
    fn the_noise_std_reads_back_as_written_in_json_files() {
        // eval.json goes through serde_json::Value, which widens an f32.
        let v = serde_json::to_value(EvalSpec::default()).expect("json");
        assert_eq!(v["noise_std"].as_f64(), Some(0.05), "{v}");
        let back: EvalSpec = serde_json::from_value(v).expect("reads back");
        assert_eq!(back, EvalSpec::default());
    }

    /// A human policy gone bad: NaN from its third step on.
    struct NanAfter(u32);

    impl Policy for NanAfter {
        fn reset(&mut self, _seed: u64) {
            self.0 = 0;
        }
        fn act(&mut self, _obs: &[f32]) -> [f32; 2] {
            self.0 += 1;
            if self.0 > 2 { [f32::NAN; 2] } else { [0.1; 2] }
        }
    }

    #[test]
    fn an_evaluation_whose_action_turns_nan_is_an_error_naming_the_row_episode_and_step() {
        let device = crate::train::device::training_device();
        let cfg = crate::train::SacConfig { hidden: 16, ..crate::train::SacConfig::default() };
        let mut agent = Agent::new(3, 1, cfg, 1, &device);
        let mut env = crate::env::pendulum::Pendulum::new();
        let spec = EvalSpec { episodes: 2, ..EvalSpec::default() };
        let rows = evaluate(&mut env, &mut agent, None, "sac", Noise::None, &spec).expect("a sound agent evaluates");
        assert!(rows.iter().all(|r| r.results.iter().all(|e| e.non_finite_step.is_none())));
        let mut bad = NanAfter(0);
        let e = evaluate(&mut env, &mut agent, Some(&mut bad), "sac", Noise::None, &spec).expect_err("refused");
        assert_eq!(e.to_string(), "human-only (none): the action is NaN or infinite at step 2 of the evaluation episode with seed 1000");
    }
}
