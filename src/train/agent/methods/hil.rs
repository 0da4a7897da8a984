//! `hil-sac`: value-guided shared autonomy (Reddy et al. 2018). The actor
//! and critics see `(s, a_h)`; among candidate actions (samples of the
//! actor, uniform draws in the action box, and `a_h` itself) the executed
//! action is the feasible one closest to `a_h` ([`hil_select`]), when
//! acting and at `s'` in the TD target. Its actor trains with SAC's loss.

use burn::module::Module;
use burn::tensor::Tensor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Acting, AtNext, Rule};
use crate::train::agent::grads::twin_forward_on;
use crate::train::agent::{Acted, Agent};
use crate::train::ops::{component, to_vec};
use crate::train::sac::UpdateStats;
use crate::train::threads::Jobs;

/// HIL-SAC.
pub(in crate::train) struct Hil;

impl Rule for Hil {
    fn augments_state(&self) -> bool {
        true
    }

    fn act(&self, agent: &mut Agent, x: Acting<'_>) -> Acted {
        let Acting { state, m, h, opts } = x;
        let d = agent.act_dim;
        let mut out = Acted::default();
        let mut local;
        // Fixed-seed candidates when deterministic (SPEC.md evaluation).
        let rng: &mut ChaCha8Rng = if opts.deterministic {
            local = ChaCha8Rng::seed_from_u64(0x0048_494C);
            &mut local
        } else {
            &mut agent.rng
        };
        let np = agent.shared.hil_policy_samples;
        let nu = agent.shared.hil_uniform_samples;
        let eps = Agent::normal_vec(rng, np * d);
        let uni: Vec<f32> = (0..nu * d).map(|_| rng.random_range(-1.0f32..=1.0)).collect();
        let mean = component(&m.mean, 0).repeat_dim(0, np);
        let std = component(&m.log_std, 0).exp().repeat_dim(0, np);
        let mut from_pi = mean.add(std.mul(agent.plain_matrix(&eps, np, d))).tanh();
        if opts.ai_noise > 0.0 {
            from_pi = from_pi.add(agent.noise(np, d, opts.ai_noise)).clamp(-1.0, 1.0);
        }
        out.ai_action = to_vec(from_pi.clone().slice([0..1, 0..d]));
        let cands = Tensor::cat(vec![from_pi, agent.plain_matrix(&uni, nu, d), agent.plain_matrix(h, 1, d)], 0);
        let n = np + nu + 1;
        let (q1, q2) = agent.critic.valid().forward(state.repeat_dim(0, n), cands.clone());
        let q = to_vec(q1.min_pair(q2));
        let c = to_vec(cands);
        let idx = hil_select(&q, &c, h, agent.shared.hil_tolerance);
        out.action = c[idx * d..(idx + 1) * d].to_vec();
        out.replay_action.clone_from(&out.action);
        out
    }

    /// The selection rule for a batch whose states end in `a_h`, with the
    /// actor's samples `a_ai` (`[B, d]`) as the first of the policy
    /// candidates. `[B, d]`.
    fn executed_next(
        &self,
        agent: &mut Agent,
        x: &AtNext,
        a_ai: Tensor<2>,
        _log_std: Tensor<2>,
        _stats: &mut UpdateStats,
        jobs: &Jobs,
    ) -> Tensor<2> {
        let (state, plain) = (&x.next, agent.plain.clone());
        let [b, s] = state.dims();
        let d = agent.act_dim;
        let np = agent.shared.hil_policy_samples.max(1);
        let nu = agent.shared.hil_uniform_samples;
        let m = agent.actor.valid().forward(state.clone());
        let (mean, std) = (component(&m.mean, 0), component(&m.log_std, 0).exp());
        let a_h = state.clone().slice([0..b, s - d..s]);
        let mut cands = vec![a_ai];
        for _ in 1..np {
            cands.push(mean.clone().add(std.clone().mul(agent.normal_on(&plain, b))).tanh());
        }
        for _ in 0..nu {
            let v: Vec<f32> = (0..b * d).map(|_| agent.rng.random_range(-1.0f32..=1.0)).collect();
            cands.push(agent.plain_matrix(&v, b, d));
        }
        cands.push(a_h.clone());
        let n = cands.len();
        let all = Tensor::cat(cands, 0);
        let critic = agent.critic.valid();
        let xs = Tensor::cat(vec![state.clone().repeat_dim(0, n), all.clone()], 1);
        let (q1, q2) = twin_forward_on(&critic.q1, &critic.q2, xs, jobs);
        let q = to_vec(q1.min_pair(q2));
        let c = to_vec(all);
        let h = to_vec(a_h);
        let mut chosen = Vec::with_capacity(b * d);
        for r in 0..b {
            let qr: Vec<f32> = (0..n).map(|j| q[j * b + r]).collect();
            let cr: Vec<f32> = (0..n).flat_map(|j| c[(j * b + r) * d..(j * b + r + 1) * d].to_vec()).collect();
            let idx = hil_select(&qr, &cr, &h[r * d..(r + 1) * d], agent.shared.hil_tolerance);
            chosen.extend_from_slice(&cr[idx * d..(idx + 1) * d]);
        }
        agent.plain_matrix(&chosen, b, d)
    }
}

/// HIL-SAC's rule: with `Q' = Q − min Q` over the candidates, the feasible
/// set is `{a : Q'(a) ≥ (1 − α_tol)·max Q'}`; returns the index of the
/// feasible candidate closest (L2) to `a_h`. `q` per candidate, `cands`
/// flat `[n, d]`.
#[must_use]
pub fn hil_select(q: &[f32], cands: &[f32], a_h: &[f32], tolerance: f32) -> usize {
    let d = a_h.len().max(1);
    let min = q.iter().copied().fold(f32::INFINITY, f32::min);
    let max = q.iter().map(|v| v - min).fold(0.0f32, f32::max);
    let mut best = (0, f32::INFINITY);
    for (i, qi) in q.iter().enumerate() {
        if qi - min >= (1.0 - tolerance) * max {
            let dist: f32 = (0..d).map(|j| (cands[i * d + j] - a_h[j]).powi(2)).sum();
            if dist < best.1 {
                best = (i, dist);
            }
        }
    }
    best.0
}
