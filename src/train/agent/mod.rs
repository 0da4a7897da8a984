//! One agent for every method of the paper, all in the same SAC skeleton
//! (SPEC.md "Baselines"): twin critics with Polyak targets, a tanh-squashed
//! (mixture) actor, per-component temperatures, and — for the methods that
//! share control — the human's action, a return-variance estimator and σ_h.
//!
//! What differs between methods is in [`methods`], one module each:
//! the executed-action rule when acting and at `s'`, what replay stores,
//! the state the actor and critics see, and the actor loss. The losses
//! themselves are pure functions in [`super::losses`]; the update's
//! schedule on two threads is in [`update`], its building blocks in
//! `grads.rs`.

pub(in crate::train) mod grads;
pub mod methods;
pub mod update;

#[cfg(test)]
mod tests;

use burn::module::Module;
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use self::methods::{Acting, Rule, rule};
use super::device::seeded;
use super::estimator::{Estimator, next_variance_scale};
use super::method::{Method, SharedControlConfig};
use super::mixture::{HumanGaussian, Mixture, atanh_clipped, human_variance};
use super::nets::{Critic, MixtureActor, Temperature, TwinCritic, non_finite_parameters};
use super::ops::{argmax_rows, choose_components, component_stds, one_hot, pick, sample_with, scalar, to_vec};
use super::sac::{SacConfig, UpdateStats};
use super::threads::{Helper, Jobs, WAITED_NS};
use super::trust::{TrustAt, note_trust, trusted_variance};

pub use self::methods::hil::hil_select;
pub use super::estimator::VarianceNets;
pub use super::losses::{UnaObjective, una_actor_objective};
pub use super::threads::UpdateClock;

/// A source of the human's action for a batch of raw observations (the
/// learned human model, or a synthetic controller in known-answer tests).
pub trait HumanSource {
    /// `[rows, act_dim]` actions in `[-1, 1]`, flat.
    fn actions(&self, obs: &[f32], rows: usize) -> Vec<f32>;

    /// A copy of it that another thread can own, giving the same actions
    /// (`None` where there is none): an update then computes the human's
    /// actions on its helper thread while its own builds the actor's pass.
    fn owned_copy(&self) -> Option<Box<dyn HumanSource + Send>> {
        None
    }
}

impl HumanSource for crate::drivers::PendulumHuman {
    fn actions(&self, obs: &[f32], rows: usize) -> Vec<f32> {
        obs.chunks(3).take(rows).map(|o| self.action(o)).collect()
    }

    fn owned_copy(&self) -> Option<Box<dyn HumanSource + Send>> {
        Some(Box::new(*self))
    }
}

/// How to act.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActOptions {
    /// The method's deterministic action (evaluation) instead of a sample.
    pub deterministic: bool,
    /// Std of the zero-mean Gaussian AI-side noise (AN), where SPEC.md's
    /// evaluation protocol puts it for each method; 0 = none.
    pub ai_noise: f32,
    /// The trained actor alone (the AI-only reference row): `tanh` of a
    /// sample of its mixture, or of its heaviest component's mean when
    /// `deterministic`.
    pub ai_only: bool,
}

/// What one act produced. Its default has no action and NaN statistics
/// (an act without σ_h, `V_ai`, `V_h` or a human weight).
#[derive(Debug, Clone, PartialEq)]
pub struct Acted {
    /// The action that drives.
    pub action: Vec<f32>,
    /// The action the replay buffer stores (the residual `δ` for `rpl-sac`).
    pub replay_action: Vec<f32>,
    /// The AI's own action `a_ai`.
    pub ai_action: Vec<f32>,
    /// `σ_h` (NaN where the method has none).
    pub sigma_h: f32,
    /// `V_ai = Var(s, a_ai)` (NaN where unused).
    pub v_ai: f32,
    /// `V_h = Var(s, a_h)` (NaN where unused).
    pub v_h: f32,
    /// ULA's `λ` per action dimension (empty for other methods).
    pub lambda: Vec<f32>,
    /// Mixture weights `w` (UNA).
    pub weights: Vec<f32>,
    /// Fused weights `w̃` (UNA).
    pub fused_weights: Vec<f32>,
    /// The human's weight in the executed action, averaged over action
    /// dimensions: ULA's `λ` (it blends actions); for UNA the executed fused
    /// component's `σ_k² / (σ_k² + σ_h²)` (it blends pre-squash means:
    /// `(σ_h²·μ_k + σ_k²·u_h) / (σ_k² + σ_h²)`). NaN where the method blends
    /// no Gaussians (`sac`, `hil-sac`, `rpl-sac`).
    pub human_weight: f32,
    /// The AI's `σ_k` per component at this state, averaged over action
    /// dimensions (pre-squash).
    pub sigma_k: Vec<f32>,
    /// Trust's `Δ` (NaN at `κ = 0` or without σ_h).
    pub trust_delta: f32,
    /// Trust's `d`.
    pub trust_d: f32,
}

