//! Quality-aware arbitration, trust (SPEC.md "Beyond the paper"), off by
//! default: where the twin critics agree that the AI's action is better
//! than the human's by more than they disagree, the human's σ_h² grows by
//! `exp(κ·d)`; where they agree the human's is better, it shrinks. It acts
//! on Eq. 22's clamped σ_h² of every method with σ_h (`una-sac`, `una-k1`,
//! `ula-sac`), at acting time and at `s`, `s'` in updates
//! (`Agent::apply_trust`); at `κ = 0` nothing is computed.

use burn::tensor::Tensor;

use super::estimator::Estimator;
use super::mixture::SigmaHConfig;
use super::ops::{mean_of, to_vec};
use super::sac::UpdateStats;

/// Trust at a batch of states (SPEC.md "Beyond the paper: quality-aware
/// arbitration"): the evidence `Δ` that the AI's action is better than the
/// human's, the same in units of the critics' doubt (`d`), and the mean
/// twin disagreement that moves `D̄`.
pub(super) struct TrustAt {
    /// `Δ(s)`, `[N, 1]`.
    pub(super) delta: Tensor<2>,
    /// `d = clip(Δ / D̄, −3, 3)`, `[N, 1]`.
    pub(super) d: Tensor<2>,
    /// The batch's mean `|Q1 − Q2|` at both points.
    pub(super) disagreement: f64,
}

impl Estimator {
    /// Trust at `state` for the AI's actions `a_ai` and the human's `a_h`
    /// (`[N, d]` each), with the running disagreement `D̄ = scale`.
    pub(super) fn trust_at(&self, state: &Tensor<2>, a_ai: Tensor<2>, a_h: Tensor<2>, scale: Option<f64>) -> TrustAt {
        let (q1, q2) = self.critic.forward(Tensor::cat(vec![state.clone(), state.clone()], 0), Tensor::cat(vec![a_ai, a_h], 0));
        let (delta, disagreement) = trust_evidence(q1.detach(), q2.detach());
        TrustAt { d: trust_units(delta.clone(), scale), delta, disagreement }
    }
}

/// `Δ = [Q_lo(s,a_ai) − Q_hi(s,a_h)]₊ − [Q_lo(s,a_h) − Q_hi(s,a_ai)]₊`
/// from the twin critics' values at `[the AI's rows; the human's rows]`
/// (`[2N, 1]` each; `Q_lo`, `Q_hi` their minimum and maximum): evidence
/// counted only where both critics agree by more than they disagree.
/// Returns `Δ` (`[N, 1]`) and the mean `|Q1 − Q2|` over all `2N` rows.
#[must_use]
pub fn trust_evidence(q1: Tensor<2>, q2: Tensor<2>) -> (Tensor<2>, f64) {
    let n = q1.dims()[0] / 2;
    let disagreement = mean_of(&to_vec(q1.clone().sub(q2.clone()).abs()));
    let (lo, hi) = (q1.clone().min_pair(q2.clone()), q1.max_pair(q2));
    let (lo_ai, lo_h) = (lo.clone().slice([0..n, 0..1]), lo.slice([n..2 * n, 0..1]));
    let (hi_ai, hi_h) = (hi.clone().slice([0..n, 0..1]), hi.slice([n..2 * n, 0..1]));
    (lo_ai.sub(hi_h).clamp_min(0.0).sub(lo_h.sub(hi_ai).clamp_min(0.0)), disagreement)
}

/// `d = clip(Δ / D̄, −3, 3)`, and 0 where there is no `D̄` yet (before the
/// first update) or it is 0.
#[must_use]
pub fn trust_units(delta: Tensor<2>, scale: Option<f64>) -> Tensor<2> {
    match scale {
        // Checked as the f32 it is divided by (a tiny D̄ is 0 there).
        Some(s) if (s as f32) > 0.0 && (s as f32).is_finite() => delta.div_scalar(s as f32).clamp(-3.0, 3.0),
        _ => delta.zeros_like(),
    }
}

/// Trust's σ_h²: `clamp(var · exp(κ·d))` with the clamps of Eq. 22
/// (`var` is Eq. 22's clamped σ_h², `[N, 1]`).
#[must_use]
pub fn trusted_variance(var: Tensor<2>, d: Tensor<2>, kappa: f32, cfg: &SigmaHConfig) -> Tensor<2> {
    var.mul(d.mul_scalar(kappa).exp()).clamp(cfg.sigma_min * cfg.sigma_min, cfg.sigma_max * cfg.sigma_max)
}

