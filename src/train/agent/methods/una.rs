//! `una-sac` and `una-k1`: nonlinear arbitration (SPEC.md "Nonlinear
//! arbitration", "Losses"). The executed action is a sample of `π_NA`, the
//! product of the AI's mixture and the human's Gaussian `π_h` (Eq. 24–29,
//! 39–41), when acting and at `s'` in the TD target; the actor trains every
//! component on `log π_NA` of its own sample and the weights on the exact
//! expectation over components (Eq. 30–33, [`crate::train::losses::una_actor_objective`]),
//! with σ_h at `s` from the networks as they were before the update.

use burn::tensor::Tensor;

use super::{Acting, ActorLoss, AtNext, Rule};
use crate::train::agent::grads::{ActorStep, ActorStepped, loss_and_grads, twin_min_for_actor};
use crate::train::agent::{Acted, Agent};
use crate::train::estimator::{SigmaAi, SigmaJob, note_sigma};
use crate::train::losses::una_actor_objective;
use crate::train::method::SharedControlConfig;
use crate::train::mixture::{HumanGaussian, Mixture, arbitration_log_prob, atanh_clipped, human_variance, tanh_correction};
use crate::train::nets::TwinCritic;
use crate::train::ops::{argmax_rows, component_stds, one_hot, pick, to_vec};
use crate::train::sac::UpdateStats;
use crate::train::threads::{Jobs, Pending};

/// UNA-SAC, with the configured components or one (`una-k1`).
pub(in crate::train) struct Una {
    /// `una-k1`: one component whatever the configuration says.
    pub one_component: bool,
}

impl Rule for Una {
    fn uses_uncertainty(&self) -> bool {
        true
    }

    fn components(&self, shared: &SharedControlConfig) -> usize {
        if self.one_component { 1 } else { shared.components.max(1) }
    }

    fn actor_loss(&self) -> ActorLoss {
        ActorLoss::Una
    }

    fn act(&self, agent: &mut Agent, x: Acting<'_>) -> Acted {
        let Acting { state, mut m, h, opts } = x;
        let (d, plain) = (agent.act_dim, agent.plain.clone());
        let an = opts.ai_noise > 0.0;
        let mut out = Acted::default();
        let [_, k, _] = m.mean.dims();
        if an {
            // AN on the component means, in action space.
            let n = agent.noise(k, d, opts.ai_noise).reshape([1, k, d]);
            m.mean = atanh_clipped(m.mean.clone().tanh().add(n).reshape([k, d])).reshape([1, k, d]);
        }
        let mut a_ai = agent.ai_sample(&m, opts.deterministic).tanh();
        if an {
            a_ai = a_ai.add(agent.noise(1, d, opts.ai_noise)).clamp(-1.0, 1.0);
        }
        out.ai_action = to_vec(a_ai.clone());
        let a_h = agent.plain_matrix(h, 1, d);
        let (mut hg, v_ai, v_h) = agent.human_gaussian(&state, a_ai.clone(), a_h.clone());
        if let Some(t) = agent.apply_trust(&mut hg, &state, a_ai, a_h) {
            (out.trust_delta, out.trust_d) = (to_vec(t.delta)[0], to_vec(t.d)[0]);
        }
        let fused = m.fuse(&hg);
        let choice = if opts.deterministic { argmax_rows(fused.log_w.clone()) } else { agent.draw_components(fused.log_w.clone()) };
        let oh = one_hot(&choice, k, &plain);
        let var_h = to_vec(hg.var)[0];
        let var_k = to_vec(pick(m.log_std.clone(), oh.clone()).mul_scalar(2.0).exp());
        out.human_weight = var_k.iter().map(|v| v / (v + var_h)).sum::<f32>() / d as f32;
        let mean = pick(fused.mean.clone(), oh.clone());
        let u = if opts.deterministic { mean } else { mean.add(pick(fused.var.clone().sqrt(), oh).mul(agent.normal_on(&plain, 1))) };
        out.action = to_vec(u.tanh());
        out.replay_action.clone_from(&out.action);
        out.sigma_h = var_h.sqrt();
        out.v_ai = to_vec(v_ai)[0];
        out.v_h = to_vec(v_h)[0];
        out.weights = to_vec(m.log_w.exp());
        out.fused_weights = to_vec(fused.log_w.exp());
        out
    }