impl Default for Acted {
    fn default() -> Self {
        Self {
            action: Vec::new(),
            replay_action: Vec::new(),
            ai_action: Vec::new(),
            sigma_h: f32::NAN,
            v_ai: f32::NAN,
            v_h: f32::NAN,
            lambda: Vec::new(),
            weights: Vec::new(),
            fused_weights: Vec::new(),
            human_weight: f32::NAN,
            sigma_k: Vec::new(),
            trust_delta: f32::NAN,
            trust_d: f32::NAN,
        }
    }
}

/// Why [`Agent::save`] or [`Agent::load`] failed, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum AgentFileError {
    /// A file could not be written or read, or does not fit the networks.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// burn's message.
        message: String,
    },
    /// A network's file holds NaN or infinite values.
    #[error("{path}: holds {count} NaN or infinite parameter value(s)")]
    NonFinite {
        /// The file.
        path: std::path::PathBuf,
        /// How many values.
        count: usize,
    },
}

/// The agent's state besides its networks and optimisers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    /// The agent's RNG (exploration noise, minibatch draws of the policy).
    pub rng: ChaCha8Rng,
    /// The RNG of evaluation noise.
    pub noise_rng: ChaCha8Rng,
    /// Updates done.
    pub updates: u64,
    /// `V̄_h`, the running mean of `V_h` over update batches.
    pub variance_scale: Option<f64>,
    /// Trust's `D̄`, the running mean of the twin critics' disagreement
    /// (only with `κ > 0`, after the first update).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trust_scale: Option<f64>,
}

/// An agent of any method.
pub struct Agent {
    pub(in crate::train) cfg: SacConfig,
    pub(in crate::train) shared: SharedControlConfig,
    pub(in crate::train) method: Method,
    pub(in crate::train) device: Device,
    /// The device without autodiff: every pass that needs no gradient
    /// (acting, targets' inputs, σ_h, the human model) runs there on
    /// `valid()` copies of the networks, so no autodiff graph is recorded
    /// (untracked autodiff operations are still held until the next
    /// backward pass — unbounded during evaluation).
    pub(in crate::train) plain: Device,
    pub(in crate::train) obs_dim: usize,
    pub(in crate::train) act_dim: usize,
    pub(in crate::train) state_dim: usize,
    pub(in crate::train) actor: MixtureActor,
    pub(in crate::train) critic: TwinCritic,
    pub(in crate::train) critic_target: TwinCritic,
    pub(in crate::train) variance: VarianceNets,
    pub(in crate::train) variance_target: Option<Critic>,
    pub(in crate::train) temperature: Temperature,
    pub(in crate::train) actor_opt: ModuleOptimizer,
    /// Adam of the first critic (`critic_opt.bpk`; checkpoints from before
    /// the critics were stepped on two cores hold both critics' states there).
    pub(in crate::train) critic_opt: ModuleOptimizer,
    /// Adam of the second critic (`critic2_opt.bpk`).
    pub(in crate::train) critic2_opt: ModuleOptimizer,
    pub(in crate::train) temperature_opt: ModuleOptimizer,
    pub(in crate::train) variance_opt: ModuleOptimizer,
    pub(in crate::train) rng: ChaCha8Rng,
    pub(in crate::train) noise_rng: ChaCha8Rng,
    pub(in crate::train) updates: u64,
    pub(in crate::train) variance_scale: Option<f64>,
    /// Trust's `D̄` (`κ > 0`).
    pub(in crate::train) trust_scale: Option<f64>,
    /// The update's helper thread (started by the first update).
    pub(in crate::train) helper: Option<Helper>,
    /// Threads an update runs on: 2 (with the helper) or 1.
    pub(in crate::train) update_threads: usize,
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("method", &self.method)
            .field("obs_dim", &self.obs_dim)
            .field("act_dim", &self.act_dim)
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

impl Agent {
    /// A SAC agent (no human); `seed` fixes the initialisation and every
    /// random draw.
    #[must_use]
    pub fn new(obs_dim: usize, act_dim: usize, cfg: SacConfig, seed: u64, device: &Device) -> Self {
        Self::with_method(Method::Sac, obs_dim, act_dim, cfg, SharedControlConfig::default(), seed, device)
    }

