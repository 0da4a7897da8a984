//! σ_h and the return-variance estimators (SPEC.md "Critics and the
//! moment network", "Human policy with cognition-inspired variance"): the
//! estimator's networks and their step, `Var(s, a)` on gradient-free copies,
//! the human's Gaussian `π_h` with σ_h (Eq. 20–23), and the running scale
//! `V̄_h`. Every method with σ_h (`una-sac`, `una-k1`, `ula-sac`) takes it
//! from here.

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::activation::softplus;
use burn::tensor::{Device, Tensor};

use super::losses::{CriticTarget, critic_loss, moment_target, variance_td_target};
use super::method::Uncertainty;
use super::mixture::{HumanGaussian, Mixture, SigmaHConfig, at_clamp, atanh_clipped, human_variance};
use super::nets::{Critic, TwinCritic};
use super::ops::{mean_of, sample_with, scalar, to_vec};
use super::sac::UpdateStats;

/// The networks of the return-variance estimator.
#[derive(Module, Debug)]
pub struct VarianceNets {
    /// The moment network `M` or the variance network `V_σ`.
    pub net: Option<Critic>,
    /// The critics of the ensemble estimator.
    pub ensemble: Vec<Critic>,
}

impl VarianceNets {
    /// The estimator's networks for `state_dim + act_dim` inputs: one for
    /// `moment` and `variance-td`, `ensemble_size` (at least 2) critics for
    /// `ensemble`, none for `double-q` or a method without σ_h.
    #[must_use]
    pub fn new(
        uses_uncertainty: bool,
        uncertainty: Uncertainty,
        ensemble_size: usize,
        dims: (usize, usize, usize),
        device: &Device,
    ) -> Self {
        let (state_dim, act_dim, hidden) = dims;
        if !uses_uncertainty {
            return Self { net: None, ensemble: Vec::new() };
        }
        match uncertainty {
            Uncertainty::Moment | Uncertainty::VarianceTd => {
                Self { net: Some(Critic::new(state_dim, act_dim, hidden, device)), ensemble: Vec::new() }
            }
            Uncertainty::Ensemble => {
                Self { net: None, ensemble: (0..ensemble_size.max(2)).map(|_| Critic::new(state_dim, act_dim, hidden, device)).collect() }
            }
            Uncertainty::DoubleQ => Self { net: None, ensemble: Vec::new() },
        }
    }
}

/// The return-variance estimator (SPEC.md "Critics and the moment
/// network") on gradient-free network copies; see [`super::agent::Agent::estimator`].
pub(super) struct Estimator {
    pub(super) critic: TwinCritic,
    pub(super) variance: VarianceNets,
    pub(super) uncertainty: Uncertainty,
    pub(super) plain: Device,
}

impl Estimator {
    /// `Var(s, a)` of the configured estimator, `[N, 1]`.
    pub(super) fn variance_of(&self, state: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        let x = Tensor::cat(vec![state.inner(), action.inner()], 1);
        match self.uncertainty {
            Uncertainty::Moment => {
                let q = self.critic.q1.forward(x.clone()).add(self.critic.q2.forward(x.clone())).mul_scalar(0.5);
                match &self.variance.net {
                    Some(m) => m.forward(x).sub(q.square()).clamp_min(0.0).detach(),
                    None => q.zeros_like(),
                }
            }
            Uncertainty::DoubleQ => self.critic.q1.forward(x.clone()).sub(self.critic.q2.forward(x)).square().mul_scalar(0.5).detach(),
            Uncertainty::Ensemble => {
                let qs: Vec<Tensor<2>> = self.variance.ensemble.iter().map(|c| c.forward(x.clone())).collect();
                if qs.is_empty() {
                    return Tensor::zeros([x.dims()[0], 1], &self.plain);
                }
                Tensor::cat(qs, 1).var_bias(1).detach()
            }
            Uncertainty::VarianceTd => match &self.variance.net {
                Some(v) => burn::tensor::activation::softplus(v.forward(x), 1.0).detach(),
                None => Tensor::zeros([x.dims()[0], 1], &self.plain),
            },
        }
    }

