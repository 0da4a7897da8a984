//! The building blocks of an update that every method's actor step uses:
//! what the step gets and gives back ([`ActorStep`], [`ActorStepped`]), the
//! twin critics' forward passes on two threads, the actor's passes on the
//! batch in halves, and gradients from a loss. The schedule that calls the
//! methods is `update.rs`.

use burn::module::{Module, Param};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};

use crate::train::estimator::{VarianceJob, VarianceStep};
use crate::train::mixture::Mixture;
use crate::train::nets::{Critic, MixtureActor, TwinCritic};
use crate::train::ops::scalar;
use crate::train::threads::{Jobs, Pending};

/// What a method's actor step gets from the update.
pub(in crate::train) struct ActorStep<'a> {
    /// The batch states `s`.
    pub obs: &'a Tensor<2>,
    /// The critics after this update's step.
    pub critic: &'a TwinCritic,
    /// A gradient-free copy of them, for the actor loss.
    pub critic_fixed: &'a TwinCritic,
    /// `α_k` before this update (detached).
    pub alphas: Tensor<1>,
    /// The variance estimator's step, to queue behind the actor loss's
    /// work on the helper ([`super::Agent::queue_after_actor`]).
    pub variance: Option<QueuedVariance>,
    /// Where the update's jobs run.
    pub jobs: &'a Jobs,
}

/// The variance estimator's step as it waits to be queued: the job, where
/// its result goes, the learning rate.
pub(in crate::train) type QueuedVariance = (VarianceJob, std::sync::mpsc::Sender<VarianceStep>, f64);

/// What a method's actor step gives back.
pub(in crate::train) struct ActorStepped {
    /// The actor loss.
    pub value: f64,
    /// Its gradients (none when it is not finite).
    pub grads: GradientsParams,
    /// The temperatures' loss factors, one per component.
    pub temperature_factors: Vec<f32>,
    /// The targets' Polyak step, queued on the helper.
    pub critic_target: Pending<TwinCritic>,
}

/// Both critics' values for `x` (`[N, state + action]`): `Q2` computed by
/// `jobs` (the helper thread) while this thread computes `Q1`.
pub(in crate::train) fn twin_forward_on(q1: &Critic, q2: &Critic, x: Tensor<2>, jobs: &Jobs) -> (Tensor<2>, Tensor<2>) {
    let (c2, x2) = (q2.clone(), x.clone());
    let second = jobs.spawn(move || c2.forward(x2));
    let first = q1.forward(x);
    let second = second.wait_or(|| first.zeros_like());
    (first, second)
}

/// `Q(s, a)` of a gradient-free critic and its gradient with respect to the
/// actions `a` (`[N, 1]` and `[N, d]`, both on the plain device).
fn q_and_action_grad(critic: &Critic, states: Tensor<2>, acts: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let leaf = acts.detach().require_grad();
    let q = critic.forward(Tensor::cat(vec![states, leaf.clone()], 1));
    let grads = q.clone().sum().backward();
    let q = q.detach().inner();
    let grad = leaf.grad(&grads).unwrap_or_else(|| leaf.detach().inner().zeros_like());
    (q, grad)
}

/// `min(Q1, Q2)(s, a)` `[N, 1]` of gradient-free critics, for an actor
/// loss: its value is the twin minimum and its gradient reaches the actions
/// `acts` (and through them the actor) exactly as backpropagating through
/// `min_pair` of both critics would. Each critic runs its own forward and
/// backward pass to the actions, `Q2`'s on `jobs` (the helper thread), so
/// the two cores share the actor loss's critic evaluation.
pub(in crate::train) fn twin_min_for_actor(critic: &TwinCritic, states: &Tensor<2>, acts: Tensor<2>, jobs: &Jobs) -> Tensor<2> {
    let fixed = acts.clone().detach();
    let (c2, s2, a2) = (critic.q2.clone(), states.clone(), fixed.clone());
    let second = jobs.spawn(move || q_and_action_grad(&c2, s2, a2));
    let (q1, g1) = q_and_action_grad(&critic.q1, states.clone(), fixed.clone());
    let (q2, g2) = second.wait_or(|| (q1.zeros_like(), g1.zeros_like()));
    // min_pair's rule: Q2 where Q2 < Q1, else Q1.
    let take_second = q2.clone().lower(q1.clone());
    let d = g1.dims()[1];
    let q_min = q1.mask_where(take_second.clone(), q2);
    let grad = g1.mask_where(take_second.repeat_dim(1, d), g2);
    // Value q_min (acts − fixed is zero); gradient `grad` with respect to acts.
    Tensor::from_inner(q_min).add(acts.sub(fixed).mul(Tensor::from_inner(grad)).sum_dim(1))
}

/// The actor's forward passes at the batch states for its loss, built on
/// the helper while the update's thread computes the critic target.
#[allow(clippy::large_enum_variant, reason = "made and moved once per update")]
pub(in crate::train) enum ActorPass {
    /// The whole batch on the actor itself (UNA's loss, or a batch of one row).
    Whole(Mixture),
    /// SAC's loss in two halves of the batch: the first on the actor itself
    /// (run backward on the update's thread), the second on a fork of it
    /// with its own autodiff leaves and the same parameter ids (run backward
    /// on the helper).
    Halves(Halves),
}

/// The two halves of [`ActorPass::Halves`].
pub(in crate::train) struct Halves {
    pub first: Mixture,
    pub second: Mixture,
    pub fork: MixtureActor,
}

impl ActorPass {
    pub(in crate::train) fn new(actor: &MixtureActor, obs: &Tensor<2>, halves: bool, device: &Device) -> Self {
        let [b, s] = obs.dims();
        if !halves || b < 2 {
            return Self::Whole(actor.forward(obs.clone()));
        }
        let fork = actor.clone().fork(device);
        let h = b / 2;
        let (first, second) = (actor.forward(obs.clone().slice([0..h, 0..s])), fork.forward(obs.clone().slice([h..b, 0..s])));
        Self::Halves(Halves { first, second, fork })
    }
}

/// A loss's value and the gradients of `module`'s parameters (none when the
/// loss is not finite: the update then stops before any step).
pub(in crate::train) fn loss_and_grads<M: Module>(loss: Tensor<1>, module: &M) -> (f64, GradientsParams) {
    let value = scalar(&loss);
    let grads = if value.is_finite() { GradientsParams::from_grads(loss.backward(), module) } else { GradientsParams::new() };
    (value, grads)
}

/// Adds the gradients `from` into `into`, parameter by parameter (the two
/// halves of a batch's actor loss).
pub(in crate::train) struct AddGradients<'a> {
    pub into: &'a mut GradientsParams,
    pub from: GradientsParams,
}

impl burn::module::ModuleVisitor for AddGradients<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.from.remove::<D>(param.id) {
            let sum = match self.into.remove::<D>(param.id) {
                Some(h) => h.add(g),
                None => g,
            };
            self.into.register(param.id, sum);
        }
    }
}
