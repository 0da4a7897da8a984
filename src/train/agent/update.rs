//! One gradient update on two threads (SPEC.md "Losses"; Algorithm 1,
//! lines 20–27): the critic target (Eq. 34) and both critics' steps
//! (Eq. 35), the variance estimator's step, the method's actor loss, the
//! temperatures and the targets' Polyak step. The losses are the pure
//! functions of [`super::super::losses`]; this file is the schedule: which
//! pass runs on which core, in which order, so that one thread and two give
//! the same numbers. The helper thread's plumbing is in
//! `train/threads.rs`.

use burn::module::{Module, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::Tensor;

use super::super::estimator::{SigmaJob, VarianceJob, VarianceStep};
use super::super::losses::{critic_loss, critic_target, temperature_loss};
use super::super::method::Uncertainty;
use super::super::mixture::Mixture;
use super::super::nets::{Critic, MixtureActor, Temperature, TwinCritic};
use super::super::ops::{check, mean_of, scalar};
use super::super::replay::Batch;
use super::super::sac::{UpdateError, UpdateStats};
use super::super::threads::{Helper, Jobs, Pending};
use super::grads::{ActorPass, ActorStep, ActorStepped, QueuedVariance, twin_forward_on};
use super::methods::{ActorLoss, AtNext, sac, una};
use super::{Agent, HumanSource};

/// One critic's squared TD error against `y` and its parameters' gradients
/// (none when the loss is not finite): `(loss, Q(s, a) detached, grads)`.
fn critic_step_grads(critic: &Critic, x: Tensor<2>, y: Tensor<2>) -> (f64, Tensor<2>, Option<GradientsParams>) {
    let q = critic.forward(x);
    let loss = critic_loss(q.clone(), y);
    let value = scalar(&loss);
    let grads = value.is_finite().then(|| GradientsParams::from_grads(loss.backward(), critic));
    (value, q.detach(), grads)
}

/// What an update's own thread produced, before it is assigned.
struct Updated {
    critic: TwinCritic,
    /// The second critic's optimiser after its step.
    critic2_opt: ModuleOptimizer,
    /// The target critics moved toward `critic` (Polyak), on the helper.
    critic_target: Pending<TwinCritic>,
    actor: MixtureActor,
    temperature: Temperature,
    stats: UpdateStats,
}

impl Agent {
    /// One gradient update on `batch`: critics, the variance estimator,
    /// actor, temperatures, targets. `human` gives `a_h` at `s` and `s'`
    /// for `una-*` and `ula-sac` (stop-gradient).
    ///
    /// # Errors
    /// [`UpdateError::NonFinite`] when a loss is NaN or infinite; the
    /// networks are then left as they were before this update.
    pub fn update(&mut self, batch: &Batch, human: Option<&dyn HumanSource>) -> Result<UpdateStats, UpdateError> {
        let b = batch.size;
        let (sd, d) = (self.state_dim, self.act_dim);
        let obs = self.matrix(&batch.obs, b, sd);
        let action = self.matrix(&batch.action, b, d);
        let reward = self.matrix(&batch.reward, b, 1);
        let next_obs = self.matrix(&batch.next_obs, b, sd);
        let not_done = self.matrix(&batch.terminated, b, 1).neg().add_scalar(1.0);
        self.updates += 1;
        let rule = self.rule();
        // Blank (NaN) for the methods without σ_h, which never set them
        // (`note_sigma` does), and their variance loss.
        let nan = f64::NAN;
        let mut stats = UpdateStats {
            sigma_h: nan,
            sigma_h_at_min: nan,
            sigma_h_at_max: nan,
            v_ai: nan,
            v_h: nan,
            v_ai_zero: nan,
            v_h_zero: nan,
            variance_loss: if rule.uses_uncertainty() { 0.0 } else { nan },
            ..UpdateStats::default()
        };

        let una_loss = rule.actor_loss() == ActorLoss::Una;
        let variance_wanted = rule.uses_uncertainty() && self.shared.uncertainty != Uncertainty::DoubleQ;
        let lr = self.cfg.learning_rate;
        // The other core: the second critic's passes (its target, its
        // step's forward and backward), half of the actor loss, the
        // targets' Polyak step, and for the methods with σ_h half of σ_h
        // at s′, V(s, a_ai) and the variance estimator's step (its
        // gradient touches nothing else; SPEC.md lets it run beside the
        // critics'), each handed over as soon as its inputs exist.
        if self.update_threads < 2 {
            self.helper = None;
        } else if self.helper.is_none() {
            self.helper = Helper::start().ok();
        }
        let jobs = self.helper.as_ref().map_or(Jobs(None), Helper::jobs);

        // The human's action at s (una-*: the actor loss's π_h) and at s'
        // (una-*, ula-sac: the executed-action rule in the TD target). For
        // una-*, s and s′ in one pass, on the helper when the human can be
        // handed over (while this thread builds the actor's pass below).
        let una_human = una_loss.then_some(human).flatten();
        let both_obs = || {
            let mut both = batch.obs.clone();
            both.extend_from_slice(&batch.next_obs);
            both
        };
        let handed = match (una_human, &jobs.0) {
            (Some(h), Some(_)) => h.owned_copy().map(|h| {
                let both = both_obs();
                jobs.spawn(move || h.actions(&both, 2 * b))
            }),
            _ => None,
        };

        // The actor's pass at s for its loss (the autodiff graphs are
        // built there); una-* also takes its values for σ_h at s. On the
        // helper unless the helper computes the human's actions.
        let (mixture_tx, mixture_rx) = std::sync::mpsc::channel();
        let (actor, o, dev) = (self.actor.clone(), obs.clone(), self.device.clone());
        let actor_job = move || {
            let pass = ActorPass::new(&actor, &o, !una_loss, &dev);
            if let ActorPass::Whole(m) = &pass {
                let plain = Mixture { log_w: m.log_w.clone().inner(), mean: m.mean.clone().inner(), log_std: m.log_std.clone().inner() };
                let _ = mixture_tx.send(plain);
            }
            pass
        };
        let actor_pass = if handed.is_some() { Jobs(None).spawn(actor_job) } else { jobs.spawn(actor_job) };

        let (human_now, human_next) = match (rule.uses_uncertainty(), una_human, human) {
            (true, Some(h), _) => {
                let a = match handed {
                    Some(pending) => pending.wait_or(|| h.actions(&both_obs(), 2 * b)),
                    None => h.actions(&both_obs(), 2 * b),
                };
                (Some(self.matrix(&a[..b * d], b, d)), Some(self.matrix(&a[b * d..], b, d)))
            }
            (true, None, Some(h)) => (None, Some(self.matrix(&h.actions(&batch.next_obs, b), b, d))),
            (true, None, None) => (None, Some(Tensor::zeros([b, d], &self.device))),
            _ => (None, None),
        };

        // Critic target (Eq. 34): y = r + γ(1 − term)(min Q̄(s', a') − c').
        let (a_next, cost_next) = self.next_action(&next_obs, human_next, &mut stats, &jobs);
        let (a_next, cost_next) = (a_next.autodiff(), cost_next.autodiff());
        // una-*: σ_h at s, from the networks as they are now (its draws
        // taken here, where the RNG always gave them).
        let sigma = una_loss.then(|| {
            let a_h = human_now.unwrap_or_else(|| Tensor::zeros([b, d], &self.device));
            una::sigma_job(self, &obs, a_h, mixture_rx)
        });
        let (variance_tx, variance_rx) = std::sync::mpsc::channel();
        let main = self.update_main(
            &obs,
            &action,
            &reward,
            &next_obs,
            &not_done,
            a_next,
            cost_next,
            &jobs,
            actor_pass,
            variance_wanted.then_some((variance_tx, lr)),
            sigma,
            stats,
        );
        if let Some(h) = &self.helper {
            h.settle(&jobs);
        }
        self.finish_update(main, variance_rx.try_recv().ok())
    }

    /// The executed-action rule at `s'` for a batch and its entropy cost
    /// `c' = α·log π(a'|s')`: `(a', c')`, both constants on the plain
    /// device ([`super::methods::Rule::next_action`]). `human_next`
    /// is the human's action at `s'` (`[B, d]`) for `una-*` and `ula-sac`.
    fn next_action(
        &mut self,
        next: &Tensor<2>,
        human_next: Option<Tensor<2>>,
        stats: &mut UpdateStats,
        jobs: &Jobs,
    ) -> (Tensor<2>, Tensor<2>) {
        let next = next.clone().inner();
        let human_next = human_next.map(Tensor::inner);
        let m = self.actor.valid().forward(next.clone());
        let alphas = self.temperature.log_alpha.val().inner().exp();
        self.rule().next_action(self, AtNext { next, human_next, m, alphas }, stats, jobs)
    }

    /// The update's own thread: critic target and step, the variance
    /// estimator's job handed to `jobs`, actor and temperature steps. Nothing
    /// is assigned to `self` yet but `V̄_h` (see [`Agent::finish_update`]).
    #[allow(clippy::too_many_arguments)]
    fn update_main(
        &mut self,
        obs: &Tensor<2>,
        action: &Tensor<2>,
        reward: &Tensor<2>,
        next_obs: &Tensor<2>,
        not_done: &Tensor<2>,
        a_next: Tensor<2>,
        cost_next: Tensor<2>,
        jobs: &Jobs,
        actor_pass: Pending<ActorPass>,
        variance: Option<(std::sync::mpsc::Sender<VarianceStep>, f64)>,
        sigma: Option<SigmaJob>,
        mut stats: UpdateStats,
    ) -> Result<Updated, UpdateError> {
        let gamma = self.cfg.gamma;
        let next = Tensor::cat(vec![next_obs.clone(), a_next], 1);
        let (tq1, tq2) = twin_forward_on(&self.critic_target.q1, &self.critic_target.q2, next.clone(), jobs);
        let q_next = tq1.min_pair(tq2);
        let target = critic_target(reward, not_done, q_next.clone(), &cost_next, gamma);
        let y = target.y.clone();
        // Each critic's loss, forward and backward on its own core.
        let x = Tensor::cat(vec![obs.clone(), action.clone()], 1);
        // The second critic steps a copy of its optimiser: it is kept only
        // when every loss of the update is finite.
        let (c2, x2, y2, mut opt2, lr) = (self.critic.q2.clone(), x.clone(), y.clone(), self.critic2_opt.clone(), self.cfg.learning_rate);
        let second = jobs.spawn(move || {
            let (loss, q, grads) = critic_step_grads(&c2, x2, y2);
            let stepped = grads.map(|g| opt2.step(lr, c2, g));
            (loss, q, stepped, opt2)
        });
        // una-*: V(s, a_ai) for σ_h at s, queued behind the second critic's step.
        let sigma = sigma.map(|SigmaJob { ai, a_h }| (jobs.spawn(move || ai.run()), a_h));
        let (loss1, q1, grads1) = critic_step_grads(&self.critic.q1, x.clone(), y.clone());
        let (loss2, q2, stepped2, critic2_opt) = second.wait_or(|| (f64::NAN, q1.clone(), None, self.critic2_opt.clone()));
        let q_hat = q1.add(q2).mul_scalar(0.5);
        stats.critic_loss = loss1 + loss2;
        check("critic", stats.critic_loss, self.updates)?;

        let (Some(grads1), Some(q2_new)) = (grads1, stepped2) else {
            return Err(UpdateError::NonFinite { what: "critic", value: f64::NAN, update: self.updates });
        };
        let critic = TwinCritic { q1: self.critic_opt.step(self.cfg.learning_rate, self.critic.q1.clone(), grads1), q2: q2_new };

        // Actor and temperatures. The actor's loss goes through a
        // gradient-free copy of the updated critics: the gradient reaches the
        // actions (and the actor) without computing the critics' weight
        // gradients, which nothing would use.
        let alphas = self.temperature.log_alpha.val().exp().detach();
        let critic_fixed = critic.clone().no_grad();
        // The variance estimator's step (its optimiser moves in when it is
        // queued, behind the actor loss's work on the helper; it is needed
        // only when the update is assigned).
        let variance = variance.map(|(result, lr)| {
            let job = VarianceJob {
                uncertainty: self.shared.uncertainty,
                nets: self.variance.clone(),
                target: self.variance_target.clone(),
                opt: AdamConfig::new().init(),
                gamma,
                x,
                next,
                reward: reward.clone(),
                not_done: not_done.clone(),
                cost_next,
                q_next,
                critic_target: target,
                q_hat,
            };
            (job, result, lr)
        });
        // σ_h at s is prepared exactly for UNA's actor loss.
        let pass = actor_pass.wait_or(|| ActorPass::new(&self.actor, obs, sigma.is_none(), &self.device));
        let step = ActorStep { obs, critic: &critic, critic_fixed: &critic_fixed, alphas, variance, jobs };
        let stepped = match (sigma, pass) {
            (Some(sigma), ActorPass::Whole(m)) => una::actor_step(self, m, sigma, step, &mut stats),
            (_, pass) => sac::actor_step(self, pass, step, &mut stats),
        };
        let ActorStepped { value: actor_value, grads: actor_grads, temperature_factors: temp_factor, critic_target } = stepped;
        stats.actor_loss = actor_value;
        check("actor", stats.actor_loss, self.updates)?;
        let actor = self.actor_opt.step(self.cfg.learning_rate, self.actor.clone(), actor_grads);

        // Temperatures: L(log α_k) = −log α_k · sg(log π_k + H_target).
        let alpha_loss = temperature_loss(self.temperature.log_alpha.val(), &temp_factor, &self.device);
        stats.alpha_loss = scalar(&alpha_loss);
        check("temperature", stats.alpha_loss, self.updates)?;
        let grads = GradientsParams::from_grads(alpha_loss.backward(), &self.temperature);
        let mut temperature = self.temperature_opt.step(self.cfg.learning_rate, self.temperature.clone(), grads);
        // Keep log α in [−10, 2] (SPEC.md).
        let clamped = temperature.log_alpha.val().clamp(-10.0, 2.0).detach().require_grad();
        temperature.log_alpha = Param::initialized(temperature.log_alpha.id, clamped);
        Ok(Updated { critic, critic2_opt, critic_target, actor, temperature, stats })
    }

    /// Takes the variance estimator's result back and, when every loss was
    /// finite, assigns the updated networks and targets.
    fn finish_update(&mut self, main: Result<Updated, UpdateError>, variance: Option<VarianceStep>) -> Result<UpdateStats, UpdateError> {
        let mut new_variance = None;
        let mut variance_loss = None;
        if let Some(v) = variance {
            self.variance_opt = v.opt;
            variance_loss = Some(v.loss);
            new_variance = v.nets;
        }
        let Updated { critic, critic2_opt, critic_target, actor, temperature, mut stats } = main?;
        if let Some(l) = variance_loss {
            stats.variance_loss = l;
            check("variance", l, self.updates)?;
        }
        self.critic_target = critic_target.wait_or(|| self.critic_target.polyak(&critic, self.cfg.tau));
        self.critic = critic;
        self.critic2_opt = critic2_opt;
        if let Some(v) = new_variance {
            if let (Some(t), Some(n)) = (&self.variance_target, &v.net) {
                self.variance_target = Some(t.polyak(n, self.cfg.tau));
            }
            self.variance = v;
        }
        self.actor = actor;
        self.temperature = temperature;
        let alphas = self.alphas();
        stats.alpha = mean_of(&alphas);
        stats.alphas = alphas.iter().map(|a| f64::from(*a)).collect();
        Ok(stats)
    }

    /// Queues, behind the actor loss's work on the helper, the targets'
    /// Polyak step toward the stepped `critic` and the variance estimator's
    /// step (its optimiser moves in now and comes back in finish_update).
    pub(in crate::train) fn queue_after_actor(
        &mut self,
        jobs: &Jobs,
        critic: &TwinCritic,
        variance: Option<QueuedVariance>,
    ) -> Pending<TwinCritic> {
        let (target, online, tau) = (self.critic_target.clone(), critic.clone(), self.cfg.tau);
        let polyak = jobs.spawn(move || target.polyak(&online, tau));
        if let Some((mut job, result, lr)) = variance {
            job.opt = std::mem::replace(&mut self.variance_opt, AdamConfig::new().with_epsilon(1e-8).init());
            jobs.run(Box::new(move || {
                let _ = result.send(job.run(lr));
            }));
        }
        polyak
    }
}
