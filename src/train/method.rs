//! The methods of the paper by name, and their settings (SPEC.md
//! "Baselines"): which actor, which arbitration, which uncertainty
//! estimator. What each method does is in [`super::agent::methods`], which also
//! answers what each one needs (`Method::uses_uncertainty` and the like).

use serde::{Deserialize, Serialize};

use super::mixture::SigmaHConfig;

/// A training method (`una train --method …`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Soft Actor-Critic alone, no human.
    #[default]
    Sac,
    /// UNA-SAC: Gaussian-mixture actor, nonlinear arbitration with the human.
    UnaSac,
    /// UNA-SAC with one component (the paper's "UNA K=1").
    UnaK1,
    /// Linear arbitration with the same uncertainty and σ_h (Eq. 44).
    UlaSac,
    /// Value-guided shared autonomy (Reddy et al. 2018).
    HilSac,
    /// Residual policy learning on the human's action (Schaff & Walter 2020).
    RplSac,
}

/// Every method, in the paper's order.
pub const METHODS: [Method; 6] = [Method::UnaSac, Method::UnaK1, Method::UlaSac, Method::HilSac, Method::RplSac, Method::Sac];

impl Method {
    /// The name on the command line and in files.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Sac => "sac",
            Self::UnaSac => "una-sac",
            Self::UnaK1 => "una-k1",
            Self::UlaSac => "ula-sac",
            Self::HilSac => "hil-sac",
            Self::RplSac => "rpl-sac",
        }
    }

    /// Parses a method name.
    ///
    /// # Errors
    /// When the name is not a method; the message lists them.
    pub fn parse(name: &str) -> Result<Self, NameError> {
        METHODS.into_iter().find(|m| m.as_str() == name).ok_or_else(|| NameError::Method(name.to_owned()))
    }

    /// Whether the method shares control with a human.
    #[must_use]
    pub fn has_human(self) -> bool {
        self != Self::Sac
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A method or estimator name that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// Not a method; the message lists them.
    #[error("unknown method '{0}' (one of {names})", names = method_names())]
    Method(String),
    /// Not an uncertainty estimator.
    #[error("unknown uncertainty estimator '{0}' (one of moment, ensemble, double-q, variance-td)")]
    Uncertainty(String),
}

/// The methods' names, in the paper's order, comma-separated.
fn method_names() -> String {
    METHODS.map(Method::as_str).join(", ")
}

/// The return-variance estimator (`--uncertainty`, SPEC.md "Critics and the
/// moment network").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Uncertainty {
    /// `M − Q̂²` from a second-moment network (Eq. 16–19).
    #[default]
    Moment,
    /// Variance across an ensemble of critics.
    Ensemble,
    /// `(Q1 − Q2)² / 2`.
    DoubleQ,
    /// A network trained on the squared TD error (Sherstan et al. 2018).
    VarianceTd,
}

impl Uncertainty {
    /// Parses an estimator name.
    ///
    /// # Errors
    /// When the name is not an estimator.
    pub fn parse(name: &str) -> Result<Self, NameError> {
        match name {
            "moment" => Ok(Self::Moment),
            "ensemble" => Ok(Self::Ensemble),
            "double-q" => Ok(Self::DoubleQ),
            "variance-td" => Ok(Self::VarianceTd),
            _ => Err(NameError::Uncertainty(name.to_owned())),
        }
    }

    /// The name on the command line.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Moment => "moment",
            Self::Ensemble => "ensemble",
            Self::DoubleQ => "double-q",
            Self::VarianceTd => "variance-td",
        }
    }
}

/// The settings of shared control, for every method that has a human.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SharedControlConfig {
    /// Mixture components `K` of UNA-SAC's actor.
    pub components: usize,
    /// The return-variance estimator.
    pub uncertainty: Uncertainty,
    /// Critics in the `ensemble` estimator.
    pub ensemble_size: usize,
    /// The human variance σ_h.
    pub sigma_h: SigmaHConfig,
    /// HIL-SAC: candidate actions sampled from the actor.
    pub hil_policy_samples: usize,
    /// HIL-SAC: candidate actions uniform in the action box.
    pub hil_uniform_samples: usize,
    /// HIL-SAC: the value tolerance `α_tol` of the feasible set.
    pub hil_tolerance: f32,
    /// RPL-SAC: the residual penalty `λ_res` in `r − λ_res‖δ‖²`.
    pub residual_penalty: f32,
    /// Trust's `κ` (`una-sac`, `una-k1`, `ula-sac`): σ_h² grows by
    /// `exp(κ·d)` with `d` the critics' evidence that the AI's action is
    /// better than the human's. 0, the default, is the paper's σ_h; it is
    /// then left out of `config.json`, as in runs from before trust.
    #[serde(skip_serializing_if = "crate::config::is_zero_f32")]
    pub trust: f32,
    /// The share `ε` of training episodes that probe the AI's own action
    /// (the same methods): it drives alone, the corrector is off, the
    /// episode is tagged `probe`. 0 (the default) draws nothing and is left
    /// out of `config.json`.
    #[serde(skip_serializing_if = "crate::config::is_zero_f64")]
    pub probe_share: f64,
}

impl SharedControlConfig {
    /// Refuses a trust or probe setting that is out of range or given to a
    /// method whose arbitration has no σ_h.
    ///
    /// # Errors
    /// [`TrustError`] naming the setting and its value.
    pub fn check_trust(&self, method: Method) -> Result<(), TrustError> {
        if !(self.trust.is_finite() && self.trust >= 0.0) {
            return Err(TrustError::Kappa(self.trust));
        }
        if !(0.0..=1.0).contains(&self.probe_share) {
            return Err(TrustError::ProbeShare(self.probe_share));
        }
        if (self.trust > 0.0 || self.probe_share > 0.0) && !method.uses_uncertainty() {
            return Err(TrustError::Method(method));
        }
        Ok(())
    }
}

/// A trust or probe setting that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrustError {
    /// `κ` is negative or not a number.
    #[error("trust κ = {0} must be a finite number ≥ 0")]
    Kappa(f32),
    /// `ε` is outside `[0, 1]`.
    #[error("probe share ε = {0} must be between 0 and 1")]
    ProbeShare(f64),
    /// The method's arbitration has no σ_h.
    #[error("trust and probes are settings of una-sac, una-k1 and ula-sac (whose arbitration uses σ_h), not of {0}")]
    Method(Method),
}

impl Default for SharedControlConfig {
    fn default() -> Self {
        Self {
            components: 3,
            uncertainty: Uncertainty::Moment,
            ensemble_size: 5,
            sigma_h: SigmaHConfig::default(),
            hil_policy_samples: 16,
            hil_uniform_samples: 16,
            hil_tolerance: 0.3,
            residual_penalty: 0.1,
            trust: 0.0,
            probe_share: 0.0,
        }
    }
}
