//! Soft Actor-Critic (Haarnoja et al. 2018; the paper's Section IV):
//! tanh-squashed Gaussian actor, twin critics with Polyak targets, automatic
//! entropy tuning toward `−dim(action)`, Adam.

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::nets::{GaussianActor, Temperature, TwinCritic};
use super::replay::Batch;

/// Every SAC hyper-parameter; the defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden units per layer (two layers).
    pub hidden: usize,
    /// Discount.
    pub gamma: f32,
    /// Polyak rate of the target critics.
    pub tau: f32,
    /// Adam learning rate (actor, critics, temperature).
    pub learning_rate: f64,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Replay capacity.
    pub replay_capacity: usize,
    /// Environment steps with uniform random actions before learning starts.
    pub learning_starts: usize,
    /// Gradient updates per environment step (update-to-data ratio).
    pub updates_per_step: usize,
    /// Initial temperature α.
    pub initial_alpha: f32,
    /// Entropy target; `None` = `−dim(action)`.
    pub target_entropy: Option<f32>,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: 256,
            gamma: 0.99,
            tau: 0.005,
            learning_rate: 3e-4,
            batch_size: 256,
            replay_capacity: 100_000,
            learning_starts: 5_000,
            updates_per_step: 1,
            initial_alpha: 1.0,
            target_entropy: None,
        }
    }
}

/// Losses and temperature of one update.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Twin critic loss (sum of both MSEs).
    pub critic_loss: f64,
    /// Actor loss.
    pub actor_loss: f64,
    /// Temperature loss.
    pub alpha_loss: f64,
    /// α after the update.
    pub alpha: f64,
    /// Policy entropy estimate `−E[log π]`.
    pub entropy: f64,
}

/// The agent's state besides its networks and optimisers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SacState {
    /// The agent's RNG (exploration noise).
    pub rng: ChaCha8Rng,
    /// Updates done.
    pub updates: u64,
}

/// A SAC agent.
pub struct Sac {
    cfg: SacConfig,
    device: Device,
    obs_dim: usize,
    act_dim: usize,
    actor: GaussianActor,
    critic: TwinCritic,
    critic_target: TwinCritic,
    temperature: Temperature,
    actor_opt: ModuleOptimizer,
    critic_opt: ModuleOptimizer,
    temperature_opt: ModuleOptimizer,
    rng: ChaCha8Rng,
    updates: u64,
}

impl std::fmt::Debug for Sac {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sac")
            .field("cfg", &self.cfg)
            .field("obs_dim", &self.obs_dim)
            .field("act_dim", &self.act_dim)
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

const LOG_SQRT_2PI: f32 = 0.918_938_5;

/// `log N(u; μ, σ)` summed over actions, with the tanh correction, from the
/// standard-normal draw `eps` (so `(u − μ)/σ = eps`). `[batch, 1]`.
fn squashed_log_prob(eps: Tensor<2>, log_std: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
    let gauss = eps.square().mul_scalar(-0.5).sub(log_std).sub_scalar(LOG_SQRT_2PI);
    let correction = action.square().neg().add_scalar(1.0 + 1e-6).log();
    gauss.sub(correction).sum_dim(1)
}

fn non_finite(x: f64) -> bool {
    !x.is_finite()
}

/// Why an update failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum UpdateError {
    /// A loss became NaN or infinite.
    #[error("the {what} loss is {value} at update {update}")]
    NonFinite {
        /// Which loss.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The update number.
        update: u64,
    },
}

