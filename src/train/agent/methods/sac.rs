//! `sac`: Soft Actor-Critic alone (Haarnoja et al. 2018), and the SAC
//! pieces the other methods build on: the AI's own action when acting, its
//! sample at `s'` for the TD target, and SAC's actor loss (Eq. 4) on two
//! cores.

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

use super::{Acting, AtNext, Rule};
use crate::train::agent::grads::{ActorPass, ActorStep, ActorStepped, AddGradients, Halves, loss_and_grads};
use crate::train::agent::{ActOptions, Acted, Agent};
use crate::train::losses::{sac_actor_loss, squashed_log_prob, temperature_factor};
use crate::train::mixture::Mixture;
use crate::train::ops::{component, component_stds, to_vec};
use crate::train::sac::UpdateStats;

/// SAC: the AI drives alone.
pub(in crate::train) struct Sac;

impl Rule for Sac {
    fn act(&self, agent: &mut Agent, x: Acting<'_>) -> Acted {
        let a_ai = to_vec(ai_action(agent, &x.m, x.opts));
        Acted { action: a_ai.clone(), replay_action: a_ai.clone(), ai_action: a_ai, ..Acted::default() }
    }
}

/// The AI's action `tanh(u)`, `u ~ π_ai` (its mean when deterministic),
/// with the evaluation's AI-side noise: `[1, d]` on the plain device.
pub(in crate::train) fn ai_action(agent: &mut Agent, m: &Mixture, opts: ActOptions) -> Tensor<2> {
    let plain = agent.plain.clone();
    let u = if opts.deterministic {
        component(&m.mean, 0)
    } else {
        component(&m.mean, 0).add(component(&m.log_std, 0).exp().mul(agent.normal_on(&plain, 1)))
    };
    let mut a = u.tanh();
    if opts.ai_noise > 0.0 {
        let d = agent.act_dim;
        a = a.add(agent.noise(1, d, opts.ai_noise)).clamp(-1.0, 1.0);
    }
    a
}

/// The AI's sample at `s'` for the TD target.
pub(in crate::train) struct NextSample {
    /// `a_ai = tanh(μ + σ ⊙ ε)`, `[B, d]`.
    pub a_ai: Tensor<2>,
    /// `log σ`, `[B, d]`.
    pub log_std: Tensor<2>,
    /// `c' = α·log π_ai(a_ai|s')`, `[B, 1]`, detached.
    pub cost: Tensor<2>,
}

/// The AI's own sample at `s'` and its entropy cost.
pub(in crate::train) fn sample_next(agent: &mut Agent, x: &AtNext) -> NextSample {
    let plain = agent.plain.clone();
    let eps = agent.normal_on(&plain, x.next.dims()[0]);
    let (mean, log_std) = (component(&x.m.mean, 0), component(&x.m.log_std, 0));
    let a_ai = mean.add(log_std.clone().exp().mul(eps.clone())).tanh();
    let logp = squashed_log_prob(eps, log_std.clone(), a_ai.clone());
    let cost = logp.mul(x.alphas.clone().reshape([1, 1])).detach();
    NextSample { a_ai, log_std, cost }
}

/// SAC's entropy statistic and temperature factor from the batch's mean
/// `log π`.
fn entropy(agent: &Agent, stats: &mut UpdateStats, logp_mean: f64) -> Vec<f32> {
    stats.entropy = -logp_mean;
    vec![temperature_factor(logp_mean, agent.target_entropy())]
}

/// SAC's actor step on the actor's pass at the batch states: the loss of
/// Eq. 4 and its gradients, on the whole batch (a batch of one row) or in
/// two halves, each half's forward and backward pass on its own core.
pub(in crate::train) fn actor_step(agent: &mut Agent, pass: ActorPass, step: ActorStep<'_>, stats: &mut UpdateStats) -> ActorStepped {
    let ActorStep { obs, critic, critic_fixed, alphas, variance, jobs } = step;
    let b = obs.dims()[0];
    match pass {
        ActorPass::Whole(m) => {
            stats.sigma_k = component_stds(&m.log_std);
            let eps = agent.normal(b);
            let alpha = alphas.reshape([1, 1]);
            let (loss, logp_sum) = sac_actor_loss(&m, critic_fixed, obs.clone(), eps, alpha, b);
            let critic_target = agent.queue_after_actor(jobs, critic, variance);
            let (value, grads) = loss_and_grads(loss, &agent.actor);
            ActorStepped { value, grads, temperature_factors: entropy(agent, stats, logp_sum / b as f64), critic_target }
        }
        ActorPass::Halves(halves) => {
            let Halves { first, second, fork } = halves;
            let (h, n) = (first.log_std.dims()[0] as f64, b as f64);
            let parts = (component_stds(&first.log_std), component_stds(&second.log_std));
            stats.sigma_k = parts.0.iter().zip(&parts.1).map(|(s1, s2)| (s1 * h + s2 * (n - h)) / n).collect();
            // Each half of the batch runs its forward pass (built on the
            // helper at the start), both critics and its backward pass on
            // its own core, and the gradients add up to the whole batch's.
            let eps = agent.normal(b);
            let alpha = alphas.reshape([1, 1]);
            let (h, sd, d) = (b / 2, obs.dims()[1], agent.act_dim);
            let (c2, o2, e2, a2) = (critic_fixed.clone(), obs.clone().slice([h..b, 0..sd]), eps.clone().slice([h..b, 0..d]), alpha.clone());
            let second_half = jobs.spawn(move || {
                let (loss, logp_sum) = sac_actor_loss(&second, &c2, o2, e2, a2, b);
                let (value, grads) = loss_and_grads(loss, &fork);
                (value, logp_sum, grads, fork)
            });
            let critic_target = agent.queue_after_actor(jobs, critic, variance);
            let (loss, logp_sum) =
                sac_actor_loss(&first, critic_fixed, obs.clone().slice([0..h, 0..sd]), eps.slice([0..h, 0..d]), alpha, b);
            let (value, mut grads) = loss_and_grads(loss, &agent.actor);
            let (value2, logp_sum2, grads2, fork) =
                second_half.wait_or(|| (f64::NAN, f64::NAN, GradientsParams::new(), agent.actor.clone()));
            fork.visit(&mut AddGradients { into: &mut grads, from: grads2 });
            let temperature_factors = entropy(agent, stats, (logp_sum + logp_sum2) / b as f64);
            ActorStepped { value: value + value2, grads, temperature_factors, critic_target }
        }
    }
}