    /// `(π_h, V_ai, V_h)` at `state` (Eq. 20–22) with the running scale `V̄_h`.
    pub(super) fn human_gaussian(
        &self,
        state: &Tensor<2>,
        a_ai: Tensor<2>,
        a_h: Tensor<2>,
        scale: Option<f64>,
        cfg: &SigmaHConfig,
    ) -> (HumanGaussian, Tensor<2>, Tensor<2>) {
        let n = state.dims()[0];
        let v = self.variance_of(Tensor::cat(vec![state.clone(), state.clone()], 0), Tensor::cat(vec![a_ai, a_h.clone()], 0));
        let v_ai = v.clone().slice([0..n, 0..1]);
        let v_h = v.slice([n..2 * n, 0..1]);
        let var = human_variance(v_h.clone(), v_ai.clone(), scale, cfg);
        (HumanGaussian { u_h: atanh_clipped(a_h.inner()), var }, v_ai, v_h)
    }
}

/// The variance estimator's step, run on another core beside the critics'
/// (moment network, `variance-td` or the ensemble; SPEC.md Eq. 16–19).
pub(super) struct VarianceJob {
    /// Which estimator.
    pub(super) uncertainty: Uncertainty,
    /// Its networks before the step.
    pub(super) nets: VarianceNets,
    /// The target network of `moment` and `variance-td`.
    pub(super) target: Option<Critic>,
    /// Its optimiser (moved in when the job is queued).
    pub(super) opt: ModuleOptimizer,
    /// The discount.
    pub(super) gamma: f32,
    /// `[s, a]`.
    pub(super) x: Tensor<2>,
    /// `[s', a']`.
    pub(super) next: Tensor<2>,
    /// `r`.
    pub(super) reward: Tensor<2>,
    /// `1 − terminated`.
    pub(super) not_done: Tensor<2>,
    /// `c' = α·log π(a'|s')`.
    pub(super) cost_next: Tensor<2>,
    /// `min(Q̄1, Q̄2)(s', a')`.
    pub(super) q_next: Tensor<2>,
    /// The critics' target (Eq. 34).
    pub(super) critic_target: CriticTarget,
    /// `Q̂(s, a) = (Q1 + Q2)/2` of the critics before their step.
    pub(super) q_hat: Tensor<2>,
}

/// A [`VarianceJob`]'s result: the loss, the stepped networks (none when the
/// loss is not finite) and the optimiser.
pub(super) struct VarianceStep {
    pub(super) loss: f64,
    pub(super) nets: Option<VarianceNets>,
    pub(super) opt: ModuleOptimizer,
}

impl VarianceJob {
    pub(super) fn run(mut self, lr: f64) -> VarianceStep {
        let (gamma, not_done, reward) = (self.gamma, self.not_done, self.reward);
        let loss = match self.uncertainty {
            Uncertainty::Moment => self.nets.net.as_ref().zip(self.target.as_ref()).map(|(m, mt)| {
                let m_next = mt.forward(self.next.clone());
                let y_m = moment_target(&reward, &not_done, &self.critic_target, m_next, &self.q_next, &self.cost_next, gamma);
                critic_loss(m.forward(self.x.clone()), y_m)
            }),
            Uncertainty::VarianceTd => self.nets.net.as_ref().zip(self.target.as_ref()).map(|(v, vt)| {
                let v_next = softplus(vt.forward(self.next.clone()), 1.0);
                let target = variance_td_target(&self.critic_target.y, &self.q_hat, v_next, &not_done, gamma);
                critic_loss(softplus(v.forward(self.x.clone()), 1.0), target)
            }),
            Uncertainty::Ensemble => {
                let losses: Vec<Tensor<1>> =
                    self.nets.ensemble.iter().map(|c| critic_loss(c.forward(self.x.clone()), self.critic_target.y.clone())).collect();
                losses.into_iter().reduce(Tensor::add)
            }
            Uncertainty::DoubleQ => None,
        };
        let Some(loss) = loss else {
            return VarianceStep { loss: 0.0, nets: None, opt: self.opt };
        };
        let value = scalar(&loss);
        if !value.is_finite() {
            return VarianceStep { loss: value, nets: None, opt: self.opt };
        }
        let grads = GradientsParams::from_grads(loss.backward(), &self.nets);
        let nets = self.opt.step(lr, self.nets, grads);
        VarianceStep { loss: value, nets: Some(nets), opt: self.opt }
    }
}