impl Sac {
    /// A freshly initialised agent; `seed` fixes the network initialisation
    /// and every random draw of the agent.
    #[must_use]
    pub fn new(obs_dim: usize, act_dim: usize, cfg: SacConfig, seed: u64, device: &Device) -> Self {
        device.seed(seed);
        let actor = GaussianActor::new(obs_dim, act_dim, cfg.hidden, device);
        let critic = TwinCritic::new(obs_dim, act_dim, cfg.hidden, device);
        let critic_target = critic.clone().fork(device).no_grad();
        let temperature = Temperature::new(cfg.initial_alpha, device);
        let adam = AdamConfig::new().with_epsilon(1e-8);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(11);
        Self {
            cfg,
            device: device.clone(),
            obs_dim,
            act_dim,
            actor,
            critic,
            critic_target,
            temperature,
            actor_opt: adam.init(),
            critic_opt: adam.init(),
            temperature_opt: adam.init(),
            rng,
            updates: 0,
        }
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    /// Updates done.
    #[must_use]
    pub fn updates(&self) -> u64 {
        self.updates
    }

    fn target_entropy(&self) -> f32 {
        self.cfg.target_entropy.unwrap_or(-(self.act_dim as f32))
    }

    fn normal(&mut self, rows: usize) -> Tensor<2> {
        let n = rows * self.act_dim;
        let v: Vec<f32> = (0..n).map(|_| StandardNormal.sample(&mut self.rng)).collect();
        Tensor::from_data(TensorData::new(v, [rows, self.act_dim]), &self.device)
    }

    fn matrix(&self, v: &[f32], rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), &self.device)
    }

    /// The action for one observation: a sample of the policy, or its mean
    /// (`tanh(μ)`) when `deterministic`.
    pub fn act(&mut self, obs: &[f32], deterministic: bool) -> Vec<f32> {
        let x = self.matrix(obs, 1, self.obs_dim);
        let (mean, log_std) = self.actor.forward(x);
        let u = if deterministic { mean } else { mean.add(log_std.exp().mul(self.normal(1))) };
        u.tanh().detach().into_data().try_to_vec::<f32>().unwrap_or_else(|_| vec![0.0; self.act_dim])
    }

    /// Writes every learnable piece (networks, target networks, temperature,
    /// optimiser states) into `dir`, and returns the agent's small state
    /// (RNG, counters) for the checkpoint's metadata.
    ///
    /// # Errors
    /// When a file cannot be written.
    pub fn save(&self, dir: &std::path::Path) -> Result<SacState, String> {
        let err = |what: &str, e: &dyn std::fmt::Display| format!("{}: {e}", dir.join(what).display());
        self.actor.clone().save_file(dir.join("actor.bpk")).map_err(|e| err("actor.bpk", &e))?;
        self.critic.clone().save_file(dir.join("critic.bpk")).map_err(|e| err("critic.bpk", &e))?;
        self.critic_target.clone().save_file(dir.join("critic_target.bpk")).map_err(|e| err("critic_target.bpk", &e))?;
        self.temperature.clone().save_file(dir.join("temperature.bpk")).map_err(|e| err("temperature.bpk", &e))?;
        self.actor_opt.save(dir.join("actor_opt.bpk")).map_err(|e| err("actor_opt.bpk", &e))?;
        self.critic_opt.save(dir.join("critic_opt.bpk")).map_err(|e| err("critic_opt.bpk", &e))?;
        self.temperature_opt.save(dir.join("temperature_opt.bpk")).map_err(|e| err("temperature_opt.bpk", &e))?;
        Ok(SacState { rng: self.rng.clone(), updates: self.updates })
    }

    /// Loads what [`Sac::save`] wrote into this (freshly built) agent.
    ///
    /// # Errors
    /// When a file is missing or does not fit the networks.
    pub fn load(&mut self, dir: &std::path::Path, state: SacState) -> Result<(), String> {
        let err = |what: &str, e: &dyn std::fmt::Display| format!("{}: {e}", dir.join(what).display());
        self.actor = self.actor.clone().try_load_file(dir.join("actor.bpk")).map_err(|e| err("actor.bpk", &e))?;
        self.critic = self.critic.clone().try_load_file(dir.join("critic.bpk")).map_err(|e| err("critic.bpk", &e))?;
        self.critic_target =
            self.critic_target.clone().try_load_file(dir.join("critic_target.bpk")).map_err(|e| err("critic_target.bpk", &e))?.no_grad();
        self.temperature = self.temperature.clone().try_load_file(dir.join("temperature.bpk")).map_err(|e| err("temperature.bpk", &e))?;
        let adam = AdamConfig::new().with_epsilon(1e-8);
        self.actor_opt = adam.init().load(dir.join("actor_opt.bpk")).map_err(|e| err("actor_opt.bpk", &e))?;
        self.critic_opt = adam.init().load(dir.join("critic_opt.bpk")).map_err(|e| err("critic_opt.bpk", &e))?;
        self.temperature_opt = adam.init().load(dir.join("temperature_opt.bpk")).map_err(|e| err("temperature_opt.bpk", &e))?;
        self.rng = state.rng;
        self.updates = state.updates;
        Ok(())
    }

    /// `min(Q1, Q2)(s, a)` for one state and action.
    pub fn q_value(&self, obs: &[f32], action: &[f32]) -> f64 {
        let (q1, q2) = self.critic.forward(self.matrix(obs, 1, self.obs_dim), self.matrix(action, 1, self.act_dim));
        let v = q1.min_pair(q2).detach().into_data().try_to_vec::<f32>().unwrap_or_default();
        f64::from(v.first().copied().unwrap_or(f32::NAN))
    }

    fn alpha(&self) -> f32 {
        let v = self.temperature.log_alpha.val().detach().exp().into_data().try_to_vec::<f32>().unwrap_or_default();
        v.first().copied().unwrap_or(1.0)
    }

    fn scalar(t: &Tensor<1>) -> f64 {
        f64::from(t.clone().detach().into_data().try_to_vec::<f32>().ok().and_then(|v| v.first().copied()).unwrap_or(f32::NAN))
    }

    /// One gradient update on `batch`: critics, actor, temperature, targets.
    ///
    /// # Errors
    /// [`UpdateError::NonFinite`] when a loss is NaN or infinite; the
    /// networks are then left as they were before this update.
    pub fn update(&mut self, batch: &Batch) -> Result<UpdateStats, UpdateError> {
        let b = batch.size;
        let (o, a) = (self.obs_dim, self.act_dim);
        let obs = self.matrix(&batch.obs, b, o);
        let action = self.matrix(&batch.action, b, a);
        let reward = self.matrix(&batch.reward, b, 1);
        let next_obs = self.matrix(&batch.next_obs, b, o);
        let not_done = self.matrix(&batch.terminated, b, 1).neg().add_scalar(1.0);
        let alpha = self.alpha();
        self.updates += 1;

        // Critic target: y = r + γ(1 − terminated)(min Q̄(s', a') − α log π(a'|s')).
        let eps_next = self.normal(b);
        let (mean_n, log_std_n) = self.actor.forward(next_obs.clone());
        let u_n = mean_n.add(log_std_n.clone().exp().mul(eps_next.clone()));
        let a_n = u_n.tanh();
        let logp_n = squashed_log_prob(eps_next, log_std_n, a_n.clone());
        let (tq1, tq2) = self.critic_target.forward(next_obs, a_n);
        let soft_q = tq1.min_pair(tq2).sub(logp_n.mul_scalar(alpha));
        let y = reward.add(not_done.mul(soft_q).mul_scalar(self.cfg.gamma)).detach();
        let (q1, q2) = self.critic.forward(obs.clone(), action);
        let critic_loss = q1.sub(y.clone()).square().mean().add(q2.sub(y).square().mean());
        let critic_loss_v = Self::scalar(&critic_loss);
        if non_finite(critic_loss_v) {
            return Err(UpdateError::NonFinite { what: "critic", value: critic_loss_v, update: self.updates });
        }
        let grads = GradientsParams::from_grads(critic_loss.backward(), &self.critic);
        let critic = self.critic_opt.step(self.cfg.learning_rate, self.critic.clone(), grads);

        // Actor: E[α log π(a|s) − min Q(s, a)], a reparameterised.
        let eps = self.normal(b);
        let (mean, log_std) = self.actor.forward(obs.clone());
        let u = mean.add(log_std.clone().exp().mul(eps.clone()));
        let act = u.tanh();
        let logp = squashed_log_prob(eps, log_std, act.clone());
        let (aq1, aq2) = critic.forward(obs, act);
        let actor_loss = logp.clone().mul_scalar(alpha).sub(aq1.min_pair(aq2)).mean();
        let actor_loss_v = Self::scalar(&actor_loss);
        if non_finite(actor_loss_v) {
            return Err(UpdateError::NonFinite { what: "actor", value: actor_loss_v, update: self.updates });
        }
        let mut grads = actor_loss.backward();
        let actor_grads = GradientsParams::from_module(&mut grads, &self.actor);
        let actor = self.actor_opt.step(self.cfg.learning_rate, self.actor.clone(), actor_grads);

        // Temperature: −log α · (log π + target entropy), detached.
        let logp_mean = Self::scalar(&logp.detach().mean());
        let factor = -(logp_mean as f32 + self.target_entropy());
        let alpha_loss = self.temperature.log_alpha.val().mul_scalar(factor).mean();
        let alpha_loss_v = Self::scalar(&alpha_loss);
        if non_finite(alpha_loss_v) {
            return Err(UpdateError::NonFinite { what: "temperature", value: alpha_loss_v, update: self.updates });
        }
        let grads = GradientsParams::from_grads(alpha_loss.backward(), &self.temperature);
        let mut temperature = self.temperature_opt.step(self.cfg.learning_rate, self.temperature.clone(), grads);
        // Keep log α in [−10, 2] (SPEC.md).
        let clamped = temperature.log_alpha.val().clamp(-10.0, 2.0).detach().require_grad();
        temperature.log_alpha = burn::module::Param::initialized(temperature.log_alpha.id, clamped);

        self.critic_target = self.critic_target.polyak(&critic, self.cfg.tau);
        self.critic = critic;
        self.actor = actor;
        self.temperature = temperature;
        Ok(UpdateStats {
            critic_loss: critic_loss_v,
            actor_loss: actor_loss_v,
            alpha_loss: alpha_loss_v,
            alpha: f64::from(self.alpha()),
            entropy: -logp_mean,
        })
    }
}