    /// An agent of `method` for raw observations of `obs_dim` entries.
    #[must_use]
    pub fn with_method(
        method: Method,
        obs_dim: usize,
        act_dim: usize,
        cfg: SacConfig,
        shared: SharedControlConfig,
        seed: u64,
        device: &Device,
    ) -> Self {
        let state_dim = if method.augments_state() { obs_dim + act_dim } else { obs_dim };
        let k = method.components(&shared);
        let (actor, critic, variance) = seeded(device, seed, || {
            let actor = MixtureActor::new(state_dim, act_dim, k, cfg.hidden, device);
            let critic = TwinCritic::new(state_dim, act_dim, cfg.hidden, device);
            let dims = (state_dim, act_dim, cfg.hidden);
            let variance = VarianceNets::new(method.uses_uncertainty(), shared.uncertainty, shared.ensemble_size, dims, device);
            (actor, critic, variance)
        });
        let critic_target = critic.clone().fork(device).no_grad();
        let variance_target = variance.net.as_ref().map(|n| n.clone().fork(device).no_grad());
        let temperature = Temperature::new(cfg.initial_alpha, k, device);
        let adam = AdamConfig::new().with_epsilon(1e-8);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(11);
        let mut noise_rng = ChaCha8Rng::seed_from_u64(seed);
        noise_rng.set_stream(13);
        Self {
            cfg,
            shared,
            method,
            device: device.clone(),
            plain: device.clone().inner(),
            obs_dim,
            act_dim,
            state_dim,
            actor,
            critic,
            critic_target,
            variance,
            variance_target,
            temperature,
            actor_opt: adam.init(),
            critic_opt: adam.init(),
            critic2_opt: adam.init(),
            temperature_opt: adam.init(),
            variance_opt: adam.init(),
            rng,
            noise_rng,
            updates: 0,
            variance_scale: None,
            trust_scale: None,
            helper: None,
            update_threads: 2,
        }
    }

    /// The SAC configuration.
    #[must_use]
    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    /// The method.
    #[must_use]
    pub fn method(&self) -> Method {
        self.method
    }

    /// Runs the updates on `threads` threads: 2 (the default: the update's
    /// own and a helper) or 1 (every job in turn on the calling thread; the
    /// same numbers). A trainer beside a real-time loop on a two-core
    /// machine may leave the other core to it.
    pub fn set_update_threads(&mut self, threads: usize) {
        self.update_threads = threads.clamp(1, 2);
    }

    /// The update clock as it stands: the calling thread's waits and this
    /// agent's helper's work ([`UpdateClock`]).
    #[must_use]
    pub fn update_clock(&self) -> UpdateClock {
        let busy = self.helper.as_ref().map_or(0, |h| h.busy_ns.load(std::sync::atomic::Ordering::Relaxed));
        UpdateClock {
            waited: std::time::Duration::from_nanos(WAITED_NS.with(std::cell::Cell::get)),
            helper_busy: std::time::Duration::from_nanos(busy),
        }
    }

    /// A copy to update on another thread while this agent goes on acting
    /// (a co-driving session's background updates, see
    /// [`super::trainer::Trainer::update_in_background`]): the same
    /// networks, optimiser states and counters (cheap: tensors are shared
    /// until an update replaces them), the update's helper thread, and a
    /// random stream of its own, drawn from this agent's.
    #[must_use]
    pub fn learner_copy(&mut self) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(self.rng.random::<u64>());
        Self {
            cfg: self.cfg.clone(),
            shared: self.shared.clone(),
            method: self.method,
            device: self.device.clone(),
            plain: self.plain.clone(),
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            state_dim: self.state_dim,
            actor: self.actor.clone(),
            critic: self.critic.clone(),
            critic_target: self.critic_target.clone(),
            variance: self.variance.clone(),
            variance_target: self.variance_target.clone(),
            temperature: self.temperature.clone(),
            actor_opt: self.actor_opt.clone(),
            critic_opt: self.critic_opt.clone(),
            critic2_opt: self.critic2_opt.clone(),
            temperature_opt: self.temperature_opt.clone(),
            variance_opt: self.variance_opt.clone(),
            rng,
            noise_rng: self.noise_rng.clone(),
            updates: self.updates,
            variance_scale: self.variance_scale,
            trust_scale: self.trust_scale,
            helper: self.helper.take(),
            update_threads: self.update_threads,
        }
    }

