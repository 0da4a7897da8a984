//! The densities of shared control, on tensors (SPEC.md "AI policy",
//! "Human policy", "Nonlinear arbitration"): the AI's Gaussian mixture
//! (Eq. 26–27), the human's Gaussian (Eq. 23), their product — again a
//! mixture, with fused means, variances and weights (Eq. 24–29, 39–41) —
//! and the cognition-inspired human variance σ_h² (Eq. 20–22, scale-free as
//! SPEC.md defines it). Every density lives in the pre-squash space `u`;
//! the executed action is `tanh(u)`.
//!
//! Shapes: a batch of `B` states, `K` components, `d` action dimensions.

use burn::tensor::Tensor;
use burn::tensor::activation::log_softmax;
use serde::{Deserialize, Serialize};

/// `log √(2π)`.
pub const LOG_SQRT_2PI: f32 = 0.918_938_5;

/// A batch of diagonal Gaussian mixtures.
#[derive(Debug, Clone)]
pub struct Mixture {
    /// Log mixture weights `log w_k`, `[B, K]` (normalised).
    pub log_w: Tensor<2>,
    /// Means `μ_k`, `[B, K, d]`.
    pub mean: Tensor<3>,
    /// Log standard deviations `log σ_k`, `[B, K, d]`.
    pub log_std: Tensor<3>,
}

/// The human policy `π_h = N(u_h, σ_h² I)` (constant in every loss).
#[derive(Debug, Clone)]
pub struct HumanGaussian {
    /// `u_h = atanh(clip(a_h))`, `[B, d]`.
    pub u_h: Tensor<2>,
    /// `σ_h²`, `[B, 1]` (the same for every dimension).
    pub var: Tensor<2>,
}

/// The arbitration policy `π_NA`: a mixture of the fused components.
#[derive(Debug, Clone)]
pub struct Fused {
    /// `log w̃_k`, `[B, K]`.
    pub log_w: Tensor<2>,
    /// `μ_k^NA`, `[B, K, d]`.
    pub mean: Tensor<3>,
    /// `σ_k^NA²`, `[B, K, d]`.
    pub var: Tensor<3>,
    /// `log Σ_k w_k Z_k`, `[B, 1]`.
    pub log_norm: Tensor<2>,
}

/// `log Σ exp(x)` along `dim` (kept), stable.
#[must_use]
pub fn log_sum_exp(x: Tensor<2>, dim: usize) -> Tensor<2> {
    let m = x.clone().max_dim(dim).detach();
    x.sub(m.clone()).exp().sum_dim(dim).log().add(m)
}

/// `Σ_j log(1 − a_j² + 1e-6)`, the tanh correction of a squashed density,
/// `[B, 1]` (subtract it from the pre-squash log-density).
#[must_use]
pub fn tanh_correction(action: Tensor<2>) -> Tensor<2> {
    action.square().neg().add_scalar(1.0 + 1e-6).log().sum_dim(1)
}

/// `u = atanh(clip(a, −1 + 1e-4, 1 − 1e-4))`: an action in pre-squash space.
#[must_use]
pub fn atanh_clipped(action: Tensor<2>) -> Tensor<2> {
    let a = action.clamp(-1.0 + 1e-4, 1.0 - 1e-4);
    a.clone().add_scalar(1.0).div(a.neg().add_scalar(1.0)).log().mul_scalar(0.5)
}

/// `Σ_d log N(u; μ_k, var_k)` for every component, `[B, K]`; `u` is
/// `[B, d]` (broadcast over components).
#[must_use]
pub fn component_log_prob(u: Tensor<2>, mean: Tensor<3>, var: Tensor<3>) -> Tensor<2> {
    let u = u.unsqueeze_dim::<3>(1);
    let z = u.sub(mean).square().div(var.clone()).mul_scalar(-0.5);
    let lp = z.sub(var.log().mul_scalar(0.5)).sub_scalar(LOG_SQRT_2PI);
    lp.sum_dim(2).squeeze_dim::<2>(2)
}

impl Mixture {
    /// Components' variances `σ_k²`.
    #[must_use]
    pub fn var(&self) -> Tensor<3> {
        self.log_std.clone().mul_scalar(2.0).exp()
    }

    /// `log π_ai(u|s) = log Σ_k w_k N(u; μ_k, σ_k²)`, `[B, 1]` (pre-squash).
    #[must_use]
    pub fn log_prob(&self, u: Tensor<2>) -> Tensor<2> {
        log_sum_exp(self.log_w.clone().add(component_log_prob(u, self.mean.clone(), self.var())), 1)
    }

    /// The reparameterised sample of every component from standard-normal
    /// draws `eps` (`[B, K, d]`): `u_k = μ_k + σ_k ⊙ ε_k` (Eq. 30).
    #[must_use]
    pub fn component_samples(&self, eps: Tensor<3>) -> Tensor<3> {
        self.mean.clone().add(self.log_std.clone().exp().mul(eps))
    }

