//! What differs between the methods of the paper (SPEC.md "Baselines"), one
//! module each over the SAC core of [`super`] (critics, targets,
//! temperatures, the update's schedule):
//! - [`sac`]: `a = tanh(u)`, `u ~ π_ai`; SAC's actor loss (Eq. 4).
//! - [`una`] (`una-sac`, `una-k1`): `u ~ π_NA`, the product of the AI's
//!   mixture and the human's Gaussian (Eq. 24–29, 39–41); per-component
//!   actor losses on `log π_NA` (Eq. 30–33) and the mixture-weight loss.
//! - [`ula`]: `a = λ ⊙ a_h + (1 − λ) ⊙ a_ai`, `λ_j = σ_ai,j² / (σ_ai,j² + σ_h²)` (Eq. 44).
//! - [`hil`]: the feasible candidate closest to `a_h` (Reddy et al. 2018);
//!   actor and critics see `(s, a_h)`.
//! - [`rpl`]: `a = clip(a_h + δ)`; the actor outputs the residual `δ`, sees
//!   `(s, a_h)`, and replay stores `δ` as the action.
//!
//! A method is a `Rule`: the executed-action rule when acting and at `s'`
//! in the TD target, what replay stores, the state the actor and critics
//! see, and which actor loss it trains. σ_h and the return-variance
//! estimators, shared by `una-*` and `ula-sac`, are in [`crate::train::estimator`].
//!
//! The human's action at `s'` is recomputed at update time from the current
//! human model for `una-*` and `ula-sac` (their state is the raw
//! observation). For `hil-sac` and `rpl-sac` `a_h` is part of the stored
//! state, taken when the transition was collected.

pub mod hil;
pub mod rpl;
pub mod sac;
pub mod ula;
pub mod una;

use burn::tensor::Tensor;

use crate::train::agent::{ActOptions, Acted, Agent};
use crate::train::method::{Method, SharedControlConfig};
use crate::train::mixture::Mixture;
use crate::train::sac::UpdateStats;
use crate::train::threads::Jobs;

/// The actor loss a method trains with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(in crate::train) enum ActorLoss {
    /// SAC's (Eq. 4) on the AI's own samples ([`sac::actor_step`]), in two
    /// halves of the batch on two cores (a batch of one row whole).
    Sac,
    /// UNA's per-component loss on `π_NA` with σ_h at `s` (Eq. 30–33,
    /// [`una::actor_step`]); the update takes the human's action at `s` for it.
    Una,
}

/// What an act gives the method's rule.
pub(in crate::train) struct Acting<'a> {
    /// The actor's input `[1, state]` (plain device).
    pub state: Tensor<2>,
    /// The actor's mixture there.
    pub m: Mixture,
    /// The human's action (zeros where there is none).
    pub h: &'a [f32],
    /// How to act.
    pub opts: ActOptions,
}

/// What the rule at `s'` of a batch sees (all on the plain device).
pub(in crate::train) struct AtNext {
    /// The next states `[B, state]`.
    pub next: Tensor<2>,
    /// The human's actions there (`una-*`, `ula-sac`).
    pub human_next: Option<Tensor<2>>,
    /// The actor's mixture at `next`.
    pub m: Mixture,
    /// `α_k`.
    pub alphas: Tensor<1>,
}

/// What a method changes in the SAC core.
pub(in crate::train) trait Rule: Sync {
    /// Whether the actor and critics see `(s, a_h)` instead of `s`.
    fn augments_state(&self) -> bool {
        false
    }

    /// Whether σ_h comes from a return-variance estimator.
    fn uses_uncertainty(&self) -> bool {
        false
    }

    /// Mixture components of the actor.
    fn components(&self, _shared: &SharedControlConfig) -> usize {
        1
    }

    /// The actor loss.
    fn actor_loss(&self) -> ActorLoss {
        ActorLoss::Sac
    }

    /// The executed-action rule when acting.
    fn act(&self, agent: &mut Agent, x: Acting<'_>) -> Acted;

    /// The executed-action rule at `s'` and its entropy cost
    /// `c' = α·log π(a'|s')`: `(a', c')`, both constants on the plain
    /// device. By default SAC's sample ([`sac::sample_next`]) through
    /// [`Rule::executed_next`].
    fn next_action(&self, agent: &mut Agent, x: AtNext, stats: &mut UpdateStats, jobs: &Jobs) -> (Tensor<2>, Tensor<2>) {
        let s = sac::sample_next(agent, &x);
        let a = self.executed_next(agent, &x, s.a_ai, s.log_std, stats, jobs);
        (a.detach(), s.cost)
    }

    /// The action that drives at `s'` given the AI's sample `a_ai` there
    /// (its pre-squash `log σ` is `log_std`); the AI's own by default.
    fn executed_next(
        &self,
        _agent: &mut Agent,
        _x: &AtNext,
        a_ai: Tensor<2>,
        _log_std: Tensor<2>,
        _stats: &mut UpdateStats,
        _jobs: &Jobs,
    ) -> Tensor<2> {
        a_ai
    }

    /// What replay stores for a step where a corrector drove `executed`
    /// and the human's action was `a_h`.
    fn stored_takeover(&self, executed: &[f32], _a_h: &[f32], _act_dim: usize) -> Vec<f32> {
        executed.to_vec()
    }

    /// The reward the agent trains on for a step whose stored action is
    /// `replay_action`.
    fn training_reward(&self, reward: f32, _replay_action: &[f32], _shared: &SharedControlConfig) -> f32 {
        reward
    }
}

/// The rule of `method`.
pub(in crate::train) fn rule(method: Method) -> &'static dyn Rule {
    match method {
        Method::Sac => &sac::Sac,
        Method::UnaSac => &una::Una { one_component: false },
        Method::UnaK1 => &una::Una { one_component: true },
        Method::UlaSac => &ula::Ula,
        Method::HilSac => &hil::Hil,
        Method::RplSac => &rpl::Rpl,
    }
}

/// What each method needs, from its rule.
impl Method {
    /// Whether it computes σ_h from a return-variance estimator.
    #[must_use]
    pub fn uses_uncertainty(self) -> bool {
        rule(self).uses_uncertainty()
    }

    /// Whether its actor (and critics) see `(s, a_h)`.
    #[must_use]
    pub fn augments_state(self) -> bool {
        rule(self).augments_state()
    }

    /// Mixture components of its actor.
    #[must_use]
    pub fn components(self, cfg: &SharedControlConfig) -> usize {
        rule(self).components(cfg)
    }
}