    /// Takes everything a [`Self::learner_copy`] learned (networks,
    /// optimiser states, counters, the variance scale, the helper thread),
    /// keeping this agent's own random streams for acting.
    pub fn adopt(&mut self, mut learned: Self) {
        std::mem::swap(&mut learned.rng, &mut self.rng);
        std::mem::swap(&mut learned.noise_rng, &mut self.noise_rng);
        *self = learned;
    }

    /// The actor.
    #[must_use]
    pub fn actor(&self) -> &MixtureActor {
        &self.actor
    }

    /// Updates done.
    #[must_use]
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Length of the state the actor sees (`obs`, or `obs ++ a_h`).
    #[must_use]
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// `V̄_h`, the scale of σ_h (None before the first update).
    #[must_use]
    pub fn variance_scale(&self) -> Option<f64> {
        self.variance_scale
    }

    /// Trust's `D̄`, the scale of `d` (None at `κ = 0` and before the first update).
    #[must_use]
    pub fn trust_scale(&self) -> Option<f64> {
        self.trust_scale
    }

    /// Reseeds the RNG of evaluation noise (AN), so that every evaluation
    /// episode sees the same noise for every method.
    pub fn seed_noise(&mut self, seed: u64) {
        self.noise_rng = ChaCha8Rng::seed_from_u64(seed);
        self.noise_rng.set_stream(13);
    }

    /// The actor's input for `obs` and the human's action `a_h`.
    #[must_use]
    pub fn state(&self, obs: &[f32], human: Option<&[f32]>) -> Vec<f32> {
        let mut s = obs[..self.obs_dim.min(obs.len())].to_vec();
        if self.rule().augments_state() {
            let h = human.unwrap_or(&[]);
            s.extend((0..self.act_dim).map(|j| h.get(j).copied().unwrap_or(0.0)));
        }
        s
    }

    /// The reward the agent trains on (RPL-SAC penalises its residual).
    #[must_use]
    pub fn training_reward(&self, reward: f32, replay_action: &[f32]) -> f32 {
        self.rule().training_reward(reward, replay_action, &self.shared)
    }

    /// What replay stores for a step where a corrector drove `executed`
    /// while the human's action was `a_h` (the residual for `rpl-sac`).
    #[must_use]
    pub fn stored_takeover(&self, executed: &[f32], a_h: &[f32]) -> Vec<f32> {
        self.rule().stored_takeover(executed, a_h, self.act_dim)
    }

