//! Soft Actor-Critic's settings (Haarnoja et al. 2018; the paper's Section
//! IV), shared by every method, and what an update reports. The agent that
//! uses them is [`super::agent::Agent`].

use serde::{Deserialize, Serialize};

/// Every SAC hyper-parameter; the defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden units per layer (two layers).
    pub hidden: usize,
    /// Discount.
    pub gamma: f32,
    /// Polyak rate of the target critics.
    pub tau: f32,
    /// Adam learning rate (actor, critics, temperature).
    pub learning_rate: f64,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Replay capacity.
    pub replay_capacity: usize,
    /// Environment steps with uniform random actions before learning starts.
    pub learning_starts: usize,
    /// Gradient updates per environment step (update-to-data ratio).
    pub updates_per_step: usize,
    /// Initial temperature α.
    pub initial_alpha: f32,
    /// Entropy target; `None` = `−dim(action)`.
    pub target_entropy: Option<f32>,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: 256,
            gamma: 0.99,
            tau: 0.005,
            learning_rate: 3e-4,
            batch_size: 256,
            replay_capacity: 100_000,
            learning_starts: 5_000,
            updates_per_step: 1,
            initial_alpha: 1.0,
            target_entropy: None,
        }
    }
}

/// Losses, temperatures and shared-control statistics of one update.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct UpdateStats {
    /// Twin critic loss (sum of both MSEs).
    #[serde(deserialize_with = "f64_or_nan")]
    pub critic_loss: f64,
    /// Actor loss.
    #[serde(deserialize_with = "f64_or_nan")]
    pub actor_loss: f64,
    /// Temperature loss.
    #[serde(deserialize_with = "f64_or_nan")]
    pub alpha_loss: f64,
    /// Mean of the α_k after the update.
    #[serde(deserialize_with = "f64_or_nan")]
    pub alpha: f64,
    /// Policy entropy estimate `−E[log π]`.
    #[serde(deserialize_with = "f64_or_nan")]
    pub entropy: f64,
    /// Loss of the variance estimator (moment, variance-TD or ensemble).
    #[serde(deserialize_with = "f64_or_nan")]
    pub variance_loss: f64,
    /// Every α_k.
    pub alphas: Vec<f64>,
    /// Mean mixture weights `w` over the batch (UNA-SAC).
    pub weights: Vec<f64>,
    /// Mean σ_h over the batch (methods with σ_h).
    #[serde(deserialize_with = "f64_or_nan")]
    pub sigma_h: f64,
    /// Share of the batch where σ_h sits at its lower clamp.
    #[serde(deserialize_with = "f64_or_nan")]
    pub sigma_h_at_min: f64,
    /// Share at the upper clamp.
    #[serde(deserialize_with = "f64_or_nan")]
    pub sigma_h_at_max: f64,
    /// Mean `V_ai`.
    #[serde(deserialize_with = "f64_or_nan")]
    pub v_ai: f64,
    /// Mean `V_h`.
    #[serde(deserialize_with = "f64_or_nan")]
    pub v_h: f64,
    /// Share of the batch where `V_ai` is 0 (`Var` clamped at 0).
    #[serde(deserialize_with = "f64_or_nan")]
    pub v_ai_zero: f64,
    /// Share of the batch where `V_h` is 0.
    #[serde(deserialize_with = "f64_or_nan")]
    pub v_h_zero: f64,
    /// Mean `σ_k` per component of the actor at the batch states (pre-squash).
    pub sigma_k: Vec<f64>,
    /// Trust's mean `Δ` over the batch (none at `κ = 0`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trust_delta: Option<f64>,
    /// Trust's mean `d`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trust_d: Option<f64>,
}

/// Why an update failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum UpdateError {
    /// A loss became NaN or infinite.
    #[error("the {what} loss is {value} at update {update}")]
    NonFinite {
        /// Which loss.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The update number.
        update: u64,
    },
}

/// Reads an `f64` that JSON wrote as `null` (serde_json writes NaN and
/// infinities as `null`) back as NaN.
///
/// # Errors
/// When the value is neither a number nor null.
pub fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}