/// σ_h at the batch states `s` for UNA's actor loss, from the pre-update
/// actor's own sample (with the uniform and normal draws the agent's RNG
/// gave, in its order) and the pre-update estimator: `V(s, a_ai)` on the
/// helper ([`SigmaJob::ai`]) while the update's thread computes `V(s, a_h)`.
pub(super) struct SigmaJob {
    pub(super) ai: SigmaAi,
    /// The human's actions at `s` (plain).
    pub(super) a_h: Tensor<2>,
}

/// `V(s, a_ai)` of a [`SigmaJob`].
pub(super) struct SigmaAi {
    /// The actor's mixture at `obs` (gradient-free), from the update's
    /// actor pass.
    pub(super) mixture: std::sync::mpsc::Receiver<Mixture>,
    pub(super) estimator: Estimator,
    pub(super) obs: Tensor<2>,
    pub(super) uniforms: Vec<f32>,
    pub(super) normals: Vec<f32>,
}

impl SigmaAi {
    /// `(V(s, a_ai), a_ai)`.
    pub(super) fn run(self) -> (Tensor<2>, Tensor<2>) {
        // Empty only if the actor pass panicked; the update's settle then
        // resumes that panic.
        let Ok(m) = self.mixture.recv() else {
            let n = self.obs.dims()[0];
            return (self.obs.zeros_like().slice([0..n, 0..1]), self.obs.zeros_like());
        };
        let a_ai = sample_with(&m, &self.uniforms, self.normals).tanh();
        (self.estimator.variance_of(self.obs, a_ai.clone()), a_ai)
    }
}

/// Adds σ_h, V_ai, V_h, the shares of σ_h at its clamps and of `Var` at 0
/// of a batch to `stats`.
pub(super) fn note_sigma(stats: &mut UpdateStats, var: &Tensor<2>, v_ai: &Tensor<2>, v_h: &Tensor<2>, cfg: &SigmaHConfig) {
    let v = to_vec(var.clone());
    let n = v.len().max(1) as f64;
    stats.sigma_h = v.iter().map(|x| f64::from(x.sqrt())).sum::<f64>() / n;
    let (mut lo, mut hi) = (0usize, 0usize);
    for x in &v {
        let (l, h) = at_clamp(*x, cfg);
        lo += usize::from(l);
        hi += usize::from(h);
    }
    stats.sigma_h_at_min = lo as f64 / n;
    stats.sigma_h_at_max = hi as f64 / n;
    let (v_ai, v_h) = (to_vec(v_ai.clone()), to_vec(v_h.clone()));
    stats.v_ai = mean_of(&v_ai);
    stats.v_h = mean_of(&v_h);
    stats.v_ai_zero = zero_share(&v_ai);
    stats.v_h_zero = zero_share(&v_h);
}

/// The share of `v` that is 0 or less (NaN when empty): where `Var` was
/// clamped at 0.
fn zero_share(v: &[f32]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().filter(|x| **x <= 0.0).count() as f64 / v.len() as f64 }
}

/// `V̄_h` after a batch whose mean `V_h` is `mean_v_h`: its exponential
/// moving average at `rate` (the batch's mean itself at the first batch;
/// unchanged by a batch whose mean is not finite).
#[must_use]
pub fn next_variance_scale(scale: Option<f64>, mean_v_h: f64, rate: f64) -> Option<f64> {
    if !mean_v_h.is_finite() {
        return scale;
    }
    Some(match scale {
        Some(s) => (1.0 - rate) * s + rate * mean_v_h,
        None => mean_v_h,
    })
}