    /// The method's rule ([`methods`]).
    pub(in crate::train) fn rule(&self) -> &'static dyn Rule {
        rule(self.method)
    }

    /// With trust on (`κ > 0`), trust at `state` for the AI's actions
    /// `a_ai` and the human's `a_h`, and `hg`'s σ_h² made trust's; at
    /// `κ = 0` nothing is computed.
    pub(in crate::train) fn apply_trust(
        &self,
        hg: &mut HumanGaussian,
        state: &Tensor<2>,
        a_ai: Tensor<2>,
        a_h: Tensor<2>,
    ) -> Option<TrustAt> {
        let kappa = self.shared.trust;
        if kappa == 0.0 {
            return None;
        }
        let t = self.estimator().trust_at(state, a_ai, a_h, self.trust_scale);
        hg.var = trusted_variance(hg.var.clone(), t.d.clone(), kappa, &self.shared.sigma_h);
        Some(t)
    }

    /// Notes trust at an update batch: its statistics in `stats`, and
    /// `D̄` moved toward its disagreement.
    pub(in crate::train) fn note_trust(&mut self, stats: &mut UpdateStats, t: &TrustAt) {
        note_trust(stats, t);
        self.trust_scale = next_variance_scale(self.trust_scale, t.disagreement, self.shared.sigma_h.variance_ema);
    }

    /// Moves `V̄_h` toward the mean of a batch's `V_h`.
    pub(in crate::train) fn note_scale(&mut self, v_h: &Tensor<2>) {
        self.variance_scale = next_variance_scale(self.variance_scale, scalar(&v_h.clone().mean()), self.shared.sigma_h.variance_ema);
    }

    pub(in crate::train) fn target_entropy(&self) -> f32 {
        self.cfg.target_entropy.unwrap_or(-(self.act_dim as f32))
    }

    pub(in crate::train) fn normal_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
        (0..n).map(|_| StandardNormal.sample(rng)).collect()
    }

    pub(in crate::train) fn normal(&mut self, rows: usize) -> Tensor<2> {
        let dev = self.device.clone();
        self.normal_on(&dev, rows)
    }

    pub(in crate::train) fn normal_on(&mut self, dev: &Device, rows: usize) -> Tensor<2> {
        let v = Self::normal_vec(&mut self.rng, rows * self.act_dim);
        Tensor::from_data(TensorData::new(v, [rows, self.act_dim]), dev)
    }

    pub(in crate::train) fn normal3(&mut self, rows: usize, k: usize) -> Tensor<3> {
        let v = Self::normal_vec(&mut self.rng, rows * k * self.act_dim);
        Tensor::from_data(TensorData::new(v, [rows, k, self.act_dim]), &self.device)
    }

    pub(in crate::train) fn matrix(&self, v: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), &self.device)
    }

    pub(in crate::train) fn plain_matrix(&self, v: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), &self.plain)
    }

    /// Draws a component per row from log-weights `[B, K]`.
    pub(in crate::train) fn draw_components(&mut self, log_w: Tensor<2>) -> Vec<usize> {
        let [b, k] = log_w.dims();
        let w = to_vec(log_w.exp());
        let uniforms: Vec<f32> = (0..b).map(|_| self.rng.random()).collect();
        choose_components(&w, k, &uniforms)
    }

    /// `α_k`.
    #[must_use]
    pub fn alphas(&self) -> Vec<f32> {
        to_vec(self.temperature.log_alpha.val().exp())
    }

    /// Gradient-free copies of the critics and the variance estimator on
    /// the plain device: what `Var` and σ_h need, movable to another thread.
    pub(in crate::train) fn estimator(&self) -> Estimator {
        Estimator {
            critic: self.critic.valid(),
            variance: self.variance.valid(),
            uncertainty: self.shared.uncertainty,
            plain: self.plain.clone(),
        }
    }

    /// `Var(s, a)` of the configured estimator, `[N, 1]`, on the plain
    /// device (no autodiff).
    pub(in crate::train) fn variance_of(&self, state: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        self.estimator().variance_of(state, action)
    }

    /// The human's Gaussian at states whose AI actions are `a_ai` and human
    /// actions `a_h` (both `[N, d]`): `(π_h, V_ai, V_h)`.
    pub(in crate::train) fn human_gaussian(
        &self,
        state: &Tensor<2>,
        a_ai: Tensor<2>,
        a_h: Tensor<2>,
    ) -> (HumanGaussian, Tensor<2>, Tensor<2>) {
        self.estimator().human_gaussian(state, a_ai, a_h, self.variance_scale, &self.shared.sigma_h)
    }

    /// [`Agent::human_gaussian`] with `V(s, a_h)` computed by `jobs` (the
    /// helper thread) while this thread computes `V(s, a_ai)`.
    pub(in crate::train) fn human_gaussian_on(
        &self,
        state: &Tensor<2>,
        a_ai: Tensor<2>,
        a_h: Tensor<2>,
        jobs: &Jobs,
    ) -> (HumanGaussian, Tensor<2>, Tensor<2>) {
        let (estimator, s, h) = (self.estimator(), state.clone(), a_h.clone());
        let second = jobs.spawn(move || estimator.variance_of(s, h));
        let v_ai = self.variance_of(state.clone(), a_ai);
        let v_h = second.wait_or(|| v_ai.zeros_like());
        let var = human_variance(v_h.clone(), v_ai.clone(), self.variance_scale, &self.shared.sigma_h);
        (HumanGaussian { u_h: atanh_clipped(a_h.inner()), var }, v_ai, v_h)
    }

    /// A sample of the AI's mixture per row, `[N, d]` (pre-squash), or the
    /// mean of its heaviest component when `deterministic`.
    pub(in crate::train) fn ai_sample(&mut self, m: &Mixture, deterministic: bool) -> Tensor<2> {
        if deterministic {
            let [_, k, _] = m.mean.dims();
            let oh = one_hot(&argmax_rows(m.log_w.clone()), k, &m.mean.device());
            return pick(m.mean.clone(), oh);
        }
        let (uniforms, normals) = self.sample_draws(m.mean.dims()[0]);
        sample_with(m, &uniforms, normals)
    }

    /// The draws of one mixture sample per row, in the RNG's order: a
    /// uniform per row (the component), then `d` normals per row.
    pub(in crate::train) fn sample_draws(&mut self, rows: usize) -> (Vec<f32>, Vec<f32>) {
        let uniforms: Vec<f32> = (0..rows).map(|_| self.rng.random()).collect();
        let normals = Self::normal_vec(&mut self.rng, rows * self.act_dim);
        (uniforms, normals)
    }

    pub(in crate::train) fn noise(&mut self, rows: usize, cols: usize, std: f32) -> Tensor<2> {
        let v: Vec<f32> = Self::normal_vec(&mut self.noise_rng, rows * cols).into_iter().map(|x| x * std).collect();
        Tensor::from_data(TensorData::new(v, [rows, cols]), &self.plain)
    }

    /// The action for one observation, with the human's action `a_h`
    /// (`None` for `sac`; methods with a human treat `None` as a zero action).
    pub fn act(&mut self, obs: &[f32], human: Option<&[f32]>, opts: ActOptions) -> Acted {
        let d = self.act_dim;
        let h: Vec<f32> = (0..d).map(|j| human.and_then(|h| h.get(j).copied()).unwrap_or(0.0)).collect();
        let state = self.plain_matrix(&self.state(obs, Some(&h)), 1, self.state_dim);
        let m = self.actor.valid().forward(state.clone());
        let sigma_k = component_stds(&m.log_std).into_iter().map(|s| s as f32).collect();
        if opts.ai_only {
            let mut a = self.ai_sample(&m, opts.deterministic).tanh();
            if opts.ai_noise > 0.0 {
                a = a.add(self.noise(1, d, opts.ai_noise)).clamp(-1.0, 1.0);
            }
            let action = to_vec(a);
            return Acted { replay_action: action.clone(), ai_action: action.clone(), action, sigma_k, ..Acted::default() };
        }
        Acted { sigma_k, ..self.rule().act(self, Acting { state, m, h: &h, opts }) }
    }

    /// `min(Q1, Q2)(s, a)` for one state and action.
    pub fn q_value(&self, state: &[f32], action: &[f32]) -> f64 {
        let (q1, q2) = self.critic.valid().forward(self.plain_matrix(state, 1, self.state_dim), self.plain_matrix(action, 1, self.act_dim));
        scalar(&q1.min_pair(q2))
    }

    /// Both critics' `(Q1, Q2)(s, a)` for one state and action.
    pub fn twin_q_values(&self, state: &[f32], action: &[f32]) -> (f64, f64) {
        let (q1, q2) = self.critic.valid().forward(self.plain_matrix(state, 1, self.state_dim), self.plain_matrix(action, 1, self.act_dim));
        (scalar(&q1), scalar(&q2))
    }

    /// `Var(s, a)` of the configured estimator for one state and action.
    pub fn variance(&self, state: &[f32], action: &[f32]) -> f64 {
        scalar(&self.variance_of(self.plain_matrix(state, 1, self.state_dim), self.plain_matrix(action, 1, self.act_dim)))
    }

    /// Writes every learnable piece (networks, target networks,
    /// temperatures, optimiser states) into `dir`, and the actor once more
    /// as `actor.safetensors` for other tools ([`Self::save_portable_actor`]),
    /// and returns the agent's small state for the checkpoint's metadata.
    ///
    /// # Errors
    /// When a file cannot be written.
    pub fn save(&self, dir: &std::path::Path) -> Result<AgentState, AgentFileError> {
        let err = |what: &str, e: &dyn std::fmt::Display| AgentFileError::File { path: dir.join(what), message: e.to_string() };
        self.actor.clone().save_file(dir.join("actor.bpk")).map_err(|e| err("actor.bpk", &e))?;
        self.save_portable_actor(&dir.join("actor.safetensors")).map_err(|e| err("actor.safetensors", &e))?;
        self.save_portable_networks(&dir.join("networks.safetensors")).map_err(|e| err("networks.safetensors", &e))?;
        self.critic.clone().save_file(dir.join("critic.bpk")).map_err(|e| err("critic.bpk", &e))?;
        self.critic_target.clone().save_file(dir.join("critic_target.bpk")).map_err(|e| err("critic_target.bpk", &e))?;
        self.temperature.clone().save_file(dir.join("temperature.bpk")).map_err(|e| err("temperature.bpk", &e))?;
        self.variance.clone().save_file(dir.join("variance.bpk")).map_err(|e| err("variance.bpk", &e))?;
        if let Some(t) = &self.variance_target {
            t.clone().save_file(dir.join("variance_target.bpk")).map_err(|e| err("variance_target.bpk", &e))?;
        }
        self.actor_opt.save(dir.join("actor_opt.bpk")).map_err(|e| err("actor_opt.bpk", &e))?;
        self.critic_opt.save(dir.join("critic_opt.bpk")).map_err(|e| err("critic_opt.bpk", &e))?;
        self.critic2_opt.save(dir.join("critic2_opt.bpk")).map_err(|e| err("critic2_opt.bpk", &e))?;
        self.temperature_opt.save(dir.join("temperature_opt.bpk")).map_err(|e| err("temperature_opt.bpk", &e))?;
        self.variance_opt.save(dir.join("variance_opt.bpk")).map_err(|e| err("variance_opt.bpk", &e))?;
        Ok(AgentState {
            rng: self.rng.clone(),
            noise_rng: self.noise_rng.clone(),
            updates: self.updates,
            variance_scale: self.variance_scale,
            trust_scale: self.trust_scale,
        })
    }

    /// Writes the actor as `safetensors` ([`MixtureActor::named_tensors`]),
    /// with what a reader needs in its metadata: the method, `K`, the
    /// dimensions, what the actor reads (`state`) and how its
    /// deterministic action is made (`action`).
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn save_portable_actor(&self, path: &std::path::Path) -> Result<(), crate::dataset::DatasetError> {
        let state = if self.rule().augments_state() { "the observation, then the human's action" } else { "the observation" };
        let meta = std::collections::BTreeMap::from([
            ("format".to_owned(), "una-actor".to_owned()),
            ("method".to_owned(), self.method.to_string()),
            ("components".to_owned(), self.actor.components().to_string()),
            ("obs_dim".to_owned(), self.obs_dim.to_string()),
            ("act_dim".to_owned(), self.act_dim.to_string()),
            ("state_dim".to_owned(), self.state_dim.to_string()),
            ("state".to_owned(), state.to_owned()),
            (
                "output".to_owned(),
                if self.method == Method::RplSac {
                    "a residual δ in [-1, 1] per action dimension: the executed action is clip(a_h + δ, -1, 1)"
                } else {
                    "the action in [-1, 1] per action dimension of the task (the environment scales it)"
                }
                .to_owned(),
            ),
            (
                "action".to_owned(),
                "h = relu(relu(state @ trunk.l1 + b) @ trunk.l2 + b); the K means of mean(h), K x act_dim; tanh of the mean of the component with the largest logits(h) (the only one with K = 1)".to_owned(),
            ),
        ]);
        crate::train::safetensors::write(path, &self.actor.named_tensors(), &meta)
    }

    /// Writes every network as `safetensors`, each under its name: `actor.*`
    /// (as [`Self::save_portable_actor`]), `critic.q1.*`, `critic.q2.*`,
    /// `critic_target.q1.*`, …, `temperature.log_alpha` (`[K]`), and the
    /// variance estimator's `variance.net.*`, `variance.ensemble.{i}.*` and
    /// its target network's `variance_target.*` where it has them.
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn save_portable_networks(&self, path: &std::path::Path) -> Result<(), crate::dataset::DatasetError> {
        let mut t: Vec<crate::train::safetensors::NamedTensor> =
            self.actor.named_tensors().into_iter().map(|(n, s, v)| (format!("actor.{n}"), s, v)).collect();
        for (name, twin) in [("critic", &self.critic), ("critic_target", &self.critic_target)] {
            twin.q1.add_named_tensors(&format!("{name}.q1"), &mut t);
            twin.q2.add_named_tensors(&format!("{name}.q2"), &mut t);
        }
        let log_alpha = self.temperature.log_alpha.val();
        t.push(("temperature.log_alpha".into(), log_alpha.dims().to_vec(), log_alpha.into_data().try_to_vec::<f32>().unwrap_or_default()));
        if let Some(net) = &self.variance.net {
            net.add_named_tensors("variance.net", &mut t);
        }
        for (i, c) in self.variance.ensemble.iter().enumerate() {
            c.add_named_tensors(&format!("variance.ensemble.{i}"), &mut t);
        }
        if let Some(target) = &self.variance_target {
            target.add_named_tensors("variance_target", &mut t);
        }
        let meta = std::collections::BTreeMap::from([
            ("format".to_owned(), "una-networks".to_owned()),
            ("method".to_owned(), self.method.to_string()),
            ("state_dim".to_owned(), self.state_dim.to_string()),
            ("act_dim".to_owned(), self.act_dim.to_string()),
            ("layers".to_owned(), "x @ weight + bias; a trunk is relu(l2(relu(l1(x)))); a critic reads [state, action]".to_owned()),
        ]);
        crate::train::safetensors::write(path, &t, &meta)
    }

    /// Loads what [`Agent::save`] wrote into this (freshly built) agent.
    ///
    /// # Errors
    /// When a file is missing or does not fit the networks.
    pub fn load(&mut self, dir: &std::path::Path, state: AgentState) -> Result<(), AgentFileError> {
        let err = |what: &str, e: &dyn std::fmt::Display| AgentFileError::File { path: dir.join(what), message: e.to_string() };
        self.actor = self.actor.clone().try_load_file(dir.join("actor.bpk")).map_err(|e| err("actor.bpk", &e))?;
        self.critic = self.critic.clone().try_load_file(dir.join("critic.bpk")).map_err(|e| err("critic.bpk", &e))?;
        self.critic_target =
            self.critic_target.clone().try_load_file(dir.join("critic_target.bpk")).map_err(|e| err("critic_target.bpk", &e))?.no_grad();
        self.temperature = self.temperature.clone().try_load_file(dir.join("temperature.bpk")).map_err(|e| err("temperature.bpk", &e))?;
        self.variance = self.variance.clone().try_load_file(dir.join("variance.bpk")).map_err(|e| err("variance.bpk", &e))?;
        if let Some(t) = &self.variance_target {
            self.variance_target =
                Some(t.clone().try_load_file(dir.join("variance_target.bpk")).map_err(|e| err("variance_target.bpk", &e))?.no_grad());
        }
        let adam = AdamConfig::new().with_epsilon(1e-8);
        self.actor_opt = adam.init().load(dir.join("actor_opt.bpk")).map_err(|e| err("actor_opt.bpk", &e))?;
        self.critic_opt = adam.init().load(dir.join("critic_opt.bpk")).map_err(|e| err("critic_opt.bpk", &e))?;
        // An older checkpoint keeps both critics' Adam states in critic_opt.bpk.
        let second = ["critic2_opt.bpk", "critic_opt.bpk"].into_iter().find(|f| dir.join(f).is_file()).unwrap_or("critic2_opt.bpk");
        self.critic2_opt = adam.init().load(dir.join(second)).map_err(|e| err(second, &e))?;
        self.temperature_opt = adam.init().load(dir.join("temperature_opt.bpk")).map_err(|e| err("temperature_opt.bpk", &e))?;
        self.variance_opt = adam.init().load(dir.join("variance_opt.bpk")).map_err(|e| err("variance_opt.bpk", &e))?;
        let finite =
            |what: &str, count: usize| if count == 0 { Ok(()) } else { Err(AgentFileError::NonFinite { path: dir.join(what), count }) };
        finite("actor.bpk", non_finite_parameters(&self.actor))?;
        finite("critic.bpk", non_finite_parameters(&self.critic))?;
        finite("critic_target.bpk", non_finite_parameters(&self.critic_target))?;
        finite("temperature.bpk", non_finite_parameters(&self.temperature))?;
        finite("variance.bpk", non_finite_parameters(&self.variance))?;
        if let Some(t) = &self.variance_target {
            finite("variance_target.bpk", non_finite_parameters(t))?;
        }
        self.rng = state.rng;
        self.noise_rng = state.noise_rng;
        self.updates = state.updates;
        self.variance_scale = state.variance_scale;
        self.trust_scale = state.trust_scale;
        Ok(())
    }
}