    fn next_action(&self, agent: &mut Agent, x: AtNext, _stats: &mut UpdateStats, jobs: &Jobs) -> (Tensor<2>, Tensor<2>) {
        let AtNext { next, human_next, m, alphas } = x;
        let (b, d, plain) = (next.dims()[0], agent.act_dim, agent.plain.clone());
        let [_, k, _] = m.mean.dims();
        let a_h = human_next.unwrap_or_else(|| Tensor::zeros([b, d], &plain));
        let a_ai = agent.ai_sample(&m, false).tanh();
        // σ_h statistics are taken at s, in the actor loss.
        let (mut hg, _, _) = agent.human_gaussian_on(&next, a_ai.clone(), a_h.clone(), jobs);
        let _ = agent.apply_trust(&mut hg, &next, a_ai, a_h);
        let fused = m.fuse(&hg);
        let choice = agent.draw_components(fused.log_w.clone());
        let oh = one_hot(&choice, k, &plain);
        let u = pick(fused.mean.clone(), oh.clone()).add(pick(fused.var.clone().sqrt(), oh).mul(agent.normal_on(&plain, b)));
        let a = u.clone().tanh();
        let logp = arbitration_log_prob(&m, &hg, fused.log_norm.clone(), u).sub(tanh_correction(a.clone()));
        // α(s') = Σ_k w_k α_k, w detached.
        let alpha = m.log_w.exp().mul(alphas.reshape([1, k])).sum_dim(1);
        (a.detach(), logp.mul(alpha).detach())
    }
}

/// An owned σ_h-at-s job for the batch states `obs` and human actions
/// `a_h`, its draws taken now (where the agent's RNG always gave them).
pub(in crate::train) fn sigma_job(
    agent: &mut Agent,
    obs: &Tensor<2>,
    a_h: Tensor<2>,
    mixture: std::sync::mpsc::Receiver<Mixture>,
) -> SigmaJob {
    let (uniforms, normals) = agent.sample_draws(obs.dims()[0]);
    let ai = SigmaAi { mixture, estimator: agent.estimator(), obs: obs.clone().inner(), uniforms, normals };
    SigmaJob { ai, a_h: a_h.inner() }
}

/// UNA's actor step on the actor's mixture `m` at the batch states: σ_h
/// there from the networks as they were before this update (none of them
/// is assigned before the update finishes): `V(s, a_ai)` as the
/// [`sigma_job`] computes it on the helper, and `a_h`. Then the loss of
/// Eq. 30–33 and its gradients.
pub(in crate::train) fn actor_step(
    agent: &mut Agent,
    m: Mixture,
    sigma: (Pending<(Tensor<2>, Tensor<2>)>, Tensor<2>),
    step: ActorStep<'_>,
    stats: &mut UpdateStats,
) -> ActorStepped {
    let ActorStep { obs, critic, critic_fixed, variance, jobs, .. } = step;
    let (ai, a_h) = sigma;
    let state = obs.clone().inner();
    let v_h = agent.variance_of(state.clone(), a_h.clone());
    let (v_ai, a_ai) = ai.wait_or(|| (v_h.zeros_like(), a_h.zeros_like()));
    let var = human_variance(v_h.clone(), v_ai.clone(), agent.variance_scale, &agent.shared.sigma_h);
    let mut hg = HumanGaussian { u_h: atanh_clipped(a_h.clone()), var };
    if let Some(t) = agent.apply_trust(&mut hg, &state, a_ai, a_h) {
        agent.note_trust(stats, &t);
    }
    note_sigma(stats, &hg.var, &v_ai, &v_h, &agent.shared.sigma_h);
    agent.note_scale(&v_h);
    let (loss, temperature_factors) = actor_loss(agent, obs, m, critic_fixed, &hg, jobs, stats);
    let critic_target = agent.queue_after_actor(jobs, critic, variance);
    let (value, grads) = loss_and_grads(loss, &agent.actor);
    ActorStepped { value, grads, temperature_factors, critic_target }
}

/// UNA's actor loss at the batch states `obs` ([`una_actor_objective`]) on
/// the actor's mixture `m` there, with the human's Gaussian `hg` at `s`
/// (σ_h from the AI's own detached sample, computed beforehand).
fn actor_loss(
    agent: &mut Agent,
    obs: &Tensor<2>,
    m: Mixture,
    critic: &TwinCritic,
    hg: &HumanGaussian,
    jobs: &Jobs,
    stats: &mut UpdateStats,
) -> (Tensor<1>, Vec<f32>) {
    let b = obs.dims()[0];
    let k = m.mean.dims()[1];
    stats.sigma_k = component_stds(&m.log_std);
    let hg = HumanGaussian { u_h: hg.u_h.clone().autodiff(), var: hg.var.clone().autodiff() };
    let eps = agent.normal3(b, k);
    let states = obs.clone().repeat_dim(0, k);
    let q_of = |acts: Tensor<2>| twin_min_for_actor(critic, &states, acts, jobs);
    let o = una_actor_objective(&m, &hg, eps, &agent.alphas(), agent.target_entropy(), q_of);
    stats.entropy = -o.own_log_prob;
    if k > 1 {
        stats.weights = to_vec(m.log_w.detach().exp().mean_dim(0)).into_iter().map(f64::from).collect();
    }
    (o.loss, o.temperature_factors)
}