    /// The product with the human's Gaussian (Eq. 24–29, 39–41).
    #[must_use]
    pub fn fuse(&self, human: &HumanGaussian) -> Fused {
        let var_k = self.var();
        let var_h = human.var.clone().unsqueeze_dim::<3>(2);
        let u_h = human.u_h.clone().unsqueeze_dim::<3>(1);
        // 1/σ_NA² = 1/σ_k² + 1/σ_h²  ⇔  σ_NA² = σ_k² σ_h² / (σ_k² + σ_h²).
        let sum = var_k.clone().add(var_h.clone());
        let var = var_k.clone().mul(var_h.clone()).div(sum.clone());
        // μ_NA = σ_NA² (μ_k/σ_k² + u_h/σ_h²) = (σ_h² μ_k + σ_k² u_h) / (σ_k² + σ_h²).
        let mean = self.mean.clone().mul(var_h).add(var_k.mul(u_h)).div(sum.clone());
        // log Z_k = log N(u_h; μ_k, σ_k² + σ_h²).
        let log_z = component_log_prob(human.u_h.clone(), self.mean.clone(), sum);
        let joint = self.log_w.clone().add(log_z);
        let log_norm = log_sum_exp(joint.clone(), 1);
        Fused { log_w: log_softmax(joint, 1), mean, var, log_norm }
    }
}

impl HumanGaussian {
    /// `log π_h(u|s)`, `[B, 1]` (pre-squash).
    #[must_use]
    pub fn log_prob(&self, u: Tensor<2>) -> Tensor<2> {
        let d = u.dims()[1] as f32;
        let var = self.var.clone();
        let sq = u.sub(self.u_h.clone()).square().sum_dim(1);
        sq.div(var.clone()).mul_scalar(-0.5).sub(var.log().mul_scalar(0.5 * d)).sub_scalar(d * LOG_SQRT_2PI)
    }
}

impl Fused {
    /// `log π_NA(u|s)` evaluated as Eq. 41's mixture, `[B, 1]` (pre-squash).
    /// The losses use the cheaper product rule
    /// ([`arbitration_log_prob`]); both agree.
    #[must_use]
    pub fn log_prob(&self, u: Tensor<2>) -> Tensor<2> {
        log_sum_exp(self.log_w.clone().add(component_log_prob(u, self.mean.clone(), self.var.clone())), 1)
    }
}

/// `log π_NA(u|s) = log π_ai(u|s) + log π_h(sg(u)|s) − log Σ_k w_k Z_k(s)`,
/// the product rule of SPEC.md "Losses" (pre-squash; Eq. 31: the action fed
/// to `π_h` is stop-gradient). `[B, 1]`.
#[must_use]
pub fn arbitration_log_prob(ai: &Mixture, human: &HumanGaussian, log_norm: Tensor<2>, u: Tensor<2>) -> Tensor<2> {
    ai.log_prob(u.clone()).add(human.log_prob(u.detach())).sub(log_norm)
}

/// The parameters of the cognition-inspired human variance (SPEC.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SigmaHConfig {
    /// `σ_ref`: the human's standard deviation when the AI is as uncertain as the human.
    pub sigma_ref: f32,
    /// `β`: how fast the human's variance falls as the AI's return variance rises.
    pub beta: f32,
    /// `δ` of Eq. 22.
    pub delta: f32,
    /// Lower clamp of `σ_h` (u-space).
    pub sigma_min: f32,
    /// Upper clamp of `σ_h` (u-space).
    pub sigma_max: f32,
    /// Rate of the running means over update batches: `V̄_h` of `V_h`, and
    /// trust's `D̄` of the twin critics' disagreement.
    pub variance_ema: f64,
}

impl Default for SigmaHConfig {
    fn default() -> Self {
        Self { sigma_ref: 0.3, beta: 1.0, delta: 1e-3, sigma_min: 0.05, sigma_max: 2.0, variance_ema: 0.01 }
    }
}

/// `σ_h²(s) = σ_ref² · v_h · exp(−β · v_ai / (v_h + δ))`, clamped to
/// `[σ_min², σ_max²]`, with `v_x = V_x / V̄_h` (Eq. 22 made scale-free).
/// `scale` is `V̄_h`; `None` (no update batch seen yet) takes `v_h = v_ai = 1`.
/// Inputs and output `[B, 1]`.
#[must_use]
pub fn human_variance(v_h: Tensor<2>, v_ai: Tensor<2>, scale: Option<f64>, cfg: &SigmaHConfig) -> Tensor<2> {
    let (vh, vai) = match scale {
        Some(s) => {
            let s = s.max(1e-12) as f32;
            (v_h.div_scalar(s), v_ai.div_scalar(s))
        }
        None => (v_h.zeros_like().add_scalar(1.0), v_ai.zeros_like().add_scalar(1.0)),
    };
    let exponent = vai.div(vh.clone().add_scalar(cfg.delta)).mul_scalar(-cfg.beta).exp();
    vh.mul(exponent).mul_scalar(cfg.sigma_ref * cfg.sigma_ref).clamp(cfg.sigma_min * cfg.sigma_min, cfg.sigma_max * cfg.sigma_max)
}

/// Whether `var` sits at the lower or upper clamp (within rounding).
#[must_use]
pub fn at_clamp(var: f32, cfg: &SigmaHConfig) -> (bool, bool) {
    let lo = cfg.sigma_min * cfg.sigma_min;
    let hi = cfg.sigma_max * cfg.sigma_max;
    (var <= lo * (1.0 + 1e-5), var >= hi * (1.0 - 1e-5))
}
