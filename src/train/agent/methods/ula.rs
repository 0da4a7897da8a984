//! `ula-sac`: linear arbitration (Eq. 44) with the same return-variance
//! estimator and σ_h as UNA: `a = λ ⊙ a_h + (1 − λ) ⊙ a_ai` with
//! `λ_j = σ_ai,j² / (σ_ai,j² + σ_h²)`, when acting and at `s'` in the TD
//! target. Its actor trains with SAC's loss; σ_h's statistics and `V̄_h`
//! come from the batch at `s'`.

use burn::tensor::Tensor;

use super::{Acting, AtNext, Rule, sac};
use crate::train::agent::{Acted, Agent};
use crate::train::estimator::note_sigma;
use crate::train::ops::{component, to_vec};
use crate::train::sac::UpdateStats;
use crate::train::threads::Jobs;

/// ULA-SAC.
pub(in crate::train) struct Ula;

impl Rule for Ula {
    fn uses_uncertainty(&self) -> bool {
        true
    }

    fn act(&self, agent: &mut Agent, x: Acting<'_>) -> Acted {
        let Acting { state, m, h, opts } = x;
        let d = agent.act_dim;
        let a = sac::ai_action(agent, &m, opts);
        let a_ai = to_vec(a.clone());
        let mut out = Acted { ai_action: a_ai.clone(), ..Acted::default() };
        let a_h = agent.plain_matrix(h, 1, d);
        let (mut hg, v_ai, v_h) = agent.human_gaussian(&state, a.clone(), a_h.clone());
        if let Some(t) = agent.apply_trust(&mut hg, &state, a, a_h) {
            (out.trust_delta, out.trust_d) = (to_vec(t.delta)[0], to_vec(t.d)[0]);
        }
        let var_h = to_vec(hg.var)[0];
        let var_ai = to_vec(component(&m.log_std, 0).mul_scalar(2.0).exp());
        out.lambda = var_ai.iter().map(|v| v / (v + var_h)).collect();
        out.action = (0..d).map(|j| out.lambda[j] * h[j] + (1.0 - out.lambda[j]) * a_ai[j]).collect();
        out.human_weight = out.lambda.iter().sum::<f32>() / d as f32;
        out.replay_action.clone_from(&out.action);
        out.sigma_h = var_h.sqrt();
        out.v_ai = to_vec(v_ai)[0];
        out.v_h = to_vec(v_h)[0];
        out
    }

    fn executed_next(
        &self,
        agent: &mut Agent,
        x: &AtNext,
        a_ai: Tensor<2>,
        log_std: Tensor<2>,
        stats: &mut UpdateStats,
        jobs: &Jobs,
    ) -> Tensor<2> {
        let Some(a_h) = x.human_next.clone() else { return a_ai };
        let (mut hg, v_ai, v_h) = agent.human_gaussian_on(&x.next, a_ai.clone(), a_h.clone(), jobs);
        if let Some(t) = agent.apply_trust(&mut hg, &x.next, a_ai.clone(), a_h.clone()) {
            agent.note_trust(stats, &t);
        }
        note_sigma(stats, &hg.var, &v_ai, &v_h, &agent.shared.sigma_h);
        agent.note_scale(&v_h);
        let var_ai = log_std.mul_scalar(2.0).exp();
        let lambda = var_ai.clone().div(var_ai.add(hg.var));
        lambda.clone().mul(a_h).add(lambda.neg().add_scalar(1.0).mul(a_ai))
    }
}