/// Adds the means of `Δ` and `d` of a batch to `stats`.
pub(super) fn note_trust(stats: &mut UpdateStats, trust: &TrustAt) {
    stats.trust_delta = Some(mean_of(&to_vec(trust.delta.clone())));
    stats.trust_d = Some(mean_of(&to_vec(trust.d.clone())));
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Tensor};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::train::device::training_device;
    use crate::train::mixture::human_variance;

    fn column(v: &[f32], device: &Device) -> Tensor<2> {
        Tensor::<1>::from_floats(v, device).reshape([v.len(), 1])
    }

    /// `Δ` and the disagreement for one state from the twins at the AI's
    /// action and at the human's.
    fn evidence(ai: (f32, f32), h: (f32, f32), device: &Device) -> (f32, f64) {
        let (delta, dis) = trust_evidence(column(&[ai.0, h.0], device), column(&[ai.1, h.1], device));
        (to_vec(delta)[0], dis)
    }

    #[test]
    fn at_kappa_zero_sigma_h_is_eq_22_bit_for_bit() {
        let device = training_device();
        let cfg = SigmaHConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 1000;
        let draw = |rng: &mut ChaCha8Rng, lo: f32, hi: f32| (0..n).map(|_| rng.random_range(lo..hi)).collect::<Vec<f32>>();
        let (v_h, v_ai, d) = (draw(&mut rng, 0.0, 5.0), draw(&mut rng, 0.0, 5.0), draw(&mut rng, -3.0, 3.0));
        for scale in [None, Some(0.7), Some(2.5)] {
            let eq22 = human_variance(column(&v_h, &device), column(&v_ai, &device), scale, &cfg);
            let trusted = trusted_variance(eq22.clone(), column(&d, &device), 0.0, &cfg);
            let (a, b) = (to_vec(eq22), to_vec(trusted));
            assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "κ = 0 changed σ_h² (scale {scale:?})");
        }
    }

    #[test]
    fn the_evidence_counts_only_where_both_critics_agree_by_more_than_they_disagree() {
        let device = training_device();
        // The AI's action better by 2 with the twins 0.5 apart at each point.
        let (delta, dis) = evidence((3.0, 3.5), (1.0, 0.5), &device);
        assert!((delta - 2.0).abs() < 1e-6 && (dis - 0.5).abs() < 1e-9, "Δ {delta}, disagreement {dis}");
        // The human's better: the same evidence, negative.
        assert!((evidence((1.0, 0.5), (3.0, 3.5), &device).0 + 2.0).abs() < 1e-6);
        // Inside the twins' band (the two intervals overlap): none.
        for (ai, h) in [((1.0, 2.0), (1.5, 3.0)), ((1.0, 2.0), (1.0, 2.0)), ((0.0, 4.0), (1.0, 2.0))] {
            assert_eq!(evidence(ai, h, &device).0, 0.0, "{ai:?} against {h:?}");
        }
    }

    #[test]
    fn d_is_zero_before_the_first_update_and_where_the_critics_never_disagree() {
        let device = training_device();
        let delta = column(&[2.0, -1.0, 0.0, 50.0], &device);
        assert_eq!(to_vec(trust_units(delta.clone(), None)), vec![0.0; 4], "no D̄ yet");
        assert_eq!(to_vec(trust_units(delta.clone(), Some(0.0))), vec![0.0; 4], "D̄ = 0");
        assert_eq!(to_vec(trust_units(delta, Some(2.0))), vec![1.0, -0.5, 0.0, 3.0], "Δ / D̄, clipped at 3");
    }

    #[test]
    fn sigma_h_never_falls_as_the_humans_value_falls_at_fixed_variance() {
        let device = training_device();
        let cfg = SigmaHConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..200 {
            let ai = (rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
            let h0: (f32, f32) = (rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
            let (var, kappa, scale) = (rng.random_range(0.01..1.0f32), rng.random_range(0.1..4.0f32), rng.random_range(0.05..2.0));
            let mut last = 0.0f32;
            // Q(s, a_h) falls in steps; both twins move together.
            for step in 0..40 {
                let c = step as f32 * 0.5;
                let (delta, _) = trust_evidence(column(&[ai.0, h0.0 - c], &device), column(&[ai.1, h0.1 - c], &device));
                let d = trust_units(delta, Some(scale));
                let s2 = to_vec(trusted_variance(column(&[var], &device), d, kappa, &cfg))[0];
                assert!(s2 >= last, "σ_h² fell from {last} to {s2} as Q(s, a_h) fell by {c}");
                last = s2;
            }
        }
    }
}
